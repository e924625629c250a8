//! The OBJ reader (with the repair path behind it): never a panic, and every accepted file
//! gives a mesh that satisfies `check_loaded`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use planner::mesh::{LoadOptions, MeshFormat, load};

fuzz_target!(|data: &[u8]| {
    let opts = LoadOptions { format: Some(MeshFormat::Obj), ..Default::default() };
    if let Ok(m) = load(data, &opts) {
        dnaas_fuzz::check_loaded(&m, &opts);
    }
});

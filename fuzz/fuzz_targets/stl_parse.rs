//! The STL readers (with the repair path behind them). The first byte picks the reader (even:
//! binary, odd: ASCII) so both see every input whatever its size.
#![no_main]

use libfuzzer_sys::fuzz_target;
use planner::mesh::{LoadOptions, MeshFormat, load};

fuzz_target!(|data: &[u8]| {
    let Some((&which, body)) = data.split_first() else { return };
    let format = if which % 2 == 0 { MeshFormat::StlBinary } else { MeshFormat::StlAscii };
    let opts = LoadOptions { format: Some(format), ..Default::default() };
    if let Ok(m) = load(body, &opts) {
        dnaas_fuzz::check_loaded(&m, &opts);
    }
});

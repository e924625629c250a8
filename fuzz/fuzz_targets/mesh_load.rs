//! The whole mesh load as the coordinator runs it on an upload: detect the format, parse,
//! weld, orient, validate, hash; then the canonical mesh must load again to itself.
#![no_main]

use libfuzzer_sys::fuzz_target;
use planner::mesh::LoadOptions;

fuzz_target!(|data: &[u8]| {
    dnaas_fuzz::load_and_check(data, &LoadOptions::default());
});

//! The HTTP params JSON: `planner::params::from_json` (what `POST /api/v1/jobs` reads its
//! body with) onto `ParamOverrides`, then `apply`, `validate` and the params hash, as intake
//! does. Never a panic; a hash is always a valid `ParamsHash`; an accepted object written back
//! as JSON reads as the same object.
#![no_main]

use libfuzzer_sys::fuzz_target;
use planner::params::{ParamOverrides, from_json};

fuzz_target!(|data: &[u8]| {
    let Ok(o) = from_json::<ParamOverrides>(data) else { return };
    let p = o.apply();
    if p.validate().is_ok() {
        let h = planner::pipeline::params_hash(&p);
        if let Err(e) = protocol::ParamsHash::new(h) {
            panic!("params hash refused: {e}");
        }
    }
    let json = serde_json::to_vec(&o).expect("overrides serialize");
    let back: ParamOverrides = match from_json(&json) {
        Ok(b) => b,
        Err(e) => panic!("written-back params do not read: {e}"),
    };
    assert_eq!(format!("{o:?}"), format!("{back:?}"), "params JSON round trip changed a value");
});

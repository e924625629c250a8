//! The JSON params object of DESIGN.md §6 (`{profile, seed, units, gripper: {width,
//! finger_length, fingertip_thickness, fingertip_width, offset}, friction, metric, grasps,
//! samples, com}`, every field optional, unknown fields refused): the planner's
//! `ParamOverrides`, which the client's flags map through too; and the JSON reader that
//! names the path of a bad field (`planner::params::from_json`).

/// Longest message about a bad JSON body (it echoes field names and values).
const MAX_MESSAGE_CHARS: usize = 240;

/// Parses JSON naming the path of a bad or unknown field (`params.gripper: unknown field
/// `x``), the message cut to 240 characters: the planner's [`planner::params::from_json`],
/// which the fuzz target runs too.
pub(crate) fn from_json<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    planner::params::from_json(bytes)
        .map_err(|e| planner::display::excerpt(&e.to_string(), MAX_MESSAGE_CHARS))
}

#[cfg(test)]
mod tests {
    use planner::gripper::GripperParams;
    use planner::mesh::Units;
    use planner::params::{Metric, ParamOverrides, PlanParams, Profile};

    use super::*;

    #[test]
    fn empty_object_is_the_defaults() {
        let p: ParamOverrides = from_json(b"{}").unwrap();
        assert_eq!(p.apply(), PlanParams::default());
    }

    #[test]
    fn every_field_maps_like_the_flags() {
        let json = br#"{"profile": "dnaas", "seed": 7, "units": "mm",
            "gripper": {"width": 0.08, "finger_length": 0.06, "fingertip_thickness": 0.005,
                        "fingertip_width": 0.02, "offset": 0.002},
            "friction": 0.8, "metric": "force-closure", "grasps": 12, "samples": 4,
            "com": [0.1, 0.2, 0.3]}"#;
        let p = from_json::<ParamOverrides>(json).unwrap().apply();
        assert_eq!(p.profile, Profile::Dnaas);
        assert_eq!(p.seed, 7);
        assert_eq!(p.units, Units::Mm);
        assert_eq!(
            p.gripper,
            GripperParams {
                width: 0.08,
                finger_length: 0.06,
                fingertip_thickness: 0.005,
                fingertip_width: 0.02,
                offset: 0.002
            }
        );
        assert_eq!(p.friction, 0.8);
        assert_eq!(p.metric, Metric::ForceClosure);
        assert_eq!((p.grasps, p.samples), (12, 4));
        assert_eq!(p.com, Some([0.1, 0.2, 0.3]));
    }

    #[test]
    fn unknown_fields_are_named_with_their_path() {
        let e = from_json::<ParamOverrides>(br#"{"seeed": 1}"#).unwrap_err();
        assert!(e.contains("seeed"), "{e}");
        let e = from_json::<ParamOverrides>(br#"{"gripper": {"widht": 1}}"#).unwrap_err();
        assert!(e.contains("gripper") && e.contains("widht"), "{e}");
        let e = from_json::<ParamOverrides>(br#"{"metric": "best"}"#).unwrap_err();
        assert!(e.contains("metric") && e.contains("best"), "{e}");
    }
}

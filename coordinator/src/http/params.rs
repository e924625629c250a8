//! The JSON params object of DESIGN.md §6 (`{profile, seed, units, gripper: {width,
//! finger_length, fingertip_thickness, fingertip_width, offset}, friction, metric, grasps,
//! samples, com}`, every field optional, unknown fields refused) and its mapping onto
//! [`PlanParams`], the same as the client's flags: a missing field takes the default.

use planner::gripper::GripperParams;
use planner::mesh::Units;
use planner::params::{Metric, PlanParams, Profile};
use serde::Deserialize;

/// Planning parameters as sent over HTTP (metres, radians).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ParamsJson {
    profile: Option<Profile>,
    seed: Option<u64>,
    units: Option<Units>,
    gripper: Option<GripperJson>,
    friction: Option<f64>,
    metric: Option<Metric>,
    grasps: Option<usize>,
    samples: Option<usize>,
    com: Option<[f64; 3]>,
}

/// Gripper dimensions as sent over HTTP (also the query of `GET /api/v1/gripper`).
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct GripperJson {
    width: Option<f64>,
    finger_length: Option<f64>,
    fingertip_thickness: Option<f64>,
    fingertip_width: Option<f64>,
    offset: Option<f64>,
}

impl GripperJson {
    /// The effective gripper (defaults for every missing field).
    pub(crate) fn to_gripper(self) -> GripperParams {
        let g = GripperParams::default();
        GripperParams {
            width: self.width.unwrap_or(g.width),
            finger_length: self.finger_length.unwrap_or(g.finger_length),
            fingertip_thickness: self.fingertip_thickness.unwrap_or(g.fingertip_thickness),
            fingertip_width: self.fingertip_width.unwrap_or(g.fingertip_width),
            offset: self.offset.unwrap_or(g.offset),
        }
    }
}

impl ParamsJson {
    /// The effective parameters (not yet validated).
    pub(crate) fn to_params(&self) -> PlanParams {
        let d = PlanParams::default();
        PlanParams {
            profile: self.profile.unwrap_or(d.profile),
            seed: self.seed.unwrap_or(d.seed),
            units: self.units.unwrap_or(d.units),
            gripper: self.gripper.unwrap_or_default().to_gripper(),
            friction: self.friction.unwrap_or(d.friction),
            metric: self.metric.unwrap_or(d.metric),
            grasps: self.grasps.unwrap_or(d.grasps),
            samples: self.samples.unwrap_or(d.samples),
            com: self.com,
        }
    }
}

/// Parses JSON naming the path of a bad or unknown field (`params.gripper: unknown field
/// `x``).
pub(crate) fn from_json<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        if path == "." || path.is_empty() {
            e.into_inner().to_string()
        } else {
            format!("{path}: {}", e.into_inner())
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_object_is_the_defaults() {
        let p: ParamsJson = from_json(b"{}").unwrap();
        assert_eq!(p.to_params(), PlanParams::default());
    }

    #[test]
    fn every_field_maps_like_the_flags() {
        let json = br#"{"profile": "dnaas", "seed": 7, "units": "mm",
            "gripper": {"width": 0.08, "finger_length": 0.06, "fingertip_thickness": 0.005,
                        "fingertip_width": 0.02, "offset": 0.002},
            "friction": 0.8, "metric": "force-closure", "grasps": 12, "samples": 4,
            "com": [0.1, 0.2, 0.3]}"#;
        let p = from_json::<ParamsJson>(json).unwrap().to_params();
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
        let e = from_json::<ParamsJson>(br#"{"seeed": 1}"#).unwrap_err();
        assert!(e.contains("seeed"), "{e}");
        let e = from_json::<ParamsJson>(br#"{"gripper": {"widht": 1}}"#).unwrap_err();
        assert!(e.contains("gripper") && e.contains("widht"), "{e}");
        let e = from_json::<ParamsJson>(br#"{"metric": "best"}"#).unwrap_err();
        assert!(e.contains("metric") && e.contains("best"), "{e}");
    }
}

//! Request parameters: what the user sets ([`PlanParams`]), validated once, and the
//! per-profile algorithm settings derived from it ([`Settings`]).
//!
//! Units are metres and radians. Every field of [`PlanParams`] is part of the params hash.

use serde::{Deserialize, Serialize};

use crate::gripper::GripperParams;
use crate::gripper_presets::Preset;
use crate::mesh::Units;
use crate::quality::TangentRule;

/// Which algorithm family to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// Reproduces the DNaaS service (per-hull-triangle poses, COM at the file origin, ...).
    Dnaas,
    /// Ours: merged facets, true COM, solid-angle cone sampling, swept collision, perturbed
    /// grasps checked for penetration.
    #[default]
    Default,
}

/// The grasp quality metric.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Metric {
    /// Binary antipodal force closure (robust: probability of force closure).
    ForceClosure,
    /// Ferrari-Canny L1 epsilon with soft fingers (robust: expected epsilon).
    #[default]
    Epsilon,
}

/// The effective parameters of one planning request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanParams {
    /// Algorithm profile.
    pub profile: Profile,
    /// Seed of every random draw.
    pub seed: u64,
    /// Units of the input file's coordinates.
    pub units: Units,
    /// Gripper geometry.
    pub gripper: GripperParams,
    /// Coulomb friction coefficient (default 0.5).
    pub friction: f64,
    /// Quality metric.
    pub metric: Metric,
    /// Target number of grasps (default 100).
    pub grasps: usize,
    /// Monte-Carlo sample cap per grasp (default 10).
    pub samples: usize,
    /// Centre of mass override, in the mesh frame after unit scaling.
    pub com: Option<[f64; 3]>,
}

impl Default for PlanParams {
    fn default() -> Self {
        PlanParams {
            profile: Profile::Default,
            seed: 0,
            units: Units::M,
            gripper: GripperParams::default(),
            friction: 0.5,
            metric: Metric::Epsilon,
            grasps: 100,
            samples: 10,
            com: None,
        }
    }
}

/// Parameters as a user gives them: every field optional, a missing one takes the default
/// of [`PlanParams`]. The client's flags and the HTTP params object both map through it, so
/// they cannot disagree; unknown fields are refused when deserialised.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamOverrides {
    /// Algorithm profile.
    pub profile: Option<Profile>,
    /// Request seed.
    pub seed: Option<u64>,
    /// Units of the mesh file.
    pub units: Option<Units>,
    /// Gripper dimensions.
    pub gripper: Option<GripperOverrides>,
    /// Coulomb friction coefficient.
    pub friction: Option<f64>,
    /// Quality metric.
    pub metric: Option<Metric>,
    /// Target grasp count.
    pub grasps: Option<usize>,
    /// Monte-Carlo cap per grasp.
    pub samples: Option<usize>,
    /// Centre of mass override, m.
    pub com: Option<[f64; 3]>,
}

/// Gripper dimensions as a user gives them (metres), every field optional: a preset's
/// numbers (or the defaults) with any field given overriding them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperOverrides {
    /// A named gripper to start from instead of the defaults.
    pub preset: Option<Preset>,
    /// Maximum opening.
    pub width: Option<f64>,
    /// Finger length.
    pub finger_length: Option<f64>,
    /// Fingertip thickness along the closing axis.
    pub fingertip_thickness: Option<f64>,
    /// Fingertip width across the closing axis.
    pub fingertip_width: Option<f64>,
    /// How far the fingertips reach past the grasp axis.
    pub offset: Option<f64>,
}

impl GripperOverrides {
    /// The effective gripper: the preset's numbers (or the defaults) for every missing field.
    pub fn apply(self) -> GripperParams {
        let g = self.preset.map(|p| p.info().params).unwrap_or_default();
        GripperParams {
            width: self.width.unwrap_or(g.width),
            finger_length: self.finger_length.unwrap_or(g.finger_length),
            fingertip_thickness: self.fingertip_thickness.unwrap_or(g.fingertip_thickness),
            fingertip_width: self.fingertip_width.unwrap_or(g.fingertip_width),
            offset: self.offset.unwrap_or(g.offset),
        }
    }
}

impl ParamOverrides {
    /// The effective parameters (not yet validated: see [`PlanParams::validate`]).
    pub fn apply(&self) -> PlanParams {
        let d = PlanParams::default();
        PlanParams {
            profile: self.profile.unwrap_or(d.profile),
            seed: self.seed.unwrap_or(d.seed),
            units: self.units.unwrap_or(d.units),
            gripper: self.gripper.unwrap_or_default().apply(),
            friction: self.friction.unwrap_or(d.friction),
            metric: self.metric.unwrap_or(d.metric),
            grasps: self.grasps.unwrap_or(d.grasps),
            samples: self.samples.unwrap_or(d.samples),
            com: self.com,
        }
    }
}

/// JSON that is not a valid params object (or request carrying one): the path of the bad
/// field and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}{message}", if path.is_empty() { String::new() } else { format!("{path}: ") })]
pub struct JsonError {
    /// Dotted path of the offending field (`gripper.width`), empty at the top level.
    pub path: String,
    /// What is wrong (serde_json's words).
    pub message: String,
}

/// Parses JSON (a params object, or a request that carries one) naming the path of a bad or
/// unknown field (`params.gripper: unknown field `x``). The HTTP API reads its bodies with it.
pub fn from_json<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, JsonError> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let path = if path == "." { String::new() } else { path };
        JsonError { path, message: e.into_inner().to_string() }
    })
}

/// A parameter outside its documented range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A numeric parameter is NaN, infinite or outside its range.
    #[error("{name} = {} is out of range: expected {range}", crate::display::Num(*.value))]
    OutOfRange {
        /// Parameter name as on the command line.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// The accepted range, in words.
        range: &'static str,
    },
}

fn check(
    name: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    range: &'static str,
) -> Result<(), ParamError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(ParamError::OutOfRange { name, value, range })
    }
}

/// Largest accepted target grasp count.
pub const MAX_GRASPS: usize = 2_000;
/// Largest accepted Monte-Carlo sample cap.
pub const MAX_SAMPLES: usize = 1_000;

impl PlanParams {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), ParamError> {
        let g = &self.gripper;
        check("gripper-width", g.width, 1e-3, 1.0, "[0.001, 1] m")?;
        check("finger-length", g.finger_length, 1e-3, 1.0, "[0.001, 1] m")?;
        check("fingertip-thickness", g.fingertip_thickness, 1e-4, 0.2, "[0.0001, 0.2] m")?;
        check("fingertip-width", g.fingertip_width, 1e-4, 0.2, "[0.0001, 0.2] m")?;
        check("gripper-offset", g.offset, 0.0, g.finger_length, "[0, finger-length] m")?;
        check("friction", self.friction, 1e-3, 10.0, "[0.001, 10]")?;
        check("grasps", self.grasps as f64, 1.0, MAX_GRASPS as f64, "1..=2000")?;
        check("samples", self.samples as f64, 1.0, MAX_SAMPLES as f64, "1..=1000")?;
        if let Some(c) = self.com {
            for v in c {
                check("com", v, -1e3, 1e3, "finite, |x| <= 1000 m")?;
            }
        }
        Ok(())
    }

    /// The algorithm settings of this request's profile.
    pub fn settings(&self) -> Settings {
        Settings::for_profile(self.profile)
    }
}

/// How stable poses are enumerated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseMode {
    /// meshpy / DNaaS: one candidate per convex-hull triangle.
    PerTriangle,
    /// Coplanar hull triangles merged into facets; near-identical resting poses merged.
    MergedFacets,
}

/// Where the centre of mass comes from when the user gives none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ComMode {
    /// The origin of the mesh file.
    FileOrigin,
    /// Uniform density when closed, bounding-box centre otherwise.
    Computed,
    /// DNaaS's processing (reference §2.1 step 5): uniform density when closed; open, the
    /// centroid of the faces' cones to the file origin (trimesh's `center_mass`), or the
    /// bounding-box centre when those cancel. DNaaS then moved the mesh so that this point
    /// is the origin; the planner keeps the file's frame and reports the point as the grasp
    /// set's `mesh.center_of_mass`, so DNaaS's coordinates are ours minus it.
    Dnaas,
}

/// How directions inside the friction cone are drawn by the sampler.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ConeSampling {
    /// Dex-Net: radius `r ~ U(0, μ)` in the tangent plane (not uniform over the cone).
    Radial,
    /// Uniform in solid angle over the cone.
    SolidAngle,
}

/// How the sampler finds the second contact of a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ContactSearch {
    /// The farthest surface hit within the opening along the sampled direction, with that
    /// face's normal (contacts exactly on the surface, thin walls included).
    FarthestHit,
    /// DNaaS: every hit along both half-lines snapped to the nearest of the round's evenly
    /// spread samples (reference §6.3); rejects walls thinner than the sample spacing.
    SnapToSamples,
}

/// How the approach path of the open gripper is checked.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SweepMode {
    /// DNaaS: the gripper at discrete steps of `step` metres along the approach.
    Discrete {
        /// Step length (DNaaS 0.005).
        step: f64,
    },
    /// Each convex part swept along the approach segment (its exact swept volume).
    Exact,
}

/// Per-profile algorithm settings (not user-facing flags; fixed by the profile).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Stable-pose enumeration.
    pub pose_mode: PoseMode,
    /// Poses at or below this probability are dropped (DNaaS 0.01).
    pub min_pose_probability: f64,
    /// Centre of mass source.
    pub com_mode: ComMode,
    /// Friction-cone facets for the wrench set (DNaaS 3).
    pub cone_faces: usize,
    /// Soft-finger contact radius in metres (DNaaS: the gripper's finger radius 0.01).
    pub finger_radius: f64,
    /// Torque scaling of the wrench set (DNaaS 100).
    pub torque_scaling: f64,
    /// Origin farther than this from conv(W) means no closure (Dex-Net 1e-3).
    pub wrench_norm_thresh: f64,
    /// Surface points sampled per round (DNaaS 5000).
    pub surface_points: usize,
    /// Cone directions tried per surface point (DNaaS 2).
    pub samples_per_point: usize,
    /// Friction coefficient of the sampler's antipodality test, first round (DNaaS 0.2).
    pub sampling_friction: f64,
    /// Added to the sampling friction each further round (DNaaS 0.1).
    pub sampling_friction_increment: f64,
    /// Sampling rounds at most (DNaaS allows 10).
    pub max_sampling_rounds: u32,
    /// Cone direction law (of the farthest-hit sampler; the snapping one is DNaaS's radial).
    pub cone_sampling: ConeSampling,
    /// How the second contact is found.
    pub contact_search: ContactSearch,
    /// Tangent frame of the friction cones (DNaaS: SVD; default: aligned with `x`).
    pub tangents: TangentRule,
    /// Whether a jaw's contact normal is turned to oppose the jaw when the jaw meets a face
    /// from behind (DNaaS: yes; default: no, such a contact slips). See `contacts`.
    pub contact_normals_face_jaws: bool,
    /// Coverage pruning: minimum grasp distance (DNaaS 0.0025).
    pub grasp_dist_thresh: f64,
    /// Coverage pruning: weight of the axis angle (DNaaS 0.005).
    pub grasp_dist_alpha: f64,
    /// Candidates kept for collision checking, as a multiple of the target (DNaaS 1).
    pub candidate_multiplier: usize,
    /// Approach angles tried about the grasp axis (DNaaS 100).
    pub approach_angles: usize,
    /// Length of the approach path in metres (DNaaS 0.1).
    pub approach_distance: f64,
    /// Approach path check.
    pub sweep: SweepMode,
    /// Crane grasps: largest angle between grasp axis and table plane, radians (DNaaS 10°).
    pub crane_tolerance: f64,
    /// Crane grasps: approach offsets tried about the aligned angle, radians (DNaaS ±10°, 5).
    pub crane_offsets: Vec<f64>,
    /// Crane grasps: table alignment grid size (DNaaS 64).
    pub crane_alignment_steps: usize,
    /// Table lowered by this much below the resting plane, metres (DNaaS 0.005).
    pub table_offset: f64,
    /// Monte-Carlo perturbation law.
    pub robust: RobustSettings,
}

/// Monte-Carlo perturbations and the stopping rule (reference §11).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustSettings {
    /// Std of the grasp centre, metres, per axis (DNaaS 0.0025).
    pub sigma_grasp_translation: f64,
    /// Std of the grasp axis rotation, radians, per axis (DNaaS 0.01).
    pub sigma_grasp_rotation: f64,
    /// Std of the approach angle, radians (DNaaS passes σ² = 1e-4).
    pub sigma_grasp_approach: f64,
    /// Std of the object translation, metres (DNaaS 0.001).
    pub sigma_object_translation: f64,
    /// Std of the object rotation, radians (DNaaS 0.01).
    pub sigma_object_rotation: f64,
    /// Std of the centre of mass, metres (DNaaS 0.01).
    pub sigma_object_com: f64,
    /// Variance of the friction coefficient (DNaaS 0.001).
    pub friction_variance: f64,
    /// Variance of the torque scaling (DNaaS 0.001).
    pub torque_scaling_variance: f64,
    /// Object perturbations shared by all grasps (common random numbers; DNaaS 10).
    pub object_samples: usize,
    /// Whether the stopping rule runs (DNaaS: no, every grasp takes the sample cap).
    pub early_stopping: bool,
    /// Samples before the stopping rule may fire.
    pub min_samples: usize,
    /// One-sided 95 % normal quantile of the upper confidence bound.
    pub ucb_z: f64,
    /// Stop when the upper bound is below this (epsilon units).
    pub epsilon_threshold: f64,
    /// Stop when the upper bound is below this (force-closure probability).
    pub force_closure_threshold: f64,
    /// Score 0 a perturbed grasp whose open gripper penetrates the object (DNaaS: no).
    pub check_perturbed_collision: bool,
}

impl Settings {
    /// The settings of `profile`.
    pub fn for_profile(profile: Profile) -> Settings {
        let robust = RobustSettings {
            sigma_grasp_translation: 0.0025,
            sigma_grasp_rotation: 0.01,
            sigma_grasp_approach: 1e-4,
            sigma_object_translation: 0.001,
            sigma_object_rotation: 0.01,
            sigma_object_com: 0.01,
            friction_variance: 0.001,
            torque_scaling_variance: 0.001,
            object_samples: 10,
            early_stopping: false,
            min_samples: 3,
            ucb_z: 1.645,
            epsilon_threshold: 0.002,
            force_closure_threshold: 0.5,
            check_perturbed_collision: false,
        };
        let dnaas = Settings {
            pose_mode: PoseMode::PerTriangle,
            min_pose_probability: 0.01,
            com_mode: ComMode::Dnaas,
            cone_faces: 3,
            finger_radius: 0.01,
            torque_scaling: 100.0,
            wrench_norm_thresh: 1e-3,
            surface_points: 5000,
            samples_per_point: 2,
            sampling_friction: 0.2,
            sampling_friction_increment: 0.1,
            max_sampling_rounds: 10,
            cone_sampling: ConeSampling::Radial,
            contact_search: ContactSearch::SnapToSamples,
            tangents: TangentRule::Svd,
            contact_normals_face_jaws: true,
            grasp_dist_thresh: 0.0025,
            grasp_dist_alpha: 0.005,
            candidate_multiplier: 1,
            approach_angles: 100,
            approach_distance: 0.1,
            sweep: SweepMode::Discrete { step: 0.005 },
            crane_tolerance: 10f64.to_radians(),
            crane_offsets: [-10.0f64, -5.0, 0.0, 5.0, 10.0]
                .iter()
                .map(|d| d.to_radians())
                .collect(),
            crane_alignment_steps: 64,
            table_offset: 0.005,
            robust,
        };
        match profile {
            Profile::Dnaas => dnaas,
            Profile::Default => Settings {
                pose_mode: PoseMode::MergedFacets,
                com_mode: ComMode::Computed,
                cone_faces: 4,
                cone_sampling: ConeSampling::SolidAngle,
                contact_search: ContactSearch::FarthestHit,
                tangents: TangentRule::AlignX,
                contact_normals_face_jaws: false,
                candidate_multiplier: 2,
                sweep: SweepMode::Exact,
                robust: RobustSettings {
                    check_perturbed_collision: true,
                    early_stopping: true,
                    ..dnaas.robust.clone()
                },
                ..dnaas
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_bad_values_are_named() {
        assert_eq!(PlanParams::default().validate(), Ok(()));
        let mut p = PlanParams::default();
        p.gripper.width = f64::NAN;
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("gripper-width"), "{e}");
        let p = PlanParams { friction: -1.0, ..PlanParams::default() };
        assert!(p.validate().unwrap_err().to_string().contains("friction"));
        let p = PlanParams { grasps: 0, ..PlanParams::default() };
        assert!(p.validate().unwrap_err().to_string().contains("grasps"));
    }

    #[test]
    fn params_json_uses_snake_case_and_rejects_unknown_fields() {
        let p: PlanParams = serde_json::from_str(
            r#"{"profile":"dnaas","gripper":{"width":0.06},"metric":"force-closure"}"#,
        )
        .unwrap();
        assert_eq!(p.profile, Profile::Dnaas);
        assert_eq!(p.gripper.width, 0.06);
        assert_eq!(p.gripper.finger_length, 0.05);
        assert_eq!(p.metric, Metric::ForceClosure);
        assert!(serde_json::from_str::<PlanParams>(r#"{"colour":"red"}"#).is_err());
        assert!(serde_json::from_str::<PlanParams>(r#"{"profile":"fast"}"#).is_err());
    }
}

//! Robust grasp quality: Monte-Carlo expected quality under perturbations of the object pose,
//! the gripper pose and the friction coefficient (reference §11), with the sequential
//! stopping rule of the DNaaS paper where the profile enables it (`default`): stop a grasp once
//! the one-sided 95 % upper confidence bound of its mean falls below a threshold, or at the
//! sample cap. The `dnaas` profile runs every grasp to the cap, as DNaaS did.
//!
//! Randomness: the object perturbations are common to all grasps (Dex-Net preallocates 10
//! and cycles through them); grasp and parameter perturbations come from a stream per grasp
//! id. Results therefore depend only on (seed, grasp id), never on the chunking.

use nalgebra::Rotation3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::collision::gripper_is_free;
use crate::contacts::close_jaws;
use crate::gripper::GripperModel;
use crate::math::{Point3, Vec3};
use crate::object::ObjectModel;
use crate::params::{Metric, PlanParams, Settings};
use crate::quality::{QualityConfig, ferrari_canny_l1, force_closure};
use crate::seed::{Stage, rng_for};

/// Monte-Carlo estimate of one grasp's quality.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobustQuality {
    /// Metric that was averaged.
    pub metric: Metric,
    /// Sample mean.
    pub mean: f64,
    /// Sample standard deviation (unbiased; 0 for one sample).
    pub std: f64,
    /// Samples drawn.
    pub samples: u32,
    /// Two-sided 95 % confidence interval of the mean (normal for epsilon, Wilson for
    /// force closure), clipped to the metric's range.
    pub ci95: [f64; 2],
    /// Stopped by the upper-confidence-bound rule before the cap.
    pub early_stop: bool,
}

/// One shared perturbation of the object: `x ↦ R x + t`, with its centre of mass displaced.
#[derive(Debug, Clone, Copy)]
struct ObjectSample {
    rotation: Rotation3<f64>,
    translation: Vec3,
    com_offset: Vec3,
}

fn gaussian3(rng: &mut ChaCha8Rng, sigma: f64) -> Vec3 {
    Vec3::new(
        rng.sample::<f64, _>(StandardNormal),
        rng.sample::<f64, _>(StandardNormal),
        rng.sample::<f64, _>(StandardNormal),
    ) * sigma
}

fn object_samples(params: &PlanParams, settings: &Settings) -> Vec<ObjectSample> {
    let r = &settings.robust;
    (0..r.object_samples.max(1))
        .map(|k| {
            let mut rng = rng_for(params.seed, Stage::RobustObject, 0, k as u64);
            ObjectSample {
                rotation: Rotation3::new(gaussian3(&mut rng, r.sigma_object_rotation)),
                translation: gaussian3(&mut rng, r.sigma_object_translation),
                com_offset: gaussian3(&mut rng, r.sigma_object_com),
            }
        })
        .collect()
}

/// A grasp to evaluate: its id (the seed stream), centre, unit axis and approach angle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobustInput {
    /// Grasp id.
    pub id: u32,
    /// Grasp centre.
    pub center: Point3,
    /// Unit grasp axis.
    pub axis: Vec3,
    /// Collision-free approach angle found by the collide stage.
    pub approach_angle: f64,
}

/// Everything the robust stage needs besides the grasps.
pub struct RobustContext<'a> {
    /// The object.
    pub object: &'a ObjectModel,
    /// The gripper.
    pub gripper: &'a GripperModel,
    /// Effective centre of mass.
    pub com: Point3,
    /// Request parameters.
    pub params: &'a PlanParams,
    /// Profile settings.
    pub settings: &'a Settings,
}

/// Evaluates `grasps` in order; the output is parallel to the input.
pub fn robust_chunk(ctx: &RobustContext<'_>, grasps: &[RobustInput]) -> Vec<RobustQuality> {
    let objects = object_samples(ctx.params, ctx.settings);
    grasps.iter().map(|g| robust_one(ctx, &objects, g)).collect()
}

fn robust_one(ctx: &RobustContext<'_>, objects: &[ObjectSample], g: &RobustInput) -> RobustQuality {
    let p = ctx.params;
    let s = ctx.settings;
    let r = &s.robust;
    let cap = p.samples.max(1);
    let mut rng = rng_for(p.seed, Stage::RobustGrasp, 0, g.id as u64);
    let (mut n, mut mean, mut m2) = (0usize, 0.0f64, 0.0f64);
    let mut early_stop = false;
    for k in 0..cap {
        // Gripper pose perturbation, in the world frame.
        let center = g.center + gaussian3(&mut rng, r.sigma_grasp_translation);
        let axis =
            (Rotation3::new(gaussian3(&mut rng, r.sigma_grasp_rotation)) * g.axis).normalize();
        let theta =
            g.approach_angle + rng.sample::<f64, _>(StandardNormal) * r.sigma_grasp_approach;
        let friction = (p.friction
            + rng.sample::<f64, _>(StandardNormal) * r.friction_variance.sqrt())
        .max(0.0);
        let torque_scaling = (s.torque_scaling
            + rng.sample::<f64, _>(StandardNormal) * r.torque_scaling_variance.sqrt())
        .max(0.0);
        // Express the perturbed gripper in the perturbed object's frame: x = Rᵀ(x' − t).
        let o = &objects[k % objects.len()];
        let inv = o.rotation.inverse();
        let center = Point3::from(inv * (center.coords - o.translation));
        let axis = inv * axis;
        let com = ctx.com + o.com_offset;
        let q = sample_quality(ctx, &center, &axis, theta, &com, friction, torque_scaling);
        // Welford update.
        n += 1;
        let delta = q - mean;
        mean += delta / n as f64;
        m2 += delta * (q - mean);
        if r.early_stopping && n >= r.min_samples && n < cap {
            let var = if n > 1 { m2 / (n - 1) as f64 } else { 0.0 };
            let stop = match p.metric {
                Metric::Epsilon => mean + r.ucb_z * (var / n as f64).sqrt() < r.epsilon_threshold,
                Metric::ForceClosure => wilson(mean, n, r.ucb_z)[1] < r.force_closure_threshold,
            };
            if stop {
                early_stop = true;
                break;
            }
        }
    }
    let var = if n > 1 { m2 / (n - 1) as f64 } else { 0.0 };
    let std = var.max(0.0).sqrt();
    let ci95 = match p.metric {
        Metric::Epsilon => {
            let h = 1.96 * std / (n as f64).sqrt();
            [(mean - h).max(0.0), mean + h]
        }
        Metric::ForceClosure => wilson(mean, n, 1.96),
    };
    RobustQuality { metric: p.metric, mean, std, samples: n as u32, ci95, early_stop }
}

#[allow(clippy::too_many_arguments)]
fn sample_quality(
    ctx: &RobustContext<'_>,
    center: &Point3,
    axis: &Vec3,
    theta: f64,
    com: &Point3,
    friction: f64,
    torque_scaling: f64,
) -> f64 {
    let s = ctx.settings;
    // The perturbed open gripper is checked at its final pose (not the approach path).
    if s.robust.check_perturbed_collision
        && !gripper_is_free(ctx.object, ctx.gripper, center, axis, theta)
    {
        return 0.0;
    }
    let width = ctx.params.gripper.width;
    let Some(contacts) = close_jaws(ctx.object, center, axis, width, s.contact_normals_face_jaws)
    else {
        return 0.0;
    };
    match ctx.params.metric {
        Metric::ForceClosure => {
            if force_closure(&contacts[0], &contacts[1], friction) {
                1.0
            } else {
                0.0
            }
        }
        Metric::Epsilon => {
            let cfg = QualityConfig {
                friction,
                cone_faces: s.cone_faces,
                soft_fingers: true,
                finger_radius: s.finger_radius,
                torque_scaling,
                wrench_norm_thresh: s.wrench_norm_thresh,
                tangents: s.tangents,
            };
            ferrari_canny_l1(&contacts, com, &cfg)
        }
    }
}

/// Wilson score interval `[lo, hi]` of a proportion `p` over `n` trials at quantile `z`.
pub fn wilson(p: f64, n: usize, z: f64) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let n = n as f64;
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).max(0.0).sqrt() / denom;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_bounds_bracket_the_proportion() {
        let [lo, hi] = wilson(0.0, 3, 1.645);
        assert_eq!(lo, 0.0);
        assert!(hi > 0.2 && hi < 0.5, "{hi}");
        let [lo, hi] = wilson(1.0, 10, 1.96);
        assert!(lo > 0.6 && hi == 1.0);
        let [lo, hi] = wilson(0.5, 100, 1.96);
        assert!((lo - 0.4038).abs() < 1e-3 && (hi - 0.5962).abs() < 1e-3);
    }
}

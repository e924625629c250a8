//! Stable resting poses of a rigid object dropped on a table, with their probabilities
//! (quasi-static toppling on the convex hull, Goldberg et al. 1999; reference §3).
//!
//! Two modes ([`PoseMode`]):
//! - [`PoseMode::PerTriangle`] (`dnaas` profile, [`per_triangle`]): meshpy's algorithm exactly
//!   as DNaaS ran it, one candidate per hull triangle, so a box face split in two gives two
//!   poses of half the probability and a fine sphere gives none above the threshold.
//! - [`PoseMode::MergedFacets`] (`default` profile, [`merged`]): coplanar hull triangles are
//!   merged into polygonal facets before toppling, then resting poses whose up vectors are
//!   within [`merged::CLUSTER_ANGLE_DEG`] of a more probable one are folded into it; when the
//!   threshold would drop every pose, the most probable few are kept and flagged.
//!
//! Layout: [`prior`] (solid angles), [`basis`] (pose rotation and translation),
//! [`per_triangle`], [`merged`]; this file holds the output types and the entry points.

pub mod basis;
pub mod merged;
pub mod per_triangle;
pub mod prior;

use serde::{Deserialize, Serialize};

use crate::hull3::Hull;
use crate::math::{Mat3, Point3, Vec3};
pub use crate::params::PoseMode;

/// One resting pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StablePose {
    /// Probability of coming to rest in this pose from a uniformly random drop
    /// (not renormalised after thresholding).
    pub probability: f64,
    /// Object -> table rotation; rows are the table x, y, z axes in object coordinates,
    /// row 2 = `up`. Serialised as three rows.
    #[serde(with = "rows")]
    pub rotation: Mat3,
    /// `(0, 0, z)`: after `rotation`, puts the resting plane (the lowest vertex) at z = 0.
    #[serde(with = "triple")]
    pub translation: Vec3,
    /// Unit table normal in object coordinates (pointing from the table into the object).
    #[serde(with = "triple")]
    pub up: Vec3,
    /// Hull triangles (ids into [`Hull::triangles`], ascending) of the resting face.
    pub facet: Vec<u32>,
}

/// The poses of one object, with what thresholding removed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseSet {
    /// Poses, most probable first (ties: lower first facet triangle id first).
    pub poses: Vec<StablePose>,
    /// Resting poses found before thresholding (sinks; clusters in `MergedFacets`).
    pub candidates: usize,
    /// Total probability of the candidates that were not returned.
    pub dropped_probability: f64,
    /// `MergedFacets` only: every candidate was at or below `min_prob`, so the
    /// [`merged::FALLBACK_POSES`] most probable were returned anyway.
    pub kept_below_threshold: bool,
}

/// [`stable_pose_set`] without the bookkeeping: the poses only.
pub fn stable_poses(
    points: &[Point3],
    hull: &Hull,
    com: &Point3,
    mode: PoseMode,
    min_prob: f64,
) -> Vec<StablePose> {
    stable_pose_set(points, hull, com, mode, min_prob).poses
}

/// Stable poses of the object with vertices `points`, convex hull `hull` (of `points`) and
/// centre of mass `com`, keeping poses with probability `> min_prob`.
///
/// `com` should lie inside the hull; outside it the priors are still the unsigned solid
/// angles and the result has no physical meaning.
pub fn stable_pose_set(
    points: &[Point3],
    hull: &Hull,
    com: &Point3,
    mode: PoseMode,
    min_prob: f64,
) -> PoseSet {
    let ctx = Context::new(points, hull, com);
    let mut set = match mode {
        PoseMode::PerTriangle => per_triangle::poses(&ctx, min_prob),
        PoseMode::MergedFacets => merged::poses(&ctx, min_prob),
    };
    set.poses.sort_by(|a, b| {
        b.probability.total_cmp(&a.probability).then_with(|| a.facet.first().cmp(&b.facet.first()))
    });
    set
}

/// Shared geometry of one call.
pub(crate) struct Context<'a> {
    pub(crate) points: &'a [Point3],
    pub(crate) hull: &'a Hull,
    pub(crate) com: Point3,
    /// Hull vertex positions (PCA and translation input).
    pub(crate) hull_points: Vec<Point3>,
    /// Largest distance from the COM to a hull vertex (length scale of tolerances).
    pub(crate) radius: f64,
}

impl<'a> Context<'a> {
    fn new(points: &'a [Point3], hull: &'a Hull, com: &Point3) -> Context<'a> {
        let hull_points: Vec<Point3> =
            hull.vertices.iter().filter_map(|&i| points.get(i as usize).copied()).collect();
        let radius = hull_points.iter().map(|p| (p - com).norm()).fold(0.0, f64::max);
        Context { points, hull, com: *com, hull_points, radius }
    }

    /// Corner positions of hull triangle `t`.
    pub(crate) fn corners(&self, t: usize) -> [Point3; 3] {
        self.hull.triangles[t].map(|i| self.points[i as usize])
    }

    /// The pose resting with unit `up`, on `facet`.
    pub(crate) fn pose(&self, probability: f64, up: Vec3, facet: Vec<u32>) -> StablePose {
        let rotation = basis::pose_rotation(&up, &self.hull_points);
        let translation = basis::table_translation(&rotation, &self.hull_points);
        StablePose { probability, rotation, translation, up, facet }
    }
}

/// Undirected edge key of hull vertices `a`, `b`.
#[inline]
pub(crate) fn edge_key(a: u32, b: u32) -> (u32, u32) {
    if a < b { (a, b) } else { (b, a) }
}

/// For every hull triangle and each of its edges `k` (corner k -> k+1), the other triangle on
/// that edge (the last one listed when more than two share it; `u32::MAX` if none).
pub(crate) fn neighbours(hull: &Hull) -> Vec<[u32; 3]> {
    // (edge key, triangle, slot), grouped by key after sorting.
    let mut edges: Vec<((u32, u32), u32, u8)> = Vec::with_capacity(hull.triangles.len() * 3);
    for (t, tri) in hull.triangles.iter().enumerate() {
        for k in 0..3 {
            edges.push((edge_key(tri[k], tri[(k + 1) % 3]), t as u32, k as u8));
        }
    }
    edges.sort_unstable();
    let mut out = vec![[u32::MAX; 3]; hull.triangles.len()];
    for group in edges.chunk_by(|a, b| a.0 == b.0) {
        for &(_, t, k) in group {
            if let Some(other) = group.iter().rev().find(|e| e.1 != t) {
                out[t as usize][k as usize] = other.1;
            }
        }
    }
    out
}

/// Serde as three rows of three numbers.
mod rows {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::math::Mat3;

    pub(super) fn serialize<S: Serializer>(m: &Mat3, s: S) -> Result<S::Ok, S::Error> {
        let r: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]));
        r.serialize(s)
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Mat3, D::Error> {
        let r = <[[f64; 3]; 3]>::deserialize(d)?;
        Ok(Mat3::from_fn(|i, j| r[i][j]))
    }
}

/// Serde as three numbers.
mod triple {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::math::Vec3;

    pub(super) fn serialize<S: Serializer>(v: &Vec3, s: S) -> Result<S::Ok, S::Error> {
        [v.x, v.y, v.z].serialize(s)
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
        let [x, y, z] = <[f64; 3]>::deserialize(d)?;
        Ok(Vec3::new(x, y, z))
    }
}

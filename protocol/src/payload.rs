//! The payloads of task specs and results, owned by the wire contract: plain arrays and
//! this crate's own enums, converted to and from the planner's types at the two ends (the
//! worker's compute, the coordinator's merge). A field added to a planner type, or another
//! serde layout of a nalgebra type, cannot reach the wire or the database without an edit
//! here, and the golden bytes (`tests/golden/messages.txt`) fail when one does.
//!
//! Each type encodes exactly as the planner type it mirrors did in format version 1, so the
//! task results stored by older builds read unchanged (`RECORD_VERSION` stays 1).

use planner::math::{Mat3, Point3, Vec3};
use serde::{Deserialize, Serialize};

/// A point or vector, `[x, y, z]`.
pub type V3 = [f64; 3];

/// A 3 × 3 matrix, rows.
pub type M3 = [[f64; 3]; 3];

fn v3(p: &Vec3) -> V3 {
    [p.x, p.y, p.z]
}

fn p3(p: &Point3) -> V3 {
    [p.x, p.y, p.z]
}

fn point(a: V3) -> Point3 {
    Point3::new(a[0], a[1], a[2])
}

fn vector(a: V3) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

fn m3(m: &Mat3) -> M3 {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

fn matrix(rows: M3) -> Mat3 {
    Mat3::from_fn(|i, j| rows[i][j])
}

/// An antipodal grasp in the mesh frame (`planner::grasp::Grasp`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Grasp {
    /// Midpoint of the two contacts.
    pub center: V3,
    /// Unit grasp axis, from contact 0 to contact 1.
    pub axis: V3,
    /// Maximum opening of the gripper used for this grasp (metres).
    pub width: f64,
    /// Contact points.
    pub contacts: [V3; 2],
    /// Outward unit surface normals at the contacts.
    pub normals: [V3; 2],
}

impl From<&planner::grasp::Grasp> for Grasp {
    fn from(g: &planner::grasp::Grasp) -> Grasp {
        Grasp {
            center: p3(&g.center),
            axis: v3(&g.axis),
            width: g.width,
            contacts: [p3(&g.contacts[0]), p3(&g.contacts[1])],
            normals: [v3(&g.normals[0]), v3(&g.normals[1])],
        }
    }
}

impl From<&Grasp> for planner::grasp::Grasp {
    fn from(g: &Grasp) -> planner::grasp::Grasp {
        planner::grasp::Grasp {
            center: point(g.center),
            axis: vector(g.axis),
            width: g.width,
            contacts: [point(g.contacts[0]), point(g.contacts[1])],
            normals: [vector(g.normals[0]), vector(g.normals[1])],
        }
    }
}

/// A sampled antipodal pair and where it came from (`planner::sample::Candidate`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Sampling round.
    pub round: u32,
    /// Surface point index within the round.
    pub point: u64,
    /// Direction index at that point.
    pub sub: u32,
    /// The grasp.
    pub grasp: Grasp,
}

impl From<&planner::sample::Candidate> for Candidate {
    fn from(c: &planner::sample::Candidate) -> Candidate {
        Candidate { round: c.round, point: c.point, sub: c.sub, grasp: (&c.grasp).into() }
    }
}

impl From<&Candidate> for planner::sample::Candidate {
    fn from(c: &Candidate) -> planner::sample::Candidate {
        planner::sample::Candidate {
            round: c.round,
            point: c.point,
            sub: c.sub,
            grasp: (&c.grasp).into(),
        }
    }
}

/// A stable pose (`planner::pipeline::PoseInfo`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Probability of resting in this pose.
    pub probability: f64,
    /// Rotation object → table frame, rows.
    pub rotation: M3,
    /// Translation after rotation (0, 0, z).
    pub translation: V3,
}

impl From<&planner::pipeline::PoseInfo> for Pose {
    fn from(p: &planner::pipeline::PoseInfo) -> Pose {
        Pose { probability: p.probability, rotation: p.rotation, translation: p.translation }
    }
}

impl From<&Pose> for planner::pipeline::PoseInfo {
    fn from(p: &Pose) -> planner::pipeline::PoseInfo {
        planner::pipeline::PoseInfo {
            probability: p.probability,
            rotation: p.rotation,
            translation: p.translation,
        }
    }
}

/// Collision outcome of one grasp (`planner::pipeline::CollideResult`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Collision {
    /// Index of the grasp in the candidate pool.
    pub pool_index: u32,
    /// First collision-free approach angle, if any.
    pub approach_angle: Option<f64>,
    /// `(pose index, aligned approach direction)` per pose this is a crane grasp of.
    pub crane: Vec<(u32, V3)>,
}

impl From<&planner::pipeline::CollideResult> for Collision {
    fn from(c: &planner::pipeline::CollideResult) -> Collision {
        Collision {
            pool_index: c.pool_index,
            approach_angle: c.approach_angle,
            crane: c.crane.clone(),
        }
    }
}

impl From<&Collision> for planner::pipeline::CollideResult {
    fn from(c: &Collision) -> planner::pipeline::CollideResult {
        planner::pipeline::CollideResult {
            pool_index: c.pool_index,
            approach_angle: c.approach_angle,
            crane: c.crane.clone(),
        }
    }
}

/// A grasp to evaluate (`planner::robust::RobustInput`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobustInput {
    /// Grasp id (the seed stream).
    pub id: u32,
    /// Grasp centre.
    pub center: V3,
    /// Unit grasp axis.
    pub axis: V3,
    /// Collision-free approach angle.
    pub approach_angle: f64,
}

impl From<&planner::robust::RobustInput> for RobustInput {
    fn from(r: &planner::robust::RobustInput) -> RobustInput {
        RobustInput {
            id: r.id,
            center: p3(&r.center),
            axis: v3(&r.axis),
            approach_angle: r.approach_angle,
        }
    }
}

impl From<&RobustInput> for planner::robust::RobustInput {
    fn from(r: &RobustInput) -> planner::robust::RobustInput {
        planner::robust::RobustInput {
            id: r.id,
            center: point(r.center),
            axis: vector(r.axis),
            approach_angle: r.approach_angle,
        }
    }
}

/// The quality metric (`planner::params::Metric`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Metric {
    /// Probability of force closure.
    ForceClosure,
    /// Expected Ferrari-Canny epsilon.
    Epsilon,
}

impl From<planner::params::Metric> for Metric {
    fn from(m: planner::params::Metric) -> Metric {
        match m {
            planner::params::Metric::ForceClosure => Metric::ForceClosure,
            planner::params::Metric::Epsilon => Metric::Epsilon,
        }
    }
}

impl From<Metric> for planner::params::Metric {
    fn from(m: Metric) -> planner::params::Metric {
        match m {
            Metric::ForceClosure => planner::params::Metric::ForceClosure,
            Metric::Epsilon => planner::params::Metric::Epsilon,
        }
    }
}

/// Monte-Carlo estimate of one grasp's quality (`planner::robust::RobustQuality`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quality {
    /// Metric averaged.
    pub metric: Metric,
    /// Sample mean.
    pub mean: f64,
    /// Sample standard deviation.
    pub std: f64,
    /// Samples drawn.
    pub samples: u32,
    /// 95 % confidence interval of the mean.
    pub ci95: [f64; 2],
    /// Stopped early by the upper-confidence-bound rule.
    pub early_stop: bool,
}

impl From<&planner::robust::RobustQuality> for Quality {
    fn from(q: &planner::robust::RobustQuality) -> Quality {
        Quality {
            metric: q.metric.into(),
            mean: q.mean,
            std: q.std,
            samples: q.samples,
            ci95: q.ci95,
            early_stop: q.early_stop,
        }
    }
}

impl From<&Quality> for planner::robust::RobustQuality {
    fn from(q: &Quality) -> planner::robust::RobustQuality {
        planner::robust::RobustQuality {
            metric: q.metric.into(),
            mean: q.mean,
            std: q.std,
            samples: q.samples,
            ci95: q.ci95,
            early_stop: q.early_stop,
        }
    }
}

/// Where a centre of mass came from (`planner::mass::ComSource`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ComSource {
    /// Uniform density over the enclosed volume.
    Volumetric,
    /// The bounding-box centre (open mesh).
    BoundingBoxCentre,
    /// Given by the user.
    User,
    /// The mesh file's origin.
    FileOrigin,
    /// Open mesh: the centroid of the faces' cones to the file origin (DNaaS).
    OpenCentroid,
}

impl From<planner::mass::ComSource> for ComSource {
    fn from(c: planner::mass::ComSource) -> ComSource {
        use planner::mass::ComSource as P;
        match c {
            P::Volumetric => ComSource::Volumetric,
            P::BoundingBoxCentre => ComSource::BoundingBoxCentre,
            P::User => ComSource::User,
            P::FileOrigin => ComSource::FileOrigin,
            P::OpenCentroid => ComSource::OpenCentroid,
        }
    }
}

impl From<ComSource> for planner::mass::ComSource {
    fn from(c: ComSource) -> planner::mass::ComSource {
        use planner::mass::ComSource as P;
        match c {
            ComSource::Volumetric => P::Volumetric,
            ComSource::BoundingBoxCentre => P::BoundingBoxCentre,
            ComSource::User => P::User,
            ComSource::FileOrigin => P::FileOrigin,
            ComSource::OpenCentroid => P::OpenCentroid,
        }
    }
}

/// Mass properties at unit density (`planner::mass::MassProperties`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mass {
    /// Enclosed volume (m³).
    pub volume: f64,
    /// Centre of mass.
    pub center_of_mass: V3,
    /// Where it came from.
    pub com_source: ComSource,
    /// Inertia tensor about the centre of mass, rows.
    pub inertia: M3,
    /// Principal axes as columns, stored by rows.
    pub principal_axes: M3,
    /// Principal moments (increasing).
    pub principal_moments: V3,
}

impl From<&planner::mass::MassProperties> for Mass {
    fn from(m: &planner::mass::MassProperties) -> Mass {
        Mass {
            volume: m.volume,
            center_of_mass: p3(&m.center_of_mass),
            com_source: m.com_source.into(),
            inertia: m3(&m.inertia),
            principal_axes: m3(&m.principal_axes),
            principal_moments: v3(&m.principal_moments),
        }
    }
}

impl From<&Mass> for planner::mass::MassProperties {
    fn from(m: &Mass) -> planner::mass::MassProperties {
        planner::mass::MassProperties {
            volume: m.volume,
            center_of_mass: point(m.center_of_mass),
            com_source: m.com_source.into(),
            inertia: matrix(m.inertia),
            principal_axes: matrix(m.principal_axes),
            principal_moments: vector(m.principal_moments),
        }
    }
}

/// Result of the prepare stage (`planner::pipeline::PrepareOutput`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prepared {
    /// Mass properties.
    pub mass: Mass,
    /// Centre of mass the planner uses.
    pub com: V3,
    /// Where it came from.
    pub com_source: ComSource,
    /// Stable poses, most probable first.
    pub poses: Vec<Pose>,
}

impl From<&planner::pipeline::PrepareOutput> for Prepared {
    fn from(p: &planner::pipeline::PrepareOutput) -> Prepared {
        Prepared {
            mass: (&p.mass).into(),
            com: p.com,
            com_source: p.com_source.into(),
            poses: p.poses.iter().map(Pose::from).collect(),
        }
    }
}

impl From<&Prepared> for planner::pipeline::PrepareOutput {
    fn from(p: &Prepared) -> planner::pipeline::PrepareOutput {
        planner::pipeline::PrepareOutput {
            mass: (&p.mass).into(),
            com: p.com,
            com_source: p.com_source.into(),
            poses: p.poses.iter().map(Into::into).collect(),
        }
    }
}

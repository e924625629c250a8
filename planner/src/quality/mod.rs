//! Contact wrenches and grasp quality metrics (reference §7.2-7.3 and §8).
//!
//! - [`contact`]: the [`Contact`] type and the deterministic tangent frame.
//! - [`friction_cone`](mod@friction_cone): the slip test and the polyhedral friction cone of one contact.
//! - [`force_closure`](mod@force_closure): the two-contact antipodality test (Nguyen).
//! - [`wrench`]: the wrench set `W` of a grasp (points in R^6).
//! - [`min_norm`](mod@min_norm): the minimum-norm point of a convex hull (Wolfe's algorithm).
//! - [`hull6`]: distance from an interior origin to the boundary of a 6-D hull (exact;
//!   incremental hull in general position, exhaustive facet enumeration for degenerate
//!   input; private modules `beneath_beyond` and `facet_enum`).
//! - [`epsilon`]: the Ferrari-Canny L1 metric built from the above.
//! - [`span`]: bounded positive-span test of a target wrench.
//!
//! All metric functions are pure; the hot path ([`ferrari_canny_l1_with`]) allocates nothing
//! once its [`EpsilonWorkspace`] has grown to the grasp's size.

mod beneath_beyond;
pub mod contact;
pub mod epsilon;
mod facet_enum;
pub mod force_closure;
pub mod friction_cone;
pub mod hull6;
pub mod min_norm;
pub mod span;
pub mod wrench;

pub use contact::{Contact, TangentRule, svd_tangents, tangents};
pub use epsilon::{
    EpsilonWorkspace, ferrari_canny_l1, ferrari_canny_l1_with, try_ferrari_canny_l1,
};
pub use force_closure::force_closure;
pub use friction_cone::{ConeFrame, FrictionCone, cone_frame, friction_cone};
pub use hull6::{MAX_HULL_POINTS, boundary_distance};
pub use min_norm::{MinNorm, min_norm, min_norm_point};
pub use span::{wrench_in_positive_span, wrench_in_positive_span_per_finger};
pub use wrench::{Wrench, wrench_set};

use crate::params::Settings;

/// Most cone facets per contact accepted by the metrics.
pub const MAX_CONE_FACES: usize = 16;
/// Most wrench points per grasp accepted by [`ferrari_canny_l1`] (the hull search is
/// combinatorial in this number).
pub const MAX_WRENCH_POINTS: usize = 36;

/// Parameters of the wrench-space metrics (Dex-Net `PointGraspMetrics3D` keys).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QualityConfig {
    /// Coulomb friction coefficient μ (Dex-Net `friction_coef`).
    pub friction: f64,
    /// Facets of the polyhedral friction cone N_c (Dex-Net `num_cone_faces`).
    pub cone_faces: usize,
    /// Append the soft-finger torsion wrenches (Dex-Net `soft_fingers`).
    pub soft_fingers: bool,
    /// Soft-finger contact radius r_f, metres (Dex-Net `finger_radius`).
    pub finger_radius: f64,
    /// Factor ts applied to every torque (Dex-Net `torque_scaling`).
    pub torque_scaling: f64,
    /// Dex-Net's "origin outside conv(W)" threshold on the min-norm point. Validated and
    /// kept for configuration compatibility; the metric's inside test is exact, so it cannot
    /// change a result (see [`epsilon`]).
    pub wrench_norm_thresh: f64,
    /// How each contact's cone is turned about its normal (Dex-Net's `align_axes`, or the
    /// SVD frame DNaaS's version used).
    pub tangents: TangentRule,
}

impl QualityConfig {
    /// The DNaaS service's settings (reference §11.2): μ 0.5, 3 facets, soft fingers with
    /// r_f 0.01, ts 100, threshold 1e-3; tangents aligned with `x` (the frames of the
    /// reference values of §13.2).
    pub fn dnaas() -> QualityConfig {
        QualityConfig {
            friction: 0.5,
            cone_faces: 3,
            soft_fingers: true,
            finger_radius: 0.01,
            torque_scaling: 100.0,
            wrench_norm_thresh: 1e-3,
            tangents: TangentRule::AlignX,
        }
    }

    /// The metric configuration of a profile's [`Settings`] with friction `friction`
    /// (soft fingers always on, as in DNaaS).
    pub fn from_settings(settings: &Settings, friction: f64) -> QualityConfig {
        QualityConfig {
            friction,
            cone_faces: settings.cone_faces,
            soft_fingers: true,
            finger_radius: settings.finger_radius,
            torque_scaling: settings.torque_scaling,
            wrench_norm_thresh: settings.wrench_norm_thresh,
            tangents: settings.tangents,
        }
    }

    /// Number of wrench points a grasp with `contacts` contacts produces.
    pub fn wrench_count(&self, contacts: usize) -> usize {
        contacts * (self.cone_faces + if self.soft_fingers { 2 } else { 0 })
    }

    /// Checks every field and the wrench count for `contacts` contacts.
    pub fn validate(&self, contacts: usize) -> Result<(), QualityError> {
        if !(self.friction.is_finite() && self.friction >= 0.0) {
            return Err(QualityError::Friction(self.friction));
        }
        if self.cone_faces == 0 || self.cone_faces > MAX_CONE_FACES {
            return Err(QualityError::ConeFaces { faces: self.cone_faces, max: MAX_CONE_FACES });
        }
        if !(self.finger_radius.is_finite() && self.finger_radius >= 0.0) {
            return Err(QualityError::FingerRadius(self.finger_radius));
        }
        if !(self.torque_scaling.is_finite() && self.torque_scaling > 0.0) {
            return Err(QualityError::TorqueScaling(self.torque_scaling));
        }
        if !(self.wrench_norm_thresh.is_finite() && self.wrench_norm_thresh >= 0.0) {
            return Err(QualityError::WrenchNormThresh(self.wrench_norm_thresh));
        }
        if contacts == 0 {
            return Err(QualityError::NoContacts);
        }
        let count = self.wrench_count(contacts);
        if count > MAX_WRENCH_POINTS {
            return Err(QualityError::TooManyWrenches { count, max: MAX_WRENCH_POINTS });
        }
        Ok(())
    }
}

/// Invalid input to a quality metric. A contact that slips out of its friction cone is not
/// an error: it scores 0.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum QualityError {
    /// Friction coefficient not finite or negative.
    #[error("friction coefficient {0} must be finite and >= 0")]
    Friction(f64),
    /// Cone facet count out of range.
    #[error("cone_faces {faces} must be in 1..={max}")]
    ConeFaces {
        /// The requested count.
        faces: usize,
        /// The largest accepted count.
        max: usize,
    },
    /// Finger radius not finite or negative.
    #[error("finger radius {0} must be finite and >= 0")]
    FingerRadius(f64),
    /// Torque scaling not finite or not positive.
    #[error("torque scaling {0} must be finite and > 0")]
    TorqueScaling(f64),
    /// Wrench-norm threshold not finite or negative.
    #[error("wrench norm threshold {0} must be finite and >= 0")]
    WrenchNormThresh(f64),
    /// The grasp has no contacts.
    #[error("a grasp needs at least one contact")]
    NoContacts,
    /// The grasp would produce more wrench points than the hull search accepts.
    #[error("{count} wrench points exceed the maximum {max}")]
    TooManyWrenches {
        /// Wrench points the grasp would produce.
        count: usize,
        /// The largest accepted count.
        max: usize,
    },
    /// A contact has a non-finite coordinate or a zero normal or jaw direction.
    #[error("contact {index} has a non-finite coordinate or a zero normal or jaw direction")]
    Contact {
        /// Index of the contact in the grasp.
        index: usize,
    },
    /// The centre of mass has a non-finite coordinate.
    #[error("centre of mass has a non-finite coordinate")]
    CenterOfMass,
}

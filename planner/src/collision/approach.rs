//! The open gripper along its approach path against the object (and optionally a table):
//! broad phase on the object's BVH, the exact narrow phase of `sweep`, and a
//! containment probe for parts that lie wholly inside a closed object.
//!
//! The pose at approach offset `s` is the grasp pose translated by `−s·x(θ)`. `Exact` checks
//! every `s ∈ [0, D]` (the swept volume), `Discrete { step }` the DNaaS poses
//! `s = 0, step, 2·step, … ≤ D`; both use the same per-triangle interval of contact offsets,
//! so each is exact for the poses it covers. Touching counts as collision.
//!
//! Containment: a surface test cannot see a part buried inside the object. The fingers touch
//! the palm, so the checked set (the sweep, or the discrete poses when consecutive fingers
//! overlap, `step ≤ L`) is connected; if it meets no triangle it lies wholly on one side of
//! the surface, and one probe point decides: a ray from it whose first hit is a back face
//! (outward normal along the ray) starts inside. Meaningful for closed meshes; on open ones
//! it is the same best-effort answer.

use super::sweep::{Profile, Section};
use super::table::TablePlane;
use crate::grasp::grasp_rotation;
use crate::gripper::GripperModel;
use crate::math::{Point3, Vec3};
use crate::object::ObjectModel;
use crate::params::{Settings, SweepMode};

/// Slack on the broad-phase box tests (metres): rounding must never prune a contact.
const BROAD_EPS: f64 = 1e-9;
/// Tolerance on the discrete offsets `k·step` (relative to the step).
const GRID_EPS: f64 = 1e-9;
/// A probe ray this close to grazing its first hit is retried along another direction.
const GRAZING: f64 = 1e-6;

/// Which approach offsets are checked.
#[derive(Debug, Clone, Copy)]
enum Offsets {
    /// Every `s ∈ [0, max]`.
    Interval { max: f64 },
    /// `s = k·step`, `k = 0..=count`.
    Grid { step: f64, count: usize },
}

impl Offsets {
    fn max(&self) -> f64 {
        match *self {
            Offsets::Interval { max } => max,
            Offsets::Grid { step, count } => step * count as f64,
        }
    }

    /// Does the contact interval `[lo, hi]` contain a checked offset?
    #[inline]
    fn hit(&self, lo: f64, hi: f64) -> bool {
        let (lo, hi) = (lo.max(0.0), hi.min(self.max()));
        if lo > hi {
            return false;
        }
        match *self {
            Offsets::Interval { .. } => true,
            Offsets::Grid { step, .. } => {
                let k = (lo / step - GRID_EPS).ceil().max(0.0);
                k * step <= hi + GRID_EPS * step
            }
        }
    }
}

/// A gripper prepared for repeated approach checks against one object.
#[derive(Debug, Clone)]
pub(crate) struct Checker<'a> {
    object: &'a ObjectModel,
    profiles: [Profile; 3],
    half_height: f64,
    offsets: Offsets,
    /// Swept grasp-frame bounds `[xmin, xmax, ymin, ymax]` of each part.
    boxes: [[f64; 4]; 3],
    /// Their union.
    union: [f64; 4],
    /// One containment probe covers every checked pose.
    connected: bool,
    /// Probe point `(x, y)` at `s = 0` (the palm centre; `z = 0`).
    probe: [f64; 2],
}

impl<'a> Checker<'a> {
    /// The approach check of `settings` (distance and sweep mode).
    pub(crate) fn new(
        object: &'a ObjectModel,
        gripper: &GripperModel,
        settings: &Settings,
    ) -> Checker<'a> {
        let d = if settings.approach_distance.is_finite() {
            settings.approach_distance.max(0.0)
        } else {
            0.0
        };
        let offsets = match settings.sweep {
            SweepMode::Discrete { step } if step.is_finite() && step > 0.0 => {
                Offsets::Grid { step, count: (d / step + GRID_EPS).floor() as usize }
            }
            // A non-positive or non-finite step cannot be stepped: sweep exactly.
            SweepMode::Discrete { .. } | SweepMode::Exact => Offsets::Interval { max: d },
        };
        Checker::with_offsets(object, gripper, offsets)
    }

    /// The gripper at the grasp pose only (no approach path).
    pub(crate) fn at_pose(object: &'a ObjectModel, gripper: &GripperModel) -> Checker<'a> {
        Checker::with_offsets(object, gripper, Offsets::Interval { max: 0.0 })
    }

    fn with_offsets(
        object: &'a ObjectModel,
        gripper: &GripperModel,
        offsets: Offsets,
    ) -> Checker<'a> {
        let parts = gripper.parts();
        let profiles = [Profile::new(&parts[0]), Profile::new(&parts[1]), Profile::new(&parts[2])];
        let s_max = offsets.max();
        let boxes = profiles.map(|p| {
            let b = p.bounds;
            [b[0] - s_max, b[1], b[2], b[3]]
        });
        let mut union = boxes[0];
        for b in &boxes[1..] {
            union =
                [union[0].min(b[0]), union[1].max(b[1]), union[2].min(b[2]), union[3].max(b[3])];
        }
        let finger_length = profiles[0].bounds[1] - profiles[0].bounds[0];
        let connected = match offsets {
            Offsets::Interval { .. } => true,
            Offsets::Grid { step, count } => count == 0 || step <= finger_length,
        };
        let palm = profiles[2].bounds;
        let probe = [0.5 * (palm[0] + palm[1]), 0.5 * (palm[2] + palm[3])];
        Checker {
            object,
            profiles,
            half_height: gripper.half_height(),
            offsets,
            boxes,
            union,
            connected,
            probe,
        }
    }

    /// Is the approach at angle `theta` free of the object (and of `table`, if given)?
    pub(crate) fn is_free(
        &self,
        center: &Point3,
        axis: &Vec3,
        theta: f64,
        table: Option<&TablePlane>,
    ) -> bool {
        self.is_free_hinted(center, axis, theta, table, &mut None)
    }

    /// [`Checker::is_free`], testing the triangle `hint` first and leaving in it the triangle
    /// that collided. Neighbouring angles of one grasp tend to hit the same triangle, so a
    /// sweep over angles mostly skips the BVH; the answer never depends on the hint.
    pub(crate) fn is_free_hinted(
        &self,
        center: &Point3,
        axis: &Vec3,
        theta: f64,
        table: Option<&TablePlane>,
        hint: &mut Option<u32>,
    ) -> bool {
        let r = grasp_rotation(axis, theta);
        let frame = Frame {
            c: *center,
            x: r.column(0).into_owned(),
            y: r.column(1).into_owned(),
            z: r.column(2).into_owned(),
        };
        if table.is_some_and(|t| self.hits_table(&frame, t)) {
            return false;
        }
        let hinted = hint.filter(|&t| (t as usize) < self.object.face_count());
        if hinted.is_some_and(|t| self.triangle_hits(&frame, &self.object.triangle(t))) {
            return false;
        }
        if let Some(t) = self.surface_hit(&frame) {
            *hint = Some(t);
            return false;
        }
        !self.inside(&frame)
    }

    /// Some corner of the checked poses at or below the table (the lowest point of a convex
    /// part over a straight path is a corner at one of the two ends).
    fn hits_table(&self, f: &Frame, table: &TablePlane) -> bool {
        let up = [table.up.dot(&f.x), table.up.dot(&f.y), table.up.dot(&f.z)];
        let base = table.elevation(&f.c) - up[2].abs() * self.half_height;
        let s_max = self.offsets.max();
        self.profiles.iter().any(|p| {
            p.corners().iter().any(|v| {
                let e = base + up[0] * v[0] + up[1] * v[1];
                e <= 0.0 || e - up[0] * s_max <= 0.0
            })
        })
    }

    /// Does any checked pose of any part meet a triangle of the object?
    #[cfg(test)]
    fn hits_surface(&self, f: &Frame) -> bool {
        self.surface_hit(f).is_some()
    }

    /// A triangle of the object that some checked pose of some part meets, if any.
    fn surface_hit(&self, f: &Frame) -> Option<u32> {
        let h = self.half_height;
        // Object-frame box around the union of the swept parts (an oriented box).
        let u = &self.union;
        let gc = [0.5 * (u[0] + u[1]), 0.5 * (u[2] + u[3]), 0.0];
        let ge = [0.5 * (u[1] - u[0]), 0.5 * (u[3] - u[2]), h];
        let oc = f.c.coords + f.x * gc[0] + f.y * gc[1];
        let oe: [f64; 3] = std::array::from_fn(|i| {
            f.x[i].abs() * ge[0] + f.y[i].abs() * ge[1] + f.z[i].abs() * ge[2] + BROAD_EPS
        });
        let near_parts = |mn: &[f32; 3], mx: &[f32; 3]| {
            let lo = [mn[0] as f64, mn[1] as f64, mn[2] as f64];
            let hi = [mx[0] as f64, mx[1] as f64, mx[2] as f64];
            for i in 0..3 {
                if lo[i] > oc[i] + oe[i] || hi[i] < oc[i] - oe[i] {
                    return false;
                }
            }
            // The box seen in the grasp frame (conservative enclosure).
            let m = Vec3::new(
                0.5 * (lo[0] + hi[0]) - f.c.x,
                0.5 * (lo[1] + hi[1]) - f.c.y,
                0.5 * (lo[2] + hi[2]) - f.c.z,
            );
            let e = Vec3::new(0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1]), 0.5 * (hi[2] - lo[2]));
            let abs_dot = |v: &Vec3| v.x.abs() * e.x + v.y.abs() * e.y + v.z.abs() * e.z;
            let (gz, ez) = (f.z.dot(&m), abs_dot(&f.z) + BROAD_EPS);
            if gz.abs() - ez > h {
                return false;
            }
            let (gx, ex) = (f.x.dot(&m), abs_dot(&f.x) + BROAD_EPS);
            let (gy, ey) = (f.y.dot(&m), abs_dot(&f.y) + BROAD_EPS);
            let near = |b: &[f64; 4]| {
                gx - ex <= b[1] && gx + ex >= b[0] && gy - ey <= b[3] && gy + ey >= b[2]
            };
            self.boxes.iter().any(near)
        };
        self.object.bvh().find(near_parts, |_, t| self.triangle_hits(f, t))
    }

    /// Exact test of one object triangle against every part over the checked offsets.
    #[inline]
    fn triangle_hits(&self, f: &Frame, t: &[crate::math::PPoint; 3]) -> bool {
        let to_grasp = |p: &crate::math::PPoint| {
            let d = Vec3::new(p.x as f64 - f.c.x, p.y as f64 - f.c.y, p.z as f64 - f.c.z);
            [f.x.dot(&d), f.y.dot(&d), f.z.dot(&d)]
        };
        let tri = [to_grasp(&t[0]), to_grasp(&t[1]), to_grasp(&t[2])];
        let Some(q) = Section::clip(&tri, self.half_height) else {
            return false;
        };
        let qb = q.bounds();
        self.profiles.iter().zip(&self.boxes).any(|(p, b)| {
            qb[0] <= b[1]
                && qb[1] >= b[0]
                && qb[2] <= b[3]
                && qb[3] >= b[2]
                && p.contact_offsets(&q).is_some_and(|(lo, hi)| self.offsets.hit(lo, hi))
        })
    }

    /// Is the gripper (known not to meet the surface) inside the object?
    fn inside(&self, f: &Frame) -> bool {
        match self.offsets {
            _ if self.connected => self.probe_inside(f, self.offsets.max()),
            Offsets::Grid { step, count } => {
                (0..=count).any(|k| self.probe_inside(f, step * k as f64))
            }
            Offsets::Interval { max } => self.probe_inside(f, max),
        }
    }

    fn probe_inside(&self, f: &Frame, s: f64) -> bool {
        let origin = f.c + f.x * (self.probe[0] - s) + f.y * self.probe[1];
        let (lo, hi) = self.object.bounds();
        let outside_box = (0..3).any(|i| origin[i] < lo[i] as f64 || origin[i] > hi[i] as f64);
        if outside_box {
            return false;
        }
        let reach = ((hi - lo).norm() as f64) * 2.0 + 1.0;
        let dirs = [-f.x, f.y, f.z, Vec3::new(0.5773, 0.5774, 0.5773).normalize()];
        let mut last = false;
        for dir in &dirs {
            let Some(hit) = self.object.cast(&origin, dir, reach) else {
                return false;
            };
            let cos = hit.normal.dot(dir);
            if cos.abs() >= GRAZING {
                return cos > 0.0;
            }
            last = cos > 0.0;
        }
        last
    }
}

/// The grasp frame at the grasp pose, in object coordinates.
struct Frame {
    c: Point3,
    x: Vec3,
    y: Vec3,
    z: Vec3,
}

/// Is the open gripper free of the object along the whole approach at angle `theta`?
///
/// The gripper starts at the grasp pose (`center`, unit `axis`, approach angle `theta`,
/// reference §4) and backs off along `−x(θ)` by `settings.approach_distance`, checked per
/// `settings.sweep`. Touching counts as collision; a gripper wholly inside a closed object
/// collides.
pub fn approach_is_free(
    object: &ObjectModel,
    gripper: &GripperModel,
    center: &Point3,
    axis: &Vec3,
    theta: f64,
    settings: &Settings,
) -> bool {
    Checker::new(object, gripper, settings).is_free(center, axis, theta, None)
}

/// [`approach_is_free`], also free of the solid table below `table` along the whole path.
pub fn approach_is_free_on_table(
    object: &ObjectModel,
    gripper: &GripperModel,
    center: &Point3,
    axis: &Vec3,
    theta: f64,
    table: &TablePlane,
    settings: &Settings,
) -> bool {
    Checker::new(object, gripper, settings).is_free(center, axis, theta, Some(table))
}

/// Is the open gripper at the grasp pose itself (no approach path) free of the object?
/// For checking perturbed grasps for penetration.
pub fn gripper_is_free(
    object: &ObjectModel,
    gripper: &GripperModel,
    center: &Point3,
    axis: &Vec3,
    theta: f64,
) -> bool {
    Checker::at_pose(object, gripper).is_free(center, axis, theta, None)
}

/// The first free approach angle `θ_k = 2πk/N`, `k = 0..N` (`N = settings.approach_angles`),
/// in that order, or `None` when every angle collides (DNaaS: first free one wins).
pub fn first_free_angle(
    object: &ObjectModel,
    gripper: &GripperModel,
    center: &Point3,
    axis: &Vec3,
    settings: &Settings,
) -> Option<f64> {
    let checker = Checker::new(object, gripper, settings);
    let n = settings.approach_angles;
    let mut hint = None;
    (0..n)
        .map(|k| std::f64::consts::TAU * k as f64 / n as f64)
        .find(|&theta| checker.is_free_hinted(center, axis, theta, None, &mut hint))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gripper::GripperParams;
    use crate::params::Profile;
    use crate::shapes::cuboid;

    #[test]
    fn a_buried_gripper_is_caught_by_the_probe_not_the_surface() {
        let obj = ObjectModel::new(&cuboid(1.0, 1.0, 1.0)).unwrap();
        let g = GripperModel::new(&GripperParams::default());
        for profile in [Profile::Default, Profile::Dnaas] {
            let checker = Checker::new(&obj, &g, &Settings::for_profile(profile));
            let r = grasp_rotation(&Vec3::y(), 0.4);
            let f = Frame {
                c: Point3::new(0.1, 0.0, -0.1),
                x: r.column(0).into_owned(),
                y: r.column(1).into_owned(),
                z: r.column(2).into_owned(),
            };
            assert!(!checker.hits_surface(&f));
            assert!(checker.inside(&f));
            assert!(!checker.is_free(&f.c, &Vec3::y(), 0.4, None));
        }
    }

    #[test]
    fn discrete_offsets_are_the_dnaas_poses() {
        let obj = ObjectModel::new(&cuboid(0.1, 0.1, 0.1)).unwrap();
        let g = GripperModel::new(&GripperParams::default());
        let c = Checker::new(&obj, &g, &Settings::for_profile(Profile::Dnaas));
        match c.offsets {
            Offsets::Grid { step, count } => assert_eq!((step, count), (0.005, 20)),
            Offsets::Interval { .. } => panic!("expected the discrete grid"),
        }
        // [0.0126, 0.0149] contains no multiple of 0.005; [0.0149, 0.0151] contains 0.015;
        // touching a pose exactly counts.
        assert!(!c.offsets.hit(0.0126, 0.0149));
        assert!(c.offsets.hit(0.0149, 0.0151));
        assert!(c.offsets.hit(0.035, 0.035));
        assert!(c.offsets.hit(-1.0, 0.0));
        assert!(!c.offsets.hit(0.1001, 0.2));
        let exact = Checker::new(&obj, &g, &Settings::for_profile(Profile::Default));
        assert!(exact.offsets.hit(0.0126, 0.0149));
        assert!(!exact.offsets.hit(-0.2, -1e-12));
    }
}

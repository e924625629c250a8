//! The parametric parallel-jaw gripper (DNaaS `ParametrizedParallelJawGripper`): its
//! parameters ([`GripperParams`]) and its geometry ([`GripperModel`]).
//!
//! Geometry in the grasp frame (x approach, y closing axis, z = x × y, origin at the grasp
//! centre): two tapered fingers and a palm box, all convex; see
//! `shared/reference/dexnet-algorithms.md` §5. Every part is a right prism: a convex
//! quadrilateral in the (x, y) plane extruded over `z ∈ [−f_y/2, f_y/2]`, the same slab for
//! all three parts (the collision checker relies on that).

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::math::Point3;

/// Gripper dimensions in metres. Field names follow the CLI flags (snake case).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperParams {
    /// Maximum opening between the inner finger faces (DNaaS `width`; default 0.05).
    pub width: f64,
    /// Finger length from palm to tip (DNaaS `palm_depth`; default 0.05).
    pub finger_length: f64,
    /// Finger thickness along the closing axis at the tip (DNaaS `fingertip_x`; default 0.01).
    pub fingertip_thickness: f64,
    /// Finger width across the closing axis (DNaaS `fingertip_y`; default 0.01).
    pub fingertip_width: f64,
    /// How far the fingertips reach past the grasp axis along the approach (DNaaS
    /// `gripper_offset`; default 0.01).
    pub offset: f64,
}

impl Default for GripperParams {
    fn default() -> Self {
        GripperParams {
            width: 0.05,
            finger_length: 0.05,
            fingertip_thickness: 0.01,
            fingertip_width: 0.01,
            offset: 0.01,
        }
    }
}

/// Which part of the gripper a [`GripperPart`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum PartKind {
    /// The finger on the `+y` side (at `y ∈ [w/2, w/2 + t(x)]`).
    FingerPlus,
    /// The finger on the `−y` side.
    FingerMinus,
    /// The palm box behind the fingers.
    Palm,
}

impl PartKind {
    /// Short name, used as the OBJ object name.
    pub fn name(self) -> &'static str {
        match self {
            PartKind::FingerPlus => "finger_plus",
            PartKind::FingerMinus => "finger_minus",
            PartKind::Palm => "palm",
        }
    }
}

/// One convex part: the prism over `profile` (grasp-frame `(x, y)`, counter-clockwise seen
/// from `+z`) spanning `z ∈ [−half_height, half_height]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperPart {
    /// Which part this is.
    pub kind: PartKind,
    /// Cross-section corners `(x, y)`, counter-clockwise seen from `+z`.
    pub profile: [[f64; 2]; 4],
    /// Half extent along `z` (`f_y / 2`).
    pub half_height: f64,
}

impl GripperPart {
    /// The 8 corners in the grasp frame: `profile[i]` at `z = −h` is vertex `i`, at `z = +h`
    /// vertex `4 + i`.
    pub fn vertices(&self) -> [Point3; 8] {
        let h = self.half_height;
        std::array::from_fn(|i| {
            let [x, y] = self.profile[i % 4];
            Point3::new(x, y, if i < 4 { -h } else { h })
        })
    }

    /// The 12 triangles over [`GripperPart::vertices`], wound counter-clockwise seen from
    /// outside.
    pub fn triangles() -> [[usize; 3]; 12] {
        [
            [0, 3, 2],
            [0, 2, 1], // bottom, −z
            [4, 5, 6],
            [4, 6, 7], // top, +z
            [0, 1, 5],
            [0, 5, 4],
            [1, 2, 6],
            [1, 6, 5],
            [2, 3, 7],
            [2, 7, 6],
            [3, 0, 4],
            [3, 4, 7],
        ]
    }
}

/// The gripper geometry in the grasp frame, built from [`GripperParams`] per reference §5.
///
/// With `w` width, `L` finger length, `f_x` fingertip thickness, `f_y` fingertip width and
/// `o` offset:
/// * finger `k = ±1`: `x ∈ [o − L, o]`, `k·y ∈ [w/2, w/2 + t(x)]` with
///   `t(x) = f_x·(1 + (o − x)/L)` (`f_x` at the tip, `2 f_x` at the base), `|z| ≤ f_y/2`;
/// * palm: `x ∈ [o − 1.5 L, o − L]`, `|y| ≤ 0.6·(4 f_x + w)`, `|z| ≤ f_y/2`.
///
/// The parameters are used as given: validate them first ([`crate::params::PlanParams::validate`]).
#[derive(Debug, Clone, PartialEq)]
pub struct GripperModel {
    params: GripperParams,
    parts: [GripperPart; 3],
}

impl GripperModel {
    /// The model of `params`.
    pub fn new(params: &GripperParams) -> GripperModel {
        let w = params.width;
        let l = params.finger_length;
        let fx = params.fingertip_thickness;
        let h = params.fingertip_width / 2.0;
        let o = params.offset;
        let (tip, base) = (o, o - l);
        let (inner, tip_out, base_out) = (w / 2.0, w / 2.0 + fx, w / 2.0 + 2.0 * fx);
        let finger_plus = GripperPart {
            kind: PartKind::FingerPlus,
            profile: [[base, inner], [tip, inner], [tip, tip_out], [base, base_out]],
            half_height: h,
        };
        let finger_minus = GripperPart {
            kind: PartKind::FingerMinus,
            profile: [[base, -base_out], [tip, -tip_out], [tip, -inner], [base, -inner]],
            half_height: h,
        };
        let (back, y) = (o - 1.5 * l, 0.6 * (4.0 * fx + w));
        let palm = GripperPart {
            kind: PartKind::Palm,
            profile: [[back, -y], [base, -y], [base, y], [back, y]],
            half_height: h,
        };
        GripperModel { params: *params, parts: [finger_plus, finger_minus, palm] }
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &GripperParams {
        &self.params
    }

    /// The three convex parts: `[finger +y, finger −y, palm]`.
    pub fn parts(&self) -> &[GripperPart; 3] {
        &self.parts
    }

    /// Half extent of every part along the grasp frame's `z` (`f_y / 2`).
    pub fn half_height(&self) -> f64 {
        self.parts[0].half_height
    }

    /// Largest distance from the grasp centre to a point of the gripper (at the grasp pose).
    pub fn bounding_radius(&self) -> f64 {
        self.parts.iter().flat_map(|p| p.vertices()).map(|v| v.coords.norm()).fold(0.0, f64::max)
    }

    /// The gripper as a Wavefront OBJ in the grasp frame (metres): one object per part,
    /// 8 vertices and 12 outward-wound triangles each (closed).
    pub fn to_obj(&self) -> String {
        let p = &self.params;
        let mut out = String::new();
        // Writing to a String cannot fail.
        let _ = writeln!(
            out,
            "# dnaas parallel-jaw gripper, grasp frame (x approach, y closing axis, z = x cross y)\n\
             # width {} finger_length {} fingertip_thickness {} fingertip_width {} offset {}",
            p.width, p.finger_length, p.fingertip_thickness, p.fingertip_width, p.offset
        );
        for (k, part) in self.parts.iter().enumerate() {
            let _ = writeln!(out, "o {}", part.kind.name());
            for v in part.vertices() {
                let _ = writeln!(out, "v {} {} {}", v.x, v.y, v.z);
            }
            for [a, b, c] in GripperPart::triangles() {
                let base = 8 * k + 1;
                let _ = writeln!(out, "f {} {} {}", base + a, base + b, base + c);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    fn check_params() -> GripperParams {
        GripperParams {
            width: 0.05,
            finger_length: 0.05,
            fingertip_thickness: 0.01,
            fingertip_width: 0.01,
            offset: 0.01,
        }
    }

    /// Bounds `(min, max)` of a part's vertices mapped to the DNaaS gripper-mesh frame.
    /// Grasp = T_gripper→grasp · (mesh − (0, 0, L − o)) with rows [[0,0,1],[1,0,0],[0,1,0]],
    /// so mesh = (y_g, z_g, x_g + L − o).
    fn mesh_frame_bounds(part: &GripperPart, l: f64, o: f64) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in part.vertices() {
            let m = [v.y, v.z, v.x + l - o];
            for i in 0..3 {
                lo[i] = lo[i].min(m[i]);
                hi[i] = hi[i].max(m[i]);
            }
        }
        (lo, hi)
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn reference_check_numbers_in_the_mesh_frame() {
        let p = check_params();
        let g = GripperModel::new(&p);
        let [fp, fm, palm] = g.parts();
        // Palm: mesh x = ±0.054 (0.6·(4·0.01 + 0.05)).
        let (lo, hi) = mesh_frame_bounds(palm, p.finger_length, p.offset);
        assert!(close(lo[0], -0.054) && close(hi[0], 0.054), "{lo:?} {hi:?}");
        // Fingers: mesh z ∈ [0, 0.05]; base (z = 0) x ∈ [0.025, 0.045], tip (z = 0.05)
        // x ∈ [0.025, 0.035].
        let (lo, hi) = mesh_frame_bounds(fp, p.finger_length, p.offset);
        assert!(close(lo[2], 0.0) && close(hi[2], 0.05), "{lo:?} {hi:?}");
        let (mut base, mut tip) = (vec![], vec![]);
        for v in fp.vertices() {
            let (mx, mz) = (v.y, v.x + p.finger_length - p.offset);
            if close(mz, 0.0) {
                base.push(mx);
            } else {
                assert!(close(mz, 0.05));
                tip.push(mx);
            }
        }
        let range = |xs: &[f64]| {
            (
                xs.iter().cloned().fold(f64::INFINITY, f64::min),
                xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            )
        };
        let (b0, b1) = range(&base);
        let (t0, t1) = range(&tip);
        assert!(close(b0, 0.025) && close(b1, 0.045), "base {b0} {b1}");
        assert!(close(t0, 0.025) && close(t1, 0.035), "tip {t0} {t1}");
        // The other finger mirrors it; all parts span mesh y (grasp z) ±f_y/2.
        let (lo, hi) = mesh_frame_bounds(fm, p.finger_length, p.offset);
        assert!(close(lo[0], -0.045) && close(hi[0], -0.025), "{lo:?} {hi:?}");
        assert!(close(lo[1], -0.005) && close(hi[1], 0.005));
        // Palm behind the fingers: mesh z ∈ [−L/2, 0].
        let (lo, hi) = mesh_frame_bounds(palm, p.finger_length, p.offset);
        assert!(close(lo[2], -0.025) && close(hi[2], 0.0), "{lo:?} {hi:?}");
    }

    #[test]
    fn grasp_frame_extents_follow_the_formulas() {
        let p = GripperParams { width: 0.06, finger_length: 0.04, ..GripperParams::default() };
        let g = GripperModel::new(&p);
        let [fp, _, palm] = g.parts();
        // Tip thickness f_x at x = o, base 2 f_x at x = o − L.
        assert_eq!(fp.profile[1], [0.01, 0.03]);
        assert_eq!(fp.profile[2], [0.01, 0.04]);
        assert!(close(fp.profile[3][0], -0.03) && close(fp.profile[3][1], 0.05));
        assert!(close(palm.profile[0][0], 0.01 - 0.06) && close(palm.profile[2][1], 0.06));
        assert!(close(g.half_height(), 0.005));
        let r = (0.05f64.powi(2) + 0.06f64.powi(2) + 0.005f64.powi(2)).sqrt();
        assert!(close(g.bounding_radius(), r));
    }

    #[test]
    fn obj_is_closed_and_wound_outward() {
        let g = GripperModel::new(&GripperParams::default());
        let obj = g.to_obj();
        let verts: Vec<Vec3> = obj
            .lines()
            .filter_map(|l| l.strip_prefix("v "))
            .map(|l| {
                let c: Vec<f64> = l.split(' ').map(|t| t.parse().unwrap()).collect();
                Vec3::new(c[0], c[1], c[2])
            })
            .collect();
        let faces: Vec<[usize; 3]> = obj
            .lines()
            .filter_map(|l| l.strip_prefix("f "))
            .map(|l| {
                let c: Vec<usize> = l.split(' ').map(|t| t.parse().unwrap()).collect();
                [c[0] - 1, c[1] - 1, c[2] - 1]
            })
            .collect();
        assert_eq!((verts.len(), faces.len()), (24, 36));
        assert_eq!(obj.lines().filter(|l| l.starts_with("o ")).count(), 3);
        for (k, part) in g.parts().iter().enumerate() {
            let fs = &faces[12 * k..12 * k + 12];
            // Every directed edge appears once and its reverse once: closed, consistent.
            let mut edges = std::collections::BTreeMap::new();
            for f in fs {
                for i in 0..3 {
                    *edges.entry((f[i], f[(i + 1) % 3])).or_insert(0) += 1;
                }
            }
            for (&(a, b), &n) in &edges {
                assert_eq!(n, 1);
                assert_eq!(edges.get(&(b, a)), Some(&1));
            }
            // Outward: positive volume, and each face's normal points away from the centroid.
            let c = verts[8 * k..8 * k + 8].iter().sum::<Vec3>() / 8.0;
            let mut vol = 0.0;
            for f in fs {
                let (a, b, cc) = (verts[f[0]], verts[f[1]], verts[f[2]]);
                let n = (b - a).cross(&(cc - a));
                assert!(n.norm() > 0.0);
                assert!(n.dot(&(a - c)) > 0.0, "{:?} face {f:?} inward", part.kind);
                vol += a.dot(&b.cross(&cc)) / 6.0;
            }
            let want = match part.kind {
                PartKind::Palm => 0.025 * 0.108 * 0.01,
                _ => 0.05 * 0.015 * 0.01, // trapezoid (0.01 + 0.02)/2 · 0.05, times f_y
            };
            assert!((vol - want).abs() < 1e-12, "{:?}: {vol} vs {want}", part.kind);
        }
    }

    #[test]
    fn parts_are_convex_and_touch() {
        let g = GripperModel::new(&GripperParams::default());
        for part in g.parts() {
            let p = part.profile;
            for i in 0..4 {
                let (a, b, c) = (p[i], p[(i + 1) % 4], p[(i + 2) % 4]);
                let cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]);
                assert!(cross > 0.0, "{:?} not strictly convex CCW at {i}", part.kind);
            }
        }
        // Finger bases lie on the palm's front face: the union is connected.
        let [fp, fm, palm] = g.parts();
        assert_eq!(fp.profile[0][0], palm.profile[1][0]);
        assert_eq!(fm.profile[0][0], palm.profile[1][0]);
        assert!(fp.profile[3][1] <= palm.profile[2][1] && fm.profile[0][1] >= palm.profile[1][1]);
    }
}

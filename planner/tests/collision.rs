//! Collision checking against analytic oracles: boxes, plates, tables, and far-away grasps.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use planner::collision::{
    TablePlane, approach_is_free, approach_is_free_on_table, crane_angle, first_free_angle,
    gripper_is_free,
};
use planner::grasp::approach_direction;
use planner::gripper::{GripperModel, GripperParams};
use planner::math::{Mat3, Point3, Vec3};
use planner::mesh::Mesh;
use planner::object::ObjectModel;
use planner::params::{Profile, Settings, SweepMode};
use planner::shapes::{cuboid, cylinder, icosphere, subdivide};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};

fn exact() -> Settings {
    Settings::for_profile(Profile::Default)
}

fn discrete() -> Settings {
    Settings::for_profile(Profile::Dnaas)
}

fn both() -> [Settings; 2] {
    [exact(), discrete()]
}

fn model(m: &Mesh) -> ObjectModel {
    ObjectModel::new(m).unwrap()
}

fn translated(m: &Mesh, t: Vec3) -> Mesh {
    Mesh { vertices: m.vertices.iter().map(|v| v + t).collect(), faces: m.faces.clone() }
}

fn gripper(width: f64) -> GripperModel {
    GripperModel::new(&GripperParams { width, ..GripperParams::default() })
}

#[test]
fn settings_are_what_the_tests_assume() {
    assert_eq!(exact().sweep, SweepMode::Exact);
    assert_eq!(discrete().sweep, SweepMode::Discrete { step: 0.005 });
    assert_eq!(exact().approach_distance, 0.1);
    assert_eq!(exact().approach_angles, 100);
}

#[test]
fn grasp_across_the_thin_side_is_free_and_a_narrow_gripper_is_not() {
    // Box 0.02 × 0.04 × 0.1, grasp at the centre across y (0.04 < 0.05 opening).
    let obj = model(&cuboid(0.02, 0.04, 0.1));
    let c = Point3::origin();
    for s in both() {
        assert!(approach_is_free(&obj, &gripper(0.05), &c, &Vec3::y(), 0.0, &s));
        assert_eq!(first_free_angle(&obj, &gripper(0.05), &c, &Vec3::y(), &s), Some(0.0));
        // Width 0.03: the fingers start inside the box at every angle.
        let narrow = gripper(0.03);
        for k in 0..100 {
            assert!(!approach_is_free(&obj, &narrow, &c, &Vec3::y(), TAU * k as f64 / 100.0, &s));
        }
        assert_eq!(first_free_angle(&obj, &narrow, &c, &Vec3::y(), &s), None);
    }
}

/// Independent oracle for a grasp at the centre of a box `(bx, ·, bz)` with axis `y`, where
/// only the palm can reach the box: the palm swept over the approach is the rectangle
/// `u ∈ [−0.065 − 0.1, −0.04]` along `x(θ)`, `v ∈ [−0.005, 0.005]` along `z(θ)` in the x-z
/// plane. Two rectangles meet iff none of the 4 edge normals separates them.
fn palm_oracle_collides(bx: f64, bz: f64, theta: f64) -> bool {
    let (s, c) = theta.sin_cos();
    let xa = [c, s]; // x(θ) in (x, z)
    let za = [-s, c]; // z(θ)
    let box_c = [[-bx, -bz], [bx, -bz], [bx, bz], [-bx, bz]];
    let palm: Vec<[f64; 2]> = [(-0.165, -0.005), (-0.04, -0.005), (-0.04, 0.005), (-0.165, 0.005)]
        .iter()
        .map(|&(u, v)| [u * xa[0] + v * za[0], u * xa[1] + v * za[1]])
        .collect();
    let proj = |pts: &[[f64; 2]], n: [f64; 2]| {
        let d: Vec<f64> = pts.iter().map(|p| p[0] * n[0] + p[1] * n[1]).collect();
        (
            d.iter().cloned().fold(f64::INFINITY, f64::min),
            d.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        )
    };
    [[1.0, 0.0], [0.0, 1.0], xa, za].iter().all(|&n| {
        let (a0, a1) = proj(&box_c, n);
        let (b0, b1) = proj(&palm, n);
        a0 <= b1 && b0 <= a1
    })
}

#[test]
fn the_palm_hits_at_some_angles_and_not_at_others() {
    // Box 0.1 (x) × 0.04 (y) × 0.02 (z): approaching along +x the palm lands inside the box,
    // along ±z it clears it. The fingers (|y| ≥ 0.025) never touch it.
    for (bx, bz) in [(0.05, 0.01), (0.01, 0.05)] {
        let obj = model(&cuboid(2.0 * bx, 0.04, 2.0 * bz));
        let c = Point3::origin();
        let g = gripper(0.05);
        let oracle: Vec<bool> =
            (0..100).map(|k| palm_oracle_collides(bx, bz, TAU * k as f64 / 100.0)).collect();
        assert!(oracle.iter().any(|&b| b) && oracle.iter().any(|&b| !b));
        for s in both() {
            for (k, &want) in oracle.iter().enumerate() {
                let theta = TAU * k as f64 / 100.0;
                let free = approach_is_free(&obj, &g, &c, &Vec3::y(), theta, &s);
                assert_eq!(free, !want, "box ({bx}, {bz}) θ_{k}, {:?}", s.sweep);
            }
            let first = oracle.iter().position(|&b| !b).map(|k| TAU * k as f64 / 100.0);
            assert_eq!(first_free_angle(&obj, &g, &c, &Vec3::y(), &s), first);
        }
    }
    // The named cases: long box, approach +x collides, +z is free.
    let obj = model(&cuboid(0.1, 0.04, 0.02));
    let c = Point3::origin();
    assert!(!approach_is_free(&obj, &gripper(0.05), &c, &Vec3::y(), 0.0, &exact()));
    assert!(approach_is_free(&obj, &gripper(0.05), &c, &Vec3::y(), FRAC_PI_2, &exact()));
    let first = first_free_angle(&obj, &gripper(0.05), &c, &Vec3::y(), &exact()).unwrap();
    assert!(first > 0.0 && first <= FRAC_PI_2, "{first}");
}

#[test]
fn a_gripper_buried_in_a_big_box_is_detected() {
    // Nothing of the gripper (reach 0.07, 0.17 with the approach) meets the 1 m box surface.
    let obj = model(&cuboid(1.0, 1.0, 1.0));
    let g = gripper(0.05);
    for s in both() {
        for axis in [Vec3::x(), Vec3::y(), Vec3::new(0.3, -0.5, 0.8).normalize()] {
            for theta in [0.0, 1.0, 4.0] {
                let c = Point3::new(0.05, -0.1, 0.02);
                assert!(!approach_is_free(&obj, &g, &c, &axis, theta, &s));
            }
        }
    }
    assert!(!gripper_is_free(&obj, &g, &Point3::origin(), &Vec3::z(), 0.3));
    // A hollow shell (outer box wound outward, inner box inward): a gripper in the cavity is
    // outside the solid and free; one buried in the 0.2 m wall is not.
    let outer = cuboid(1.0, 1.0, 1.0);
    let mut inner = cuboid(0.6, 0.6, 0.6);
    for f in &mut inner.faces {
        f.swap(1, 2);
    }
    let n = outer.vertices.len() as u32;
    let mut shell = outer.clone();
    shell.vertices.extend(inner.vertices.iter().cloned());
    shell.faces.extend(inner.faces.iter().map(|f| [f[0] + n, f[1] + n, f[2] + n]));
    let shell = model(&shell);
    for s in both() {
        assert!(approach_is_free(&shell, &g, &Point3::origin(), &Vec3::y(), 0.7, &s));
    }
    assert!(!gripper_is_free(&shell, &g, &Point3::new(0.4, 0.0, 0.0), &Vec3::y(), 0.0));
}

#[test]
fn exact_and_discrete_agree_on_generic_grasps() {
    // With the default gripper the 5 mm poses overlap (palm 25 mm deep, fingers 50 mm), so
    // the union of the discrete poses equals the swept volume: both modes must agree.
    let meshes = [
        subdivide(&cuboid(0.02, 0.04, 0.1)),
        icosphere(0.03, 2),
        cylinder(0.02, 0.08, 24),
        translated(&cuboid(0.05, 0.01, 0.03), Vec3::new(0.0, 0.0, 0.01)),
    ];
    let g = gripper(0.05);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (mut free, mut hit) = (0, 0);
    for m in &meshes {
        let obj = model(m);
        for _ in 0..60 {
            let c = Point3::new(
                rng.random_range(-0.03..0.03),
                rng.random_range(-0.03..0.03),
                rng.random_range(-0.05..0.05),
            );
            let axis = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize();
            let theta = rng.random_range(0.0..TAU);
            let a = approach_is_free(&obj, &g, &c, &axis, theta, &exact());
            let b = approach_is_free(&obj, &g, &c, &axis, theta, &discrete());
            assert_eq!(a, b, "c {c:?} axis {axis:?} θ {theta}");
            if a {
                free += 1
            } else {
                hit += 1
            }
            assert_eq!(
                first_free_angle(&obj, &g, &c, &axis, &exact()),
                first_free_angle(&obj, &g, &c, &axis, &discrete())
            );
        }
    }
    assert!(free > 20 && hit > 20, "{free} free, {hit} colliding: not a generic sample");
}

#[test]
fn exact_catches_a_thin_plate_that_discrete_steps_over() {
    let c = Point3::origin();
    // (a) Default gripper, 50 mm steps: the palm (x ∈ [−0.065, −0.04] − s) at s = 0 and
    // s = 0.05 skips a 2 mm plate at x ∈ [−0.08, −0.078]; the sweep passes through it.
    let plate = model(&translated(&cuboid(0.002, 0.01, 0.01), Vec3::new(-0.079, 0.0, 0.0)));
    let g = gripper(0.05);
    let coarse = Settings { sweep: SweepMode::Discrete { step: 0.05 }, ..discrete() };
    assert!(!approach_is_free(&plate, &g, &c, &Vec3::y(), 0.0, &exact()));
    assert!(approach_is_free(&plate, &g, &c, &Vec3::y(), 0.0, &coarse));
    assert!(!approach_is_free(&plate, &g, &c, &Vec3::y(), 0.0, &discrete()));
    // (b) The DNaaS 5 mm step with a 2 mm-deep gripper: a 1 mm plate between two poses.
    let tiny = GripperModel::new(&GripperParams {
        width: 0.05,
        finger_length: 0.002,
        fingertip_thickness: 0.001,
        fingertip_width: 0.01,
        offset: 0.001,
    });
    let plate = model(&translated(&cuboid(0.001, 0.008, 0.008), Vec3::new(-0.004, 0.0, 0.0)));
    assert!(!approach_is_free(&plate, &tiny, &c, &Vec3::y(), 0.0, &exact()));
    assert!(approach_is_free(&plate, &tiny, &c, &Vec3::y(), 0.0, &discrete()));
    // Moved onto a pose (the palm at s = 0.005 spans x ∈ [−0.007, −0.006]) it is caught.
    let plate = model(&translated(&cuboid(0.001, 0.008, 0.008), Vec3::new(-0.0065, 0.0, 0.0)));
    assert!(!approach_is_free(&plate, &tiny, &c, &Vec3::y(), 0.0, &discrete()));
}

/// Box 0.02 × 0.04 × 0.1 lying on its largest face (the −x face): up = +x, resting plane
/// x = −0.01, table lowered 5 mm to x = −0.015.
fn lying_box() -> (ObjectModel, TablePlane) {
    let r = Mat3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0);
    let m = cuboid(0.02, 0.04, 0.1);
    let tz = -m.vertices.iter().map(|v| (r * v.coords).z).fold(f64::INFINITY, f64::min);
    let t = Vec3::new(0.0, 0.0, tz);
    (model(&m), TablePlane::from_pose(&r, &t, exact().table_offset))
}

#[test]
fn crane_grasp_on_a_lying_box_approaches_from_above() {
    let (obj, table) = lying_box();
    assert!((table.height + 0.015).abs() < 1e-12);
    let g = gripper(0.05);
    for s in both() {
        let theta = crane_angle(&obj, &g, &Point3::origin(), &Vec3::y(), &table, &s).unwrap();
        // θ* = π (k = 32 of 64), first offset −10° is free.
        assert!((theta - (PI - 10f64.to_radians())).abs() < 1e-12, "{theta}");
        let down = -approach_direction(&Vec3::y(), theta).dot(&table.up);
        assert!(down >= 10f64.to_radians().cos() - 1e-12, "approach not pointing down: {down}");
        // An axis 5° off the table plane is still a crane grasp.
        let a5 = Vec3::new(5f64.to_radians().sin(), 5f64.to_radians().cos(), 0.0);
        assert!(crane_angle(&obj, &g, &Point3::origin(), &a5, &table, &s).is_some());
        // An axis 30° off the table plane is not.
        let a30 = Vec3::new(0.5, 0.75f64.sqrt(), 0.0);
        assert_eq!(crane_angle(&obj, &g, &Point3::origin(), &a30, &table, &s), None);
    }
}

#[test]
fn crane_grasp_too_close_to_the_table_is_rejected() {
    let (obj, table) = lying_box();
    let g = gripper(0.05);
    for s in both() {
        // Fingertips reach 1 cm past the centre: from x = −0.008 they go to −0.018, below
        // the lowered table (−0.015) at every offset; without the table the grasp is free.
        let low = Point3::new(-0.008, 0.0, 0.0);
        assert!(approach_is_free(&obj, &g, &low, &Vec3::y(), PI, &s));
        assert!(!approach_is_free_on_table(&obj, &g, &low, &Vec3::y(), PI, &table, &s));
        assert_eq!(crane_angle(&obj, &g, &low, &Vec3::y(), &table, &s), None);
        // From x = −0.004 the lowest fingertip corner at θ* − 10° is at −0.01472 > −0.015.
        let ok = Point3::new(-0.004, 0.0, 0.0);
        let theta = crane_angle(&obj, &g, &ok, &Vec3::y(), &table, &s).unwrap();
        assert!((theta - (PI - 10f64.to_radians())).abs() < 1e-12);
    }
    // The table alone: a gripper approaching sideways (θ = 0, along +x, i.e. up) from below
    // passes through the table.
    assert!(!approach_is_free_on_table(
        &obj,
        &g,
        &Point3::origin(),
        &Vec3::y(),
        0.0,
        &table,
        &exact()
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn grasps_far_outside_the_bounding_sphere_are_free(
        dir in proptest::array::uniform3(-1.0f64..1.0),
        ax in proptest::array::uniform3(-1.0f64..1.0),
        theta in 0.0f64..TAU,
        extra in 0.0f64..0.2,
        shape in 0usize..3,
    ) {
        let d = Vec3::from(dir);
        let a = Vec3::from(ax);
        prop_assume!(d.norm() > 0.1 && a.norm() > 0.1);
        let mesh = match shape {
            0 => cuboid(0.02, 0.04, 0.1),
            1 => icosphere(0.05, 1),
            _ => cylinder(0.03, 0.06, 16),
        };
        let r_obj = mesh.vertices.iter().map(|v| v.coords.norm()).fold(0.0, f64::max);
        let obj = model(&mesh);
        let g = gripper(0.05);
        for s in both() {
            let reach = g.bounding_radius() + s.approach_distance;
            let c = Point3::from(d.normalize() * (r_obj + reach + 1e-3 + extra));
            prop_assert!(approach_is_free(&obj, &g, &c, &a.normalize(), theta, &s));
            prop_assert!(gripper_is_free(&obj, &g, &c, &a.normalize(), theta));
        }
    }
}

/// parry's own convex-vs-TriMesh test on the swept hull of each part (hull of the part's
/// corners at `s = 0` and `s = D`) is an independent oracle for the surface test. Where
/// parry sees no contact but we collide, the gripper must be buried (checked exactly: the
/// objects are boxes, whose inside is a coordinate test).
#[test]
fn exact_sweep_agrees_with_parry_convex_hulls() {
    use parry3d::math::Isometry;
    use parry3d::query::intersection_test;
    use parry3d::shape::ConvexPolyhedron;
    use planner::grasp::grasp_rotation;
    use planner::math::to_parry_point;

    let g = gripper(0.05);
    let s = exact();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (mut hits, mut frees, mut buried) = (0, 0, 0);
    for half in [Vec3::new(0.01, 0.02, 0.05), Vec3::new(0.04, 0.03, 0.02)] {
        let mesh = subdivide(&cuboid(2.0 * half.x, 2.0 * half.y, 2.0 * half.z));
        let obj = model(&mesh);
        let verts = mesh.vertices.iter().map(to_parry_point).collect();
        let parry_mesh = parry3d::shape::TriMesh::new(verts, mesh.faces.clone()).unwrap();
        for _ in 0..150 {
            let c = Point3::new(
                rng.random_range(-0.06..0.06),
                rng.random_range(-0.06..0.06),
                rng.random_range(-0.06..0.06),
            );
            let axis = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize();
            let theta = rng.random_range(0.0..TAU);
            let r = grasp_rotation(&axis, theta);
            let x = r.column(0).into_owned();
            let parry_hit = g.parts().iter().any(|part| {
                let pts: Vec<_> = part
                    .vertices()
                    .iter()
                    .flat_map(|v| {
                        let p = c + r * v.coords;
                        [to_parry_point(&p), to_parry_point(&(p - x * s.approach_distance))]
                    })
                    .collect();
                let hull = ConvexPolyhedron::from_convex_hull(&pts).unwrap();
                let id = Isometry::identity();
                intersection_test(&id, &hull, &id, &parry_mesh).unwrap()
            });
            let free = approach_is_free(&obj, &g, &c, &axis, theta, &s);
            if parry_hit {
                hits += 1;
                assert!(!free, "parry sees a contact we missed: c {c:?} axis {axis:?} θ {theta}");
            } else if !free {
                // Buried: every corner of the gripper lies inside the box.
                let inside = g.parts().iter().flat_map(|p| p.vertices()).all(|v| {
                    let p = c + r * v.coords;
                    p.x.abs() < half.x && p.y.abs() < half.y && p.z.abs() < half.z
                });
                assert!(inside, "we collide where parry does not: c {c:?} axis {axis:?}");
                buried += 1;
            } else {
                frees += 1;
            }
        }
    }
    assert!(hits > 50 && frees > 50, "{hits} hits, {frees} free, {buried} buried");
}

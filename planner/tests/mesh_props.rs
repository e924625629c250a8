//! Property tests of the loader: triangle soups of rigidly moved generated shapes, with
//! random face order and random per-face winding, weld back to the shape's topology with
//! outward winding; face order does not change volume or centre of mass; arbitrary bytes
//! (and OBJ-like token soups) never panic and return `Ok` or a typed error.

use nalgebra::{Rotation3, Translation3};
use planner::mass::mass_properties;
use planner::math::{Point3, Vec3};
use planner::mesh::{LoadOptions, Mesh, MeshError, from_triangles, load};
use planner::shapes::{cuboid, cylinder, icosphere, regular_tetrahedron, signed_volume};
use proptest::prelude::*;

fn shape(k: usize) -> Mesh {
    match k % 4 {
        0 => cuboid(0.02, 0.04, 0.1),
        1 => icosphere(0.05, 2),
        2 => cylinder(0.02, 0.1, 24),
        _ => regular_tetrahedron(0.03),
    }
}

/// A deterministic permutation of `0..n` from `seed` (Fisher-Yates with an LCG).
fn permutation(n: usize, mut seed: u64) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let j = ((seed >> 33) % (i as u64 + 1)) as usize;
        p.swap(i, j);
    }
    p
}

fn config() -> ProptestConfig {
    ProptestConfig { cases: 64, ..ProptestConfig::default() }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn soups_of_moved_shapes_reweld_to_the_same_topology(
        k in 0usize..4,
        axis in prop::array::uniform3(-1.0f64..1.0),
        angle in -std::f64::consts::PI..std::f64::consts::PI,
        shift in prop::array::uniform3(-1.0f64..1.0),
        order_seed in any::<u64>(),
        flips in prop::collection::vec(any::<bool>(), 512),
    ) {
        let base = shape(k);
        let axis = Vec3::from(axis);
        let rot = if axis.norm() > 1e-3 {
            Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle)
        } else {
            Rotation3::identity()
        };
        let t = Translation3::new(shift[0], shift[1], shift[2]);
        let moved: Vec<Point3> = base.vertices.iter().map(|p| t * (rot * p)).collect();
        let n = base.faces.len();
        let mut soup_v = Vec::with_capacity(3 * n);
        let mut soup_f = Vec::with_capacity(n);
        let mut inward = 0usize;
        for (slot, &f) in permutation(n, order_seed).iter().enumerate() {
            let [a, b, c] = base.faces[f];
            let flip = flips[slot % flips.len()];
            inward += flip as usize;
            let corners = if flip { [a, c, b] } else { [a, b, c] };
            let first = soup_v.len() as u32;
            soup_v.extend(corners.iter().map(|&i| moved[i as usize]));
            soup_f.push([first, first + 1, first + 2]);
        }
        let l = from_triangles(soup_v, soup_f, &LoadOptions::default()).unwrap();
        let r = &l.report;
        prop_assert_eq!(l.mesh.vertices.len(), base.vertices.len());
        prop_assert_eq!(l.mesh.faces.len(), n);
        prop_assert!(r.closed);
        prop_assert_eq!((r.components, r.boundary_edges, r.non_manifold_edges), (1, 0, 0));
        prop_assert_eq!(r.welded_vertices, 3 * n - base.vertices.len());
        // The majority winding defines "inside out"; the minority is counted as reoriented.
        prop_assert_eq!(r.flipped_inside_out, 2 * inward > n);
        prop_assert_eq!(r.reoriented_faces, inward.min(n - inward));
        let v0 = signed_volume(&base);
        let v1 = signed_volume(&l.mesh);
        prop_assert!((v1 - v0).abs() <= 1e-9 * v0, "{} vs {}", v1, v0);
        // Re-serialising the result is a fixed point.
        let again = load(l.mesh.to_obj().as_bytes(), &LoadOptions::default()).unwrap();
        prop_assert_eq!(again.mesh.hash(), l.mesh.hash());
    }

    #[test]
    fn face_order_does_not_change_volume_or_com(k in 0usize..4, seed in any::<u64>()) {
        let base = shape(k);
        let mut shuffled = base.clone();
        shuffled.faces = permutation(base.faces.len(), seed).iter().map(|&f| base.faces[f]).collect();
        let a = from_triangles(base.vertices.clone(), base.faces.clone(), &LoadOptions::default()).unwrap();
        let b = from_triangles(shuffled.vertices, shuffled.faces, &LoadOptions::default()).unwrap();
        let pa = mass_properties(&a.mesh, a.report.closed);
        let pb = mass_properties(&b.mesh, b.report.closed);
        prop_assert!((pa.volume - pb.volume).abs() <= 1e-12 * pa.volume);
        prop_assert!((pa.center_of_mass - pb.center_of_mass).norm() <= 1e-12);
        prop_assert!((pa.inertia - pb.inertia).norm() <= 1e-12 * pa.inertia.norm());
    }

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        check_no_internal(&bytes)?;
    }

    #[test]
    fn obj_like_token_soups_never_panic(
        toks in prop::collection::vec(
            prop::sample::select(vec![
                "v", "vt", "vn", "f", "o", "mtllib", "#", "\\", "\n", "\r\n", " ", "\t", "0", "1",
                "2", "3", "-1", "-2", "-9", "1/1", "1//1", "2/2/2", "-1/-1/-1", "/", "//", "0.5",
                "1e999", "nan", "inf", "99999999999999999999", "4294967296", "\u{a0}", "solid",
                "facet", "outer", "loop", "vertex", "endloop", "endfacet", "é", "\u{0}",
            ]),
            0..80,
        ),
    ) {
        let text: String = toks.concat();
        check_no_internal(text.as_bytes())?;
        let spaced = toks.join(" ");
        check_no_internal(spaced.as_bytes())?;
    }

    #[test]
    fn binary_stls_with_random_coordinates_never_panic(
        coords in prop::collection::vec(any::<u32>(), 9..90),
    ) {
        let facets = coords.len() / 9;
        let mut bytes = vec![0u8; 80];
        bytes.extend_from_slice(&(facets as u32).to_le_bytes());
        for f in 0..facets {
            bytes.extend_from_slice(&[0u8; 12]);
            for c in &coords[9 * f..9 * f + 9] {
                bytes.extend_from_slice(&c.to_le_bytes()); // arbitrary f32 bit patterns
            }
            bytes.extend_from_slice(&[0u8; 2]);
        }
        check_no_internal(&bytes)?;
    }
}

fn check_no_internal(bytes: &[u8]) -> Result<(), TestCaseError> {
    match load(bytes, &LoadOptions::default()) {
        Ok(l) => {
            prop_assert!(!l.mesh.faces.is_empty());
            let n = l.mesh.vertices.len() as u32;
            prop_assert!(l.mesh.faces.iter().flatten().all(|&i| i < n));
            prop_assert!(l.mesh.vertices.iter().all(|p| p.coords.iter().all(|c| c.is_finite())));
        }
        Err(MeshError::Internal { detail }) => {
            return Err(TestCaseError::fail(format!("panicked inside: {detail}")));
        }
        Err(_) => {}
    }
    Ok(())
}

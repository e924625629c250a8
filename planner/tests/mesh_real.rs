//! Every real mesh of `../shared/meshes` loads with the facts its README states (welded
//! vertex counts, closed or not, components, inward winding fixed, inconsistent winding
//! fixed), plus the analytic oracles of `trimesh_box.obj` and `meshpy_tetrahedron.obj`.

#[path = "support/shared.rs"]
mod shared;

use planner::mass::{ComSource, mass_properties};
use planner::math::{Mat3, Point3, Vec3};
use planner::mesh::{LoadOptions, LoadedMesh, load};

fn read(name: &str) -> Option<Vec<u8>> {
    shared::read_shared_mesh(name)
}

fn load_named(name: &str) -> Option<LoadedMesh> {
    let bytes = read(name)?;
    Some(load(&bytes, &LoadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}")))
}

/// (file, welded vertices, faces, closed, components, inward), from the README, except
/// for gearbox and mount1: the README's "not closed, 9 (3) components" describe the file as
/// is; it contains 16 (4) faces with a repeated vertex index (`[a, a, b]` after welding)
/// which make 4- and 6-fold edges. The loader drops them (as DNaaS's `remove_bad_tris`
/// does) and the rest is watertight and one piece. The README figures themselves are
/// checked against the loader's topology with those faces kept, in `mesh::load`'s unit
/// tests.
const TABLE: &[(&str, usize, usize, bool, usize, bool)] = &[
    ("dnaas_bar_clamp.obj", 349, 694, true, 1, false),
    ("dnaas_endstop_holder.obj", 140, 284, true, 1, true),
    ("dnaas_spray.obj", 408, 812, true, 1, false),
    ("dnaas_gearbox.obj", 1906, 3880 - 16, true, 1, false),
    ("dnaas_nozzle.obj", 934, 1868, true, 1, false),
    ("dnaas_part1.obj", 1759, 3534, true, 1, true),
    ("dnaas_mount1.obj", 1397, 2830 - 4, true, 1, true),
    ("dnaas_pawn.obj", 6176, 12348, true, 1, false),
    ("dnaas_pipe_connector.obj", 7573, 15178, true, 1, true),
    ("dnaas_turbine_housing.obj", 12608, 25264, true, 1, false),
    ("dnaas_vase.obj", 8613, 17222, true, 1, false),
    ("dexnet_bar_clamp_raw.obj", 240, 476, true, 1, false),
    ("meshpy_tetrahedron.obj", 4, 4, true, 1, false),
    ("trimesh_box.obj", 8, 12, true, 1, false),
    ("ycb_004_sugar_box_textured.obj", 8194, 16384, true, 1, false),
];

#[test]
fn every_mesh_matches_its_readme_facts() {
    let mut bad = Vec::new();
    for &(name, verts, faces, closed, components, inward) in TABLE {
        let Some(l) = load_named(name) else { return };
        let r = &l.report;
        println!(
            "{name}: v {} f {} closed {} comps {} boundary {} nm {} dropped {} reoriented {} \
             inside_out {} warnings {:?}",
            l.mesh.vertices.len(),
            l.mesh.faces.len(),
            r.closed,
            r.components,
            r.boundary_edges,
            r.non_manifold_edges,
            r.dropped_faces,
            r.reoriented_faces,
            r.flipped_inside_out,
            r.warnings
        );
        let dropped = match name {
            "dnaas_gearbox.obj" => 16,
            "dnaas_mount1.obj" => 4,
            _ => 0,
        };
        assert_eq!(r.dropped_faces, dropped, "{name}: dropped faces");
        let got = (
            l.mesh.vertices.len(),
            l.mesh.faces.len(),
            r.closed,
            r.components,
            r.flipped_inside_out,
        );
        if got != (verts, faces, closed, components, inward) {
            bad.push(format!(
                "{name}: got {got:?}, want {:?}",
                (verts, faces, closed, components, inward)
            ));
        }
        let vol = planner::shapes::signed_volume(&l.mesh);
        assert!(vol > 0.0, "{name}: signed volume {vol} after repair");
        if closed {
            let m = mass_properties(&l.mesh, true);
            assert!((m.volume - vol).abs() <= 1e-9 * vol, "{name}");
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
}

#[test]
fn vase_has_its_inconsistent_faces_reoriented() {
    let Some(l) = load_named("dnaas_vase.obj") else { return };
    assert!(l.report.reoriented_faces > 0);
    assert!(!l.report.flipped_inside_out);
    assert!(l.report.warnings.iter().any(|w| w.contains("inconsistent winding")));
    // After repair every manifold edge is traversed in opposite directions by its two faces.
    let mut directed: Vec<(u32, u32)> =
        l.mesh.faces.iter().flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)]).collect();
    directed.sort_unstable();
    assert!(directed.windows(2).all(|w| w[0] != w[1]), "a directed edge appears twice");
}

#[test]
fn trimesh_box_is_an_exact_2m_cube() {
    let Some(l) = load_named("trimesh_box.obj") else { return };
    assert_eq!((l.mesh.vertices.len(), l.mesh.faces.len()), (8, 12));
    assert!(l.report.closed && l.report.warnings.is_empty(), "{:?}", l.report);
    let m = mass_properties(&l.mesh, true);
    assert!((m.volume - 8.0).abs() < 1e-12);
    assert!(m.center_of_mass.coords.norm() < 1e-12);
    // Cube of side 2, mass 8: I = m (2² + 2²) / 12 = 16/3 on the diagonal.
    assert!((m.inertia - Mat3::identity() * (16.0 / 3.0)).norm() < 1e-12);
}

#[test]
fn meshpy_tetrahedron_oracles() {
    let Some(l) = load_named("meshpy_tetrahedron.obj") else { return };
    let mesh = &l.mesh;
    let (lo, hi) = mesh.bounds().unwrap();
    assert_eq!((lo, hi), (Point3::new(-1.0, 0.0, 0.0), Point3::new(1.0, 1.0, 1.0)));
    assert_eq!(nalgebra::center(&lo, &hi), Point3::new(0.0, 0.5, 0.5));
    let centroid = mesh.vertices.iter().fold(Vec3::zeros(), |a, p| a + p.coords) / 4.0;
    assert!((centroid - Vec3::new(0.0, 0.25, 0.25)).norm() < 1e-15);
    let m = mass_properties(mesh, true);
    assert!((m.volume - 1.0 / 3.0).abs() < 1e-15);
    assert_eq!(m.com_source, ComSource::Volumetric);
    assert!((m.center_of_mass.coords - centroid).norm() < 1e-15);
    // §13.3 covariance [[1/30,0,0],[0,1/30,1/60],[0,1/60,1/30]]: this is the second moment
    // ∫ x xᵀ dV taken about the file origin (about the COM the yy entry would be
    // 1/30 - 1/48). Recover it from the COM covariance by the parallel-axis shift.
    let c = m.center_of_mass.coords;
    let about_origin = m.covariance() + m.volume * c * c.transpose();
    let oracle = Mat3::new(
        1.0 / 30.0,
        0.0,
        0.0, //
        0.0,
        1.0 / 30.0,
        1.0 / 60.0, //
        0.0,
        1.0 / 60.0,
        1.0 / 30.0,
    );
    assert!((about_origin - oracle).norm() < 1e-15, "{about_origin}");
}

#[test]
fn raw_bar_clamp_with_vertex_colours_loads() {
    let Some(l) = load_named("dexnet_bar_clamp_raw.obj") else { return };
    // 1428 vertex records (`v x y z r g b`) weld to 240 positions.
    assert_eq!(l.report.welded_vertices, 1428 - 240);
    assert!(l.report.closed);
}

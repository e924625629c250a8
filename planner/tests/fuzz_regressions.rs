//! Inputs found by the cargo-fuzz targets (`fuzz/`), reduced to what reproduced each finding,
//! so the stable test suite keeps them fixed.

use planner::mesh::{LoadOptions, MeshFormat, load};

/// Loads `text` as OBJ, then the canonical mesh written as OBJ again: the second load must
/// change nothing (same mesh, same hash), or a re-uploaded canonical mesh misses the cache.
fn assert_fixed_point(text: &str) {
    let opts = LoadOptions { format: Some(MeshFormat::Obj), ..Default::default() };
    let first = load(text.as_bytes(), &opts).unwrap_or_else(|e| panic!("{e}\n{text}"));
    let again = load(first.mesh.to_obj().as_bytes(), &opts).expect("canonical mesh loads");
    assert_eq!(again.mesh, first.mesh, "not a fixed point:\n{text}");
    assert_eq!(again.mesh.hash(), first.mesh.hash());
}

/// fuzz `mesh_load` (minimized from a crash of the fixed-point check): a face and its exact
/// duplicate form a closed patch of two faces and zero volume; the sign of the rounding noise
/// chose its winding, and the winding number about it (noise too) whether the third face lay
/// in a cavity: the canonical mesh loaded again chose otherwise.
#[test]
fn a_face_and_its_duplicate_keep_their_winding_on_reload() {
    let text = "f 1/2 4/1 3/2\nv 1 0. 0\nv 0 -0.1 0\nv -01 -1 0\nv .01 1 0\nv 0 .01 0\n\
                v 0 0. 0\nv 01 0 0\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1/2 4/1 3\n\
                f 02 4 11\nvt\nvt 0 1\nvt\nvt";
    assert_fixed_point(text);
    assert_fixed_point("v 0 0 0\nv 1 0 0\nv 0.3 0.7 0.1\nf 1 2 3\nf 1 2 3\n");
}

/// fuzz `params_json` (params written back as JSON did not read as the same values): serde_json
/// parsed some decimals to a neighbouring `f64` (best-effort rounding), so a params object
/// sent over HTTP could plan with, and hash, other numbers than the same text given as a CLI
/// flag (`str::parse`, correctly rounded). The workspace turns on `float_roundtrip`.
#[test]
fn json_params_read_the_same_numbers_as_the_flags() {
    use planner::params::{ParamOverrides, from_json};
    for text in ["0.11801793343883843", "0.011031496661141227", "0.19039120568052778"] {
        let json = format!(r#"{{"gripper": {{"width": {text}}}, "friction": {text}}}"#);
        let p = from_json::<ParamOverrides>(json.as_bytes()).expect("params read").apply();
        let flag: f64 = text.parse().expect("a number");
        assert_eq!(p.gripper.width.to_bits(), flag.to_bits(), "gripper width {text}");
        assert_eq!(p.friction.to_bits(), flag.to_bits(), "friction {text}");
        assert_eq!(serde_json::to_string(&p.friction).expect("a number"), text);
    }
}

/// fuzz `mesh_load` (the fixed-point check again): a lone face whose first corner lies on the
/// surface of a closed piece (here on an edge of the tetrahedron's top face). The solid angle
/// of a face seen from a point in its plane jumped by 2 pi with the sign of the rounding
/// noise, so whether the lone face lay "inside" the piece, and with it its winding, changed
/// once the tetrahedron was wound outward.
#[test]
fn a_face_starting_on_a_closed_surface_keeps_its_winding_on_reload() {
    let tetra = "v -1.01 -0.01 0.01\nv 0.01 -0.01 0.01\nv -0.01 0.01 0.01\nv 0 0 -0.01\n\
                 f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    let lone = "v 0 0 0.01\nv 0.01 0.1 0\nv 0 -0.01 0.01\n";
    assert_fixed_point(&format!("{tetra}{lone}f 5 6 2\nf 7 6 5\nf 7 5 6\n"));
    assert_fixed_point(&format!("{tetra}{lone}f 5 6 2\n"));
    assert_fixed_point(&format!("{tetra}{lone}f 5 2 6\n"));
}

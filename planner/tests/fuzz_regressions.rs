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

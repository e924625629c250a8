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

/// fuzz `mesh_load`: a patch whose signed volume is zero up to rounding (here one triangle
/// whose plane passes through the centre of its bounding box, which the volume is taken
/// about) was turned by the sign of the rounding noise, which differs with the order of the
/// corners: loading the canonical mesh again flipped it back.
#[test]
fn a_patch_of_zero_volume_keeps_its_winding_on_reload() {
    let steps = [0.1, 0.3, 0.7, 1.1, 1.3, 0.01, 0.07, 2.9];
    for a in steps {
        for c in steps {
            // Corners on the plane x = 2y, which holds the bounding-box centre (a, a/2, c/2).
            let p = [[0.0, 0.0, 0.0], [2.0 * a, a, 0.0], [2.0 * a, a, c]];
            for order in [[1, 2, 3], [2, 3, 1], [3, 1, 2], [1, 3, 2], [3, 2, 1], [2, 1, 3]] {
                let mut text = String::new();
                for v in p {
                    text += &format!("v {} {} {}\n", v[0], v[1], v[2]);
                }
                text += &format!("f {} {} {}\n", order[0], order[1], order[2]);
                assert_fixed_point(&text);
            }
        }
    }
}

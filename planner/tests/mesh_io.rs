//! Formats, units and the hash: an OBJ, a binary STL and an ASCII STL of the same triangles
//! load to the same canonical mesh and hash; writing the canonical mesh as OBJ and loading it
//! again changes nothing; the hash is deterministic and pinned.

#[path = "support/shared.rs"]
mod shared;

use planner::math::Point3;
use planner::mesh::{LoadOptions, Mesh, MeshFormat, MeshHash, Units, detect_format, load};
use planner::shapes::{cuboid, icosphere};

fn stl_binary(m: &Mesh) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(m.faces.len() as u32).to_le_bytes());
    for f in 0..m.faces.len() {
        out.extend_from_slice(&[0u8; 12]); // normal: ignored by the reader
        for p in m.triangle(f) {
            for c in [p.x, p.y, p.z] {
                out.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0u8; 2]);
    }
    out
}

fn stl_ascii(m: &Mesh) -> String {
    let mut s = String::from("solid generated\n");
    for f in 0..m.faces.len() {
        s += "  facet normal 0 0 0\n    outer loop\n";
        for p in m.triangle(f) {
            s += &format!("      vertex {} {} {}\n", p.x, p.y, p.z);
        }
        s += "    endloop\n  endfacet\n";
    }
    s + "endsolid generated\n"
}

fn load_default(bytes: &[u8]) -> planner::mesh::LoadedMesh {
    load(bytes, &LoadOptions::default()).unwrap()
}

#[test]
fn obj_and_both_stls_of_a_box_hash_the_same() {
    // Coordinates exact in f32, since binary STL stores f32.
    let m = cuboid(1.0, 2.0, 4.0);
    let obj = m.to_obj();
    let bin = stl_binary(&m);
    let ascii = stl_ascii(&m);
    assert_eq!(detect_format(obj.as_bytes()), MeshFormat::Obj);
    assert_eq!(detect_format(&bin), MeshFormat::StlBinary);
    assert_eq!(detect_format(ascii.as_bytes()), MeshFormat::StlAscii);
    let a = load_default(obj.as_bytes());
    let b = load_default(&bin);
    let c = load_default(ascii.as_bytes());
    // Same triangles, face for face (vertices renumbered by first use).
    assert_eq!(a.mesh.faces.len(), m.faces.len());
    for f in 0..m.faces.len() {
        assert_eq!(a.mesh.triangle(f), m.triangle(f));
    }
    assert_eq!(b.mesh, a.mesh);
    assert_eq!(c.mesh, a.mesh);
    assert_eq!(b.mesh.hash(), a.mesh.hash());
    assert_eq!(c.mesh.hash(), a.mesh.hash());
    // The STL soups were welded: 36 records -> 8 vertices.
    assert_eq!(b.report.welded_vertices, 28);
    // A binary STL whose header starts with "solid" is still binary (decided by size).
    let mut tricky = bin.clone();
    tricky[..5].copy_from_slice(b"solid");
    assert_eq!(load_default(&tricky).mesh.hash(), a.mesh.hash());
}

#[test]
fn re_serialising_the_canonical_mesh_changes_nothing() {
    let mut inputs: Vec<(String, Vec<u8>)> = vec![
        ("icosphere".into(), icosphere(0.05, 3).to_obj().into_bytes()),
        ("cuboid".into(), cuboid(0.02, 0.04, 0.1).to_obj().into_bytes()),
    ];
    for name in
        ["dnaas_vase.obj", "dnaas_endstop_holder.obj", "dnaas_gearbox.obj", "trimesh_box.obj"]
    {
        if let Some(b) = shared::read_shared_mesh(name) {
            inputs.push((name.into(), b));
        }
    }
    for (name, bytes) in inputs {
        let first = load_default(&bytes);
        let text = first.mesh.to_obj();
        let second = load_default(text.as_bytes());
        assert_eq!(second.mesh, first.mesh, "{name}");
        assert_eq!(second.mesh.hash(), first.mesh.hash(), "{name}");
        assert_eq!(second.report.reoriented_faces, 0, "{name}");
        assert!(!second.report.flipped_inside_out, "{name}");
        assert_eq!(second.report.welded_vertices, 0, "{name}");
        assert_eq!(second.mesh.to_obj(), text, "{name}");
        // Loading is deterministic.
        assert_eq!(load_default(&bytes), first, "{name}");
    }
}

#[test]
fn vertex_record_order_and_unused_vertices_do_not_change_the_hash() {
    let canonical = load_default(cuboid(1.0, 1.0, 1.0).to_obj().as_bytes()).mesh;
    // Same triangles, vertex records reversed, a duplicate and an unused vertex added,
    // faces written as quads where possible would change the triangles; keep triangles.
    let n = canonical.vertices.len();
    let mut s = String::from("v 9 9 9\n");
    for v in canonical.vertices.iter().rev() {
        s += &format!("v {} {} {}\n", v.x, v.y, v.z);
    }
    s += &format!(
        "v {} {} {}\n",
        canonical.vertices[0].x, canonical.vertices[0].y, canonical.vertices[0].z
    );
    for f in &canonical.faces {
        // record of vertex i is at line 2 + (n - 1 - i), i.e. index n + 1 - i
        let idx = |i: u32| n + 1 - i as usize;
        s += &format!("f {} {} {}\n", idx(f[0]), idx(f[1]), idx(f[2]));
    }
    let l = load_default(s.as_bytes());
    assert_eq!(l.mesh, canonical);
    assert_eq!(l.mesh.hash(), canonical.hash());
    assert!(l.report.warnings.iter().any(|w| w.contains("removed 1 unused")), "{:?}", l.report);
}

#[test]
fn the_hash_is_pinned() {
    // The canonical form and hash are a wire contract (DESIGN §3): changing either must be
    // a deliberate, versioned decision.
    let raw = cuboid(1.0, 2.0, 3.0);
    let h = raw.hash();
    assert_eq!(h.to_string(), "e9b9ea14ca8ef827db8d06c4e91ee1cbbe8b1cb96b0293d931b01c8fb38152ae");
    assert_eq!(h.to_string().parse::<MeshHash>().unwrap(), h);
    // The canonical form of the same box (vertices renumbered by first use).
    let canonical = load_default(raw.to_obj().as_bytes()).mesh.hash();
    assert_eq!(
        canonical.to_string(),
        "fc8d93e8fc44e26f6c07033fd117d1dfedd7d7b03b3b8be14307129e095883da"
    );
}

#[test]
fn units_scale_to_metres() {
    let src = "v 0 0 0\nv 1000 0 0\nv 0 10 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    let mm = load(src.as_bytes(), &LoadOptions { units: Units::Mm, ..Default::default() }).unwrap();
    assert_eq!(mm.mesh.vertices[2], Point3::new(1.0, 0.0, 0.0));
    assert!(mm.mesh.vertices.contains(&Point3::new(0.0, 0.01, 0.0)));
    let cm = load(src.as_bytes(), &LoadOptions { units: Units::Cm, ..Default::default() }).unwrap();
    assert!(cm.mesh.vertices.contains(&Point3::new(10.0, 0.0, 0.0)));
    let m = load_default(src.as_bytes());
    assert!(m.mesh.vertices.contains(&Point3::new(1000.0, 0.0, 0.0)));
}

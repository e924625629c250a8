//! One test per class of bad input (DESIGN §7), including the exact inputs that crash or
//! fool other OBJ parsers (reliability-and-ui §A4). Each must give its typed error, with the
//! offending line or value in the message.

use planner::math::Point3;
use planner::mesh::{
    IndexKind, Limits, LoadOptions, Location, MeshError, MeshFormat, Units, from_triangles, load,
};

fn obj(src: &str) -> Result<planner::mesh::LoadedMesh, MeshError> {
    load(src.as_bytes(), &LoadOptions::default())
}

fn err(src: &[u8]) -> MeshError {
    load(src, &LoadOptions::default()).expect_err("must be refused")
}

const TRI: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";

#[test]
fn a4_relative_normal_index_before_the_start() {
    // tobj 4.0.5 panics on this (overflow) in debug builds.
    let e = err(b"v 0 0 01\nvn 0 0 1\nf 1/1/-5");
    assert_eq!(
        e,
        MeshError::IndexOutOfRange {
            at: Location::Line(3),
            kind: IndexKind::Normal,
            index: -5,
            count: 1
        }
    );
    assert_eq!(e.to_string(), "line 3: normal index -5 is out of range (1 defined)");
}

#[test]
fn a4_relative_vertex_index_before_the_start() {
    // obj 0.10.2 accepts this.
    let e = err(format!("{TRI}f -1 -2 -9\n").as_bytes());
    assert_eq!(
        e,
        MeshError::IndexOutOfRange {
            at: Location::Line(4),
            kind: IndexKind::Vertex,
            index: -9,
            count: 3
        }
    );
}

#[test]
fn a4_index_overflowing_every_integer() {
    let e = err(format!("{TRI}f 1 2 99999999999999999999\n").as_bytes());
    assert!(matches!(
        e,
        MeshError::IndexOverflow { at: Location::Line(4), kind: IndexKind::Vertex, .. }
    ));
    assert!(e.to_string().contains("99999999999999999999"), "{e}");
    // Fits i64 but not u32: out of range, not a wrap-around.
    let e = err(format!("{TRI}f 1 2 4294967297\n").as_bytes());
    assert!(matches!(e, MeshError::IndexOutOfRange { index: 4294967297, .. }), "{e:?}");
}

#[test]
fn a4_index_zero() {
    let e = err(format!("{TRI}f 0 1 2\n").as_bytes());
    assert_eq!(e, MeshError::ZeroIndex { at: Location::Line(4), kind: IndexKind::Vertex });
    let e = err(format!("{TRI}vt 0 0\nf 1/0 2/1 3/1\n").as_bytes());
    assert_eq!(e, MeshError::ZeroIndex { at: Location::Line(5), kind: IndexKind::Texture });
}

#[test]
fn a4_non_finite_coordinates() {
    for (src, bad) in [
        ("v nan 0 0\n", f64::NAN),
        ("v inf 0 0\n", f64::INFINITY),
        ("v 0 -inf 0\n", f64::NEG_INFINITY),
        ("v 0 0 1e999\n", f64::INFINITY),
    ] {
        let e = obj(&format!("{src}v 1 0 0\nv 0 1 0\nf 1 2 3\n")).unwrap_err();
        match e {
            MeshError::NonFiniteCoordinate { at: Location::Line(1), value } => {
                assert!(value.to_bits() == bad.to_bits() || (value.is_nan() && bad.is_nan()))
            }
            other => panic!("{src}: {other:?}"),
        }
    }
}

#[test]
fn a4_malformed_numbers() {
    let e = err(b"v a b c\n");
    assert_eq!(e, MeshError::MalformedNumber { at: Location::Line(1), text: "a".into() });
    assert_eq!(e.to_string(), "line 1: `a` is not a number");
    let e = err(b"v 1,5 0 0\n");
    assert!(matches!(e, MeshError::MalformedNumber { .. }));
    assert_eq!(err(b"v 1 2\n"), MeshError::TooFewCoordinates { at: Location::Line(1), found: 2 });
}

#[test]
fn a4_two_vertex_face() {
    let e = err(format!("{TRI}f 1 2\n").as_bytes());
    assert_eq!(e, MeshError::FaceTooFewVertices { at: Location::Line(4), found: 2 });
}

#[test]
fn a4_face_with_one_repeated_vertex_and_zero_area_faces() {
    assert_eq!(
        err(format!("{TRI}f 1 1 1\n").as_bytes()),
        MeshError::AllFacesDegenerate { faces: 1 }
    );
    // Collinear: three distinct vertices, zero area.
    let e = err(b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n");
    assert_eq!(e, MeshError::AllFacesDegenerate { faces: 2 });
    // Degenerate faces beside good ones are dropped and counted.
    let l = obj(&format!("{TRI}v 2 0 0\nf 1 2 3\nf 1 2 4\nf 2 2 3\n")).unwrap();
    assert_eq!((l.mesh.faces.len(), l.report.dropped_faces), (1, 2));
    assert!(l.report.warnings.iter().any(|w| w.contains("dropped 2 degenerate")));
}

#[test]
fn a4_nbsp_then_o() {
    // obj 0.10.2 panics in release ("start byte index 1 is not a char boundary").
    let e = err(&[0xC2, 0xA0, 0x6F]);
    assert!(matches!(e, MeshError::UnknownFormat { at: Location::Line(1), .. }), "{e:?}");
}

#[test]
fn non_utf8_and_binary_garbage() {
    assert_eq!(err(b"v 0 0 0\n\xff\xfe 1\n"), MeshError::NotUtf8 { line: 2, offset: 8 });
    assert_eq!(err(b"v 0 0 0\nf\x001 2 3\n"), MeshError::BinaryGarbage { line: 2, byte: 0 });
    let e = err(&[0x7f, b'E', b'L', b'F', 2, 1, 1, 0]);
    assert!(matches!(e, MeshError::BinaryGarbage { line: 1, byte: 0x7f }), "{e:?}");
}

#[test]
fn empty_files_and_files_without_faces() {
    assert_eq!(err(b""), MeshError::Empty);
    assert_eq!(err(b"  \r\n# only a comment\n\t\n"), MeshError::Empty);
    assert_eq!(err(TRI.as_bytes()), MeshError::NoFaces { vertices: 3 });
    assert_eq!(err(b"mtllib a.mtl\no thing\n"), MeshError::NoFaces { vertices: 0 });
    assert!(matches!(err(b"hello world\n"), MeshError::UnknownFormat { .. }));
}

#[test]
fn face_indices_out_of_range() {
    let e = err(format!("{TRI}f 1 2 4\n").as_bytes());
    assert_eq!(
        e,
        MeshError::IndexOutOfRange {
            at: Location::Line(4),
            kind: IndexKind::Vertex,
            index: 4,
            count: 3
        }
    );
    let e = err(format!("{TRI}f 1/3 2/3 3/3\n").as_bytes());
    assert!(matches!(e, MeshError::IndexOutOfRange { kind: IndexKind::Texture, count: 0, .. }));
    let e = err(format!("{TRI}f 1/x 2 3\n").as_bytes());
    assert_eq!(e, MeshError::MalformedIndex { at: Location::Line(4), text: "1/x".into() });
}

#[test]
fn coordinates_beyond_the_limit_after_unit_scaling() {
    let src = "v 0 0 0\nv 2000 0 0\nv 0 1 0\nf 1 2 3\n";
    let e = obj(src).unwrap_err();
    assert_eq!(
        e,
        MeshError::CoordinateOutOfRange { at: Location::Line(2), value: 2000.0, limit: 1000.0 }
    );
    // In millimetres the same file is 2 m wide: accepted.
    let opts = LoadOptions { units: Units::Mm, ..Default::default() };
    assert!(load(src.as_bytes(), &opts).is_ok());
}

#[test]
fn explicit_limits_on_bytes_faces_and_vertices() {
    let quad = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
    let with =
        |limits: Limits| load(quad.as_bytes(), &LoadOptions { limits, ..Default::default() });
    let d = Limits::default();
    assert_eq!(
        with(Limits { max_bytes: 10, ..d }).unwrap_err(),
        MeshError::TooLarge { bytes: quad.len(), limit: 10 }
    );
    assert_eq!(
        with(Limits { max_faces: 1, ..d }).unwrap_err(),
        MeshError::TooManyFaces { at: Location::Line(5), limit: 1 }
    );
    assert_eq!(
        with(Limits { max_vertices: 2, ..d }).unwrap_err(),
        MeshError::TooManyVertices { at: Location::Line(3), limit: 2 }
    );
    assert!(with(Limits { max_faces: 2, max_vertices: 4, max_bytes: quad.len(), ..d }).is_ok());
}

#[test]
fn stl_specific_errors() {
    let opts = LoadOptions { format: Some(MeshFormat::StlBinary), ..Default::default() };
    assert_eq!(load(b"short", &opts).unwrap_err(), MeshError::StlSize { bytes: 5, declared: None });
    let mut bin = vec![0u8; 84];
    assert_eq!(err(&bin), MeshError::NoFaces { vertices: 0 });
    bin[80] = 1;
    bin.extend([0u8; 50]);
    // One facet, all corners at the origin.
    assert_eq!(err(&bin), MeshError::AllFacesDegenerate { faces: 1 });
    bin[84 + 12..84 + 16].copy_from_slice(&f32::NAN.to_le_bytes());
    assert!(matches!(err(&bin), MeshError::NonFiniteCoordinate { at: Location::Facet(0), .. }));
    let ascii = b"solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0\nendloop\nendfacet\n";
    assert_eq!(err(ascii), MeshError::TooFewCoordinates { at: Location::Line(4), found: 2 });
    let ascii = b"solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\n";
    assert_eq!(err(ascii), MeshError::FaceTooFewVertices { at: Location::Line(6), found: 2 });
    let ascii = b"solid s\nfacet normal 0 0 1\nendfacet\nendsolid\n";
    assert!(matches!(err(ascii), MeshError::StlSyntax { at: Location::Line(3), .. }));
}

#[test]
fn in_memory_triangles_are_validated_too() {
    let o = LoadOptions::default();
    let p = |x: f64| Point3::new(x, 0.0, 0.0);
    let tri = vec![p(0.0), Point3::new(1.0, 0.0, 0.0), Point3::new(0.0, 1.0, 0.0)];
    assert_eq!(
        from_triangles(tri.clone(), vec![[0, 1, 3]], &o).unwrap_err(),
        MeshError::IndexOutOfRange {
            at: Location::Face(0),
            kind: IndexKind::Vertex,
            index: 3,
            count: 3
        }
    );
    let mut nan = tri.clone();
    nan[2].z = f64::NAN;
    assert!(matches!(
        from_triangles(nan, vec![[0, 1, 2]], &o).unwrap_err(),
        MeshError::NonFiniteCoordinate { at: Location::Vertex(2), .. }
    ));
    assert_eq!(
        from_triangles(tri.clone(), vec![], &o).unwrap_err(),
        MeshError::NoFaces { vertices: 3 }
    );
    assert_eq!(
        from_triangles(tri, vec![[0, 0, 1]], &o).unwrap_err(),
        MeshError::AllFacesDegenerate { faces: 1 }
    );
}

#[test]
fn open_non_manifold_and_multi_component_meshes_are_accepted_with_warnings() {
    let l = obj(&format!("{TRI}f 1 2 3\n")).unwrap();
    assert!(!l.report.closed);
    assert_eq!(l.report.boundary_edges, 3);
    assert!(
        l.report.warnings.iter().any(|w| w.contains("open (3 boundary edges)")),
        "{:?}",
        l.report
    );
    // Three fins on one edge.
    let fins = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n";
    let l = obj(fins).unwrap();
    assert_eq!(l.report.non_manifold_edges, 1);
    assert!(l.report.warnings.iter().any(|w| w.contains("non-manifold")));
    // Two disjoint tetrahedra.
    let mut two = String::new();
    for k in 0..2 {
        let x = 3.0 * k as f64;
        two += &format!("v {x} 0 0\nv {} 0 0\nv {x} 1 0\nv {x} 0 1\n", x + 1.0);
        let b = 4 * k;
        two += &format!("f {} {} {}\nf {} {} {}\n", b + 1, b + 3, b + 2, b + 1, b + 2, b + 4);
        two += &format!("f {} {} {}\nf {} {} {}\n", b + 1, b + 4, b + 3, b + 2, b + 3, b + 4);
    }
    let l = obj(&two).unwrap();
    assert_eq!((l.report.components, l.report.closed), (2, true));
    assert!(l.report.warnings.iter().any(|w| w.contains("2 separate components")));
}

#[test]
fn absurd_scale_warns_but_loads() {
    let cube = |s: f64| {
        let m = planner::shapes::cuboid(s, s, s);
        m.to_obj()
    };
    let huge = obj(&cube(500.0)).unwrap();
    assert!(
        huge.report.warnings.iter().any(|w| w.contains("did you mean --units mm?")),
        "{:?}",
        huge.report.warnings
    );
    let opts = LoadOptions { units: Units::Mm, ..Default::default() };
    let fine = load(cube(50.0).as_bytes(), &opts).unwrap();
    assert!(fine.report.warnings.is_empty(), "{:?}", fine.report.warnings);
    let tiny = obj(&cube(1e-4)).unwrap();
    assert!(tiny.report.warnings.iter().any(|w| w.contains("under 1 mm")));
}

#[test]
fn winding_is_not_propagated_across_non_manifold_edges() {
    // Two unit boxes touching along one edge (x = 1, y = 1): that edge has four faces. The
    // second box is wound inward; each box is fixed on its own.
    let a = planner::shapes::cuboid(1.0, 1.0, 1.0);
    let mut vertices: Vec<Point3> =
        a.vertices.iter().map(|p| Point3::new(p.x + 0.5, p.y + 0.5, p.z + 0.5)).collect();
    vertices.extend(a.vertices.iter().map(|p| Point3::new(p.x + 1.5, p.y + 1.5, p.z + 0.5)));
    let mut faces = a.faces.clone();
    faces.extend(a.faces.iter().map(|f| [f[0] + 8, f[2] + 8, f[1] + 8]));
    let l = from_triangles(vertices, faces, &LoadOptions::default()).unwrap();
    let r = &l.report;
    assert_eq!(l.mesh.vertices.len(), 14);
    assert_eq!((r.non_manifold_edges, r.boundary_edges, r.components), (1, 0, 1));
    assert!(!r.closed);
    assert!(r.flipped_inside_out);
    assert_eq!(r.reoriented_faces, 0);
    let v = planner::shapes::signed_volume(&l.mesh);
    assert!((v - 2.0).abs() < 1e-12, "{v}");
}

//! The wording of mesh and parameter messages as a user reads them: a binary STL whose
//! facet count disagrees with its size is named as such, the unit hint never suggests the
//! unit already in use and speaks the caller's language (CLI flag or HTTP query), a file
//! declared as one format but holding another is refused naming both, and huge or tiny
//! numbers are written compactly.

use planner::mesh::{Declared, HintStyle, LoadOptions, MeshError, MeshFormat, Units, load};
use planner::params::PlanParams;
use planner::pipeline::PlanError;

fn cube(s: f64) -> String {
    planner::shapes::cuboid(s, s, s).to_obj()
}

fn warnings(obj: &str, units: Units, hints: HintStyle) -> Vec<String> {
    load(obj.as_bytes(), &LoadOptions { units, hints, ..Default::default() })
        .unwrap()
        .report
        .warnings
}

/// A binary STL of 3 facets whose header declares 5 (a truncated download).
fn truncated_stl() -> Vec<u8> {
    let mut bin = vec![0u8; 84 + 50 * 3];
    bin[..5].copy_from_slice(b"solid");
    bin[80..84].copy_from_slice(&5u32.to_le_bytes());
    for f in 0..3 {
        let rec = 84 + 50 * f;
        for (k, v) in [[0.0f32, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]].iter().enumerate() {
            for (j, c) in v.iter().enumerate() {
                let o = rec + 12 + 12 * k + 4 * j;
                bin[o..o + 4].copy_from_slice(&(c + f as f32 * 0.02).to_le_bytes());
            }
        }
    }
    bin
}

#[test]
fn a_binary_stl_of_the_wrong_size_is_named_as_a_binary_stl() {
    let bin = truncated_stl();
    for format in [None, Some(MeshFormat::StlBinary)] {
        let e = load(&bin, &LoadOptions { format, ..Default::default() }).unwrap_err();
        assert_eq!(e, MeshError::StlSize { bytes: 234, declared: Some(5) }, "{format:?}");
        let msg = e.to_string();
        assert!(msg.contains("binary STL") && msg.contains("5 facets"), "{msg}");
        assert!(!msg.contains("UTF-8"), "{msg}");
    }
    // A file declared STL (by its extension or `?format=stl`) is read as one too.
    let f = Declared::Stl.resolve(&bin).unwrap();
    assert_eq!(f, MeshFormat::StlBinary);
}

#[test]
fn the_unit_hint_never_suggests_the_unit_in_use() {
    for units in [Units::M, Units::Cm, Units::Mm] {
        let name = match units {
            Units::M => "m",
            Units::Cm => "cm",
            Units::Mm => "mm",
        };
        // Side lengths that are tiny (under 1 mm) and huge (over 10 m) in metres.
        for side_m in [1e-5, 100.0] {
            let side = side_m / units.to_metres();
            let w = warnings(&cube(side), units, HintStyle::Flags);
            let scale = w.iter().find(|w| w.contains("tiny") || w.contains("huge"));
            let scale = scale.unwrap_or_else(|| panic!("{name} {side_m}: no scale warning: {w:?}"));
            assert!(!scale.contains(&format!("--units {name}?")), "{name}: {scale}");
            assert!(scale.contains(&format!("read in {name}")), "{name}: {scale}");
        }
    }
    // Where another unit fixes it, it is suggested.
    let w = warnings(&cube(0.001), Units::Mm, HintStyle::Flags);
    assert!(w.iter().any(|w| w.contains("did you mean --units m?")), "{w:?}");
    let w = warnings(&cube(500.0), Units::M, HintStyle::Flags);
    assert!(w.iter().any(|w| w.contains("did you mean --units mm?")), "{w:?}");
}

#[test]
fn http_hints_name_the_query_parameter_not_a_flag() {
    for (side, units) in [(500.0, Units::M), (0.001, Units::Mm), (1e-5, Units::M)] {
        let w = warnings(&cube(side), units, HintStyle::Query);
        assert!(!w.is_empty());
        for w in &w {
            assert!(!w.contains("--"), "a CLI flag in an HTTP warning: {w}");
        }
    }
    let w = warnings(&cube(500.0), Units::M, HintStyle::Query);
    assert!(w.iter().any(|w| w.contains("?units=mm")), "{w:?}");
}

#[test]
fn python_hints_name_the_keyword_argument() {
    let w = warnings(&cube(500.0), Units::M, HintStyle::Keyword);
    assert!(w.iter().any(|w| w.contains("did you mean units=\"mm\"?")), "{w:?}");
    for w in &w {
        assert!(!w.contains("--") && !w.contains("?units"), "another surface's hint: {w}");
    }
}

#[test]
fn a_file_extension_declares_its_format_in_any_case() {
    use std::path::Path;
    assert_eq!(Declared::from_extension(Path::new("a/part.OBJ")), Some(Declared::Obj));
    assert_eq!(Declared::from_extension(Path::new("part.stl")), Some(Declared::Stl));
    assert_eq!(Declared::from_extension(Path::new("part.Stl")), Some(Declared::Stl));
    assert_eq!(Declared::from_extension(Path::new("part.ply")), None);
    assert_eq!(Declared::from_extension(Path::new("part")), None);
}

#[test]
fn a_declared_format_that_disagrees_with_the_bytes_is_refused_naming_both() {
    let obj = cube(0.05);
    let e = Declared::Stl.resolve(obj.as_bytes()).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("STL") && msg.contains("OBJ"), "{msg}");
    assert!(matches!(e, MeshError::FormatMismatch { .. }), "{e:?}");
    // A valid binary STL declared as OBJ.
    let mut bin = truncated_stl();
    bin[80..84].copy_from_slice(&3u32.to_le_bytes());
    let msg = Declared::Obj.resolve(&bin).unwrap_err().to_string();
    assert!(msg.contains("binary STL") && msg.contains("OBJ"), "{msg}");
    // Agreeing declarations pass; ASCII STL is an STL.
    assert_eq!(Declared::Obj.resolve(obj.as_bytes()), Ok(MeshFormat::Obj));
    assert_eq!(Declared::Stl.resolve(&bin), Ok(MeshFormat::StlBinary));
    let ascii = b"solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n";
    assert_eq!(Declared::Stl.resolve(ascii), Ok(MeshFormat::StlAscii));
}

#[test]
fn huge_and_tiny_numbers_are_written_compactly() {
    let e = load(b"v 0 0 0\nv 1e300 0 0\nv 0 1 0\nf 1 2 3\n", &LoadOptions::default());
    let msg = e.unwrap_err().to_string();
    assert!(msg.len() < 120 && msg.contains("1e300"), "{} chars: {msg}", msg.len());
    let digits = "9".repeat(300);
    let src = format!("v 0 0 0\nv {digits} 0 0\nv 0 1 0\nf 1 2 3\n");
    let msg = load(src.as_bytes(), &LoadOptions::default()).unwrap_err().to_string();
    assert!(msg.len() < 120, "{} chars: {msg}", msg.len());

    let mut p = PlanParams::default();
    p.gripper.width = 1e300;
    let msg = p.validate().unwrap_err().to_string();
    assert!(msg.len() < 120 && msg.contains("1e300"), "{} chars: {msg}", msg.len());
    p.gripper.width = 1e-300;
    let msg = p.validate().unwrap_err().to_string();
    assert!(msg.len() < 120 && msg.contains("1e-300"), "{} chars: {msg}", msg.len());
}

/// A reason is said once: the planner's top-level error shows its cause in its own text
/// and does not also expose it as a `source` (a `{:#}` chain would print it twice).
#[test]
fn a_refusal_reason_is_not_repeated_by_its_error_chain() {
    let e: PlanError = MeshError::Empty.into();
    let shown = format!("{:#}", anyhow_like(&e));
    assert_eq!(shown.matches("the file is empty").count(), 1, "{shown}");
}

/// `{:#}` the way anyhow renders a chain: each source after ": ".
fn anyhow_like(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cur = c.source();
    }
    s
}

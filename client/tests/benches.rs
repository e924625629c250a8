//! The bench binaries a newcomer runs first: `dnaas-bench` times generated parts when no real
//! meshes are at hand (and says so), refuses a `--meshes` that is not a folder, and
//! `dnaas-fig5` writes a PNG of the spray bottle's histograms (when `../shared` is there).

use std::process::{Command, Output};

#[path = "../../planner/tests/support/shared.rs"]
mod shared;

fn run(bin: &str, args: &[&str], cwd: &std::path::Path) -> Output {
    Command::new(bin).args(args).current_dir(cwd).output().expect("run the bench")
}

#[test]
fn dnaas_bench_times_generated_parts_without_real_meshes() {
    // A folder with no ../shared/meshes beside it.
    let dir = tempfile::tempdir().unwrap();
    let o = run(
        env!("CARGO_BIN_EXE_dnaas-bench"),
        &["--max-level", "0", "--repeat", "1", "--threads", "1"],
        dir.path(),
    );
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{err}");
    assert!(err.contains("timing generated parts"), "no note on stderr: {err}");
    let row = |name: &str| out.lines().find(|l| l.starts_with(&format!("| {name} |")));
    let cylinder = row("cylinder 3x6 cm").unwrap_or_else(|| panic!("no cylinder row:\n{out}"));
    assert!(cylinder.contains("| 284 |"), "{cylinder}");
    assert!(row("box 3x4x6 cm").is_some(), "{out}");
}

#[test]
fn a_meshes_flag_that_is_not_a_folder_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nowhere");
    let m = missing.to_str().unwrap();
    for bin in [env!("CARGO_BIN_EXE_dnaas-bench"), env!("CARGO_BIN_EXE_dnaas-fig5")] {
        let o = run(bin, &["--meshes", m], dir.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{bin} accepted {m}");
        assert!(err.contains(&format!("--meshes {m}: not a folder")), "{bin}: {err}");
    }
}

#[test]
fn dnaas_fig5_writes_a_png_of_three_histograms() {
    let Some(meshes) = shared::shared_meshes("dnaas-fig5") else { return };
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("fig5.png");
    let args = ["--meshes", meshes.to_str().unwrap(), "--seeds", "1", "--out"];
    let mut args: Vec<&str> = args.to_vec();
    args.push(png.to_str().unwrap());
    let o = run(env!("CARGO_BIN_EXE_dnaas-fig5"), &args, dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    for opening in ["| 2 cm |", "| 4 cm |", "| 6 cm |"] {
        assert!(out.contains(opening), "no {opening} row:\n{out}");
    }
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(&bytes[12..16], b"IHDR");
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert_eq!((width, height), (900, 40 + 3 * 200 + 50));
}

/// `dnaas-bench --request` prints its three tables: the step-by-step profile with 1 and 2
/// threads, the whole `dnaas` process, and the growth table whose faces multiply by 4 per
/// level with a time and a peak memory per row.
#[test]
fn dnaas_bench_request_profiles_whole_requests() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(
        env!("CARGO_BIN_EXE_dnaas-bench"),
        &["--request", "--max-level", "0", "--repeat", "1"],
        dir.path(),
    );
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{err}");
    let cells = |l: &str| -> Vec<String> {
        l.trim_matches('|').split('|').map(|c| c.trim().to_string()).collect()
    };
    let profile: Vec<Vec<String>> = out
        .lines()
        .take_while(|l| !l.starts_with("Whole process"))
        .filter(|l| l.starts_with("| cylinder 3x6 cm | 284 |"))
        .map(cells)
        .collect();
    assert_eq!(profile.len(), 2, "one profile row per thread count:\n{out}");
    for row in &profile {
        // 3 label columns, 15 steps, the request: every one a time.
        let t: Vec<f64> = row[3..].iter().map(|c| c.parse().unwrap()).collect();
        assert_eq!(t.len(), 16, "{row:?}");
        assert!(t.iter().all(|&x| x >= 0.0) && t[15] > 0.0, "{row:?}");
        assert!(t[15] >= t[1], "the request is shorter than its parse: {row:?}");
    }
    assert!(out.contains("Whole process"), "{out}");
    let growth: Vec<Vec<String>> = out
        .lines()
        .skip_while(|l| !l.starts_with("Growth"))
        .filter(|l| l.starts_with("| cylinder"))
        .map(cells)
        .collect();
    let faces: Vec<usize> = growth.iter().map(|r| r[1].parse().unwrap()).collect();
    assert_eq!(faces, [284, 1136, 4544], "{out}");
    for r in &growth {
        let (ms, peak): (f64, f64) = (r[2].parse().unwrap(), r[4].parse().unwrap());
        assert!(ms > 0.0 && peak > 0.0, "{r:?}");
    }
}

//! Embeds the web viewer at compile time: every file under `<workspace>/web/static/`, plus
//! three.js (`three.module.js`, the `three.core.js` it imports, `OrbitControls.js`) from
//! `web/node_modules/three`, served under `/assets/`. When three.js is missing, `npm ci` is tried once (only when `npm` and
//! `web/package-lock.json` exist); when the viewer still cannot be assembled, a fallback
//! index page explaining how to get it is embedded instead, with a cargo warning. So
//! `cargo build` never fails for lack of npm.
//!
//! Output: `$OUT_DIR/web_assets.rs`, a table of `(url path, content, etag)`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

const THREE: &str = "node_modules/three/build/three.module.js";
/// `three.module.js` starts with `import ... from './three.core.js'` (three r17x and later).
const CORE: &str = "node_modules/three/build/three.core.js";
const ORBIT: &str = "node_modules/three/examples/jsm/controls/OrbitControls.js";

const FALLBACK: &str = "<!doctype html>
<html lang=\"en\"><head><meta charset=\"utf-8\"><title>dnaas-rs</title></head>
<body style=\"font-family: sans-serif; max-width: 44em; margin: 3em auto\">
<h1>dnaas-rs</h1>
<p>The web viewer was not embedded in this build: <code>web/static/</code> or three.js
(<code>web/node_modules/three</code>) was missing when the coordinator was compiled.</p>
<p>To get it: install Node.js and npm, run <code>npm ci --prefix web</code> in the
repository, then rebuild the coordinator (<code>cargo build -p coordinator</code>).</p>
<p>The HTTP API works without it: see <a href=\"/api/openapi.json\">/api/openapi.json</a>.</p>
</body></html>
";

fn main() {
    let manifest =
        PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into()));
    let workspace = manifest.parent().map(Path::to_path_buf).unwrap_or_else(|| manifest.clone());
    let web = workspace.join("web");
    println!("cargo:rerun-if-changed=build.rs");
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").unwrap_or_else(|_| ".".into()));
    if !web.is_dir() {
        // No web/ yet: rerun when anything in the workspace changes (it may appear in a merge).
        println!("cargo:rerun-if-changed={}", workspace.display());
    }
    let mut assets: Vec<(String, PathBuf)> = Vec::new();
    let static_dir = web.join("static");
    if static_dir.is_dir() {
        collect(&static_dir, &static_dir, &mut assets);
    }
    let has_index = assets.iter().any(|(url, _)| url == "/index.html");
    if has_index && !web.join(THREE).is_file() {
        try_npm(&web, &out_dir);
    }
    let three_ok =
        web.join(THREE).is_file() && web.join(CORE).is_file() && web.join(ORBIT).is_file();
    if web.is_dir() {
        println!("cargo:rerun-if-changed={}", static_dir.display());
        println!("cargo:rerun-if-changed={}", web.join("package-lock.json").display());
        if three_ok {
            println!(
                "cargo:rerun-if-changed={}",
                web.join("node_modules/three/package.json").display()
            );
        } else {
            // Watch web/ itself (small without three.js), so `npm ci` by hand is picked up.
            println!("cargo:rerun-if-changed={}", web.display());
        }
    }
    let viewer = has_index && three_ok;
    if viewer {
        assets.push(("/assets/three.module.js".into(), web.join(THREE)));
        assets.push(("/assets/three.core.js".into(), web.join(CORE)));
        assets.push(("/assets/OrbitControls.js".into(), web.join(ORBIT)));
    } else {
        let why =
            if !has_index { "web/static/index.html is missing" } else { "three.js is missing" };
        println!("cargo:warning=web viewer not embedded ({why}); serving a fallback page at /");
        assets.retain(|(url, _)| url != "/index.html");
    }
    assets.sort();

    let mut out = String::from("/// Embedded files: (url path, content, etag).\n");
    out.push_str("pub(crate) static ASSETS: &[(&str, &[u8], &str)] = &[\n");
    for (url, path) in &assets {
        let bytes = std::fs::read(path).unwrap_or_default();
        let _ = writeln!(
            out,
            "    ({url:?}, include_bytes!({:?}), \"\\\"{:016x}\\\"\"),",
            path.display().to_string(),
            fnv(&bytes)
        );
    }
    if !viewer {
        let _ = writeln!(
            out,
            "    (\"/index.html\", {:?}.as_bytes(), \"\\\"{:016x}\\\"\"),",
            FALLBACK,
            fnv(FALLBACK.as_bytes())
        );
    }
    out.push_str("];\n");
    let _ = writeln!(
        out,
        "/// The real viewer is embedded (not the fallback page).\npub(crate) const VIEWER: bool = {viewer};"
    );
    let dest = PathBuf::from(std::env::var("OUT_DIR").unwrap_or_else(|_| ".".into()))
        .join("web_assets.rs");
    if let Err(e) = std::fs::write(&dest, out) {
        panic!("cannot write {}: {e}", dest.display());
    }
}

/// Every regular file under `dir`, as (url path relative to `root`, file path).
fn collect(root: &Path, dir: &Path, out: &mut Vec<(String, PathBuf)>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            collect(root, &p, out);
        } else if let (true, Ok(rel)) = (p.is_file(), p.strip_prefix(root)) {
            let url: Vec<String> =
                rel.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
            out.push((format!("/{}", url.join("/")), p.clone()));
        }
    }
}

/// `npm ci --prefix web`, when npm and the lock file exist; tried once per lock file (a
/// marker in `OUT_DIR` remembers a failure, so an offline machine does not retry each build).
fn try_npm(web: &Path, out_dir: &Path) {
    let Ok(lock) = std::fs::read(web.join("package-lock.json")) else {
        println!(
            "cargo:warning=web/node_modules/three is missing and there is no web/package-lock.json"
        );
        return;
    };
    let marker = out_dir.join("npm-ci-failed");
    let tag = format!("{:016x}", fnv(&lock));
    if std::fs::read_to_string(&marker).is_ok_and(|t| t == tag) {
        println!(
            "cargo:warning=`npm ci` failed before for this lock file; run `npm ci --prefix web` by hand"
        );
        return;
    }
    let status = Command::new("npm")
        .arg("ci")
        .arg("--prefix")
        .arg(web)
        .stdout(std::process::Stdio::from(std::io::stderr()))
        .status();
    let failed = match status {
        Ok(s) if s.success() => return,
        Ok(s) => format!("`npm ci --prefix {}` failed ({s})", web.display()),
        Err(e) => format!("npm is not available ({e}): cannot fetch three.js"),
    };
    println!("cargo:warning={failed}");
    let _ = std::fs::write(&marker, tag);
}

/// FNV-1a 64: a content hash for ETags (no dependency needed at build time).
fn fnv(bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(0xcbf2_9ce4_8422_2325_u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

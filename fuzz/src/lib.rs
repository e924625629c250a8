//! Shared checks of the fuzz targets (`fuzz_targets/`) and the seed generator
//! (`src/bin/seeds.rs`): what must hold of every successfully loaded mesh, and the table of
//! wire message types the protocol target decodes.
//!
//! A target fails on a panic (libFuzzer's panic hook aborts, even inside the planner's
//! `catch_unwind`), on a failed invariant below, on a timeout (`-timeout`) or on memory
//! (`-rss_limit_mb`).

use std::fmt::Debug;

use planner::mesh::{LoadOptions, LoadedMesh, MeshFormat, load};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// What every loaded mesh must satisfy: finite coordinates within the limit, faces of three
/// distinct in-range vertices, every vertex used, and a report whose counts agree with the mesh.
pub fn check_loaded(m: &LoadedMesh, opts: &LoadOptions) {
    let mesh = &m.mesh;
    assert!(!mesh.faces.is_empty(), "a loaded mesh has faces");
    let limit = opts.limits.max_abs_coordinate.0;
    for v in &mesh.vertices {
        for c in [v.x, v.y, v.z] {
            assert!(c.is_finite() && c.abs() <= limit, "coordinate {c} out of range");
        }
    }
    let mut used = vec![false; mesh.vertices.len()];
    for f in &mesh.faces {
        for &i in f {
            assert!((i as usize) < mesh.vertices.len(), "face index {i} out of range");
            used[i as usize] = true;
        }
        assert!(f[0] != f[1] && f[1] != f[2] && f[0] != f[2], "degenerate face {f:?}");
    }
    assert!(used.iter().all(|&u| u), "every vertex is used by a face");
    let r = &m.report;
    assert!(r.components >= 1 && r.components <= mesh.faces.len());
    if r.closed {
        assert_eq!((r.boundary_edges, r.non_manifold_edges), (0, 0), "closed with open edges");
    }
}

/// Loads `bytes`, checks the result, and checks that the canonical mesh is a fixed point:
/// written as OBJ and loaded again it gives the same mesh and hash (the coordinator's cache
/// key of a re-uploaded canonical mesh).
pub fn load_and_check(bytes: &[u8], opts: &LoadOptions) {
    let Ok(m) = load(bytes, opts) else { return };
    check_loaded(&m, opts);
    let hash = m.mesh.hash();
    let again_opts =
        LoadOptions { format: Some(MeshFormat::Obj), units: Default::default(), ..*opts };
    let again = match load(m.mesh.to_obj().as_bytes(), &again_opts) {
        Ok(a) => a,
        Err(e) => panic!("the canonical mesh does not load again: {e}"),
    };
    assert_eq!(again.mesh, m.mesh, "the canonical mesh is not a fixed point of load");
    assert_eq!(again.mesh.hash(), hash);
}

/// Decodes `bytes` as a `T`; when that succeeds, the value re-encodes and decodes to the same
/// value (compared through `Debug`, so NaN equals NaN) and the same bytes.
pub fn roundtrip<T: Serialize + DeserializeOwned + Debug>(bytes: &[u8]) {
    let Ok(v) = protocol::decode::<T>(bytes) else { return };
    let once = protocol::encode(&v);
    let w: T = match protocol::decode(&once) {
        Ok(w) => w,
        Err(e) => panic!("a re-encoded {} does not decode: {e}", std::any::type_name::<T>()),
    };
    assert_eq!(format!("{v:?}"), format!("{w:?}"), "decode(encode(v)) != v");
    assert_eq!(protocol::encode(&w), once, "encoding is not stable");
}

macro_rules! wire_types {
    ($($t:ident),* $(,)?) => {
        /// Every message type that crosses the wire (or is stored through the codec), in the
        /// order of the protocol target's selector byte.
        pub const WIRE_TYPES: &[&str] = &[$(stringify!($t)),*];

        /// Decodes `bytes` as the wire type number `selector % WIRE_TYPES.len()`.
        pub fn decode_as(selector: u8, bytes: &[u8]) {
            use protocol::msg::*;
            let mut i = selector as usize % WIRE_TYPES.len();
            $(
                if i == 0 {
                    return roundtrip::<$t>(bytes);
                }
                i -= 1;
            )*
            unreachable!("{i}");
        }
    };
}

wire_types!(
    Submission,
    SubmitReply,
    StatusReply,
    JobList,
    JobEvent,
    ClaimRequest,
    ClaimReply,
    RenewRequest,
    RenewReply,
    CompleteRequest,
    CompleteReply,
    MeshBlob,
    GraspsReply,
    WorkerList,
    TaskSpec,
    TaskOutput,
    JobStatus,
    Lease,
);

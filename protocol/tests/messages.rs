//! Every message type survives encode → decode unchanged, and its bytes equal the golden
//! bytes in `tests/golden/messages.txt` (a change there is a wire change: bump
//! `FORMAT_VERSION`, then re-bless with `DNAAS_BLESS=1 cargo test -p protocol --test
//! messages`); other versions, truncation and garbage are refused with a clear error.

use planner::mesh::{MeshHash, MeshReport};
use planner::params::PlanParams;
use protocol::msg::*;
use protocol::payload::{
    Candidate, Collision as CollideResult, ComSource, Grasp, Mass, Metric, Pose as PoseInfo,
    Prepared, Quality as RobustQuality, RobustInput,
};
use protocol::{
    CodecError, FORMAT_VERSION, JobId, ParamsHash, RECORD_VERSION, TaskId, TaskStage, WorkerId,
    decode, decode_record, encode, encode_record, record_to_wire,
};
use serde::Serialize;
use serde::de::DeserializeOwned;

thread_local! {
    /// `(name, encoded bytes)` of every message round-tripped, in order.
    static SEEN: std::cell::RefCell<Vec<(String, Vec<u8>)>> = const { std::cell::RefCell::new(Vec::new()) };
}

fn round_trip<T: Serialize + DeserializeOwned + PartialEq + std::fmt::Debug>(msg: T) {
    let bytes = encode(&msg);
    let back: T = decode(&bytes).unwrap();
    assert_eq!(back, msg);
    // Truncation is always detected.
    if bytes.len() > 1 {
        assert!(decode::<T>(&bytes[..bytes.len() - 1]).is_err(), "{msg:?} truncated decoded");
    }
    let ty = std::any::type_name::<T>().rsplit("::").next().unwrap_or("?").to_string();
    SEEN.with(|s| {
        let mut s = s.borrow_mut();
        let n = s.iter().filter(|(name, _)| name.starts_with(&format!("{ty}#"))).count();
        s.push((format!("{ty}#{n}"), bytes));
    });
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Compares the messages seen with the golden file (or writes it, with `DNAAS_BLESS=1`).
fn check_golden(seen: &[(String, Vec<u8>)]) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/messages.txt");
    let now: String = seen.iter().map(|(name, b)| format!("{name} {}\n", hex(b))).collect();
    let header = format!(
        "# wire format version {FORMAT_VERSION}: `name hex` per message (protocol/tests/messages.rs)\n"
    );
    let now = header + &now;
    if std::env::var_os("DNAAS_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &now).unwrap();
        return;
    }
    let golden = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (bless with DNAAS_BLESS=1)", path.display()));
    let golden_lines: Vec<&str> = golden.lines().collect();
    for (i, line) in now.lines().enumerate() {
        let g = golden_lines.get(i).copied().unwrap_or("<missing>");
        assert_eq!(
            line,
            g,
            "the wire encoding changed at line {} of {}: if that is meant, bump FORMAT_VERSION \
             (protocol/src/codec.rs) and re-bless with DNAAS_BLESS=1",
            i + 1,
            path.display()
        );
    }
    assert_eq!(
        now.lines().count(),
        golden_lines.len(),
        "messages were removed from the golden set"
    );
}

fn job() -> JobId {
    JobId::new("j-1").unwrap()
}

fn task() -> TaskId {
    TaskId { job: job(), stage: TaskStage::Sample(2), chunk: 9 }
}

fn grasp() -> Grasp {
    Grasp {
        center: [0.0, 0.01, 0.02],
        axis: [0.0, 1.0, 0.0],
        width: 0.05,
        contacts: [[0.0, -0.01, 0.02], [0.0, 0.03, 0.02]],
        normals: [[-0.0, -1.0, -0.0], [0.0, 1.0, 0.0]],
    }
}

#[test]
fn every_message_round_trips() {
    let mesh = MeshHash([7; 32]);
    let ph = ParamsHash::new("0".repeat(64)).unwrap();
    let params = PlanParams { seed: 99, com: Some([0.1, 0.2, 0.3]), ..PlanParams::default() };
    round_trip(SubmitRequest {
        mesh: MeshSource::Bytes { data: b"v 0 0 0".to_vec(), obj: true },
        params: params.clone(),
    });
    round_trip(SubmitRequest { mesh: MeshSource::Hash(mesh), params: params.clone() });
    round_trip(SubmitReply::Accepted {
        job: job(),
        mesh_hash: mesh,
        params_hash: ph.clone(),
        warnings: vec!["open".into()],
    });
    let refused =
        Refused { code: Refusal::QueueFull, message: "full".into(), retry_after_ms: Some(500) };
    round_trip(SubmitReply::Refused(refused.clone()));
    let status = JobStatus {
        job: job(),
        state: JobState::Running,
        progress: vec![StageProgress { stage: "sample".into(), done: 3, total: 10 }],
        error: None,
        mesh_hash: mesh,
        params_hash: ph.clone(),
        created_ms: 1,
    };
    round_trip(StatusReply::Status(status.clone()));
    round_trip(StatusReply::Refused(refused.clone()));
    round_trip(JobList { jobs: vec![status] });
    round_trip(JobEvent::Progress(vec![StageProgress {
        stage: "robust".into(),
        done: 1,
        total: 2,
    }]));
    round_trip(JobEvent::Done { mesh_hash: mesh, params_hash: ph.clone() });
    round_trip(JobEvent::Failed { reason: "flat".into() });
    round_trip(JobEvent::Cancelled);
    let w = WorkerId::new("w-1").unwrap();
    round_trip(ClaimRequest { worker: w.clone(), slots: 2, capacity: 4 });
    let pose = PoseInfo {
        probability: 0.5,
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        translation: [0.0, 0.0, 0.01],
    };
    let specs = vec![
        TaskSpec::Prepare { mesh, params: params.clone() },
        TaskSpec::Sample { mesh, params: params.clone(), round: 1, start: 500, end: 1000 },
        TaskSpec::Collide {
            mesh,
            params: params.clone(),
            poses: vec![pose.clone()],
            items: vec![(3, grasp())],
        },
        TaskSpec::Robust {
            mesh,
            params: params.clone(),
            com: [0.0; 3],
            inputs: vec![RobustInput {
                id: 0,
                center: grasp().center,
                axis: grasp().axis,
                approach_angle: 0.3,
            }],
        },
        TaskSpec::Noop,
    ];
    round_trip(ClaimReply {
        leases: specs
            .into_iter()
            .map(|spec| Lease { task: task(), attempt: 3, lease_ms: 10_000, spec })
            .collect(),
    });
    round_trip(RenewRequest { worker: w.clone(), leases: vec![(task(), 3)] });
    round_trip(RenewReply { valid: vec![true, false] });
    let q = RobustQuality {
        metric: Metric::Epsilon,
        mean: 0.01,
        std: 0.001,
        samples: 10,
        ci95: [0.009, 0.011],
        early_stop: false,
    };
    for outcome in [
        TaskOutcome::Done(TaskOutput::Collide(vec![CollideResult {
            pool_index: 3,
            approach_angle: Some(0.5),
            crane: vec![(1, [0.0, 0.0, -1.0])],
        }])),
        TaskOutcome::Done(TaskOutput::Robust(vec![q])),
        TaskOutcome::Done(TaskOutput::Noop),
        TaskOutcome::Failed { retryable: false, message: "flat mesh".into() },
        TaskOutcome::Released,
    ] {
        let results = vec![TaskResult { task: task(), attempt: 1, outcome }];
        round_trip(CompleteRequest { worker: w.clone(), results });
    }
    round_trip(CompleteRequest { worker: w.clone(), results: Vec::new() });
    let acks =
        vec![ResultAck::Accepted, ResultAck::Stale, ResultAck::Duplicate, ResultAck::Unknown];
    round_trip(CompleteReply { acks });
    round_trip(MeshBlob {
        hash: mesh,
        vertices: vec![[0.0, 1.0, 2.0]],
        faces: vec![[0, 0, 0]],
        report: MeshReport::default(),
    });
    round_trip(GraspsReply::List(vec![GraspSetEntry {
        params_hash: ph,
        job: job(),
        created_ms: 5,
    }]));
    round_trip(GraspsReply::Refused(refused));
    round_trip(WorkerList {
        workers: vec![WorkerInfo { worker: w, alive: true, slots: 2, busy: 1, completed: 7 }],
    });
    // Results of the other two stages (their payload types are protocol's own).
    let prepared = Prepared {
        mass: Mass {
            volume: 1e-6,
            center_of_mass: [0.0, 0.0, 0.005],
            com_source: ComSource::Volumetric,
            inertia: [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]],
            principal_axes: [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
            principal_moments: [1.0, 2.0, 3.0],
        },
        com: [0.0, 0.0, 0.005],
        com_source: ComSource::User,
        poses: vec![pose],
    };
    let candidate = Candidate { round: 1, point: 700, sub: 2, grasp: grasp() };
    for output in [TaskOutput::Prepare(prepared), TaskOutput::Sample(vec![candidate])] {
        round_trip(output);
    }
    // The stored layout of a group's results (a record: these bytes after its version).
    let stored = StoredResult { task: task(), output: encode_record(&TaskOutput::Noop) };
    round_trip(ResultBatch { results: vec![stored] });
    check_golden(&SEEN.with(|s| s.borrow().clone()));
}

/// Records carry their own version; the kinds served as stored (mesh blobs, grasp sets)
/// have the same encoding as their wire message beyond that byte.
#[test]
fn records_are_versioned_apart_and_served_records_match_the_wire() {
    let blob = MeshBlob {
        hash: MeshHash([3; 32]),
        vertices: vec![[0.0, 1.0, 2.0]],
        faces: vec![[0, 0, 0]],
        report: MeshReport::default(),
    };
    let rec = encode_record(&blob);
    assert_eq!(rec[0], RECORD_VERSION);
    assert_eq!(decode_record::<MeshBlob>(&rec).unwrap(), blob);
    assert_eq!(record_to_wire(&rec).unwrap(), encode(&blob));
    let list = GraspsReply::List(Vec::new());
    assert_eq!(record_to_wire(&encode_record(&list)).unwrap(), encode(&list));
    // A record is not a message, nor the other way round.
    assert_ne!(FORMAT_VERSION, RECORD_VERSION);
    assert!(matches!(decode::<MeshBlob>(&rec), Err(CodecError::UnknownVersion { .. })));
    assert!(matches!(
        decode_record::<MeshBlob>(&encode(&blob)),
        Err(CodecError::UnknownVersion { .. })
    ));
    assert!(record_to_wire(&encode(&blob)).is_err(), "a wire message taken as a record");
}

#[test]
fn other_versions_and_garbage_are_refused() {
    let mut bytes = encode(&RenewReply { valid: vec![true] });
    assert_eq!(decode::<RenewReply>(&[]), Err(CodecError::Empty));
    bytes[0] = 7;
    let e = decode::<RenewReply>(&bytes).unwrap_err();
    assert_eq!(e, CodecError::UnknownVersion { found: 7, expected: FORMAT_VERSION });
    assert!(e.to_string().contains("version 7"));
    let mut extra = encode(&ResultAck::Accepted);
    extra.push(0);
    assert_eq!(decode::<ResultAck>(&extra), Err(CodecError::Trailing(1)));
    assert!(matches!(
        decode::<ClaimReply>(&[FORMAT_VERSION, 0xff, 0xff, 0xff]),
        Err(CodecError::Malformed(_))
    ));
    // An id that breaks a key expression is refused when decoded, not only when built.
    let sneaky = encode(&"j/1".to_string());
    assert!(decode::<JobId>(&sneaky).is_err());
}

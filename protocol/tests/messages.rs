//! Every message type survives encode → decode unchanged; other versions, truncation and
//! garbage are refused with a clear error.

use planner::grasp::Grasp;
use planner::math::{Point3, Vec3};
use planner::mesh::{MeshHash, MeshReport};
use planner::params::Metric;
use planner::params::PlanParams;
use planner::pipeline::{CollideResult, PoseInfo};
use planner::robust::{RobustInput, RobustQuality};
use protocol::msg::*;
use protocol::{CodecError, JobId, ParamsHash, TaskId, TaskStage, WorkerId, decode, encode};
use serde::Serialize;
use serde::de::DeserializeOwned;

fn round_trip<T: Serialize + DeserializeOwned + PartialEq + std::fmt::Debug>(msg: T) {
    let bytes = encode(&msg);
    let back: T = decode(&bytes).unwrap();
    assert_eq!(back, msg);
    // Truncation is always detected.
    if bytes.len() > 1 {
        assert!(decode::<T>(&bytes[..bytes.len() - 1]).is_err(), "{msg:?} truncated decoded");
    }
}

fn job() -> JobId {
    JobId::new("j-1").unwrap()
}

fn task() -> TaskId {
    TaskId { job: job(), stage: TaskStage::Sample(2), chunk: 9 }
}

fn grasp() -> Grasp {
    Grasp {
        center: Point3::new(0.0, 0.01, 0.02),
        axis: Vec3::y(),
        width: 0.05,
        contacts: [Point3::new(0.0, -0.01, 0.02), Point3::new(0.0, 0.03, 0.02)],
        normals: [-Vec3::y(), Vec3::y()],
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
            poses: vec![pose],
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
        round_trip(CompleteRequest { worker: w.clone(), task: task(), attempt: 1, outcome });
    }
    for r in [
        CompleteReply::Accepted,
        CompleteReply::Stale,
        CompleteReply::Duplicate,
        CompleteReply::Unknown,
    ] {
        round_trip(r);
    }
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
        workers: vec![WorkerInfo { worker: w, alive: true, capacity: 2, busy: 1, completed: 7 }],
    });
}

#[test]
fn other_versions_and_garbage_are_refused() {
    let mut bytes = encode(&RenewReply { valid: vec![true] });
    assert_eq!(decode::<RenewReply>(&[]), Err(CodecError::Empty));
    bytes[0] = 2;
    let e = decode::<RenewReply>(&bytes).unwrap_err();
    assert_eq!(e, CodecError::UnknownVersion { found: 2, expected: 1 });
    assert!(e.to_string().contains("version 2"));
    let mut extra = encode(&CompleteReply::Accepted);
    extra.push(0);
    assert_eq!(decode::<CompleteReply>(&extra), Err(CodecError::Trailing(1)));
    assert!(matches!(decode::<ClaimReply>(&[1, 0xff, 0xff, 0xff]), Err(CodecError::Malformed(_))));
    // An id that breaks a key expression is refused when decoded, not only when built.
    let sneaky = encode(&"j/1".to_string());
    assert!(decode::<JobId>(&sneaky).is_err());
}

//! Engine tests without Zenoh or sled: a simulated worker computes real tasks with the
//! planner, and faults are injected as events (expired leases, stale and duplicate
//! results, failures, worker loss, restart).

use planner::mesh::{LoadOptions, from_triangles};
use planner::output::GraspSet;
use planner::params::PlanParams;
use planner::pipeline::PreparedMesh;
use planner::pipeline::local::{Chunking, plan};
use planner::shapes::cuboid;
use protocol::msg::{
    CompleteReply, CompleteRequest, JobState, Lease, RenewRequest, ResultAck, StatusReply,
    SubmitReply, TaskOutcome, TaskOutput, TaskResult,
};
use protocol::{JobId, WorkerId};

use super::*;

fn mesh() -> PreparedMesh {
    let m = cuboid(0.03, 0.045, 0.1);
    PreparedMesh::new(from_triangles(m.vertices, m.faces, &LoadOptions::default()).unwrap())
        .unwrap()
}

fn params() -> PlanParams {
    PlanParams { grasps: 12, seed: 3, ..PlanParams::default() }
}

/// A pool that takes several sample chunks to fill, so that chunks are in flight together.
fn wide() -> PlanParams {
    PlanParams { grasps: 400, ..params() }
}

fn record(id: &str, mesh: &PreparedMesh, params: &PlanParams) -> JobRecord {
    JobRecord {
        id: JobId::new(id).unwrap(),
        kind: JobKind::Plan {
            mesh: mesh.summary(),
            params: params.clone(),
            params_hash: ParamsHash::new(planner::pipeline::params_hash(params)).unwrap(),
        },
        state: JobState::Queued,
        error: None,
        created_ms: 0,
        progress: Vec::new(),
    }
}

fn cfg() -> EngineConfig {
    EngineConfig {
        chunking: Chunking { points_per_chunk: 1000, collide_per_chunk: 4, robust_per_chunk: 4 },
        ..EngineConfig::default()
    }
}

struct Harness {
    engine: Engine,
    token: Token,
    now: u64,
    commands: Vec<Command>,
}

impl Harness {
    fn new(epoch: u32) -> Harness {
        Harness { engine: Engine::new(cfg(), epoch), token: 0, now: 1_000, commands: Vec::new() }
    }

    fn send(&mut self, make: impl FnOnce(Token) -> Event) -> Vec<Reply> {
        self.token += 1;
        let t = self.token;
        self.engine.handle(self.now, make(t));
        self.collect(t)
    }

    fn collect(&mut self, t: Token) -> Vec<Reply> {
        let cmds = self.engine.take_commands();
        let mut out = Vec::new();
        for c in cmds {
            match c {
                Command::Reply { token, reply } if token == t => out.push(reply),
                other => self.commands.push(other),
            }
        }
        out
    }

    fn claim(&mut self, worker: &str, slots: u32) -> Vec<Lease> {
        let w = WorkerId::new(worker).unwrap();
        match self
            .send(|token| Event::Claim { token, worker: w, slots, capacity: slots, wait_until: 0 })
            .pop()
        {
            Some(Reply::Claim(c)) => c.leases,
            other => panic!("unexpected {other:?}"),
        }
    }

    fn complete(&mut self, worker: &str, lease: &Lease, outcome: TaskOutcome) -> ResultAck {
        let req = CompleteRequest {
            worker: WorkerId::new(worker).unwrap(),
            results: vec![TaskResult { task: lease.task.clone(), attempt: lease.attempt, outcome }],
        };
        match self.send(|token| Event::Complete { token, req: Box::new(req) }).pop() {
            Some(Reply::Complete(CompleteReply { acks })) if acks.len() == 1 => acks[0],
            other => panic!("unexpected {other:?}"),
        }
    }

    fn finished_set(&self) -> Option<GraspSet> {
        self.commands.iter().find_map(|c| match c {
            Command::PersistGraspSet { set, .. } => Some((**set).clone()),
            _ => None,
        })
    }

    fn state(&mut self, job: &str) -> JobState {
        let job = JobId::new(job).unwrap();
        match self.send(|token| Event::Status { token, job }).pop() {
            Some(Reply::Status(StatusReply::Status(s))) => s.state,
            other => panic!("unexpected {other:?}"),
        }
    }
}

fn compute(mesh: &PreparedMesh, lease: &Lease) -> TaskOutcome {
    TaskOutcome::Done(worker::compute::compute(&lease.spec, Some(mesh)).unwrap())
}

/// A result is accepted, unless it is of a sample chunk retired while it was leased (its
/// round ended when earlier chunks filled the pool): that one is stale.
fn accepted_or_retired(ack: ResultAck, lease: &Lease) {
    let retired = ack == ResultAck::Stale && matches!(lease.task.stage, TaskStage::Sample(_));
    assert!(ack == ResultAck::Accepted || retired, "{ack:?} for {:?}", lease.task);
}

fn drive(h: &mut Harness, mesh: &PreparedMesh, worker: &str) {
    for _ in 0..10_000 {
        let leases = h.claim(worker, 3);
        if leases.is_empty() {
            return;
        }
        for l in &leases {
            accepted_or_retired(h.complete(worker, l, compute(mesh, l)), l);
        }
    }
    panic!("job did not converge");
}

fn local(mesh: &PreparedMesh, params: &PlanParams) -> GraspSet {
    plan(mesh, params, Chunking::default(), |_| {}).unwrap()
}

fn without_timings(mut s: GraspSet) -> GraspSet {
    s.timings_ms = Default::default();
    s
}

#[test]
fn engine_result_equals_the_local_plan() {
    let m = mesh();
    let p = params();
    let mut h = Harness::new(1);
    let r = h.send(|token| Event::Submit { token, record: record("j1", &m, &p) });
    assert!(matches!(r[0], Reply::Submit(SubmitReply::Accepted { .. })));
    assert!(
        matches!(h.commands[0], Command::PersistJob(_)),
        "the job is persisted before the reply"
    );
    drive(&mut h, &m, "w1");
    let set = h.finished_set().expect("no grasp set");
    assert_eq!(without_timings(set), without_timings(local(&m, &p)));
    assert_eq!(h.state("j1"), JobState::Done);
    // The Done publication comes after the grasp set is persisted.
    let persist =
        h.commands.iter().position(|c| matches!(c, Command::PersistGraspSet { .. })).unwrap();
    let done = h
        .commands
        .iter()
        .position(|c| matches!(c, Command::Publish { event: JobEvent::Done { .. }, .. }))
        .unwrap();
    assert!(persist < done);
}

#[test]
fn sampling_runs_beside_prepare_and_collision_checks_wait_for_both() {
    let m = mesh();
    let p = params();
    let mut h = Harness::new(1);
    h.send(|token| Event::Submit { token, record: record("j", &m, &p) });
    let (prepare, mut sampling): (Vec<Lease>, Vec<Lease>) =
        h.claim("w", 64).into_iter().partition(|l| l.task.stage == TaskStage::Prepare);
    assert_eq!(prepare.len(), 1, "one prepare task");
    assert!(!sampling.is_empty(), "the first sampling round starts with the prepare task");
    assert!(sampling.iter().all(|l| l.task.stage == TaskStage::Sample(0)));
    // Every sampling round ends (chunks in reverse order) before the poses arrive: no
    // collision check may be handed out without them.
    while !sampling.is_empty() {
        for l in sampling.iter().rev() {
            assert_eq!(h.complete("w", l, compute(&m, l)), ResultAck::Accepted);
        }
        sampling = h.claim("w", 64);
        assert!(
            sampling.iter().all(|l| matches!(l.task.stage, TaskStage::Sample(_))),
            "a collision check before the prepare result: {:?}",
            sampling.iter().map(|l| l.task.stage).collect::<Vec<_>>()
        );
    }
    assert_eq!(h.complete("w", &prepare[0], compute(&m, &prepare[0])), ResultAck::Accepted);
    drive(&mut h, &m, "w");
    let set = h.finished_set().expect("no grasp set");
    assert_eq!(without_timings(set), without_timings(local(&m, &p)));
}

#[test]
fn stale_attempt_is_rejected_after_the_lease_expires() {
    // One task, so the next claim can only get it again.
    let m = mesh();
    let mut h = Harness::new(1);
    h.send(|token| Event::Submit { token, record: noop("j1", 1) });
    let first = h.claim("slow", 1).remove(0);
    h.now += cfg().lease_ms + 1;
    h.engine.tick(h.now);
    h.now += cfg().backoff_base_ms + 1;
    h.engine.tick(h.now);
    let second = h.claim("fast", 1).remove(0);
    assert_eq!(second.task, first.task);
    assert_ne!(second.attempt, first.attempt);
    assert_eq!(h.complete("fast", &second, compute(&m, &second)), ResultAck::Accepted);
    assert_eq!(h.complete("slow", &first, compute(&m, &first)), ResultAck::Stale);
    assert_eq!(h.complete("fast", &second, compute(&m, &second)), ResultAck::Duplicate);
}

#[test]
fn renewal_keeps_a_lease_alive_and_fails_for_others() {
    let m = mesh();
    let mut h = Harness::new(1);
    h.send(|token| Event::Submit { token, record: record("j1", &m, &params()) });
    let l = h.claim("w", 1).remove(0);
    for _ in 0..5 {
        h.now += cfg().lease_ms / 2;
        let req = RenewRequest {
            worker: WorkerId::new("w").unwrap(),
            leases: vec![(l.task.clone(), l.attempt), (l.task.clone(), l.attempt + 1)],
        };
        match h.send(|token| Event::Renew { token, req }).pop() {
            Some(Reply::Renew(r)) => assert_eq!(r.valid, vec![true, false]),
            other => panic!("{other:?}"),
        }
        h.engine.tick(h.now);
    }
    assert_eq!(h.complete("w", &l, compute(&m, &l)), ResultAck::Accepted);
}

#[test]
fn a_deterministic_failure_fails_the_job_at_once_and_others_go_on() {
    let m = mesh();
    let p = params();
    let mut h = Harness::new(1);
    h.send(|token| Event::Submit { token, record: record("bad", &m, &p) });
    h.send(|token| Event::Submit { token, record: record("good", &m, &p) });
    let l = h.claim("w", 1).remove(0);
    assert_eq!(l.task.job.as_str(), "bad");
    let r = h.complete(
        "w",
        &l,
        TaskOutcome::Failed { retryable: false, message: "the mesh is flat".into() },
    );
    assert_eq!(r, ResultAck::Accepted);
    assert_eq!(h.state("bad"), JobState::Failed);
    assert!(h.commands.iter().any(|c| matches!(c, Command::Publish { event: JobEvent::Failed { reason }, .. } if reason.contains("flat"))));
    drive(&mut h, &m, "w");
    assert_eq!(h.state("good"), JobState::Done);
}

#[test]
fn retries_are_bounded_with_exponential_backoff() {
    let mut h = Harness::new(1);
    h.send(|token| Event::Submit { token, record: noop("j", 1) });
    let mut gaps = Vec::new();
    for attempt in 1..=cfg().max_attempts {
        let start = h.now;
        let l = loop {
            let mut ls = h.claim("w", 1);
            if let Some(l) = ls.pop() {
                break l;
            }
            h.now += 10;
            h.engine.tick(h.now);
        };
        gaps.push(h.now - start);
        h.complete(
            "w",
            &l,
            TaskOutcome::Failed { retryable: true, message: format!("crash {attempt}") },
        );
    }
    assert_eq!(h.state("j"), JobState::Failed);
    assert!(gaps[2] > gaps[1] && gaps[3] > gaps[2], "no backoff growth: {gaps:?}");
    assert!(h.commands.iter().any(|c| matches!(c, Command::Publish { event: JobEvent::Failed { reason }, .. } if reason.contains("5 times") && reason.contains("crash 5"))));
}

#[test]
fn a_full_queue_refuses_with_a_retry_hint() {
    let m = mesh();
    let mut h = Harness::new(1);
    h.engine.cfg.max_active_jobs = 2;
    for id in ["a", "b"] {
        h.send(|token| Event::Submit { token, record: record(id, &m, &params()) });
    }
    match h.send(|token| Event::Submit { token, record: record("c", &m, &params()) }).pop() {
        Some(Reply::Submit(SubmitReply::Refused(r))) => {
            assert_eq!(r.code, Refusal::QueueFull);
            assert!(r.retry_after_ms.is_some());
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn parked_claims_get_work_when_it_arrives_or_an_empty_reply_at_their_deadline() {
    let mut h = Harness::new(1);
    let w = WorkerId::new("w").unwrap();
    let wait_until = h.now + 500;
    let r = h.send(|token| Event::Claim {
        token,
        worker: w.clone(),
        slots: 1,
        capacity: 1,
        wait_until,
    });
    assert!(r.is_empty(), "a claim with no work must park");
    let parked_token = h.token;
    h.send(|token| Event::Submit { token, record: noop("j", 1) });
    assert!(h.commands.iter().any(|c| matches!(c, Command::Reply { token, reply: Reply::Claim(cr) } if *token == parked_token && cr.leases.len() == 1)), "the parked claim was not served");
    let wait_until = h.now + 500;
    let r = h.send(|token| Event::Claim {
        token,
        worker: w.clone(),
        slots: 1,
        capacity: 1,
        wait_until,
    });
    assert!(r.is_empty());
    let t = h.token;
    h.now += 501;
    h.engine.tick(h.now);
    assert!(h.collect(t).iter().any(|r| matches!(r, Reply::Claim(c) if c.leases.is_empty())));
}

#[test]
fn a_lost_worker_loses_its_leases_after_the_grace_period() {
    let mut h = Harness::new(1);
    h.send(|token| Event::Submit { token, record: noop("j", 1) });
    let l = h.claim("gone", 1).remove(0);
    h.send(|_| Event::WorkerDown(WorkerId::new("gone").unwrap()));
    h.now += cfg().worker_grace_ms + 1;
    h.engine.tick(h.now);
    h.now += cfg().backoff_base_ms + 1;
    h.engine.tick(h.now);
    let again = h.claim("other", 1).remove(0);
    assert_eq!(again.task, l.task);
    assert!(h.now < 1_000 + cfg().lease_ms, "reassigned before the full lease");
}

#[test]
fn a_released_lease_is_requeued_without_counting_a_failure() {
    let m = mesh();
    let mut h = Harness::new(1);
    h.send(|token| Event::Submit { token, record: record("j", &m, &params()) });
    for _ in 0..(cfg().max_attempts + 2) {
        let l = h.claim("w", 1).remove(0);
        assert_eq!(h.complete("w", &l, TaskOutcome::Released), ResultAck::Accepted);
    }
    assert_eq!(h.state("j"), JobState::Running);
}

#[test]
fn a_restarted_engine_resumes_from_persisted_results() {
    let m = mesh();
    let p = params();
    let mut h = Harness::new(1);
    h.send(|token| Event::Submit { token, record: record("j", &m, &p) });
    // Complete a part of the work, and leave one lease in flight.
    let mut in_flight = None;
    for _ in 0..4 {
        for l in h.claim("w", 2) {
            h.complete("w", &l, compute(&m, &l));
        }
    }
    if let Some(l) = h.claim("w", 1).pop() {
        in_flight = Some(l);
    }
    let results: Vec<_> = stored_now(&h.commands).into_iter().collect();
    assert!(!results.is_empty());
    let rec = record("j", &m, &p);
    let mut h2 = Harness::new(2);
    h2.send(|_| Event::Recover { record: rec, results });
    if let Some(l) = in_flight {
        // The old epoch's lease is fenced off.
        assert_eq!(h2.complete("w", &l, compute(&m, &l)), ResultAck::Stale);
    }
    drive(&mut h2, &m, "w2");
    let set = h2.finished_set().expect("recovered job did not finish");
    assert_eq!(without_timings(set), without_timings(local(&m, &p)));
}

#[test]
fn cancel_stops_a_job_and_drops_its_results() {
    let m = mesh();
    let mut h = Harness::new(1);
    h.send(|token| Event::Submit { token, record: record("j", &m, &params()) });
    let l = h.claim("w", 1).remove(0);
    let job = JobId::new("j").unwrap();
    h.send(|token| Event::Cancel { token, job });
    assert_eq!(h.state("j"), JobState::Cancelled);
    assert_eq!(h.complete("w", &l, compute(&m, &l)), ResultAck::Unknown);
    assert!(h.claim("w", 4).is_empty());
}

#[test]
fn noop_jobs_finish_after_all_their_tasks() {
    let mut h = Harness::new(1);
    let rec = JobRecord {
        id: JobId::new("n").unwrap(),
        kind: JobKind::Noop { tasks: 50 },
        state: JobState::Queued,
        error: None,
        created_ms: 0,
        progress: Vec::new(),
    };
    h.send(|token| Event::Submit { token, record: rec });
    let mut n = 0;
    loop {
        let ls = h.claim("w", 8);
        if ls.is_empty() {
            break;
        }
        for l in ls {
            assert_eq!(
                h.complete("w", &l, TaskOutcome::Done(TaskOutput::Noop)),
                ResultAck::Accepted
            );
            n += 1;
        }
    }
    assert_eq!(n, 50);
    assert_eq!(h.state("n"), JobState::Done);
}

fn noop(id: &str, tasks: u32) -> JobRecord {
    JobRecord {
        id: JobId::new(id).unwrap(),
        kind: JobKind::Noop { tasks },
        state: JobState::Queued,
        error: None,
        created_ms: 0,
        progress: Vec::new(),
    }
}

fn run_noops(h: &mut Harness) {
    loop {
        let ls = h.claim("w", 8);
        if ls.is_empty() {
            return;
        }
        for l in ls {
            assert_eq!(
                h.complete("w", &l, TaskOutcome::Done(TaskOutput::Noop)),
                ResultAck::Accepted
            );
        }
    }
}

fn status_reply(h: &mut Harness, job: &str) -> StatusReply {
    let job = JobId::new(job).unwrap();
    match h.send(|token| Event::Status { token, job }).pop() {
        Some(Reply::Status(s)) => s,
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn finished_jobs_leave_the_engine_after_their_retention_or_beyond_the_count() {
    let mut h = Harness::new(1);
    h.engine.cfg.finished_retention_ms = 1_000;
    h.engine.cfg.max_finished_jobs = 2;
    h.send(|token| Event::Submit { token, record: noop("a", 2) });
    run_noops(&mut h);
    assert_eq!(h.state("a"), JobState::Done);
    // The final record carries the final progress (what a restart reports).
    let done = h
        .commands
        .iter()
        .rev()
        .find_map(|c| match c {
            Command::PersistJob(r) if r.state == JobState::Done => Some(r.clone()),
            _ => None,
        })
        .expect("the done record is persisted");
    assert_eq!(done.progress.len(), 1);
    assert_eq!((done.progress[0].done, done.progress[0].total), (2, 2));
    h.now += 999;
    h.engine.tick(h.now);
    assert_eq!(h.state("a"), JobState::Done, "left before its retention");
    h.now += 2;
    h.engine.tick(h.now);
    assert!(
        matches!(status_reply(&mut h, "a"), StatusReply::Refused(r) if r.code == Refusal::UnknownJob),
        "still in memory after its retention"
    );
    assert_eq!(h.engine.jobs_in_memory(), 0);
    // By count: only the newest two finished jobs stay.
    for id in ["b", "c", "d"] {
        h.send(|token| Event::Submit { token, record: noop(id, 1) });
        run_noops(&mut h);
    }
    assert_eq!(h.engine.jobs_in_memory(), 2);
    assert!(matches!(status_reply(&mut h, "b"), StatusReply::Refused(_)));
    assert_eq!(h.state("d"), JobState::Done);
    let list = match h.send(|token| Event::List { token }).pop() {
        Some(Reply::List(l)) => l,
        other => panic!("{other:?}"),
    };
    let ids: Vec<_> = list.jobs.iter().map(|s| s.job.as_str().to_string()).collect();
    assert_eq!(ids, ["d", "c"]);
}

fn busy(h: &mut Harness) -> Vec<(String, u32)> {
    match h.send(|token| Event::Workers { token }).pop() {
        Some(Reply::Workers(w)) => {
            w.workers.into_iter().map(|w| (w.worker.as_str().to_string(), w.busy)).collect()
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn leases_are_indexed_per_worker_through_completion_expiry_and_cancel() {
    let mut h = Harness::new(1);
    h.send(|token| Event::Submit { token, record: noop("n", 6) });
    let a = h.claim("a", 3);
    let b = h.claim("b", 2);
    assert_eq!(busy(&mut h), [("a".to_string(), 3), ("b".to_string(), 2)]);
    h.complete("a", &a[0], TaskOutcome::Done(TaskOutput::Noop));
    h.complete("b", &b[0], TaskOutcome::Released);
    assert_eq!(busy(&mut h), [("a".to_string(), 2), ("b".to_string(), 1)]);
    // b's remaining lease expires.
    let renew = RenewRequest {
        worker: WorkerId::new("a").unwrap(),
        leases: a[1..].iter().map(|l| (l.task.clone(), l.attempt)).collect(),
    };
    h.now += cfg().lease_ms / 2;
    h.send(|token| Event::Renew { token, req: renew });
    h.now += cfg().lease_ms / 2 + 1;
    h.engine.tick(h.now);
    assert_eq!(busy(&mut h), [("a".to_string(), 2), ("b".to_string(), 0)]);
    // One deadline per live lease, however often it is renewed.
    assert_eq!(h.engine.deadlines.len(), 2);
    // Cancelling the job frees every lease of it.
    let job = JobId::new("n").unwrap();
    h.send(|token| Event::Cancel { token, job });
    assert_eq!(busy(&mut h), [("a".to_string(), 0), ("b".to_string(), 0)]);
    assert!(h.engine.deadlines.is_empty() && h.engine.ready.is_empty());
}

#[test]
fn renewals_keep_one_deadline_per_lease() {
    let mut h = Harness::new(1);
    h.send(|token| Event::Submit { token, record: noop("n", 1) });
    let l = h.claim("w", 1).remove(0);
    for _ in 0..100 {
        h.now += 10;
        let req = RenewRequest {
            worker: WorkerId::new("w").unwrap(),
            leases: vec![(l.task.clone(), l.attempt)],
        };
        h.send(|token| Event::Renew { token, req });
    }
    assert_eq!(h.engine.deadlines.len(), 1);
}

#[test]
fn parked_claims_are_capped() {
    let mut h = Harness::new(1);
    h.engine.cfg.max_parked_claims = 2;
    let wait_until = h.now + 1_000;
    for i in 0..3 {
        let w = WorkerId::new(format!("w{i}")).unwrap();
        let r =
            h.send(|token| Event::Claim { token, worker: w, slots: 1, capacity: 1, wait_until });
        if i < 2 {
            assert!(r.is_empty(), "claim {i} should park");
        } else {
            assert!(matches!(&r[..], [Reply::Claim(c)] if c.leases.is_empty()), "{r:?}");
        }
    }
    assert_eq!(h.engine.parked.len(), 2);
}

#[test]
fn a_recovered_finished_job_reports_its_recorded_progress() {
    let m = mesh();
    let p = params();
    let mut h = Harness::new(1);
    h.send(|token| Event::Submit { token, record: record("j", &m, &p) });
    drive(&mut h, &m, "w");
    let done = h
        .commands
        .iter()
        .rev()
        .find_map(|c| match c {
            Command::PersistJob(r) if r.state == JobState::Done => Some(r.clone()),
            _ => None,
        })
        .unwrap();
    let before = match status_reply(&mut h, "j") {
        StatusReply::Status(s) => s.progress,
        other => panic!("{other:?}"),
    };
    assert!(before.iter().all(|s| s.done == s.total) && before.len() == 4, "{before:?}");
    let mut h2 = Harness::new(2);
    h2.send(|_| Event::Recover { record: done, results: Vec::new() });
    match status_reply(&mut h2, "j") {
        StatusReply::Status(s) => {
            assert_eq!(s.state, JobState::Done);
            assert_eq!(s.progress, before, "a restarted coordinator's progress of a done job");
        }
        other => panic!("{other:?}"),
    }
}

/// The latest `PersistResult` per task, as a store holds them just before the job's grasp
/// set (which deletes them) is written: the peak of what a job stores.
fn peak_stored(commands: &[Command]) -> BTreeMap<TaskId, TaskOutput> {
    let mut out = BTreeMap::new();
    for c in commands {
        if let Command::PersistResult { task, output } = c {
            out.insert(task.clone(), output.clone());
        }
    }
    out
}

/// What a store holds after `commands` ran in order, as the actor executes them.
fn stored_now(commands: &[Command]) -> BTreeMap<TaskId, TaskOutput> {
    let mut out = BTreeMap::new();
    for c in commands {
        match c {
            Command::PersistResult { task, output } => {
                out.insert(task.clone(), output.clone());
            }
            Command::PersistGraspSet { job, .. } => out.retain(|t: &TaskId, _| &t.job != job),
            _ => {}
        }
    }
    out
}

fn encoded_bytes(results: &BTreeMap<TaskId, TaskOutput>) -> usize {
    results.values().map(|o| protocol::encode(o).len()).sum()
}

/// Task outputs computed once per spec (the restart test replays the same tasks often).
#[derive(Default)]
struct Outputs(BTreeMap<Vec<u8>, TaskOutcome>);

impl Outputs {
    fn get(&mut self, mesh: &PreparedMesh, lease: &Lease) -> TaskOutcome {
        let key = protocol::encode(&lease.spec);
        self.0.entry(key).or_insert_with(|| compute(mesh, lease)).clone()
    }
}

/// A seeded Fisher-Yates shuffle (xorshift; the engine's tests need no rand crate).
fn shuffle<T>(items: &mut [T], state: &mut u64) {
    for i in (1..items.len()).rev() {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        items.swap(i, (*state % (i as u64 + 1)) as usize);
    }
}

/// Runs the job with every ready task leased at once and the results delivered in a
/// shuffled order (so sample chunks arrive out of order), stopping after `limit` results.
/// Returns how many were delivered.
fn drive_shuffled(
    h: &mut Harness,
    mesh: &PreparedMesh,
    outputs: &mut Outputs,
    seed: u64,
    limit: usize,
) -> usize {
    let mut state = seed | 1;
    let mut n = 0;
    loop {
        let mut leases = h.claim("w", 64);
        if leases.is_empty() {
            return n;
        }
        shuffle(&mut leases, &mut state);
        for l in &leases {
            if n == limit {
                return n;
            }
            accepted_or_retired(h.complete("w", l, outputs.get(mesh, l)), l);
            n += 1;
        }
    }
}

/// Small sample chunks, so that a round has several to reorder.
fn fine() -> Chunking {
    Chunking { points_per_chunk: 700, collide_per_chunk: 8, robust_per_chunk: 4 }
}

// Issue 7: a job stores about its pool, not every candidate sampled. Before, the 12-grasp
// box stored 1,190,499 bytes at its peak (chunks of 1000 points); see ARCHITECTURE.md.
#[test]
fn the_stored_results_of_a_job_are_small() {
    let m = mesh();
    let p = params();
    for chunking in [cfg().chunking, Chunking::default(), fine()] {
        let mut h = Harness::new(1);
        h.engine.cfg.chunking = chunking;
        h.send(|token| Event::Submit { token, record: record("j", &m, &p) });
        drive(&mut h, &m, "w");
        let peak = peak_stored(&h.commands);
        let bytes = encoded_bytes(&peak);
        eprintln!("{chunking:?}: {} results stored, {bytes} bytes at the peak", peak.len());
        assert!(bytes < 64 * 1024, "{chunking:?}: {bytes} bytes stored");
        assert!(stored_now(&h.commands).is_empty(), "results left after the job finished");
    }
}

// Issue 7: the last result of a job used to be persisted after its grasp set, whose
// persistence then deleted the job's results (today its terminal record does), so it stayed
// in the store forever.
#[test]
fn every_result_of_a_job_is_persisted_before_its_grasp_set() {
    let m = mesh();
    let p = params();
    let mut h = Harness::new(1);
    h.send(|token| Event::Submit { token, record: record("j", &m, &p) });
    drive(&mut h, &m, "w");
    let set = h.commands.iter().position(|c| matches!(c, Command::PersistGraspSet { .. })).unwrap();
    let last = h.commands.iter().rposition(|c| matches!(c, Command::PersistResult { .. }));
    assert!(last.is_some_and(|r| r < set), "a result persisted after the grasp set");
}

#[test]
fn sample_chunks_out_of_order_give_the_local_plan() {
    let m = mesh();
    let p = wide();
    let want = without_timings(local(&m, &p));
    let mut outputs = Outputs::default();
    let mut waited = 0;
    for seed in [1, 2, 3] {
        let mut h = Harness::new(1);
        h.engine.cfg.chunking = fine();
        h.send(|token| Event::Submit { token, record: record("j", &m, &p) });
        drive_shuffled(&mut h, &m, &mut outputs, seed, usize::MAX);
        let set = h.finished_set().expect("no grasp set");
        assert_eq!(without_timings(set), want, "seed {seed}");
        // A chunk waited when it was stored raw, then overwritten by its kept candidates
        // (a waiting chunk may instead be retired, when earlier ones fill the pool).
        let results = h.commands.iter().filter(|c| matches!(c, Command::PersistResult { .. }));
        waited += usize::from(results.count() > peak_stored(&h.commands).len());
    }
    assert!(waited > 0, "no chunk waited for a predecessor and was merged");
}

#[test]
fn a_round_ends_when_its_chunks_fill_the_pool() {
    let m = mesh();
    // The first chunk alone fills the 12-grasp pool of the box: the round ends, and no other
    // chunk of it is ever handed out.
    let p = params();
    let mut h = Harness::new(1);
    h.engine.cfg.chunking = fine();
    h.send(|token| Event::Submit { token, record: record("j", &m, &p) });
    let sample = |l: &Lease| matches!(l.task.stage, TaskStage::Sample(_));
    let leases = h.claim("w", 64);
    assert_eq!(leases.iter().filter(|l| sample(l)).count(), 1, "the first window is one chunk");
    for l in &leases {
        assert_eq!(h.complete("w", l, compute(&m, l)), ResultAck::Accepted);
    }
    let status = match h.send(|token| Event::Status { token, job: JobId::new("j").unwrap() }).pop()
    {
        Some(Reply::Status(StatusReply::Status(s))) => s,
        other => panic!("unexpected {other:?}"),
    };
    let progress = status.progress.iter().find(|s| s.stage == "sample").expect("sample stage");
    assert_eq!((progress.done, progress.total), (1, 1), "{progress:?}");
    assert!(!h.claim("w", 64).iter().any(sample), "a chunk handed out after the pool filled");

    // A larger pool takes several chunks; the window grows as they merge, and a chunk in
    // flight when the pool fills is retired: its result is stale, the set the local one.
    // The pool is made to fill exactly with the second chunk, which the window hands out
    // with the third.
    let sizes = {
        let p = PlanParams { grasps: planner::params::MAX_GRASPS, ..params() };
        let settings = p.settings();
        let mut state = planner::pipeline::SamplingState::default();
        let size = fine().points_per_chunk as u64;
        (0..2)
            .map(|c| {
                let range = c * size..(c + 1) * size;
                let chunk =
                    planner::sample::sample_chunk(&m.object, &m.surface, &p, &settings, 0, range);
                planner::pipeline::merge_sampling_chunk(&mut state, chunk, &p, &settings);
                state.pool.len()
            })
            .collect::<Vec<_>>()
    };
    // The pool's target is the grasp count times the profile's candidate multiplier.
    let per_grasp = params().settings().candidate_multiplier.max(1);
    let p = PlanParams { grasps: sizes[1] / per_grasp, ..params() };
    let target = planner::pipeline::SamplingState::target(&p, &p.settings());
    assert!(sizes[0] < target && target <= sizes[1], "{sizes:?}, target {target}");
    let want = without_timings(local(&m, &p));
    let mut h = Harness::new(1);
    h.engine.cfg.chunking = fine();
    h.send(|token| Event::Submit { token, record: record("j", &m, &p) });
    let mut stale = Vec::new();
    loop {
        let mut leases = h.claim("w", 64);
        if leases.is_empty() {
            break;
        }
        leases.sort_by_key(|l| (l.task.stage, l.task.chunk));
        for l in &leases {
            let ack = h.complete("w", l, compute(&m, l));
            if ack == ResultAck::Stale {
                stale.push(l.task.clone());
            }
            accepted_or_retired(ack, l);
        }
    }
    let chunk2: Vec<(TaskStage, u32)> = stale.iter().map(|t| (t.stage, t.chunk)).collect();
    assert_eq!(chunk2, [(TaskStage::Sample(0), 2)], "retired: {stale:?}");
    assert_eq!(without_timings(h.finished_set().expect("no grasp set")), want);
}

#[test]
fn a_restart_after_any_result_replays_the_compact_results_to_the_local_plan() {
    for p in [params(), wide()] {
        restart_after_any_result(&p);
    }
}

fn restart_after_any_result(p: &PlanParams) {
    let m = mesh();
    let p = p.clone();
    let want = without_timings(local(&m, &p));
    let mut outputs = Outputs::default();
    let total = {
        let mut h = Harness::new(1);
        h.engine.cfg.chunking = fine();
        h.send(|token| Event::Submit { token, record: record("j", &m, &p) });
        drive_shuffled(&mut h, &m, &mut outputs, 7, usize::MAX)
    };
    for k in 1..=total {
        let mut h = Harness::new(1);
        h.engine.cfg.chunking = fine();
        h.send(|token| Event::Submit { token, record: record("j", &m, &p) });
        drive_shuffled(&mut h, &m, &mut outputs, 7, k);
        let stored = stored_now(&h.commands);
        if k == total {
            assert!(stored.is_empty() && h.finished_set().is_some());
            continue;
        }
        let results: Vec<_> = stored.clone().into_iter().collect();
        let mut h2 = Harness::new(2);
        h2.engine.cfg.chunking = fine();
        h2.send(|_| Event::Recover { record: record("j", &m, &p), results });
        // Replay re-persists only the stored forms it changed.
        for c in &h2.commands {
            if let Command::PersistResult { task, output } = c {
                assert_ne!(stored.get(task), Some(output), "k {k}: {task} re-persisted as is");
            }
        }
        drive_shuffled(&mut h2, &m, &mut outputs, 11 + k as u64, usize::MAX);
        let set = h2.finished_set().unwrap_or_else(|| panic!("k {k}: no grasp set"));
        assert_eq!(without_timings(set), want, "restart after {k} of {total} results");
        assert!(stored_now(&h2.commands).is_empty(), "k {k}: results left");
    }
}

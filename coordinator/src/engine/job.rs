//! One job's pipeline as a state machine: which tasks exist, what each computes, and what
//! follows when a stage's last result arrives. Results are merged in chunk order with the
//! planner's own merge functions, so the grasp set is the one `plan --local` computes.
//!
//! Sample chunks are merged as they arrive: a chunk whose predecessors in its round are all
//! merged is merged at once (and any waiting successors after it); an earlier one waits,
//! raw. Each accepted result also says what to store for it ([`Stored`]): a merged chunk's
//! kept candidates, which a replay re-merges to the same pool, so a job stores about its
//! pool rather than every candidate sampled. The store is the engine's business, not this
//! file's.
//!
//! A round ends as soon as its merged chunks fill the pool, as `plan --local`'s does: the
//! merge would keep nothing of the later chunks, so they are retired ([`Accepted::retired`])
//! and never waited for (a retired chunk's result, live or replayed, is not applied). So
//! that few are computed in vain, a round's chunks are handed out as a window ahead of the
//! merged ones: one at first, twice as many after each chunk merged without filling the
//! pool (the first chunk fills it on most meshes). The window depends only on how many
//! chunks are merged, so a replay hands out the same chunks.

use std::collections::BTreeMap;

use planner::grasp::Grasp;
use planner::output::GraspSet;
use planner::pipeline::local::Chunking;
use planner::pipeline::{
    CollideResult, PrepareOutput, SamplingState, assemble, merge_sampling_chunk, select_free,
};
use planner::robust::{RobustInput, RobustQuality};
use planner::sample::Candidate;
use protocol::TaskStage;
use protocol::msg::{StageProgress, TaskOutput, TaskSpec};
use protocol::payload;

use super::stage::Stage;
use super::types::JobKind;

/// Why a result was not accepted into the job.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct BadOutput(pub(crate) String);

/// Pipeline state of one job (everything besides scheduling).
#[derive(Debug, Clone)]
pub(crate) struct Pipeline {
    kind: JobKind,
    chunking: Chunking,
    prep: Option<PrepareOutput>,
    sampling: SamplingState,
    /// Every sampling round is merged (collision checks wait for `prep` as well).
    sampled: bool,
    /// Chunks of the current round that arrived before a predecessor (raw, unmerged).
    round_chunks: BTreeMap<u32, Vec<Candidate>>,
    /// The next chunk of the current round to merge (all before it are merged).
    round_next: u32,
    round_total: u32,
    /// Chunks of the current round handed out so far (`round_next..round_issued` pending).
    round_issued: u32,
    /// How many chunks may be handed out ahead of `round_next`.
    round_window: u32,
    collide_items: Vec<Vec<(u32, Grasp)>>,
    collide_results: BTreeMap<u32, Vec<CollideResult>>,
    robust_inputs: Vec<Vec<RobustInput>>,
    robust_results: BTreeMap<u32, Vec<RobustQuality>>,
    free: Vec<(u32, f64)>,
    noop_done: u32,
    /// Progress: stage -> (done, total).
    progress: BTreeMap<Stage, (u32, u32)>,
}

/// The stored form of a result: `(stage, chunk, output)`. It replaces whatever was stored
/// for that task before.
pub(crate) type Stored = (TaskStage, u32, TaskOutput);

/// What an accepted result changed.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Accepted {
    /// What the job needs next.
    pub(crate) next: Next,
    /// The stored form of every result whose stored form is now known or changed, in the
    /// order to write them: a non-sample result as it is, a sample chunk merged now as its
    /// kept candidates, a sample chunk that must wait for a predecessor raw.
    pub(crate) persist: Vec<Stored>,
    /// Tasks no longer needed: the rest of a sampling round once the pool is full.
    pub(crate) retired: Vec<(TaskStage, u32)>,
}

/// What the job needs next after a result.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Next {
    /// Nothing new (other tasks of the stage are pending).
    Wait,
    /// New tasks to queue: `(stage, chunk, spec)`.
    Tasks(Vec<(TaskStage, u32, TaskSpec)>),
    /// The job is finished; a planning job yields its grasp set.
    Finished(Option<Box<GraspSet>>),
}

impl Pipeline {
    pub(crate) fn new(kind: JobKind, chunking: Chunking) -> Pipeline {
        Pipeline {
            kind,
            chunking,
            prep: None,
            sampling: SamplingState::default(),
            sampled: false,
            round_chunks: BTreeMap::new(),
            round_next: 0,
            round_total: 0,
            round_issued: 0,
            round_window: 1,
            collide_items: Vec::new(),
            collide_results: BTreeMap::new(),
            robust_inputs: Vec::new(),
            robust_results: BTreeMap::new(),
            free: Vec::new(),
            noop_done: 0,
            progress: BTreeMap::new(),
        }
    }

    /// The first tasks of the job: the prepare task and the first sampling round, which
    /// does not depend on it (collision checks need both).
    pub(crate) fn start(&mut self) -> Vec<(TaskStage, u32, TaskSpec)> {
        match &self.kind {
            JobKind::Plan { mesh, params, .. } => {
                self.progress.insert(Stage::Prepare, (0, 1));
                let prepare = TaskSpec::Prepare { mesh: mesh.hash, params: params.clone() };
                let mut tasks = vec![(TaskStage::Prepare, 0, prepare)];
                tasks.extend(self.sample_round(0));
                tasks
            }
            JobKind::Noop { tasks } => {
                self.progress.insert(Stage::Noop, (0, *tasks));
                (0..*tasks).map(|c| (TaskStage::Noop, c, TaskSpec::Noop)).collect()
            }
        }
    }

    /// Per-stage progress in pipeline order.
    pub(crate) fn progress(&self) -> Vec<StageProgress> {
        // The map is ordered by `Stage`, which is pipeline order.
        self.progress
            .iter()
            .map(|(s, (d, t))| StageProgress { stage: s.name().to_string(), done: *d, total: *t })
            .collect()
    }

    fn bump(&mut self, stage: TaskStage) {
        if let Some(e) = self.progress.get_mut(&Stage::of(stage)) {
            e.0 += 1;
        }
    }

    /// Accepts the result of `(stage, chunk)` whose spec was `spec`; returns what follows
    /// and what to store.
    pub(crate) fn accept(
        &mut self,
        stage: TaskStage,
        chunk: u32,
        spec: &TaskSpec,
        output: TaskOutput,
    ) -> Result<Accepted, BadOutput> {
        let itself = match &output {
            TaskOutput::Sample(_) => None,
            other => Some((stage, chunk, other.clone())),
        };
        let mut retired = Vec::new();
        let (next, mut persist) = self.apply(stage, chunk, spec, output, &mut retired)?;
        persist.extend(itself);
        Ok(Accepted { next, persist, retired })
    }

    /// Applies a result: what follows, and the stored forms of sample chunks (`accept`
    /// adds that of any other result, itself); tasks it makes unneeded go to `retired`.
    fn apply(
        &mut self,
        stage: TaskStage,
        chunk: u32,
        spec: &TaskSpec,
        output: TaskOutput,
        retired: &mut Vec<(TaskStage, u32)>,
    ) -> Result<(Next, Vec<Stored>), BadOutput> {
        let JobKind::Plan { mesh, params, .. } = &self.kind else {
            return match output {
                TaskOutput::Noop => {
                    self.bump(stage);
                    self.noop_done += 1;
                    let total = match self.kind {
                        JobKind::Noop { tasks } => tasks,
                        JobKind::Plan { .. } => 0,
                    };
                    let next =
                        if self.noop_done >= total { Next::Finished(None) } else { Next::Wait };
                    Ok((next, Vec::new()))
                }
                _ => Err(BadOutput("a no-op task returned a planning result".into())),
            };
        };
        let (mesh, params) = (mesh.clone(), params.clone());
        let settings = params.settings();
        match (stage, output) {
            (TaskStage::Prepare, TaskOutput::Prepare(prep)) => {
                self.bump(stage);
                self.prep = Some((&prep).into());
                let next = if self.sampled { self.collide_tasks() } else { Next::Wait };
                Ok((next, Vec::new()))
            }
            (TaskStage::Sample(round), TaskOutput::Sample(wire)) => {
                let cands: Vec<Candidate> = wire.iter().map(Into::into).collect();
                self.check_sample(round, chunk, spec, &cands)?;
                self.bump(stage);
                if chunk != self.round_next {
                    let raw = vec![(stage, chunk, TaskOutput::Sample(wire))];
                    self.round_chunks.insert(chunk, cands);
                    return Ok((Next::Wait, raw));
                }
                self.round_chunks.insert(chunk, cands);
                let kept = self.merge_ready(round, &params, &settings);
                let full = self.sampling.pool.len() >= SamplingState::target(&params, &settings);
                if self.round_next < self.round_total && !full {
                    return Ok((self.widen_round(round, kept.len() as u32), kept));
                }
                if self.round_next < self.round_total {
                    retired.extend(self.retire_round(round));
                }
                self.sampling.end_round();
                if self.sampling.wants_round(&params, &settings) {
                    return Ok((Next::Tasks(self.sample_round(self.sampling.rounds)), kept));
                }
                self.sampled = true;
                let next = if self.prep.is_some() { self.collide_tasks() } else { Next::Wait };
                Ok((next, kept))
            }
            (TaskStage::Collide, TaskOutput::Collide(wire)) => {
                let results: Vec<CollideResult> = wire.iter().map(Into::into).collect();
                let items = self
                    .collide_items
                    .get(chunk as usize)
                    .ok_or_else(|| BadOutput("unknown collide chunk".into()))?;
                if results.len() != items.len()
                    || results.iter().zip(items).any(|(r, (i, _))| r.pool_index != *i)
                {
                    return Err(BadOutput("collide result does not match its grasps".into()));
                }
                self.bump(stage);
                self.collide_results.insert(chunk, results);
                if self.collide_results.len() < self.collide_items.len() {
                    return Ok((Next::Wait, Vec::new()));
                }
                Ok((self.robust_tasks(), Vec::new()))
            }
            (TaskStage::Robust, TaskOutput::Robust(wire)) => {
                let q: Vec<RobustQuality> = wire.iter().map(Into::into).collect();
                let inputs = self
                    .robust_inputs
                    .get(chunk as usize)
                    .ok_or_else(|| BadOutput("unknown robust chunk".into()))?;
                if q.len() != inputs.len() {
                    return Err(BadOutput("robust result does not match its grasps".into()));
                }
                self.bump(stage);
                self.robust_results.insert(chunk, q);
                if self.robust_results.len() < self.robust_inputs.len() {
                    return Ok((Next::Wait, Vec::new()));
                }
                Ok((self.finish(&mesh, &params), Vec::new()))
            }
            (s, _) => Err(BadOutput(format!("result type does not match the {s} stage"))),
        }
    }

    /// Validates a sample chunk's result against its task and the current round.
    fn check_sample(
        &self,
        round: u32,
        chunk: u32,
        spec: &TaskSpec,
        cands: &[Candidate],
    ) -> Result<(), BadOutput> {
        let TaskSpec::Sample { start, end, .. } = spec else {
            return Err(BadOutput("sample result for a non-sample task".into()));
        };
        if round != self.sampling.rounds {
            return Err(BadOutput(format!(
                "result of sampling round {round} while round {} runs",
                self.sampling.rounds
            )));
        }
        if chunk >= self.round_total
            || chunk < self.round_next
            || self.round_chunks.contains_key(&chunk)
        {
            return Err(BadOutput(format!("sample chunk {chunk} of round {round} is already in")));
        }
        if cands.iter().any(|c| c.round != round || c.point < *start || c.point >= *end) {
            return Err(BadOutput("sample result outside its point range".into()));
        }
        Ok(())
    }

    /// Merges the waiting chunks of `round` that now follow the merged ones, in chunk
    /// order; returns their stored forms (their kept candidates).
    fn merge_ready(
        &mut self,
        round: u32,
        params: &planner::params::PlanParams,
        settings: &planner::params::Settings,
    ) -> Vec<Stored> {
        let mut stored = Vec::new();
        while let Some(chunk) = self.round_chunks.remove(&self.round_next) {
            let kept = merge_sampling_chunk(&mut self.sampling, chunk, params, settings);
            let kept = kept.iter().map(payload::Candidate::from).collect();
            stored.push((TaskStage::Sample(round), self.round_next, TaskOutput::Sample(kept)));
            self.round_next += 1;
        }
        stored
    }

    /// Ends the current round before its last chunk (the pool is full): returns the chunks
    /// handed out but not merged, which nothing needs now, and takes every chunk not merged
    /// out of the progress.
    fn retire_round(&mut self, round: u32) -> Vec<(TaskStage, u32)> {
        let rest = (self.round_next..self.round_issued).map(|c| (TaskStage::Sample(round), c));
        let rest: Vec<(TaskStage, u32)> = rest.collect();
        let early = self.round_chunks.len() as u32;
        let unmerged = self.round_total - self.round_next;
        self.round_chunks.clear();
        self.round_next = self.round_total;
        if let Some(e) = self.progress.get_mut(&Stage::Sample) {
            // Chunks that arrived early were counted done; neither they nor the rest count now.
            e.0 = e.0.saturating_sub(early);
            e.1 = e.1.saturating_sub(unmerged);
        }
        rest
    }

    /// Starts sampling round `round`: its first window of chunks (the progress counts them
    /// all).
    fn sample_round(&mut self, round: u32) -> Vec<(TaskStage, u32, TaskSpec)> {
        let JobKind::Plan { params, .. } = &self.kind else { return Vec::new() };
        let n = params.settings().surface_points as u64;
        let size = self.chunking.points_per_chunk.max(1) as u64;
        self.round_total = n.div_ceil(size) as u32;
        self.round_next = 0;
        self.round_issued = 0;
        self.round_window = 1;
        self.round_chunks.clear();
        let e = self.progress.entry(Stage::Sample).or_insert((0, 0));
        e.1 += self.round_total;
        self.issue_chunks(round)
    }

    /// After `merged` more chunks of `round` merged without filling the pool: the window
    /// doubles per chunk, and the chunks it now reaches are handed out.
    fn widen_round(&mut self, round: u32, merged: u32) -> Next {
        for _ in 0..merged {
            self.round_window = self.round_window.saturating_mul(2);
        }
        let tasks = self.issue_chunks(round);
        if tasks.is_empty() { Next::Wait } else { Next::Tasks(tasks) }
    }

    /// The chunks of `round` within the window and not handed out yet.
    fn issue_chunks(&mut self, round: u32) -> Vec<(TaskStage, u32, TaskSpec)> {
        let JobKind::Plan { mesh, params, .. } = &self.kind else { return Vec::new() };
        let n = params.settings().surface_points as u64;
        let size = self.chunking.points_per_chunk.max(1) as u64;
        let upto = self.round_next.saturating_add(self.round_window).min(self.round_total);
        let first = self.round_issued;
        self.round_issued = upto.max(first);
        (first..upto)
            .map(|c| {
                let c = c as u64;
                let spec = TaskSpec::Sample {
                    mesh: mesh.hash,
                    params: params.clone(),
                    round,
                    start: c * size,
                    end: ((c + 1) * size).min(n),
                };
                (TaskStage::Sample(round), c as u32, spec)
            })
            .collect()
    }

    fn collide_tasks(&mut self) -> Next {
        let JobKind::Plan { mesh, params, .. } = &self.kind else { return Next::Wait };
        let poses: Vec<payload::Pose> = self
            .prep
            .as_ref()
            .map(|p| p.poses.iter().map(Into::into).collect())
            .unwrap_or_default();
        let items: Vec<(u32, Grasp)> =
            self.sampling.pool.iter().enumerate().map(|(i, g)| (i as u32, *g)).collect();
        self.collide_items =
            items.chunks(self.chunking.collide_per_chunk.max(1)).map(<[_]>::to_vec).collect();
        self.progress.insert(Stage::Collide, (0, self.collide_items.len() as u32));
        if self.collide_items.is_empty() {
            return self.robust_tasks();
        }
        Next::Tasks(
            self.collide_items
                .iter()
                .enumerate()
                .map(|(c, items)| {
                    let spec = TaskSpec::Collide {
                        mesh: mesh.hash,
                        params: params.clone(),
                        poses: poses.clone(),
                        items: items.iter().map(|(i, g)| (*i, g.into())).collect(),
                    };
                    (TaskStage::Collide, c as u32, spec)
                })
                .collect(),
        )
    }

    fn robust_tasks(&mut self) -> Next {
        let JobKind::Plan { mesh, params, .. } = &self.kind else { return Next::Wait };
        let (mesh, params) = (mesh.clone(), params.clone());
        let collide: Vec<CollideResult> =
            self.collide_results.values().flatten().cloned().collect();
        self.free = select_free(&collide, params.grasps);
        let com = self.prep.as_ref().map(|p| p.com).unwrap_or_default();
        let pool = &self.sampling.pool;
        let inputs: Vec<RobustInput> = self
            .free
            .iter()
            .enumerate()
            .filter_map(|(id, (pi, theta))| {
                let g = pool.get(*pi as usize)?;
                Some(RobustInput {
                    id: id as u32,
                    center: g.center,
                    axis: g.axis,
                    approach_angle: *theta,
                })
            })
            .collect();
        self.robust_inputs =
            inputs.chunks(self.chunking.robust_per_chunk.max(1)).map(<[_]>::to_vec).collect();
        self.progress.insert(Stage::Robust, (0, self.robust_inputs.len() as u32));
        if self.robust_inputs.is_empty() {
            return self.finish(&mesh, &params);
        }
        Next::Tasks(
            self.robust_inputs
                .iter()
                .enumerate()
                .map(|(c, inputs)| {
                    let spec = TaskSpec::Robust {
                        mesh: mesh.hash,
                        params: params.clone(),
                        com,
                        inputs: inputs.iter().map(Into::into).collect(),
                    };
                    (TaskStage::Robust, c as u32, spec)
                })
                .collect(),
        )
    }

    fn finish(
        &mut self,
        mesh: &planner::output::MeshSummary,
        params: &planner::params::PlanParams,
    ) -> Next {
        let Some(prep) = &self.prep else { return Next::Wait };
        let collide: Vec<CollideResult> =
            self.collide_results.values().flatten().cloned().collect();
        let qualities: Vec<RobustQuality> =
            self.robust_results.values().flatten().copied().collect();
        let set =
            assemble(mesh, params, prep, &self.sampling.pool, &collide, &self.free, &qualities);
        Next::Finished(Some(Box::new(set)))
    }
}

//! One job's pipeline as a state machine: which tasks exist, what each computes, and what
//! follows when a stage's last result arrives. Results are merged in chunk order with the
//! planner's own merge functions, so the grasp set is the one `plan --local` computes.

use std::collections::BTreeMap;

use planner::grasp::Grasp;
use planner::output::GraspSet;
use planner::pipeline::local::Chunking;
use planner::pipeline::{
    CollideResult, PrepareOutput, SamplingState, assemble, merge_sampling, select_free,
};
use planner::robust::{RobustInput, RobustQuality};
use planner::sample::Candidate;
use protocol::TaskStage;
use protocol::msg::{StageProgress, TaskOutput, TaskSpec};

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
    round_chunks: BTreeMap<u32, Vec<Candidate>>,
    round_total: u32,
    collide_items: Vec<Vec<(u32, Grasp)>>,
    collide_results: BTreeMap<u32, Vec<CollideResult>>,
    robust_inputs: Vec<Vec<RobustInput>>,
    robust_results: BTreeMap<u32, Vec<RobustQuality>>,
    free: Vec<(u32, f64)>,
    noop_done: u32,
    /// Progress: stage -> (done, total).
    progress: BTreeMap<Stage, (u32, u32)>,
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
            round_chunks: BTreeMap::new(),
            round_total: 0,
            collide_items: Vec::new(),
            collide_results: BTreeMap::new(),
            robust_inputs: Vec::new(),
            robust_results: BTreeMap::new(),
            free: Vec::new(),
            noop_done: 0,
            progress: BTreeMap::new(),
        }
    }

    /// The first tasks of the job.
    pub(crate) fn start(&mut self) -> Vec<(TaskStage, u32, TaskSpec)> {
        match &self.kind {
            JobKind::Plan { mesh, params, .. } => {
                self.progress.insert(Stage::Prepare, (0, 1));
                vec![(
                    TaskStage::Prepare,
                    0,
                    TaskSpec::Prepare { mesh: mesh.hash, params: params.clone() },
                )]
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

    /// Accepts the result of `(stage, chunk)` whose spec was `spec`; returns what follows.
    pub(crate) fn accept(
        &mut self,
        stage: TaskStage,
        chunk: u32,
        spec: &TaskSpec,
        output: TaskOutput,
    ) -> Result<Next, BadOutput> {
        let JobKind::Plan { mesh, params, .. } = &self.kind else {
            return match output {
                TaskOutput::Noop => {
                    self.bump(stage);
                    self.noop_done += 1;
                    let total = match self.kind {
                        JobKind::Noop { tasks } => tasks,
                        JobKind::Plan { .. } => 0,
                    };
                    Ok(if self.noop_done >= total { Next::Finished(None) } else { Next::Wait })
                }
                _ => Err(BadOutput("a no-op task returned a planning result".into())),
            };
        };
        let (mesh, params) = (mesh.clone(), params.clone());
        let settings = params.settings();
        match (stage, output) {
            (TaskStage::Prepare, TaskOutput::Prepare(prep)) => {
                self.bump(stage);
                self.prep = Some(prep);
                Ok(Next::Tasks(self.sample_round(0)))
            }
            (TaskStage::Sample(round), TaskOutput::Sample(cands)) => {
                let TaskSpec::Sample { start, end, .. } = spec else {
                    return Err(BadOutput("sample result for a non-sample task".into()));
                };
                if round != self.sampling.rounds {
                    return Err(BadOutput(format!(
                        "result of sampling round {round} while round {} runs",
                        self.sampling.rounds
                    )));
                }
                if cands.iter().any(|c| c.round != round || c.point < *start || c.point >= *end) {
                    return Err(BadOutput("sample result outside its point range".into()));
                }
                self.bump(stage);
                self.round_chunks.insert(chunk, cands);
                if (self.round_chunks.len() as u32) < self.round_total {
                    return Ok(Next::Wait);
                }
                let chunks = std::mem::take(&mut self.round_chunks);
                merge_sampling(&mut self.sampling, chunks.into_values(), &params, &settings);
                if self.sampling.wants_round(&params, &settings) {
                    return Ok(Next::Tasks(self.sample_round(self.sampling.rounds)));
                }
                Ok(self.collide_tasks())
            }
            (TaskStage::Collide, TaskOutput::Collide(results)) => {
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
                    return Ok(Next::Wait);
                }
                Ok(self.robust_tasks())
            }
            (TaskStage::Robust, TaskOutput::Robust(q)) => {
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
                    return Ok(Next::Wait);
                }
                Ok(self.finish(&mesh, &params))
            }
            (s, _) => Err(BadOutput(format!("result type does not match the {s} stage"))),
        }
    }

    fn sample_round(&mut self, round: u32) -> Vec<(TaskStage, u32, TaskSpec)> {
        let JobKind::Plan { mesh, params, .. } = &self.kind else { return Vec::new() };
        let n = params.settings().surface_points as u64;
        let size = self.chunking.points_per_chunk.max(1) as u64;
        let chunks = n.div_ceil(size);
        self.round_total = chunks as u32;
        let e = self.progress.entry(Stage::Sample).or_insert((0, 0));
        e.1 += chunks as u32;
        (0..chunks)
            .map(|c| {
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
        let poses = self.prep.as_ref().map(|p| p.poses.clone()).unwrap_or_default();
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
                        items: items.clone(),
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
                        inputs: inputs.clone(),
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

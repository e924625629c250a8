//! In-process planning: every stage on the caller's rayon pool, merged in the cluster's
//! order, so the grasp set is the cluster's. Collision checks and robust quality are chunked
//! as the cluster chunks them; sampling runs in small waves that end with the round or as
//! soon as the pool is full ([`sample_pool`]).

use rayon::prelude::*;

use crate::grasp::Grasp;
use crate::gripper::GripperModel;
use crate::math::Point3;
use crate::output::{GraspSet, Timings};
use crate::params::PlanParams;
use crate::pipeline::{
    CollideResult, PlanError, PreparedMesh, SamplingState, assemble, collide_chunk,
    merge_sampling_chunk, prepare, select_free,
};
use crate::robust::{RobustContext, RobustInput, RobustQuality, robust_chunk};
use crate::sample::SampleRound;

/// How work is split into chunks (tasks, in the cluster).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Chunking {
    /// Surface points per sampling chunk.
    pub points_per_chunk: usize,
    /// Grasps per collide chunk.
    pub collide_per_chunk: usize,
    /// Grasps per robust chunk.
    pub robust_per_chunk: usize,
}

impl Default for Chunking {
    fn default() -> Self {
        Chunking { points_per_chunk: 500, collide_per_chunk: 8, robust_per_chunk: 8 }
    }
}

/// A pipeline stage, reported to the caller's progress callback as it finishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StageDone {
    /// Mass properties and stable poses.
    Prepare,
    /// Sampling and pruning.
    Sample,
    /// Collision and crane grasps.
    Collide,
    /// Robust quality.
    Robust,
}

/// A set's `timings_ms` from the caller's clock readings: `start` before the mesh was read,
/// one mark per stage when [`plan`] reported it, `end` when the set was ready. Each stage's
/// time runs from the previous mark (the first from `start`, so `prepare` includes loading).
pub fn stage_timings(
    start: std::time::Instant,
    marks: &[(StageDone, std::time::Instant)],
    end: std::time::Instant,
) -> Timings {
    let ms = |a: std::time::Instant, b: std::time::Instant| (b - a).as_secs_f64() * 1e3;
    let mut t = Timings { total: ms(start, end), ..Timings::default() };
    let mut prev = start;
    for &(stage, at) in marks {
        let d = ms(prev, at);
        match stage {
            StageDone::Prepare => t.prepare = d,
            StageDone::Sample => t.sample = d,
            StageDone::Collide => t.collide = d,
            StageDone::Robust => t.robust = d,
        }
        prev = at;
    }
    t
}

fn ranges(n: usize, size: usize) -> Vec<std::ops::Range<usize>> {
    let size = size.max(1);
    (0..n.div_ceil(size)).map(|i| i * size..((i + 1) * size).min(n)).collect()
}

/// Surface points per piece of a sampling wave in [`sample_pool`].
const WAVE_PIECE: usize = 128;

/// The sample stage alone: rounds of sampling, each merged in point order with coverage
/// pruning, until the pool holds its target or the profile's rounds run out. Returns the
/// candidate pool in sampling order (the collide stage's input). Runs on the current rayon
/// pool.
///
/// A round is computed in waves, one piece of `WAVE_PIECE` points per thread, each wave
/// merged as it ends; once the pool is full the rest of the round is never sampled. The
/// merge would keep none of it, so the pool is the one the whole round gives (a round's
/// candidates do not depend on how its points are split): on the 72,704-face endstop the
/// pool fills within the first few hundred of the 5,000 points.
pub fn sample_pool(prepared: &PreparedMesh, params: &PlanParams) -> Vec<Grasp> {
    let settings = params.settings();
    let target = SamplingState::target(params, &settings);
    let wave = rayon::current_num_threads().max(1);
    let mut state = SamplingState::default();
    while state.wants_round(params, &settings) {
        let round =
            SampleRound::new(&prepared.object, &prepared.surface, params, &settings, state.rounds);
        for pieces in ranges(settings.surface_points, WAVE_PIECE).chunks(wave) {
            let results: Vec<_> =
                pieces.par_iter().map(|r| round.chunk(r.start as u64..r.end as u64)).collect();
            for candidates in results {
                merge_sampling_chunk(&mut state, candidates, params, &settings);
            }
            if state.pool.len() >= target {
                break;
            }
        }
        state.end_round();
    }
    state.pool
}

/// Plans `prepared` with `params`, calling `on_stage` after each stage (the caller may take
/// timestamps there: the planner reads no clock). Runs on the current rayon pool.
pub fn plan(
    prepared: &PreparedMesh,
    params: &PlanParams,
    chunking: Chunking,
    mut on_stage: impl FnMut(StageDone),
) -> Result<GraspSet, PlanError> {
    params.validate()?;
    let settings = params.settings();
    // Round 0's even samples are drawn while the stable poses are found.
    let (prep, ()) = rayon::join(
        || prepare(prepared, params),
        || prepared.surface.prepare_round(&prepared.object, params, &settings, 0),
    );
    let prep = prep?;
    on_stage(StageDone::Prepare);

    let pool = sample_pool(prepared, params);
    on_stage(StageDone::Sample);

    let gripper = GripperModel::new(&params.gripper);
    let items: Vec<(u32, Grasp)> = pool.iter().enumerate().map(|(i, g)| (i as u32, *g)).collect();
    let collide: Vec<CollideResult> = items
        .par_chunks(chunking.collide_per_chunk.max(1))
        .map(|c| collide_chunk(&prepared.object, &gripper, &prep.poses, &settings, c))
        .collect::<Vec<_>>()
        .into_iter()
        .flatten()
        .collect();
    let free = select_free(&collide, params.grasps);
    on_stage(StageDone::Collide);

    let ctx = RobustContext {
        object: &prepared.object,
        gripper: &gripper,
        com: Point3::new(prep.com[0], prep.com[1], prep.com[2]),
        params,
        settings: &settings,
    };
    let inputs: Vec<RobustInput> = free
        .iter()
        .enumerate()
        .map(|(id, (pi, theta))| {
            let g = &pool[*pi as usize];
            RobustInput { id: id as u32, center: g.center, axis: g.axis, approach_angle: *theta }
        })
        .collect();
    let qualities: Vec<RobustQuality> = inputs
        .par_chunks(chunking.robust_per_chunk.max(1))
        .map(|c| robust_chunk(&ctx, c))
        .collect::<Vec<_>>()
        .into_iter()
        .flatten()
        .collect();
    on_stage(StageDone::Robust);
    Ok(assemble(&prepared.summary(), params, &prep, &pool, &collide, &free, &qualities))
}

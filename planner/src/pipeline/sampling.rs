//! Merging sampled candidates across chunks and rounds.
//!
//! The sample stage runs in rounds. Round `r` samples `surface_points` points (in chunks)
//! with the sampling friction of that round; the chunk results are merged in point order
//! with coverage pruning. When the pool is still short of its target, another round runs.

use crate::grasp::Grasp;
use crate::params::{PlanParams, Settings};
use crate::sample::{Candidate, merge_round};

/// The pool of pruned candidates being built.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SamplingState {
    /// Kept candidates, in sampling order.
    pub pool: Vec<Grasp>,
    /// Rounds merged so far.
    pub rounds: u32,
}

impl SamplingState {
    /// Target pool size: the requested grasp count times the profile's multiplier.
    pub fn target(params: &PlanParams, settings: &Settings) -> usize {
        params.grasps * settings.candidate_multiplier.max(1)
    }

    /// Whether another round should run.
    pub fn wants_round(&self, params: &PlanParams, settings: &Settings) -> bool {
        self.pool.len() < Self::target(params, settings)
            && self.rounds < settings.max_sampling_rounds
    }
}

/// Merges one round's chunk results (given in chunk order) into the pool.
pub fn merge_sampling(
    state: &mut SamplingState,
    chunks: impl IntoIterator<Item = Vec<Candidate>>,
    params: &PlanParams,
    settings: &Settings,
) {
    let target = SamplingState::target(params, settings);
    merge_round(&mut state.pool, chunks.into_iter().flatten(), settings, target);
    state.rounds += 1;
}

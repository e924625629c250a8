//! Merging sampled candidates across chunks and rounds.
//!
//! The sample stage runs in rounds. Round `r` samples `surface_points` points (in chunks)
//! with the sampling friction of that round; the chunk results are merged in point order
//! with coverage pruning. When the pool is still short of its target, another round runs.
//!
//! A round is merged whole ([`merge_sampling`], what `plan --local` does) or one chunk at a
//! time in chunk order ([`merge_sampling_chunk`], then [`SamplingState::end_round`], what
//! the coordinator does as results arrive): both give the same pool, bit for bit.

use crate::grasp::Grasp;
use crate::params::{PlanParams, Settings};
use crate::sample::{Candidate, merge_chunk, merge_round};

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

    /// Ends a round merged chunk by chunk with [`merge_sampling_chunk`].
    pub fn end_round(&mut self) {
        self.rounds += 1;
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

/// Merges the next chunk of the current round (chunks in chunk order) into the pool;
/// returns the candidates it kept, in order. Merging those instead of the chunk, into the
/// same pool, gives the same pool: they are the chunk's compact stored form.
pub fn merge_sampling_chunk(
    state: &mut SamplingState,
    chunk: impl IntoIterator<Item = Candidate>,
    params: &PlanParams,
    settings: &Settings,
) -> Vec<Candidate> {
    let target = SamplingState::target(params, settings);
    merge_chunk(&mut state.pool, chunk, settings, target)
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::grasp::Grasp;
    use crate::object::ObjectModel;
    use crate::params::Profile;
    use crate::sample::{SurfaceTable, sample_chunk};
    use crate::shapes::cuboid;

    /// Every bit of a pool (`==` on f64 would equate 0.0 and -0.0).
    fn bits(pool: &[Grasp]) -> Vec<u64> {
        let mut out = Vec::new();
        for g in pool {
            let points = [g.center, g.contacts[0], g.contacts[1]];
            let vectors = [g.axis, g.normals[0], g.normals[1]];
            out.extend(points.iter().flat_map(|p| p.coords.iter().map(|x| x.to_bits())));
            out.extend(vectors.iter().flat_map(|v| v.iter().map(|x| x.to_bits())));
            out.push(g.width.to_bits());
        }
        out
    }

    /// One sampling case: the object, the parameters, and settings with a smaller round so
    /// that a case takes several rounds when its target is large.
    struct Case {
        object: ObjectModel,
        table: SurfaceTable,
        params: PlanParams,
        settings: Settings,
    }

    fn case(profile: Profile, seed: u64, grasps: usize, dims: [f64; 3]) -> Case {
        let object = ObjectModel::new(&cuboid(dims[0], dims[1], dims[2])).unwrap();
        let table = SurfaceTable::new(&object);
        let params = PlanParams { profile, seed, grasps, ..PlanParams::default() };
        let mut settings = params.settings();
        settings.surface_points = 1200;
        settings.max_sampling_rounds = 3;
        Case { object, table, params, settings }
    }

    /// The chunks of `round` with `size` points each, in chunk order.
    fn chunks(c: &Case, round: u32, size: u64) -> Vec<Vec<Candidate>> {
        let n = c.settings.surface_points as u64;
        let all = sample_chunk(&c.object, &c.table, &c.params, &c.settings, round, 0..n);
        (0..n.div_ceil(size))
            .map(|i| {
                let r = i * size..((i + 1) * size).min(n);
                all.iter().filter(|x| r.contains(&x.point)).copied().collect()
            })
            .collect()
    }

    /// Runs every round three ways: whole rounds, chunk by chunk, and chunk by chunk on the
    /// kept candidates of the chunk-by-chunk merge; returns the three final states.
    fn three_ways(c: &Case, size: u64) -> [SamplingState; 3] {
        let (p, s) = (&c.params, &c.settings);
        let mut whole = SamplingState::default();
        let mut by_chunk = SamplingState::default();
        let mut compact = SamplingState::default();
        while whole.wants_round(p, s) {
            let round = whole.rounds;
            let chunks = chunks(c, round, size);
            for chunk in &chunks {
                let kept = merge_sampling_chunk(&mut by_chunk, chunk.clone(), p, s);
                let again = merge_sampling_chunk(&mut compact, kept.clone(), p, s);
                assert_eq!(again, kept, "re-merging the kept candidates keeps them all");
            }
            by_chunk.end_round();
            compact.end_round();
            merge_sampling(&mut whole, chunks, p, s);
            assert_eq!(by_chunk.wants_round(p, s), whole.wants_round(p, s));
        }
        [whole, by_chunk, compact]
    }

    #[track_caller]
    fn check(c: &Case, size: u64) {
        let [whole, by_chunk, compact] = three_ways(c, size);
        assert_eq!(bits(&by_chunk.pool), bits(&whole.pool), "chunk by chunk, size {size}");
        assert_eq!(bits(&compact.pool), bits(&whole.pool), "kept candidates, size {size}");
        assert_eq!((by_chunk.rounds, compact.rounds), (whole.rounds, whole.rounds));
    }

    #[test]
    fn chunk_merges_equal_the_round_merge_when_the_target_is_reached_mid_round() {
        // 3 grasps: the pool fills within the first chunks; later chunks keep nothing.
        let c = case(Profile::Dnaas, 5, 3, [0.03, 0.045, 0.1]);
        assert_eq!(three_ways(&c, 1200)[0].pool.len(), 3);
        for size in [1, 100, 1200] {
            check(&c, size);
        }
        let kept: Vec<usize> = chunks(&c, 0, 100)
            .into_iter()
            .scan(SamplingState::default(), |st, ch| {
                Some(merge_sampling_chunk(st, ch, &c.params, &c.settings).len())
            })
            .collect();
        assert_eq!(kept.iter().sum::<usize>(), 3);
        assert_eq!(kept.last(), Some(&0));
    }

    #[test]
    fn chunk_merges_equal_the_round_merge_over_several_rounds() {
        let c = case(Profile::Default, 9, 400, [0.03, 0.045, 0.1]);
        let [whole, ..] = three_ways(&c, 500);
        assert!(whole.rounds > 1, "the case should need more than one round");
        for size in [7, 500] {
            check(&c, size);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(12))]

        #[test]
        fn chunk_merges_and_kept_candidates_give_the_pool_of_the_round_merge(
            seed in any::<u64>(),
            dnaas in any::<bool>(),
            grasps in 1usize..300,
            size in prop::sample::select(vec![1u64, 13, 250, 500, 1200]),
            dims in proptest::array::uniform3(0.01f64..0.08),
        ) {
            let profile = if dnaas { Profile::Dnaas } else { Profile::Default };
            check(&case(profile, seed, grasps, dims), size);
        }
    }
}

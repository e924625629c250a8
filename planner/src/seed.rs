//! Seeded random streams: every random draw is a function of (request seed, stage, item).
//!
//! An "item" is the smallest unit of chunkable work (a surface point, a grasp id, a
//! Monte-Carlo object sample). Seeding per item rather than per chunk makes every stage
//! invariant to how the work is split: chunk boundaries never change a single draw.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The stage a random stream belongs to. The discriminant is part of the seed: never
/// renumber an existing variant (it would change every grasp set).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Stage {
    /// Surface point positions for antipodal sampling.
    SurfacePoint = 1,
    /// Cone directions drawn at one surface point.
    Antipodal = 2,
    /// Final shuffle of the candidate pool.
    PoolShuffle = 3,
    /// Per-grasp Monte-Carlo perturbations (gripper pose, friction).
    RobustGrasp = 4,
    /// Shared object perturbations (common random numbers across grasps).
    RobustObject = 5,
}

/// A deterministic generator for `(seed, stage, round, item)`.
pub fn rng_for(seed: u64, stage: Stage, round: u32, item: u64) -> ChaCha8Rng {
    let mut h = blake3::Hasher::new();
    h.update(b"dnaas-rs/rng/v1");
    h.update(&seed.to_le_bytes());
    h.update(&(stage as u32).to_le_bytes());
    h.update(&round.to_le_bytes());
    h.update(&item.to_le_bytes());
    ChaCha8Rng::from_seed(*h.finalize().as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngCore;

    #[test]
    fn streams_differ_by_every_coordinate() {
        let base = rng_for(7, Stage::Antipodal, 0, 3).next_u64();
        assert_eq!(base, rng_for(7, Stage::Antipodal, 0, 3).next_u64());
        assert_ne!(base, rng_for(8, Stage::Antipodal, 0, 3).next_u64());
        assert_ne!(base, rng_for(7, Stage::SurfacePoint, 0, 3).next_u64());
        assert_ne!(base, rng_for(7, Stage::Antipodal, 1, 3).next_u64());
        assert_ne!(base, rng_for(7, Stage::Antipodal, 0, 4).next_u64());
    }
}

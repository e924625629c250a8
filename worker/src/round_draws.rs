//! The draw a sampling round's tasks share: with the `dnaas` profile every chunk of a round
//! snaps to the same evenly spread samples, drawn from one stream of the round (the
//! planner keeps them with the mesh). When several chunks of a round start at once, in one
//! worker or in the in-process workers sharing a mesh cache, the first one draws them on the
//! compute pool and the others wait for that draw here, asynchronously (a rayon thread must
//! never block on another's work), instead of each drawing the same set. Results are
//! unchanged: a draw is a pure function of the mesh, the seed and the round.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, PoisonError};

use planner::mesh::MeshHash;
use planner::params::{ContactSearch, PlanParams};
use planner::pipeline::PreparedMesh;
use tokio::sync::OnceCell;

use crate::compute::on_pool;

/// Rounds remembered (a round's chunks arrive together; older rounds are long drawn).
const ROUNDS: usize = 64;

/// What names a round's draw: the mesh, the seed, the round and the sample count.
type RoundKey = (MeshHash, u64, u32, usize);

/// Rounds whose samples are drawn or being drawn, oldest first.
#[derive(Debug, Default)]
pub(crate) struct RoundDraws {
    rounds: Mutex<VecDeque<(RoundKey, Arc<OnceCell<()>>)>>,
}

impl RoundDraws {
    fn gate(&self, key: RoundKey) -> Arc<OnceCell<()>> {
        let mut r = self.rounds.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some((_, g)) = r.iter().find(|(k, _)| *k == key) {
            return g.clone();
        }
        let g = Arc::new(OnceCell::new());
        r.push_back((key, g.clone()));
        while r.len() > ROUNDS {
            r.pop_front();
        }
        g
    }

    /// Returns once `round`'s samples on `mesh` are drawn (by this call on `pool`, or by an
    /// earlier one). Does nothing for a sampler that draws no such samples.
    pub(crate) async fn drawn(
        &self,
        pool: &rayon::ThreadPool,
        mesh: &Arc<PreparedMesh>,
        params: &PlanParams,
        round: u32,
    ) {
        let settings = params.settings();
        // Only the snapping sampler draws such samples: no gate, no pool job for the others.
        if settings.contact_search != ContactSearch::SnapToSamples {
            return;
        }
        let key = (mesh.hash, params.seed, round, settings.surface_points);
        let (mesh, params) = (mesh.clone(), params.clone());
        self.once(key, pool, move || {
            mesh.surface.prepare_round(&mesh.object, &params, &settings, round)
        })
        .await;
    }

    /// Runs `draw` on `pool` unless `key`'s draw ran or runs already; returns once it ran.
    async fn once(
        &self,
        key: RoundKey,
        pool: &rayon::ThreadPool,
        draw: impl FnOnce() + Send + 'static,
    ) {
        self.gate(key)
            .get_or_init(|| async {
                // A panic here is the chunk's to report: its compute meets the same draw. A
                // stopped pool too: the chunk's own compute reports it.
                let _ = on_pool(pool, move || {
                    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(draw));
                })
                .await;
            })
            .await;
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};

    use super::*;

    #[tokio::test]
    async fn chunks_starting_together_share_one_draw_per_round() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
        let draws = RoundDraws::default();
        let count = Arc::new(AtomicUsize::new(0));
        let draw = || {
            let c = count.clone();
            move || {
                c.fetch_add(1, Ordering::SeqCst);
            }
        };
        let key = |round| (MeshHash([7; 32]), 1, round, 100);
        // Four chunks of round 0 at once, then one more after: one draw.
        tokio::join!(
            draws.once(key(0), &pool, draw()),
            draws.once(key(0), &pool, draw()),
            draws.once(key(0), &pool, draw()),
            draws.once(key(0), &pool, draw()),
        );
        draws.once(key(0), &pool, draw()).await;
        assert_eq!(count.load(Ordering::SeqCst), 1);
        // Another round, or another seed: a draw of its own.
        draws.once(key(1), &pool, draw()).await;
        draws.once((MeshHash([7; 32]), 2, 0, 100), &pool, draw()).await;
        assert_eq!(count.load(Ordering::SeqCst), 3);
    }

    #[tokio::test]
    async fn a_draw_that_panics_still_releases_the_waiting_chunks() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
        let draws = RoundDraws::default();
        let key = (MeshHash([1; 32]), 1, 0, 10);
        draws.once(key, &pool, || panic!("a planner bug")).await;
        // The pool survived the panic and the round counts as drawn.
        draws.once(key, &pool, || unreachable!("drawn once")).await;
        let (tx, rx) = tokio::sync::oneshot::channel();
        pool.spawn(move || {
            let _ = tx.send(());
        });
        rx.await.expect("the pool still runs jobs");
    }
}

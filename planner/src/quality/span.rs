//! Bounded positive span: can a target wrench be produced by non-negative combinations of
//! basis wrenches with a per-finger force budget (Dex-Net `wrench_in_positive_span`)?
//!
//! Solves `min |Gλ − w|²` over `λ ≥ 0` with `Σ λ ≤ force_limit` over each finger's block
//! (the basis columns split evenly among `fingers`) by accelerated projected gradient
//! (FISTA with restarts); the target is in the span when the residual² is below `1e-4`
//! (Dex-Net's `wrench_norm_thresh` default for this test).

use super::min_norm::{axpy, dot};
use super::wrench::Wrench;

/// Residual² below which the target counts as produced.
const RESIDUAL2_THRESH: f64 = 1e-4;
/// Iteration cap of the projected-gradient solver.
const MAX_ITERS: usize = 5_000;

/// True when `target` is a non-negative combination of `basis` with total weight at most
/// `force_limit` (one finger; non-finite input gives `false`).
pub fn wrench_in_positive_span(basis: &[Wrench], target: &Wrench, force_limit: f64) -> bool {
    wrench_in_positive_span_per_finger(basis, target, force_limit, 1)
}

/// [`wrench_in_positive_span`] with the budget per finger: the basis is split into
/// `fingers` equal consecutive blocks, each with total weight at most `force_limit` (a count
/// that does not divide the basis or zero fingers give `false`).
pub fn wrench_in_positive_span_per_finger(
    basis: &[Wrench],
    target: &Wrench,
    force_limit: f64,
    fingers: usize,
) -> bool {
    let n = basis.len();
    if fingers == 0
        || !n.is_multiple_of(fingers)
        || !(force_limit.is_finite() && force_limit >= 0.0)
    {
        return false;
    }
    if !basis.iter().flatten().chain(target).all(|v| v.is_finite()) {
        return false;
    }
    if n == 0 {
        return dot(target, target) < RESIDUAL2_THRESH;
    }
    let block = n / fingers;
    // Lipschitz constant of the gradient: 2·λ_max(GᵀG) ≤ 2·trace.
    let lip = 2.0 * basis.iter().map(|b| dot(b, b)).sum::<f64>();
    if lip == 0.0 {
        return dot(target, target) < RESIDUAL2_THRESH;
    }
    let step = 1.0 / lip;
    let residual = |lam: &[f64]| {
        let mut r = target.map(|t| -t);
        for (b, l) in basis.iter().zip(lam) {
            axpy(&mut r, *l, b);
        }
        r
    };
    let mut lam = vec![0.0; n];
    let mut y = lam.clone();
    let mut prev = lam.clone();
    let mut t = 1.0f64;
    let mut best = f64::INFINITY;
    for _ in 0..MAX_ITERS {
        let r = residual(&y);
        prev.copy_from_slice(&lam);
        for i in 0..n {
            lam[i] = y[i] - step * 2.0 * dot(&basis[i], &r);
        }
        for chunk in lam.chunks_mut(block) {
            project_capped_simplex(chunk, force_limit);
        }
        let f = dot(&residual(&lam), &residual(&lam));
        if f < RESIDUAL2_THRESH * 1e-3 {
            return true;
        }
        if f > best {
            // Restart the momentum when the objective goes up.
            t = 1.0;
            y.copy_from_slice(&lam);
        } else {
            let t_next = (1.0 + (1.0 + 4.0 * t * t).sqrt()) / 2.0;
            let mom = (t - 1.0) / t_next;
            for i in 0..n {
                y[i] = lam[i] + mom * (lam[i] - prev[i]);
            }
            t = t_next;
        }
        best = best.min(f);
    }
    best < RESIDUAL2_THRESH
}

/// Euclidean projection of `v` onto `{x ≥ 0, Σx ≤ cap}`.
fn project_capped_simplex(v: &mut [f64], cap: f64) {
    for x in v.iter_mut() {
        *x = x.max(0.0);
    }
    if v.iter().sum::<f64>() <= cap {
        return;
    }
    // Projection onto the simplex Σx = cap: x = max(v − θ, 0) with θ by sorting.
    let mut s: Vec<f64> = v.to_vec();
    s.sort_by(|a, b| b.total_cmp(a));
    let mut acc = 0.0;
    let mut theta = 0.0;
    for (k, x) in s.iter().enumerate() {
        acc += x;
        let th = (acc - cap) / (k + 1) as f64;
        if *x - th > 0.0 {
            theta = th;
        }
    }
    for x in v.iter_mut() {
        *x = (*x - theta).max(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn identity() -> Vec<Wrench> {
        (0..6).map(|i| std::array::from_fn(|k| f64::from(i == k))).collect()
    }

    #[test]
    fn dexnet_span_oracles() {
        let basis = identity();
        for target in [[0.3, 1.2, 4.0, 0.01, 2.0, 0.7], [10.0, 0.0, 0.0, 0.0, 5.0, 1.0]] {
            assert!(wrench_in_positive_span(&basis, &target, 1000.0));
        }
        for target in [[-0.3, 1.2, 4.0, 0.01, 2.0, 0.7], [-1.0; 6]] {
            assert!(!wrench_in_positive_span(&basis, &target, 1000.0));
        }
        let big = [1000.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert!(!wrench_in_positive_span(&basis, &big, 0.1));
        assert!(wrench_in_positive_span(&basis, &big, 1000.0));
        // Two fingers of 3 basis wrenches each: 2.5 along e_1 needs finger 1's whole budget.
        let t = [2.5, 0.0, 0.0, 0.0, 1.0, 0.0];
        assert!(wrench_in_positive_span_per_finger(&basis, &t, 2.5, 2));
        assert!(!wrench_in_positive_span_per_finger(&basis, &t, 2.0, 2));
        assert!(!wrench_in_positive_span_per_finger(&basis, &t, 2.5, 4));
    }

    #[test]
    fn capped_simplex_projection() {
        let mut v = [3.0, 1.0, -2.0];
        project_capped_simplex(&mut v, 2.0);
        assert_eq!(v, [2.0, 0.0, 0.0]);
        let mut v = [0.5, 0.25, -2.0];
        project_capped_simplex(&mut v, 2.0);
        assert_eq!(v, [0.5, 0.25, 0.0]);
        let mut v = [1.5, 1.5, 0.0];
        project_capped_simplex(&mut v, 2.0);
        assert_eq!(v, [1.0, 1.0, 0.0]);
    }
}

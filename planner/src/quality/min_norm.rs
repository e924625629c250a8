//! Minimum-norm point of the convex hull of points in R^6 (Wolfe's algorithm, 1976).
//!
//! Wolfe's method keeps a "corral" `S` of affinely independent points and convex weights on
//! it. Major step: add the point most opposed to the current iterate `x`. Minor steps: move
//! toward the affine min-norm point of `aff(S)`, dropping points whose weight would turn
//! negative, until that point lies inside `conv(S)`. It ends when no point improves
//! (`|x|² − min_j p_j·x ≤ 1e-14·max|p|·|x|`), when `|x|` falls below `1e-14·max|p|`, or
//! after an iteration cap. At most 7 points ever carry weight in R^6. No allocation.

use super::wrench::Wrench;

/// Largest corral: 7 affinely independent points in R^6.
const MAX_SUPPORT: usize = 7;

/// Result of [`min_norm`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinNorm {
    /// Euclidean norm of the minimum-norm point.
    pub norm: f64,
    /// The minimum-norm point `Σ λ_i p_i`.
    pub point: Wrench,
    support: [usize; MAX_SUPPORT],
    weights: [f64; MAX_SUPPORT],
    len: usize,
}

impl MinNorm {
    /// `(index, weight)` of every point with positive weight (at most 7), in corral order.
    pub fn support(&self) -> impl Iterator<Item = (usize, f64)> + '_ {
        self.support[..self.len].iter().copied().zip(self.weights[..self.len].iter().copied())
    }

    /// Weights of all `n` points (zeros off the support).
    pub fn weights(&self, n: usize) -> Vec<f64> {
        let mut w = vec![0.0; n];
        for (i, l) in self.support() {
            if let Some(slot) = w.get_mut(i) {
                *slot = l;
            }
        }
        w
    }
}

/// Minimum-norm point of `conv(points)`: `(|x|, λ)` with `λ` the convex weights of all
/// points. An empty slice gives `(∞, [])`.
pub fn min_norm_point(points: &[Wrench]) -> (f64, Vec<f64>) {
    match min_norm(points) {
        Some(m) => (m.norm, m.weights(points.len())),
        None => (f64::INFINITY, Vec::new()),
    }
}

/// Minimum-norm point of `conv(points)`, or `None` for an empty slice.
pub fn min_norm(points: &[Wrench]) -> Option<MinNorm> {
    let first = points.first()?;
    let scale = points.iter().map(norm).fold(0.0, f64::max);
    let mut best = (0, norm2(first));
    for (i, p) in points.iter().enumerate() {
        let n2 = norm2(p);
        if n2 < best.1 {
            best = (i, n2);
        }
    }
    let mut st = MinNorm {
        norm: 0.0,
        point: points[best.0],
        support: [best.0; MAX_SUPPORT],
        weights: [0.0; MAX_SUPPORT],
        len: 1,
    };
    st.weights[0] = 1.0;
    if !(scale.is_finite() && scale > 0.0) {
        st.norm = if scale == 0.0 { 0.0 } else { f64::NAN };
        return Some(st);
    }
    let zero = 1e-14 * scale;
    let max_iters = 50 * (points.len() + MAX_SUPPORT);
    let mut iters = 0;
    'major: loop {
        let x = st.point;
        let x2 = norm2(&x);
        if x2.sqrt() <= zero {
            break;
        }
        let (j, pjx) = points
            .iter()
            .enumerate()
            .map(|(i, p)| (i, dot(p, &x)))
            .fold((usize::MAX, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
        if j == usize::MAX || x2 - pjx <= 1e-14 * scale * x2.sqrt() {
            break;
        }
        if st.len == MAX_SUPPORT || st.support[..st.len].contains(&j) {
            break;
        }
        st.support[st.len] = j;
        st.weights[st.len] = 0.0;
        st.len += 1;
        loop {
            iters += 1;
            if iters > max_iters {
                break 'major;
            }
            let Some(alpha) = affine_min(points, &st.support[..st.len], scale) else {
                // Numerically dependent corral: keep the last convex iterate.
                st.len -= 1;
                break 'major;
            };
            if alpha[..st.len].iter().all(|&a| a > 0.0) {
                st.weights[..st.len].copy_from_slice(&alpha[..st.len]);
                st.point = combine(points, &st.support[..st.len], &alpha[..st.len]);
                continue 'major;
            }
            // Step from the current weights toward alpha until a weight hits zero.
            // Some alpha is <= 0 here, so the ratio test always picks a point to drop.
            let mut theta = f64::INFINITY;
            let mut drop = 0;
            for (k, (&a, &l)) in alpha.iter().zip(&st.weights).take(st.len).enumerate() {
                if a <= 0.0 {
                    let denom = l - a;
                    let t = if denom > 0.0 { l / denom } else { 0.0 };
                    if t < theta {
                        theta = t;
                        drop = k;
                    }
                }
            }
            if theta <= 0.0 && drop == st.len - 1 {
                // The entering point cannot take weight (rounding): no progress possible.
                st.len -= 1;
                break 'major;
            }
            for (l, &a) in st.weights.iter_mut().zip(&alpha).take(st.len) {
                *l += theta * (a - *l);
            }
            st.weights[drop] = 0.0;
            let mut keep = 0;
            for k in 0..st.len {
                if st.weights[k] > 0.0 {
                    st.support[keep] = st.support[k];
                    st.weights[keep] = st.weights[k];
                    keep += 1;
                }
            }
            st.len = keep;
            let total: f64 = st.weights[..keep].iter().sum();
            for w in &mut st.weights[..keep] {
                *w /= total;
            }
            st.point = combine(points, &st.support[..keep], &st.weights[..keep]);
        }
    }
    st.norm = norm(&st.point);
    Some(st)
}

/// Affine weights (summing to 1) of the min-norm point of `aff(points[idx])`, or `None`
/// when those points are numerically affinely dependent.
fn affine_min(points: &[Wrench], idx: &[usize], scale: f64) -> Option<[f64; MAX_SUPPORT]> {
    let base = points[idx[0]];
    let k = idx.len() - 1;
    // Modified Gram-Schmidt QR of the differences D = Q R.
    let mut q = [[0.0; 6]; 6];
    let mut r = [[0.0; 6]; 6];
    for c in 0..k {
        let mut v = sub(&points[idx[c + 1]], &base);
        for (prev, row) in q.iter().take(c).zip(r.iter_mut()) {
            let h = dot(prev, &v);
            row[c] = h;
            axpy(&mut v, -h, prev);
        }
        let n = norm(&v);
        if n <= 1e-14 * scale {
            return None;
        }
        r[c][c] = n;
        q[c] = v.map(|x| x / n);
    }
    // Minimise |base + D β|: R β = −Qᵀ base.
    let mut rhs = [0.0; 6];
    for c in 0..k {
        rhs[c] = -dot(&q[c], &base);
    }
    let mut beta = [0.0; 6];
    for c in (0..k).rev() {
        let mut s = rhs[c];
        for e in c + 1..k {
            s -= r[c][e] * beta[e];
        }
        beta[c] = s / r[c][c];
    }
    let mut alpha = [0.0; MAX_SUPPORT];
    alpha[0] = 1.0 - beta[..k].iter().sum::<f64>();
    alpha[1..=k].copy_from_slice(&beta[..k]);
    Some(alpha)
}

fn combine(points: &[Wrench], idx: &[usize], w: &[f64]) -> Wrench {
    let mut x = [0.0; 6];
    for (&i, &l) in idx.iter().zip(w) {
        axpy(&mut x, l, &points[i]);
    }
    x
}

#[inline]
pub(crate) fn dot(a: &Wrench, b: &Wrench) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]
}

#[inline]
pub(crate) fn norm2(a: &Wrench) -> f64 {
    dot(a, a)
}

#[inline]
pub(crate) fn norm(a: &Wrench) -> f64 {
    norm2(a).sqrt()
}

#[inline]
pub(crate) fn sub(a: &Wrench, b: &Wrench) -> Wrench {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3], a[4] - b[4], a[5] - b[5]]
}

#[inline]
pub(crate) fn axpy(y: &mut Wrench, a: f64, x: &Wrench) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(i: usize, s: f64) -> Wrench {
        let mut w = [0.0; 6];
        w[i] = s;
        w
    }

    #[test]
    fn dexnet_oracles() {
        let pm: Vec<Wrench> = (0..6).flat_map(|i| [e(i, 1.0), e(i, -1.0)]).collect();
        let (n, w) = min_norm_point(&pm);
        assert!(n < 1e-5, "{n}");
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let basis: Vec<Wrench> = (0..6).map(|i| e(i, 1.0)).collect();
        let (n, w) = min_norm_point(&basis);
        assert!((n - 1.0 / 6f64.sqrt()).abs() < 1e-12, "{n}");
        for l in w {
            assert!((l - 1.0 / 6.0).abs() < 1e-12);
        }
        let (n, w) = min_norm_point(&[[1.0; 6]]);
        assert!((n - 6f64.sqrt()).abs() < 1e-12);
        assert_eq!(w, vec![1.0]);
        assert_eq!(min_norm_point(&[]).0, f64::INFINITY);
    }

    /// Regression (a soft-finger wrench set from the grasp tests): the origin is the midpoint
    /// of a tiny ± torsion pair (9, 12) while the large cone wrenches have more negative dot
    /// products. An exact tie in the ratio test (θ = 1) once dropped the wrong point and made
    /// the method cycle until its iteration cap, reporting a norm of 1.4e-4.
    #[test]
    fn tiny_antipodal_pair_among_large_points() {
        let pts: [Wrench; 15] = [
            [
                0.2976157874283423,
                0.40312980683140787,
                0.8658043511137201,
                0.002015649034157039,
                -0.0014880789371417118,
                0.0,
            ],
            [
                -0.3647021883271672,
                0.7087939756066474,
                0.6044082945022092,
                0.003543969878033237,
                0.0018235109416358361,
                0.0,
            ],
            [
                -0.36470218832716755,
                0.006336447691735881,
                0.9314816883599997,
                3.1682238458679403e-5,
                0.0018235109416358379,
                0.0,
            ],
            [
                0.5684312719955439,
                0.23319143379654347,
                -0.8838213802796382,
                -0.0011659571689827174,
                0.0028421563599777193,
                0.0,
            ],
            [
                -0.1505383084696659,
                -0.1528498138760712,
                -1.0548022279551303,
                0.000764249069380356,
                -0.0007526915423483295,
                0.0,
            ],
            [
                -0.1505383084696662,
                0.653335660503291,
                -0.8420946030083466,
                -0.003266678302516455,
                -0.0007526915423483311,
                0.0,
            ],
            [
                0.173442238924563,
                0.9366131823267735,
                -0.5853832389542333,
                -0.021073796602352403,
                0.00173442238924563,
                -0.00346884477849126,
            ],
            [
                -0.5412897645107762,
                0.5143801892884771,
                -0.8321168257543041,
                -0.02178613840797085,
                -0.005412897645107761,
                0.010825795290215523,
            ],
            [
                -0.5412897645107765,
                0.9733727353100553,
                -0.0977287521197786,
                -0.011688302395496127,
                -0.005412897645107765,
                0.01082579529021553,
            ],
            [0.0, 0.0, 0.0, -2.2608397663604643e-5, 5.855196872962306e-5, 0.00012575242126311684],
            [0.0, 0.0, 0.0, 1.3998657003793814e-5, 3.841525257141723e-5, -0.0001455980650690787],
            [0.0, 0.0, 0.0, -4.760231719455392e-5, 0.0001269395125188105, -7.933719532425654e-5],
            [0.0, 0.0, 0.0, 2.2608397663604643e-5, -5.855196872962306e-5, -0.00012575242126311684],
            [0.0, 0.0, 0.0, -1.3998657003793814e-5, -3.841525257141723e-5, 0.0001455980650690787],
            [0.0, 0.0, 0.0, 4.760231719455392e-5, -0.0001269395125188105, 7.933719532425654e-5],
        ];
        let (n, w) = min_norm_point(&pts);
        assert!(n < 1e-15, "{n}");
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn segment_and_duplicates() {
        // Segment from (1, 1, 0..) to (1, -1, 0..): closest point (1, 0, ..).
        let pts = [[1.0, 1.0, 0.0, 0.0, 0.0, 0.0], [1.0, -1.0, 0.0, 0.0, 0.0, 0.0]];
        let m = min_norm(&pts).unwrap();
        assert!((m.norm - 1.0).abs() < 1e-12);
        let dup = [pts[0], pts[0], pts[1], pts[1], pts[0]];
        let (n, w) = min_norm_point(&dup);
        assert!((n - 1.0).abs() < 1e-12);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
}

//! Markers to destinations with the least total distance.

use nalgebra::Vector2;
use std::sync::OnceLock;

/// Up to this many markers every assignment is weighed.
pub(super) const SMALL: usize = 7;

/// Markers to destinations with the least total distance (all permutations
/// up to 7 markers, greedy beyond).
pub(super) fn assign(from: &[Vector2<f64>], to: &[Vector2<f64>]) -> Vec<usize> {
    let m = from.len();
    if m <= SMALL {
        least_order(&distances(from, to), m)[..m]
            .iter()
            .map(|&d| d as usize)
            .collect()
    } else {
        let mut used = vec![false; m];
        (0..m)
            .map(|k| {
                let d = (0..m)
                    .filter(|&d| !used[d])
                    .min_by(|&a, &b| {
                        (from[k] - to[a])
                            .norm()
                            .total_cmp(&(from[k] - to[b]).norm())
                    })
                    .expect("as many targets as markers");
                used[d] = true;
                d
            })
            .collect()
    }
}

/// `dist[k][d]`, marker k's distance to destination d (m ≤ `SMALL` of
/// each).
pub(super) fn distances(from: &[Vector2<f64>], to: &[Vector2<f64>]) -> [[f64; SMALL]; SMALL] {
    let mut dist = [[0.0f64; SMALL]; SMALL];
    for (row, f) in dist.iter_mut().zip(from) {
        for (d, t) in row.iter_mut().zip(to) {
            *d = (f - t).norm();
        }
    }
    dist
}

/// The assignment of least total distance, `dist[k][d]` from marker k to
/// destination d (m ≤ `SMALL`): every permutation in `permute`'s order, the
/// first of the least total.
pub(super) fn least_order(dist: &[[f64; SMALL]; SMALL], m: usize) -> &'static [u8; SMALL] {
    let mut best = &orders(m)[0];
    let mut best_cost = f64::INFINITY;
    for p in orders(m) {
        let cost: f64 = p[..m]
            .iter()
            .enumerate()
            .map(|(k, &d)| dist[k][d as usize])
            .sum();
        if cost < best_cost - 1e-12 {
            best_cost = cost;
            best = p;
        }
    }
    best
}

/// Every permutation of `0..m` (m ≤ 7), in the order `permute` visits
/// them, listed once.
fn orders(m: usize) -> &'static [[u8; SMALL]] {
    static ORDERS: [OnceLock<Vec<[u8; SMALL]>>; SMALL + 1] = [const { OnceLock::new() }; SMALL + 1];
    ORDERS[m].get_or_init(|| {
        let mut out = Vec::new();
        let mut p = [0u8; SMALL];
        for (k, v) in p.iter_mut().enumerate() {
            *v = k as u8;
        }
        permute(&mut p[..m], 0, &mut |q| {
            let mut o = [0u8; SMALL];
            o[..m].copy_from_slice(q);
            out.push(o);
        });
        out
    })
}

fn permute<F: FnMut(&[u8])>(p: &mut [u8], k: usize, f: &mut F) {
    if k == p.len() {
        f(p);
        return;
    }
    for i in k..p.len() {
        p.swap(k, i);
        permute(p, k + 1, f);
        p.swap(k, i);
    }
}

#[cfg(test)]
mod tests {
    use super::assign;
    use nalgebra::Vector2;

    /// Every permutation by Heap's algorithm (another order than
    /// `permute`'s): the least total distance.
    fn least_total(from: &[Vector2<f64>], to: &[Vector2<f64>]) -> f64 {
        fn heap(k: usize, p: &mut Vec<usize>, visit: &mut dyn FnMut(&[usize])) {
            if k <= 1 {
                visit(p);
                return;
            }
            for i in 0..k {
                heap(k - 1, p, visit);
                let j = if k.is_multiple_of(2) { i } else { 0 };
                p.swap(j, k - 1);
            }
        }
        let mut p: Vec<usize> = (0..from.len()).collect();
        let mut best = f64::INFINITY;
        heap(from.len(), &mut p, &mut |q| {
            let c: f64 = q
                .iter()
                .enumerate()
                .map(|(k, &d)| (from[k] - to[d]).norm())
                .sum();
            best = best.min(c);
        });
        best
    }

    #[test]
    fn the_assignment_has_the_least_total_distance_of_all() {
        let mut x = 0.37f64;
        let mut next = || {
            // A logistic map: a deterministic spread of points in [0, 1).
            x = 3.99 * x * (1.0 - x);
            x
        };
        for m in 1..=7 {
            for _ in 0..20 {
                let from: Vec<Vector2<f64>> =
                    (0..m).map(|_| Vector2::new(next(), next())).collect();
                let to: Vec<Vector2<f64>> = (0..m).map(|_| Vector2::new(next(), next())).collect();
                let a = assign(&from, &to);
                let mut seen = a.clone();
                seen.sort();
                assert_eq!(seen, (0..m).collect::<Vec<_>>(), "a permutation");
                let total: f64 = a
                    .iter()
                    .enumerate()
                    .map(|(k, &d)| (from[k] - to[d]).norm())
                    .sum();
                assert!(
                    (total - least_total(&from, &to)).abs() < 1e-9,
                    "m = {m}: {total}"
                );
            }
        }
    }
}

//! Markers to destinations with the least total distance.

use nalgebra::Vector2;

/// Markers to destinations with the least total distance (all permutations
/// up to 7 markers, greedy beyond).
pub(super) fn assign(from: &[Vector2<f64>], to: &[Vector2<f64>]) -> Vec<usize> {
    let m = from.len();
    if m <= 7 {
        let mut perm: Vec<usize> = (0..m).collect();
        let mut best = perm.clone();
        let mut best_cost = f64::INFINITY;
        permute(&mut perm, 0, &mut |p| {
            let cost: f64 = p
                .iter()
                .enumerate()
                .map(|(k, &d)| (from[k] - to[d]).norm())
                .sum();
            if cost < best_cost - 1e-12 {
                best_cost = cost;
                best = p.to_vec();
            }
        });
        best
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

fn permute(p: &mut Vec<usize>, k: usize, f: &mut dyn FnMut(&[usize])) {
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

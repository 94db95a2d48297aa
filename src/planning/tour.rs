//! FINDTOUR: an open tour of the cluster centres from a start point, by
//! nearest neighbour improved with 2-opt.

use nalgebra::Vector2;

fn length(order: &[usize], pts: &[Vector2<f64>], start: &Vector2<f64>) -> f64 {
    let mut prev = *start;
    let mut total = 0.0;
    for &i in order {
        total += (pts[i] - prev).norm();
        prev = pts[i];
    }
    total
}

/// The visiting order of `pts` starting from `start`.
pub fn find_tour(pts: &[Vector2<f64>], start: &Vector2<f64>) -> Vec<usize> {
    let n = pts.len();
    let mut left: Vec<usize> = (0..n).collect();
    let mut order = Vec::with_capacity(n);
    let mut here = *start;
    while !left.is_empty() {
        let (pos, _) = left
            .iter()
            .enumerate()
            .min_by(|a, b| {
                (pts[*a.1] - here)
                    .norm()
                    .total_cmp(&(pts[*b.1] - here).norm())
            })
            .expect("non-empty");
        let next = left.swap_remove(pos);
        here = pts[next];
        order.push(next);
    }
    // 2-opt on the open path (the start is fixed).
    let mut improved = true;
    let mut passes = 0;
    while improved && passes < 50 {
        improved = false;
        passes += 1;
        for i in 0..n {
            for j in i + 1..n {
                let before = if i == 0 { *start } else { pts[order[i - 1]] };
                let a = pts[order[i]];
                let b = pts[order[j]];
                let after = if j + 1 < n {
                    Some(pts[order[j + 1]])
                } else {
                    None
                };
                let old = (a - before).norm() + after.map_or(0.0, |c| (c - b).norm());
                let new = (b - before).norm() + after.map_or(0.0, |c| (c - a).norm());
                if new + 1e-12 < old {
                    order[i..=j].reverse();
                    improved = true;
                }
            }
        }
    }
    debug_assert!(length(&order, pts, start).is_finite());
    order
}

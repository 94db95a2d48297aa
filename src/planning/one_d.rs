//! The one-dimensional example of §III: beacons on a line, a variance that
//! grows with distance, fused by Algorithm 1, and the hopping gait that
//! walks the beacons out to cover a task.

use crate::uncertainty::one_d;

/// One action of a 1-D plan.
#[derive(Clone, Debug, PartialEq)]
pub enum Action1D {
    MoveBeacon { beacon: usize, to: f64 },
    Complete { task: f64 },
}

/// Certainty at `x` from the beacons other than `skip`.
fn certainty_at(
    x: f64,
    beacons: &[f64],
    skip: Option<usize>,
    sigma: &dyn Fn(f64) -> f64,
    certainty: &dyn Fn(f64) -> f64,
) -> f64 {
    let vars: Vec<f64> = beacons
        .iter()
        .enumerate()
        .filter(|(i, _)| Some(*i) != skip)
        .map(|(_, b)| sigma((x - b).abs()))
        .collect();
    one_d::fuse(&vars).map(certainty).unwrap_or(0.0)
}

/// Walks beacons towards `task` until it is covered: each hop moves the rear
/// beacon as far towards the task as the others' coverage allows (pickup and
/// drop both at least `required`), never past the task.
pub fn plan(
    beacons: &[f64],
    task: f64,
    sigma: &dyn Fn(f64) -> f64,
    certainty: &dyn Fn(f64) -> f64,
    required: f64,
) -> Option<Vec<Action1D>> {
    let tol = 1e-9;
    let mut b = beacons.to_vec();
    let mut actions = Vec::new();
    for _ in 0..10_000 {
        if certainty_at(task, &b, None, sigma, certainty) >= required - tol {
            actions.push(Action1D::Complete { task });
            return Some(actions);
        }
        // The rear beacon: the farthest from the task.
        let rear =
            (0..b.len()).max_by(|&i, &j| (b[i] - task).abs().total_cmp(&(b[j] - task).abs()))?;
        if certainty_at(b[rear], &b, Some(rear), sigma, certainty) < required - tol {
            return None;
        }
        // Farthest point towards the task with the drop covered: bisection
        // on the distance travelled.
        let dir = (task - b[rear]).signum();
        let ok = |x: f64| certainty_at(x, &b, Some(rear), sigma, certainty) >= required - tol;
        let span = (task - b[rear]).abs();
        let travel = if ok(b[rear] + dir * span) {
            span
        } else {
            // The region the others cover need not start at the rear
            // beacon: find its far edge, scanning from the task's side.
            let n = 1000;
            let step = span / n as f64;
            let d = (0..=n)
                .rev()
                .map(|s| step * s as f64)
                .find(|&d| ok(b[rear] + dir * d))?;
            let (mut lo, mut hi) = (d, (d + step).min(span));
            while hi - lo > 1e-12 {
                let mid = 0.5 * (lo + hi);
                if ok(b[rear] + dir * mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            lo
        };
        let to = b[rear] + dir * travel;
        if (to - b[rear]).abs() < 1e-9 {
            return None;
        }
        b[rear] = to;
        actions.push(Action1D::MoveBeacon { beacon: rear, to });
    }
    None
}

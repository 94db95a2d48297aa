//! A quadrilateral from a dark region: the convex hull of its outline and
//! the hull's four extreme points, if the hull is close to them.

use super::regions::Region;
use nalgebra::Vector2;

/// A quadrilateral from a region's outline: the hull's extreme points,
/// if the hull is close to that quadrilateral.
pub(super) fn quad(region: &Region, min_side: f64) -> Option<[Vector2<f64>; 4]> {
    if region.outline.len() < 16 {
        return None;
    }
    // The outline comes in order of rows, then columns.
    let hull = hull_of_sorted(&region.outline);
    if hull.len() < 4 {
        return None;
    }
    let hull_area = polygon_area(&hull);
    let c = hull.iter().sum::<Vector2<f64>>() / hull.len() as f64;
    let far = |from: &Vector2<f64>| {
        hull.iter()
            .copied()
            .max_by(|a, b| {
                (a - from)
                    .norm_squared()
                    .total_cmp(&(b - from).norm_squared())
            })
            .expect("a hull has points")
    };
    let a = far(&c);
    let b = far(&a);
    let ab = b - a;
    let side = |p: &Vector2<f64>| ab.perp(&(p - a));
    let p1 = hull
        .iter()
        .copied()
        .max_by(|x, y| side(x).total_cmp(&side(y)))?;
    let p2 = hull
        .iter()
        .copied()
        .min_by(|x, y| side(x).total_cmp(&side(y)))?;
    if side(&p1) <= 0.0 || side(&p2) >= 0.0 {
        return None;
    }
    let mut quad = [a, p1, b, p2];
    // Clockwise in the image (y down): increasing angle about the centre.
    let centre = quad.iter().sum::<Vector2<f64>>() / 4.0;
    quad.sort_by(|u, v| {
        let au = (u.y - centre.y).atan2(u.x - centre.x);
        let av = (v.y - centre.y).atan2(v.x - centre.x);
        au.total_cmp(&av)
    });
    let area = polygon_area(&quad);
    if area < 0.85 * hull_area {
        return None;
    }
    for i in 0..4 {
        let s = (quad[(i + 1) % 4] - quad[i]).norm();
        if s < min_side {
            return None;
        }
        // Convex, and no side much shorter than the others.
        let (p, q, r) = (quad[i], quad[(i + 1) % 4], quad[(i + 2) % 4]);
        if (q - p).perp(&(r - q)) <= 0.0 {
            return None;
        }
    }
    let sides: Vec<f64> = (0..4)
        .map(|i| (quad[(i + 1) % 4] - quad[i]).norm())
        .collect();
    let (smin, smax) = sides
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &s| (a.min(s), b.max(s)));
    if smax > 8.0 * smin {
        return None;
    }
    Some(quad)
}

/// Convex hull (Andrew's monotone chain), without collinear points.
#[cfg(test)]
fn convex_hull(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let mut p: Vec<Vector2<f64>> = points.to_vec();
    p.sort_by(|a, b| a.y.total_cmp(&b.y).then(a.x.total_cmp(&b.x)));
    p.dedup();
    hull_of_sorted(&p)
}

/// The convex hull of distinct points sorted by y, then x (Andrew's
/// monotone chain, y standing for its x), without collinear points.
fn hull_of_sorted(p: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    if p.len() < 3 {
        return p.to_vec();
    }
    let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| (a - o).perp(&(b - o));
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vector2<f64>>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for q in iter {
            while hull.len() >= start + 2
                && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(*q);
        }
        hull.pop();
    }
    hull
}

pub(super) fn polygon_area(p: &[Vector2<f64>]) -> f64 {
    let n = p.len();
    (0..n)
        .map(|i| p[i].perp(&p[(i + 1) % n]))
        .sum::<f64>()
        .abs()
        * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hull_of_a_filled_square_is_its_four_corners() {
        let points: Vec<Vector2<f64>> = (0..=10)
            .flat_map(|x| (0..=10).map(move |y| Vector2::new(x as f64, y as f64)))
            .collect();
        let hull = convex_hull(&points);
        assert_eq!(hull.len(), 4, "{hull:?}");
        assert!((polygon_area(&hull) - 100.0).abs() < 1e-12);
        let triangle = [
            Vector2::new(0.0, 0.0),
            Vector2::new(4.0, 0.0),
            Vector2::new(0.0, 3.0),
        ];
        assert!((polygon_area(&triangle) - 6.0).abs() < 1e-12);
    }

    fn outline(corners: &[Vector2<f64>]) -> Region {
        let mut boundary = Vec::new();
        for i in 0..corners.len() {
            let (a, b) = (corners[i], corners[(i + 1) % corners.len()]);
            for k in 0..40 {
                let p = a + (b - a) * (k as f64 / 40.0);
                boundary.push(Vector2::new(p.x.round(), p.y.round()));
            }
        }
        boundary.sort_by(|a, b| a.y.total_cmp(&b.y).then(a.x.total_cmp(&b.x)));
        boundary.dedup();
        Region { outline: boundary }
    }

    #[test]
    fn a_turned_square_gives_its_corners_clockwise_and_a_disc_gives_none() {
        let c = Vector2::new(60.0, 50.0);
        let (r, turn) = (30.0_f64, 0.4_f64);
        let corners: Vec<Vector2<f64>> = (0..4)
            .map(|k| {
                let a = turn + k as f64 * std::f64::consts::FRAC_PI_2;
                c + Vector2::new(a.cos(), a.sin()) * r
            })
            .collect();
        let q = quad(&outline(&corners), 10.0).expect("a square");
        for p in &corners {
            let e = q
                .iter()
                .map(|x| (x - p).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(e < 1.0, "{p:?} not among {q:?}");
        }
        // Clockwise in the image (y down): each turn is to the right.
        for i in 0..4 {
            let (a, b, d) = (q[i], q[(i + 1) % 4], q[(i + 2) % 4]);
            assert!((b - a).perp(&(d - b)) > 0.0);
        }
        let disc: Vec<Vector2<f64>> = (0..64)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 64.0;
                c + Vector2::new(a.cos(), a.sin()) * r
            })
            .collect();
        assert!(quad(&outline(&disc), 10.0).is_none());
    }
}

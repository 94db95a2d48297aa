//! A transit's route: where it climbs, crosses and comes down, chosen so
//! that a load hanging from the jaws keeps two markers in view past it.

use crate::planning::World;
use nalgebra::{Vector2, Vector3};

/// Where a transit crosses: it climbs from where it starts to `shift`
/// beside `from` (x, y) at cruise height, crosses to `land` beside the goal
/// and comes down to the goal from there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Route {
    pub(super) from: Vector2<f64>,
    pub(super) shift: Vector2<f64>,
    pub(super) land: Vector2<f64>,
}

impl Route {
    pub(super) fn straight(from: Vector2<f64>) -> Route {
        Route {
            from,
            shift: Vector2::zeros(),
            land: Vector2::zeros(),
        }
    }

    pub(super) fn is_straight(&self) -> bool {
        self.shift.norm() < 1e-12 && self.land.norm() < 1e-12
    }
}

/// A loaded transit's cruise height and route from `from` to `goal`
/// (vehicle positions; the camera sits `mount` from the vehicle's centre),
/// by [`World::crossing`] in `world`, the world as the vehicle believes it;
/// failing that, straight across `max_rise` above `base`, the higher end,
/// or higher where the load would not clear what stands between there
/// ([`World::clear_crossing`]: a plate on a block under a blind crossing).
/// A resumed transit (`max_rise` 0) keeps its height.
pub(super) fn loaded_route(
    world: &World<'_>,
    mount: &Vector3<f64>,
    hang: f64,
    from: &Vector3<f64>,
    base: f64,
    max_rise: f64,
    goal: &Vector3<f64>,
) -> (f64, Route) {
    let crossing = (max_rise > 0.0)
        .then(|| world.crossing(&(from + mount), &(goal + mount), hang))
        .flatten();
    match crossing {
        Some(c) => (
            c.cruise - mount.z,
            Route {
                from: from.xy(),
                shift: c.shift,
                land: c.land,
            },
        ),
        None => {
            let clear = (max_rise > 0.0)
                .then(|| world.clear_crossing(&(from + mount), &(goal + mount), hang))
                .flatten()
                .map_or(f64::NEG_INFINITY, |c| c.cruise - mount.z);
            ((base + max_rise).max(clear), Route::straight(from.xy()))
        }
    }
}

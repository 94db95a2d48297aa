//! The physics alone: the vehicle hovering over 200 placed blocks (a 10 × 10
//! slab two layers deep, seated on the foundation's connectors), stepped at
//! 200 Hz on one core. Prints steps per second and the real-time factor.

use nalgebra::Vector3;
use std::time::Instant;
use tidemark::physics::{BlockGeometry, Twin, Wrench};
use tidemark::scene::{GridSpec, VehicleParams, WaterParams};

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        println!("physics benchmark: run with `cargo bench --bench physics`");
        return;
    }
    let rate = 200.0;
    let grid = GridSpec::default();
    let g = BlockGeometry::for_grid(&grid);
    let mut twin = Twin::new(
        &VehicleParams::default(),
        &WaterParams::default(),
        rate,
        Vector3::new(1.0, 1.0, 1.5),
    );
    twin.volume = twin.hydro.neutral_volume();
    let columns: Vec<[i32; 2]> = (0..10).flat_map(|i| (0..10).map(move |j| [i, j])).collect();
    twin.add_foundation(&grid, &columns);
    for k in 0..2 {
        for c in &columns {
            twin.spawn_block(
                &grid,
                Vector3::new(
                    c[0] as f64 * grid.pitch,
                    c[1] as f64 * grid.pitch,
                    k as f64 * g.height,
                ),
            );
        }
    }
    twin.command_wrench(&Wrench::new(5.0, 0.0, 0.0, 0.0, 0.0, 1.0));
    // Let the blocks settle, then time.
    for _ in 0..200 {
        twin.step();
    }
    let steps = 4000;
    let mut medians = Vec::new();
    for _ in 0..3 {
        let start = Instant::now();
        for _ in 0..steps {
            twin.step();
        }
        medians.push(steps as f64 / start.elapsed().as_secs_f64());
    }
    medians.sort_by(f64::total_cmp);
    let sps = medians[1];
    println!(
        "vehicle + 200 blocks: {sps:.0} steps/s (median of 3 × {steps}), {:.0}× real time at {rate} Hz",
        sps / rate
    );
}

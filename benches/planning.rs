//! Planning plus checking (Algorithm 3, then the plan checker) for the
//! shipped Table I structure (200 blocks), the 1800-block pyramid and a
//! 20 656-block pyramid at the same scale, each with the planned walk
//! (`walk: Planned`, as the scenes set) and with the paper's gait: median
//! wall time of `TIDEMARK_BENCH_RUNS` runs (default 5; at most 3 for the largest).

use std::path::Path;
use std::time::Instant;
use tidemark::planning::{check, plan};
use tidemark::scene::{Scene, Walk};

fn time(scene: &Scene, runs: usize) -> (f64, usize, f64) {
    let mut times = Vec::new();
    let mut steps = 0;
    let mut p_success = 0.0;
    for _ in 0..runs {
        let start = Instant::now();
        let p = plan(scene, scene.cluster_radius).expect("the scene plans");
        let c = check(scene, &p);
        times.push(start.elapsed().as_secs_f64());
        steps = c.actions;
        p_success = c.p_success;
    }
    times.sort_by(f64::total_cmp);
    (times[times.len() / 2], steps, p_success)
}

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        println!("planning benchmark: run with `cargo bench --bench planning`");
        return;
    }
    let runs: usize = std::env::var("TIDEMARK_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let table1 = Scene::load(&root.join("scenes/table1_200.ron")).unwrap();
    let pyramid = Scene::load(&root.join("scenes/pyramid_1800.ron")).unwrap();
    // The same scale and markers, a 70 × 80 base four layers high.
    let text = std::fs::read_to_string(root.join("scenes/pyramid_1800.ron"))
        .unwrap()
        .replace(
            "Pyramid(x: 20, y: 26, height: 5)",
            "Pyramid(x: 70, y: 80, height: 4)",
        )
        .replace("\"pyramid_1800\"", "\"pyramid_20656\"");
    let big = Scene::parse(&text, &root.join("scenes/pyramid_20656.ron")).unwrap();
    for (scene, n) in [(&table1, runs), (&pyramid, runs), (&big, runs.min(3))] {
        // Each with the planned walk the scene asks for, and with the
        // paper's gait.
        let gait = {
            let mut s = scene.clone();
            s.walk = Walk::Gait;
            s
        };
        for (walk, scene) in [("planned", scene), ("gait", &gait)] {
            let (median, steps, p) = time(scene, n);
            println!(
                "{:>14} ({walk:>7}): {:>6} blocks, {:>6} steps, P(success) {:.4}: plan + check median {:.3} s over {n} run(s)",
                scene.name,
                scene.slots.len(),
                steps,
                p,
                median
            );
        }
    }
}

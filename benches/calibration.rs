//! The whole calibration of the paper's setting (6250 training + 5184
//! held-out positions × 500 draws, on all cores with rayon), timed end to end.
//! Runs it `TIDEMARK_BENCH_RUNS` times (default 3) and prints the median, the
//! pose solves per second and per second per core.

use std::time::Instant;
use tidemark::camera::default_camera;
use tidemark::uncertainty::{CalibrationConfig, calibrate};

fn main() {
    // `cargo bench` passes `--bench`; a plain `cargo test` run of benches
    // passes nothing and should stay quick.
    if !std::env::args().any(|a| a == "--bench") {
        println!("calibration benchmark: run with `cargo bench --bench calibration`");
        return;
    }
    let runs: usize = std::env::var("TIDEMARK_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let config = CalibrationConfig::paper(default_camera());
    let solves = ((config.training.len() + config.test.len()) * config.samples) as f64;
    let threads = rayon::current_num_threads();
    let mut times = Vec::new();
    for i in 0..runs {
        let start = Instant::now();
        let model = calibrate(&config, &|_| {}).expect("calibration runs");
        let secs = start.elapsed().as_secs_f64();
        println!(
            "run {}: {secs:.2} s (conservative {:.4})",
            i + 1,
            model.validation.conservative_fraction
        );
        times.push(secs);
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    println!("calibration median {median:.2} s over {runs} runs, {threads} threads");
    println!(
        "pose solves: {solves:.0} in all, {:.0}/s, {:.0}/s per core",
        solves / median,
        solves / median / threads as f64
    );
}

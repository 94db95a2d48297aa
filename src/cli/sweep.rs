//! `tidemark sweep`: missions over seeds and control-noise levels, whole or
//! one shard of them (a cluster's array task), each case appended to a file
//! as it finishes; `sweep merge` gathers shards into the whole table and
//! `sweep status` says how far they have got.

use super::mission::load_plan;
use super::{Localization, bar, check_output, flag, load_building_scene, mission_flags, say};
use anyhow::{Result, bail};
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use tidemark::error::Error;
use tidemark::io::write_atomic;
use tidemark::mission::{
    CAMERA_RATE, CaseLog, CaseRecording, CaseResult, ControlNoise, Shard, SweepConfig, SweepResult,
    check_camera_latency, gather, run_cases, summarize, wilson_interval,
};
use tidemark::scene::Scene;

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    action: Option<SweepAction>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Subcommand)]
enum SweepAction {
    /// Gather shards' case files into the whole sweep's table: the same
    /// table and --out file the unsharded sweep gives.
    Merge(MergeArgs),
    /// How far shards have got: cases done, failed and left, and the
    /// success rate so far.
    Status(StatusArgs),
}

#[derive(Args)]
struct RunArgs {
    /// Scene file (RON).
    #[arg(required = true)]
    scene: Option<PathBuf>,
    /// Noise levels, separated by ';' (each a --control-noise SPEC).
    #[arg(long, default_value = "none;realistic;realistic*2;realistic*4;rough")]
    control_noise: String,
    /// Missions per level (seeds first-seed, first-seed + 1, ...).
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    #[arg(long, default_value_t = 1)]
    first_seed: u64,
    /// Localization source (as for `run`).
    #[arg(long, value_enum, default_value_t = Localization::Projected)]
    localization: Localization,
    /// Plan file (JSON); default: plan the scene now.
    #[arg(long)]
    plan: Option<PathBuf>,
    /// Write the results here: CSV if the name ends in .csv, else JSON.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seconds from a frame's exposure to its fix (as for `run`).
    #[arg(long, allow_negative_numbers = true)]
    camera_latency: Option<f64>,
    /// Record every case to DIR/case_NNNN_seedS.mcap (as `run --record`;
    /// DIR is created if missing).
    #[arg(long, value_name = "DIR")]
    record: Option<PathBuf>,
    /// With --record: every N-th camera image of a rendered case (0: none).
    #[arg(long, default_value_t = 1, requires = "record")]
    record_images: u32,
    #[command(flatten)]
    faults: super::FaultArgs,
    /// Run shard I of N only (I counts from 0): the cases whose number is I
    /// modulo N. Without it, a Slurm array task or a Kubernetes indexed job
    /// gives the shard (see --shards); elsewhere the whole sweep runs.
    #[arg(long)]
    shard: Option<String>,
    /// N for a Kubernetes indexed job, whose JOB_COMPLETION_INDEX gives I.
    #[arg(long)]
    shards: Option<usize>,
    /// Append each finished case to this file as a JSON line, flushed to
    /// disk before the next starts (required for a shard).
    #[arg(long)]
    cases: Option<PathBuf>,
    /// Skip the cases already in --cases (a half-written last line is cut).
    #[arg(long, requires = "cases")]
    resume: bool,
}

#[derive(Args)]
struct MergeArgs {
    /// Shards' case files, in any order.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Write the table here: CSV if the name ends in .csv, else JSON.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Merge even with cases missing (listed on standard error).
    #[arg(long)]
    allow_missing: bool,
}

#[derive(Args)]
struct StatusArgs {
    /// Shards' case files.
    #[arg(required = true)]
    files: Vec<PathBuf>,
}

pub fn run(args: &SweepArgs) -> Result<ExitCode> {
    match &args.action {
        Some(SweepAction::Merge(m)) => merge(m),
        Some(SweepAction::Status(s)) => status(s),
        None => run_sweep(&args.run),
    }
}

/// The sweep the flags describe.
fn config(args: &RunArgs) -> Result<SweepConfig> {
    let levels: Vec<ControlNoise> = args
        .control_noise
        .split(';')
        .filter(|s| !s.trim().is_empty())
        .map(ControlNoise::parse)
        .collect::<Result<_, _>>()
        .map_err(flag("--control-noise"))?;
    if levels.is_empty() {
        return Err(Error::value("--control-noise", &args.control_noise, "names no level").into());
    }
    if args.seeds == 0 {
        return Err(Error::value("--seeds", 0, "must be at least 1").into());
    }
    if let Some(l) = args.camera_latency {
        check_camera_latency(l, CAMERA_RATE).map_err(flag("--camera-latency"))?;
    }
    Ok(SweepConfig {
        levels,
        seeds: args.seeds,
        first_seed: args.first_seed,
        localization: args.localization.into(),
        camera_latency: args.camera_latency,
        faults: args.faults.faults()?,
        responses: args.faults.responses(),
        record: args.record.as_ref().map(|dir| CaseRecording {
            dir: dir.clone(),
            image_every: args.record_images,
        }),
    })
}

/// A number from the environment, if the variable is set.
fn env_number(name: &str) -> Result<Option<usize>> {
    match std::env::var(name) {
        Ok(v) => match v.trim().parse() {
            Ok(n) => Ok(Some(n)),
            Err(_) => bail!("{name}={v}: not a whole number"),
        },
        Err(_) => Ok(None),
    }
}

/// The shard to run and where it came from: `--shard I/N`; a Slurm array
/// task (I = SLURM_ARRAY_TASK_ID − SLURM_ARRAY_TASK_MIN, N =
/// SLURM_ARRAY_TASK_COUNT, so arrays numbered from 0 or 1 alike, step 1);
/// a Kubernetes indexed job (I = JOB_COMPLETION_INDEX, from 0; N =
/// --shards); else none.
fn shard(args: &RunArgs) -> Result<Option<(Shard, String)>> {
    if let Some(text) = &args.shard {
        let bad = || Error::value("--shard", text, "must be I/N, I from 0 to N − 1");
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (i, n) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        let shard = Shard::new(i, n).map_err(flag("--shard"))?;
        return Ok(Some((shard, format!("--shard {text}"))));
    }
    if let Some(id) = env_number("SLURM_ARRAY_TASK_ID")? {
        let min = env_number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let Some(count) = env_number("SLURM_ARRAY_TASK_COUNT")? else {
            bail!("SLURM_ARRAY_TASK_ID={id} without SLURM_ARRAY_TASK_COUNT: give --shard I/N");
        };
        if env_number("SLURM_ARRAY_TASK_STEP")?.is_some_and(|s| s != 1) {
            bail!("a Slurm array with a step other than 1: give --shard I/N");
        }
        let shard = Shard::new(id.wrapping_sub(min), count).map_err(flag("Slurm's array"))?;
        let from = format!(
            "Slurm: SLURM_ARRAY_TASK_ID={id}, SLURM_ARRAY_TASK_MIN={min}, SLURM_ARRAY_TASK_COUNT={count}"
        );
        return Ok(Some((shard, from)));
    }
    if let Some(index) = env_number("JOB_COMPLETION_INDEX")? {
        let Some(count) = args.shards else {
            bail!("JOB_COMPLETION_INDEX={index} needs --shards N (the job's completions)");
        };
        let shard = Shard::new(index, count).map_err(flag("JOB_COMPLETION_INDEX"))?;
        let from = format!("Kubernetes: JOB_COMPLETION_INDEX={index}, --shards {count}");
        return Ok(Some((shard, from)));
    }
    Ok(None)
}

/// The cases a file already holds, if they are of this sweep.
fn check_done(done: &[CaseResult], config: &SweepConfig, scene: &Scene, path: &Path) -> Result<()> {
    let total = config.levels.len() * config.seeds as usize;
    let cases = config.cases();
    for r in done {
        let ok = r.cases == total
            && r.scene == scene.name
            && r.localization == config.localization
            && cases
                .get(r.case)
                .is_some_and(|c| c.seed == r.seed && c.level == r.level)
            && config.levels.get(r.level) == Some(&r.noise);
        if !ok {
            bail!(
                "{}: case {} is of another sweep than these flags describe",
                path.display(),
                r.case
            );
        }
    }
    Ok(())
}

fn run_sweep(args: &RunArgs) -> Result<ExitCode> {
    let path = args.scene.as_ref().expect("clap requires the scene");
    let scene = load_building_scene(path)?;
    let config = config(args)?;
    if let Some(out) = &args.out {
        check_output(out, "--out")?;
    }
    if let Some(dir) = &args.record {
        std::fs::create_dir_all(dir)
            .map_err(|e| Error::value("--record", dir.display(), e.to_string()))?;
    }
    let shard = shard(args)?;
    if shard.is_some() && args.cases.is_none() {
        bail!(
            "a shard writes its cases with --cases FILE (merge them with `tidemark sweep merge`)"
        );
    }
    let plan = load_plan(&args.plan, &scene)?;
    let all = config.cases();
    let mine = match &shard {
        Some((s, from)) => {
            eprintln!("shard {}/{} ({from})", s.index, s.count);
            s.of(&all)
        }
        None => all,
    };
    let (log, done) = match &args.cases {
        Some(p) => {
            check_output(p, "--cases")?;
            let (log, done) = CaseLog::open(p, args.resume)?;
            check_done(&done, &config, &scene, p)?;
            (Some(log), done)
        }
        None => (None, Vec::new()),
    };
    // This shard's cases already done, each once.
    let wanted: std::collections::BTreeSet<usize> = mine.iter().map(|c| c.index).collect();
    let mut by_case = std::collections::BTreeMap::new();
    for r in done.into_iter().filter(|r| wanted.contains(&r.case)) {
        by_case.entry(r.case).or_insert(r);
    }
    let todo: Vec<_> = mine
        .iter()
        .copied()
        .filter(|c| !by_case.contains_key(&c.index))
        .collect();
    let mut results: Vec<CaseResult> = by_case.into_values().collect();
    let bar = bar(
        todo.len() as u64,
        "missions [{bar:40}] {pos}/{len}, {eta} left",
    );
    let failed: Mutex<Option<Error>> = Mutex::new(None);
    let append = |r: &CaseResult| {
        if let Some(log) = &log
            && let Err(e) = log.append(r)
        {
            failed
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .get_or_insert(e);
        }
        bar.inc(1);
    };
    let ran = run_cases(&scene, &plan, &config, &todo, &append).map_err(mission_flags)?;
    bar.finish_and_clear();
    if let Some(e) = failed.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e.into());
    }
    results.extend(ran);
    let mut table = summarize(&results);
    table.scene = scene.name.clone();
    table.localization = config.localization;
    print_table(&table);
    if let Some(out) = &args.out {
        write_table(out, &table)?;
    }
    Ok(ExitCode::SUCCESS)
}

fn print_table(result: &SweepResult) {
    say!(
        "{:<28} {:>8} {:>9} {:>17}  {:>9} {:>8} {:>10} {:>9}",
        "control noise",
        "missions",
        "success",
        "95% interval",
        "2 in view",
        "retries",
        "retried in",
        "worst mm"
    );
    for l in &result.levels {
        say!(
            "{:<28} {:>8} {:>8.0}% {:>7.0}% – {:>4.0}%  {:>8.1}% {:>8.2} {:>9.0}% {:>9.1}",
            l.noise.name,
            l.missions,
            100.0 * l.success_rate,
            100.0 * l.interval[0],
            100.0 * l.interval[1],
            100.0 * l.mean_two_in_view,
            l.mean_retries,
            100.0 * l.with_retries,
            1e3 * l.max_placement_error
        );
    }
    say!(
        "(retries: a mission's mean; retried in: the share of missions with any; worst: the largest true lateral error of a seated block in a successful mission)"
    );
}

fn write_table(out: &Path, result: &SweepResult) -> Result<()> {
    let text = if out.extension().is_some_and(|e| e == "csv") {
        result.to_csv()
    } else {
        result.to_json()
    };
    write_atomic(out, text.as_bytes())?;
    Ok(())
}

/// Case numbers as ranges: `0, 3–5, 9`.
fn ranges(cases: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < cases.len() {
        let mut j = i;
        while j + 1 < cases.len() && cases[j + 1] == cases[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            cases[i].to_string()
        } else {
            format!("{}–{}", cases[i], cases[j])
        });
        i = j + 1;
    }
    parts.join(", ")
}

/// The shards' cases, checked to be of one sweep; their total.
fn gathered(files: &[PathBuf]) -> Result<(Vec<CaseResult>, usize)> {
    let (results, torn) = gather(files)?;
    if torn > 0 {
        eprintln!("skipped {torn} half-written last line(s)");
    }
    let Some(first) = results.first() else {
        bail!("no finished case in {} file(s)", files.len());
    };
    let total = first.cases;
    if let Some(r) = results.iter().find(|r| {
        r.cases != total || r.scene != first.scene || r.localization != first.localization
    }) {
        bail!(
            "case {} ({} cases of {}) and case {} ({} cases of {}) are of different sweeps",
            first.case,
            first.cases,
            first.scene,
            r.case,
            r.cases,
            r.scene
        );
    }
    Ok((results, total))
}

fn merge(args: &MergeArgs) -> Result<ExitCode> {
    if let Some(out) = &args.out {
        check_output(out, "--out")?;
    }
    let (results, total) = gathered(&args.files)?;
    let missing: Vec<usize> = (0..total)
        .filter(|c| results.binary_search_by_key(c, |r| r.case).is_err())
        .collect();
    if !missing.is_empty() {
        eprintln!(
            "{} of {total} case(s) missing: {}",
            missing.len(),
            ranges(&missing)
        );
        if !args.allow_missing {
            return Ok(ExitCode::from(1));
        }
    }
    let table = summarize(&results);
    print_table(&table);
    if let Some(out) = &args.out {
        write_table(out, &table)?;
    }
    Ok(ExitCode::SUCCESS)
}

fn status(args: &StatusArgs) -> Result<ExitCode> {
    let (results, total) = gathered(&args.files)?;
    let done = results.len();
    let ok = results.iter().filter(|r| r.success).count();
    let [lo, hi] = wilson_interval(ok, done);
    say!(
        "cases            {done} of {total} done, {} left: {ok} succeeded, {} failed",
        total - done,
        done - ok
    );
    say!(
        "success so far   {:.0}% (95% interval {:.0}% – {:.0}%)",
        100.0 * ok as f64 / done as f64,
        100.0 * lo,
        100.0 * hi
    );
    let simulated: f64 = results.iter().map(|r| r.simulated_time).sum();
    say!("simulated        {simulated:.0} s in the cases done");
    Ok(ExitCode::SUCCESS)
}

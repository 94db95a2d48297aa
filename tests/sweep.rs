//! Sweeps that outgrow one machine: shards cover the sweep once, their case
//! files survive a kill and resume, and merging them gives the unsharded
//! sweep's table byte for byte.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tidemark::localization::SourceKind;
use tidemark::mission::{ControlNoise, Shard, SweepConfig};

fn tidemark(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_tidemark"));
    c.args(args);
    for var in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_STEP",
        "JOB_COMPLETION_INDEX",
    ] {
        c.env_remove(var);
    }
    c.envs(env.iter().copied());
    c.output().expect("the binary runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tidemark-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn hover() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes/hover_fusion.ron")
        .to_string_lossy()
        .into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn shards_cover_every_case_once_for_any_count() {
    let config = SweepConfig {
        levels: vec![
            ControlNoise::none(),
            ControlNoise::realistic(),
            ControlNoise::rough(),
        ],
        seeds: 7,
        first_seed: 3,
        localization: SourceKind::Projected,
        camera_latency: None,
        faults: Vec::new(),
        responses: Default::default(),
        record: None,
    };
    let all = config.cases();
    assert_eq!(all.len(), 21);
    assert_eq!((all[8].level, all[8].seed), (1, 4));
    for n in [1, 2, 3, 5, 21, 40] {
        let mut seen = vec![0; all.len()];
        let mut sizes = Vec::new();
        for i in 0..n {
            let mine = Shard::new(i, n).unwrap().of(&all);
            sizes.push(mine.len());
            for c in mine {
                seen[c.index] += 1;
            }
        }
        assert!(seen.iter().all(|&k| k == 1), "N = {n}: {seen:?}");
        let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
        assert!(hi - lo <= 1, "N = {n}: {sizes:?}");
    }
    assert!(Shard::new(3, 3).is_err() && Shard::new(0, 0).is_err());
}

const LEVELS: &str = "none;realistic";

#[test]
fn merged_shards_give_the_unsharded_table_byte_for_byte() {
    let dir = scratch("merge");
    let scene = hover();
    let args = ["--seeds", "4", "--control-noise", LEVELS];
    let mut whole = vec!["sweep", &scene];
    whole.extend(args);
    let (wj, wc) = (dir.join("whole.json"), dir.join("whole.csv"));
    let table = ok(&tidemark(&[&whole[..], &["--out", s(&wj)]].concat(), &[]));
    ok(&tidemark(&[&whole[..], &["--out", s(&wc)]].concat(), &[]));
    // Three shards, one from each way of naming it.
    let files: Vec<PathBuf> = (0..3).map(|i| dir.join(format!("s{i}.jsonl"))).collect();
    let run = |extra: &[&str], env: &[(&str, &str)]| {
        let o = tidemark(&[&whole[..], extra].concat(), env);
        ok(&o);
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let e = run(&["--shard", "0/3", "--cases", s(&files[0])], &[]);
    assert!(e.contains("shard 0/3 (--shard 0/3)"), "{e}");
    let slurm = [
        ("SLURM_ARRAY_TASK_ID", "2"),
        ("SLURM_ARRAY_TASK_MIN", "1"),
        ("SLURM_ARRAY_TASK_COUNT", "3"),
    ];
    let e = run(&["--cases", s(&files[1])], &slurm);
    assert!(e.contains("shard 1/3 (Slurm"), "{e}");
    let e = run(
        &["--shards", "3", "--cases", s(&files[2])],
        &[("JOB_COMPLETION_INDEX", "2")],
    );
    assert!(e.contains("shard 2/3 (Kubernetes"), "{e}");
    // Each shard holds its own cases: number I modulo 3.
    for (i, f) in files.iter().enumerate() {
        let text = std::fs::read_to_string(f).unwrap();
        for line in text.lines() {
            let v: serde_json::Value = serde_json::from_str(line).unwrap();
            assert_eq!(v["case"].as_u64().unwrap() % 3, i as u64, "{line}");
        }
    }
    let (mj, mc) = (dir.join("merged.json"), dir.join("merged.csv"));
    let fs: Vec<&str> = files.iter().rev().map(|f| s(f)).collect();
    let merged = ok(&tidemark(
        &[&["sweep", "merge"][..], &fs, &["--out", s(&mj)]].concat(),
        &[],
    ));
    ok(&tidemark(
        &[&["sweep", "merge"][..], &fs, &["--out", s(&mc)]].concat(),
        &[],
    ));
    assert_eq!(merged, table);
    assert_eq!(std::fs::read(&mj).unwrap(), std::fs::read(&wj).unwrap());
    assert_eq!(std::fs::read(&mc).unwrap(), std::fs::read(&wc).unwrap());
    // A shard missing: listed, exit 1, nothing written; allowed, a table.
    let partial = dir.join("partial.json");
    let o = tidemark(&["sweep", "merge", fs[0], fs[1], "--out", s(&partial)], &[]);
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("3 of 8 case(s) missing: 0, 3, 6"), "{e}");
    assert!(!partial.exists());
    let o = tidemark(&["sweep", "merge", fs[0], fs[1], "--allow-missing"], &[]);
    assert!(ok(&o).contains("realistic"));
    // Status so far.
    let o = ok(&tidemark(&["sweep", "status", fs[0], fs[1]], &[]));
    assert!(
        o.contains("5 of 8 done, 3 left: 5 succeeded, 0 failed"),
        "{o}"
    );
}

#[test]
fn a_shard_killed_mid_run_resumes_to_the_same_table() {
    let dir = scratch("kill");
    let scene = hover();
    let cases = dir.join("cases.jsonl");
    let base = ["sweep", &scene, "--seeds", "20", "--control-noise", LEVELS];
    let table = ok(&tidemark(&base, &[]));
    let mut child = Command::new(env!("CARGO_BIN_EXE_tidemark"))
        .args(base)
        .args(["--shard", "0/1", "--cases", s(&cases)])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let lines = |p: &Path| {
        std::fs::read_to_string(p)
            .map(|t| t.matches('\n').count())
            .unwrap_or(0)
    };
    let start = std::time::Instant::now();
    while lines(&cases) < 3 && start.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let at_kill = lines(&cases);
    assert!((3..40).contains(&at_kill), "{at_kill} cases when killed");
    // A half-written line, as a kill mid-write leaves.
    let mut text = std::fs::read_to_string(&cases).unwrap();
    text.push_str("{\"case\":39,\"cases\":40,\"see");
    std::fs::write(&cases, &text).unwrap();
    let o = tidemark(&["sweep", "status", s(&cases)], &[]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("skipped 1 half-written"));
    // Without --resume the file is refused; with it, the rest runs.
    let o = tidemark(&[&base[..], &["--cases", s(&cases)]].concat(), &[]);
    assert_eq!(o.status.code(), Some(2));
    let resumed = ok(&tidemark(
        &[&base[..], &["--cases", s(&cases), "--resume"]].concat(),
        &[],
    ));
    assert_eq!(resumed, table);
    let text = std::fs::read_to_string(&cases).unwrap();
    assert_eq!(text.lines().count(), 40);
    assert!(text.ends_with('\n'));
    let merged = ok(&tidemark(&["sweep", "merge", s(&cases)], &[]));
    assert_eq!(merged, table);
    // Another sweep's file is refused by name.
    let o = tidemark(
        &[
            "sweep",
            &scene,
            "--seeds",
            "3",
            "--cases",
            s(&cases),
            "--resume",
        ],
        &[],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("another sweep"));
}

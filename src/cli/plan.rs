//! `tidemark plan` and `tidemark check`: Algorithm 3's plan of a scene, and
//! any plan's certainty step by step.

use super::{as_flag, check_output, load_building_scene, say};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;
use tidemark::io::write_atomic;
use tidemark::planning::{
    Check, Plan, RadiusRow, Recounts, check_with_detector, plan, radius_table,
};
use tidemark::plot::{Format, render, table_one_figure};
use tidemark::scene::Scene;

#[derive(Args)]
pub struct PlanArgs {
    /// Scene file (RON).
    scene: PathBuf,
    /// Cluster radius r, m; default: the scene's.
    #[arg(long, allow_negative_numbers = true)]
    radius: Option<f64>,
    /// Write the plan as JSON here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Plan at each of these radii and print the paper's Table I.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    sweep_radius: Vec<f64>,
    /// With --sweep-radius: draw the table (P(success) and steps against
    /// r) to this .png or .svg file.
    #[arg(long, requires = "sweep_radius")]
    plot: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct CheckArgs {
    /// Scene file (RON).
    scene: PathBuf,
    /// Plan file (JSON).
    plan: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run_plan(args: &PlanArgs) -> Result<ExitCode> {
    let scene = load_building_scene(&args.scene)?;
    if scene.hover.is_some() {
        return Err(tidemark::error::Error::field(
            &scene.file,
            "hover",
            "a hover scene holds still and builds nothing: there is no plan to make",
        )
        .into());
    }
    if let Some(out) = &args.out {
        check_output(out, "--out")?;
    }
    if !args.sweep_radius.is_empty() {
        let format = match &args.plot {
            Some(p) => {
                check_output(p, "--plot")?;
                Some(Format::of(p).ok_or_else(|| {
                    tidemark::error::Error::value("--plot", p.display(), "must end in .png or .svg")
                })?)
            }
            None => None,
        };
        let rows = print_radius_table(&scene, &args.sweep_radius, args.json)?;
        if let (Some(p), Some(format)) = (&args.plot, format) {
            let rows: Vec<(f64, usize, f64)> = rows
                .iter()
                .filter_map(|r| r.steps.map(|s| (r.radius, s, r.p_success)))
                .collect();
            let bytes = render(&table_one_figure(&scene.name, &rows), format)
                .map_err(|e| tidemark::error::Error::io(p, e))?;
            write_atomic(p, &bytes)?;
        }
        return Ok(ExitCode::SUCCESS);
    }
    let radius = args.radius.unwrap_or(scene.cluster_radius);
    let p = plan(&scene, radius).map_err(as_flag)?;
    let (c, recounts) = check_with_detector(&scene, &p);
    if let Some(out) = &args.out {
        write_atomic(out, p.to_json().as_bytes())?;
    }
    if args.json {
        let summary = c.summary(&scene, Some(radius), false).with(recounts);
        say!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_check(&scene, Some(radius), &c, &recounts);
    }
    Ok(ExitCode::SUCCESS)
}

/// The paper's Table I: P(success) and steps at each radius.
fn print_radius_table(scene: &Scene, radii: &[f64], json: bool) -> Result<Vec<RadiusRow>> {
    let rows = radius_table(scene, radii);
    if json {
        say!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(rows);
    }
    say!("{:>8}  {:>14}  {:>8}  note", "r", "P(success)", "# steps");
    for row in &rows {
        let steps = row
            .steps
            .map(|s| s.to_string())
            .unwrap_or_else(|| "-".into());
        say!(
            "{:>8?}  {:>14.4}  {:>8}  {}",
            row.radius,
            row.p_success,
            steps,
            row.problem.as_deref().unwrap_or("")
        );
    }
    Ok(rows)
}

pub fn run_check(args: &CheckArgs) -> Result<ExitCode> {
    let scene = load_building_scene(&args.scene)?;
    let p = Plan::load(&args.plan, &scene)?;
    let (c, recounts) = check_with_detector(&scene, &p);
    if args.json {
        let summary = c.summary(&scene, None, true).with(recounts);
        say!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_check(&scene, None, &c, &recounts);
    }
    Ok(if c.feasible() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn print_check(scene: &Scene, radius: Option<f64>, c: &Check, recounts: &Recounts) {
    say!(
        "scene            {} ({}): {} slots in {} layers, {} markers",
        scene.name,
        scene.file.display(),
        scene.slots.len(),
        scene.layer_count(),
        scene.markers.len()
    );
    let r = radius
        .map(|r| format!("radius {r} m: "))
        .unwrap_or_default();
    let moved = if c.block_moves > 0 {
        format!(", {} blocks moved", c.block_moves)
    } else {
        String::new()
    };
    say!(
        "plan             {r}{} steps ({} blocks, {} marker moves{moved})",
        c.actions,
        c.blocks,
        c.marker_moves
    );
    if !scene.supply.is_empty() {
        say!(
            "supply           {} block(s) standing in the world at the start",
            scene.supply.len()
        );
    }
    say!(
        "predicted        P(success) {:.4}; two markers in view at {:.1}% of steps",
        c.p_success,
        100.0 * c.two_in_view
    );
    if scene.markers_needed == 1 {
        say!(
            "rule             one marker in view is enough (markers.in_view: 1), not the paper's two"
        );
    }
    if c.marker_moves + c.block_moves > 0 {
        let first = c
            .blind_crossings
            .first()
            .map(|a| format!(" (first blind: action {a})"))
            .unwrap_or_default();
        let (moves, load) = if c.block_moves == 0 {
            ("marker moves", "the plate")
        } else {
            ("moves of markers and blocks", "the load")
        };
        say!(
            "crossings        {} of {} {moves} fly with two markers in view past {load}{first}",
            c.crossings,
            c.marker_moves + c.block_moves
        );
    }
    if let Some(d) = &recounts.grasp {
        say!(
            "grasp            two markers in view with the jaws at the load too at {:.1}% of steps; {} step(s) short",
            100.0 * d.two_in_view,
            d.short
        );
        if let Some(first) = &d.first_short {
            say!("                 first: {first}");
        }
    }
    if let Some(d) = &recounts.detector {
        say!(
            "detector         two markers where the detector finds them (the {} field, lamp alone), jaws at the load included, at {:.1}% of steps; {} step(s) short",
            scene.family.name(),
            100.0 * d.two_in_view,
            d.short
        );
        if let Some(first) = &d.first_short {
            say!("                 first: {first}");
        }
    }
    if let Some(w) = c.worst.map(|i| &c.steps[i]) {
        say!(
            "worst step       action {} ({:?} at ({}, {}, {})): C* {:.4} with {} marker(s) in view",
            w.action,
            w.kind,
            w.cell[0],
            w.cell[1],
            w.cell[2],
            w.certainty,
            w.visible.len()
        );
    }
    if c.feasible() {
        say!("feasible         yes");
    } else {
        say!("feasible         no: {} problem(s)", c.problems.len());
        for p in c.problems.iter().take(10) {
            say!("                 {p}");
        }
        if c.problems.len() > 10 {
            say!("                 … and {} more", c.problems.len() - 10);
        }
    }
}

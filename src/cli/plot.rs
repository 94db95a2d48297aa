//! `tidemark plot`: a report's, a recording's or a sweep's figures as PNG
//! and SVG in a folder.

use super::say;
use anyhow::Result;
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use tidemark::error::Error;
use tidemark::io::write_atomic;
use tidemark::plot::{
    Figure, Format, mission_figures, read_recording, read_report, read_sweep, render, sweep_figure,
};

#[derive(Args)]
pub struct PlotArgs {
    /// A mission's report (`run --report`), its recording (`run --record`,
    /// .mcap) or a sweep's JSON (`sweep --out FILE.json`).
    input: PathBuf,
    /// Folder for the figures (created if missing): each as NAME.png and
    /// NAME.svg.
    #[arg(long)]
    out: PathBuf,
}

/// The figures `input` holds, by file stem.
fn figures(input: &Path) -> Result<Vec<(&'static str, Vec<Figure>)>, Error> {
    let bytes = std::fs::read(input).map_err(|e| Error::io(input, e))?;
    if input.extension().is_some_and(|e| e == "mcap") {
        let m = read_recording(input, &bytes)?;
        return Ok(mission_figures(&m)
            .into_iter()
            .map(|(n, f)| (n, vec![f]))
            .collect());
    }
    let text = String::from_utf8(bytes).map_err(|e| Error::io(input, e))?;
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| Error::Syntax {
        file: input.to_path_buf(),
        line: e.line(),
        reason: e.to_string(),
    })?;
    if value.get("levels").is_some() {
        let sweep = read_sweep(input, &text)?;
        return Ok(vec![(
            "success",
            vec![sweep_figure(&sweep.scene, &sweep.levels)],
        )]);
    }
    if value.get("series").is_some() {
        let m = read_report(input, &text)?;
        return Ok(mission_figures(&m)
            .into_iter()
            .map(|(n, f)| (n, vec![f]))
            .collect());
    }
    Err(Error::field(
        input,
        "series",
        "missing: neither a mission's report (`series`) nor a sweep's (`levels`)",
    ))
}

pub fn run(args: &PlotArgs) -> Result<ExitCode> {
    let figures = figures(&args.input)?;
    // Everything drawn before anything is written: no partial output.
    let mut files = Vec::new();
    for (name, f) in &figures {
        for (format, ext) in [(Format::Png, "png"), (Format::Svg, "svg")] {
            let bytes = render(f, format).map_err(|e| Error::io(&args.input, e))?;
            files.push((args.out.join(format!("{name}.{ext}")), bytes));
        }
    }
    std::fs::create_dir_all(&args.out).map_err(|e| Error::io(&args.out, e))?;
    for (path, bytes) in &files {
        write_atomic(path, bytes)?;
        say!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

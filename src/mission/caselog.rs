//! A shard's cases on disk: one JSON line a finished case, appended and
//! flushed to disk before the next is started, so that a shard killed at
//! any moment loses at most the cases in flight. A half-written last line
//! (the kill came mid-write) is dropped on reading, not fatal.

use super::CaseResult;
use crate::error::Error;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The cases a file holds, and whether its last line was torn.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CaseLines {
    pub results: Vec<CaseResult>,
    /// Bytes of the complete lines (where a torn line starts).
    pub complete: usize,
    pub torn: bool,
}

/// Parses a shard file's text: every complete line a case; a last line
/// without its newline, or that does not parse, is torn.
pub fn parse_case_lines(text: &str, path: &Path) -> Result<CaseLines, Error> {
    let mut out = CaseLines::default();
    let mut offset = 0;
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    for (n, line) in lines.iter().enumerate() {
        // Only the last piece can lack its newline: a torn write.
        if !line.ends_with('\n') {
            out.torn = !line.trim().is_empty();
            break;
        }
        if !line.trim().is_empty() {
            match serde_json::from_str::<CaseResult>(line.trim_end()) {
                Ok(r) => out.results.push(r),
                Err(_) if n + 1 == lines.len() => {
                    out.torn = true;
                    break;
                }
                Err(e) => {
                    return Err(Error::Syntax {
                        file: path.to_path_buf(),
                        line: n + 1,
                        reason: format!("not a case of a sweep: {e}"),
                    });
                }
            }
        }
        offset += line.len();
    }
    out.complete = offset;
    Ok(out)
}

/// Reads a shard file.
pub fn read_case_file(path: &Path) -> Result<CaseLines, Error> {
    let text = crate::io::read_text(path)?;
    parse_case_lines(&text, path)
}

/// A shard's output, open for appending.
pub struct CaseLog {
    path: PathBuf,
    file: Mutex<std::fs::File>,
}

impl CaseLog {
    /// Opens `path` for a shard's cases. With `resume`, the cases already
    /// there come back (a torn last line cut off the file); without, the
    /// file must not hold any yet.
    pub fn open(path: &Path, resume: bool) -> Result<(CaseLog, Vec<CaseResult>), Error> {
        let mut done = Vec::new();
        if path.exists() {
            let lines = read_case_file(path)?;
            if !resume && !lines.results.is_empty() {
                return Err(Error::io(
                    path,
                    "already holds cases: resume them, or give another file",
                ));
            }
            let file = std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .map_err(|e| Error::io(path, e))?;
            file.set_len(lines.complete as u64)
                .map_err(|e| Error::io(path, e))?;
            done = lines.results;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        let log = CaseLog {
            path: path.to_path_buf(),
            file: Mutex::new(file),
        };
        Ok((log, done))
    }

    /// Appends a case and flushes it to disk before returning.
    pub fn append(&self, result: &CaseResult) -> Result<(), Error> {
        let mut file = self.file.lock().unwrap_or_else(|p| p.into_inner());
        file.write_all(result.to_json_line().as_bytes())
            .and_then(|()| file.sync_data())
            .map_err(|e| Error::io(&self.path, e))
    }
}

/// The cases of several shard files, each case once (the first found), in
/// the sweep's order, and the torn lines skipped.
pub fn gather(paths: &[PathBuf]) -> Result<(Vec<CaseResult>, usize), Error> {
    let mut by_case = std::collections::BTreeMap::new();
    let mut torn = 0;
    for path in paths {
        let lines = read_case_file(path)?;
        torn += usize::from(lines.torn);
        for r in lines.results {
            by_case.entry(r.case).or_insert(r);
        }
    }
    Ok((by_case.into_values().collect(), torn))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::localization::SourceKind;
    use crate::mission::ControlNoise;

    fn case(n: usize) -> CaseResult {
        CaseResult {
            case: n,
            cases: 4,
            seeds: 2,
            scene: "s".into(),
            localization: SourceKind::Projected,
            level: n / 2,
            noise: ControlNoise::realistic(),
            seed: 1 + (n % 2) as u64,
            success: n != 2,
            failure: (n == 2).then(|| "action 0 (x): why".to_string()),
            blocks_seated: 3,
            two_in_view: 0.5 + n as f64 / 7.0,
            localization_error: 0.001 * n as f64,
            simulated_time: 12.5,
            retries: n % 3,
            max_placement_error: 0.001,
        }
    }

    #[test]
    fn lines_round_trip_and_a_torn_last_line_is_dropped() {
        let whole: String = (0..3).map(|n| case(n).to_json_line()).collect();
        let p = Path::new("shard.jsonl");
        let l = parse_case_lines(&whole, p).unwrap();
        assert_eq!(l.results, (0..3).map(case).collect::<Vec<_>>());
        assert!(!l.torn && l.complete == whole.len());
        let line = case(3).to_json_line();
        for cut in [1, line.len() / 2, line.len() - 1] {
            let text = whole.clone() + &line[..cut];
            let l = parse_case_lines(&text, p).unwrap();
            assert_eq!(l.results.len(), 3);
            assert!(l.torn && l.complete == whole.len(), "cut {cut}");
        }
        // A broken line in the middle is an error naming it.
        let bad = case(0).to_json_line() + "{nope}\n" + &case(1).to_json_line();
        let e = parse_case_lines(&bad, p).unwrap_err().to_string();
        assert!(e.contains("shard.jsonl") && e.contains("line 2"), "{e}");
    }
}

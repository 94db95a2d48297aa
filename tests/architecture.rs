//! The map stays true: the library's top-level modules depend on each other
//! one way only, in the layers ARCHITECTURE.md draws, and the library reads
//! no environment variable and prints nothing.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The layers of ARCHITECTURE.md, lowest first: a module may use only
/// modules of lower layers.
const LAYERS: &[&[&str]] = &[
    &["rng", "error"],
    &["io"],
    &["camera"],
    &["fiducial"],
    &["uncertainty"],
    &["scene"],
    &["physics"],
    &["planning", "render"],
    &["localization"],
    &["control"],
    &["mission"],
    &["plot"],
];

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Each library module's files.
fn modules() -> BTreeMap<String, Vec<PathBuf>> {
    let mut map = BTreeMap::new();
    for layer in LAYERS {
        for m in *layer {
            let dir = src().join(m);
            let mut files = Vec::new();
            if dir.is_dir() {
                rust_files(&dir, &mut files);
            } else {
                files.push(src().join(format!("{m}.rs")));
            }
            map.insert(m.to_string(), files);
        }
    }
    map
}

/// The modules named as `crate::NAME` in `text`.
fn uses(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + 7..];
        let name: String = rest
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        out.push(name);
    }
    out
}

fn layer_of(m: &str) -> usize {
    LAYERS
        .iter()
        .position(|l| l.contains(&m))
        .unwrap_or_else(|| panic!("module {m} is on no layer of ARCHITECTURE.md"))
}

#[test]
fn every_module_is_on_a_layer() {
    let text = std::fs::read_to_string(src().join("lib.rs")).unwrap();
    for line in text.lines() {
        if let Some(m) = line.strip_prefix("pub mod ") {
            layer_of(m.trim_end_matches(';'));
        }
    }
}

#[test]
fn modules_use_only_lower_layers() {
    let mut wrong = Vec::new();
    for (m, files) in modules() {
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            assert!(
                !text.contains("crate::{"),
                "{}: name each module",
                f.display()
            );
            for used in uses(&text) {
                if used != m && layer_of(&used) >= layer_of(&m) {
                    wrong.push(format!("{} uses crate::{used}", f.display()));
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "arrows up or across:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn the_library_prints_nothing_and_reads_no_environment() {
    let mut files = Vec::new();
    for (_, f) in modules() {
        files.extend(f);
    }
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        // Unit tests may print what they measured.
        let code = text.split("#[cfg(test)]").next().unwrap();
        for banned in [
            "println!",
            "eprintln!",
            "print!(",
            "std::env::var",
            "env::var(",
        ] {
            assert!(!code.contains(banned), "{}: {banned}", f.display());
        }
    }
}

#[test]
fn the_scanner_sees_an_arrow() {
    assert_eq!(
        uses("use crate::scene::Scene;\nlet x = crate::physics::GRAVITY;"),
        ["scene", "physics"]
    );
    assert!(layer_of("scene") < layer_of("physics"));
}

//! The shape keeps itself: every `crate::` path in `src/` must run down the layers of
//! ARCHITECTURE.md. A top-level module may name only modules of a lower layer (and
//! itself), so there is no import cycle between top-level modules.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers, lowest first. A module may use the modules of every lower layer, never a
/// module of its own layer or above.
const LAYERS: &[&[&str]] = &[
    // Leaves.
    &["seeding", "config_error", "progress", "env"],
    &["artifact"],
    &["stamp", "shard"],
    // Libraries.
    &["gp", "nn", "plot"],
    &["rl"],
    // The robot, then the task on it.
    &["sim"],
    &["task"],
    &["dataset", "recording"],
    &["hgp"],
    &["control"],
    // Pipeline stages, each owning its config section.
    &["collect", "pretrain", "train", "robustness"],
    &["config"],
    &["pipeline"],
    &["commands"],
    &["cli"],
];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|layer| layer.contains(&module))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The code of a file without its comments (doc links name modules without importing).
fn code_of(text: &str) -> String {
    text.lines()
        .map(|line| match line.find("//") {
            // A `//` inside a string literal (a URL) is rare enough here to take as a
            // comment: it can only hide an arrow, never invent one.
            Some(i) => &line[..i],
            None => line,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Top-level modules named by `crate::` paths in `code`, grouped imports included.
fn crate_paths(code: &str) -> BTreeSet<String> {
    let mut names = BTreeSet::new();
    let bytes = code.as_bytes();
    let mut from = 0;
    while let Some(i) = code[from..].find("crate::") {
        let start = from + i + "crate::".len();
        from = start;
        if start >= bytes.len() {
            break;
        }
        if bytes[start] == b'{' {
            // `crate::{a::x, b, c::{..}}`: the first segment of each top-level item.
            let mut depth = 0usize;
            let mut item_start = true;
            let mut word = String::new();
            for &b in &bytes[start..] {
                let ident = b.is_ascii_alphanumeric() || b == b'_';
                match b {
                    b'{' | b'}' | b',' if depth == 1 && !word.is_empty() => {
                        names.insert(std::mem::take(&mut word));
                    }
                    _ => {}
                }
                match b {
                    b'{' => {
                        depth += 1;
                        if depth == 1 {
                            item_start = true;
                        }
                    }
                    b'}' => {
                        depth -= 1;
                        if depth == 0 {
                            break;
                        }
                    }
                    b',' if depth == 1 => item_start = true,
                    _ if depth == 1 && item_start && ident => word.push(b as char),
                    _ if depth == 1 && b.is_ascii_whitespace() && word.is_empty() => {}
                    _ if depth == 1 && !word.is_empty() => {
                        // The first segment ends at `::`, a space or `as`.
                        names.insert(std::mem::take(&mut word));
                        item_start = false;
                    }
                    _ => {}
                }
            }
            if !word.is_empty() {
                names.insert(word);
            }
        } else {
            let word: String = code[start..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            names.insert(word);
        }
    }
    names
}

#[test]
fn imports_run_down_the_layers() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut wrong = Vec::new();
    let mut unplaced = BTreeSet::new();
    let mut arrows: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for file in &files {
        let rel = file.strip_prefix(&src).unwrap();
        let first = rel.iter().next().unwrap().to_str().unwrap();
        let module = first.trim_end_matches(".rs");
        if module == "lib" || module == "main" {
            continue;
        }
        let Some(own) = layer_of(module) else {
            unplaced.insert(module.to_string());
            continue;
        };
        let text = std::fs::read_to_string(file).unwrap();
        for target in crate_paths(&code_of(&text)) {
            if target == module {
                continue;
            }
            let Some(theirs) = layer_of(&target) else {
                unplaced.insert(target.clone());
                continue;
            };
            arrows
                .entry(module.to_string())
                .or_default()
                .insert(target.clone());
            if theirs >= own {
                wrong.push(format!("{} uses crate::{target}", rel.display()));
            }
        }
    }
    assert!(
        unplaced.is_empty(),
        "modules in no layer of tests/architecture.rs (place them): {unplaced:?}"
    );
    assert!(
        wrong.is_empty(),
        "imports against the layers (ARCHITECTURE.md):\n{}",
        wrong.join("\n")
    );
    // The modules a layered crate must have: the check above is not vacuous.
    for (from, to) in [
        ("commands", "pipeline"),
        ("train", "control"),
        ("task", "sim"),
    ] {
        assert!(arrows[from].contains(to), "{from} no longer uses {to}?");
    }
}

#[test]
fn the_path_scanner_sees_grouped_and_nested_imports() {
    let code = "use crate::{a::x, b, c::{d, e::f},\n    h as k};\nlet v = crate::g::h();";
    let found: Vec<String> = crate_paths(code).into_iter().collect();
    assert_eq!(found, ["a", "b", "c", "g", "h"]);
    assert_eq!(code_of("use crate::x; // crate::y"), "use crate::x; ");
}

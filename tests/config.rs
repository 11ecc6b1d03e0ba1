//! Config files that extend another (`base = "default.toml"`): the resolved config is what
//! runs, what the run directory records and what the step hashes see.

use std::path::Path;

use naohrl::config::Config;
use naohrl::pipeline::plan;

use crate::util::TestDir;

fn default_toml() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/default.toml")).unwrap()
}

/// `text` with the first line that starts with `key =` replaced by `key = value`.
fn set_line(text: &str, key: &str, value: &str) -> String {
    let mut done = false;
    let lines: Vec<String> = text
        .lines()
        .map(|l| {
            let is_key = l.split('=').next().is_some_and(|k| k.trim() == key);
            if is_key && !done {
                done = true;
                format!("{key} = {value}")
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(done, "no line for {key}");
    lines.join("\n")
}

fn load(path: &Path) -> Config {
    Config::load(Some(path), &[]).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_config_written_with_a_base_and_written_out_in_full_hash_the_same() {
    let t = TestDir::new();
    std::fs::write(t.join("default.toml"), default_toml()).unwrap();
    // In full: default.toml edited in place (`trials` and `n_step` are unique keys).
    let full = set_line(&default_toml(), "name", "\"variant\"");
    let full = set_line(&full, "trials", "5");
    let full = set_line(&full, "n_step", "3");
    let full_path = t.write("full.toml", &full);
    let based = "base = \"default.toml\"\nname = \"variant\"\n\n[train]\ntrials = 5\n\n\
                 [ddpg]\nn_step = 3\n";
    let based_path = t.write("based.toml", based);
    let (full, based) = (load(&full_path), load(&based_path));
    assert_eq!((based.train.trials, based.ddpg.n_step), (5, 3));
    assert_eq!(full.to_toml(), based.to_toml());
    let hashes = |c: &Config| -> Vec<(String, String)> {
        plan(c)
            .into_iter()
            .map(|s| (s.name(), s.config_hash))
            .collect()
    };
    assert_eq!(hashes(&full), hashes(&based));
    // And the hashes see what the base sets: a change there is a change of the config.
    std::fs::write(
        t.join("default.toml"),
        set_line(&default_toml(), "seed", "2"),
    )
    .unwrap();
    assert_ne!(hashes(&load(&based_path)), hashes(&based));
}

#[test]
fn the_run_directory_records_the_resolved_config_and_a_bad_base_exits_2() {
    let t = TestDir::new();
    let quick = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/quick.toml");
    let text = format!(
        "base = {quick:?}\nname = \"quicker\"\n\n[collect]\nepisodes = 2\nsteps_per_episode = 20\n"
    );
    let path = t.write("quicker.toml", &text);
    let out = t.naohrl(&[
        "--config",
        path.to_str().unwrap(),
        "--run-dir",
        "r",
        "run",
        "--until",
        "collect",
    ]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    let recorded = std::fs::read_to_string(t.join("r/config.toml")).unwrap();
    assert!(
        !recorded.lines().any(|l| l.starts_with("base =")),
        "{recorded}"
    );
    let recorded = Config::from_toml_str(&recorded, "r/config.toml").unwrap();
    assert_eq!(recorded.to_toml(), load(&path).to_toml());
    assert_eq!(
        (recorded.name.as_str(), recorded.collect.episodes),
        ("quicker", 2)
    );
    assert_eq!(recorded.hgp.max_exact_points, 300, "quick.toml's value");

    t.write("loop.toml", "base = \"loop.toml\"\nname = \"loop\"\n");
    t.write("lost.toml", "base = \"nowhere.toml\"\nname = \"lost\"\n");
    t.write("bad.toml", "base = 3\nname = \"bad\"\n");
    for (file, needle) in [
        ("loop.toml", "cycle"),
        ("lost.toml", "nowhere.toml"),
        ("bad.toml", "base = 3"),
    ] {
        let out = t.naohrl(&["--config", file, "--run-dir", "r", "collect"]);
        assert_eq!(out.status, 2, "{file}: {}", out.stderr);
        assert_eq!(out.stderr.lines().count(), 1, "{}", out.stderr);
        assert!(out.stderr.contains(needle), "{}", out.stderr);
    }
}

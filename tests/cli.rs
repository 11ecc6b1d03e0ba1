//! Command-line conventions shared by every command (docs/design.md section 9).

use crate::util::TestDir;

#[test]
fn bad_config_inputs_exit_2_with_a_message_naming_the_problem() {
    let t = TestDir::new();
    let unknown = t.write("unknown.toml", "name = \"x\"\nseed = 1\nbogus = 3\n");
    let wrong_type = t.write("type.toml", "name = \"x\"\nseed = \"one\"\n");
    let malformed = t.write("bad.toml", "name = \"x\nseed = 1\n");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["--config".into(), unknown.display().to_string()],
            "bogus",
        ),
        (
            vec!["--config".into(), wrong_type.display().to_string()],
            "seed",
        ),
        (
            vec!["--config".into(), malformed.display().to_string()],
            "bad.toml",
        ),
        (
            vec!["--config".into(), "missing.toml".into()],
            "missing.toml",
        ),
        (vec!["--set".into(), "nonsense=1".into()], "nonsense"),
        (
            vec!["--set".into(), "stages.uphill=tilt:3".into()],
            "tilt:3",
        ),
        (vec!["--threads".into(), "0".into()], "--threads"),
    ];
    for (args, needle) in cases {
        let mut all: Vec<&str> = args.iter().map(String::as_str).collect();
        all.extend(["rollout", "--episodes", "1"]);
        let out = t.naohrl(&all);
        assert_eq!(out.status, 2, "{all:?}: {}", out.stderr);
        assert!(out.stderr.contains(needle), "{all:?}: {}", out.stderr);
        assert!(!out.stderr.contains("panicked"), "{all:?}: {}", out.stderr);
    }
}

#[test]
fn bench_gp_exports_its_task_for_another_gp_library() {
    let t = TestDir::new();
    let dir = t.path().join("gp-task");
    let out = t.naohrl(&["bench", "gp", "--export-dir", dir.to_str().unwrap()]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    for (name, rows) in [("train_2000.csv", 2000), ("test.csv", 10_000)] {
        let text = std::fs::read_to_string(dir.join(name)).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), rows, "{name}");
        for line in [lines[0], lines[rows - 1]] {
            let values: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
            assert_eq!(values.len(), 23, "{name}: 22 inputs and the target");
            assert!(values.iter().all(|v| v.is_finite()));
        }
    }
    // The same seed gives the same task, bit for bit.
    let again = t.path().join("again");
    let out = t.naohrl(&["bench", "gp", "--export-dir", again.to_str().unwrap()]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert_eq!(
        std::fs::read(dir.join("test.csv")).unwrap(),
        std::fs::read(again.join("test.csv")).unwrap()
    );
}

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

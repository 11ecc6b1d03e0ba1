//! Runs the `naohrl` binary in a temporary directory and captures its output.

use std::path::{Path, PathBuf};
use std::process::Command;

#[allow(dead_code)]
pub struct Output {
    pub status: i32,
    pub stdout: String,
    pub stderr: String,
}

/// A fresh temporary working directory for one test.
pub struct TestDir {
    pub dir: tempfile::TempDir,
}

impl TestDir {
    pub fn new() -> Self {
        TestDir {
            dir: tempfile::tempdir().expect("temp dir"),
        }
    }

    pub fn path(&self) -> &Path {
        self.dir.path()
    }

    pub fn join(&self, p: &str) -> PathBuf {
        self.dir.path().join(p)
    }

    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let path = self.join(name);
        std::fs::write(&path, text).expect("write test file");
        path
    }

    /// Runs `naohrl args...` with this directory as the working directory.
    pub fn naohrl(&self, args: &[&str]) -> Output {
        let out = Command::new(env!("CARGO_BIN_EXE_naohrl"))
            .args(args)
            .current_dir(self.path())
            .output()
            .expect("run naohrl");
        Output {
            status: out.status.code().unwrap_or(-1),
            stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        }
    }
}

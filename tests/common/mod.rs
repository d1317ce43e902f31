//! Helpers shared by the end-to-end tests of the `crawler` binary (each test file that
//! declares `mod common;` uses some of them).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A file's text; a missing file fails the test with its path.
pub fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A finished command with everything needed to explain a failure.
pub struct Run {
    /// The command line.
    pub what: String,
    /// Its exit code (`None`: ended by a signal).
    pub code: Option<i32>,
    /// What it printed.
    pub stdout: String,
    /// What it printed on stderr.
    pub stderr: String,
}

impl Run {
    /// Command, status and both outputs, for assertion messages.
    pub fn explain(&self) -> String {
        format!(
            "command: {}\nstatus: {:?}\n--- stdout\n{}\n--- stderr\n{}",
            self.what, self.code, self.stdout, self.stderr
        )
    }

    /// Exit code `code` and no panic.
    pub fn expect_code(&self, code: i32) -> &Self {
        self.expect(code, &[])
    }

    /// Exit code `code`, no panic, and every `wants` substring in stderr.
    pub fn expect(&self, code: i32, wants: &[&str]) -> &Self {
        assert_eq!(self.code, Some(code), "{}", self.explain());
        assert!(!self.stderr.contains("panicked"), "{}", self.explain());
        for want in wants {
            assert!(
                self.stderr.contains(want),
                "stderr lacks {want:?}\n{}",
                self.explain()
            );
        }
        self
    }
}

/// The `*.toml` files of `tests/data/<dir>`, each with its `# expect:` substrings (at
/// least one per file, and at least `min` files).
pub fn corpus(dir: &str, min: usize) -> Vec<(PathBuf, Vec<String>)> {
    let dir = repo().join("tests/data").join(dir);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(
        files.len() >= min,
        "{}: only {} files",
        dir.display(),
        files.len()
    );
    files
        .into_iter()
        .map(|f| {
            let text = std::fs::read_to_string(&f).unwrap();
            let expects: Vec<String> = text
                .lines()
                .filter_map(|l| l.strip_prefix("# expect:"))
                .map(|e| e.trim().to_string())
                .collect();
            assert!(
                !expects.is_empty(),
                "{} has no '# expect:' line",
                f.display()
            );
            (f, expects)
        })
        .collect()
}

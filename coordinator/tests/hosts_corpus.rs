//! The hosts-file corpus: every file of tests/data/bad_hosts fails
//! [`coordinator::hosts::load`] with a message, located as `path:line:column:`, containing
//! each of its `# expect:` lines (for a topology of 4 segments, or `# segments: N`); every
//! file of tests/data/hosts loads.

use std::path::{Path, PathBuf};

use coordinator::hosts;

fn data(dir: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/data")
        .join(dir);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

/// The `line:column: ` after `path:` at the start of `message`, if any.
fn located(message: &str, path: &str) -> bool {
    let Some(rest) = message.strip_prefix(path).and_then(|r| r.strip_prefix(':')) else {
        return false;
    };
    let mut parts = rest.splitn(3, ':');
    let number =
        |p: Option<&str>| p.is_some_and(|s| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()));
    number(parts.next()) && number(parts.next()) && parts.next().is_some_and(|m| m.starts_with(' '))
}

#[test]
fn bad_hosts_files_give_located_errors() {
    let files = data("bad_hosts");
    assert!(files.len() >= 11, "only {} files", files.len());
    for file in files {
        let text = std::fs::read_to_string(&file).unwrap();
        let field = |key: &str| -> Vec<String> {
            text.lines()
                .filter_map(|l| l.strip_prefix(key))
                .map(|v| v.trim().to_string())
                .collect()
        };
        let expects = field("# expect:");
        assert!(
            !expects.is_empty(),
            "{}: no '# expect:' line",
            file.display()
        );
        let segments = field("# segments:")
            .first()
            .map_or(4, |n| n.parse().expect("# segments: N"));
        let err = match hosts::load(&file, segments) {
            Ok(f) => panic!("{}: accepted: {f:?}", file.display()),
            Err(e) => e,
        };
        let path = file.display().to_string();
        let messages = err.messages();
        for want in &expects {
            assert!(
                messages
                    .iter()
                    .any(|m| m.contains(want.as_str()) && located(m, &path)),
                "{path}: no located message containing {want:?} in:\n{err}"
            );
        }
        assert!(err.to_string().contains(&expects[0]));
    }
}

#[test]
fn good_hosts_files_load() {
    let files = data("hosts");
    assert!(!files.is_empty());
    for file in files {
        if let Err(e) = hosts::load(&file, 4) {
            panic!("{e}");
        }
    }
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/hosts");
    let f = hosts::load(&dir.join("two_hosts.toml"), 4).unwrap();
    assert_eq!(f.hosts.len(), 1);
    assert_eq!(
        (f.hosts[0].name.as_str(), f.hosts[0].connect.as_str()),
        ("b", "tcp/127.0.0.1:7447")
    );
    let placed: Vec<Option<usize>> = (1..=4).map(|s| f.host_of(s)).collect();
    assert_eq!(placed, [None, None, Some(0), Some(0)]);
}

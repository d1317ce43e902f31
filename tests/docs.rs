//! The repository stands on its own: a clone has its documentation in `docs/`, so
//!
//! - no text file of the repository may point at the background documents that lived
//!   outside it (a sibling `shared` directory and the files named in [`forbidden`]);
//! - every relative link of every Markdown file, and every mention of a `docs/<name>.md`
//!   file in any text file, must name a file that exists;
//! - every "docs/model.md section N" and "docs/transport.md pitfall N" must name a
//!   section or pitfall those files have.
//!
//! Every offending file:line is printed, so a failure can be fixed from its output alone.
//! The walk starts at the repository root and skips `target/`, `out/` and `.git`.

use std::fs;
use std::path::{Path, PathBuf};

/// Directory (or file) names the walk never enters.
const SKIPPED: [&str; 3] = ["target", "out", ".git"];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The names that must not appear. Built from pieces so that this file does not match
/// itself.
fn forbidden() -> Vec<String> {
    let md = ".md";
    vec![
        format!("../{}", "shared"),
        format!("{}{md}", "MODEL"),
        format!("{}{md}", "INTERFACE"),
        ["IPC", "NOTES"].join("-"),
        ["COSIM", "NOTES"].join("-"),
        format!("{}{md}", "STYLE"),
        // The style notes were also cited by a section title in quotes after their name.
        format!("{} \"", "STYLE"),
    ]
}

/// Every text file below the root (valid UTF-8 without NUL bytes), with its text, sorted
/// by path.
fn text_files() -> Vec<(PathBuf, String)> {
    fn walk(dir: &Path, out: &mut Vec<(PathBuf, String)>) {
        let entries = fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        for entry in entries {
            let entry = entry.unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
            let name = entry.file_name();
            if SKIPPED.iter().any(|s| name == *s) {
                continue;
            }
            let path = entry.path();
            let kind = entry.file_type().unwrap();
            if kind.is_dir() {
                walk(&path, out);
            } else if kind.is_file() {
                if let Ok(text) = String::from_utf8(fs::read(&path).unwrap()) {
                    if !text.contains('\0') {
                        out.push((path, text));
                    }
                }
            }
        }
    }
    let mut out = Vec::new();
    walk(&root(), &mut out);
    out.sort_by(|a, b| a.0.cmp(&b.0));
    assert!(
        out.iter().any(|(p, _)| p.ends_with("README.md")),
        "the walk from {} found no README.md",
        root().display()
    );
    out
}

/// `path` relative to the root, for messages.
fn shown(path: &Path) -> String {
    path.strip_prefix(root())
        .unwrap_or(path)
        .display()
        .to_string()
}

/// Fail with every problem, one per line, and the files they are in.
fn report(what: &str, problems: &[String]) {
    if problems.is_empty() {
        return;
    }
    let mut files: Vec<&str> = problems
        .iter()
        .map(|p| p.split(':').next().unwrap_or(p))
        .collect();
    files.dedup();
    panic!(
        "{what}: {} problem(s) in {} file(s) ({}):\n{}",
        problems.len(),
        files.len(),
        files.join(", "),
        problems.join("\n")
    );
}

#[test]
fn no_file_points_outside_the_repository() {
    let names = forbidden();
    let mut problems = Vec::new();
    for (path, text) in text_files() {
        for (n, line) in text.lines().enumerate() {
            for name in &names {
                if line.contains(name.as_str()) {
                    problems.push(format!(
                        "{}:{}: mentions `{name}`: {}",
                        shown(&path),
                        n + 1,
                        line.trim()
                    ));
                }
            }
        }
    }
    report(
        "references to documents outside the repository (use docs/model.md, \
         docs/cosim.md, docs/transport.md, docs/interface.md)",
        &problems,
    );
}

/// The targets of the Markdown links `[text](target)` on one line, outside code spans.
fn link_targets(line: &str) -> Vec<String> {
    // Drop inline code spans, which may hold anything.
    let mut plain = String::new();
    for (k, part) in line.split('`').enumerate() {
        if k % 2 == 0 {
            plain.push_str(part);
        }
    }
    let mut out = Vec::new();
    let mut rest = plain.as_str();
    while let Some(at) = rest.find("](") {
        let after = &rest[at + 2..];
        let Some(end) = after.find(')') else { break };
        // `[text](path "title")`: the target ends at the first blank.
        let target = after[..end].split_whitespace().next().unwrap_or("");
        out.push(target.to_string());
        rest = &after[end..];
    }
    out
}

/// Whether a link target is a file path (not a URL, an anchor or an e-mail address).
fn is_path(target: &str) -> bool {
    !(target.is_empty()
        || target.starts_with('#')
        || target.contains("://")
        || target.starts_with("mailto:"))
}

/// The `docs/<name>.md` mentions on one line (not part of a longer path).
fn docs_mentions(line: &str) -> Vec<String> {
    let name_char = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
    let mut out = Vec::new();
    for (at, _) in line.match_indices("docs/") {
        let before = line[..at].chars().next_back();
        if before.is_some_and(|c| name_char(c) || c == '/' || c == '.') {
            continue;
        }
        let after = &line[at + 5..];
        let len = after.find(|c: char| !name_char(c)).unwrap_or(after.len());
        if len > 0 && after[len..].starts_with(".md") {
            out.push(format!("docs/{}.md", &after[..len]));
        }
    }
    out
}

#[test]
fn every_relative_link_resolves() {
    let root = root();
    let mut problems = Vec::new();
    for (path, text) in text_files() {
        let markdown = path.extension().is_some_and(|e| e == "md");
        let dir = path.parent().unwrap().to_path_buf();
        let mut fenced = false;
        for (n, line) in text.lines().enumerate() {
            let at = format!("{}:{}", shown(&path), n + 1);
            if markdown {
                if line.trim_start().starts_with("```") {
                    fenced = !fenced;
                    continue;
                }
                if !fenced {
                    for target in link_targets(line).into_iter().filter(|t| is_path(t)) {
                        let file = target.split('#').next().unwrap_or("");
                        if !dir.join(file).exists() {
                            problems.push(format!("{at}: link to `{target}`: no such file"));
                        }
                    }
                }
            }
            for mention in docs_mentions(line) {
                if !root.join(&mention).is_file() {
                    problems.push(format!("{at}: mentions `{mention}`: no such file"));
                }
            }
        }
    }
    report("links and mentions that do not resolve", &problems);
}

/// The numbers `N` of the lines of `text` that start with `prefix` followed by `N`
/// (e.g. `## 2.` headings, `3. ` list items).
fn numbered(text: &str, prefix: &str) -> Vec<u32> {
    text.lines()
        .filter_map(|l| l.strip_prefix(prefix))
        .filter_map(|l| {
            let digits: String = l.chars().take_while(char::is_ascii_digit).collect();
            let rest = &l[digits.len()..];
            (rest.starts_with(". ") || rest == ".")
                .then(|| digits.parse().ok())
                .flatten()
        })
        .collect()
}

/// The numbers right after a phrase: "1", "1 and 2", "1, 2 and 3" (at most one unless
/// `several`).
fn numbers_after(text: &str, several: bool) -> Vec<u32> {
    let mut out = Vec::new();
    for token in text.split_whitespace() {
        let word = token.trim_end_matches([',', '.', ';', ':', ')', '`', '"']);
        if let Ok(k) = word.parse::<u32>() {
            out.push(k);
            if !several || word.len() != token.len() && !token.ends_with(',') {
                break;
            }
        } else if word != "and" || out.is_empty() {
            break;
        }
    }
    out
}

#[test]
fn section_and_pitfall_numbers_exist() {
    let root = root();
    let read =
        |name: &str| fs::read_to_string(root.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    let sections = numbered(&read("docs/model.md"), "## ");
    let pitfalls = numbered(&read("docs/transport.md"), "");
    assert!(!sections.is_empty() && !pitfalls.is_empty());
    let checks: [(&str, &[u32]); 2] = [
        ("docs/model.md section", &sections),
        ("docs/transport.md pitfall", &pitfalls),
    ];
    let mut problems = Vec::new();
    for (path, text) in text_files() {
        for (n, line) in text.lines().enumerate() {
            for (phrase, known) in checks {
                for (at, _) in line.match_indices(phrase) {
                    let after = &line[at + phrase.len()..];
                    // "sections 1 and 2" or "section 3".
                    let (rest, several) = match after.strip_prefix('s') {
                        Some(rest) => (rest, true),
                        None => (after, false),
                    };
                    for k in numbers_after(rest, several) {
                        if !known.contains(&k) {
                            problems.push(format!(
                                "{}:{}: `{phrase} {k}` does not exist (there are {known:?})",
                                shown(&path),
                                n + 1
                            ));
                        }
                    }
                }
            }
        }
    }
    report("section or pitfall numbers that do not exist", &problems);
}

#[test]
fn number_lists_are_read_as_written() {
    assert_eq!(numbers_after(" 1 and 2), and more", true), [1, 2]);
    assert_eq!(numbers_after(" 1, 2 and 3.", true), [1, 2, 3]);
    assert_eq!(numbers_after(" 3: at every point 4", false), [3]);
    assert_eq!(numbers_after(" 5); `cleanup` 6", false), [5]);
    assert!(numbers_after(" N etc.", false).is_empty());
    assert_eq!(
        numbered("## 1. One\n## 2. Two\ntext 3. no\n", "## "),
        [1, 2]
    );
    assert_eq!(
        docs_mentions("see docs/model.md, not a/docs/x.md"),
        ["docs/model.md"]
    );
    assert_eq!(
        link_targets("[a](b.md \"t\") and `[c](d)` and [e](#f)"),
        ["b.md", "#f"]
    );
}

//! The layers of the code, read from the source: the numerical core and the transport seam
//! never touch the shared-memory transport, only the transport module of `segment` names
//! iceoryx2, and no module of the coordinator imports back up the layers (the modules'
//! `crate::` references form no cycle, and neither do those of the benchmarks).

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use common::{read, repo};

/// Every `.rs` file under `dir`, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Every file (any kind) under `dir`, sorted.
fn all_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

fn hits(files: &[PathBuf], needle: &str) -> Vec<String> {
    let mut found = Vec::new();
    for f in files {
        let Ok(text) = std::fs::read_to_string(f) else {
            continue;
        };
        for (i, line) in text.lines().enumerate() {
            if line.to_lowercase().contains(needle) {
                found.push(format!("{}:{}: {}", f.display(), i + 1, line.trim()));
            }
        }
    }
    found
}

#[test]
fn only_the_transport_module_of_segment_names_the_shared_memory_library() {
    let name = ["ice", "oryx2"].concat();
    let coordinator = all_files(&repo().join("coordinator"));
    assert!(coordinator.len() > 20, "{} files", coordinator.len());
    let found = hits(&coordinator, &name);
    assert!(
        found.is_empty(),
        "coordinator/ names it:\n{}",
        found.join("\n")
    );

    let src = repo().join("segment/src");
    let core: Vec<PathBuf> = rust_files(&src)
        .into_iter()
        .filter(|p| !p.starts_with(src.join("ipc")))
        .collect();
    assert!(core.iter().any(|p| p.ends_with("local.rs")));
    assert!(core.iter().any(|p| p.ends_with("exchange/matcher.rs")));
    let found: Vec<String> = hits(&core, &format!("{name}::"))
        .into_iter()
        .chain(hits(&core, &format!("use {name}")))
        .collect();
    assert!(
        found.is_empty(),
        "the core or the seam imports it:\n{}",
        found.join("\n")
    );
}

/// The module a file defines, relative to `src` (`run/mod.rs` -> `run`, `run/coupled.rs` ->
/// `run::coupled`, `lib.rs` -> ``).
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts.join("::")
}

/// The `crate::a::b...` and `super::x` paths a file uses outside comments and its tests.
fn references(text: &str, module: &str) -> Vec<Vec<String>> {
    let mut refs = Vec::new();
    for line in text.lines() {
        let code = line.split("//").next().unwrap_or("");
        if line.trim_start().starts_with("#[cfg(test)]") {
            break;
        }
        for (prefix, base) in [("crate::", Vec::new()), ("super::", parent(module))] {
            let mut rest = code;
            while let Some(i) = rest.find(prefix) {
                let after = &rest[i + prefix.len()..];
                let path: Vec<String> = after
                    .split("::")
                    .map(|s| {
                        s.chars()
                            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                            .collect::<String>()
                    })
                    .take_while(|s| !s.is_empty())
                    .collect();
                if !path.is_empty() {
                    let mut full = base.clone();
                    full.extend(path);
                    refs.push(full);
                }
                rest = &after[1..];
            }
        }
        // `use super::{a, b}` lists, in one line.
        if let Some(i) = code.find("use super::{") {
            let list = &code[i + "use super::{".len()..];
            for name in list.split([',', '}']) {
                let name: String = name
                    .trim()
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() {
                    let mut full = parent(module);
                    full.push(name);
                    refs.push(full);
                }
            }
        }
    }
    refs
}

fn parent(module: &str) -> Vec<String> {
    let mut p: Vec<String> = module.split("::").map(str::to_string).collect();
    p.pop();
    p
}

/// The graph of `depth`-level modules under `within` (a module path), from the files of
/// `src`: an edge a -> b when a file of a refers to b.
fn graph(src: &Path, within: &[&str], depth: usize) -> BTreeMap<String, BTreeSet<String>> {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let node = |path: &[String]| -> Option<String> {
        (path.len() > within.len() + depth - 1 && path.iter().zip(within).all(|(a, b)| a == b))
            .then(|| path[..within.len() + depth].join("::"))
    };
    for file in rust_files(src) {
        let module = module_of(src, &file);
        let me: Vec<String> = module.split("::").map(str::to_string).collect();
        let Some(from) = node(&me) else { continue };
        g.entry(from.clone()).or_default();
        for r in references(&read(&file), &module) {
            if let Some(to) = node(&r) {
                if to != from {
                    g.entry(from.clone()).or_default().insert(to);
                }
            }
        }
    }
    g
}

/// A cycle of `g`, if it has one.
fn cycle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        g: &BTreeMap<String, BTreeSet<String>>,
        n: &str,
        stack: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = stack.iter().position(|s| s == n) {
            let mut c = stack[i..].to_vec();
            c.push(n.to_string());
            return Some(c);
        }
        if done.contains(n) {
            return None;
        }
        stack.push(n.to_string());
        for m in g.get(n).into_iter().flatten() {
            if let Some(c) = visit(g, m, stack, done) {
                return Some(c);
            }
        }
        stack.pop();
        done.insert(n.to_string());
        None
    }
    let mut done = BTreeSet::new();
    g.keys()
        .find_map(|n| visit(g, n, &mut Vec::new(), &mut done))
}

#[test]
fn no_module_of_the_coordinator_imports_back_up_the_layers() {
    let src = repo().join("coordinator/src");
    let top = graph(&src, &[], 1);
    assert!(top.len() >= 10, "{top:?}");
    assert!(
        top["command"].contains("run"),
        "the reader sees the references: {top:?}"
    );
    if let Some(c) = cycle(&top) {
        panic!("modules import each other: {}\n{top:#?}", c.join(" -> "));
    }
    for within in ["run", "bench", "plot", "command"] {
        let g = graph(&src, &[within], 1);
        if let Some(c) = cycle(&g) {
            panic!(
                "{within}: modules import each other: {}\n{g:#?}",
                c.join(" -> ")
            );
        }
    }
}

#[test]
fn the_cycle_finder_finds_cycles() {
    let g: BTreeMap<String, BTreeSet<String>> = [
        ("a", vec!["b"]),
        ("b", vec!["c"]),
        ("c", vec!["a"]),
        ("d", vec![]),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.into_iter().map(str::to_string).collect()))
    .collect();
    assert_eq!(cycle(&g).unwrap().len(), 4);
    let mut acyclic = g.clone();
    acyclic.get_mut("c").unwrap().clear();
    assert_eq!(cycle(&acyclic), None);
    assert_eq!(
        references(
            "use super::{lockstep, Reached};\nlet x = crate::format::shown(t);",
            "run::distributed"
        ),
        vec![
            vec!["run".to_string(), "lockstep".into()],
            vec!["run".to_string(), "Reached".into()],
            vec!["format".to_string(), "shown".into()],
        ]
    );
}

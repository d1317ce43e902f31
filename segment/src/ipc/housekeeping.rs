//! Shared-memory housekeeping: the run's iceoryx2 config and nodes, the files a run leaves
//! on disk, and their removal (what crashed runs left is in [`super::stale`]).

use std::path::{Path, PathBuf};
use std::sync::Once;
use std::time::{Duration, Instant};

use iceoryx2::prelude::{
    set_log_level, set_log_level_from_env_or, Config, FileName, LogLevel, Node, NodeBuilder,
    NodeName, SemanticString as _, SignalHandlingMode,
};
use iceoryx2::service::Service;

use super::error::LinkCreateError;
use super::names::{self, RunId};

/// Sets the iceoryx2 log level from `IOX2_LOG_LEVEL`, defaulting to `Warn`; only the first
/// call has an effect. [`node`] calls it, so it runs before the first config use.
///
/// The "No config file was loaded" message of iceoryx2 0.10 is itself a warning, so `Warn`
/// alone does not hide it. This module gives every node its own [`config`], but iceoryx2
/// still falls back to `Config::global_config()` when its dead-node cleanup (run on node
/// creation, node drop and service open) meets a node that is just exiting (its details are
/// already gone). So the global config is resolved here once, with logging muted.
pub fn init_logging() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        set_log_level(LogLevel::Fatal);
        let _ = Config::global_config();
        set_log_level_from_env_or(LogLevel::Warn);
    });
}

/// The iceoryx2 config of a run: the built-in defaults (no config file is read, so every
/// process of the run agrees without depending on the machine) with the file prefix
/// [`names::file_prefix`], which isolates the run's files and makes `Node::list` see only
/// the run's own nodes.
pub fn config(run: &RunId) -> Config {
    config_on(run, None)
}

/// The iceoryx2 config of `run`'s domain on `host` ([`names::file_prefix_on`]; `None`: the
/// coordinator's host, i.e. [`config`]).
pub fn config_on(run: &RunId, host: Option<&str>) -> Config {
    let mut config = Config::default();
    // "crawler" + at most 33 bytes of [A-Za-z0-9_-] + "." + at most 32 bytes of
    // [A-Za-z0-9_-] + ".": a valid file name (host names are checked by the caller).
    config.global.prefix = FileName::new(names::file_prefix_on(run, host).as_bytes())
        .expect("a validated run id and host name always give a valid file prefix");
    // How long a process waits for a shared resource another one is initialising (a
    // connection both ends open at once): iceoryx2's 1 s is short for a 2-core machine
    // with dozens of busy processes, and a connection that times out is never retried.
    config.global.creation_timeout = CREATION_TIMEOUT;
    config
}

/// See [`config_on`]: below the coordinator's default stall deadline.
pub const CREATION_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(5);

/// Creates a node of `run` named `name` with the run's [`config`].
///
/// The node registers no signal handler (the segment process owns signal policy). On
/// creation it removes the stale resources of dead nodes of the same run.
///
/// # Cleanup
/// With `ipc::Service`, a node and its ports create files under `/dev/shm` (data segments
/// `*.data`, service state `*.dynamic`, event state `*.event_mgmt`, connections
/// `*.connection`) and under `/tmp/iceoryx2/` (`services/*.service`,
/// `nodes/*.node_monitor*`, `nodes/<id>/*` and the `*.event` sockets), all starting with the
/// run's file prefix. Dropping every port and node removes all of them except ONE file,
/// `/dev/shm/<prefix><hash>_node.0_10_0.global_mgmt` (16 bytes, mode 0666: the node-id
/// counter shared by all nodes of the prefix). [`leftovers`] lists what remains;
/// [`cleanup`] removes it once the run is over. `local::Service` creates no files.
pub fn node<S: Service>(run: &RunId, name: &str) -> Result<Node<S>, LinkCreateError> {
    node_on(run, None, name)
}

/// [`node`] in `run`'s domain on `host` ([`config_on`]).
pub fn node_on<S: Service>(
    run: &RunId,
    host: Option<&str>,
    name: &str,
) -> Result<Node<S>, LinkCreateError> {
    init_logging();
    let node_name = NodeName::new(name).map_err(|source| LinkCreateError::NodeName {
        name: name.to_owned(),
        source,
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&config_on(run, host))
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|source| LinkCreateError::Node {
            run: run.clone(),
            name: name.to_owned(),
            source,
        })
}

/// Every file of `run` still on disk: the entries of `/dev/shm` and of the config's root
/// directory (`/tmp/iceoryx2/` and its `nodes/`, `nodes/<id>/` and `services/`
/// subdirectories) whose name starts with the run's file prefix, sorted.
///
/// After a clean run (all ports and nodes dropped) this is exactly the one `*.global_mgmt`
/// file in `/dev/shm`, see [`node`].
pub fn leftovers(run: &RunId) -> Vec<PathBuf> {
    leftovers_on(run, None)
}

/// [`leftovers`] of `run`'s domain on `host`.
pub fn leftovers_on(run: &RunId, host: Option<&str>) -> Vec<PathBuf> {
    let prefix = names::file_prefix_on(run, host);
    let root = PathBuf::from(config_on(run, host).global.root_path().to_string());
    let mut found = Vec::new();
    collect_prefixed(Path::new("/dev/shm"), &prefix, 0, &mut found);
    collect_prefixed(&root, &prefix, 2, &mut found);
    found.sort();
    found
}

/// The entries of `dir` (and of its subdirectories, `depth` levels down) whose name starts
/// with `prefix`.
pub(super) fn collect_prefixed(dir: &Path, prefix: &str, depth: usize, found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if entry.file_name().to_string_lossy().starts_with(prefix) {
            found.push(path);
        } else if depth > 0 && entry.file_type().is_ok_and(|t| t.is_dir()) {
            collect_prefixed(&path, prefix, depth - 1, found);
        }
    }
}

/// Failures of [`cleanup`].
#[derive(Debug, thiserror::Error)]
pub enum CleanupError {
    /// The node that removes dead nodes' resources could not be created.
    #[error("could not create the cleanup node")]
    Node(#[source] LinkCreateError),
    /// A leftover file could not be removed.
    #[error("could not remove {path}")]
    Remove {
        /// The file.
        path: PathBuf,
        /// The I/O failure.
        #[source]
        source: std::io::Error,
    },
}

/// Removes what a finished run left behind and returns the removed paths. Call it only
/// when no node of the run is alive any more (e.g. after all segment processes exited).
///
/// First a throw-away node of the run is created and dropped: creating it removes the
/// stale resources of dead (killed) nodes of the run. Then the run's `*.global_mgmt`
/// segment in `/dev/shm` is unlinked; it holds only the counter iceoryx2 uses to make node
/// ids unique and is recreated on demand.
pub fn cleanup<S: Service>(run: &RunId) -> Result<Vec<PathBuf>, CleanupError> {
    cleanup_on::<S>(run, None)
}

/// [`cleanup`] of `run`'s domain on `host`.
pub fn cleanup_on<S: Service>(
    run: &RunId,
    host: Option<&str>,
) -> Result<Vec<PathBuf>, CleanupError> {
    drop(node_on::<S>(run, host, "cleanup").map_err(CleanupError::Node)?);
    let mut removed = Vec::new();
    for path in leftovers_on(run, host) {
        let is_mgmt =
            path.starts_with("/dev/shm") && path.extension().is_some_and(|e| e == "global_mgmt");
        if is_mgmt {
            std::fs::remove_file(&path).map_err(|source| CleanupError::Remove {
                path: path.clone(),
                source,
            })?;
            removed.push(path);
        }
    }
    Ok(removed)
}

/// How long opening a service retries failures that another process's concurrent creation
/// or removal of the same service can cause (iceoryx2 reports e.g. `HangsInCreation` when
/// the creator is descheduled mid-creation, which happens on a loaded 2-core machine).
pub const OPEN_RETRY: Duration = Duration::from_secs(5);

/// `open()` until it succeeds, fails for good, or [`OPEN_RETRY`] has passed.
pub(super) fn retry_transient<R, E>(
    mut open: impl FnMut() -> Result<R, E>,
    transient: impl Fn(&E) -> bool,
) -> Result<R, E> {
    let start = Instant::now();
    loop {
        match open() {
            Err(e) if transient(&e) && start.elapsed() < OPEN_RETRY => {
                std::thread::sleep(Duration::from_millis(2));
            }
            result => return result,
        }
    }
}

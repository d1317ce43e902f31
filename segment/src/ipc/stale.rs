//! What crashed earlier runs left behind, and how a new run deals with it.
//!
//! A run whose processes were all killed at once (nobody left to call
//! [`housekeeping::cleanup`]) leaves its files in `/dev/shm` and under `/tmp/iceoryx2/`, all named
//! with the run's file prefix `crawler.<run>.`. A new run never meets them by accident: its
//! own run id, and so its prefix and every service name, is new. They are still garbage,
//! so the coordinator sweeps them ([`sweep`]) before it starts, and refuses a run id that
//! a live run is using ([`state`]), so a run never joins another run's services.
//!
//! A run counts as dead only when no node of it is alive (`Node::list` with the run's
//! config: a killed process has released its node monitor; a stopped one has not) and it
//! is not just starting up: either its id is a [`RunId::unique`] id whose coordinator
//! process no longer exists, or its newest file is older than [`QUIET_PERIOD`].

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use iceoryx2::node::NodeView as _;
use iceoryx2::prelude::{CallbackProgression, Node, NodeState};
use iceoryx2::service::Service;

use super::housekeeping::{self, CleanupError};
use super::names::RunId;

/// How long the files of a run whose coordinator cannot be identified must have been
/// untouched before the run may be swept.
pub const QUIET_PERIOD: Duration = Duration::from_secs(60);

/// Whether any process of a run is alive.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RunState {
    /// Some nodes are alive (their names), or in a state that cannot be read.
    Live(Vec<String>),
    /// No node of the run is alive (it may still have files).
    Dead,
}

/// Why the state of a run could not be read.
#[derive(Debug, thiserror::Error)]
#[error("cannot list the nodes of run {run}: {message}")]
pub struct StateError {
    /// The run.
    pub run: RunId,
    /// What iceoryx2 said.
    pub message: String,
}

/// Whether a process of `run` is alive, from its node monitors.
pub fn state<S: Service>(run: &RunId) -> Result<RunState, StateError> {
    state_on::<S>(run, None)
}

/// [`state`] of `run`'s domain on `host`.
pub fn state_on<S: Service>(run: &RunId, host: Option<&str>) -> Result<RunState, StateError> {
    housekeeping::init_logging();
    let mut live = Vec::new();
    Node::<S>::list(&housekeeping::config_on(run, host), |node| {
        match node {
            NodeState::Dead(_) => {}
            NodeState::Alive(v) => live.push(
                v.details()
                    .as_ref()
                    .map_or_else(|| "<unnamed>".into(), |d| d.name().as_str().to_owned()),
            ),
            NodeState::Inaccessible(id) | NodeState::Undefined(id) => {
                live.push(format!("node {id:?} (state unreadable)"))
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| StateError {
        run: run.clone(),
        message: format!("{e:?}"),
    })?;
    Ok(if live.is_empty() {
        RunState::Dead
    } else {
        RunState::Live(live)
    })
}

/// The run ids that have files on disk (`crawler.<run>.` prefixes in `/dev/shm` and under
/// the iceoryx2 root directory), sorted.
pub fn runs_on_disk() -> Vec<RunId> {
    runs_on_disk_on(None)
}

/// [`runs_on_disk`] of the domains on `host` (`crawler-<host>.<run>.` prefixes).
pub fn runs_on_disk_on(host: Option<&str>) -> Vec<RunId> {
    let domain = match host {
        None => "crawler.".to_string(),
        Some(h) => format!("crawler-{h}."),
    };
    let mut ids = BTreeSet::new();
    for path in files(&domain) {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        if let Some(rest) = name
            .as_deref()
            .and_then(|n| n.strip_prefix(domain.as_str()))
        {
            if let Some((id, _)) = rest.split_once('.') {
                if let Ok(run) = RunId::new(id) {
                    ids.insert(run);
                }
            }
        }
    }
    ids.into_iter().collect()
}

fn files(prefix: &str) -> Vec<PathBuf> {
    let root = PathBuf::from(
        iceoryx2::prelude::Config::default()
            .global
            .root_path()
            .to_string(),
    );
    let mut found = Vec::new();
    housekeeping::collect_prefixed(Path::new("/dev/shm"), prefix, 0, &mut found);
    housekeeping::collect_prefixed(&root, prefix, 2, &mut found);
    found
}

/// Whether `run` may be swept: no live node, and not a run that is just starting.
fn is_stale<S: Service>(run: &RunId) -> bool {
    if !matches!(state::<S>(run), Ok(RunState::Dead)) {
        return false;
    }
    if let Some(pid) = run.coordinator_pid() {
        if !Path::new(&format!("/proc/{pid}")).exists() {
            return true;
        }
    }
    let newest = housekeeping::leftovers(run)
        .iter()
        .filter_map(|p| std::fs::symlink_metadata(p).and_then(|m| m.modified()).ok())
        .max();
    newest.is_some_and(|t| {
        SystemTime::now()
            .duration_since(t)
            .is_ok_and(|age| age > QUIET_PERIOD)
    })
}

/// Remove everything `run` left on disk (its dead nodes' resources through iceoryx2, then
/// any file of its prefix that remains). Only for a run with no live node.
pub fn remove<S: Service>(run: &RunId) -> Result<Vec<PathBuf>, CleanupError> {
    remove_on::<S>(run, None)
}

/// [`remove`] in `run`'s domain on `host`.
pub fn remove_on<S: Service>(
    run: &RunId,
    host: Option<&str>,
) -> Result<Vec<PathBuf>, CleanupError> {
    let mut removed = housekeeping::cleanup_on::<S>(run, host)?;
    for path in housekeeping::leftovers_on(run, host) {
        let gone = if path.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        match gone {
            Ok(()) => removed.push(path),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => return Err(CleanupError::Remove { path, source }),
        }
    }
    Ok(removed)
}

/// Sweep every dead earlier run except `own` (see the module doc); returns the runs whose
/// files were removed. Best effort: a run that cannot be removed is left for the next one.
pub fn sweep<S: Service>(own: &RunId) -> Vec<RunId> {
    runs_on_disk()
        .into_iter()
        .filter(|run| run != own && is_stale::<S>(run))
        .filter(|run| remove::<S>(run).is_ok())
        .collect()
}

/// Sweep the runs of host `host`'s domains (a `crawler host` agent, when it starts: it runs
/// nothing yet, so a run of its domain with no live node was left by an agent or segments
/// that were killed there); returns the runs whose files were removed. Best effort.
pub fn sweep_host(host: &str) -> Vec<RunId> {
    use iceoryx2::prelude::ipc::Service as Ipc;
    runs_on_disk_on(Some(host))
        .into_iter()
        .filter(|run| matches!(state_on::<Ipc>(run, Some(host)), Ok(RunState::Dead)))
        .filter(|run| remove_on::<Ipc>(run, Some(host)).is_ok())
        .collect()
}

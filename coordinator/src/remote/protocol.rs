//! The control messages between a coordinator and its agents (JSON over zenoh queries and
//! publications; see the module docs of [`super`]).

use serde::{Deserialize, Serialize};

use segment::ipc::process::ProcessConfig;
use segment::ipc::relay::RelayPlan;

/// The answer to `hello`: who the agent is, and whether it is busy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// The agent's name (`--name`).
    pub name: String,
    /// The run it is busy with, if any.
    pub busy_with: Option<String>,
    /// The agent's version of the project (a coordinator refuses a different one).
    pub version: String,
    /// The CPU latency it asks the kernel for while it runs a run's segments (`crawler
    /// host --cpu-latency`, microseconds), if any.
    #[serde(default)]
    pub cpu_latency_us: Option<u32>,
}

/// `start`: run these segments of this run on the agent's host.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StartRequest {
    /// The run id.
    pub run: String,
    /// The host's name (as the hosts file says; the agent checks it is its own).
    pub host: String,
    /// Every segment's process config (the agent sets the host and its own pid).
    pub segments: Vec<ProcessConfig>,
    /// The chain of the overlap scheme (`chain.json`), when the run uses it.
    pub chain: Option<String>,
    /// What the host's relay carries.
    pub relay: RelayPlan,
    /// The other participants of the start barrier (`None`: the coordinator).
    pub peers: Vec<Option<String>>,
    /// Fail-over of a host whose agent was restarted: the checkpoint each segment
    /// continues from (segment, bytes; a segment not listed starts from the beginning).
    #[serde(default)]
    pub resume: Vec<(usize, Vec<u8>)>,
}

/// The answer to `start` or `stop`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Reply {
    /// Done: for `start`, the segments' pids (segment, pid); for `stop`, the run's files
    /// left on the host.
    Done {
        /// Segment ids and pids.
        pids: Vec<(usize, u32)>,
        /// Files of the run on the host after the stop.
        leftovers: Vec<String>,
    },
    /// Refused, and why.
    Refused(String),
}

/// `stop`: end this run's part on the agent's host.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StopRequest {
    /// The run id.
    pub run: String,
}

/// `respawn` (a run with fail-over): start segment `segment` of the run again, from
/// `checkpoint`, in place of its process (killed first if it still runs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RespawnRequest {
    /// The run id.
    pub run: String,
    /// The segment.
    pub segment: usize,
    /// Its checkpoint's bytes (`None`: from the start).
    pub checkpoint: Option<Vec<u8>>,
}

/// How a segment process on a host ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Exited {
    /// The segment.
    pub segment: usize,
    /// Its process id (a respawned segment's earlier processes are not it).
    pub pid: u32,
    /// The signal that ended it, if one did.
    pub signal: Option<i32>,
    /// Whether it exited with success.
    pub success: bool,
    /// Its exit status (or signal).
    pub status: String,
    /// The end of its stderr.
    pub stderr: String,
}

/// What an agent publishes about its part of a run every
/// [`STATUS_PERIOD`](super::STATUS_PERIOD).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// The run.
    pub run: String,
    /// Whether the host passed the start barrier (its relay bridged every service and it
    /// sees every other participant's probe).
    pub synced: bool,
    /// The segments that ended, and how.
    pub exited: Vec<Exited>,
    /// The segments that are stopped (SIGSTOP).
    pub stopped: Vec<usize>,
    /// Why the host gave up the run, if it did (its relay failed, the coordinator was
    /// lost).
    pub error: Option<String>,
}

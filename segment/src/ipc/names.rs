//! Every name the transport puts on the system: service names and the per-run file prefix.
//!
//! Service names are built by [`service`] only, never by `format!` elsewhere. A run is
//! isolated from every other run twice over: its services carry the run id in their names
//! (`crawler/<run>/<kind>/<segment>`), and its iceoryx2 config uses a file prefix built from
//! the run id ([`file_prefix`]), so two concurrent runs with the same segment ids share
//! neither a service nor a shared-memory file (IPC-NOTES pitfall 3).

use std::fmt;
use std::str::FromStr;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use iceoryx2::prelude::ServiceName;

/// The longest run id accepted, in bytes.
pub const MAX_RUN_ID_LEN: usize = 32;

/// The identifier of one simulation run: 1 to [`MAX_RUN_ID_LEN`] ASCII letters, digits, `-`
/// or `_`. Every process of a run uses the same id; every concurrent run a different one.
///
/// The character set keeps the id valid inside a service name and a file name, and leaves
/// `.` free as the terminator of the file prefix (so the prefix of run `a` is never a prefix
/// of the prefix of run `a-b`).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RunId(String);

/// Why a string is not a valid [`RunId`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RunIdError {
    /// The id is empty.
    #[error("the run id is empty")]
    Empty,
    /// The id is longer than [`MAX_RUN_ID_LEN`] bytes.
    #[error("the run id {id:?} has {len} bytes, more than the {MAX_RUN_ID_LEN} allowed")]
    TooLong {
        /// The rejected id.
        id: String,
        /// Its length in bytes.
        len: usize,
    },
    /// The id contains a character outside ASCII letters, digits, `-` and `_`.
    #[error(
        "the run id {id:?} contains {found:?} at byte {at}; only ASCII letters, digits, '-' and '_' are allowed"
    )]
    InvalidChar {
        /// The rejected id.
        id: String,
        /// The first offending character.
        found: char,
        /// Its byte offset.
        at: usize,
    },
}

impl RunId {
    /// Validates `id` as a run id.
    pub fn new(id: &str) -> Result<Self, RunIdError> {
        if id.is_empty() {
            return Err(RunIdError::Empty);
        }
        if let Some((at, found)) = id
            .char_indices()
            .find(|&(_, c)| !(c.is_ascii_alphanumeric() || c == '-' || c == '_'))
        {
            return Err(RunIdError::InvalidChar {
                id: id.to_owned(),
                found,
                at,
            });
        }
        if id.len() > MAX_RUN_ID_LEN {
            return Err(RunIdError::TooLong {
                id: id.to_owned(),
                len: id.len(),
            });
        }
        Ok(Self(id.to_owned()))
    }

    /// A run id no other run on this machine uses: process id, microseconds since the Unix
    /// epoch (low 48 bits) and a per-process counter, in hex: `<pid>-<time>-<counter>`, at
    /// most 30 bytes.
    pub fn unique() -> Self {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let count = COUNTER.fetch_add(1, Ordering::Relaxed);
        let micros = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64)
            & 0xffff_ffff_ffff;
        Self(format!("{:x}-{micros:x}-{count:x}", std::process::id()))
    }

    /// The process id of the coordinator that made this id with [`RunId::unique`]: the first
    /// of three `-`-separated hex fields (`None` for an id of another shape).
    pub fn coordinator_pid(&self) -> Option<u32> {
        let fields: Vec<&str> = self.0.split('-').collect();
        let hex = |f: &str| !f.is_empty() && f.bytes().all(|b| b.is_ascii_hexdigit());
        match fields.as_slice() {
            [pid, time, count] if hex(pid) && hex(time) && hex(count) => {
                u32::from_str_radix(pid, 16).ok()
            }
            _ => None,
        }
    }

    /// The id as a string.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for RunId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl FromStr for RunId {
    type Err = RunIdError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

/// What a service carries. Each data kind has one message type per direction; `Wake` is the
/// event service every segment listens on (one per segment, notified by all its sources).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// Boundary state exchanged between topology neighbours every communication step.
    Boundary,
    /// Per-step results a segment reports to the coordinator.
    Telemetry,
    /// The event service a segment waits on; not a data service.
    Wake,
    /// Commands from the coordinator to a segment.
    Control,
}

impl Kind {
    /// The lower-case name used inside service names.
    pub fn as_str(self) -> &'static str {
        match self {
            Kind::Boundary => "boundary",
            Kind::Telemetry => "telemetry",
            Kind::Wake => "wake",
            Kind::Control => "control",
        }
    }

    /// Whether the kind names a publish-subscribe (data) service, i.e. everything but `Wake`.
    pub fn is_data(self) -> bool {
        !matches!(self, Kind::Wake)
    }
}

impl fmt::Display for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The service of `kind` owned by `segment` in `run`: `crawler/<run>/<kind>/<segment>`.
///
/// For a data kind the owner is the publisher; for [`Kind::Wake`] it is the listener.
pub fn service(run: &RunId, kind: Kind, segment: u32) -> ServiceName {
    let name = format!("crawler/{run}/{kind}/{segment}");
    // At most 8 + 32 + 1 + 9 + 1 + 10 = 61 bytes of [A-Za-z0-9_/-], neither empty nor
    // starting with the reserved "iox2://": always a valid service name.
    ServiceName::new(&name).expect("a validated run id always gives a valid service name")
}

/// The prefix of every file the run's iceoryx2 config creates: `crawler.<run>.`.
///
/// iceoryx2 0.10 names its shared-memory and static files by hashes and numeric port ids
/// (`/dev/shm/<prefix><hash>_<port id>.data`, ...), so the service names never appear on
/// disk; the prefix is what ties a file to its run.
pub fn file_prefix(run: &RunId) -> String {
    format!("crawler.{run}.")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_validated() {
        assert!(RunId::new("abc-DEF_09").is_ok());
        assert_eq!(RunId::new(""), Err(RunIdError::Empty));
        assert!(matches!(
            RunId::new("a.b"),
            Err(RunIdError::InvalidChar {
                found: '.',
                at: 1,
                ..
            })
        ));
        assert!(matches!(
            RunId::new("a/b"),
            Err(RunIdError::InvalidChar { found: '/', .. })
        ));
        assert!(RunId::new(&"x".repeat(32)).is_ok());
        assert!(matches!(
            RunId::new(&"x".repeat(33)),
            Err(RunIdError::TooLong { len: 33, .. })
        ));
    }

    #[test]
    fn unique_ids_are_valid_and_distinct() {
        let a = RunId::unique();
        let b = RunId::unique();
        assert_ne!(a, b);
        assert_eq!(RunId::new(a.as_str()).as_ref(), Ok(&a));
        assert!(a.as_str().len() <= MAX_RUN_ID_LEN);
        assert_eq!(a.coordinator_pid(), Some(std::process::id()));
        for other in ["r1", "stale-test", "1-2", "1-2-3-4", "g-1-1", "1--1"] {
            assert_eq!(
                RunId::new(other).unwrap().coordinator_pid(),
                None,
                "{other}"
            );
        }
    }

    #[test]
    fn service_names_carry_run_kind_and_segment() {
        let run = RunId::new("r1").unwrap();
        assert_eq!(
            service(&run, Kind::Boundary, 3).as_str(),
            "crawler/r1/boundary/3"
        );
        assert_eq!(service(&run, Kind::Wake, 0).as_str(), "crawler/r1/wake/0");
        let long = RunId::new(&"z".repeat(32)).unwrap();
        let _ = service(&long, Kind::Telemetry, u32::MAX);
        assert_eq!(file_prefix(&run), "crawler.r1.");
    }
}

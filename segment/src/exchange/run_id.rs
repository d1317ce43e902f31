//! The identifier of one run: every process of a run uses the same id, every concurrent run a
//! different one. Transports put it into every name they create (services, files), so runs
//! never share anything.

use std::fmt;
use std::str::FromStr;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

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
}

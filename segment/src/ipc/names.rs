//! Every name the transport puts on the system: service names and the per-run file prefix.
//!
//! Service names are built by [`service`] only, never by `format!` elsewhere. A run is
//! isolated from every other run twice over: its services carry the run id in their names
//! (`crawler/<run>/<kind>/<segment>`), and its iceoryx2 config uses a file prefix built from
//! the run id ([`file_prefix`]), so two concurrent runs with the same segment ids share
//! neither a service nor a shared-memory file (docs/transport.md pitfall 3).

use std::fmt;

use iceoryx2::prelude::ServiceName;

pub use crate::exchange::run_id::{RunId, RunIdError, MAX_RUN_ID_LEN};

/// What a service carries. Each data kind has one message type per direction; `Wake` is the
/// event service every segment listens on (one per segment, notified by all its sources).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// Boundary state exchanged between topology neighbours every communication step.
    Boundary,
    /// Waveforms exchanged between the segments of the overlap scheme every sweep.
    Wave,
    /// Per-step results a segment reports to the coordinator.
    Telemetry,
    /// The event service a segment waits on; not a data service.
    Wake,
    /// Commands from the coordinator to a segment.
    Control,
    /// A run open to other programs: accepted external pulses and their clearance, from
    /// the coordinator to every segment (lossless).
    Steer,
    /// A run open to other programs: the state stream the coordinator publishes.
    State,
    /// A run open to other programs: the input service other programs publish on and the
    /// coordinator reads.
    Input,
    /// A run with fail-over: a segment's checkpoint after every window, for the
    /// coordinator (the newest is all it keeps).
    Checkpoint,
}

impl Kind {
    /// The lower-case name used inside service names.
    pub fn as_str(self) -> &'static str {
        match self {
            Kind::Boundary => "boundary",
            Kind::Wave => "wave",
            Kind::Telemetry => "telemetry",
            Kind::Wake => "wake",
            Kind::Control => "control",
            Kind::Steer => "steer",
            Kind::State => "state",
            Kind::Input => "input",
            Kind::Checkpoint => "checkpoint",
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

/// The file prefix of `run`'s iceoryx2 domain on `host`: [`file_prefix`] on the
/// coordinator's host (`None`), `crawler-<host>.<run>.` on a host of a multi-host run, so
/// that hosts sharing one machine (the tests) share no file, and no prefix is the start of
/// another.
pub fn file_prefix_on(run: &RunId, host: Option<&str>) -> String {
    match host {
        None => file_prefix(run),
        Some(host) => format!("crawler-{host}.{run}."),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_names_carry_run_kind_and_segment() {
        let run = RunId::new("r1").unwrap();
        assert_eq!(
            service(&run, Kind::Boundary, 3).as_str(),
            "crawler/r1/boundary/3"
        );
        assert_eq!(service(&run, Kind::Wake, 0).as_str(), "crawler/r1/wake/0");
        assert_eq!(service(&run, Kind::State, 0).as_str(), "crawler/r1/state/0");
        assert_eq!(service(&run, Kind::Input, 0).as_str(), "crawler/r1/input/0");
        let long = RunId::new(&"z".repeat(32)).unwrap();
        let _ = service(&long, Kind::Telemetry, u32::MAX);
        assert_eq!(file_prefix(&run), "crawler.r1.");
        assert_eq!(file_prefix_on(&run, None), "crawler.r1.");
        assert_eq!(file_prefix_on(&run, Some("b")), "crawler-b.r1.");
    }
}

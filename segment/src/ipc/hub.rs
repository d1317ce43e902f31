//! The coordinator's side of the shared-memory transport: [`Shm`] (the [`Transport`]) and
//! [`ShmHub`] (its [`Hub`]: the telemetry inboxes and the start signal of one run, and
//! the open services of a run open to other programs, [`super::open`]).

use std::time::Duration;

use iceoryx2::prelude::{ipc, Node};

use super::checkpoint::CheckpointInbox;
use super::error::{LinkCreateError, LinkError};
use super::housekeeping::{self, CleanupError};
use super::names::{self, Kind, RunId};
use super::open::OpenPorts;
use super::ports::{Inbox, Outbox, WaitStrategy, MAX_RUN_SEGMENTS};
use super::process::{ProcessConfig, Strategy};
use super::stale::{self, RunState};
use super::wire::{
    ExternalInput, Start, StateHeader, Steer, TelemetryBatch, COORDINATOR, FINISH_STEP,
};
use crate::exchange::{Hub, OverlapJob, RunIdInUse, Setup, Stamps, SteerResume, Transport};
use crate::local::{IntervalReport, SegmentSpec};

/// How long after the start signal free-running segments take their step 0 (their common
/// epoch, [`Start::epoch_ns`]): enough for every segment to have received the signal.
const FREE_START_LEAD: std::time::Duration = std::time::Duration::from_millis(50);

/// How long the segments may take to connect.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);

/// One process per segment on this machine, over iceoryx2 shared memory.
#[derive(Clone, Copy, Debug, Default)]
pub struct Shm;

/// Failures of the shared-memory transport's set-up and housekeeping.
#[derive(Debug, thiserror::Error)]
pub enum ShmError {
    /// A node, service or port could not be created.
    #[error(transparent)]
    Create(#[from] LinkCreateError),
    /// Sending, receiving or connecting failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// Files of a dead run could not be removed.
    #[error(transparent)]
    Cleanup(#[from] CleanupError),
    /// A segment config could not be written.
    #[error("cannot write a segment config")]
    Config(#[from] serde_json::Error),
}

/// The cores available to this process.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

impl Shm {
    fn strategy(processes: usize) -> WaitStrategy {
        WaitStrategy::choose(processes, cores())
    }
}

impl Transport for Shm {
    type Hub = ShmHub;
    type Error = ShmError;

    fn max_segments(&self) -> usize {
        MAX_RUN_SEGMENTS
    }

    fn check_run_id(&self, run: &RunId) -> Result<(), RunIdInUse> {
        match stale::state::<ipc::Service>(run) {
            Ok(RunState::Live(nodes)) => Err(RunIdInUse {
                run: run.clone(),
                nodes,
            }),
            Ok(RunState::Dead) => Ok(()),
            Err(e) => Err(RunIdInUse {
                run: run.clone(),
                nodes: vec![e.to_string()],
            }),
        }
    }

    fn sweep(&self, run: &RunId, given: bool) -> Result<Vec<RunId>, ShmError> {
        housekeeping::init_logging();
        let mut removed = Vec::new();
        if given && !housekeeping::leftovers(run).is_empty() {
            stale::remove::<ipc::Service>(run)?;
            removed.push(run.clone());
        }
        removed.extend(stale::sweep::<ipc::Service>(run));
        Ok(removed)
    }

    fn wait_mode(&self, processes: usize) -> String {
        Self::strategy(processes).to_string()
    }

    fn segment_config(
        &self,
        run: &RunId,
        spec: &SegmentSpec,
        overlap: Option<&OverlapJob>,
        receivers: Vec<u32>,
        setup: Setup,
    ) -> Result<String, ShmError> {
        let cfg = ProcessConfig {
            run: run.as_str().to_string(),
            spec: spec.clone(),
            overlap: overlap.cloned(),
            receivers,
            host: None,
            subscribers: None,
            strategy: Strategy::from(Self::strategy(setup.processes)),
            connect_timeout_ms: CONNECT_TIMEOUT.as_millis() as u64,
            step_timeout_ms: setup.step_timeout.as_millis() as u64,
            coordinator_pid: std::process::id(),
            open: setup.open,
            failover: setup.failover,
            resume: None,
            resume_steer: None,
            wall_rate: setup.wall_rate.filter(|_| overlap.is_none()),
        };
        Ok(serde_json::to_string(&cfg)?)
    }

    fn hub(&self, run: &RunId, segments: usize) -> Result<ShmHub, ShmError> {
        ShmHub::open(run, segments)
    }

    fn leftovers(&self, run: &RunId) -> Vec<String> {
        housekeeping::leftovers(run)
            .into_iter()
            .map(|p| p.display().to_string())
            .collect()
    }

    fn resumed(
        &self,
        config: &str,
        checkpoint: Option<&std::path::Path>,
        steer: Option<&SteerResume>,
    ) -> Result<String, ShmError> {
        let mut cfg: ProcessConfig = serde_json::from_str(config)?;
        cfg.resume = checkpoint.map(|p| p.display().to_string());
        cfg.resume_steer = steer.cloned();
        Ok(serde_json::to_string(&cfg)?)
    }

    fn describe_open(&self, run: &RunId) -> String {
        format!(
            "state stream {}, input service {}, iceoryx2 0.10 domain of file prefix {} \
             (the default config otherwise)",
            names::service(run, Kind::State, COORDINATOR),
            names::service(run, Kind::Input, COORDINATOR),
            names::file_prefix(run)
        )
    }
}

/// The coordinator's ports of one run: a telemetry inbox per segment and the start signal.
/// Dropping it drops every port, then the node, then removes the run's files.
pub struct ShmHub {
    ports: Option<HubPorts>,
    run: RunId,
}

struct HubPorts {
    inboxes: Vec<Inbox<ipc::Service, TelemetryBatch>>,
    starter: Outbox<ipc::Service, Start>,
    start_subscribers: usize,
    /// The free runs' common epoch (Unix ns), fixed when the start is first published:
    /// every repeat carries it, so a segment that starts late (or is respawned) paces
    /// itself by the same clock as the others and catches up.
    epoch_ns: Option<u64>,
    connected: Vec<bool>,
    /// A run open to other programs: its services, the steer outbox, and the first
    /// steer message (sent with the start).
    open: Option<(OpenPorts, Outbox<ipc::Service, Steer>, Option<Steer>)>,
    /// A run with fail-over: every segment's checkpoint inbox.
    checkpoints: Option<Vec<CheckpointInbox>>,
    // Last: a port keeps the node's resources alive.
    _node: Node<ipc::Service>,
}

impl ShmHub {
    fn open(run: &RunId, n: usize) -> Result<Self, ShmError> {
        // Created first, so whatever fails below still removes what was created.
        let mut hub = ShmHub {
            ports: None,
            run: run.clone(),
        };
        let node = housekeeping::node::<ipc::Service>(run, "coordinator")?;
        let inboxes = (1..=n)
            .map(|i| Inbox::create(&node, run, Kind::Telemetry, COORDINATOR, i as u32))
            .collect::<Result<_, _>>()?;
        let ids: Vec<u32> = (1..=n as u32).collect();
        let starter =
            Outbox::<ipc::Service, Start>::create(&node, run, Kind::Control, COORDINATOR, &ids)?;
        hub.ports = Some(HubPorts {
            inboxes,
            starter,
            start_subscribers: n,
            epoch_ns: None,
            connected: vec![false; n],
            open: None,
            checkpoints: None,
            _node: node,
        });
        Ok(hub)
    }

    /// Publish a [`Start`] with `step` after the start (an acknowledgement, the finish),
    /// carrying the start's epoch.
    fn signal(&mut self, step: u64) -> Result<(), ShmError> {
        let p = self.ports();
        let epoch_ns = p.epoch_ns.unwrap_or(0);
        p.starter.publish(&Start { step, epoch_ns })?;
        Ok(())
    }

    fn ports(&mut self) -> &mut HubPorts {
        self.ports
            .as_mut()
            .expect("the ports live as long as the hub")
    }
}

impl Hub for ShmHub {
    type Error = ShmError;

    /// A telemetry subscriber that has not connected when its buffer fills loses data:
    /// each one is connected as soon as its segment's publisher is there.
    fn unconnected(&mut self) -> Result<Vec<usize>, ShmError> {
        let p = self.ports();
        let mut missing = Vec::new();
        for (i, inbox) in p.inboxes.iter().enumerate() {
            if p.connected[i] {
                continue;
            }
            if inbox.publishers() > 0 {
                inbox.connect()?;
                p.connected[i] = true;
            } else {
                missing.push(i + 1);
            }
        }
        Ok(missing)
    }

    fn start_ready(&mut self) -> Result<bool, ShmError> {
        let p = self.ports();
        Ok(p.starter.subscribers() >= p.start_subscribers)
    }

    /// A message reaches only subscribers that exist when it is sent: the first call waits
    /// (bounded by [`CONNECT_TIMEOUT`]) for every segment's subscription. That count can
    /// include a subscriber still registering, which the send then misses (docs/transport.md
    /// pitfall 13): the coordinator repeats the start until every segment has reported.
    /// Repeats only publish; the service keeps the newest messages (safe overflow), so
    /// they never block, and a segment that started ignores them.
    fn start(&mut self) -> Result<(), ShmError> {
        let p = self.ports();
        let epoch_ns = match p.epoch_ns {
            Some(epoch_ns) => epoch_ns,
            None => {
                p.starter
                    .wait_for_subscribers(p.start_subscribers, CONNECT_TIMEOUT)?;
                let epoch = std::time::SystemTime::now() + FREE_START_LEAD;
                *p.epoch_ns.insert(
                    epoch
                        .duration_since(std::time::UNIX_EPOCH)
                        .map_or(0, |d| d.as_nanos() as u64),
                )
            }
        };
        if let Some((_, steer, first @ Some(_))) = &mut p.open {
            // Every segment takes it before its first step (lossless, from its history
            // if it subscribed late): the first clearance.
            steer.wait_for_subscribers(p.inboxes.len(), CONNECT_TIMEOUT)?;
            if let Some(m) = first.take() {
                steer.publish(&m)?;
            }
        }
        p.starter.publish(&Start { step: 0, epoch_ns })?;
        Ok(())
    }

    fn acknowledge(&mut self, step: u64) -> Result<(), ShmError> {
        self.signal(step.min(FINISH_STEP - 1))
    }

    fn finish(&mut self) -> Result<(), ShmError> {
        self.signal(FINISH_STEP)
    }

    fn expect_start_subscribers(&mut self, subscribers: usize) {
        self.ports().start_subscribers = subscribers;
    }

    fn drain(&mut self, sink: &mut dyn FnMut(&IntervalReport, Stamps)) -> Result<usize, ShmError> {
        let p = self.ports();
        let mut n = 0;
        for inbox in &p.inboxes {
            while let Some(batch) = inbox.try_recv()? {
                for t in batch.reports() {
                    sink(&t.report, t.stamps());
                    n += 1;
                }
            }
        }
        Ok(n)
    }

    fn open_services(&mut self, first: Steer) -> Result<(), ShmError> {
        let run = self.run.clone();
        let p = self.ports();
        let n = p.inboxes.len();
        let ports = OpenPorts::create(&p._node, &run, 3 + 3 * n)?;
        let ids: Vec<u32> = (1..=n as u32).collect();
        let steer = Outbox::create(&p._node, &run, Kind::Steer, COORDINATOR, &ids)?;
        p.open = Some((ports, steer, Some(first)));
        Ok(())
    }

    fn external_inputs(&mut self, sink: &mut dyn FnMut(ExternalInput)) -> Result<usize, ShmError> {
        match &self.ports().open {
            Some((ports, _, _)) => Ok(ports.inputs(sink)?),
            None => Ok(0),
        }
    }

    fn steer(&mut self, message: &Steer) -> Result<(), ShmError> {
        if let Some((_, steer, _)) = &self.ports().open {
            steer.publish(message)?;
        }
        Ok(())
    }

    fn enable_checkpoints(&mut self) -> Result<(), ShmError> {
        let run = self.run.clone();
        let p = self.ports();
        if p.checkpoints.is_none() {
            let inboxes = (1..=p.inboxes.len() as u32)
                .map(|i| CheckpointInbox::create(&p._node, &run, i))
                .collect::<Result<Vec<_>, _>>()?;
            p.checkpoints = Some(inboxes);
        }
        Ok(())
    }

    fn checkpoints(&mut self, sink: &mut dyn FnMut(usize, &[u8])) -> Result<(), ShmError> {
        self.enable_checkpoints()?;
        let p = self.ports();
        let inboxes = p.checkpoints.as_ref().expect("created above");
        for (i, inbox) in inboxes.iter().enumerate() {
            inbox.drain(&mut |bytes| sink(i + 1, bytes))?;
        }
        Ok(())
    }

    fn publish_state(&mut self, header: &StateHeader, row: &[f64]) -> Result<(), ShmError> {
        if let Some((ports, _, _)) = &self.ports().open {
            ports.publish(header, row)?;
        }
        Ok(())
    }
}

impl Drop for ShmHub {
    fn drop(&mut self) {
        drop(self.ports.take());
        let _ = housekeeping::cleanup::<ipc::Service>(&self.run);
    }
}

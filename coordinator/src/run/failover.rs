//! Fail-over of a distributed run (`crawler run --max-restarts N`, docs/transport.md
//! "Fail-over"): a segment process that dies is respawned from its last checkpoint and the
//! run goes on, computing the very bits of an undisturbed run.
//!
//! Every segment publishes its checkpoint after every window (overlap scheme) or every
//! `segment::exchange::CHECKPOINT_EVERY` communication steps (Jacobi), after their
//! telemetry; the coordinator keeps the newest of each (both kinds begin with the segment
//! and its progress, which is all the coordinator reads). When a segment
//! process dies, the coordinator takes in what it sent, writes its newest checkpoint to a
//! file and starts the segment again from it (from the start when it died before its first
//! window). The respawned segment repeats the windows after its checkpoint: its sources
//! still have their messages of those rounds (the services keep a history), its own
//! repeated messages and reports are dropped by their receivers as already seen, and its
//! neighbours wait for it (their liveness check no longer fails on a dead source) within
//! their step deadline. A segment that dies more than `max` times at the same checkpoint
//! ends the run as a dead segment always did.
//!
//! Segments that die close together (two neighbours killed at once, or one killed while a
//! neighbour is being respawned) restart together: a respawned segment needs the round
//! messages of its sources from its checkpoint's window on, and a source that died too
//! sends only those after its own checkpoint. So every segment of the group (the dead one
//! and those respawned that have not reported anew yet) restarts from the earliest of
//! their checkpoints' windows, from its own checkpoint of that window (the newest
//! [`KEPT`] of each segment are kept; neighbours are at most a window or two apart).

use std::collections::{HashMap, VecDeque};
use std::time::Instant;

use segment::exchange::Hub;
use serde::Serialize;

/// One restart (summary.json `distributed.restarts`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Restart {
    /// The segment.
    pub segment: usize,
    /// The pid of the process that died.
    pub pid: u32,
    /// The signal that ended it, if one did.
    pub signal: Option<i32>,
    /// Its exit status, as text.
    pub status: String,
    /// The steps it had reported.
    pub step: u64,
    /// Their time.
    pub t: f64,
    /// The windows (overlap scheme) or communication steps (Jacobi) of its checkpoint it
    /// was respawned from (0: from the start).
    pub from_window: u64,
    /// The pid of the respawned process.
    pub new_pid: u32,
    /// Wall seconds from its death being seen to the respawned process's first new report
    /// (`None` if none came).
    pub wall_seconds_lost: Option<f64>,
}

/// Checkpoints kept per segment.
pub const KEPT: usize = 4;

/// The coordinator's fail-over state.
pub struct Failover {
    max: u32,
    /// The newest [`KEPT`] checkpoints of every segment: windows done and bytes, oldest
    /// first.
    kept: Vec<VecDeque<(u64, Vec<u8>)>>,
    /// The window each respawned segment restarted from, until it reports anew.
    restarted_at: Vec<Option<u64>>,
    /// Restarts per (segment, checkpoint window).
    attempts: HashMap<(usize, u64), u32>,
    restarts: Vec<Restart>,
    /// Whether segment `i` was ever respawned (its repeated reports are dropped).
    respawned: Vec<bool>,
    /// Restarts waiting for the respawned segment's first new report: (index into
    /// `restarts`, when its death was seen, the steps reported then).
    waiting: Vec<(usize, Instant, u64)>,
}

impl Failover {
    /// For `segments` segments, at most `max` restarts of one segment at one checkpoint.
    pub fn new(segments: usize, max: u32) -> Self {
        Failover {
            max,
            kept: vec![VecDeque::with_capacity(KEPT); segments],
            restarted_at: vec![None; segments],
            attempts: HashMap::new(),
            restarts: Vec::new(),
            respawned: vec![false; segments],
            waiting: Vec::new(),
        }
    }

    /// Whether a report of `segment` for `step`, below the `due` one, is a respawned
    /// segment's repeat.
    pub fn repeat(&self, segment: usize, step: u64, due: u64) -> bool {
        step < due && self.respawned[segment - 1]
    }

    /// Take the newest checkpoints; note the restarts whose segment reported again
    /// (`received`: steps reported per segment).
    pub fn pass<H: Hub>(&mut self, hub: &mut H, received: &[u64]) -> anyhow::Result<()>
    where
        H::Error: 'static,
    {
        let kept = &mut self.kept;
        hub.checkpoints(&mut |segment, bytes| {
            let window = segment::overlap::Checkpoint::window_of(bytes).unwrap_or(0);
            let k = &mut kept[segment - 1];
            if k.back().is_some_and(|(w, _)| *w >= window) {
                // A respawned segment repeating windows: keep what is kept.
                return;
            }
            let mut buf = if k.len() == KEPT {
                k.pop_front().map(|(_, b)| b).unwrap_or_default()
            } else {
                Vec::new()
            };
            buf.clear();
            buf.extend_from_slice(bytes);
            k.push_back((window, buf));
        })?;
        let (restarts, restarted_at) = (&mut self.restarts, &mut self.restarted_at);
        self.waiting.retain(|&(k, seen, step)| {
            let r = &mut restarts[k];
            if received[r.segment - 1] > step {
                r.wall_seconds_lost = Some(seen.elapsed().as_secs_f64());
                restarted_at[r.segment - 1] = None;
                false
            } else {
                true
            }
        });
        Ok(())
    }

    /// Segment `dead` died: the segments to (re)start and the checkpoint of each (`None`:
    /// from the start), every one of them from the same window (module docs); or `None`
    /// when one of them died `max` times at that checkpoint already, or a checkpoint of
    /// that window is no longer kept.
    #[allow(clippy::type_complexity)]
    pub fn plan(&mut self, dead: usize) -> Option<(u64, Vec<(usize, Option<Vec<u8>>)>)> {
        let newest = |k: &VecDeque<(u64, Vec<u8>)>| k.back().map_or(0, |c| c.0);
        let mut group: Vec<usize> = vec![dead];
        group.extend(
            (1..=self.kept.len()).filter(|&j| j != dead && self.restarted_at[j - 1].is_some()),
        );
        let at = |j: usize| {
            if j == dead {
                newest(&self.kept[j - 1])
            } else {
                self.restarted_at[j - 1].unwrap_or(0)
            }
        };
        let window = group.iter().map(|&j| at(j)).min()?;
        let mut plan = Vec::new();
        for &j in &group {
            if j != dead && at(j) == window {
                continue;
            }
            let checkpoint = if window == 0 {
                None
            } else {
                Some(
                    self.kept[j - 1]
                        .iter()
                        .find(|(w, _)| *w == window)?
                        .1
                        .clone(),
                )
            };
            plan.push((j, checkpoint));
        }
        let n = self.attempts.entry((dead, window)).or_insert(0);
        if *n >= self.max {
            return None;
        }
        *n += 1;
        for (j, _) in &plan {
            // It repeats the windows after its checkpoint (`repeat`).
            self.respawned[j - 1] = true;
            self.restarted_at[j - 1] = Some(window);
        }
        Some((window, plan))
    }

    /// Whether a respawned segment has not reported anew yet (the coordinator repeats the
    /// start signal meanwhile: the respawned process waits for it).
    pub fn awaiting(&self) -> bool {
        !self.waiting.is_empty()
    }

    /// Restarts so far of segment `segment` at the checkpoint it would restart from.
    pub fn attempts(&self, segment: usize) -> u32 {
        let window = self.kept[segment - 1].back().map_or(0, |c| c.0);
        let window = self.restarted_at[segment - 1].map_or(window, |w| w.min(window));
        self.attempts.get(&(segment, window)).copied().unwrap_or(0)
    }

    /// Record a restart done; `received` is the steps the segment had reported.
    pub fn record(&mut self, restart: Restart, seen: Instant) {
        self.respawned[restart.segment - 1] = true;
        self.waiting.push((self.restarts.len(), seen, restart.step));
        self.restarts.push(restart);
    }

    /// The restarts, for the outputs.
    pub fn finish(self) -> Vec<Restart> {
        self.restarts
    }
}

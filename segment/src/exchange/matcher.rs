//! Step matching: "give me the step-`k` message of every source", whatever carries them.
//!
//! A transport hands [`StepMatcher::recv_step`] a [`Feed`]: per source a queue of messages
//! that arrive in order, a way to wait for more, and a liveness check. The matcher keeps the
//! bookkeeping (the step-`k` slot of each source, a message of a later step seen too early),
//! the deadline, and the liveness schedule, so every transport matches steps the same way.

use std::time::{Duration, Instant};

/// A message with a step counter (every message on the wire carries its step).
pub trait Stepped {
    /// The communication step the message belongs to.
    fn step(&self) -> u64;
}

/// The longest single wait inside [`StepMatcher::recv_step`]: every wait returns at least
/// this often and the sources are polled after every return, so a lost wake-up
/// (docs/transport.md pitfall 1) costs at most this much.
pub const WAIT_SLICE: Duration = Duration::from_millis(5);

/// How often a waiting [`StepMatcher::recv_step`] runs the feed's liveness check, once it
/// has waited this long.
pub const LIVENESS_PERIOD: Duration = Duration::from_millis(200);

/// The longest one pass of a wait loop may count: a process stopped in between (SIGSTOP,
/// Ctrl-Z) resumes with its deadlines where they were, not expired by the pause.
pub const MAX_TICK: Duration = Duration::from_millis(20);

/// Why the step-`k` messages could not be had, whatever the transport.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ExchangeError {
    /// Not every expected message arrived before the deadline.
    #[error(
        "segment {segment} waited {waited:?} for the step-{step} messages of segments {waited_for:?} and gave up"
    )]
    Timeout {
        /// The waiting segment.
        segment: u32,
        /// The step waited for.
        step: u64,
        /// The sources whose step-`step` message is missing, in source order.
        waited_for: Vec<u32>,
        /// How long the segment waited.
        waited: Duration,
    },
    /// A participant of the run died (its process was killed) while this segment waited.
    #[error("segment {segment} waiting for step {step}: node(s) {dead:?} of the run died")]
    PeerDied {
        /// The waiting segment.
        segment: u32,
        /// The step waited for.
        step: u64,
        /// The names of the dead participants.
        dead: Vec<String>,
    },
    /// A source this segment was connected to is gone (it exited, or died and was cleaned
    /// up by another survivor) while its message is missing.
    #[error(
        "segment {segment} waiting for step {step}: the publishers of segments {sources:?} are gone"
    )]
    PeerGone {
        /// The waiting segment.
        segment: u32,
        /// The step waited for.
        step: u64,
        /// The sources that disappeared.
        sources: Vec<u32>,
    },
    /// A source's message for a later step arrived while the awaited one is missing.
    /// Messages of one source arrive in order, so the awaited one was lost (a receiver that
    /// lagged more than the transport buffers) or never sent.
    #[error(
        "segment {segment} waited for step {step} of segment {source_segment} but received step {found}: step {step} was lost"
    )]
    StepSkipped {
        /// The waiting segment.
        segment: u32,
        /// The source.
        source_segment: u32,
        /// The step waited for.
        step: u64,
        /// The step received instead.
        found: u64,
    },
    /// A message arrived with content that failed the receiver's check.
    #[error("segment {segment}: the step-{step} message of segment {source_segment} is corrupt: {detail}")]
    Corrupt {
        /// The receiving segment.
        segment: u32,
        /// The source.
        source_segment: u32,
        /// The step.
        step: u64,
        /// What is wrong.
        detail: String,
    },
}

/// What a transport offers the matcher: per source an in-order queue, a wait, a liveness
/// check. `Error` is the transport's own error, which can carry an [`ExchangeError`].
pub trait Feed<T> {
    /// The transport's error.
    type Error: From<ExchangeError>;
    /// The next queued message of source number `i` (in the matcher's source order).
    fn try_recv(&mut self, i: usize) -> Result<Option<T>, Self::Error>;
    /// Wait until a message may have arrived, at most `slice` (or return at once, for a
    /// transport that spins). Lost or late wake-ups are harmless: the matcher polls after
    /// every return.
    fn wait(&mut self, slice: Duration) -> Result<(), Self::Error>;
    /// Called while a wait lasts, every [`LIVENESS_PERIOD`]: an error names who died or
    /// left. `missing[i]` says whether source `i`'s step-`k` message is still missing.
    fn check_liveness(&mut self, k: u64, missing: &[bool]) -> Result<(), Self::Error>;
}

/// The step-`k` receive of one segment from its sources, independent of the transport.
#[derive(Debug, Clone)]
pub struct StepMatcher<T> {
    segment: u32,
    sources: Vec<u32>,
    /// A message of a later step, received while looking for an earlier one.
    pending: Vec<Option<T>>,
    /// The step-k message of each source, filled during one `recv_step`.
    slots: Vec<Option<T>>,
    missing: Vec<bool>,
    out: Vec<T>,
    /// A later step before step `k` is not a loss: the source's messages may come again
    /// ([`StepMatcher::tolerate_repeats`]).
    repeats: bool,
}

impl<T: Copy + Stepped> StepMatcher<T> {
    /// The matcher of `segment` receiving from `sources` (in result order).
    pub fn new(segment: u32, sources: &[u32]) -> Self {
        StepMatcher {
            segment,
            sources: sources.to_vec(),
            pending: vec![None; sources.len()],
            slots: vec![None; sources.len()],
            missing: vec![false; sources.len()],
            out: Vec::with_capacity(sources.len()),
            repeats: false,
        }
    }

    /// From now on a message of a later step seen while step `k` is missing is kept, not
    /// an [`ExchangeError::StepSkipped`], and the wait goes on (bounded by its deadline):
    /// in a multi-host run with fail-over a source's messages may come again (a source
    /// restarted from a checkpoint, a repeat of the last message by a waiting source), so
    /// a receiver may see a later step before the one it needs.
    pub fn tolerate_repeats(&mut self) {
        self.repeats = true;
    }

    /// The receiving segment.
    pub fn segment(&self) -> u32 {
        self.segment
    }

    /// The source segments, in result order.
    pub fn sources(&self) -> &[u32] {
        &self.sources
    }

    /// Returns the step-`k` message of every source, in source order.
    ///
    /// Messages of earlier steps are dropped. A source's messages arrive in order, so once
    /// its step-`k` message is in hand its later ones stay queued for the next call; a
    /// later-step message seen while step `k` is still missing is kept for a later call and
    /// reported as [`ExchangeError::StepSkipped`] (step `k` can no longer arrive).
    ///
    /// Waiting never blocks unboundedly: the feed waits at most [`WAIT_SLICE`] at a time
    /// and every missing source is polled after each return. Once the wait has lasted
    /// [`LIVENESS_PERIOD`], and every period after that, the feed's liveness check runs.
    /// After `deadline` (counted with [`WaitClock`], so time spent stopped does not
    /// count): [`ExchangeError::Timeout`].
    ///
    /// Allocates nothing itself; the errors allocate.
    pub fn recv_step<F: Feed<T>>(
        &mut self,
        feed: &mut F,
        k: u64,
        deadline: Duration,
    ) -> Result<&[T], F::Error> {
        for slot in &mut self.slots {
            *slot = None;
        }
        for i in 0..self.pending.len() {
            if let Some(message) = self.pending[i] {
                match message.step().cmp(&k) {
                    std::cmp::Ordering::Less => self.pending[i] = None,
                    std::cmp::Ordering::Equal => {
                        self.slots[i] = Some(message);
                        self.pending[i] = None;
                    }
                    std::cmp::Ordering::Greater if self.repeats => {}
                    std::cmp::Ordering::Greater => return Err(self.skipped(i, k, message).into()),
                }
            }
        }

        let mut clock = WaitClock::new();
        let mut next_liveness_check = LIVENESS_PERIOD;
        while self.poll(feed, k)? > 0 {
            let waited = clock.waited();
            if waited >= deadline {
                return Err(ExchangeError::Timeout {
                    segment: self.segment,
                    step: k,
                    waited_for: self.missing_sources(),
                    waited,
                }
                .into());
            }
            if waited >= next_liveness_check {
                for (m, slot) in self.missing.iter_mut().zip(&self.slots) {
                    *m = slot.is_none();
                }
                feed.check_liveness(k, &self.missing)?;
                next_liveness_check = waited + LIVENESS_PERIOD;
            }
            feed.wait(WAIT_SLICE.min(deadline - waited))?;
        }

        self.out.clear();
        self.out.extend(self.slots.iter().flatten());
        Ok(&self.out)
    }

    /// The newest message of every source that has arrived, whatever its step: what a
    /// free-running segment uses (`crawler run --clock wall`). Every queued message is
    /// taken and the last one kept; a source keeps the message it had when nothing newer
    /// came. Waits (bounded by `deadline`, counted as in [`recv_step`](Self::recv_step))
    /// only until every source has sent something at all.
    pub fn newest<F: Feed<T>>(
        &mut self,
        feed: &mut F,
        k: u64,
        deadline: Duration,
    ) -> Result<&[T], F::Error> {
        let mut clock = WaitClock::new();
        loop {
            for i in 0..self.sources.len() {
                if let Some(message) = self.pending[i].take() {
                    self.slots[i] = Some(message);
                }
                while let Some(message) = feed.try_recv(i)? {
                    self.slots[i] = Some(message);
                }
            }
            if self.slots.iter().all(Option::is_some) {
                break;
            }
            let waited = clock.waited();
            if waited >= deadline {
                return Err(ExchangeError::Timeout {
                    segment: self.segment,
                    step: k,
                    waited_for: self.missing_sources(),
                    waited,
                }
                .into());
            }
            feed.wait(WAIT_SLICE.min(deadline - waited))?;
        }
        self.out.clear();
        self.out.extend(self.slots.iter().flatten());
        Ok(&self.out)
    }

    /// Receives from every source still missing its step-`k` message; returns how many are
    /// still missing.
    fn poll<F: Feed<T>>(&mut self, feed: &mut F, k: u64) -> Result<usize, F::Error> {
        let mut missing = 0;
        for i in 0..self.sources.len() {
            if self.slots[i].is_some() {
                continue;
            }
            while let Some(message) = feed.try_recv(i)? {
                match message.step().cmp(&k) {
                    std::cmp::Ordering::Less => continue,
                    std::cmp::Ordering::Equal => {
                        self.slots[i] = Some(message);
                        break;
                    }
                    std::cmp::Ordering::Greater => {
                        self.pending[i] = Some(message);
                        if self.repeats {
                            // Step k may still come (again): read on.
                            continue;
                        }
                        return Err(self.skipped(i, k, message).into());
                    }
                }
            }
            if self.slots[i].is_none() {
                missing += 1;
            }
        }
        Ok(missing)
    }

    fn skipped(&self, i: usize, k: u64, message: T) -> ExchangeError {
        ExchangeError::StepSkipped {
            segment: self.segment,
            source_segment: self.sources[i],
            step: k,
            found: message.step(),
        }
    }

    fn missing_sources(&self) -> Vec<u32> {
        self.sources
            .iter()
            .zip(&self.slots)
            .filter(|(_, slot)| slot.is_none())
            .map(|(source, _)| *source)
            .collect()
    }
}

/// Time spent waiting, counted pass by pass with at most [`MAX_TICK`] a pass, so the time
/// a process spends stopped does not count against its deadlines.
#[derive(Debug, Clone, Copy)]
pub struct WaitClock {
    last: Instant,
    waited: Duration,
}

impl Default for WaitClock {
    fn default() -> Self {
        Self::new()
    }
}

impl WaitClock {
    /// A clock at zero.
    pub fn new() -> Self {
        WaitClock {
            last: Instant::now(),
            waited: Duration::ZERO,
        }
    }

    /// Count the time since the previous call (at most [`MAX_TICK`]) and return the total.
    pub fn waited(&mut self) -> Duration {
        let now = Instant::now();
        self.waited += (now - self.last).min(MAX_TICK);
        self.last = now;
        self.waited
    }

    /// Back to zero.
    pub fn reset(&mut self) {
        *self = Self::new();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    #[derive(Clone, Copy, Debug, PartialEq)]
    struct M(u64);
    impl Stepped for M {
        fn step(&self) -> u64 {
            self.0
        }
    }

    /// Queues filled by the test; `dead` makes the liveness check fail.
    struct Queues {
        q: Vec<VecDeque<M>>,
        waits: usize,
        checks: usize,
        dead: bool,
    }

    impl Feed<M> for Queues {
        type Error = ExchangeError;
        fn try_recv(&mut self, i: usize) -> Result<Option<M>, ExchangeError> {
            Ok(self.q[i].pop_front())
        }
        fn wait(&mut self, slice: Duration) -> Result<(), ExchangeError> {
            self.waits += 1;
            std::thread::sleep(slice.min(Duration::from_millis(1)));
            Ok(())
        }
        fn check_liveness(&mut self, k: u64, missing: &[bool]) -> Result<(), ExchangeError> {
            self.checks += 1;
            if self.dead {
                return Err(ExchangeError::PeerGone {
                    segment: 9,
                    step: k,
                    sources: (0..missing.len() as u32)
                        .filter(|&i| missing[i as usize])
                        .collect(),
                });
            }
            Ok(())
        }
    }

    fn queues(q: Vec<Vec<u64>>) -> Queues {
        Queues {
            q: q.into_iter()
                .map(|v| v.into_iter().map(M).collect())
                .collect(),
            waits: 0,
            checks: 0,
            dead: false,
        }
    }

    #[test]
    fn takes_step_k_of_every_source_in_order_and_keeps_later_ones_queued() {
        let mut m = StepMatcher::new(9, &[1, 2]);
        let mut f = queues(vec![vec![0, 1, 2], vec![1, 2]]);
        // Step 0 of source 2 is missing: older messages are dropped, the later one seen
        // first is reported as a skip.
        assert_eq!(
            m.recv_step(&mut f, 1, Duration::from_secs(1)),
            Ok(&[M(1), M(1)][..])
        );
        assert_eq!(
            m.recv_step(&mut f, 2, Duration::from_secs(1)),
            Ok(&[M(2), M(2)][..])
        );
        assert_eq!(f.waits, 0);
    }

    #[test]
    fn newest_takes_the_last_arrived_of_any_step_and_keeps_it_when_nothing_comes() {
        let mut m = StepMatcher::new(9, &[1, 2]);
        // Source 2 is ahead: its step 5 is taken at step 3 too.
        let mut f = queues(vec![vec![0, 1, 2], vec![4, 5]]);
        assert_eq!(
            m.newest(&mut f, 3, Duration::from_secs(1)),
            Ok(&[M(2), M(5)][..])
        );
        // Nothing new: the same messages again, without waiting.
        assert_eq!(
            m.newest(&mut f, 4, Duration::from_secs(1)),
            Ok(&[M(2), M(5)][..])
        );
        assert_eq!(f.waits, 0);
        f.q[0].push_back(M(3));
        assert_eq!(
            m.newest(&mut f, 5, Duration::from_secs(1)),
            Ok(&[M(3), M(5)][..])
        );
        // A source that never sent anything is waited for, then a timeout names it.
        let mut m = StepMatcher::new(9, &[1, 7]);
        let mut f = queues(vec![vec![0], vec![]]);
        match m.newest(&mut f, 0, Duration::from_millis(20)) {
            Err(ExchangeError::Timeout { waited_for, .. }) => assert_eq!(waited_for, vec![7]),
            other => panic!("{other:?}"),
        }
        assert!(f.waits > 0);
    }

    #[test]
    fn a_later_step_while_k_is_missing_is_a_skip_and_is_kept() {
        let mut m = StepMatcher::new(9, &[4]);
        let mut f = queues(vec![vec![3]]);
        assert_eq!(
            m.recv_step(&mut f, 2, Duration::from_secs(1)),
            Err(ExchangeError::StepSkipped {
                segment: 9,
                source_segment: 4,
                step: 2,
                found: 3
            })
        );
        // The step-3 message was kept for the next call.
        assert_eq!(
            m.recv_step(&mut f, 3, Duration::from_secs(1)),
            Ok(&[M(3)][..])
        );
    }

    #[test]
    fn tolerating_repeats_a_later_step_before_the_one_needed_is_kept_not_a_skip() {
        // Source 7 sends 5 (an old repeat), then 3, 4, 5 again: what a receiver restarted
        // at step 3 may see across hosts.
        let sent = || queues(vec![vec![5, 3, 4, 5, 6]]);
        let mut strict = StepMatcher::<M>::new(1, &[7]);
        assert!(matches!(
            strict.recv_step(&mut sent(), 3, Duration::from_millis(50)),
            Err(ExchangeError::StepSkipped { found: 5, .. })
        ));
        let mut q = sent();
        let mut m = StepMatcher::<M>::new(1, &[7]);
        m.tolerate_repeats();
        for k in 3..=6 {
            let got = m.recv_step(&mut q, k, Duration::from_millis(50)).unwrap();
            assert_eq!(got.iter().map(|g| g.step()).collect::<Vec<_>>(), [k]);
        }
        // A step that never comes is still a timeout.
        assert!(matches!(
            m.recv_step(&mut q, 7, Duration::from_millis(30)),
            Err(ExchangeError::Timeout { .. })
        ));
    }

    #[test]
    fn a_missing_message_times_out_naming_the_source_and_liveness_runs_while_waiting() {
        let mut m = StepMatcher::new(9, &[1, 2]);
        let mut f = queues(vec![vec![0], vec![]]);
        match m.recv_step(&mut f, 0, Duration::from_millis(450)) {
            Err(ExchangeError::Timeout {
                segment: 9,
                step: 0,
                waited_for,
                ..
            }) => assert_eq!(waited_for, vec![2]),
            other => panic!("{other:?}"),
        }
        assert!(f.checks >= 2, "{} liveness checks", f.checks);
        f.dead = true;
        f.q[0].push_back(M(1));
        assert_eq!(
            m.recv_step(&mut f, 1, Duration::from_secs(5)),
            Err(ExchangeError::PeerGone {
                segment: 9,
                step: 1,
                sources: vec![1]
            })
        );
    }
}

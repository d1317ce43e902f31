//! Ctrl-C and SIGTERM: a graceful stop of `simulate`, `run` and `sweep`.
//!
//! [`install`] makes the first SIGINT or SIGTERM only set a flag, which the runners poll
//! (the coupled solver after every step, the lockstep schemes every communication step,
//! a sweep before every point): they stop where they are, the command writes what was
//! computed marked `complete: false`, and the process exits with `128 + signal` (130 for
//! SIGINT, 143 for SIGTERM). A second signal of either kind ends the process at once with
//! the default action, for when a graceful stop is not wanted.
//!
//! Only the commands that poll the flag install the handlers: everywhere else Ctrl-C keeps
//! its default meaning.

use std::fmt;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

use signal_hook::consts::{SIGINT, SIGTERM};

/// The signal that asked for the stop (0: none).
fn flag() -> &'static Arc<AtomicUsize> {
    static FLAG: OnceLock<Arc<AtomicUsize>> = OnceLock::new();
    FLAG.get_or_init(|| Arc::new(AtomicUsize::new(0)))
}

/// Set by the first signal: arms the default action for the next one.
fn armed() -> &'static Arc<AtomicBool> {
    static ARMED: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    ARMED.get_or_init(|| Arc::new(AtomicBool::new(false)))
}

/// A termination signal that asked the process to stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Signal {
    /// Ctrl-C.
    Interrupt,
    /// `kill` (SIGTERM).
    Terminate,
}

impl Signal {
    /// The signal number.
    pub fn number(self) -> i32 {
        match self {
            Signal::Interrupt => SIGINT,
            Signal::Terminate => SIGTERM,
        }
    }

    /// The conventional exit code of a process stopped by this signal: `128 + number`.
    pub fn exit_code(self) -> u8 {
        (128 + self.number()) as u8
    }
}

impl fmt::Display for Signal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Signal::Interrupt => "SIGINT",
            Signal::Terminate => "SIGTERM",
        })
    }
}

/// Catch SIGINT and SIGTERM from now on: the first sets the flag, a second one (of either
/// kind) terminates with the default action.
pub fn install() -> std::io::Result<()> {
    for sig in [SIGINT, SIGTERM] {
        // Registered first, so it sees the flag as it was before this delivery: it acts
        // only on a signal that arrives when the flag is already set.
        signal_hook::flag::register_conditional_default(sig, Arc::clone(armed()))?;
        signal_hook::flag::register(sig, Arc::clone(armed()))?;
        signal_hook::flag::register_usize(sig, Arc::clone(flag()), sig as usize)?;
    }
    Ok(())
}

/// The stop request, if a signal arrived (cheap: one relaxed atomic load).
pub fn requested() -> Option<Signal> {
    match flag().load(Ordering::Relaxed) as i32 {
        0 => None,
        s if s == SIGINT => Some(Signal::Interrupt),
        _ => Some(Signal::Terminate),
    }
}

/// Ask for a stop as if `signal` had arrived (tests of the runners' stop paths).
pub fn request(signal: Signal) {
    armed().store(true, Ordering::Relaxed);
    flag().store(signal.number() as usize, Ordering::Relaxed);
}

/// The message a stopped runner records as its failure.
pub fn stopped_by(signal: Signal) -> String {
    format!("interrupted by {signal}")
}

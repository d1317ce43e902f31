//! The `crawler` command line (clap derive; the doc comments are the help text).

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::command::{self, CommandError};

/// Soft robotic crawlers driven by excitable (FitzHugh-Nagumo) controllers.
///
/// After "Excitable crawling" (Arbelaiz, Franci, Leonard, Sepulchre, Bamieh).
#[derive(Debug, Parser)]
#[command(name = "crawler", version)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Integrate a topology in this process and write summary.json, trajectory.csv and
    /// events.csv.
    Simulate(command::simulate::Args),
    /// Run the lockstep scheme with one OS process per segment (shared memory)
    /// and write the same outputs as simulate.
    Run(command::run::Args),
    /// One segment process of a run (started by `crawler run`).
    #[command(hide = true)]
    Segment(command::run::SegmentArgs),
    /// One participant of the bare transport benchmark (started by `crawler bench`).
    #[command(hide = true)]
    Baseline(command::run::BaselineArgs),
    /// The echo side of `crawler bench latency`.
    #[command(hide = true)]
    LatencyPeer(crate::bench::latency::PeerArgs),
    /// The agent of a multi-host run: listens on a zenoh endpoint and runs the segments
    /// that `crawler run --hosts` places on this machine (cargo feature `hosts`).
    #[cfg(feature = "hosts")]
    Host(command::host::Args),
    /// Run a parameter sweep in parallel; write sweep.csv and sweep.json.
    Sweep(command::sweep::Args),
    /// Follow equilibria and periodic orbits in one parameter (continuation); locate
    /// folds, Hopf points and the onset of oscillation; write continuation.json, .csv and
    /// a figure.
    Continue(command::continuation::Args),
    /// The phase response curve of the topology's periodic orbit (adjoint and direct);
    /// write prc.json, prc.csv and a figure.
    Prc(command::prc::Args),
    /// The weak-coupling phase model of a chain's edges: the locked lags it predicts
    /// against the lags simulated at each edge scale; write phase_model.json, .csv and a
    /// figure.
    PhaseModel(command::phase_model::Args),
    /// Draw SVG figures of an output directory (run or sweep) into DIR/figures.
    Plot(command::plot::Args),
    /// Write DIR/view.html: one self-contained page that animates the crawler of a run
    /// (body, traces and kymograph; play, pause, scrub, speed).
    View(command::view::Args),
    /// Check topology files; print every problem with its location.
    Validate(command::validate::Args),
    /// Convert the [dimensional] table of a file to the eight dimensionless groups.
    Groups(command::groups::Args),
    /// Run a benchmark and print its figures.
    Bench(command::bench::Args),
}

/// Parse the command line, run the command, print errors, and return the exit code:
/// 0 success, 1 the run failed, 2 usage or configuration error, 130 / 143 interrupted
/// by SIGINT / SIGTERM (outputs written, marked incomplete).
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    if !matches!(
        cli.command,
        Command::Segment(_) | Command::Baseline(_) | Command::LatencyPeer(_)
    ) && !is_agent(&cli.command)
    {
        // Like every Unix filter: end quietly when the reader of stdout goes away
        // (`crawler ... | head`) instead of panicking in `println!` (Rust ignores SIGPIPE
        // by default). Outputs are written before anything is printed. The processes a
        // run starts keep SIGPIPE ignored, so a vanished peer is an error they report; so
        // does a multi-host run's coordinator while its zenoh session is open
        // (`remote::Remote::connect` to `remote::sessions_closed`).
        // SAFETY: setting a signal's disposition to the default action before any thread
        // is started has no preconditions.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    let result = match cli.command {
        Command::Simulate(a) => command::simulate::run(a),
        Command::Run(a) => command::run::run(a),
        Command::Segment(a) => command::run::segment(a),
        Command::Baseline(a) => command::run::baseline(a),
        Command::LatencyPeer(a) => crate::bench::latency::peer(a).map_err(command::failed),
        Command::Validate(a) => command::validate::run(a),
        Command::Sweep(a) => command::sweep::run(a),
        Command::Continue(a) => command::continuation::run(a),
        Command::Prc(a) => command::prc::run(a),
        Command::PhaseModel(a) => command::phase_model::run(a),
        Command::Plot(a) => command::plot::run(a),
        Command::View(a) => command::view::run(a),
        Command::Groups(a) => command::groups::run(a),
        Command::Bench(a) => command::bench::run(a),
        #[cfg(feature = "hosts")]
        Command::Host(a) => command::host::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let code = match &e {
                CommandError::Config(_) => 2,
                // A run stopped by Ctrl-C / SIGTERM exits as the shell expects: 128 + signal.
                CommandError::Failed(_) => {
                    crate::interrupt::requested().map_or(1, |s| s.exit_code())
                }
            };
            eprintln!("{}", command::error_chain(e.inner()));
            ExitCode::from(code)
        }
    }
}

/// Whether the command is `crawler host` (which, like a run's coordinator, starts segment
/// processes and keeps SIGPIPE ignored for them).
fn is_agent(command: &Command) -> bool {
    #[cfg(feature = "hosts")]
    if matches!(command, Command::Host(_)) {
        return true;
    }
    let _ = command;
    false
}

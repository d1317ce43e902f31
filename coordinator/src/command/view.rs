//! `crawler view DIR`: DIR/view.html, the animated crawler of a run directory.

use std::path::PathBuf;

use super::{config, CommandError};
use crate::plot;

/// Arguments of `crawler view`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// An output directory of simulate or run.
    dir: PathBuf,
    /// The strain kymograph's time window `T0:T1` (default: the last four periods, or the
    /// whole run when it has no period).
    #[arg(long, value_name = "T0:T1", value_parser = super::plot::window)]
    window: Option<(f64, f64)>,
}

/// Write the page and say what it holds.
pub fn run(args: Args) -> Result<(), CommandError> {
    let view = plot::view_dir(&args.dir, args.window).map_err(config)?;
    println!("{}", view.path.display());
    let every = match view.stride {
        1 => "every sample".to_string(),
        2 => "every second sample".to_string(),
        3 => "every third sample".to_string(),
        k => format!("one sample in {k}"),
    };
    println!(
        "{} frames: {every} of trajectory.csv's {} (at most {} frames a page)",
        view.frames,
        view.samples,
        plot::MAX_FRAMES
    );
    Ok(())
}

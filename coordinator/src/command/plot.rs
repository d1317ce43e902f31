//! `crawler plot DIR`: SVG figures of a run or sweep output directory (into DIR/figures).

use std::path::PathBuf;

use super::{config, CommandError};
use crate::plot;

/// Arguments of `crawler plot`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// An output directory of simulate, run or sweep.
    dir: PathBuf,
}

/// Draw and list the figures.
pub fn run(args: Args) -> Result<(), CommandError> {
    let files = plot::plot_dir(&args.dir).map_err(config)?;
    for f in &files {
        println!("{}", f.display());
    }
    Ok(())
}

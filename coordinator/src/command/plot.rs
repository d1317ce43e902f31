//! `crawler plot DIR`: SVG figures of a run or sweep output directory (into DIR/figures).

use std::path::PathBuf;

use super::{config, CommandError};
use crate::plot;

/// Arguments of `crawler plot`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// An output directory of simulate, run or sweep.
    dir: PathBuf,
    /// The strain kymograph's time window `T0:T1` (default: the last four periods, or the
    /// whole run when it has no period).
    #[arg(long, value_name = "T0:T1", value_parser = window)]
    window: Option<(f64, f64)>,
}

/// `T0:T1`, two finite numbers.
pub(super) fn window(text: &str) -> Result<(f64, f64), String> {
    let (a, b) = text
        .split_once(':')
        .ok_or_else(|| format!("expected T0:T1, found {text:?}"))?;
    let num = |x: &str| match x.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!(
            "expected T0:T1 of two finite numbers, found {text:?}"
        )),
    };
    Ok((num(a)?, num(b)?))
}

/// Draw and list the figures.
pub fn run(args: Args) -> Result<(), CommandError> {
    let files = plot::plot_dir_with(&args.dir, args.window).map_err(config)?;
    for f in &files {
        println!("{}", f.display());
    }
    Ok(())
}

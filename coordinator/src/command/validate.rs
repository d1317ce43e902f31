//! `crawler validate TOPOLOGY...`: parse and check files, print every problem located.

use std::path::PathBuf;

use super::{config, error_chain, CommandError};
use crate::topology;

/// Arguments of `crawler validate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Topology files to check.
    #[arg(required = true)]
    files: Vec<PathBuf>,
}

/// Check every file; exit code 2 when any is invalid.
pub fn run(args: Args) -> Result<(), CommandError> {
    let mut bad = 0;
    for f in &args.files {
        match topology::load(f) {
            Ok(t) => println!(
                "ok: {} ({}: {} segment{}, {} edge{}, {} stimul{}, t_end {})",
                f.display(),
                t.name(),
                t.segments(),
                if t.segments() == 1 { "" } else { "s" },
                t.edges().len(),
                if t.edges().len() == 1 { "" } else { "s" },
                t.stimuli().len(),
                if t.stimuli().len() == 1 { "us" } else { "i" },
                t.time().t_end
            ),
            Err(e) => {
                bad += 1;
                eprintln!("{}", error_chain(&anyhow::Error::new(e)));
            }
        }
    }
    if bad > 0 {
        return Err(config(anyhow::anyhow!(
            "{bad} of {} file{} invalid",
            args.files.len(),
            if args.files.len() == 1 { "" } else { "s" }
        )));
    }
    Ok(())
}

//! `crawler bench all`: every benchmark but soak in one run; writes `bench.json` and the
//! Markdown tables of BENCHMARKS.md into `--out`.

use std::path::PathBuf;

use super::exe;
use crate::bench;
use crate::command::{check_out_dir, config, failed, CommandError};

/// Arguments of `crawler bench all`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Also print the JSON object on stdout (instead of the tables).
    #[arg(long)]
    json: bool,
    /// Output directory (a directory or not existing yet).
    #[arg(long, default_value = "out/bench")]
    out: PathBuf,
    /// Short runs (CI smoke mode).
    #[arg(long)]
    smoke: bool,
    /// Directory of the chain topologies of `wave`.
    #[arg(long, default_value = "topologies")]
    topologies: PathBuf,
}

/// Check, run, write, print.
pub fn run(args: Args) -> Result<(), CommandError> {
    check_out_dir("--out", &args.out)?;
    let chains = bench::wave::bundled_chains(&args.topologies).map_err(config)?;
    let exe = exe()?;
    let r = bench::all::run(&exe, &chains, args.smoke).map_err(failed)?;
    let md = bench::all::markdown(&r);
    let json = serde_json::to_string_pretty(&r).expect("plain data serialises");
    std::fs::create_dir_all(&args.out)
        .and_then(|_| std::fs::write(args.out.join("bench.json"), &json))
        .and_then(|_| std::fs::write(args.out.join("BENCHMARKS.md"), &md))
        .map_err(|e| failed(anyhow::Error::new(e)))?;
    if args.json {
        println!("{json}");
    } else {
        print!("{md}");
        println!("wrote {}/{{bench.json,BENCHMARKS.md}}", args.out.display());
    }
    Ok(())
}

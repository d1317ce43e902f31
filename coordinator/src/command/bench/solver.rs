//! `crawler bench solver`: the coupled solver on the paper case (or segment 1 of a
//! topology), optionally with a work-precision sweep and chains.

use std::path::PathBuf;

use super::{check_sizes, print};
use crate::bench;
use crate::command::{config, failed, CommandError};
use crate::topology;

/// Arguments of `crawler bench solver`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Topology whose segment-1 parameters, initial voltage and tolerances are used
    /// (default: the paper's Fig. 2 case at rtol 1e-6, atol 1e-9).
    #[arg(long)]
    topology: Option<PathBuf>,
    /// Also sweep the tolerances of both Rosenbrock methods (work-precision table).
    #[arg(long)]
    sweep: bool,
    /// Also solve chains of these sizes, each 1 to 4096 (e.g. 8,64).
    #[arg(long, value_delimiter = ',')]
    chains: Vec<usize>,
}

/// Check, run, print.
pub fn run(args: Args) -> Result<(), CommandError> {
    check_sizes("--chains", &args.chains)?;
    let (params, v0, rtol, atol, method) = match &args.topology {
        Some(p) => {
            let t = topology::load(p).map_err(config)?;
            (
                t.params()[0],
                t.v0()[0],
                t.solver().rtol,
                t.solver().atol,
                t.solver().method.tableau(),
            )
        }
        None => (
            segment::model::Params::PAPER_FIG2,
            2.0,
            1e-6,
            1e-9,
            &segment::solver::RODAS4,
        ),
    };
    let mut r = bench::solver::run(&params, v0, method, rtol, atol, args.sweep).map_err(|e| {
        let what = args
            .topology
            .as_ref()
            .map_or("the paper case".to_string(), |p| {
                format!("segment 1 of {}", p.display())
            });
        failed(e.context(format!("bench solver: {what}")))
    })?;
    r.chains = bench::solver::chains(&args.chains);
    print(args.json, &r, || bench::solver::table(&r));
    Ok(())
}

//! `crawler bench schemes`: the coupled solver and the co-simulation schemes side by side,
//! and their work-precision, on chosen topologies.

use std::path::{Path, PathBuf};

use super::{bad, check_t_end, exe, print};
use crate::bench::{self, schemes};
use crate::command::{config, failed, CommandError};
use crate::topology::{self, Topology};

/// Arguments of `crawler bench schemes`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print one JSON object on stdout (instead of the tables).
    #[arg(long)]
    json: bool,
    /// The topologies: a bundled name (looked up as NAME.toml in --topologies-dir) or a
    /// path to a topology file.
    #[arg(long, value_delimiter = ',', default_values_t = schemes::TOPOLOGIES.map(String::from))]
    topologies: Vec<String>,
    /// Directory of the bundled topologies.
    #[arg(long, default_value = "topologies")]
    topologies_dir: PathBuf,
    /// Integrated time of every run: positive, a whole number of every window (0.4, 0.2,
    /// 0.1, 0.05) and at least every step h.
    #[arg(long, default_value_t = schemes::T_END)]
    t_end: f64,
    /// Timed runs of each measurement (the median is reported), 1 to 100.
    #[arg(long, default_value_t = schemes::REPEAT)]
    repeat: usize,
    /// Also write the work-precision figure (SVG) to this file.
    #[arg(long)]
    figure: Option<PathBuf>,
    /// Also write the Markdown tables to this file.
    #[arg(long)]
    markdown: Option<PathBuf>,
}

/// `entry` of `--topologies`: a path when it names a file or looks like one (has a `/` or
/// ends in `.toml`), else the bundled `DIR/entry.toml`.
pub fn resolve(entry: &str, dir: &Path) -> PathBuf {
    let p = Path::new(entry);
    if p.is_file() || entry.contains('/') || entry.ends_with(".toml") {
        p.to_path_buf()
    } else {
        dir.join(format!("{entry}.toml"))
    }
}

/// A file the command will write: not a directory, in a directory that exists.
pub fn check_out_file(flag: &str, path: &Path) -> Result<(), CommandError> {
    if path.is_dir() {
        return Err(bad(
            flag,
            format!("{} is a directory, not a file", path.display()),
        ));
    }
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
    if let Some(d) = parent.filter(|d| !d.is_dir()) {
        return Err(bad(
            flag,
            format!("the directory {} does not exist", d.display()),
        ));
    }
    Ok(())
}

/// `--repeat` is in `1..=MAX_REPEAT`.
pub fn check_repeat(repeat: usize) -> Result<(), CommandError> {
    let most = schemes::MAX_REPEAT;
    if !(1..=most).contains(&repeat) {
        return Err(bad(
            "--repeat",
            format!("must be in 1..={most}, found {repeat}"),
        ));
    }
    Ok(())
}

/// Load every `--topologies` entry and check every run the benchmark would make.
fn topologies(args: &Args) -> Result<Vec<Topology>, CommandError> {
    if args.topologies.iter().all(|t| t.trim().is_empty()) {
        return Err(bad("--topologies", "no topology given".into()));
    }
    let mut out = Vec::new();
    for entry in &args.topologies {
        let path = resolve(entry.trim(), &args.topologies_dir);
        let t = topology::load(&path)
            .map_err(|e| config(anyhow::Error::new(e).context(format!("--topologies {entry}"))))?;
        out.push(t);
    }
    Ok(out)
}

/// Write the report's figure and Markdown where the flags say.
pub fn write_outputs(
    r: &schemes::Report,
    figure: Option<&Path>,
    markdown: Option<&Path>,
) -> Result<(), CommandError> {
    if let Some(f) = figure {
        schemes::figure(r, f).map_err(failed)?;
    }
    if let Some(m) = markdown {
        std::fs::write(m, schemes::markdown(r)).map_err(|e| {
            failed(anyhow::Error::new(e).context(format!("cannot write {}", m.display())))
        })?;
    }
    Ok(())
}

/// Check, run, write, print.
pub fn run(args: Args) -> Result<(), CommandError> {
    check_t_end(Some(args.t_end))?;
    check_repeat(args.repeat)?;
    for (flag, f) in [("--figure", &args.figure), ("--markdown", &args.markdown)] {
        if let Some(f) = f {
            check_out_file(flag, f)?;
        }
    }
    let topos = topologies(&args)?;
    schemes::check(&topos, args.t_end)
        .map_err(|e| config(e.context("bench schemes: a run would be an invalid topology")))?;
    let exe = exe()?;
    let r = bench::schemes::run(&topos, args.t_end, args.repeat, &exe).map_err(failed)?;
    write_outputs(&r, args.figure.as_deref(), args.markdown.as_deref())?;
    print(args.json, &r, || bench::schemes::table(&r));
    Ok(())
}

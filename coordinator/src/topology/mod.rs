//! Topology files: the TOML description of a crawler (docs/interface.md, "Topology file
//! (TOML)").
//!
//! A chain of `N` segments (ids `1..=N`, tail to head), each with the eight dimensionless
//! groups of the paper's Table 1 ("Excitable crawling", Arbelaiz, Franci, Leonard, Sepulchre,
//! Bamieh), CPG coupling edges, external current pulses, and the time and solver settings.
//!
//! Reading happens in two stages:
//!
//! 1. A strict raw serde type (`deny_unknown_fields` on every table, [`raw`]) parsed by the
//!    `toml` crate. Syntax errors, wrong types, unknown keys, unknown signal or method
//!    names and missing required keys stop here, with toml's own line/column message and
//!    snippet ([`TopologyError::Parse`]).
//! 2. One validation pass ([`check`]) into the checked [`Topology`]. It collects *every*
//!    problem of the file, each naming its item (`edge 3`, `stimulus 2`, `[time] t_end`)
//!    and, from the [`toml::Spanned`] byte spans, its line and column
//!    ([`TopologyError::Invalid`]).
//!
//! The rules are written once ([`rules`]): the file checker adds the location of a
//! problem, [`Draft::problems`] (topologies changed in code) the item's name.
//!
//! Parameters of segment `i` are built in layers: [`Params::PAPER_FIG2`], then `[params]`
//! (or the groups derived from `[dimensional]` by [`Dimensional::to_groups`]), then the
//! `[[segment]]` entry with `id = i`, if any.
//!
//! [`Params::PAPER_FIG2`]: segment::model::Params::PAPER_FIG2
//! [`Dimensional::to_groups`]: segment::model::Dimensional::to_groups

use std::path::Path;

mod check;
mod checked;
mod error;
mod raw;
mod rules;

#[cfg(test)]
mod tests;

pub use checked::{
    CosimScheme, DimensionalSpec, Draft, Method, OverlapSpec, SolverSpec, TimeSpec, Topology,
};
pub use error::{Problem, TopologyError};

pub(crate) use error::line_col;
pub(crate) use raw::{Table, Tables};

use check::Checker;
use raw::RawTopology;

/// The largest number of segments a topology may declare.
pub const MAX_SEGMENTS: usize = 4096;

/// The `source` of a topology parsed from a string without a file.
pub const STRING_SOURCE: &str = "<string>";

/// The `name` of a topology parsed from a string without a `name` key.
pub const STRING_NAME: &str = "topology";

/// Read, parse and validate the topology file at `path`.
///
/// `source` is `path` as given; `name` defaults to the file stem.
pub fn load(path: &Path) -> Result<Topology, TopologyError> {
    let text = read(path)?;
    check(&text, &path.display().to_string(), &default_name(path))
}

/// Parse and validate a topology given as text; `source` names it in errors (a path, or
/// [`STRING_SOURCE`]). `name` defaults to [`STRING_NAME`].
pub fn parse(text: &str, source: &str) -> Result<Topology, TopologyError> {
    check(text, source, STRING_NAME)
}

/// The `[dimensional]` table of the file at `path`, converted to groups and scales (for
/// `crawler groups FILE`).
///
/// The whole file is parsed strictly (syntax, types, unknown keys), so a full topology
/// works as well as a file holding only `[dimensional]`; `segments` is not required and
/// the other tables are not validated. The file must have `[dimensional]` and not also
/// `[params]`.
pub fn load_dimensional(path: &Path) -> Result<DimensionalSpec, TopologyError> {
    let text = read(path)?;
    parse_dimensional(&text, &path.display().to_string())
}

/// [`load_dimensional`] for text; `source` names it in errors.
pub fn parse_dimensional(text: &str, source: &str) -> Result<DimensionalSpec, TopologyError> {
    let raw = parse_raw(text, source)?;
    let mut ck = Checker::new(text);
    ck.exclusive_params(&raw);
    let spec = match &raw.dimensional {
        Some(d) => ck.dimensional(d),
        None => {
            ck.report(
                None,
                "no [dimensional] table: give the SI values m, l0, k, b, f_max, k_v, c, alpha, \
                 beta, gamma, eps_f, nf"
                    .to_string(),
            );
            None
        }
    };
    ck.finish(source)?;
    // `finish` succeeded, so the conversion did.
    spec.ok_or_else(|| TopologyError::Invalid {
        path: source.to_string(),
        problems: vec![Problem {
            line: None,
            column: None,
            message: "[dimensional]: conversion failed".to_string(),
        }],
    })
}

fn read(path: &Path) -> Result<String, TopologyError> {
    std::fs::read_to_string(path).map_err(|error| TopologyError::Read {
        path: path.to_path_buf(),
        error,
    })
}

fn default_name(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| STRING_NAME.to_string())
}

fn parse_raw(text: &str, source: &str) -> Result<RawTopology, TopologyError> {
    toml::from_str(text).map_err(|error| TopologyError::Parse {
        path: source.to_string(),
        error,
    })
}

fn check(text: &str, source: &str, default_name: &str) -> Result<Topology, TopologyError> {
    let raw = parse_raw(text, source)?;
    let mut ck = Checker::new(text);
    let topology = ck.topology(raw, source, default_name);
    ck.finish(source)?;
    // The file checker and the re-check apply the same rules, so this finds nothing; it
    // keeps a drift between the two from ever handing out a topology that breaks one.
    topology.into_draft().check()
}

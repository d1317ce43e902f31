//! `crawler plot DIR`: SVG figures of an output directory, written into `DIR/figures/`.
//!
//! A **run** directory (`summary.json`, `trajectory.csv`, `events.csv`; docs/interface.md)
//! gives
//!
//! - `positions.svg`, `velocities.svg`: `x_j(t)`, `v_j(t)` of every mass `j = 0..N`
//!   (for N = 1 the tail `x_0` and the head `x_1`, as in Fig. 2a of the paper);
//! - `strains.svg`: `S_i(t) = x_i - x_(i-1)` with the closed-form switching strain
//!   `+-s_switch` dashed;
//! - `voltages.svg`: the relaxation oscillation `V_i(t)` with the closed-form levels
//!   `+-V_switch+` and `+-V_fold` dashed and the switch events of `events.csv` as markers at
//!   `V = 0`;
//! - `limit_cycle.svg`: the orbit in the `(S_i, V_i)` plane inside the measuring window (the
//!   last half of the run when there is none), with the singular-limit slow manifold
//!   `S = (pi_l V - pi_c V^3) / pi_s`, which the closed form fixes as
//!   `S = s_switch (3u - u^3) / 2` with `u = V / V_fold`, and its corners: the folds
//!   `(+-s_switch, +-V_fold)` and the landing points `(+-s_switch, -+V_switch+)`;
//! - for N >= 2, `kymograph.svg`: strain `S_i` over segment and time, in a diverging colour
//!   map symmetric around 0.
//!
//! A **sweep** directory (`sweep.csv`, `sweep.json`) gives, per gait measure,
//! `<metric>_vs_<key>.svg` for one swept key (or a zipped sweep, against its first key),
//! `<metric>_heatmap.svg` for a two-key grid, and for a grid of more keys the measure
//! against the first key with one coloured series per combination of the others.
//!
//! `crawler bench schemes` draws its work-precision figure with [`work_precision()`]: two
//! log-log panels, an error against rounds per segment and against wall seconds.
//!
//! Only plotters' SVG backend is used: text is emitted as `<text>` elements, so no font
//! files or system libraries are needed. Bad input gives a [`PlotError`] naming the file
//! (and the line, for CSV files); it never panics.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use thiserror::Error;

pub mod continuation;
mod draw;
mod paper;
mod run;
mod sweep;
mod view;
mod work_precision;

pub use view::{live_page, view_dir, View, LIVE_WINDOW, MAX_FRAMES};
pub use work_precision::{work_precision, Curve, CurvePoint};

/// Why the figures of a directory could not be made.
#[derive(Debug, Error)]
pub enum PlotError {
    /// `--window` does not fit the run.
    #[error("--window {0}")]
    Window(String),
    /// The directory holds neither a run's nor a sweep's output.
    #[error(
        "{} is neither a run nor a sweep output directory (no summary.json or sweep.csv)",
        dir.display()
    )]
    NotAnOutputDir {
        /// The directory as given.
        dir: PathBuf,
    },
    /// `crawler view` was given a directory without a run's summary.json.
    #[error(
        "{} is not a run output directory (no summary.json; crawler view needs a run of simulate or run)",
        dir.display()
    )]
    NotARunDir {
        /// The directory as given.
        dir: PathBuf,
    },
    /// A file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
    /// A JSON file is not valid JSON.
    #[error("{}: not valid JSON: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// serde_json's error, with its line and column.
        #[source]
        source: serde_json::Error,
    },
    /// A JSON file is valid JSON but lacks a key or has one of the wrong type.
    #[error("{}: {what}", path.display())]
    Content {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the key.
        what: String,
    },
    /// A CSV file has a bad header, a row of the wrong length or a field that does not parse.
    #[error("{}, line {line}: {what}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong, naming the column.
        what: String,
    },
    /// The figures folder or a figure could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
    /// plotters failed while drawing a figure.
    #[error("cannot draw {}: {what}", path.display())]
    Draw {
        /// The figure.
        path: PathBuf,
        /// plotters' message.
        what: String,
    },
}

/// Figures of an output directory: a run (summary.json + trajectory.csv + events.csv) or a
/// sweep (sweep.csv + sweep.json). Returns the SVG files written (into DIR/figures/).
///
/// A directory holding both a run's and a sweep's files gets the figures of both.
pub fn plot_dir(dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    plot_dir_with(dir, None)
}

/// [`plot_dir`] with the kymograph over `window` (`t0, t1`; `None`: the last four
/// periods, or the whole run when it has no period).
pub fn plot_dir_with(dir: &Path, window: Option<(f64, f64)>) -> Result<Vec<PathBuf>, PlotError> {
    let is_run = dir.join("summary.json").is_file();
    let is_sweep = dir.join("sweep.csv").is_file();
    if !is_run && !is_sweep {
        return Err(PlotError::NotAnOutputDir {
            dir: dir.to_path_buf(),
        });
    }
    // Read and check every input before writing anything.
    let run = if is_run {
        Some(run::RunInput::read(dir)?)
    } else {
        None
    };
    let sweep = if is_sweep {
        Some(sweep::SweepInput::read(dir)?)
    } else {
        None
    };
    let out = dir.join("figures");
    fs::create_dir_all(&out).map_err(|source| PlotError::Write {
        path: out.clone(),
        source,
    })?;
    let mut written = Vec::new();
    if let Some(run) = run {
        written.extend(run.plot(&out, window)?);
    }
    if let Some(sweep) = sweep {
        written.extend(sweep.plot(&out)?);
    }
    Ok(written)
}

/// A file name from a key name: every character other than an ASCII letter or digit
/// becomes `_` (`params.pi_s` -> `params_pi_s`).
pub fn sanitize(name: &str) -> String {
    name.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
}

fn read_text(path: &Path) -> Result<String, PlotError> {
    fs::read_to_string(path).map_err(|source| PlotError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// The records of a CSV file ([`crate::output::read_csv`]: the csv crate, quoted fields
/// allowed), each with the line it starts on, the header split off. Fields are trimmed
/// here (a figure needs numbers and keywords only).
struct Csv<'a> {
    path: &'a Path,
    header: Vec<String>,
    header_line: usize,
    rows: Vec<(usize, csv::StringRecord)>,
}

impl<'a> Csv<'a> {
    fn parse(path: &'a Path, text: &str) -> Result<Self, PlotError> {
        let records = crate::output::read_csv(text).map_err(|e| PlotError::Csv {
            path: path.to_path_buf(),
            line: e.position().map_or(1, |p| p.line() as usize),
            what: format!("not valid CSV: {e}"),
        })?;
        let mut records = records.into_iter();
        let Some((header_line, header)) = records.next() else {
            return Err(PlotError::Csv {
                path: path.to_path_buf(),
                line: 1,
                what: "the file is empty (expected a header row)".into(),
            });
        };
        Ok(Csv {
            path,
            header: header.iter().map(|f| f.trim().to_string()).collect(),
            header_line,
            rows: records.collect(),
        })
    }

    fn error(&self, line: usize, what: impl Into<String>) -> PlotError {
        PlotError::Csv {
            path: self.path.to_path_buf(),
            line,
            what: what.into(),
        }
    }

    /// The fields of a row, checked against the header's length.
    fn fields<'r>(
        &self,
        line: usize,
        row: &'r csv::StringRecord,
    ) -> Result<Vec<&'r str>, PlotError> {
        let fields: Vec<&str> = row.iter().map(str::trim).collect();
        if fields.len() != self.header.len() {
            return Err(self.error(
                line,
                format!(
                    "{} fields, expected {} (one per header column)",
                    fields.len(),
                    self.header.len()
                ),
            ));
        }
        Ok(fields)
    }

    /// A number in column `col`; Rust's float syntax (`NaN` and `inf` included).
    fn number(&self, line: usize, col: usize, field: &str) -> Result<f64, PlotError> {
        field.parse::<f64>().map_err(|_| {
            self.error(
                line,
                format!(
                    "column `{}`: `{field}` is not a number",
                    self.header.get(col).map_or("?", String::as_str)
                ),
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sanitize_replaces_everything_but_letters_and_digits() {
        assert_eq!(sanitize("params.pi_s"), "params_pi_s");
        assert_eq!(sanitize("edge.1.gain"), "edge_1_gain");
        assert_eq!(sanitize("a/b c"), "a_b_c");
    }

    #[test]
    fn csv_rows_are_numbered_from_the_file_start() {
        let p = Path::new("x.csv");
        let csv = Csv::parse(p, "\na,b\r\n1,2\n\n3,x\n\"4\n5\",\" y\"\n6,z\n").unwrap();
        assert_eq!(csv.header, ["a", "b"]);
        assert_eq!(csv.header_line, 2);
        let rows: Vec<(usize, Vec<&str>)> = csv
            .rows
            .iter()
            .map(|(l, r)| (*l, r.iter().collect()))
            .collect();
        // A quoted field may span lines: the next record's line number counts them.
        assert_eq!(
            rows,
            [
                (3, vec!["1", "2"]),
                (5, vec!["3", "x"]),
                (6, vec!["4\n5", " y"]),
                (8, vec!["6", "z"])
            ]
        );
        assert_eq!(csv.fields(6, &csv.rows[2].1).unwrap(), ["4\n5", "y"]);
        let e = csv.number(5, 1, "x").unwrap_err().to_string();
        assert_eq!(e, "x.csv, line 5: column `b`: `x` is not a number");
        let three = csv::StringRecord::from(vec!["1", "2", "3"]);
        let e = csv.fields(3, &three).unwrap_err().to_string();
        assert!(e.contains("line 3: 3 fields, expected 2"), "{e}");
        assert!(Csv::parse(p, "  \n").is_err());
    }
}

//! `inputs.csv`: the external inputs a run applied (docs/interface.md "The open
//! interface"), one row per input in the order they were accepted:
//!
//! ```text
//! step,steps,segment,current
//! 1200,50,1,0.8
//! ```
//!
//! `crawler run --open` writes it; `--inputs inputs.csv` (`crawler run`, `crawler
//! simulate`) adds the same pulses from the start, which reproduces the run byte for byte.
//! Currents are written in Rust's shortest round-trip form, so reading gives the very
//! values applied.

use std::fmt::Write as _;
use std::path::Path;

use segment::inputs::{ExternalInput, MAX_INPUTS};

use crate::topology::Topology;

/// The header line.
pub const HEADER: &str = "step,steps,segment,current";

/// The file's name in an output directory.
pub const FILE: &str = "inputs.csv";

/// A file that is not a valid `inputs.csv` for the topology: where and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}:{line}: {message}")]
pub struct InputsError {
    /// The file.
    pub path: String,
    /// 1-based line (0: the file as a whole).
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

/// The text of `inputs.csv` for `inputs`.
pub fn to_csv(inputs: &[ExternalInput]) -> String {
    let mut s = String::with_capacity(32 * (inputs.len() + 1));
    s.push_str(HEADER);
    s.push('\n');
    for i in inputs {
        let _ = writeln!(s, "{},{},{},{}", i.step, i.steps, i.segment, i.current);
    }
    s
}

/// Write `inputs` to `path`.
pub fn write(path: &Path, inputs: &[ExternalInput]) -> std::io::Result<()> {
    std::fs::write(path, to_csv(inputs))
}

/// Read `path` and check every input against `topo` (a segment it has, a finite current,
/// at least one step, a step before its end).
pub fn read(path: &Path, topo: &Topology) -> Result<Vec<ExternalInput>, InputsError> {
    let at = |line: usize, message: String| InputsError {
        path: path.display().to_string(),
        line,
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| at(0, format!("cannot read it: {e}")))?;
    parse(&text, topo).map_err(|(line, message)| at(line, message))
}

/// [`read`] on text: `Err((line, message))`.
pub fn parse(text: &str, topo: &Topology) -> Result<Vec<ExternalInput>, (usize, String)> {
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == HEADER => {}
        Some((_, h)) => return Err((1, format!("the header must be `{HEADER}`, found `{h}`"))),
        None => return Err((1, format!("empty file (the header `{HEADER}` is missing)"))),
    }
    let steps = crate::run::lockstep::specs(topo)[0].steps();
    let mut out = Vec::new();
    for (i, line) in lines {
        let n = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != 4 {
            return Err((
                n,
                format!("expected 4 fields ({HEADER}), found {}", fields.len()),
            ));
        }
        let int = |k: usize, name: &str| {
            fields[k].parse::<u64>().map_err(|e| {
                (
                    n,
                    format!("{name}: {:?} is not a whole number >= 0: {e}", fields[k]),
                )
            })
        };
        let input = ExternalInput {
            step: int(0, "step")?,
            steps: int(1, "steps")?,
            segment: int(2, "segment")?,
            current: fields[3]
                .parse::<f64>()
                .map_err(|e| (n, format!("current: {:?} is not a number: {e}", fields[3])))?,
        };
        input
            .check(topo.segments(), steps, 0)
            .map_err(|why| (n, why.to_string()))?;
        if out.len() == MAX_INPUTS {
            return Err((n, format!("more than {MAX_INPUTS} inputs")));
        }
        out.push(input);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain() -> Topology {
        crate::topology::parse(
            "name = \"c\"\nsegments = 2\n[time]\nt_end = 10.0\nh = 0.01\n",
            "c.toml",
        )
        .unwrap()
    }

    #[test]
    fn what_is_written_reads_back_to_the_same_bits() {
        let inputs = [
            ExternalInput {
                step: 10,
                steps: 3,
                segment: 2,
                current: 0.1 + 0.2,
            },
            ExternalInput {
                step: 0,
                steps: 999,
                segment: 1,
                current: -1e-300,
            },
        ];
        let back = parse(&to_csv(&inputs), &chain()).unwrap();
        assert_eq!(back, inputs);
        assert_eq!(back[0].current.to_bits(), (0.1f64 + 0.2).to_bits());
    }

    #[test]
    fn a_bad_file_is_refused_at_its_line() {
        let topo = chain();
        let cases = [
            ("", 1, "header"),
            ("step,segment\n", 1, "header"),
            ("step,steps,segment,current\n1,2,1\n", 2, "4 fields"),
            ("step,steps,segment,current\n-1,2,1,0.5\n", 2, "step"),
            ("step,steps,segment,current\n1,2,1,x\n", 2, "current"),
            (
                "step,steps,segment,current\n1,1,1,0\n\n5,2,3,0.5\n",
                4,
                "segment 3 does not exist",
            ),
            ("step,steps,segment,current\n1,2,1,NaN\n", 2, "not finite"),
            (
                "step,steps,segment,current\n1,0,1,1\n",
                2,
                "at least one step",
            ),
            (
                "step,steps,segment,current\n1000,1,1,1\n",
                2,
                "not before the run's end",
            ),
        ];
        for (text, line, what) in cases {
            let (l, m) = parse(text, &topo).unwrap_err();
            assert_eq!(l, line, "{text:?}: {m}");
            assert!(m.contains(what), "{text:?}: {m}");
        }
    }
}

//! One module per subcommand.

pub mod bench;
pub mod continuation;
pub mod groups;
#[cfg(feature = "hosts")]
pub mod host;
pub mod phase_model;
pub mod plot;
pub mod prc;
pub mod run;
pub mod simulate;
pub mod sweep;
pub mod sweep_merge;
pub mod sweep_outputs;
pub mod validate;
pub mod view;

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context as _;

/// A failed command, classified by exit code.
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    /// Usage or configuration error (exit code 2).
    #[error(transparent)]
    Config(anyhow::Error),
    /// The run failed (exit code 1).
    #[error(transparent)]
    Failed(anyhow::Error),
}

impl CommandError {
    /// The underlying error.
    pub fn inner(&self) -> &anyhow::Error {
        match self {
            CommandError::Config(e) | CommandError::Failed(e) => e,
        }
    }
}

/// `error: top`, then one `  caused by: ...` line per source (a cause whose text the
/// message before it already shows is not repeated).
pub fn error_chain(e: &anyhow::Error) -> String {
    let mut s = format!("error: {e}");
    let mut previous = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !previous.contains(&text) {
            let _ = write!(s, "\n  caused by: {text}");
        }
        previous = text;
    }
    s
}

/// An output directory given on the command line must be a directory or not exist yet:
/// checked before a command spends any time computing what it would write there.
pub fn check_out_dir(flag: &str, dir: &Path) -> Result<(), CommandError> {
    match std::fs::metadata(dir) {
        Ok(m) if !m.is_dir() => Err(config(anyhow::anyhow!(
            "{flag} {}: exists and is not a directory",
            dir.display()
        ))),
        _ => Ok(()),
    }
}

/// A number given by `flag` must be finite and in the open interval `(lo, hi)`;
/// `expected` says so in the message.
pub fn check_open(
    flag: &str,
    v: f64,
    (lo, hi): (f64, f64),
    expected: &str,
) -> Result<(), CommandError> {
    if v.is_finite() && v > lo && v < hi {
        Ok(())
    } else {
        Err(config(anyhow::anyhow!(
            "{flag}: must be {expected}, found {v}"
        )))
    }
}

/// Wrap a configuration error.
pub fn config(e: impl Into<anyhow::Error>) -> CommandError {
    CommandError::Config(e.into())
}

/// Wrap a run failure.
pub fn failed(e: impl Into<anyhow::Error>) -> CommandError {
    CommandError::Failed(e.into())
}

/// `--inputs FILE` (`crawler simulate`, `crawler run`): `topo` with the file's pulses
/// added, and the inputs read (none without a file). A bad file is a configuration error
/// located at its line.
pub fn replay(
    topo: crate::topology::Topology,
    file: Option<&Path>,
) -> Result<(crate::topology::Topology, Replay), CommandError> {
    let Some(path) = file else {
        return Ok((topo, Replay::default()));
    };
    let inputs = crate::inputs::read(path, &topo)
        .map_err(|e| config(anyhow::Error::new(e).context("--inputs")))?;
    let replay = Replay {
        from: Some(path.display().to_string()),
        inputs,
    };
    Ok((topo.with_inputs(&replay.inputs), replay))
}

/// The inputs a run replays from a file (`--inputs`).
#[derive(Clone, Debug, Default)]
pub struct Replay {
    /// The file.
    pub from: Option<String>,
    /// Its inputs, in order.
    pub inputs: Vec<segment::inputs::ExternalInput>,
}

impl Replay {
    /// Write `DIR/inputs.csv` (the replayed inputs, then those `applied` during the run)
    /// when there is any input or the run was `open`, and say so; summary.json's `inputs`.
    pub fn write(
        &self,
        dir: &Path,
        open: Option<crate::run::open::OpenRecord>,
    ) -> Result<Option<crate::output::InputsOut>, CommandError> {
        if self.from.is_none() && open.is_none() {
            return Ok(None);
        }
        let mut all = self.inputs.clone();
        if let Some(o) = &open {
            all.extend_from_slice(&o.applied);
        }
        let path = dir.join(crate::inputs::FILE);
        std::fs::create_dir_all(dir)
            .and_then(|()| crate::inputs::write(&path, &all))
            .with_context(|| format!("cannot write {}", path.display()))
            .map_err(failed)?;
        println!("wrote {} ({} inputs)", path.display(), all.len());
        Ok(Some(crate::output::InputsOut {
            replayed_from: self.from.clone(),
            replayed: self.inputs.len(),
            open,
        }))
    }
}

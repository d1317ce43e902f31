//! One module per subcommand.

pub mod bench;
pub mod continuation;
pub mod groups;
#[cfg(feature = "hosts")]
pub mod host;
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

//! Why a topology could not be loaded or checked: [`TopologyError`], its located
//! [`Problem`]s, and their formatting.

use std::fmt;
use std::path::PathBuf;

use serde::Serialize;
use thiserror::Error;

/// Why a topology file could not be loaded.
#[derive(Debug, Error)]
pub enum TopologyError {
    /// The file could not be read.
    #[error("{}: cannot read the topology file: {error}", path.display())]
    Read {
        /// The path as given.
        path: PathBuf,
        /// The I/O error.
        #[source]
        error: std::io::Error,
    },
    /// The file is not valid TOML, has a value of the wrong type, an unknown key, or lacks
    /// a required key of a table. toml's message (line, column, snippet) is kept intact.
    #[error("{path}: {error}")]
    Parse {
        /// The source (file path as given, or `"<string>"`).
        path: String,
        /// toml's error, with its line, column and snippet.
        #[source]
        error: toml::de::Error,
    },
    /// The file parsed but its values break the rules; every problem found is listed.
    #[error("{path}: invalid topology, {}", ProblemList(.problems))]
    Invalid {
        /// The source (file path as given, or `"<string>"`).
        path: String,
        /// Every problem of the file, in file order.
        problems: Vec<Problem>,
    },
}

impl TopologyError {
    /// The problems as one message each: every [`Problem`] (with its location, when it
    /// has one) of `Invalid`, the whole error otherwise.
    pub fn messages(&self) -> Vec<String> {
        match self {
            TopologyError::Invalid { problems, .. } => {
                problems.iter().map(Problem::to_string).collect()
            }
            other => vec![other.to_string()],
        }
    }
}

/// One validation problem, located where the file allows.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Problem {
    /// 1-based line of the offending value or item, when known.
    pub line: Option<usize>,
    /// 1-based column (in characters) of the offending value or item, when known.
    pub column: Option<usize>,
    /// What is wrong, naming the item, e.g. "edge 3: \`to\`: segment 7 does not exist
    /// (segments are 1..=4)".
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.line, self.column) {
            (Some(line), Some(column)) => write!(f, "line {line}, column {column}: ")?,
            (Some(line), None) => write!(f, "line {line}: ")?,
            _ => {}
        }
        f.write_str(&self.message)
    }
}

/// Display of a problem list: a count, then one problem per indented line.
struct ProblemList<'a>(&'a [Problem]);

impl fmt::Display for ProblemList<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.0.len();
        write!(f, "{n} problem{}:", if n == 1 { "" } else { "s" })?;
        for p in self.0 {
            write!(f, "\n  {p}")?;
        }
        Ok(())
    }
}

/// 1-based line and column (in characters) of byte `offset` of `text` (also used by the
/// sweep files' messages).
pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

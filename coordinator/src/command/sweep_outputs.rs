//! What `crawler sweep` and `crawler sweep merge` both write: sweep.json from the sweep's
//! definition and its outcome, the two files, the onset line.

use std::path::Path;

use anyhow::Context as _;

use super::{failed, CommandError};
use crate::sweep;

/// The onset found, or that there was none to refine (`refined`: refinement was asked).
pub fn print_onset(onset: Option<&sweep::Onset>, refined: bool) {
    if let Some(o) = onset {
        println!(
            "onset of oscillation in {}: between {} (no) and {} (yes), critical ~ {} ({} bisection runs; coarse bracket {:?})",
            o.key, o.not_oscillating, o.oscillating, o.critical, o.runs, o.coarse_bracket
        );
    } else if refined {
        println!("no transition between oscillating and non-oscillating points to refine");
    }
}

/// Where the wave's pattern changed, or that it did not (`refined`: refinement was asked).
pub fn print_pattern_change(change: Option<&sweep::PatternChange>, refined: bool) {
    if let Some(c) = change {
        println!(
            "pattern change in {}: {} at {}, {} at {}, critical ~ {} ({} bisection runs; coarse bracket {:?})",
            c.key, c.pattern_before, c.before, c.pattern_after, c.after, c.critical, c.runs, c.coarse_bracket
        );
    } else if refined {
        println!("no change of the wave's pattern between adjacent points to refine");
    }
}

/// The part of sweep.json that depends only on the sweep file (and the path it was given
/// by): equal in every shard of one sweep. `refine_tolerance` is the file's.
pub fn definition(s: &sweep::Sweep) -> serde_json::Value {
    serde_json::json!({
        "source": s.source,
        "base_path": s.base_path,
        "base": s.base,
        "mode": s.mode,
        "method": s.method,
        "keys": s.keys.iter().map(|k| &k.name).collect::<Vec<_>>(),
        "definition": s.keys,
        "refine_tolerance": s.refine,
        "points": s.points().len(),
    })
}

/// What a sweep's run adds to its [`definition`] in sweep.json.
pub struct Outcome<'a> {
    /// The relative width of the refinement applied (the file's or `--refine`'s).
    pub tol: Option<f64>,
    /// The onset found.
    pub onset: Option<&'a sweep::Onset>,
    /// The signal that interrupted the sweep.
    pub interrupted: Option<String>,
    /// The status of every row written.
    pub statuses: Vec<sweep::Status>,
    /// Seconds the sweep took.
    pub wall_seconds: f64,
    /// Worker threads.
    pub threads: usize,
    /// Seconds of each row's run.
    pub point_wall_seconds: Vec<f64>,
}

/// sweep.json: the [`definition`] with the [`Outcome`].
pub fn outputs_json(definition: serde_json::Value, o: &Outcome) -> serde_json::Value {
    let count = |st: sweep::Status| o.statuses.iter().filter(|&&s| s == st).count();
    let mut json = definition;
    let outcome = serde_json::json!({
        "refine_tolerance": o.tol,
        "onset": o.onset,
        "complete": o.interrupted.is_none(),
        "interrupted": o.interrupted,
        "rows_ok": count(sweep::Status::Ok),
        "rows_failed": count(sweep::Status::Failed),
        "rows_interrupted": count(sweep::Status::Interrupted),
        "rows_skipped": count(sweep::Status::Skipped),
        "wall_seconds": o.wall_seconds,
        "threads": o.threads,
        "point_wall_seconds": o.point_wall_seconds,
    });
    if let (Some(map), serde_json::Value::Object(more)) = (json.as_object_mut(), outcome) {
        map.extend(more);
    }
    json
}

/// Write `DIR/sweep.csv` and `DIR/sweep.json`.
pub fn write_outputs(dir: &Path, csv: &str, json: &serde_json::Value) -> Result<(), CommandError> {
    std::fs::create_dir_all(dir)
        .and_then(|_| std::fs::write(dir.join("sweep.csv"), csv))
        .and_then(|_| {
            std::fs::write(
                dir.join("sweep.json"),
                serde_json::to_string_pretty(json).expect("plain data serialises"),
            )
        })
        .with_context(|| format!("cannot write the sweep outputs to {}", dir.display()))
        .map_err(failed)
}

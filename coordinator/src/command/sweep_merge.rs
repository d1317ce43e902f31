//! `crawler sweep merge DIR... --out DIR [--refine]`: join the output directories of
//! `crawler sweep SWEEP.toml --shard I/N` (every I of 0..N exactly once, all of one sweep)
//! into the `sweep.csv` and `sweep.json` the unsharded sweep writes, then refine the onset
//! of oscillation on the merged rows when asked.
//!
//! The merged `sweep.csv` is the unsharded one byte for byte (a shard's rows carry their
//! index in the whole sweep). In `sweep.json` only what depends on the machines differs:
//! `wall_seconds` (the sum of the shards' and of the merge's refinement), `threads` (the
//! most of any shard); `point_wall_seconds` holds each point's time as its shard measured
//! it.

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use serde_json::Value;

use super::sweep_outputs::{definition, outputs_json, print_onset, write_outputs, Outcome};
use super::{check_out_dir, config, CommandError};
use crate::analysis::Regime;
use crate::sweep::{self, Shard, Status};

/// Arguments of `crawler sweep merge`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The shards' output directories (any order).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output directory of the merged sweep.
    #[arg(long)]
    out: PathBuf,
    /// Bisect the onset of oscillation on the merged rows, as `crawler sweep --refine`
    /// would (the file's [refine] applies without the flag). Reads the sweep file again
    /// from the path the shards recorded (`source`), which must still hold that sweep.
    #[arg(long)]
    refine: bool,
}

/// The keys of sweep.json that [`definition`] writes: equal in every shard of one sweep.
const DEFINITION_KEYS: [&str; 9] = [
    "source",
    "base_path",
    "base",
    "mode",
    "method",
    "keys",
    "definition",
    "refine_tolerance",
    "points",
];

/// One shard directory, read and checked on its own.
struct Part {
    dir: PathBuf,
    shard: Shard,
    definition: Value,
    header: Vec<String>,
    rows: Vec<Vec<String>>,
    wall_seconds: f64,
    threads: u64,
    point_wall_seconds: Vec<f64>,
}

fn not_a_shard(dir: &Path, why: impl std::fmt::Display) -> CommandError {
    config(anyhow!(
        "{} is not a shard of a sweep (the --out of `crawler sweep FILE --shard I/N`): {why}",
        dir.display()
    ))
}

/// Read `dir/sweep.json` and `dir/sweep.csv` of a shard and check them against each other.
fn read_part(dir: &Path) -> Result<Part, CommandError> {
    let read = |name: &str| {
        std::fs::read_to_string(dir.join(name))
            .map_err(|e| not_a_shard(dir, format!("cannot read {name}: {e}")))
    };
    let json: Value = serde_json::from_str(&read("sweep.json")?)
        .map_err(|e| not_a_shard(dir, format!("sweep.json: {e}")))?;
    let record = json
        .get("shard")
        .ok_or_else(|| not_a_shard(dir, "its sweep.json has no `shard` record"))?;
    let number = |v: &Value| v.as_u64().and_then(|n| usize::try_from(n).ok());
    let bad = |what: &str| not_a_shard(dir, format!("sweep.json: {what}"));
    let (index, count) = match (number(&record["index"]), number(&record["count"])) {
        (Some(i), Some(n)) => (i, n),
        _ => return Err(bad("`shard` needs whole numbers `index` and `count`")),
    };
    let shard = Shard::parse(&format!("{index}/{count}")).map_err(|e| bad(&e))?;
    let total = number(&json["points"]).ok_or_else(|| bad("no `points` count"))?;
    let points: Option<Vec<usize>> = record["points"]
        .as_array()
        .map(|a| a.iter().map(number).collect())
        .unwrap_or(None);
    if points.as_ref() != Some(&shard.points(total)) {
        return Err(bad(&format!(
            "`shard.points` is not the points p of 0..{total} with p % {count} == {index}"
        )));
    }
    if json["complete"] != Value::Bool(true) {
        return Err(config(anyhow!(
            "{}: shard {index}/{count} did not complete (complete: false in its sweep.json); \
             run it again",
            dir.display()
        )));
    }
    let mut definition = serde_json::Map::new();
    for key in DEFINITION_KEYS {
        let v = json.get(key).ok_or_else(|| bad(&format!("no `{key}`")))?;
        definition.insert(key.to_string(), v.clone());
    }
    let csv = read("sweep.csv")?;
    let records =
        crate::output::read_csv(&csv).map_err(|e| not_a_shard(dir, format!("sweep.csv: {e}")))?;
    let mut records = records
        .into_iter()
        .map(|(_, r)| r.iter().map(str::to_string).collect::<Vec<String>>());
    let header = records
        .next()
        .ok_or_else(|| not_a_shard(dir, "sweep.csv is empty"))?;
    let rows: Vec<Vec<String>> = records.collect();
    let expected = shard.points(total);
    let indices: Vec<String> = expected.iter().map(usize::to_string).collect();
    let found: Vec<&String> = rows.iter().filter_map(|r| r.first()).collect();
    if header.first().map(String::as_str) != Some("index")
        || rows.iter().any(|r| r.len() != header.len())
        || found
            .iter()
            .map(|s| s.as_str())
            .ne(indices.iter().map(String::as_str))
    {
        return Err(not_a_shard(
            dir,
            format!(
                "sweep.csv does not hold the rows {} of its sweep.json shard record",
                if indices.len() > 8 {
                    format!("{}, ... ({} rows)", indices[..8].join(", "), indices.len())
                } else {
                    indices.join(", ")
                }
            ),
        ));
    }
    // The columns the merge reads: every status one of sweep.csv's, every flag true/false.
    let column = |name: &str| header.iter().position(|c| c == name);
    let readable = match (column("status"), column("oscillating")) {
        (Some(s), Some(o)) => rows.iter().all(|r| {
            Status::from_name(&r[s]).is_some() && matches!(r[o].as_str(), "true" | "false")
        }),
        _ => false,
    };
    if !readable {
        return Err(not_a_shard(
            dir,
            "sweep.csv needs a status (ok, failed, interrupted, skipped) and an oscillating \
             (true, false) column",
        ));
    }
    let point_wall_seconds: Vec<f64> = json["point_wall_seconds"]
        .as_array()
        .and_then(|a| a.iter().map(Value::as_f64).collect())
        .filter(|v: &Vec<f64>| v.len() == rows.len())
        .ok_or_else(|| bad("`point_wall_seconds` is not one number per row"))?;
    Ok(Part {
        dir: dir.to_path_buf(),
        shard,
        definition: Value::Object(definition),
        header,
        rows,
        wall_seconds: json["wall_seconds"].as_f64().unwrap_or(0.0),
        threads: json["threads"].as_u64().unwrap_or(0),
        point_wall_seconds,
    })
}

/// The parts are the shards 0..N of one sweep, each once.
fn check_parts(parts: &[Part]) -> Result<(), CommandError> {
    let first = &parts[0];
    let name = |p: &Part| {
        format!(
            "{} (shard {}/{})",
            p.dir.display(),
            p.shard.index,
            p.shard.count
        )
    };
    for p in &parts[1..] {
        if p.shard.count != first.shard.count {
            return Err(config(anyhow!(
                "shards of different splits: {} and {}: every shard must be I/N with the same N",
                name(first),
                name(p)
            )));
        }
        if p.definition != first.definition || p.header != first.header {
            let differ: Vec<&str> = DEFINITION_KEYS
                .iter()
                .copied()
                .filter(|k| p.definition[k] != first.definition[k])
                .collect();
            return Err(config(anyhow!(
                "{} and {} are shards of different sweeps (sweep.json differs in: {}); \
                 merge the shards of one sweep file, run with the same settings",
                first.dir.display(),
                p.dir.display(),
                if differ.is_empty() {
                    "the sweep.csv header".to_string()
                } else {
                    differ.join(", ")
                }
            )));
        }
    }
    let count = first.shard.count;
    let mut seen: Vec<Option<&Part>> = vec![None; count];
    for p in parts {
        if let Some(other) = seen[p.shard.index] {
            return Err(config(anyhow!(
                "duplicate shard {}/{count}: {} and {}",
                p.shard.index,
                other.dir.display(),
                p.dir.display()
            )));
        }
        seen[p.shard.index] = Some(p);
    }
    let missing: Vec<String> = (0..count)
        .filter(|&i| seen[i].is_none())
        .map(|i| format!("{i}/{count}"))
        .collect();
    if !missing.is_empty() {
        let given: Vec<String> = parts.iter().map(name).collect();
        return Err(config(anyhow!(
            "missing shard{} {} (given: {})",
            if missing.len() > 1 { "s" } else { "" },
            if missing.len() > 8 {
                format!(
                    "{}, ... ({} in all)",
                    missing[..8].join(", "),
                    missing.len()
                )
            } else {
                missing.join(", ")
            },
            given.join(", ")
        )));
    }
    Ok(())
}

/// Merge the shards.
pub fn run(args: Args) -> Result<(), CommandError> {
    check_out_dir("--out", &args.out)?;
    let parts: Vec<Part> = args
        .dirs
        .iter()
        .map(|d| read_part(d))
        .collect::<Result<_, _>>()?;
    check_parts(&parts)?;
    let def = parts[0].definition.clone();
    let total = parts.iter().map(|p| p.rows.len()).sum::<usize>();
    // Point p is row p / N of shard p % N.
    let count = parts[0].shard.count;
    let mut by_index: Vec<&Part> = parts.iter().collect();
    by_index.sort_by_key(|p| p.shard.index);
    let row = |p: usize| (&by_index[p % count], p / count);
    let rows: Vec<&Vec<String>> = (0..total)
        .map(|p| {
            let (s, r) = row(p);
            &s.rows[r]
        })
        .collect();
    let header = &parts[0].header;
    let column = |name: &str| header.iter().position(|c| c == name);
    // Both checked by read_part.
    let (status_col, osc_col) = (
        column("status").unwrap_or(0),
        column("oscillating").unwrap_or(0),
    );
    let statuses: Vec<Status> = rows
        .iter()
        .map(|r| Status::from_name(&r[status_col]).expect("read_part checked the statuses"))
        .collect();
    // Refinement needs the sweep itself: the file the shards recorded, unchanged.
    let start = std::time::Instant::now();
    let file_tol = def["refine_tolerance"].as_f64();
    let (tol, onset) = if args.refine || file_tol.is_some() {
        let source = def["source"].as_str().unwrap_or_default();
        let s = sweep::load(Path::new(source)).map_err(|e| {
            config(anyhow::Error::new(e).context(format!(
                "refining the merged sweep reads its sweep file again: {source} (as the shards \
                 recorded it, relative to this directory)"
            )))
        })?;
        if s.refine_on == sweep::RefineOn::Pattern {
            return Err(config(anyhow!(
                "{source}: [refine] on = \"pattern\" runs in crawler sweep (the pattern needs \
                 each row's phase lags); merge the shards without it and refine the whole sweep"
            )));
        }
        if definition(&s) != def {
            return Err(config(anyhow!(
                "{source} is no longer the sweep the shards ran (its definition or base topology \
                 changed); cannot refine"
            )));
        }
        let tol = match file_tol {
            Some(t) => t,
            None if s.varied_key().is_some() => 1e-3,
            None => {
                return Err(config(anyhow!(
                    "{source}: --refine needs exactly one key with more than one value"
                )))
            }
        };
        // The regime column; a shard without one (written before it existed) gives
        // its `oscillating` flag: relaxation or rest.
        let regime_col = column("regime");
        let regimes: Vec<Option<Regime>> = rows
            .iter()
            .map(|r| match regime_col {
                Some(c) => Regime::from_name(&r[c]),
                None if r[osc_col] == "true" => Some(Regime::Relaxation),
                None => Some(Regime::Rest),
            })
            .collect();
        (Some(tol), sweep::refine_onset_of(&s, &regimes, tol))
    } else {
        (None, None)
    };
    let refine_seconds = start.elapsed().as_secs_f64();
    let json = outputs_json(
        def,
        &Outcome {
            tol,
            onset: onset.as_ref(),
            interrupted: None,
            statuses,
            wall_seconds: parts.iter().map(|p| p.wall_seconds).sum::<f64>() + refine_seconds,
            threads: parts.iter().map(|p| p.threads).max().unwrap_or(0) as usize,
            point_wall_seconds: (0..total)
                .map(|p| {
                    let (s, r) = row(p);
                    s.point_wall_seconds[r]
                })
                .collect(),
        },
    );
    let csv = sweep::csv_text(
        header.clone(),
        rows.iter()
            .map(|r| r.iter().map(String::as_str).collect::<Vec<_>>()),
    );
    write_outputs(&args.out, &csv, &json)?;
    println!(
        "merged {count} shards: {total} points of {}",
        parts[0].definition["source"].as_str().unwrap_or_default()
    );
    print_onset(onset.as_ref(), tol.is_some());
    println!("wrote {}/{{sweep.csv,sweep.json}}", args.out.display());
    Ok(())
}

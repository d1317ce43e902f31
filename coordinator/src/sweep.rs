//! Parameter sweeps: a base topology, one or more swept keys, every point run in parallel
//! (rayon), rows in a fixed order whatever the thread count.
//!
//! Sweep file (TOML):
//!
//! ```toml
//! base = "single.toml"      # topology, relative to this file
//! mode = "grid"             # "grid" (every combination, first key outermost) or "zip"
//! method = "coupled"        # or "lockstep"
//! [[key]]
//! name = "params.pi_s"      # params.<group> | segment.<id>.<group> | segment.<id>.v0 |
//!                           # edge.<n>.gain | edges.scale (a factor on every edge gain) |
//!                           # edge.<n>.delay | edges.delay (every edge's delay) |
//!                           # stimulus.<n>.current | time.h | time.t_end
//! values = [1e3, 5e3]       # or: from = 1e3, to = 4e4, steps = 12, scale = "log" | "linear"
//! [refine]                  # optional (one key): bisect the onset of oscillation
//! tolerance = 1e-3          # relative width of the final bracket
//! ```
//!
//! [`load`] checks everything before any point runs: the file (strict TOML, unknown keys
//! are errors), the base topology, each key's name and values, that every value and every
//! point gives a valid topology, and the size of the sweep ([`MAX_POINTS`]). Every error
//! names the sweep file and the line or item.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thiserror::Error;
use toml::Spanned;

use segment::model::Group;

use crate::analysis::{Metrics, Regime};
use crate::run::{lockstep, Scheme};
use crate::topology::{self, line_col, Draft, Table, Tables, Topology, TopologyError};

/// The most points a sweep may have (the product of the value counts for `grid`, the
/// common count for `zip`). Each point is a whole simulation, so a larger sweep is a typo
/// (`steps = 1e12`), not a plan; the limit also bounds the memory of the point list.
pub const MAX_POINTS: usize = 100_000;

/// Why a sweep file could not be used.
///
/// Every message names the sweep file and, where the file has one, the line of the
/// offending item (`[[key]]` table, `base`, `[refine]`).
#[derive(Debug, Error)]
pub enum SweepError {
    /// The file could not be read.
    #[error("{path}: cannot read the sweep file")]
    Read {
        /// The file.
        path: String,
        /// The I/O failure.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a valid sweep.
    #[error("{path}: {source}")]
    Parse {
        /// The file.
        path: String,
        /// The TOML error (with line and column).
        #[source]
        source: toml::de::Error,
    },
    /// The base topology cannot be read or is invalid.
    #[error(
        "{path}: line {line}: base = {base:?}: the base topology {} is invalid or unreadable",
        base_path.display()
    )]
    Base {
        /// The sweep file.
        path: String,
        /// 1-based line of `base`.
        line: usize,
        /// `base` as written.
        base: String,
        /// `base` resolved against the sweep file's directory.
        base_path: PathBuf,
        /// Why.
        #[source]
        source: Box<TopologyError>,
    },
    /// A key or its values are invalid.
    #[error("{path}: line {line}: key {index} ({name}): {message}")]
    Key {
        /// The sweep file.
        path: String,
        /// 1-based line of the key's `[[key]]` table.
        line: usize,
        /// 1-based key number.
        index: usize,
        /// The key name.
        name: String,
        /// What is wrong.
        message: String,
    },
    /// The sweep as a whole is invalid.
    #[error("{path}: {}{message}", line.map_or(String::new(), |l| format!("line {l}: ")))]
    Invalid {
        /// The sweep file.
        path: String,
        /// 1-based line of the offending item, when there is one.
        line: Option<usize>,
        /// What is wrong, naming the item.
        message: String,
    },
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSweep {
    base: Spanned<String>,
    #[serde(default)]
    mode: Mode,
    #[serde(default)]
    method: Scheme,
    #[serde(rename = "key", default)]
    keys: Tables<Spanned<Table<RawKey>>>,
    refine: Option<Spanned<Table<RawRefine>>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawKey {
    name: String,
    values: Option<Vec<f64>>,
    from: Option<f64>,
    to: Option<f64>,
    steps: Option<usize>,
    #[serde(default)]
    scale: Scale,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRefine {
    tolerance: f64,
    #[serde(default)]
    on: RefineOn,
}

/// What `[refine]` bisects.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RefineOn {
    /// The onset of the relaxation oscillation ([`refine_onset`]).
    #[default]
    Onset,
    /// The first change of the wave's pattern ([`pattern`], [`refine_pattern`]).
    Pattern,
}

/// How keys combine.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Every combination (first key outermost).
    #[default]
    Grid,
    /// The i-th values of all keys together.
    Zip,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
enum Scale {
    #[default]
    Linear,
    Log,
}

/// What a key sets in a topology.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Target {
    /// A group of every segment.
    Param(Group),
    /// A group of one segment (1-based).
    SegmentParam(usize, Group),
    /// The initial voltage of one segment.
    V0(usize),
    /// The gain of edge n (1-based, file order).
    EdgeGain(usize),
    /// A factor on every edge gain.
    EdgeScale,
    /// The delay of edge n (1-based, file order).
    EdgeDelay(usize),
    /// The delay of every edge.
    EdgesDelay,
    /// The current of stimulus n (1-based, file order).
    StimulusCurrent(usize),
    /// The communication step.
    H,
    /// The end time.
    TEnd,
}

/// A swept key with its values.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Key {
    /// The name as written (`params.pi_s`, ...).
    pub name: String,
    /// What it sets.
    pub target: Target,
    /// Its values.
    pub values: Vec<f64>,
    /// Whether its values are spaced logarithmically (for refinement).
    pub log: bool,
}

impl Key {
    /// The midpoint of `a` and `b` a bisection along this key takes: geometric for a
    /// log-spaced key with positive ends, else arithmetic.
    pub fn midpoint(&self, a: f64, b: f64) -> f64 {
        if self.log && a > 0.0 && b > 0.0 {
            (a * b).sqrt()
        } else {
            0.5 * (a + b)
        }
    }
}

/// A checked sweep.
#[derive(Debug, Clone, Serialize)]
pub struct Sweep {
    /// The sweep file.
    pub source: String,
    /// The base topology's file.
    pub base_path: String,
    /// The base topology.
    pub base: Topology,
    /// Grid or zip.
    pub mode: Mode,
    /// Runner.
    pub method: Scheme,
    /// The keys.
    pub keys: Vec<Key>,
    /// Relative bracket width of the onset refinement, when asked for.
    pub refine: Option<f64>,
    /// What the refinement bisects (`[refine] on`).
    pub refine_on: RefineOn,
}

/// The most machines a sweep may be split over ([`Shard::count`]).
pub const MAX_SHARDS: usize = 4096;

/// One of `count` parts of a sweep (`--shard index/count`): the points whose 0-based index
/// `p` in the sweep's row order ([`Sweep::points`]) has `p % count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Shard {
    /// Which part, `0..count`.
    pub index: usize,
    /// How many parts, `1..=MAX_SHARDS`.
    pub count: usize,
}

impl Shard {
    /// Parse `I/N` (digits only, `0 <= I < N <= MAX_SHARDS`).
    pub fn parse(text: &str) -> Result<Shard, String> {
        let number = |s: &str| {
            (!s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
                .then(|| s.parse::<usize>().ok())
                .flatten()
        };
        let usage = "expected I/N: shard I of N, 0 <= I < N, 1 <= N <= 4096 (e.g. 0/4)";
        let (i, n) = text
            .split_once('/')
            .and_then(|(i, n)| Some((number(i)?, number(n)?)))
            .ok_or_else(|| usage.to_string())?;
        if !(1..=MAX_SHARDS).contains(&n) {
            return Err(format!("N must be 1 to {MAX_SHARDS}, found {n}; {usage}"));
        }
        if i >= n {
            return Err(format!("I must be less than N = {n}, found {i}; {usage}"));
        }
        Ok(Shard { index: i, count: n })
    }

    /// The indices of this shard's points in a sweep of `total` points, ascending.
    pub fn points(self, total: usize) -> Vec<usize> {
        (self.index..total).step_by(self.count).collect()
    }
}

/// How a point ended (the `status` column of sweep.csv).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Integrated to `t_end`.
    Ok,
    /// The run failed part-way (the reason says why).
    Failed,
    /// Stopped part-way by SIGINT / SIGTERM.
    Interrupted,
    /// Not started: the sweep was interrupted first.
    Skipped,
}

impl Status {
    /// The status of a point whose run ended this way.
    pub fn of(stop: Option<&crate::run::Stop>) -> Self {
        match stop {
            None => Status::Ok,
            Some(stop) if stop.signal().is_some() => Status::Interrupted,
            Some(_) => Status::Failed,
        }
    }

    /// The status of a `status` field of sweep.csv.
    pub fn from_name(name: &str) -> Option<Self> {
        [
            Status::Ok,
            Status::Failed,
            Status::Interrupted,
            Status::Skipped,
        ]
        .into_iter()
        .find(|s| s.name() == name)
    }

    /// The name written to sweep.csv.
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Failed => "failed",
            Status::Interrupted => "interrupted",
            Status::Skipped => "skipped",
        }
    }
}

/// One computed point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// Values of the keys.
    pub values: Vec<f64>,
    /// How the point ended.
    pub status: Status,
    /// Whether the run completed.
    pub complete: bool,
    /// The gait measures (of what was computed).
    pub metrics: Metrics,
    /// The energy measures (of what was computed).
    pub energy: crate::energy::EnergyMeasures,
    /// Why the point failed or does not oscillate.
    pub reason: Option<String>,
    /// Wall-clock seconds of the point's run (reported in sweep.json, not sweep.csv, which
    /// must not depend on timing).
    pub wall_seconds: f64,
}

/// What the key `name` (as in sweep files) sets in `base`, or why it names nothing.
pub fn target(name: &str, base: &Topology) -> Result<Target, String> {
    let parts: Vec<&str> = name.split('.').collect();
    let group = |g: &str| -> Result<Group, String> {
        Group::from_name(g)
            .ok_or_else(|| format!("unknown group {g:?}, expected one of {:?}", Group::NAMES))
    };
    let index = |s: &str, what: &str, max: usize| -> Result<usize, String> {
        // Digits only: `usize::from_str` would also take "+1".
        let parsed = s
            .bytes()
            .all(|b| b.is_ascii_digit())
            .then(|| s.parse::<usize>());
        match parsed {
            Some(Ok(i)) if (1..=max).contains(&i) => Ok(i),
            _ if max == 0 => Err(format!(
                "{what} {s:?} does not exist (the base topology has no {what})"
            )),
            _ => Err(format!("{what} {s:?} does not exist (1..={max})")),
        }
    };
    match parts.as_slice() {
        ["params", g] => Ok(Target::Param(group(g)?)),
        ["segment", id, "v0"] => Ok(Target::V0(index(id, "segment", base.segments())?)),
        ["segment", id, g] => Ok(Target::SegmentParam(index(id, "segment", base.segments())?, group(g)?)),
        ["edge", n, "gain"] => Ok(Target::EdgeGain(index(n, "edge", base.edges().len())?)),
        ["edges", "scale"] => Ok(Target::EdgeScale),
        ["edge", n, "delay"] => Ok(Target::EdgeDelay(index(n, "edge", base.edges().len())?)),
        ["edges", "delay"] if base.edges().is_empty() => {
            Err("edges.delay: the base topology has no edges".into())
        }
        ["edges", "delay"] => Ok(Target::EdgesDelay),
        ["stimulus", n, "current"] => Ok(Target::StimulusCurrent(index(n, "stimulus", base.stimuli().len())?)),
        ["time", "h"] => Ok(Target::H),
        ["time", "t_end"] => Ok(Target::TEnd),
        _ => Err("expected params.<group>, segment.<id>.<group>, segment.<id>.v0, edge.<n>.gain, edges.scale, edge.<n>.delay, edges.delay, stimulus.<n>.current, time.h or time.t_end".into()),
    }
}

fn values(k: &RawKey) -> Result<(Vec<f64>, bool), String> {
    let log = k.scale == Scale::Log;
    let v = match (&k.values, k.from, k.to, k.steps) {
        (Some(v), None, None, None) => v.clone(),
        (None, Some(a), Some(b), Some(n)) => {
            if n < 2 {
                return Err(format!("steps must be at least 2, found {n}"));
            }
            if n > MAX_POINTS {
                return Err(format!(
                    "steps must be at most {MAX_POINTS} (a sweep has at most {MAX_POINTS} \
                     points), found {n}"
                ));
            }
            if !(a.is_finite() && b.is_finite()) {
                return Err(format!(
                    "from and to must be finite, found from = {a:?}, to = {b:?}"
                ));
            }
            if log && (a <= 0.0 || b <= 0.0) {
                return Err("a log range needs from > 0 and to > 0".into());
            }
            (0..n)
                .map(|i| {
                    let f = i as f64 / (n - 1) as f64;
                    if log {
                        (a.ln() + f * (b.ln() - a.ln())).exp()
                    } else {
                        a + f * (b - a)
                    }
                })
                .collect()
        }
        _ => return Err("give either `values = [...]` or `from`, `to` and `steps`".into()),
    };
    if v.is_empty() {
        return Err("no values (`values = []`)".into());
    }
    if v.len() > MAX_POINTS {
        return Err(format!(
            "{} values, at most {MAX_POINTS} (a sweep has at most {MAX_POINTS} points)",
            v.len()
        ));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(format!(
            "values must be finite, found {:?} (value {})",
            v[i],
            i + 1
        ));
    }
    Ok((v, log))
}

/// Read and check a sweep file.
///
/// Besides the file's own rules, every value of every key must give a valid topology
/// (a swept `params.pi_eps` must stay positive, a swept `time.h` must not exceed
/// `t_end`, ...: the rules of [`Draft::problems`]), and so must every point of a sweep
/// with several keys; with `method = "lockstep"` every point must also be one the
/// lockstep scheme can run ([`lockstep::check`]). So a sweep that loads never hands a
/// runner a topology a topology file could not describe.
pub fn load(path: &Path) -> Result<Sweep, SweepError> {
    let source = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| SweepError::Read {
        path: source.clone(),
        source: e,
    })?;
    let raw: RawSweep = toml::from_str(&text).map_err(|e| SweepError::Parse {
        path: source.clone(),
        source: e,
    })?;
    let line = |span: std::ops::Range<usize>| line_col(&text, span.start).0;
    let base_path: PathBuf = path
        .parent()
        .unwrap_or(Path::new("."))
        .join(raw.base.get_ref());
    let base = topology::load(&base_path).map_err(|e| SweepError::Base {
        path: source.clone(),
        line: line(raw.base.span()),
        base: raw.base.get_ref().clone(),
        base_path: base_path.clone(),
        source: Box::new(e),
    })?;
    if raw.keys.is_empty() {
        return Err(SweepError::Invalid {
            path: source,
            line: None,
            message: "no [[key]] to sweep (add a [[key]] table with `name` and `values`)".into(),
        });
    }
    let mut keys: Vec<Key> = Vec::new();
    let mut lines = Vec::new();
    for (i, spanned) in raw.keys.iter().enumerate() {
        let k = spanned.get_ref();
        let key_line = line(spanned.span());
        let err = |message: String| SweepError::Key {
            path: source.clone(),
            line: key_line,
            index: i + 1,
            name: k.name.clone(),
            message,
        };
        let target = target(&k.name, &base).map_err(err)?;
        if let Some(j) = keys.iter().position(|o| o.target == target) {
            return Err(err(format!(
                "sets the same value as key {} (line {}); give all its values in one key",
                j + 1,
                lines[j]
            )));
        }
        let (values, log) = values(k).map_err(err)?;
        // Each value alone on the base topology: the file rules of what it sets.
        for (n, &v) in values.iter().enumerate() {
            let mut t = base.draft();
            apply(&mut t, &target, v);
            let problems = t.problems();
            if !problems.is_empty() {
                return Err(err(format!(
                    "value {} ({:?}) gives an invalid topology: {}",
                    n + 1,
                    v,
                    summarize(&problems)
                )));
            }
        }
        keys.push(Key {
            name: k.name.clone(),
            target,
            values,
            log,
        });
        lines.push(key_line);
    }
    let counts: Vec<usize> = keys.iter().map(|k| k.values.len()).collect();
    if raw.mode == Mode::Zip && counts.iter().any(|&c| c != counts[0]) {
        let detail: Vec<String> = keys
            .iter()
            .zip(&lines)
            .map(|(k, l)| format!("{} (line {l}) has {}", k.name, k.values.len()))
            .collect();
        return Err(SweepError::Invalid {
            path: source,
            line: None,
            message: format!(
                "mode = \"zip\" needs the same number of values for every key: {}",
                detail.join(", ")
            ),
        });
    }
    let points = match raw.mode {
        Mode::Zip => Some(counts[0]),
        Mode::Grid => counts.iter().try_fold(1usize, |p, &c| p.checked_mul(c)),
    };
    if points.is_none_or(|p| p > MAX_POINTS) {
        let shown: Vec<String> = counts.iter().map(usize::to_string).collect();
        return Err(SweepError::Invalid {
            path: source,
            line: None,
            message: format!(
                "the grid has {} points, at most {MAX_POINTS} are allowed",
                shown.join(" x ")
            ),
        });
    }
    let varied = counts.iter().filter(|&&c| c > 1).count();
    let refine = match &raw.refine {
        Some(r) if varied != 1 => {
            return Err(SweepError::Invalid {
                path: source,
                line: Some(line(r.span())),
                message: format!(
                    "[refine] needs exactly one key with more than one value, the sweep has \
                     {varied}"
                ),
            });
        }
        Some(r) if !(r.get_ref().tolerance > 0.0 && r.get_ref().tolerance < 1.0) => {
            return Err(SweepError::Invalid {
                path: source,
                line: Some(line(r.span())),
                message: format!(
                    "[refine] tolerance must be in (0, 1), found {:?}",
                    r.get_ref().tolerance
                ),
            });
        }
        Some(r) => Some(r.get_ref().tolerance),
        None => None,
    };
    let refine_on = raw
        .refine
        .as_ref()
        .map_or(RefineOn::Onset, |r| r.get_ref().on);
    let sweep = Sweep {
        source,
        base_path: base_path.display().to_string(),
        base,
        mode: raw.mode,
        method: raw.method,
        keys,
        refine,
        refine_on,
    };
    sweep.check_points()?;
    Ok(sweep)
}

/// The first few problems of a list, joined, with a count of the rest.
fn summarize(problems: &[String]) -> String {
    const SHOWN: usize = 3;
    let mut s = problems[..problems.len().min(SHOWN)].join("; ");
    if problems.len() > SHOWN {
        s.push_str(&format!(" (and {} more)", problems.len() - SHOWN));
    }
    s
}

impl Sweep {
    /// The rules only a combination of keys can break (`time.h` against `time.t_end`,
    /// `edges.scale` against `edge.<n>.gain`) and, for `method = "lockstep"`, what the
    /// lockstep scheme needs, checked at every point.
    fn check_points(&self) -> Result<(), SweepError> {
        let several = self.keys.len() > 1;
        if !several && self.method != Scheme::Lockstep {
            return Ok(());
        }
        for (i, p) in self.points().iter().enumerate() {
            let problems = match self.topology_at(p) {
                Err(e) => e.messages(),
                Ok(t) if self.method == Scheme::Lockstep => lockstep::check(&t)
                    .err()
                    .map(|e| e.to_string())
                    .into_iter()
                    .collect(),
                Ok(_) => Vec::new(),
            };
            if !problems.is_empty() {
                let at: Vec<String> = self
                    .keys
                    .iter()
                    .zip(p)
                    .map(|(k, v)| format!("{} = {v:?}", k.name))
                    .collect();
                return Err(SweepError::Invalid {
                    path: self.source.clone(),
                    line: None,
                    message: format!(
                        "point {} ({}) gives an invalid topology: {}",
                        i + 1,
                        at.join(", "),
                        summarize(&problems)
                    ),
                });
            }
        }
        Ok(())
    }

    /// The index of the only key with more than one value, if there is exactly one.
    pub fn varied_key(&self) -> Option<usize> {
        let v: Vec<usize> = (0..self.keys.len())
            .filter(|&i| self.keys[i].values.len() > 1)
            .collect();
        (v.len() == 1).then(|| v[0])
    }

    /// The key values of every point, in row order.
    pub fn points(&self) -> Vec<Vec<f64>> {
        match self.mode {
            Mode::Zip => (0..self.keys[0].values.len())
                .map(|i| self.keys.iter().map(|k| k.values[i]).collect())
                .collect(),
            Mode::Grid => {
                let mut out: Vec<Vec<f64>> = vec![Vec::new()];
                for k in &self.keys {
                    out = out
                        .into_iter()
                        .flat_map(|p| {
                            k.values.iter().map(move |&v| {
                                let mut q = p.clone();
                                q.push(v);
                                q
                            })
                        })
                        .collect();
                }
                out
            }
        }
    }

    /// The base topology with the keys set to `values`, checked by the rules of a
    /// topology file: `Err` names the item of every rule the point breaks.
    pub fn topology_at(&self, values: &[f64]) -> Result<Topology, TopologyError> {
        self.topology_longer(values, 1.0)
    }

    /// [`Sweep::topology_at`] with its `t_end` multiplied by `factor`.
    fn topology_longer(&self, values: &[f64], factor: f64) -> Result<Topology, TopologyError> {
        self.base.modify(|t| {
            for (k, &v) in self.keys.iter().zip(values) {
                apply(t, &k.target, v);
            }
            t.time.t_end *= factor;
        })
    }

    /// Run one point; a point that breaks a rule of a topology (only possible for points
    /// [`load`] did not check, such as refinement midpoints) is a failed row naming it.
    pub fn run_point(&self, values: &[f64]) -> Row {
        self.run_point_longer(values, 1.0)
    }

    /// Run topology `t` of the point `values`.
    fn row_of(&self, values: &[f64], t: &Topology) -> Row {
        // A topology the lockstep cannot run fails in its first step: a failed row.
        let r = crate::run::lockstep::on_this_thread(|| self.method.simulate(t, false));
        let metrics = r.metrics(t);
        let status = Status::of(r.stop.as_ref());
        let reason = match (&r.stop, metrics.regime) {
            (Some(stop), _) => Some(stop.to_string()),
            (None, Some(Regime::Relaxation)) => None,
            (None, regime) => Some(format!(
                "no relaxation oscillation: {} (segment 1 switched up {} times)",
                regime.map_or("not classified", Regime::name),
                metrics.per_segment[0].up_switches.len()
            )),
        };
        Row {
            values: values.to_vec(),
            status,
            complete: r.complete(),
            metrics,
            energy: r.record.energy(),
            reason,
            wall_seconds: r.wall_seconds,
        }
    }

    /// [`Sweep::run_point`] with the point's `t_end` multiplied by `factor` (the onset
    /// refinement's longer reruns).
    pub fn run_point_longer(&self, values: &[f64], factor: f64) -> Row {
        match self.topology_longer(values, factor) {
            Ok(t) => self.row_of(values, &t),
            Err(e) => {
                let reason = format!("invalid topology: {}", summarize(&e.messages()));
                self.unrun(values, Status::Failed, reason)
            }
        }
    }

    /// Run every point on the current rayon pool, calling `tick` after each.
    ///
    /// After SIGINT / SIGTERM ([`crate::interrupt`]) the points in flight stop where they
    /// are (status `interrupted`) and the points not yet started are not run (`skipped`);
    /// the finished rows are kept as they are.
    pub fn run(&self, tick: impl Fn() + Sync) -> Vec<Row> {
        self.run_points(&self.points(), tick)
    }

    /// [`Sweep::run`] for the given points only (a shard's, [`Shard::points`]), rows in
    /// the order given.
    pub fn run_points(&self, points: &[Vec<f64>], tick: impl Fn() + Sync) -> Vec<Row> {
        points
            .par_iter()
            .map(|p| {
                let row = match crate::interrupt::requested() {
                    Some(signal) => self.skipped(p, signal),
                    None => self.run_point(p),
                };
                tick();
                row
            })
            .collect()
    }

    /// The row of a point the sweep did not start.
    fn skipped(&self, values: &[f64], signal: crate::interrupt::Signal) -> Row {
        let reason = format!("not run: {}", crate::interrupt::stopped_by(signal));
        self.unrun(values, Status::Skipped, reason)
    }

    /// The row of a point that was not run, with its status and why.
    fn unrun(&self, values: &[f64], status: Status, reason: String) -> Row {
        let n = self.base.segments();
        let layout = segment::model::Layout { segments: n };
        let empty = crate::analysis::Record::from_parts(
            layout,
            Vec::new(),
            Vec::new(),
            Vec::new(),
            vec![crate::analysis::Bin::new(n)],
            crate::analysis::Tail::new(n, self.base.time().t_end),
        );
        Row {
            values: values.to_vec(),
            status,
            complete: false,
            metrics: empty.metrics(None),
            energy: empty.energy(),
            reason: Some(reason),
            wall_seconds: 0.0,
        }
    }
}

/// Set what `target` names in `t` to `v` (a factor for `edges.scale`).
pub fn apply(t: &mut Draft, target: &Target, v: f64) {
    match target {
        Target::Param(g) => {
            for p in &mut t.params {
                g.set(p, v);
            }
        }
        Target::SegmentParam(i, g) => g.set(&mut t.params[i - 1], v),
        Target::V0(i) => t.v0[i - 1] = v,
        Target::EdgeGain(n) => t.edges[n - 1].gain = v,
        Target::EdgeScale => {
            for e in &mut t.edges {
                e.gain *= v;
            }
        }
        Target::EdgeDelay(n) => t.edges[n - 1].delay = v,
        Target::EdgesDelay => {
            for e in &mut t.edges {
                e.delay = v;
            }
        }
        Target::StimulusCurrent(n) => t.stimuli[n - 1].current = v,
        Target::H => t.time.h = v,
        Target::TEnd => t.time.t_end = v,
    }
}

/// The result of the onset refinement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Onset {
    /// The key refined.
    pub key: String,
    /// The bracket end found not to oscillate (regime rest or small oscillation).
    pub not_oscillating: f64,
    /// The bracket end found in a relaxation oscillation.
    pub oscillating: f64,
    /// The midpoint of the final bracket (geometric for log keys).
    pub critical: f64,
    /// Refinement runs made (bisection midpoints and longer reruns).
    pub runs: usize,
    /// The key values of the coarse transition pair.
    pub coarse_bracket: [f64; 2],
    /// Runs that ended `transient` and were made again, twice as long each time.
    pub extended_runs: usize,
    /// Points still `transient` at [`MAX_EXTENSION`] times the sweep's `t_end` (counted
    /// as not oscillating).
    pub unresolved: usize,
}

/// The longest the onset refinement makes a run whose regime is `transient` (too short
/// for a long period, or still converging): this many times the sweep's `t_end`.
pub const MAX_EXTENSION: f64 = 16.0;

/// Bisect the first transition between points that do not oscillate and points in a
/// relaxation oscillation along the one key with several values, to a relative bracket
/// width `tol`.
pub fn refine_onset(s: &Sweep, rows: &[Row], tol: f64) -> Option<Onset> {
    let regimes: Vec<Option<Regime>> = rows.iter().map(|r| r.metrics.regime).collect();
    refine_onset_of(s, &regimes, tol)
}

/// [`refine_onset`] from the regime of every point of the sweep, in row order (the
/// `regime` column of a sweep.csv: what `crawler sweep merge` has of the rows; `None`
/// for a point not run).
///
/// Period-aware: a point (coarse or midpoint) whose run ended `transient` is run again
/// with `t_end` doubled, up to [`MAX_EXTENSION`] times, before it counts; so a slow
/// oscillation near the onset, whose period grows, is not taken for rest.
pub fn refine_onset_of(s: &Sweep, regimes: &[Option<Regime>], tol: f64) -> Option<Onset> {
    let ki = s.varied_key()?;
    let key = &s.keys[ki];
    let points = s.points();
    let (mut runs, mut extended, mut unresolved) = (0, 0, 0);
    let mut settle = |values: &[f64], first: Option<Regime>| -> bool {
        let mut regime = first;
        let mut factor = 1.0;
        if regime.is_none() {
            regime = s.run_point_longer(values, factor).metrics.regime;
            runs += 1;
        }
        while regime == Some(Regime::Transient) && factor < MAX_EXTENSION {
            factor *= 2.0;
            regime = s.run_point_longer(values, factor).metrics.regime;
            runs += 1;
            extended += 1;
        }
        if regime == Some(Regime::Transient) {
            unresolved += 1;
        }
        regime == Some(Regime::Relaxation)
    };
    // The coarse rows, settled in order until the first change.
    let mut previous = None;
    let mut first = None;
    for (i, p) in points.iter().enumerate() {
        let regime = regimes.get(i).copied().flatten();
        // A row that was not run (failed, skipped) ends the scan: no bracket across it.
        regime?;
        let osc = settle(p, regime);
        if let Some(prev) = previous {
            if prev != osc {
                first = Some((i - 1, prev));
                break;
            }
        }
        previous = Some(osc);
    }
    let (first, first_osc) = first?;
    let pair = [&points[first], &points[first + 1]];
    let (mut off, mut on) = if first_osc {
        (pair[1][ki], pair[0][ki])
    } else {
        (pair[0][ki], pair[1][ki])
    };
    let coarse = [pair[0][ki], pair[1][ki]];
    let at = |v: f64| {
        let mut p = pair[0].clone();
        p[ki] = v;
        p
    };
    let mid = |a: f64, b: f64| key.midpoint(a, b);
    let mut bisections = 0;
    while (on - off).abs() > tol * on.abs().max(off.abs()) && bisections < 60 {
        let m = mid(off, on);
        bisections += 1;
        if settle(&at(m), None) {
            on = m;
        } else {
            off = m;
        }
    }
    Some(Onset {
        key: key.name.clone(),
        not_oscillating: off,
        oscillating: on,
        critical: mid(off, on),
        runs,
        coarse_bracket: coarse,
        extended_runs: extended,
        unresolved,
    })
}

/// How far (in periods) from 0 and from 1/2 a phase lag must be to count as a lead or a
/// lag rather than in phase or in anti-phase ([`pattern`]).
pub const PATTERN_LAG_MARGIN: f64 = 0.1;

/// The wave's pattern at a point, a word: the regime when it is not a relaxation
/// oscillation (`rest`, `small_oscillation`, `transient`, `failed`), `oscillating` for one
/// segment, `unlocked` when the segments' periods differ; for a locked chain `direct`
/// (every lag in `(m, 1/2 - m)`: the wave runs tail to head), `retrograde` (every lag in
/// `(-1/2 + m, -m)`), `synchronous` (every `|lag| <= m`), `antiphase` (every
/// `|lag| >= 1/2 - m`), else `mixed:` and one sign per lag (`+`, `-`, `0`, `a`), with
/// `m` = [`PATTERN_LAG_MARGIN`].
pub fn pattern(m: &Metrics) -> String {
    match m.regime {
        Some(Regime::Relaxation) => {}
        Some(r) => return r.name().to_string(),
        None => return "failed".to_string(),
    }
    if m.phase_lags.is_empty() {
        return "oscillating".to_string();
    }
    if m.locked != Some(true) {
        return "unlocked".to_string();
    }
    lag_pattern(m.phase_lags.iter().copied())
}

/// The pattern word of a locked chain's lags (see [`pattern`]; `?` marks a lag not
/// measured).
pub fn lag_pattern(lags: impl IntoIterator<Item = Option<f64>>) -> String {
    let mark = |lag: Option<f64>| match lag {
        None => '?',
        Some(l) if l.abs() <= PATTERN_LAG_MARGIN => '0',
        Some(l) if l.abs() >= 0.5 - PATTERN_LAG_MARGIN => 'a',
        Some(l) if l > 0.0 => '+',
        Some(_) => '-',
    };
    let marks: String = lags.into_iter().map(mark).collect();
    let all = |c: char| marks.chars().all(|x| x == c);
    if all('+') {
        "direct".into()
    } else if all('-') {
        "retrograde".into()
    } else if all('0') {
        "synchronous".into()
    } else if all('a') {
        "antiphase".into()
    } else {
        format!("mixed:{marks}")
    }
}

/// The result of the pattern refinement: where the wave's [`pattern`] first changes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PatternChange {
    /// The key refined.
    pub key: String,
    /// The bracket end on the side of the sweep's earlier values, and its pattern.
    pub before: f64,
    /// See `before`.
    pub pattern_before: String,
    /// The other end, and its pattern.
    pub after: f64,
    /// See `after`.
    pub pattern_after: String,
    /// The midpoint of the final bracket (geometric for log keys).
    pub critical: f64,
    /// Bisection runs made.
    pub runs: usize,
    /// The key values of the coarse pair whose patterns differ.
    pub coarse_bracket: [f64; 2],
}

/// Bisect the first change of the wave's [`pattern`] between adjacent points along the
/// one key with several values, to a relative bracket width `tol`. A midpoint whose
/// pattern is neither end's narrows the bracket towards the first end (the first change
/// is the one found).
pub fn refine_pattern(s: &Sweep, rows: &[Row], tol: f64) -> Option<PatternChange> {
    let ki = s.varied_key()?;
    let key = &s.keys[ki];
    let points = s.points();
    let patterns: Vec<String> = rows.iter().map(|r| pattern(&r.metrics)).collect();
    let i = (1..rows.len().min(points.len())).find(|&i| {
        rows[i - 1].status == Status::Ok
            && rows[i].status == Status::Ok
            && patterns[i - 1] != patterns[i]
    })?;
    let (mut a, mut b) = (points[i - 1][ki], points[i][ki]);
    let (first, mut last) = (patterns[i - 1].clone(), patterns[i].clone());
    let at = |v: f64| {
        let mut p = points[i - 1].clone();
        p[ki] = v;
        p
    };
    let mid = |a: f64, b: f64| key.midpoint(a, b);
    let mut runs = 0;
    while (b - a).abs() > tol * a.abs().max(b.abs()) && runs < 60 {
        let m = mid(a, b);
        runs += 1;
        let got = pattern(&s.run_point_longer(&at(m), 1.0).metrics);
        if got == first {
            a = m;
        } else {
            b = m;
            last = got;
        }
    }
    Some(PatternChange {
        key: key.name.clone(),
        before: a,
        pattern_before: first,
        after: b,
        pattern_after: last,
        critical: mid(a, b),
        runs,
        coarse_bracket: [points[i - 1][ki], points[i][ki]],
    })
}

/// The columns of sweep.csv after the swept keys.
pub const CSV_TAIL: [&str; 15] = [
    "status",
    "oscillating",
    "regime",
    "period",
    "crawl_speed",
    "stride",
    "max_abs_voltage",
    "max_abs_strain",
    "wave_speed",
    "locked",
    "phase_lags",
    "reason",
    "cost_of_transport",
    "actuator_work",
    "positive_actuator_work",
];

/// The header of sweep.csv: `index`, the keys, [`CSV_TAIL`].
pub fn csv_header(s: &Sweep) -> Vec<String> {
    std::iter::once("index".to_string())
        .chain(s.keys.iter().map(|k| k.name.clone()))
        .chain(CSV_TAIL.iter().map(|c| c.to_string()))
        .collect()
}

/// The fields of row `index` of sweep.csv: numbers in the shortest round-trip form
/// ([`crate::output::num`]), empty where a measure does not exist, the phase lags
/// space-separated (`nan` for a missing one), the reason as it is.
pub fn csv_fields(index: usize, r: &Row) -> Vec<String> {
    use crate::output::num;
    let n = |v: f64| {
        let mut s = String::new();
        num(&mut s, v);
        s
    };
    let opt = |v: Option<f64>| v.map(n).unwrap_or_default();
    let flag = |b: bool| if b { "true" } else { "false" }.to_string();
    let m = &r.metrics;
    let mut f = vec![index.to_string()];
    f.extend(r.values.iter().map(|&v| n(v)));
    f.push(r.status.name().to_string());
    f.push(flag(m.oscillating));
    f.push(m.regime.map(Regime::name).unwrap_or_default().to_string());
    for v in [
        m.period,
        m.crawl_speed,
        m.stride,
        m.max_abs_voltage,
        m.max_abs_strain,
        m.wave_speed,
    ] {
        f.push(opt(v));
    }
    f.push(m.locked.map(flag).unwrap_or_default());
    let lags: Vec<String> = m
        .phase_lags
        .iter()
        .map(|l| l.map_or_else(|| "nan".to_string(), n))
        .collect();
    f.push(lags.join(" "));
    f.push(r.reason.clone().unwrap_or_default());
    // Energy over the window (docs/model.md section 5), after the reason so that the
    // columns before keep their places.
    let w = r.energy.energy.window.as_ref();
    f.push(opt(r.energy.cost_of_transport));
    f.push(opt(w.map(|w| w.actuator_work)));
    f.push(opt(w.map(|w| w.positive_actuator_work)));
    f
}

/// `sweep.csv`: `index`, the keys, `status` (`ok`/`failed`/`interrupted`/`skipped`),
/// `oscillating`, `regime` (empty for a point not run), `period`, `crawl_speed`, `stride`,
/// `max_abs_voltage`, `max_abs_strain`, `wave_speed`, `locked`, `phase_lags`
/// (space-separated), `reason`, `cost_of_transport`, `actuator_work`,
/// `positive_actuator_work` (over the window); empty fields where a
/// measure does not exist. Written with the csv crate: a field is quoted only when it
/// holds a comma, a quote or a line break (a failure reason can), so it reads back as it
/// was ([`crate::output::read_csv`]).
pub fn csv(s: &Sweep, rows: &[Row]) -> String {
    csv_text(
        csv_header(s),
        rows.iter().enumerate().map(|(i, r)| csv_fields(i, r)),
    )
}

/// The text of a sweep.csv of this header and these records, written as [`csv`] writes
/// them (a shard's rows with their indices in the whole sweep, merged rows).
pub fn csv_text<R, F>(header: Vec<String>, records: R) -> String
where
    R: IntoIterator<Item = Vec<F>>,
    F: AsRef<[u8]>,
{
    let mut w = crate::output::csv_writer();
    w.write_record(&header)
        .expect("writing CSV into memory cannot fail");
    for fields in records {
        w.write_record(&fields)
            .expect("writing CSV into memory cannot fail");
    }
    let bytes = w.into_inner().expect("flushing into memory cannot fail");
    String::from_utf8(bytes).expect("CSV of UTF-8 fields is UTF-8")
}

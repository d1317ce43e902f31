//! The figures of a sweep directory: each gait measure against the swept key, or as a
//! heatmap over a two-key grid.

use std::path::{Path, PathBuf};

use plotters::style::{Color, RGBColor};
use serde_json::Value;

use super::draw::{
    extent, fmt_num, padded, palette, render, Cell, CellMap, ColourScale, LineChart, Marker, Series,
};
use super::{read_text, sanitize, Csv, PlotError};
// The columns after the swept keys, in order (what the sweep writes).
use crate::sweep::CSV_TAIL as TAIL;

/// A gait measure of `sweep.csv`: column name and axis label.
struct Metric {
    column: &'static str,
    label: &'static str,
}

/// The measures drawn against a key.
const METRICS: [Metric; 6] = [
    Metric {
        column: "period",
        label: "period (units of t*)",
    },
    Metric {
        column: "crawl_speed",
        label: "crawl speed (units of l*/t*)",
    },
    Metric {
        column: "stride",
        label: "stride (units of l*)",
    },
    Metric {
        column: "max_abs_voltage",
        label: "max |V_i| (units of V*)",
    },
    Metric {
        column: "max_abs_strain",
        label: "max |S_i| (units of l*)",
    },
    Metric {
        column: "wave_speed",
        label: "wave speed (units of l*/t*)",
    },
];

/// The measures drawn as heatmaps over a two-key grid.
const HEATMAP_METRICS: [&str; 3] = ["period", "crawl_speed", "wave_speed"];

/// One swept key's values: numbers, or (when any value is not a number) categories in
/// order of first appearance.
#[derive(Clone, Debug, PartialEq)]
enum Axis {
    Numeric(Vec<f64>),
    Categorical {
        names: Vec<String>,
        /// Per point, the index into `names`.
        pos: Vec<f64>,
    },
}

impl Axis {
    fn new(raw: &[String]) -> Self {
        let nums: Option<Vec<f64>> = raw
            .iter()
            .map(|s| s.parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect();
        match nums {
            Some(v) => Axis::Numeric(v),
            None => {
                let mut names: Vec<String> = Vec::new();
                let pos = raw
                    .iter()
                    .map(|s| match names.iter().position(|n| n == s) {
                        Some(k) => k as f64,
                        None => {
                            names.push(s.clone());
                            (names.len() - 1) as f64
                        }
                    })
                    .collect();
                Axis::Categorical { names, pos }
            }
        }
    }

    /// The position of point `k` on the axis.
    fn at(&self, k: usize) -> f64 {
        match self {
            Axis::Numeric(v) => v[k],
            Axis::Categorical { pos, .. } => pos[k],
        }
    }

    /// The value of point `k` as text.
    fn text(&self, k: usize) -> String {
        match self {
            Axis::Numeric(v) => fmt_num(v[k]),
            Axis::Categorical { names, pos } => names[pos[k] as usize].clone(),
        }
    }

    /// Logarithmic when every value is positive and they span more than a factor 50.
    fn log(&self) -> bool {
        match self {
            Axis::Numeric(v) => {
                let (lo, hi) = extent(v.iter().copied()).unwrap_or((0.0, 0.0));
                lo > 0.0 && hi / lo > 50.0
            }
            Axis::Categorical { .. } => false,
        }
    }

    /// The distinct values in axis order (ascending numbers, categories as they came),
    /// as positions and their labels.
    fn distinct(&self) -> Vec<(f64, String)> {
        match self {
            Axis::Numeric(v) => {
                let mut d: Vec<f64> = v.clone();
                d.sort_by(f64::total_cmp);
                d.dedup();
                d.into_iter().map(|x| (x, fmt_num(x))).collect()
            }
            Axis::Categorical { names, .. } => names
                .iter()
                .enumerate()
                .map(|(k, n)| (k as f64, n.clone()))
                .collect(),
        }
    }
}

/// One row of `sweep.csv`.
#[derive(Clone, Debug, PartialEq)]
struct Point {
    ok: bool,
    oscillating: Option<bool>,
    /// In the order of [`METRICS`].
    metrics: [Option<f64>; 6],
}

/// The inputs of a sweep directory, read and checked.
pub(super) struct SweepInput {
    keys: Vec<String>,
    axes: Vec<Axis>,
    grid: bool,
    points: Vec<Point>,
}

impl SweepInput {
    /// Read `sweep.csv` and `sweep.json` of `dir`.
    pub(super) fn read(dir: &Path) -> Result<Self, PlotError> {
        let csv_path = dir.join("sweep.csv");
        let json_path = dir.join("sweep.json");
        let text = read_text(&csv_path)?;
        let csv = Csv::parse(&csv_path, &text)?;
        let h = &csv.header;
        let hl = csv.header_line;
        if h.first().map(String::as_str) != Some("index") {
            return Err(csv.error(hl, "the first column must be `index`"));
        }
        let Some(status) = h.iter().position(|c| c == "status") else {
            return Err(csv.error(hl, "no `status` column"));
        };
        if h[status..] != TAIL {
            return Err(csv.error(
                hl,
                format!(
                    "columns after the swept keys are `{}`, expected `{}`",
                    h[status..].join(","),
                    TAIL.join(",")
                ),
            ));
        }
        let keys: Vec<String> = h[1..status].iter().map(|s| s.to_string()).collect();
        if keys.is_empty() {
            return Err(csv.error(hl, "no swept key between `index` and `status`"));
        }

        let (json_keys, grid) = read_json(&json_path)?;
        if json_keys != keys {
            return Err(PlotError::Content {
                path: json_path,
                what: format!(
                    "keys {json_keys:?} do not match the swept columns of sweep.csv {keys:?}"
                ),
            });
        }

        let mut raw: Vec<Vec<String>> = vec![Vec::with_capacity(csv.rows.len()); keys.len()];
        let mut points = Vec::with_capacity(csv.rows.len());
        for (line, row) in &csv.rows {
            let line = *line;
            let f = csv.fields(line, row)?;
            for (k, r) in raw.iter_mut().enumerate() {
                r.push(f[1 + k].to_string());
            }
            let col = |name: &str| status + TAIL.iter().position(|&c| c == name).unwrap_or(0);
            let ok = match f[status] {
                "ok" => true,
                "failed" | "interrupted" | "skipped" => false,
                other => {
                    return Err(csv.error(
                        line,
                        format!(
                            "column `status`: `{other}`, expected `ok`, `failed`, `interrupted` or `skipped`"
                        ),
                    ))
                }
            };
            let oscillating = match f[col("oscillating")] {
                "" => None,
                "true" => Some(true),
                "false" => Some(false),
                other => {
                    return Err(csv.error(
                        line,
                        format!("column `oscillating`: `{other}`, expected true or false"),
                    ))
                }
            };
            let mut metrics = [None; 6];
            for (m, slot) in METRICS.iter().zip(metrics.iter_mut()) {
                let c = col(m.column);
                *slot = match f[c] {
                    "" => None,
                    s => Some(csv.number(line, c, s)?).filter(|v| v.is_finite()),
                };
            }
            points.push(Point {
                ok,
                oscillating,
                metrics,
            });
        }
        if points.is_empty() {
            return Err(csv.error(hl, "no points after the header"));
        }
        // A key with one value is a setting of the sweep, not an axis of its figures.
        let varied: Vec<usize> = (0..keys.len())
            .filter(|&k| raw[k].iter().any(|v| *v != raw[k][0]))
            .collect();
        let varied = if varied.is_empty() { vec![0] } else { varied };
        Ok(SweepInput {
            axes: varied.iter().map(|&k| Axis::new(&raw[k])).collect(),
            keys: varied.iter().map(|&k| keys[k].clone()).collect(),
            grid,
            points,
        })
    }

    /// Write every figure into `out`.
    pub(super) fn plot(&self, out: &Path) -> Result<Vec<PathBuf>, PlotError> {
        let mut written = Vec::new();
        if self.keys.len() == 2 && self.grid {
            for name in HEATMAP_METRICS {
                let m = METRICS.iter().position(|m| m.column == name).unwrap_or(0);
                if let Some(p) = self.heatmap(out, m)? {
                    written.push(p);
                }
            }
        } else {
            for m in 0..METRICS.len() {
                if let Some(p) = self.against_first_key(out, m)? {
                    written.push(p);
                }
            }
        }
        Ok(written)
    }

    /// Measure `m` against the first key: one series, or (a grid of more keys) one per
    /// combination of the other keys. `None` when the measure has no value anywhere.
    fn against_first_key(&self, out: &Path, m: usize) -> Result<Option<PathBuf>, PlotError> {
        let metric = &METRICS[m];
        let axis = &self.axes[0];
        let values: Vec<Option<f64>> = self.points.iter().map(|p| p.metrics[m]).collect();
        let Some(ext) = extent(values.iter().flatten().copied()) else {
            return Ok(None);
        };
        let (y0, y1) = padded(Some(ext), 0.06);
        // Room at the bottom for the points without a value.
        let bottom = y0 - 0.08 * (y1 - y0);
        let (y0, y1) = (bottom - 0.03 * (y1 - y0), y1);

        // Groups: by the values of the other keys in a grid of 3+ keys, else one group.
        let grouped = self.grid && self.keys.len() > 2;
        // In order of first appearance.
        let mut groups: Vec<(Vec<String>, Vec<usize>)> = Vec::new();
        for k in 0..self.points.len() {
            let g = if grouped {
                (1..self.keys.len()).map(|a| self.axes[a].text(k)).collect()
            } else {
                Vec::new()
            };
            match groups.iter_mut().find(|e| e.0 == g) {
                Some(e) => e.1.push(k),
                None => groups.push((g, vec![k])),
            }
        }

        let mut chart = LineChart {
            title: format!("sweep: {} vs {}", metric.column, self.keys[0]),
            x_label: self.keys[0].clone(),
            y_label: metric.label.into(),
            log_x: axis.log(),
            y_range: Some((y0, y1)),
            x_categories: match axis {
                Axis::Categorical { names, .. } => Some(names.clone()),
                Axis::Numeric(_) => None,
            },
            ..LineChart::default()
        };
        let ng = groups.len();
        let mut still_labelled = false;
        for (g, (name, members)) in groups.iter().enumerate() {
            let c = if grouped {
                palette(g, ng)
            } else {
                RGBColor(31, 119, 180)
            };
            let mut line: Vec<(f64, f64)> = members
                .iter()
                .filter_map(|&k| values[k].map(|v| (axis.at(k), v)))
                .collect();
            line.sort_by(|a, b| a.0.total_cmp(&b.0));
            let label = if grouped { Some(name.join(", ")) } else { None };
            chart.series.push(Series::line(label, c.mix(0.6), 1, line));
            let osc: Vec<(f64, f64)> = members
                .iter()
                .filter(|&&k| self.points[k].oscillating == Some(true))
                .filter_map(|&k| values[k].map(|v| (axis.at(k), v)))
                .collect();
            let still: Vec<(f64, f64)> = members
                .iter()
                .filter(|&&k| self.points[k].oscillating != Some(true))
                .filter_map(|&k| values[k].map(|v| (axis.at(k), v)))
                .collect();
            let osc_label = (!grouped && !osc.is_empty()).then(|| "oscillating".to_string());
            chart
                .series
                .push(Series::markers(osc_label, c.to_rgba(), Marker::Dot, 4, osc));
            let still_label =
                (!still.is_empty() && !still_labelled).then(|| "not oscillating".to_string());
            still_labelled |= still_label.is_some();
            chart.series.push(Series::markers(
                still_label,
                RGBColor(255, 127, 14).to_rgba(),
                Marker::Ring,
                5,
                still,
            ));
        }
        // Points without a value, as crosses at the bottom.
        let missing: Vec<(f64, f64)> = (0..self.points.len())
            .filter(|&k| values[k].is_none())
            .map(|k| (axis.at(k), bottom))
            .collect();
        let failed = self.points.iter().filter(|p| !p.ok).count();
        if !missing.is_empty() {
            chart.notes.push(format!(
                "{} of {} points have no {} (crosses at the bottom): {} failed, the others \
                 not oscillating",
                missing.len(),
                self.points.len(),
                metric.column,
                failed.min(missing.len()),
            ));
            chart.series.push(Series::markers(
                Some("no value".into()),
                RGBColor(214, 39, 40).to_rgba(),
                Marker::Cross,
                5,
                missing,
            ));
        }
        if grouped {
            chart.notes.insert(
                0,
                format!(
                    "one line per value of ({}), as labelled",
                    self.keys[1..].join(", ")
                ),
            );
        }
        if self.keys.len() > 1 && !grouped {
            chart.notes.push(format!(
                "zipped sweep: {} vary together with {}",
                self.keys[1..].join(", "),
                self.keys[0]
            ));
        }
        if chart.log_x {
            chart
                .notes
                .push(format!("logarithmic {} axis", self.keys[0]));
        }
        let name = format!("{}_vs_{}.svg", metric.column, sanitize(&self.keys[0]));
        render(&out.join(name), |a| chart.draw(a)).map(Some)
    }

    /// Measure `m` over the two-key grid. `None` when it has no value anywhere.
    fn heatmap(&self, out: &Path, m: usize) -> Result<Option<PathBuf>, PlotError> {
        let metric = &METRICS[m];
        let values: Vec<Option<f64>> = self.points.iter().map(|p| p.metrics[m]).collect();
        if values.iter().all(Option::is_none) {
            return Ok(None);
        }
        let (xs, ys) = (self.axes[0].distinct(), self.axes[1].distinct());
        let index = |d: &[(f64, String)], v: f64| d.iter().position(|e| e.0 == v).unwrap_or(0);
        // Every grid cell, grey unless a point gives it a value.
        let mut grid: Vec<Option<f64>> = vec![None; xs.len() * ys.len()];
        for (k, v) in values.iter().enumerate() {
            let (i, j) = (
                index(&xs, self.axes[0].at(k)),
                index(&ys, self.axes[1].at(k)),
            );
            grid[j * xs.len() + i] = *v;
        }
        let cells = (0..ys.len())
            .flat_map(|j| (0..xs.len()).map(move |i| (i, j)))
            .map(|(i, j)| Cell {
                x: (i as f64 - 0.5, i as f64 + 0.5),
                y: (j as f64 - 0.5, j as f64 + 0.5),
                value: grid[j * xs.len() + i],
            })
            .collect();
        let map = CellMap {
            title: format!(
                "sweep: {} over {} x {}",
                metric.column, self.keys[0], self.keys[1]
            ),
            x_label: self.keys[0].clone(),
            y_label: self.keys[1].clone(),
            bar_label: metric.label.into(),
            cells,
            x_range: (-0.5, xs.len() as f64 - 0.5),
            y_range: (-0.5, ys.len() as f64 - 0.5),
            x_categories: Some(xs.into_iter().map(|e| e.1).collect()),
            y_categories: Some(ys.into_iter().map(|e| e.1).collect()),
            scale: ColourScale::for_values(values.iter().flatten().copied(), false),
        };
        let name = format!("{}_heatmap.svg", metric.column);
        render(&out.join(name), |a| map.draw(a)).map(Some)
    }
}

/// `keys` and whether `mode` is `grid` (anything else, `zip`, is not).
fn read_json(path: &Path) -> Result<(Vec<String>, bool), PlotError> {
    let text = read_text(path)?;
    let v: Value = serde_json::from_str(&text).map_err(|source| PlotError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |what: &str| PlotError::Content {
        path: path.to_path_buf(),
        what: what.into(),
    };
    let keys = v
        .get("keys")
        .and_then(Value::as_array)
        .and_then(|a| {
            a.iter()
                .map(|k| k.as_str().map(str::to_string))
                .collect::<Option<Vec<_>>>()
        })
        .ok_or_else(|| bad("key `keys`: missing or not a list of strings"))?;
    let grid = match v.get("mode").and_then(Value::as_str) {
        Some("grid") => true,
        Some("zip") => false,
        _ => return Err(bad("key `mode`: missing or not \"grid\" or \"zip\"")),
    };
    Ok((keys, grid))
}

//! The figures of a run directory: trajectories, switch events, the limit cycle and, for
//! chains, the strain kymograph.

use std::path::{Path, PathBuf};

use plotters::style::{Color, RGBColor, BLACK};
use serde_json::Value;

use super::draw::{
    self, decimate, extent, interval, palette, render, Cell, CellMap, ColourScale, LineChart,
    Marker, Series, REF_FOLD, REF_LAND,
};
use super::{read_text, Csv, PlotError};

/// Points per series of a time plot: at most twice this (min and max per bucket).
const BUCKETS: usize = 1500;
/// At most this many time columns in the kymograph.
const KYMO_COLUMNS: usize = 800;
/// At most this many points per segment in the limit cycle.
const CYCLE_POINTS: usize = 5000;

/// What the figures need of `summary.json`.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Summary {
    pub(super) topology: String,
    pub(super) segments: usize,
    pub(super) method: String,
    pub(super) v_fold: Option<f64>,
    v_switch_plus: Option<f64>,
    pub(super) s_switch: Option<f64>,
    window: Option<(f64, f64)>,
    /// The limit-cycle period, when the run measured one.
    pub(super) period: Option<f64>,
    /// The `[at, until)` of every injected fault (`until` infinite when it never ends).
    pub(super) faults: Vec<(f64, f64)>,
    /// Segment 1's friction law `(pi_f, pi_eps, nf)`, when summary.json has `params`.
    friction: Option<(f64, f64, f64)>,
    /// Whether the run completed (`complete`; true when absent), and its crawl and wave
    /// speeds when finite (`crawl_speed`, `wave_speed`; absent or null: none).
    pub(super) complete: bool,
    pub(super) crawl_speed: Option<f64>,
    pub(super) wave_speed: Option<f64>,
}

impl Summary {
    fn read(path: &Path) -> Result<Self, PlotError> {
        let text = read_text(path)?;
        let v: Value = serde_json::from_str(&text).map_err(|source| PlotError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        let bad = |what: String| PlotError::Content {
            path: path.to_path_buf(),
            what,
        };
        if !v.is_object() {
            return Err(bad("expected a JSON object".into()));
        }
        let segments = match v.get("segments").and_then(Value::as_u64) {
            Some(n) if n >= 1 => n as usize,
            _ => {
                return Err(bad(
                    "key `segments`: missing or not a positive integer".into()
                ))
            }
        };
        let string = |key: &str| -> Result<String, PlotError> {
            match v.get(key) {
                Some(Value::String(s)) => Ok(s.clone()),
                _ => Err(bad(format!("key `{key}`: missing or not a string"))),
            }
        };
        let topology = string("topology")?;
        let method = string("method")?;
        let Some(cf) = v.get("closed_form").and_then(Value::as_object) else {
            return Err(bad("key `closed_form`: missing or not an object".into()));
        };
        // A closed-form level may be null (not finite); its lines are then left out.
        let level = |key: &str| -> Result<Option<f64>, PlotError> {
            match cf.get(key) {
                Some(Value::Null) => Ok(None),
                Some(x) if x.is_number() => Ok(x.as_f64().filter(|x| x.is_finite())),
                _ => Err(bad(format!(
                    "key `closed_form.{key}`: missing or not a number"
                ))),
            }
        };
        let window = match v.get("window") {
            None | Some(Value::Null) => None,
            Some(Value::Array(a))
                if a.len() == 2 && a.iter().all(|x| x.as_f64().is_some_and(f64::is_finite)) =>
            {
                let (t0, t1) = (a[0].as_f64().unwrap_or(0.0), a[1].as_f64().unwrap_or(0.0));
                if t1 < t0 {
                    return Err(bad(format!(
                        "key `window`: [{t0}, {t1}] ends before it starts"
                    )));
                }
                Some((t0, t1))
            }
            Some(_) => return Err(bad("key `window`: expected null or [t0, t1]".into())),
        };
        let period = match v.get("period") {
            None | Some(Value::Null) => None,
            Some(x) => match x.as_f64() {
                Some(p) if p.is_finite() && p > 0.0 => Some(p),
                _ => {
                    return Err(bad(
                        "key `period`: expected null or a positive number".into()
                    ))
                }
            },
        };
        let faults = v
            .get("faults")
            .and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(|f| {
                        let at = f.get("at")?.as_f64()?;
                        let until = f
                            .get("until")
                            .and_then(Value::as_f64)
                            .unwrap_or(f64::INFINITY);
                        Some((at, until))
                    })
                    .collect()
            })
            .unwrap_or_default();
        let measure = |k: &str| v.get(k).and_then(Value::as_f64).filter(|x| x.is_finite());
        let group = |k: &str| v.pointer(&format!("/params/0/{k}")).and_then(Value::as_f64);
        let friction = match (group("pi_f"), group("pi_eps"), group("nf")) {
            (Some(f), Some(e), Some(nf)) if f.is_finite() && e > 0.0 && nf.is_finite() => {
                Some((f, e, nf))
            }
            _ => None,
        };
        Ok(Summary {
            topology,
            segments,
            method,
            v_fold: level("v_fold")?,
            v_switch_plus: level("v_switch_plus")?,
            s_switch: level("s_switch")?,
            window,
            period,
            faults,
            friction,
            complete: v.get("complete").and_then(Value::as_bool).unwrap_or(true),
            crawl_speed: measure("crawl_speed"),
            wave_speed: measure("wave_speed"),
        })
    }
}

/// `trajectory.csv`, by column.
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct Trajectory {
    pub(super) t: Vec<f64>,
    /// `x[j]`: positions of mass j = 0..N.
    pub(super) x: Vec<Vec<f64>>,
    /// `v[j]`: velocities of mass j = 0..N.
    v: Vec<Vec<f64>>,
    /// `volt[i - 1]`: voltage of segment i = 1..N.
    pub(super) volt: Vec<Vec<f64>>,
}

impl Trajectory {
    fn read(path: &Path, n: usize) -> Result<Self, PlotError> {
        let text = read_text(path)?;
        let csv = Csv::parse(path, &text)?;
        let mut expected = vec!["t".to_string()];
        expected.extend((0..=n).map(|j| format!("x{j}")));
        expected.extend((0..=n).map(|j| format!("v{j}")));
        expected.extend((1..=n).map(|i| format!("V{i}")));
        if csv.header != expected {
            return Err(csv.error(
                csv.header_line,
                format!(
                    "header `{}`, expected `{}` for the {n} segments of summary.json",
                    csv.header.join(","),
                    expected.join(",")
                ),
            ));
        }
        let mut tr = Trajectory {
            t: Vec::with_capacity(csv.rows.len()),
            x: vec![Vec::with_capacity(csv.rows.len()); n + 1],
            v: vec![Vec::with_capacity(csv.rows.len()); n + 1],
            volt: vec![Vec::with_capacity(csv.rows.len()); n],
        };
        for (line, row) in &csv.rows {
            let line = *line;
            let f = csv.fields(line, row)?;
            let num = |c: usize| csv.number(line, c, f[c]);
            let t = num(0)?;
            if !t.is_finite() {
                return Err(csv.error(line, format!("column `t`: `{}` is not finite", f[0])));
            }
            if tr.t.last().is_some_and(|&last| t < last) {
                return Err(csv.error(line, format!("column `t`: {t} goes back in time")));
            }
            tr.t.push(t);
            for j in 0..=n {
                tr.x[j].push(num(1 + j)?);
                tr.v[j].push(num(2 + n + j)?);
            }
            for i in 0..n {
                tr.volt[i].push(num(3 + 2 * n + i)?);
            }
        }
        if tr.t.is_empty() {
            return Err(csv.error(csv.header_line, "no samples after the header".to_string()));
        }
        Ok(tr)
    }

    /// `S_i = x_i - x_(i-1)`, i = 1..N.
    fn strains(&self) -> Vec<Vec<f64>> {
        (1..self.x.len())
            .map(|i| {
                self.x[i]
                    .iter()
                    .zip(&self.x[i - 1])
                    .map(|(a, b)| a - b)
                    .collect()
            })
            .collect()
    }
}

/// One row of `events.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Event {
    segment: usize,
    t: f64,
    up: bool,
}

fn read_events(path: &Path, n: usize) -> Result<Vec<Event>, PlotError> {
    let text = read_text(path)?;
    let csv = Csv::parse(path, &text)?;
    if csv.header != ["segment", "t", "direction"] {
        return Err(csv.error(
            csv.header_line,
            format!(
                "header `{}`, expected `segment,t,direction`",
                csv.header.join(",")
            ),
        ));
    }
    let mut events = Vec::with_capacity(csv.rows.len());
    for (line, row) in &csv.rows {
        let line = *line;
        let f = csv.fields(line, row)?;
        let segment = match f[0].parse::<usize>() {
            Ok(i) if (1..=n).contains(&i) => i,
            _ => {
                return Err(csv.error(
                    line,
                    format!("column `segment`: `{}` is not a segment id (1..={n})", f[0]),
                ))
            }
        };
        let t = csv.number(line, 1, f[1])?;
        let up = match f[2] {
            "up" => true,
            "down" => false,
            other => {
                return Err(csv.error(
                    line,
                    format!("column `direction`: `{other}`, expected `up` or `down`"),
                ))
            }
        };
        events.push(Event { segment, t, up });
    }
    Ok(events)
}

/// The inputs of a run directory, read and checked.
pub(super) struct RunInput {
    pub(super) summary: Summary,
    pub(super) traj: Trajectory,
    events: Vec<Event>,
}

impl RunInput {
    /// Read `summary.json`, `trajectory.csv` and `events.csv` of `dir`.
    pub(super) fn read(dir: &Path) -> Result<Self, PlotError> {
        let summary = Summary::read(&dir.join("summary.json"))?;
        let n = summary.segments;
        let traj = Trajectory::read(&dir.join("trajectory.csv"), n)?;
        let events = read_events(&dir.join("events.csv"), n)?;
        Ok(RunInput {
            summary,
            traj,
            events,
        })
    }

    fn n(&self) -> usize {
        self.summary.segments
    }

    fn title(&self, what: &str) -> String {
        let s = &self.summary;
        format!("{}: {what} (N = {}, {})", s.topology, s.segments, s.method)
    }

    fn time_range(&self) -> (f64, f64) {
        let t = &self.traj.t;
        (t[0], t[t.len() - 1])
    }

    fn mass_label(&self, j: usize) -> String {
        let n = self.n();
        match j {
            0 => "x_0 (tail)".to_string(),
            j if j == n => format!("x_{j} (head)"),
            j => format!("x_{j}"),
        }
    }

    /// Write every figure into `out`; the kymograph over `window` (default: the last four
    /// periods, or the whole run when it has no period).
    pub(super) fn plot(
        &self,
        out: &Path,
        window: Option<(f64, f64)>,
    ) -> Result<Vec<PathBuf>, PlotError> {
        let window = self.kymograph_window(window)?;
        let mut written = vec![
            self.positions(out)?,
            self.velocities(out)?,
            self.strains(out)?,
            self.voltages(out)?,
            self.limit_cycle(out)?,
            self.limit_cycle_3d(out)?,
        ];
        if let Some(law) = self.summary.friction {
            written.push(super::paper::friction_law(
                out,
                &self.summary.topology,
                law,
            )?);
        }
        if self.n() >= 2 {
            written.push(self.kymograph(out, window)?);
        }
        Ok(written)
    }

    fn time_chart(&self, what: &str, y_label: &str) -> LineChart {
        LineChart {
            title: self.title(what),
            x_label: "t (units of t*)".into(),
            y_label: y_label.into(),
            x_range: Some(self.time_range()),
            ..LineChart::default()
        }
    }

    fn positions(&self, out: &Path) -> Result<PathBuf, PlotError> {
        let n = self.n();
        let mut chart = self.time_chart("mass positions x_j(t)", "x_j (units of l*)");
        for (j, x) in self.traj.x.iter().enumerate() {
            chart.series.push(Series::line(
                Some(self.mass_label(j)),
                palette(j, n + 1).to_rgba(),
                2,
                decimate(&self.traj.t, x, BUCKETS),
            ));
        }
        render(&out.join("positions.svg"), |a| chart.draw(a))
    }

    fn velocities(&self, out: &Path) -> Result<PathBuf, PlotError> {
        let n = self.n();
        let mut chart = self.time_chart("mass velocities v_j(t)", "v_j (units of l*/t*)");
        for (j, v) in self.traj.v.iter().enumerate() {
            chart.series.push(Series::line(
                Some(format!("v_{j}")),
                palette(j, n + 1).to_rgba(),
                1,
                decimate(&self.traj.t, v, BUCKETS),
            ));
        }
        render(&out.join("velocities.svg"), |a| chart.draw(a))
    }

    /// Dashed lines at `+-level`, labelled once.
    fn levels(
        &self,
        chart: &mut LineChart,
        level: Option<f64>,
        name: &str,
        c: RGBColor,
        dash: i32,
    ) {
        if let Some(l) = level {
            let tr = self.time_range();
            let label = format!("±{name} = {}", draw::fmt_num(l));
            chart
                .series
                .push(Series::hline(Some(label), c, dash, l, tr));
            chart.series.push(Series::hline(None, c, dash, -l, tr));
        }
    }

    fn strains(&self, out: &Path) -> Result<PathBuf, PlotError> {
        let n = self.n();
        let mut chart = self.time_chart(
            "segment strains S_i(t)",
            "S_i = x_i - x_(i-1) (units of l*)",
        );
        for (i, s) in self.traj.strains().iter().enumerate() {
            chart.series.push(Series::line(
                Some(format!("S_{}", i + 1)),
                palette(i, n).to_rgba(),
                2,
                decimate(&self.traj.t, s, BUCKETS),
            ));
        }
        self.levels(&mut chart, self.summary.s_switch, "s_switch", REF_FOLD, 10);
        chart
            .notes
            .push("dashed: closed-form switching strain (singular limit, segment 1)".into());
        render(&out.join("strains.svg"), |a| chart.draw(a))
    }

    fn voltages(&self, out: &Path) -> Result<PathBuf, PlotError> {
        let n = self.n();
        let mut chart = self.time_chart("voltages V_i(t)", "V_i (units of V*)");
        for (i, v) in self.traj.volt.iter().enumerate() {
            chart.series.push(Series::line(
                Some(format!("V_{}", i + 1)),
                palette(i, n).to_rgba(),
                2,
                decimate(&self.traj.t, v, BUCKETS),
            ));
        }
        self.levels(
            &mut chart,
            self.summary.v_switch_plus,
            "V_switch+",
            REF_LAND,
            5,
        );
        self.levels(&mut chart, self.summary.v_fold, "V_fold", REF_FOLD, 10);
        // Switch events at V = 0, coloured by segment; legend entries in black.
        let (t0, t1) = self.time_range();
        for (up, name) in [(true, "up switch"), (false, "down switch")] {
            let m = if up { Marker::Up } else { Marker::Down };
            let mut first = true;
            for i in 1..=n {
                let pts: Vec<(f64, f64)> = self
                    .events
                    .iter()
                    .filter(|e| e.up == up && e.segment == i && e.t >= t0 && e.t <= t1)
                    .map(|e| (e.t, 0.0))
                    .collect();
                if !pts.is_empty() {
                    let c = palette(i - 1, n).to_rgba();
                    chart.series.push(Series::markers(None, c, m, 5, pts));
                    first = false;
                }
            }
            if !first {
                chart.series.push(Series::markers(
                    Some(name.into()),
                    BLACK.to_rgba(),
                    m,
                    5,
                    vec![],
                ));
            }
        }
        chart.notes.push(
            "dashed: closed-form switch levels (singular limit, segment 1); \
             triangles: switch events of events.csv, at V = 0"
                .into(),
        );
        render(&out.join("voltages.svg"), |a| chart.draw(a))
    }

    /// The sample range of the measuring window, else the last half of the run.
    fn cycle_samples(&self) -> (std::ops::Range<usize>, String) {
        let t = &self.traj.t;
        if let Some((a, b)) = self.summary.window {
            let lo = t.partition_point(|&x| x < a);
            let hi = t.partition_point(|&x| x <= b);
            if hi >= lo + 2 {
                return (lo..hi, format!("measuring window t in {}", interval(a, b)));
            }
        }
        let lo = t.len() / 2;
        let note = if self.summary.window.is_some() {
            "last half of the run (the window holds fewer than 2 samples)"
        } else {
            "last half of the run (no measuring window)"
        };
        (
            lo..t.len(),
            format!("{note}: t in {}", interval(t[lo], t[t.len() - 1])),
        )
    }

    /// The paper's Fig. 3a: segment 1's orbit in `(S_1, W_1, V_1)` over the slow
    /// manifold (a surface independent of the strain rate `W_1 = v_1 - v_0`).
    fn limit_cycle_3d(&self, out: &Path) -> Result<PathBuf, PlotError> {
        let (range, note) = self.cycle_samples();
        let strains = self.traj.strains();
        let stride = range.len().div_ceil(CYCLE_POINTS).max(1);
        let orbit: Vec<(f64, f64, f64)> = range
            .step_by(stride)
            .map(|k| {
                (
                    strains[0][k],
                    self.traj.v[1][k] - self.traj.v[0][k],
                    self.traj.volt[0][k],
                )
            })
            .collect();
        let manifold = match (self.summary.v_fold, self.summary.s_switch) {
            (Some(vf), Some(s)) if vf > 0.0 => Some((vf, s, self.summary.v_switch_plus)),
            _ => None,
        };
        super::paper::limit_cycle_3d(
            &out.join("limit_cycle_3d.svg"),
            &format!(
                "{}: segment 1's orbit on the slow manifold",
                self.summary.topology
            ),
            &orbit,
            manifold,
            &note,
        )
    }

    fn limit_cycle(&self, out: &Path) -> Result<PathBuf, PlotError> {
        let n = self.n();
        let (range, note) = self.cycle_samples();
        let strains = self.traj.strains();
        let stride = range.len().div_ceil(CYCLE_POINTS).max(1);
        let mut chart = LineChart {
            title: format!(
                "{}: limit cycle in (S_i, V_i) (N = {n})",
                self.summary.topology
            ),
            x_label: "S_i = x_i - x_(i-1) (strain)".into(),
            y_label: "V_i (voltage)".into(),
            ..LineChart::default()
        };
        // Segment 1 at full strength; the others lighter (and translucent) over it.
        for (i, (s, v)) in strains.iter().zip(&self.traj.volt).enumerate() {
            let pts: Vec<(f64, f64)> = range
                .clone()
                .step_by(stride)
                .map(|k| (s[k], v[k]))
                .collect();
            let (c, w) = if i == 0 {
                (palette(0, n).to_rgba(), 2)
            } else {
                (palette(i, n).mix(0.4), 1)
            };
            chart.series.push(Series::line(
                Some(format!("(S_{0}, V_{0})", i + 1)),
                c,
                w,
                pts,
            ));
        }
        if let (Some(vf), Some(s)) = (self.summary.v_fold, self.summary.s_switch) {
            let vl = self.summary.v_switch_plus.unwrap_or(2.0 * vf).max(vf);
            let m = 80;
            let manifold: Vec<(f64, f64)> = (0..=m)
                .map(|k| {
                    let v = -1.1 * vl + 2.2 * vl * k as f64 / m as f64;
                    let u = v / vf;
                    (0.5 * s * (3.0 * u - u * u * u), v)
                })
                .collect();
            chart.series.push(Series {
                label: Some("slow manifold".into()),
                color: REF_LAND.to_rgba(),
                stroke: draw::Stroke::Dashed(1, 6, 4),
                points: manifold,
            });
            chart.series.push(Series::markers(
                Some("folds (±s_sw, ±V_fold)".into()),
                REF_FOLD.to_rgba(),
                Marker::Diamond,
                6,
                vec![(s, vf), (-s, -vf)],
            ));
            if let Some(vp) = self.summary.v_switch_plus {
                chart.series.push(Series::markers(
                    Some("landings (±s_sw, ∓V_sw+)".into()),
                    REF_FOLD.to_rgba(),
                    Marker::Ring,
                    6,
                    vec![(s, -vp), (-s, vp)],
                ));
            }
            chart.notes.push(
                "slow manifold S = s_switch (3u - u^3)/2, u = V/V_fold (closed form, segment 1)"
                    .into(),
            );
            // Keep the view on the orbit: the manifold's far ends may not count.
            let orbit = extent(
                chart.series[..n]
                    .iter()
                    .flat_map(|s| s.points.iter().map(|p| p.0)),
            );
            let corners = (-s.abs(), s.abs());
            chart.x_range = Some(draw::padded(
                Some(match orbit {
                    Some((a, b)) => (a.min(corners.0), b.max(corners.1)),
                    None => corners,
                }),
                0.08,
            ));
        }
        chart.notes.push(note);
        render(&out.join("limit_cycle.svg"), |a| chart.draw(a))
    }

    /// The kymograph's time window and how it was chosen: `given` (checked against the
    /// run's time range), or around the faults of a run with faults (three periods before
    /// the first starts to five after the last ends), or the last four periods, or the
    /// whole run.
    pub(super) fn kymograph_window(
        &self,
        given: Option<(f64, f64)>,
    ) -> Result<((f64, f64), &'static str), PlotError> {
        let (first, last) = self.time_range();
        match given {
            Some((a, b)) => {
                if a >= b {
                    return Err(PlotError::Window(format!(
                        "{a}:{b} must start before it ends"
                    )));
                }
                if b < first || a > last {
                    return Err(PlotError::Window(format!(
                        "{a}:{b} lies outside the run's t in [{first}, {last}]"
                    )));
                }
                Ok(((a.max(first), b.min(last)), "--window"))
            }
            None if !self.summary.faults.is_empty() => {
                let p = self.summary.period.unwrap_or(10.0);
                let start = self
                    .summary
                    .faults
                    .iter()
                    .map(|f| f.0)
                    .fold(f64::INFINITY, f64::min);
                let end = self
                    .summary
                    .faults
                    .iter()
                    .map(|f| f.1.min(last))
                    .fold(f64::NEG_INFINITY, f64::max);
                let (a, b) = ((start - 3.0 * p).max(first), (end + 5.0 * p).min(last));
                Ok(if a < b {
                    ((a, b), "around the faults")
                } else {
                    ((first, last), "the whole run")
                })
            }
            None => Ok(match self.summary.period {
                Some(p) if last - 4.0 * p > first => {
                    ((last - 4.0 * p, last), "the last four periods")
                }
                _ => ((first, last), "the whole run"),
            }),
        }
    }

    fn kymograph(
        &self,
        out: &Path,
        ((a, b), chosen): ((f64, f64), &'static str),
    ) -> Result<PathBuf, PlotError> {
        let n = self.n();
        // The samples inside the window (at least two).
        let all = &self.traj.t;
        let lo = all
            .partition_point(|&x| x < a)
            .min(all.len().saturating_sub(2));
        let hi = all.partition_point(|&x| x <= b).max(lo + 2).min(all.len());
        let t = &all[lo..hi];
        let strains: Vec<Vec<f64>> = self
            .traj
            .strains()
            .iter()
            .map(|s| s[lo..hi].to_vec())
            .collect();
        let len = t.len();
        let cols = len.min(KYMO_COLUMNS);
        let bounds: Vec<usize> = (0..=cols).map(|c| c * len / cols).collect();
        let edge = |c: usize| if c < cols { t[bounds[c]] } else { t[len - 1] };
        let mut cells = Vec::with_capacity(n * cols);
        for (i, s) in strains.iter().enumerate() {
            for c in 0..cols {
                let (mut sum, mut k) = (0.0, 0usize);
                for &v in &s[bounds[c]..bounds[c + 1]] {
                    if v.is_finite() {
                        sum += v;
                        k += 1;
                    }
                }
                let (mut x0, x1) = (edge(c), edge(c + 1));
                if x1 <= x0 {
                    // One sample per column at the end: give it a width.
                    x0 = x1 - (t[len - 1] - t[0]).max(1e-9) / cols as f64;
                }
                cells.push(Cell {
                    x: (x0, x1),
                    y: (i as f64 - 0.5, i as f64 + 0.5),
                    value: (k > 0).then(|| sum / k as f64),
                });
            }
        }
        let scale = ColourScale::for_values(strains.iter().flatten().copied(), true);
        let (x0, x1) = draw::padded(extent(cells.iter().flat_map(|c| [c.x.0, c.x.1])), 0.0);
        let map = CellMap {
            title: self.title(&format!(
                "strain kymograph S_i(t), t in [{}, {}] ({chosen})",
                crate::format::shown(t[0]),
                crate::format::shown(t[len - 1])
            )),
            x_label: "t (units of t*)".into(),
            y_label: "segment i (1 = tail)".into(),
            bar_label: "S_i (strain)".into(),
            cells,
            x_range: (x0, x1),
            y_range: (-0.5, n as f64 - 0.5),
            x_categories: None,
            y_categories: Some((1..=n).map(|i| i.to_string()).collect()),
            scale,
        };
        render(&out.join("kymograph.svg"), |a| map.draw(a))
    }
}

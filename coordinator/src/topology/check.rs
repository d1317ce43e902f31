//! The file checker: applies the [`rules`] to the raw file, locating every problem by the
//! [`toml::Spanned`] byte spans, and builds the checked values.

use std::ops::Range;

use segment::model::{Edge, Params, Stimulus};
use toml::Spanned;

use super::checked::{
    CosimScheme, DimensionalSpec, Draft, OverlapSpec, SolverSpec, TimeSpec, Topology,
};
use super::error::{line_col, Problem, TopologyError};
use super::raw::{RawDimensional, RawSolver, RawTime, RawTopology, Table};
use super::rules::{self, Violation};

/// The validation pass: collects problems while building the checked values.
pub(super) struct Checker<'a> {
    text: &'a str,
    problems: Vec<Problem>,
}

/// The `[time]` keys of `scheme = "overlap"` only.
const OVERLAP_KEYS: [&str; 6] = [
    "window",
    "sweeps",
    "ghosts",
    "waveform_tol",
    "waveform_nodes",
    "accept_tol",
];
impl<'a> Checker<'a> {
    pub(super) fn new(text: &'a str) -> Self {
        Checker {
            text,
            problems: Vec::new(),
        }
    }

    pub(super) fn report(&mut self, span: Option<Range<usize>>, message: String) {
        let (line, column) = match span {
            Some(s) => {
                let (l, c) = line_col(self.text, s.start);
                (Some(l), Some(c))
            }
            None => (None, None),
        };
        self.problems.push(Problem {
            line,
            column,
            message,
        });
    }

    /// Report a rule's violation of an item: `label` names the item (with its separator,
    /// `"edge 3: "`, `"[time] "`), `span_of` locates its keys, `whole` is the item's span.
    fn violation(
        &mut self,
        label: &str,
        v: Violation,
        span_of: impl Fn(&str) -> Option<Range<usize>>,
        whole: Option<Range<usize>>,
    ) {
        let span = v.keys.iter().find_map(|k| span_of(k)).or(whole);
        self.report(span, format!("{label}{}", v.message));
    }

    /// `Err(Invalid)` with the problems in file order (unlocated ones first).
    pub(super) fn finish(mut self, source: &str) -> Result<(), TopologyError> {
        if self.problems.is_empty() {
            return Ok(());
        }
        self.problems
            .sort_by_key(|p| (p.line.unwrap_or(0), p.column.unwrap_or(0)));
        Err(TopologyError::Invalid {
            path: source.to_string(),
            problems: self.problems,
        })
    }

    /// A segment id of item `label` in `1..=n` ([`rules::segment_id`]).
    fn segment_id(&mut self, label: &str, v: &Spanned<i64>, n: Option<usize>) -> Option<usize> {
        let id = *v.get_ref();
        match rules::segment_id(label, id, n) {
            Some(m) => {
                self.report(Some(v.span()), m);
                None
            }
            None => usize::try_from(id).ok(),
        }
    }

    fn segments(&mut self, v: Option<&Spanned<i64>>) -> Option<usize> {
        let Some(v) = v else {
            self.report(
                None,
                "segments: required key is missing (the number of segments N, e.g. \
                 `segments = 4`)"
                    .to_string(),
            );
            return None;
        };
        match rules::segments(*v.get_ref()) {
            Some(m) => {
                self.report(Some(v.span()), format!("segments: {m}"));
                None
            }
            None => usize::try_from(*v.get_ref()).ok(),
        }
    }

    fn name(&mut self, v: Option<&Spanned<String>>, default: &str) -> String {
        let Some(v) = v else {
            return default.to_string();
        };
        if let Some(m) = rules::name(v.get_ref()) {
            self.report(Some(v.span()), format!("name: {m}"));
        }
        v.get_ref().clone()
    }

    /// `[time]`; without `scheme`, the overlap scheme when an overlap key is set, else
    /// [`CosimScheme::default_for`] its times.
    fn time(&mut self, raw: Option<&RawTime>) -> TimeSpec {
        let d = TimeSpec::default();
        let Some(raw) = raw else {
            let mut time = TimeSpec {
                scheme_auto: true,
                ..d
            };
            time.scheme = time.effective_scheme();
            return time;
        };
        let value =
            |v: &Option<Spanned<f64>>, default| v.as_ref().map_or(default, |v| *v.get_ref());
        let o = d.overlap;
        let count = |v: &Option<Spanned<i64>>, default: usize| {
            v.as_ref()
                .map_or(i64::try_from(default).unwrap_or(i64::MAX), |v| *v.get_ref())
        };
        let (sweeps, ghosts, nodes) = (
            count(&raw.sweeps, o.sweeps),
            count(&raw.ghosts, o.ghosts),
            count(&raw.waveform_nodes, o.waveform_nodes),
        );
        let as_count = |n: i64| usize::try_from(n).unwrap_or(0);
        let overlap_key = OVERLAP_KEYS.iter().any(|k| raw.span_of(k).is_some());
        let mut time = TimeSpec {
            t_end: value(&raw.t_end, d.t_end),
            h: value(&raw.h, d.h),
            sample_every: value(&raw.sample_every, d.sample_every),
            hold: raw.hold.unwrap_or(d.hold),
            // Named, or implied by an overlap key; otherwise decided from the times below.
            scheme: match &raw.scheme {
                Some(s) => *s.get_ref(),
                None => CosimScheme::Overlap,
            },
            scheme_auto: raw.scheme.is_none() && !overlap_key,
            overlap: OverlapSpec {
                window: value(&raw.window, o.window),
                sweeps: as_count(sweeps),
                ghosts: as_count(ghosts),
                waveform_tol: value(&raw.waveform_tol, o.waveform_tol),
                waveform_nodes: as_count(nodes),
                accept_tol: raw.accept_tol.as_ref().map(|v| *v.get_ref()),
            },
        };
        time.scheme = time.effective_scheme();
        for v in rules::time(&time) {
            self.violation("[time] ", v, |k| raw.span_of(k), None);
        }
        if time.scheme == CosimScheme::Overlap {
            let t = &time.overlap;
            for v in rules::overlap(time.t_end, time.h, t, (sweeps, ghosts, nodes)) {
                self.violation("[time] ", v, |k| raw.span_of(k), None);
            }
        } else {
            for key in OVERLAP_KEYS {
                if let Some(span) = raw.span_of(key) {
                    self.report(
                        Some(span),
                        format!(
                            "[time] {key}: only read with scheme = \"overlap\" (scheme is \"{}\")",
                            time.scheme.name()
                        ),
                    );
                }
            }
        }
        time
    }

    fn solver(&mut self, raw: Option<&RawSolver>) -> SolverSpec {
        let d = SolverSpec::default();
        let Some(raw) = raw else {
            return d;
        };
        let value =
            |v: &Option<Spanned<f64>>, default| v.as_ref().map_or(default, |v| *v.get_ref());
        let solver = SolverSpec {
            rtol: value(&raw.rtol, d.rtol),
            atol: value(&raw.atol, d.atol),
            method: raw.method.unwrap_or(d.method),
        };
        for v in rules::solver(&solver) {
            self.violation("[solver] ", v, |k| raw.span_of(k), None);
        }
        solver
    }

    /// `[params]` and `[dimensional]` are mutually exclusive.
    pub(super) fn exclusive_params(&mut self, raw: &RawTopology) {
        if let (Some(p), Some(d)) = (&raw.params, &raw.dimensional) {
            let (line, _) = line_col(self.text, p.span().start);
            self.report(
                Some(d.span()),
                format!(
                    "[dimensional]: the file has both [params] (line {line}) and \
                     [dimensional]; give the groups either dimensionless in [params] or in \
                     SI units in [dimensional], not both"
                ),
            );
        }
    }

    /// Convert `[dimensional]`, reporting every bad SI value, scale and derived group
    /// ([`rules::dimensional`]); `None` when any is bad.
    pub(super) fn dimensional(
        &mut self,
        raw: &Spanned<Table<RawDimensional>>,
    ) -> Option<DimensionalSpec> {
        let (spec, violations) = rules::dimensional(&raw.get_ref().values());
        let ok = violations.is_empty();
        for v in violations {
            self.violation(
                "[dimensional]: ",
                v,
                |k| raw.get_ref().span_of(k),
                Some(raw.span()),
            );
        }
        spec.filter(|_| ok)
    }

    /// The whole topology; meaningful only when no problem was reported.
    pub(super) fn topology(
        &mut self,
        raw: RawTopology,
        source: &str,
        default_name: &str,
    ) -> Topology {
        let name = self.name(raw.name.as_ref(), default_name);
        let n = self.segments(raw.segments.as_ref());
        let time = self.time(raw.time.as_deref());
        let solver = self.solver(raw.solver.as_deref());

        // Base groups: [params] or [dimensional] over the paper's defaults.
        self.exclusive_params(&raw);
        let mut base = Params::PAPER_FIG2;
        if let Some(p) = &raw.params {
            for (g, v) in p.get_ref().given() {
                if let Some(m) = rules::group(g, *v.get_ref()) {
                    self.report(Some(v.span()), format!("[params] {m}"));
                }
                g.set(&mut base, *v.get_ref());
            }
        }
        let dimensional = raw.dimensional.as_ref().and_then(|d| self.dimensional(d));
        if let Some(d) = &dimensional {
            base = d.groups;
        }

        let count = n.unwrap_or(0);
        let mut params = vec![base; count];
        let mut v0 = vec![0.0; count];

        // [[segment]] overrides: entry k (1-based, file order) overrides segment `id`.
        let mut seen: Vec<Option<(usize, usize)>> = vec![None; count];
        for (k, entry) in raw.segment.iter().enumerate() {
            let k = k + 1;
            let e = entry.get_ref();
            let Some(id) = self.segment_id(&format!("[[segment]] entry {k}: id"), &e.id, n) else {
                continue;
            };
            let label = format!("segment {id} (the [[segment]] entry with id = {id}): ");
            let (line, _) = line_col(self.text, entry.span().start);
            if let Some(slot) = seen.get_mut(id - 1) {
                if let Some((first, first_line)) = *slot {
                    self.report(
                        Some(e.id.span()),
                        format!(
                            "[[segment]] entry {k}: id = {id} is listed twice (first in \
                             [[segment]] entry {first}, line {first_line}); merge the two \
                             entries"
                        ),
                    );
                    continue;
                }
                *slot = Some((k, line));
            }
            if let Some(v) = &e.v0 {
                if let Some(m) = rules::v0(*v.get_ref()) {
                    self.report(Some(v.span()), format!("{label}{m}"));
                }
                if let Some(slot) = v0.get_mut(id - 1) {
                    *slot = *v.get_ref();
                }
            }
            for (g, v) in e.groups.given() {
                if let Some(m) = rules::group(g, *v.get_ref()) {
                    self.report(Some(v.span()), format!("{label}{m}"));
                }
                if let Some(p) = params.get_mut(id - 1) {
                    g.set(p, *v.get_ref());
                }
            }
        }

        // [[edge]]
        let mut edges = Vec::with_capacity(raw.edge.len());
        for (k, edge) in raw.edge.iter().enumerate() {
            let e = edge.get_ref();
            let (from, to, gain) = (*e.from.get_ref(), *e.to.get_ref(), *e.gain.get_ref());
            let delay = e.delay.as_ref().map_or(0.0, |d| *d.get_ref());
            let label = format!("edge {}: ", k + 1);
            let violations = rules::edge(from, to, gain, delay, n);
            for v in violations {
                self.violation(&label, v, |key| e.span_of(key), Some(edge.span()));
            }
            let ids = (usize::try_from(from), usize::try_from(to));
            if let (Ok(from), Ok(to)) = ids {
                edges.push(Edge {
                    from,
                    to,
                    signal: e.signal,
                    gain,
                    delay,
                });
            }
        }

        // [[stimulus]]
        let pulses: Vec<rules::Pulse> = raw
            .stimulus
            .iter()
            .map(|s| {
                let s = s.get_ref();
                rules::Pulse {
                    segment: *s.segment.get_ref(),
                    start: *s.start.get_ref(),
                    end: *s.end.get_ref(),
                    current: *s.current.get_ref(),
                }
            })
            .collect();
        for (i, v) in rules::stimuli(&pulses, n) {
            let item = &raw.stimulus[i];
            let label = format!("stimulus {}: ", i + 1);
            self.violation(&label, v, |k| item.get_ref().span_of(k), Some(item.span()));
        }
        let stimuli = pulses
            .iter()
            .filter_map(|p| {
                Some(Stimulus {
                    segment: usize::try_from(p.segment).ok()?,
                    start: p.start,
                    end: p.end,
                    current: p.current,
                })
            })
            .collect();

        // [[fault]]
        let items: Vec<rules::FaultItem> = raw
            .fault
            .iter()
            .map(|f| {
                let f = f.get_ref();
                rules::FaultItem {
                    segment: *f.segment.get_ref(),
                    kind: f.kind.get_ref().clone(),
                    at: *f.at.get_ref(),
                    until: f.until.as_ref().map(|u| *u.get_ref()),
                    factor: f.factor.as_ref().map(|x| *x.get_ref()),
                }
            })
            .collect();
        for (i, v) in rules::faults(&items, n) {
            let item = &raw.fault[i];
            let label = format!("fault {}: ", i + 1);
            self.violation(&label, v, |k| item.get_ref().span_of(k), Some(item.span()));
        }
        let faults = items.iter().filter_map(rules::FaultItem::fault).collect();

        Topology(Draft {
            name,
            source: source.to_string(),
            segments: count,
            time,
            params,
            v0,
            edges,
            stimuli,
            faults,
            solver,
            dimensional,
        })
    }
}

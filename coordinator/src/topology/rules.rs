//! The rules of a topology, each written once.
//!
//! A rule takes values and returns what is wrong with them, without a location and
//! without the item's name: the file checker ([`super::check`]) adds the line and column
//! and names the item as the file does (`[params] pi_eps`, `segment 2 (the [[segment]]
//! entry with id = 2)`); [`super::Draft::problems`] names the item of the topology
//! (`segment 2`, `edge 3`). The item names and the messages are otherwise the same.

use std::fmt;

use segment::model::{Dimensional, Fault, FaultKind, Group, Params, Stimulus};

use super::checked::{DimensionalSpec, SolverSpec, TimeSpec};
use super::MAX_SEGMENTS;

/// The domain a number must lie in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Domain {
    /// Any finite number.
    Finite,
    /// Finite and `> 0`.
    Positive,
    /// Finite and `>= 0`.
    NonNegative,
    /// In the open interval `(0, 1)`.
    OpenUnit,
}

impl Domain {
    pub(super) fn holds(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Domain::Finite => true,
                Domain::Positive => v > 0.0,
                Domain::NonNegative => v >= 0.0,
                Domain::OpenUnit => v > 0.0 && v < 1.0,
            }
    }

    pub(super) fn expected(self) -> &'static str {
        match self {
            Domain::Finite => "a finite number",
            Domain::Positive => "a positive finite number",
            Domain::NonNegative => "a finite number >= 0",
            Domain::OpenUnit => "a number in (0, 1)",
        }
    }

    /// The domain of a dimensionless group.
    pub(super) fn of_group(g: Group) -> Domain {
        match g {
            Group::PiEps | Group::PiC => Domain::Positive,
            Group::Zeta | Group::PiF | Group::Nf => Domain::NonNegative,
            Group::PiV | Group::PiL | Group::PiS => Domain::Finite,
        }
    }
}

/// A broken rule: the keys of the item it concerns, in order of preference for its
/// location (empty: the item as a whole), and what is wrong.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Violation {
    pub(super) keys: Vec<&'static str>,
    pub(super) message: String,
}

impl Violation {
    fn new(keys: &[&'static str], message: String) -> Self {
        Violation {
            keys: keys.to_vec(),
            message,
        }
    }
}

/// `key: must be ..., found x` when `x` is outside `domain`.
pub(super) fn number(key: &str, x: f64, domain: Domain) -> Option<String> {
    (!domain.holds(x)).then(|| format!("{key}: must be {}, found {}", domain.expected(), Num(x)))
}

/// The `name` (item `name`): the default output directory is `out/<name>`.
pub(super) fn name(name: &str) -> Option<String> {
    (!usable_name(name)).then(|| {
        format!(
            "must be usable as a directory name (non-empty, no '/', '\\', '.' or '..'), \
             found {name:?}"
        )
    })
}

/// Whether `name` can be a directory name: non-empty, no path separator or NUL, not `.`
/// or `..`.
fn usable_name(name: &str) -> bool {
    !(name.trim().is_empty() || name == "." || name == ".." || name.contains(['/', '\\', '\0']))
}

/// The number of segments (item `segments`), `1..=MAX_SEGMENTS`.
pub(super) fn segments(n: i64) -> Option<String> {
    if n < 1 {
        Some(format!(
            "must be a positive integer (at least 1, at most {MAX_SEGMENTS}), found {n}"
        ))
    } else if usize::try_from(n).map_or(true, |n| n > MAX_SEGMENTS) {
        Some(format!("must be at most {MAX_SEGMENTS}, found {n}"))
    } else {
        None
    }
}

/// `n` as the rules see it: `Some` when [`segments`] accepts it.
pub(super) fn valid_count(n: usize) -> Option<usize> {
    segments(i64::try_from(n).unwrap_or(i64::MAX))
        .is_none()
        .then_some(n)
}

/// Key `key` naming a segment: an id in `1..=n` (`n` is `None` when the number of
/// segments is itself invalid: then only ids below 1 are wrong).
pub(super) fn segment_id(key: &str, id: i64, n: Option<usize>) -> Option<String> {
    let ok = match n {
        Some(n) => id >= 1 && usize::try_from(id).is_ok_and(|i| i <= n),
        None => id >= 1,
    };
    (!ok).then(|| match n {
        Some(n) => format!("{key}: segment {id} does not exist (segments are 1..={n})"),
        None => format!("{key}: segment ids start at 1, found {id}"),
    })
}

/// A segment id of a checked item as the rules see it.
pub(super) fn id(i: usize) -> i64 {
    i64::try_from(i).unwrap_or(i64::MAX)
}

/// The `[time]` table (item `[time]`).
pub(super) fn time(t: &TimeSpec) -> Vec<Violation> {
    let mut out = Vec::new();
    for (key, x) in [
        ("t_end", t.t_end),
        ("h", t.h),
        ("sample_every", t.sample_every),
    ] {
        if let Some(m) = number(key, x, Domain::Positive) {
            out.push(Violation::new(&[key], m));
        }
    }
    let positive = |x| Domain::Positive.holds(x);
    if positive(t.t_end) && positive(t.h) && t.h > t.t_end {
        out.push(Violation::new(
            &["h", "t_end"],
            format!(
                "h: must not exceed t_end (h = {}, t_end = {})",
                Num(t.h),
                Num(t.t_end)
            ),
        ));
    }
    out
}

/// The settings of `[time] scheme = "overlap"` (item `[time]`): the window, a whole
/// number of communication steps and a whole part of `t_end`; the integer counts within their ranges (given as read,
/// so a negative count is named as written); positive tolerances.
pub(super) fn overlap(
    t_end: f64,
    h: f64,
    o: &super::checked::OverlapSpec,
    (sweeps, ghosts, waveform_nodes): (i64, i64, i64),
) -> Vec<Violation> {
    let mut out = Vec::new();
    let window = o.window;
    for (key, x) in [
        ("window", Some(window)),
        ("waveform_tol", Some(o.waveform_tol)),
        ("accept_tol", o.accept_tol),
    ] {
        if let Some(m) = x.and_then(|x| number(key, x, Domain::Positive)) {
            out.push(Violation::new(&[key], m));
        }
    }
    if Domain::Positive.holds(window) && Domain::Positive.holds(h) {
        let k = window / h;
        if k.round() < 1.0 || (k - k.round()).abs() > 1e-9 * k {
            out.push(Violation::new(
                &["window", "h"],
                format!(
                    "window: must be a whole number of communication steps h (window = {}, h = {})",
                    Num(window),
                    Num(h)
                ),
            ));
        }
    }
    if Domain::Positive.holds(window) && Domain::Positive.holds(t_end) {
        let k = t_end / window;
        if k.round() < 1.0 || (k - k.round()).abs() > 1e-9 * k {
            out.push(Violation::new(
                &["window", "t_end"],
                format!(
                    "window: t_end must be a whole number of windows (t_end = {}, window = {})",
                    Num(t_end),
                    Num(window)
                ),
            ));
        }
    }
    for (key, n, lo, hi) in [
        ("sweeps", sweeps, 1, 16),
        // A segment's waveform goes to at most 2 (ghosts + 1) segments plus its edges'
        // targets: 4 keeps that within what a transport's service connects.
        ("ghosts", ghosts, 1, 4),
        // The waveform message holds this many nodes.
        (
            "waveform_nodes",
            waveform_nodes,
            2,
            segment::exchange::WAVE_NODES as i64,
        ),
    ] {
        if !(lo..=hi).contains(&n) {
            out.push(Violation::new(
                &[key],
                format!("{key}: must be an integer in {lo}..={hi}, found {n}"),
            ));
        }
    }
    out
}

/// The `[solver]` table (item `[solver]`).
pub(super) fn solver(s: &SolverSpec) -> Vec<Violation> {
    [
        ("rtol", s.rtol, Domain::OpenUnit),
        ("atol", s.atol, Domain::Positive),
    ]
    .into_iter()
    .filter_map(|(key, x, d)| number(key, x, d).map(|m| Violation::new(&[key], m)))
    .collect()
}

/// A group of a segment (item `[params]` or the segment).
pub(super) fn group(g: Group, x: f64) -> Option<String> {
    number(g.name(), x, Domain::of_group(g)).map(|m| m + why_domain(g))
}

/// Why a group's domain is narrower than "finite", where the reason is not obvious.
fn why_domain(g: Group) -> &'static str {
    match g {
        Group::Nf => {
            " (the friction law assumes nf >= 0: only then is backward sliding the \
             expensive direction and sup |sigma| = 1)"
        }
        _ => "",
    }
}

/// Every group of `p` that breaks [`group`], in [`Group::ALL`] order.
pub(super) fn groups(p: &Params) -> impl Iterator<Item = String> + '_ {
    Group::ALL.into_iter().filter_map(|g| group(g, g.get(p)))
}

/// The initial voltage of a segment (item: the segment).
pub(super) fn v0(x: f64) -> Option<String> {
    number("v0", x, Domain::Finite)
}

/// An edge (item `edge k`): its ends exist and differ, its gain is finite, its delay
/// finite and non-negative.
pub(super) fn edge(from: i64, to: i64, gain: f64, delay: f64, n: Option<usize>) -> Vec<Violation> {
    let mut out = Vec::new();
    let mut ends_exist = true;
    for (key, label, id) in [("from", "`from`", from), ("to", "`to`", to)] {
        if let Some(m) = segment_id(label, id, n) {
            ends_exist = false;
            out.push(Violation::new(&[key], m));
        }
    }
    if let Some(m) = number("gain", gain, Domain::Finite) {
        out.push(Violation::new(&["gain"], m));
    }
    if let Some(m) = number("delay", delay, Domain::NonNegative) {
        out.push(Violation::new(&["delay"], m));
    }
    if ends_exist && from == to {
        out.push(Violation::new(
            &[],
            format!(
                "from = to = {from}: self-edges are not allowed (an edge couples two \
                 different segments)"
            ),
        ));
    }
    out
}

/// The values of a fault as the rules see them (a file's segment id may be negative, its
/// kind any string).
#[derive(Clone, Debug, PartialEq)]
pub(super) struct FaultItem {
    pub(super) segment: i64,
    pub(super) kind: String,
    pub(super) at: f64,
    pub(super) until: Option<f64>,
    pub(super) factor: Option<f64>,
}

impl From<&Fault> for FaultItem {
    fn from(f: &Fault) -> Self {
        let (kind, factor) = match f.kind {
            FaultKind::Controller => ("controller", None),
            FaultKind::Sensor => ("sensor", None),
            FaultKind::Actuator { factor } => ("actuator", Some(factor)),
        };
        FaultItem {
            segment: id(f.segment),
            kind: kind.to_string(),
            at: f.at,
            until: f.until.is_finite().then_some(f.until),
            factor,
        }
    }
}

impl FaultItem {
    /// The fault, when the item is valid.
    pub(super) fn fault(&self) -> Option<Fault> {
        let kind = match self.kind.as_str() {
            "controller" => FaultKind::Controller,
            "sensor" => FaultKind::Sensor,
            "actuator" => FaultKind::Actuator {
                factor: self.factor.unwrap_or(0.0),
            },
            _ => return None,
        };
        Some(Fault {
            segment: usize::try_from(self.segment).ok()?,
            kind,
            at: self.at,
            until: self.until.unwrap_or(f64::INFINITY),
        })
    }
}

/// Every fault, in file order (item `fault k`): its segment exists, its kind is
/// `controller`, `sensor` or `actuator`, `at` is finite and `>= 0`, `until` (if given) is
/// finite and after `at`, and only an actuator fault has a `factor`, finite and `>= 0`
/// (default 0).
pub(super) fn faults(items: &[FaultItem], n: Option<usize>) -> Vec<(usize, Violation)> {
    let mut out = Vec::new();
    for (i, f) in items.iter().enumerate() {
        let mut report =
            |keys: &[&'static str], message| out.push((i, Violation::new(keys, message)));
        if let Some(m) = segment_id("segment", f.segment, n) {
            report(&["segment"], m);
        }
        if !matches!(f.kind.as_str(), "controller" | "sensor" | "actuator") {
            report(
                &["kind"],
                format!(
                    "kind: must be \"controller\", \"sensor\" or \"actuator\", found {:?}",
                    f.kind
                ),
            );
        }
        if let Some(m) = number("at", f.at, Domain::NonNegative) {
            report(&["at"], m);
        }
        if let Some(until) = f.until {
            if let Some(m) = number("until", until, Domain::Finite) {
                report(&["until"], m);
            } else if f.at.is_finite() && until <= f.at {
                report(
                    &["until"],
                    format!(
                        "until: must be after at = {}, found {}",
                        Num(f.at),
                        Num(until)
                    ),
                );
            }
        }
        match (f.kind.as_str(), f.factor) {
            ("actuator", Some(x)) => {
                if let Some(m) = number("factor", x, Domain::NonNegative) {
                    report(&["factor"], m);
                }
            }
            ("controller" | "sensor", Some(_)) => report(
                &["factor"],
                format!(
                    "factor: only an actuator fault has a factor (this is a {} fault)",
                    f.kind
                ),
            ),
            _ => {}
        }
    }
    out
}

/// The values of a stimulus as the rules see them (a file's segment id may be negative).
#[derive(Clone, Copy, Debug)]
pub(super) struct Pulse {
    pub(super) segment: i64,
    pub(super) start: f64,
    pub(super) end: f64,
    pub(super) current: f64,
}

impl From<&Stimulus> for Pulse {
    fn from(s: &Stimulus) -> Self {
        Pulse {
            segment: id(s.segment),
            start: s.start,
            end: s.end,
            current: s.current,
        }
    }
}

/// Every stimulus, in file order (item `stimulus k`, `k` = index + 1): its segment
/// exists, its window `[start, end)` is finite, starts at 0 or later and is not empty,
/// its current is finite, and it does not overlap an earlier pulse on the same segment.
pub(super) fn stimuli(pulses: &[Pulse], n: Option<usize>) -> Vec<(usize, Violation)> {
    let mut out = Vec::new();
    // (item number, pulse) of the well-formed pulses, for the overlap check.
    let mut windows: Vec<(usize, Pulse)> = Vec::new();
    for (i, s) in pulses.iter().enumerate() {
        let mut report =
            |keys: &[&'static str], message| out.push((i, Violation::new(keys, message)));
        let segment = segment_id("segment", s.segment, n);
        let segment_ok = segment.is_none();
        if let Some(m) = segment {
            report(&["segment"], m);
        }
        let start_ok = Domain::NonNegative.holds(s.start);
        for (key, x, d) in [
            ("start", s.start, Domain::NonNegative),
            ("end", s.end, Domain::Finite),
            ("current", s.current, Domain::Finite),
        ] {
            if let Some(m) = number(key, x, d) {
                report(&[key], m);
            }
        }
        if !(segment_ok && start_ok && s.end.is_finite()) {
            continue;
        }
        if s.start >= s.end {
            let what = if s.start == s.end {
                "empty"
            } else {
                "inverted"
            };
            report(
                &[],
                format!(
                    "window [{}, {}) is {what} (start must be < end)",
                    Num(s.start),
                    Num(s.end)
                ),
            );
            continue;
        }
        for (j, o) in &windows {
            if o.segment == s.segment && s.start < o.end && o.start < s.end {
                report(
                    &[],
                    format!(
                        "window [{}, {}) on segment {} overlaps stimulus {j}'s window [{}, {}) \
                         (pulses on one segment must not overlap; merge them)",
                        Num(s.start),
                        Num(s.end),
                        s.segment,
                        Num(o.start),
                        Num(o.end)
                    ),
                );
            }
        }
        windows.push((i + 1, *s));
    }
    out
}

/// The `[dimensional]` table (item `[dimensional]`): every SI value in its domain, in
/// one pass; then, when they all are, positive finite scales and derived groups in their
/// domains. The groups and scales come with the violations when the conversion worked.
pub(super) fn dimensional(values: &Dimensional) -> (Option<DimensionalSpec>, Vec<Violation>) {
    let bad = values.problems();
    let mut out: Vec<Violation> = bad
        .iter()
        .map(|e| {
            let name = match e {
                segment::model::ConvertError::NotPositive { name, .. }
                | segment::model::ConvertError::NotFinite { name, .. } => Some(*name),
                segment::model::ConvertError::PiCFixed { .. } => None,
            };
            Violation {
                keys: name.into_iter().collect(),
                message: format!("{e} (cannot form the dimensionless groups)"),
            }
        })
        .collect();
    if !out.is_empty() {
        return (None, out);
    }
    let (groups, scales) = match values.to_groups() {
        Ok(converted) => converted,
        Err(e) => {
            out.push(Violation::new(
                &[],
                format!("{e} (cannot form the dimensionless groups)"),
            ));
            return (None, out);
        }
    };
    // Extreme but valid SI values can still over- or underflow the scales (m = 1e-300
    // with k = 1e300 gives t* = 0): say which.
    let d = values;
    for (scale, formula, x, unit, inputs) in [
        (
            "t*",
            "sqrt(m / (2 k))",
            scales.t_star,
            "s",
            format!("m = {}, k = {}", Num(d.m), Num(d.k)),
        ),
        (
            "V*",
            "100 sqrt(c / (t* alpha))",
            scales.v_star,
            "V",
            format!(
                "c = {}, alpha = {}, t* = {}",
                Num(d.c),
                Num(d.alpha),
                Num(scales.t_star)
            ),
        ),
    ] {
        if !Domain::Positive.holds(x) {
            out.push(Violation::new(
                &[],
                format!(
                    "the scale {scale} = {formula} = {} {unit} is not a positive finite number \
                     ({inputs}): the SI values are too far apart for floating point",
                    Num(x)
                ),
            ));
        }
    }
    for g in Group::ALL {
        let domain = Domain::of_group(g);
        let x = g.get(&groups);
        if !domain.holds(x) {
            out.push(Violation::new(
                &[],
                format!(
                    "the derived group {g} must be {}, found {}{}",
                    domain.expected(),
                    Num(x),
                    derived_hint(g)
                ),
            ));
        }
    }
    let spec = DimensionalSpec {
        values: *values,
        scales,
        groups,
    };
    (Some(spec), out)
}

/// Which SI values a derived group that can leave its domain comes from.
fn derived_hint(g: Group) -> &'static str {
    match g {
        Group::Zeta => " (zeta = b / sqrt(2 m k): check b)",
        Group::PiF => " (pi_f = f_max / (2 k l0): check f_max)",
        _ => why_domain(g),
    }
}

/// A number as written in messages: plain decimals for ordinary magnitudes, exponent
/// notation for very small or very large ones (Rust's `{}` would print 1e-20 in full).
pub(super) struct Num(pub(super) f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.0.abs();
        if !a.is_finite() || a == 0.0 || (1e-4..1e15).contains(&a) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

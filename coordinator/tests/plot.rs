//! `plot_dir` on fixture output directories, each figure parsed back as XML.
//!
//! The run fixtures hold a synthetic relaxation oscillation in the closed form's own
//! coordinates: with `u = V / V_fold` and `sigma = S / s_switch`, the fast voltage relaxes
//! onto the slow manifold `sigma = (3u - u^3) / 2` and the strain creeps along it
//! (`eps u' = (3u - u^3)/2 - sigma`, `sigma' = u / tau`), so the orbit turns at the folds
//! `(+-s_switch, +-V_fold)` and lands at `(+-s_switch, -+2 V_fold)`, as the model's does.
//! The tests then read the SVG back: the series, the legend and axis texts, and that the
//! closed-form levels and the switch markers sit where the numbers put them.

use std::fs;
use std::path::{Path, PathBuf};

use coordinator::plot::{plot_dir, plot_dir_with, PlotError};

const V_FOLD: f64 = 0.816_496_580_927_726;
const V_SWITCH: f64 = 2.0 * V_FOLD;
const S_SWITCH: f64 = 0.544_331_053_951_817_3;
/// Figure width and the legend / colour-bar columns of the drawing code.
const LEGEND_X: f64 = 1100.0 - 250.0;
const BAR_X: f64 = 1100.0 - 150.0;

// ---------------------------------------------------------------------------------------
// Fixtures

struct Oscillation {
    t: Vec<f64>,
    /// Per segment.
    volt: Vec<Vec<f64>>,
    strain: Vec<Vec<f64>>,
}

/// `n` relaxation oscillators sampled every `dt` on [0, t_end], segment i started further
/// along the cycle than segment i - 1.
fn oscillation(n: usize, t_end: f64, dt: f64) -> Oscillation {
    let (eps, tau, h) = (0.02, 4.0, 1e-3);
    let per_sample = (dt / h).round() as usize;
    let samples = (t_end / dt).round() as usize + 1;
    let mut u: Vec<f64> = (0..n).map(|_| 2.0).collect();
    let mut s: Vec<f64> = (0..n).map(|i| 0.9 - 0.5 * i as f64).collect();
    let mut o = Oscillation {
        t: Vec::new(),
        volt: vec![Vec::new(); n],
        strain: vec![Vec::new(); n],
    };
    for k in 0..samples {
        if k > 0 {
            for _ in 0..per_sample {
                for i in 0..n {
                    let du = ((3.0 * u[i] - u[i].powi(3)) / 2.0 - s[i]) / eps;
                    let ds = u[i] / tau;
                    u[i] += h * du;
                    s[i] += h * ds;
                }
            }
        }
        o.t.push(k as f64 * dt);
        for i in 0..n {
            o.volt[i].push(V_FOLD * u[i]);
            o.strain[i].push(S_SWITCH * s[i]);
        }
    }
    o
}

/// Sign changes of each voltage, linearly interpolated: (segment, t, up).
fn switches(o: &Oscillation) -> Vec<(usize, f64, bool)> {
    let mut ev = Vec::new();
    for (i, v) in o.volt.iter().enumerate() {
        for k in 1..v.len() {
            if (v[k - 1] < 0.0) != (v[k] < 0.0) {
                let f = v[k - 1] / (v[k - 1] - v[k]);
                ev.push((i + 1, o.t[k - 1] + f * (o.t[k] - o.t[k - 1]), v[k] > 0.0));
            }
        }
    }
    ev.sort_by(|a, b| a.1.total_cmp(&b.1));
    ev
}

/// A run directory of `n` segments: summary.json, trajectory.csv, events.csv.
fn write_run(dir: &Path, name: &str, n: usize, window: Option<(f64, f64)>) -> usize {
    fs::create_dir_all(dir).unwrap();
    let o = oscillation(n, 60.0, 0.05);
    let crawl = 0.02;
    let mut csv = String::from("t");
    for j in 0..=n {
        csv += &format!(",x{j}");
    }
    for j in 0..=n {
        csv += &format!(",v{j}");
    }
    for i in 1..=n {
        csv += &format!(",V{i}");
    }
    csv.push('\n');
    let pos = |k: usize| -> Vec<f64> {
        let mut x = vec![crawl * o.t[k]];
        for i in 0..n {
            x.push(x[i] + o.strain[i][k]);
        }
        x
    };
    for k in 0..o.t.len() {
        let x = pos(k);
        let prev = pos(k.saturating_sub(1));
        let dt = if k == 0 { 1.0 } else { o.t[k] - o.t[k - 1] };
        csv += &format!("{}", o.t[k]);
        for xj in &x {
            csv += &format!(",{xj}");
        }
        for j in 0..=n {
            csv += &format!(",{}", (x[j] - prev[j]) / dt);
        }
        for i in 0..n {
            csv += &format!(",{}", o.volt[i][k]);
        }
        csv.push('\n');
    }
    fs::write(dir.join("trajectory.csv"), csv).unwrap();

    let ev = switches(&o);
    let mut events = String::from("segment,t,direction\n");
    for (i, t, up) in &ev {
        events += &format!("{i},{t},{}\n", if *up { "up" } else { "down" });
    }
    fs::write(dir.join("events.csv"), events).unwrap();

    let summary = serde_json::json!({
        "topology": name,
        "segments": n,
        "method": "coupled",
        "t_end": 60.0,
        "h": 0.01,
        "oscillating": true,
        "window": window.map(|(a, b)| vec![a, b]),
        "period": 9.7,
        "closed_form": {"v_fold": V_FOLD, "v_switch_plus": V_SWITCH, "s_switch": S_SWITCH},
        "params": vec![serde_json::json!({"pi_f": 2.5, "pi_eps": 4700.0, "nf": 1.5}); n],
        "complete": true,
    });
    fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&summary).unwrap(),
    )
    .unwrap();
    ev.len()
}

const SWEEP_HEADER_TAIL: &str =
    "status,oscillating,regime,period,crawl_speed,stride,max_abs_voltage,\
                                 max_abs_strain,wave_speed,locked,phase_lags,reason,\
                                 cost_of_transport,actuator_work,positive_actuator_work";

/// A sweep directory: `rows` are the fields after `index` up to `reason`, comma-separated
/// (the energy columns after it are left empty).
fn write_sweep(dir: &Path, keys: &[&str], mode: &str, rows: &[&str]) {
    fs::create_dir_all(dir).unwrap();
    let mut csv = format!("index,{},{SWEEP_HEADER_TAIL}\n", keys.join(","));
    for (k, r) in rows.iter().enumerate() {
        // The rows give the fields up to `reason` without `regime`: it is left empty.
        let mut f: Vec<&str> = r.split(',').collect();
        if f.len() > keys.len() + 2 {
            f.insert(keys.len() + 2, "");
        }
        csv += &format!("{k},{},,,\n", f.join(","));
    }
    fs::write(dir.join("sweep.csv"), csv).unwrap();
    let json = serde_json::json!({"keys": keys, "mode": mode, "points": rows.len()});
    fs::write(dir.join("sweep.json"), json.to_string()).unwrap();
}

// ---------------------------------------------------------------------------------------
// Reading the SVG back

struct Svg {
    text: String,
}

/// One drawn element, with the attributes the checks use.
#[derive(Debug)]
struct El {
    stroke: String,
    fill: String,
    /// Polyline or polygon vertices; line ends; circle or rect corner / centre.
    pts: Vec<(f64, f64)>,
    /// Circle radius or rect (width, height).
    size: (f64, f64),
}

impl El {
    fn max_x(&self) -> f64 {
        self.pts.iter().map(|p| p.0).fold(f64::MIN, f64::max)
    }
    fn centroid(&self) -> (f64, f64) {
        let n = self.pts.len() as f64;
        let (x, y) = self
            .pts
            .iter()
            .fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
        (x / n, y / n)
    }
}

impl Svg {
    fn load(path: &Path) -> Svg {
        let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let svg = Svg { text };
        let doc = svg.doc();
        let root = doc.root_element();
        assert_eq!(root.tag_name().name(), "svg", "{}", path.display());
        assert_eq!(root.attribute("width"), Some("1100"));
        assert_eq!(root.attribute("height"), Some("620"));
        svg
    }

    fn doc(&self) -> roxmltree::Document<'_> {
        roxmltree::Document::parse(&self.text).expect("well-formed XML")
    }

    /// Every `<text>`'s content.
    fn texts(&self) -> Vec<String> {
        self.doc()
            .descendants()
            .filter(|n| n.has_tag_name("text"))
            .map(|n| n.text().unwrap_or_default().trim().to_string())
            .collect()
    }

    fn has_text(&self, s: &str) -> bool {
        self.texts().iter().any(|t| t == s)
    }

    /// All texts joined by spaces (wrapped notes read as one).
    fn all_text(&self) -> String {
        self.texts().join(" ")
    }

    fn elements(&self, tag: &str) -> Vec<El> {
        let num = |n: &roxmltree::Node, a: &str| -> f64 {
            n.attribute(a)
                .and_then(|v| v.parse().ok())
                .unwrap_or(f64::NAN)
        };
        self.doc()
            .descendants()
            .filter(|n| n.has_tag_name(tag))
            .map(|n| {
                let pts = match tag {
                    "polyline" | "polygon" => n
                        .attribute("points")
                        .unwrap_or_default()
                        .split_whitespace()
                        .map(|p| {
                            let (x, y) = p.split_once(',').unwrap();
                            (x.parse().unwrap(), y.parse().unwrap())
                        })
                        .collect(),
                    "line" => vec![
                        (num(&n, "x1"), num(&n, "y1")),
                        (num(&n, "x2"), num(&n, "y2")),
                    ],
                    "circle" => vec![(num(&n, "cx"), num(&n, "cy"))],
                    "rect" => vec![(num(&n, "x"), num(&n, "y"))],
                    _ => vec![],
                };
                let size = match tag {
                    "circle" => (num(&n, "r"), num(&n, "r")),
                    "rect" => (num(&n, "width"), num(&n, "height")),
                    _ => (0.0, 0.0),
                };
                El {
                    stroke: n.attribute("stroke").unwrap_or_default().into(),
                    fill: n.attribute("fill").unwrap_or_default().into(),
                    pts,
                    size,
                }
            })
            .collect()
    }

    /// Polylines of `stroke` drawn inside the plot (left of the legend column).
    fn plot_polylines(&self, stroke: &str) -> Vec<El> {
        self.elements("polyline")
            .into_iter()
            .filter(|e| e.stroke == stroke && e.max_x() < LEGEND_X)
            .collect()
    }

    /// The y pixel rows of the horizontal dashes of `stroke` inside the plot.
    fn dash_rows(&self, stroke: &str) -> Vec<(f64, usize)> {
        let mut rows: Vec<(f64, usize)> = Vec::new();
        for e in self.plot_polylines(stroke) {
            if e.pts.len() == 2 && e.pts[0].1 == e.pts[1].1 {
                match rows.iter_mut().find(|r| r.0 == e.pts[0].1) {
                    Some(r) => r.1 += 1,
                    None => rows.push((e.pts[0].1, 1)),
                }
            }
        }
        rows.sort_by(|a, b| a.0.total_cmp(&b.0));
        rows
    }
}

fn names(files: &[PathBuf]) -> Vec<String> {
    files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect()
}

const TAB10_0: &str = "#1F77B4";
const REF_FOLD: &str = "#1E1E1E";
const REF_LAND: &str = "#606060";

/// Polylines drawn inside the plot with at least `min_points` vertices, by stroke colour.
fn data_strokes(svg: &Svg, min_points: usize) -> Vec<String> {
    let mut strokes: Vec<String> = svg
        .elements("polyline")
        .into_iter()
        .filter(|e| e.pts.len() >= min_points && e.max_x() < LEGEND_X)
        .map(|e| e.stroke)
        .collect();
    strokes.sort();
    strokes.dedup();
    strokes
}

// ---------------------------------------------------------------------------------------
// Runs

#[test]
fn one_segment_run_gives_seven_figures_with_the_closed_form_levels() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("single");
    let events = write_run(&dir, "synthetic1", 1, Some((20.0, 50.0)));
    assert!(events >= 8, "the fixture oscillates: {events} switches");

    let files = plot_dir(&dir).unwrap();
    assert_eq!(
        names(&files),
        [
            "positions.svg",
            "velocities.svg",
            "strains.svg",
            "voltages.svg",
            "limit_cycle.svg",
            "limit_cycle_3d.svg",
            "friction_law.svg"
        ]
    );
    for f in &files {
        assert_eq!(f.parent().unwrap(), dir.join("figures"));
        Svg::load(f);
    }
    let fig = |name: &str| Svg::load(&dir.join("figures").join(name));
    // The paper's Fig. 1a: sigma between its two limits, the forward one
    // (1 - tanh 1.5) / (1 + tanh 1.5) = 0.0498 for nf = 1.5.
    let friction = fig("friction_law.svg");
    let forward = (1.0 - 1.5f64.tanh()) / (1.0 + 1.5f64.tanh());
    assert!(friction.has_text(&format!("forward limit {forward:.4}")));
    assert!(friction.has_text("-1 (backward limit)"));
    assert!(
        !data_strokes(&friction, 300).is_empty(),
        "the law as one line"
    );
    // Fig. 3a: the orbit in 3-D over the slow manifold.
    let cycle3d = fig("limit_cycle_3d.svg");
    assert!(cycle3d.has_text("grey: the slow manifold S = s_switch (3u - u^3)/2,"));
    assert!(
        !data_strokes(&cycle3d, 100).is_empty(),
        "the orbit as one line"
    );

    // Positions: tail and head, as in the paper's Fig. 2a.
    let pos = fig("positions.svg");
    assert!(
        data_strokes(&pos, 50).len() >= 2,
        "{:?}",
        data_strokes(&pos, 50)
    );
    for t in [
        "x_0 (tail)",
        "x_1 (head)",
        "t (units of t*)",
        "x_j (units of l*)",
    ] {
        assert!(
            pos.has_text(t),
            "positions.svg lacks {t:?}: {:?}",
            pos.texts()
        );
    }
    assert!(pos.all_text().contains("synthetic1: mass positions"));

    let vel = fig("velocities.svg");
    assert!(data_strokes(&vel, 50).len() >= 2);
    assert!(vel.has_text("v_0") && vel.has_text("v_1"));

    // Voltages: +-V_fold (black) and +-V_switch+ (grey) dashed, the events at V = 0.
    let volt = fig("voltages.svg");
    for t in [
        "V_1",
        "V_i (units of V*)",
        "±V_fold = 0.8165",
        "±V_switch+ = 1.633",
    ] {
        assert!(
            volt.has_text(t),
            "voltages.svg lacks {t:?}: {:?}",
            volt.texts()
        );
    }
    let fold = volt.dash_rows(REF_FOLD);
    let land = volt.dash_rows(REF_LAND);
    assert_eq!(fold.len(), 2, "two V_fold lines: {fold:?}");
    assert_eq!(land.len(), 2, "two V_switch+ lines: {land:?}");
    assert!(
        fold.iter().chain(&land).all(|r| r.1 >= 10),
        "dashed: {fold:?} {land:?}"
    );
    let mut triangles: Vec<El> = volt
        .elements("polygon")
        .into_iter()
        .filter(|e| e.pts.len() == 3 && e.max_x() < LEGEND_X)
        .collect();
    assert_eq!(triangles.len(), events, "one marker per switch event");
    triangles.sort_by(|a, b| a.centroid().0.total_cmp(&b.centroid().0));
    // Each triangle spans [y - s, y + s] around its point: all at V = 0.
    let mid = |e: &El| {
        let lo = e.pts.iter().map(|p| p.1).fold(f64::MAX, f64::min);
        let hi = e.pts.iter().map(|p| p.1).fold(f64::MIN, f64::max);
        0.5 * (lo + hi)
    };
    let zero = mid(&triangles[0]);
    assert!(
        triangles.iter().all(|e| mid(e) == zero),
        "all markers on one row"
    );
    let mid_fold = 0.5 * (fold[0].0 + fold[1].0);
    let mid_land = 0.5 * (land[0].0 + land[1].0);
    assert!(
        (mid_fold - zero).abs() <= 1.5,
        "V_fold lines symmetric about V = 0"
    );
    assert!(
        (mid_land - zero).abs() <= 1.5,
        "V_switch+ lines symmetric about V = 0"
    );
    let (df, dl) = (zero - fold[0].0, zero - land[0].0);
    assert!(df > 50.0, "V_fold is well away from 0: {df} px");
    assert!(
        (dl - 2.0 * df).abs() <= 2.0,
        "V_switch+ = 2 V_fold: {dl} vs {df}"
    );

    // Markers at the event times (pixel x affine in t), pointing the switch's way.
    let ev = switches(&oscillation(1, 60.0, 0.05));
    let xs: Vec<f64> = triangles.iter().map(|e| e.centroid().0).collect();
    let (t0, t1) = (ev[0].1, ev[ev.len() - 1].1);
    let (x0, x1) = (xs[0], xs[xs.len() - 1]);
    for ((e, x), tri) in ev.iter().zip(&xs).zip(&triangles) {
        let expect = x0 + (e.1 - t0) / (t1 - t0) * (x1 - x0);
        assert!(
            (x - expect).abs() <= 1.5,
            "event at t = {} drawn at x = {x}, expected {expect}",
            e.1
        );
        let apex_up = tri.pts[2].1 < tri.pts[0].1;
        assert_eq!(apex_up, e.2, "direction of the marker at t = {}", e.1);
    }

    // Strains: +-s_switch dashed.
    let strains = fig("strains.svg");
    assert!(strains.has_text("S_1") && strains.has_text("±s_switch = 0.5443"));
    assert!(strains.has_text("S_i = x_i - x_(i-1) (units of l*)"));
    assert_eq!(strains.dash_rows(REF_FOLD).len(), 2);

    // Limit cycle: the folds and the landing points, point-symmetric about (0, 0).
    let lc = fig("limit_cycle.svg");
    assert!(lc.has_text("(S_1, V_1)"));
    assert!(lc.all_text().contains("measuring window t in [20, 50]"));
    assert!(
        !lc.plot_polylines(TAB10_0).is_empty(),
        "the orbit of segment 1"
    );
    let diamonds: Vec<El> = lc
        .elements("polygon")
        .into_iter()
        .filter(|e| e.pts.len() == 4 && e.max_x() < LEGEND_X)
        .collect();
    let rings: Vec<El> = lc
        .elements("circle")
        .into_iter()
        .filter(|e| e.fill == "none" && e.max_x() < LEGEND_X)
        .collect();
    assert_eq!(diamonds.len(), 2, "{diamonds:?}");
    assert_eq!(rings.len(), 2, "{rings:?}");
    let (d0, d1) = (diamonds[0].centroid(), diamonds[1].centroid());
    let (r0, r1) = (rings[0].pts[0], rings[1].pts[0]);
    let centre_d = ((d0.0 + d1.0) / 2.0, (d0.1 + d1.1) / 2.0);
    let centre_r = ((r0.0 + r1.0) / 2.0, (r0.1 + r1.1) / 2.0);
    assert!((centre_d.0 - centre_r.0).abs() <= 1.0 && (centre_d.1 - centre_r.1).abs() <= 1.0);
    // (s, V_fold) and (s, -V_switch+) share the strain s_switch.
    let xs_d = [d0.0.min(d1.0), d0.0.max(d1.0)];
    let xs_r = [r0.0.min(r1.0), r0.0.max(r1.0)];
    assert!((xs_d[0] - xs_r[0]).abs() <= 1.0 && (xs_d[1] - xs_r[1]).abs() <= 1.0);
    // The dashed slow manifold passes through the folds and the landing points.
    let manifold = lc.plot_polylines(REF_LAND);
    assert!(manifold.len() >= 10, "the dashed slow manifold");
    for c in [d0, d1, r0, r1] {
        let near = manifold
            .iter()
            .flat_map(|e| e.pts.iter())
            .map(|p| (p.0 - c.0).hypot(p.1 - c.1))
            .fold(f64::MAX, f64::min);
        assert!(
            near <= 6.0,
            "slow manifold misses the corner {c:?} by {near} px"
        );
    }
}

#[test]
fn four_segment_run_adds_a_kymograph() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("chain4");
    write_run(&dir, "synthetic4", 4, None);
    let files = plot_dir(&dir).unwrap();
    assert_eq!(
        names(&files),
        [
            "positions.svg",
            "velocities.svg",
            "strains.svg",
            "voltages.svg",
            "limit_cycle.svg",
            "limit_cycle_3d.svg",
            "friction_law.svg",
            "kymograph.svg"
        ]
    );
    let fig = |name: &str| Svg::load(&dir.join("figures").join(name));

    let pos = fig("positions.svg");
    assert!(data_strokes(&pos, 50).len() >= 5, "one line per mass");
    for t in ["x_0 (tail)", "x_1", "x_2", "x_3", "x_4 (head)"] {
        assert!(pos.has_text(t), "{t}");
    }
    let volt = fig("voltages.svg");
    assert!(data_strokes(&volt, 50).len() >= 4);
    assert!((1..=4).all(|i| volt.has_text(&format!("V_{i}"))));
    let strains = fig("strains.svg");
    assert!((1..=4).all(|i| strains.has_text(&format!("S_{i}"))));

    // No window in summary.json: the last half of the run.
    let lc = fig("limit_cycle.svg");
    assert!(
        lc.all_text().contains("no measuring window"),
        "{}",
        lc.all_text()
    );
    assert!((1..=4).all(|i| lc.has_text(&format!("(S_{i}, V_{i})"))));

    // The kymograph: the last four periods of summary.json's (9.7), one column per
    // sample there (fewer than the 800-column cap), diverging.
    let t = oscillation(4, 60.0, 0.05).t;
    let from = t[t.len() - 1] - 4.0 * 9.7;
    let inside = t.iter().filter(|&&x| x >= from).count();
    assert!(inside < 800 && inside > 700, "{inside}");
    let k = fig("kymograph.svg");
    let kymo_cells = |k: &Svg| -> Vec<El> {
        k.elements("rect")
            .into_iter()
            .filter(|e| e.pts[0].0 < BAR_X && e.size.0 < 100.0)
            .collect()
    };
    let cells = kymo_cells(&k);
    assert_eq!(cells.len(), 4 * inside);
    assert!(
        k.all_text()
            .contains("t in [21.2, 60] (the last four periods)"),
        "{}",
        k.all_text()
    );
    let rows: Vec<f64> = {
        let mut r: Vec<f64> = cells.iter().map(|c| c.pts[0].1).collect();
        r.sort_by(f64::total_cmp);
        r.dedup();
        r
    };
    assert_eq!(rows.len(), 4, "one row of cells per segment");
    let rgb = |f: &str| {
        let h = |k: usize| u8::from_str_radix(&f[k..k + 2], 16).unwrap() as i32;
        (h(1), h(3), h(5))
    };
    let red = cells
        .iter()
        .filter(|c| {
            let (r, _, b) = rgb(&c.fill);
            r - b > 60
        })
        .count();
    let blue = cells
        .iter()
        .filter(|c| {
            let (r, _, b) = rgb(&c.fill);
            b - r > 60
        })
        .count();
    assert!(
        red > 400 && blue > 400,
        "both signs of strain: {red} red, {blue} blue"
    );
    let bar: Vec<El> = k
        .elements("rect")
        .into_iter()
        .filter(|e| e.pts[0].0 >= BAR_X)
        .collect();
    assert_eq!(bar.len(), 100, "the colour bar");
    for t in [
        "segment i (1 = tail)",
        "S_i (strain)",
        "t (units of t*)",
        "0",
        "1",
        "4",
    ] {
        assert!(k.has_text(t), "kymograph lacks {t:?}: {:?}", k.texts());
    }
    assert!(k.all_text().contains("synthetic4: strain kymograph"));

    // A window of one's own: the samples of t in [10, 20] (201 at 0.05).
    plot_dir_with(&dir, Some((10.0, 20.0))).unwrap();
    let k = fig("kymograph.svg");
    assert_eq!(kymo_cells(&k).len(), 4 * 201);
    assert!(k.all_text().contains("t in [10, 20] (--window)"));
    // Windows that do not fit the run are refused, naming the flag.
    for (w, says) in [
        ((20.0, 10.0), "--window 20:10 must start before it ends"),
        (
            (70.0, 80.0),
            "--window 70:80 lies outside the run's t in [0, 60]",
        ),
    ] {
        let e = plot_dir_with(&dir, Some(w)).unwrap_err().to_string();
        assert_eq!(e, says);
    }
}

// ---------------------------------------------------------------------------------------
// Sweeps

#[test]
fn one_key_sweep_draws_each_measure_against_the_key_on_a_log_axis() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sweep1");
    write_sweep(
        &dir,
        &["params.pi_s"],
        "grid",
        &[
            "1000,failed,,,,,,,,,,solver diverged at t = 3",
            "3000,ok,false,,,,0.4,0.1,,,,",
            "10000,ok,true,20,0.04,0.8,1.63,0.54,,,,",
            "30000,ok,true,25,0.05,1.2,1.63,0.5,,,,",
            "100000,ok,true,30,0.045,1.3,1.64,0.45,,,,",
            "300000,ok,true,35,0.03,1.0,1.64,0.4,,,,",
        ],
    );
    let files = plot_dir(&dir).unwrap();
    assert_eq!(
        names(&files),
        [
            "period_vs_params_pi_s.svg",
            "crawl_speed_vs_params_pi_s.svg",
            "stride_vs_params_pi_s.svg",
            "max_abs_voltage_vs_params_pi_s.svg",
            "max_abs_strain_vs_params_pi_s.svg"
        ],
        "wave_speed has no value anywhere and is skipped"
    );
    let p = Svg::load(&files[0]);
    for t in [
        "params.pi_s",
        "period (units of t*)",
        "oscillating",
        "no value",
    ] {
        assert!(p.has_text(t), "{t:?}: {:?}", p.texts());
    }
    assert!(p.all_text().contains("logarithmic params.pi_s axis"));
    assert!(p.all_text().contains("2 of 6 points have no period"));
    let dots: Vec<El> = p
        .elements("circle")
        .into_iter()
        .filter(|e| e.fill == TAB10_0 && e.max_x() < LEGEND_X)
        .collect();
    assert_eq!(dots.len(), 4, "four oscillating points with a period");
    let x: Vec<f64> = dots.iter().map(|d| d.pts[0].0).collect();
    // Log axis: 1e4 -> 3e4 and 1e5 -> 3e5 are equal steps; 3e4 -> 1e5 is longer.
    assert!(((x[1] - x[0]) - (x[3] - x[2])).abs() <= 1.5, "{x:?}");
    assert!((x[2] - x[1]) - (x[1] - x[0]) > 5.0, "{x:?}");
    // Higher period higher up (smaller pixel y).
    assert!(dots.windows(2).all(|w| w[1].pts[0].1 < w[0].pts[0].1));
    // Two points without a period: crosses of two lines each, below every dot.
    let crosses: Vec<El> = p
        .elements("line")
        .into_iter()
        .filter(|e| e.stroke == "#D62728" && e.max_x() < LEGEND_X)
        .collect();
    assert_eq!(crosses.len(), 4);
    let lowest_dot = dots.iter().map(|d| d.pts[0].1).fold(f64::MIN, f64::max);
    assert!(crosses.iter().all(|c| c.centroid().1 > lowest_dot));
    let line = p.plot_polylines(TAB10_0);
    assert_eq!(line.len(), 1, "one line through the points with a period");
    assert_eq!(line[0].pts.len(), 4);

    // The non-oscillating point still has a max |V|: drawn as a ring.
    let v = Svg::load(&files[3]);
    let rings = v
        .elements("circle")
        .into_iter()
        .filter(|e| e.fill == "none" && e.max_x() < LEGEND_X)
        .count();
    assert_eq!(rings, 1);
    assert!(v.has_text("not oscillating") && v.has_text("max |V_i| (units of V*)"));
}

#[test]
fn two_key_grid_sweep_draws_heatmaps_with_grey_missing_cells() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sweep2");
    // 3 x 2 grid; one point failed, one does not oscillate.
    write_sweep(
        &dir,
        &["params.pi_s", "edge.1.gain"],
        "grid",
        &[
            "10000,-1000,ok,true,20,-0.02,0.8,1.6,0.5,-0.3,true,0.2,",
            "20000,-1000,ok,true,21,0.01,0.9,1.6,0.5,-0.25,true,0.25,",
            "40000,-1000,failed,,,,,,,,,,diverged",
            "10000,1000,ok,true,22,0.03,1.0,1.6,0.5,0.3,true,-0.2,",
            "20000,1000,ok,false,,,,0.2,0.1,,false,,",
            "40000,1000,ok,true,24,0.05,1.1,1.6,0.5,0.35,true,-0.3,",
        ],
    );
    let files = plot_dir(&dir).unwrap();
    assert_eq!(
        names(&files),
        [
            "period_heatmap.svg",
            "crawl_speed_heatmap.svg",
            "wave_speed_heatmap.svg"
        ]
    );
    for f in &files {
        let svg = Svg::load(f);
        let cells: Vec<El> = svg
            .elements("rect")
            .into_iter()
            .filter(|e| e.pts[0].0 < BAR_X && e.size.0 < 1000.0)
            .collect();
        assert_eq!(cells.len(), 6, "{}: one cell per grid point", f.display());
        let grey = cells.iter().filter(|c| c.fill == "#BEBEBE").count();
        assert_eq!(
            grey,
            2,
            "{}: the failed and the non-oscillating point",
            f.display()
        );
        let bar = svg
            .elements("rect")
            .into_iter()
            .filter(|e| e.pts[0].0 >= BAR_X)
            .count();
        assert!(bar >= 100, "colour bar and the no-value swatch");
        for t in [
            "params.pi_s",
            "edge.1.gain",
            "10000",
            "20000",
            "40000",
            "-1000",
            "1000",
            "no value",
        ] {
            assert!(
                svg.has_text(t),
                "{}: lacks {t:?}: {:?}",
                f.display(),
                svg.texts()
            );
        }
    }
    // crawl_speed has both signs: diverging and symmetric, so its largest |value| (0.05,
    // at pi_s = 40000, gain = 1000) is full red and -0.02 is a pale blue.
    let c = Svg::load(&files[1]);
    let cells: Vec<El> = c
        .elements("rect")
        .into_iter()
        .filter(|e| e.pts[0].0 < BAR_X && e.size.0 < 1000.0)
        .collect();
    let top_right = cells
        .iter()
        .max_by(|a, b| (a.pts[0].0 - a.pts[0].1).total_cmp(&(b.pts[0].0 - b.pts[0].1)))
        .unwrap();
    assert_eq!(top_right.fill, "#B40426");
    let bottom_left = cells
        .iter()
        .min_by(|a, b| (a.pts[0].0 - a.pts[0].1).total_cmp(&(b.pts[0].0 - b.pts[0].1)))
        .unwrap();
    let h = |k: usize| u8::from_str_radix(&bottom_left.fill[k..k + 2], 16).unwrap();
    assert!(h(5) > h(1), "negative speed is blue: {}", bottom_left.fill);
    assert!(c.has_text("crawl speed (units of l*/t*)"));
}

#[test]
fn zip_and_three_key_sweeps_draw_against_the_first_key() {
    let tmp = tempfile::tempdir().unwrap();
    let zip = tmp.path().join("zip");
    write_sweep(
        &zip,
        &["params.pi_l", "params.pi_s"],
        "zip",
        &[
            "1,2,ok,true,20,0.02,0.8,1.6,0.5,,,,",
            "2,4,ok,true,21,0.03,0.9,1.6,0.5,,,,",
        ],
    );
    let files = plot_dir(&zip).unwrap();
    assert_eq!(names(&files)[0], "period_vs_params_pi_l.svg");
    let p = Svg::load(&files[0]);
    assert!(p
        .all_text()
        .contains("zipped sweep: params.pi_s vary together with params.pi_l"));
    assert!(!p.all_text().contains("logarithmic"));

    let grid3 = tmp.path().join("grid3");
    let mut rows = Vec::new();
    for a in [1, 2, 3] {
        for b in [10, 20] {
            for c in ["x", "y"] {
                rows.push(format!(
                    "{a},{b},{c},ok,true,{},0.01,0.5,1.6,0.5,,,,",
                    a * b
                ));
            }
        }
    }
    let rows: Vec<&str> = rows.iter().map(String::as_str).collect();
    write_sweep(
        &grid3,
        &["time.h", "edge.1.gain", "edge.1.signal"],
        "grid",
        &rows,
    );
    let files = plot_dir(&grid3).unwrap();
    assert_eq!(names(&files)[0], "period_vs_time_h.svg");
    let p = Svg::load(&files[0]);
    for t in ["10, x", "10, y", "20, x", "20, y", "time.h"] {
        assert!(p.has_text(t), "{t:?}: {:?}", p.texts());
    }
    assert!(p
        .all_text()
        .contains("one line per value of (edge.1.gain, edge.1.signal)"));
    assert_eq!(
        data_strokes(&p, 3).len(),
        4,
        "one line per combination of the other keys"
    );
}

// ---------------------------------------------------------------------------------------
// Bad input

fn err(dir: &Path) -> String {
    match plot_dir(dir) {
        Ok(f) => panic!("{} plotted: {f:?}", dir.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_directory_without_outputs_is_neither() {
    let tmp = tempfile::tempdir().unwrap();
    let e = plot_dir(tmp.path()).unwrap_err();
    assert!(matches!(e, PlotError::NotAnOutputDir { .. }));
    assert_eq!(
        e.to_string(),
        format!(
            "{} is neither a run nor a sweep output directory (no summary.json or sweep.csv)",
            tmp.path().display()
        )
    );
    assert!(err(&tmp.path().join("missing")).contains("is neither a run nor a sweep"));
}

#[test]
fn a_bad_number_names_the_file_and_line_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    write_run(&dir, "bad", 1, None);
    let path = dir.join("trajectory.csv");
    let text = fs::read_to_string(&path).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut f: Vec<String> = lines[2].split(',').map(String::from).collect();
    f[2] = "1.2.3".into();
    lines[2] = f.join(",");
    fs::write(&path, lines.join("\n")).unwrap();
    let e = plot_dir(&dir).unwrap_err();
    assert!(matches!(e, PlotError::Csv { line: 3, .. }), "{e:?}");
    assert_eq!(
        e.to_string(),
        format!(
            "{}, line 3: column `x1`: `1.2.3` is not a number",
            path.display()
        )
    );
    assert!(
        !dir.join("figures").exists(),
        "inputs are checked before anything is written"
    );
}

#[test]
fn malformed_inputs_are_located_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let d = tmp.path().join(name);
        write_run(&d, name, 2, None);
        d
    };
    let edit = |d: &Path, file: &str, f: &dyn Fn(String) -> String| {
        let p = d.join(file);
        let t = fs::read_to_string(&p).unwrap();
        fs::write(&p, f(t)).unwrap();
    };

    let d = run("json");
    fs::write(d.join("summary.json"), "{\"segments\": 2,").unwrap();
    let e = err(&d);
    assert!(e.contains("summary.json: not valid JSON"), "{e}");

    let d = run("closed_form");
    edit(&d, "summary.json", &|t| {
        t.replace("\"closed_form\"", "\"other\"")
    });
    assert!(err(&d).contains("summary.json: key `closed_form`: missing"));

    let d = run("segments");
    edit(&d, "summary.json", &|t| {
        t.replace("\"segments\": 2", "\"segments\": 3")
    });
    let e = err(&d);
    assert!(
        e.contains("trajectory.csv, line 1: header") && e.contains("3 segments"),
        "{e}"
    );

    let d = run("short_row");
    edit(&d, "trajectory.csv", &|t| t + "61,1,2\n");
    let e = err(&d);
    assert!(
        e.contains("trajectory.csv, line 1203: 3 fields, expected 9"),
        "{e}"
    );

    let d = run("empty");
    fs::write(d.join("trajectory.csv"), "").unwrap();
    assert!(err(&d).contains("trajectory.csv, line 1: the file is empty"));

    let d = run("header_only");
    edit(&d, "trajectory.csv", &|t| {
        t.lines().next().unwrap().to_string()
    });
    assert!(err(&d).contains("no samples"));

    let d = run("events");
    edit(&d, "events.csv", &|t| t.replacen(",up", ",sideways", 1));
    let e = err(&d);
    assert!(
        e.contains("events.csv, line") && e.contains("`sideways`, expected `up` or `down`"),
        "{e}"
    );

    let d = run("event_segment");
    edit(&d, "events.csv", &|t| t + "9,1.0,up\n");
    assert!(err(&d).contains("`9` is not a segment id (1..=2)"));

    let d = run("no_events");
    fs::remove_file(d.join("events.csv")).unwrap();
    assert!(err(&d).contains("cannot read") && err(&d).contains("events.csv"));

    let d = tmp.path().join("sweep_number");
    write_sweep(&d, &["params.pi_s"], "grid", &["1,ok,true,abc,,,,,,,,"]);
    assert!(err(&d).contains("sweep.csv, line 2: column `period`: `abc` is not a number"));

    let d = tmp.path().join("sweep_keys");
    write_sweep(&d, &["params.pi_s"], "grid", &["1,ok,true,1,,,,,,,,"]);
    fs::write(
        d.join("sweep.json"),
        r#"{"keys": ["params.pi_l"], "mode": "grid"}"#,
    )
    .unwrap();
    assert!(err(&d).contains("sweep.json: keys [\"params.pi_l\"] do not match"));

    let d = tmp.path().join("sweep_status");
    write_sweep(&d, &["params.pi_s"], "grid", &["1,maybe,true,1,,,,,,,,"]);
    assert!(err(&d).contains("sweep.csv, line 2: column `status`: `maybe`"));

    let d = tmp.path().join("sweep_columns");
    fs::create_dir_all(&d).unwrap();
    fs::write(d.join("sweep.csv"), "index,a,status,period\n0,1,ok,2\n").unwrap();
    fs::write(d.join("sweep.json"), r#"{"keys": ["a"], "mode": "grid"}"#).unwrap();
    assert!(err(&d).contains("sweep.csv, line 1: columns after the swept keys"));

    let d = tmp.path().join("sweep_no_json");
    write_sweep(&d, &["params.pi_s"], "grid", &["1,ok,true,1,,,,,,,,"]);
    fs::remove_file(d.join("sweep.json")).unwrap();
    assert!(err(&d).contains("cannot read") && err(&d).contains("sweep.json"));
}

#[test]
fn non_finite_samples_and_a_single_sample_still_plot() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("nan");
    write_run(&dir, "nan", 2, Some((59.0, 59.01)));
    let p = dir.join("trajectory.csv");
    let t = fs::read_to_string(&p).unwrap();
    let mut lines: Vec<String> = t.lines().map(String::from).collect();
    for l in lines.iter_mut().skip(600).take(5) {
        let mut f: Vec<String> = l.split(',').map(String::from).collect();
        f[3] = "NaN".into();
        f[8] = "inf".into();
        *l = f.join(",");
    }
    fs::write(&p, lines.join("\n")).unwrap();
    let files = plot_dir(&dir).unwrap();
    assert_eq!(files.len(), 8);
    for f in &files {
        Svg::load(f);
    }
    // The window holds fewer than 2 samples: the last half is used, and said so.
    let lc = Svg::load(&dir.join("figures/limit_cycle.svg"));
    assert!(lc
        .all_text()
        .contains("the window holds fewer than 2 samples"));

    let one = tmp.path().join("one");
    write_run(&one, "one", 1, None);
    let p = one.join("trajectory.csv");
    let t = fs::read_to_string(&p).unwrap();
    let two: Vec<&str> = t.lines().take(2).collect();
    fs::write(&p, two.join("\n")).unwrap();
    fs::write(one.join("events.csv"), "segment,t,direction\n").unwrap();
    let files = plot_dir(&one).unwrap();
    assert_eq!(files.len(), 7);
    for f in &files {
        Svg::load(f);
    }
    // A lone sample is drawn as a dot per mass.
    let pos = Svg::load(&files[0]);
    let dots = pos
        .elements("circle")
        .into_iter()
        .filter(|e| e.max_x() < LEGEND_X)
        .count();
    assert_eq!(dots, 2);
}

//! `crawler view DIR`: `DIR/view.html`, one self-contained page that animates the crawler
//! of a run directory (no network, no CDN: the data, the script and the style are inside).
//!
//! The page draws the body (masses on the ground, each segment's spring coloured by its
//! voltage, tail and head marked, an arrow in the direction of travel), and beside it the
//! traces of the voltages, strains and centre of mass with a cursor at the shown time, and
//! the strain kymograph over the same time window as `crawler plot` (`--window T0:T1`;
//! default the last four periods). Play, pause, a time scrubber and a speed control.
//!
//! Frames: every `stride`-th sample of trajectory.csv, the least stride that keeps them at
//! most [`MAX_FRAMES`]; the page says which. Positions and voltages travel as base64
//! little-endian float32 arrays (frame-major), which the page decodes in one pass.

use std::fs;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use serde_json::{json, Value};

use super::run::RunInput;
use super::PlotError;

/// The most frames a page holds: a 64-segment run of t_end 400 sampled every 0.05 (8,001
/// samples) keeps every second one (4,001 frames, 2 MB of float32 data).
pub const MAX_FRAMES: usize = 5000;

/// The page: markup, style and script, with `/*DATA*/` where the run's JSON goes.
const PAGE: &str = include_str!("view.html");

/// What `crawler view` wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// `DIR/view.html`.
    pub path: PathBuf,
    /// Samples in trajectory.csv.
    pub samples: usize,
    /// Frames in the page.
    pub frames: usize,
    /// A frame every `stride` samples (and the last sample).
    pub stride: usize,
}

/// Write `dir/view.html` from the run in `dir`, its kymograph over `window` (default: the
/// last four periods, or the whole run without a period).
pub fn view_dir(dir: &Path, window: Option<(f64, f64)>) -> Result<View, PlotError> {
    let summary_path = dir.join("summary.json");
    if !summary_path.is_file() {
        return Err(PlotError::NotARunDir {
            dir: dir.to_path_buf(),
        });
    }
    let run = RunInput::read(dir)?;
    let (kymo, chosen) = run.kymograph_window(window)?;
    let data = page_data(&run, kymo, chosen);
    let html = page(&data.json);
    let path = dir.join("view.html");
    fs::write(&path, html).map_err(|source| PlotError::Write {
        path: path.clone(),
        source,
    })?;
    Ok(View {
        path,
        samples: data.samples,
        frames: data.frames,
        stride: data.stride,
    })
}

/// The page of `crawler run --live`: the same page without frames, which it takes from
/// the server's WebSocket (`crate::live`); its kymograph shows the last [`LIVE_WINDOW`]
/// time units received.
pub fn live_page(topology: &str, segments: usize, t_end: f64, s_switch: Option<f64>) -> String {
    let data = json!({
        "live": true,
        "topology": topology,
        "segments": segments,
        "method": "crawler run (live)",
        "t_end": t_end,
        "s_switch": s_switch.filter(|s| s.is_finite() && *s > 0.0),
        "period": null,
        "window_span": LIVE_WINDOW,
        "window_chosen": format!("the last {LIVE_WINDOW} time units received"),
    });
    page(&data)
}

/// The page with `data` in it. Inside a <script> element nothing may read as "</script":
/// JSON strings may hold '<' only as the escape \u003c.
fn page(data: &Value) -> String {
    PAGE.replace("/*DATA*/", &data.to_string().replace('<', "\\u003c"))
}

/// The time window of a live page's kymograph.
pub const LIVE_WINDOW: f64 = 40.0;

struct PageData {
    json: Value,
    samples: usize,
    frames: usize,
    stride: usize,
}

/// The least stride that keeps `samples` to at most `MAX_FRAMES` frames (the last sample
/// always among them).
fn stride_for(samples: usize) -> usize {
    samples.div_ceil(MAX_FRAMES).max(1)
}

/// The sample indices of the frames: every `stride`-th, and the last.
fn frame_indices(samples: usize, stride: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..samples).step_by(stride).collect();
    if idx.last() != Some(&(samples - 1)) {
        idx.push(samples - 1);
    }
    idx
}

fn base64_f32(values: impl Iterator<Item = f64>) -> String {
    let bytes: Vec<u8> = values.flat_map(|v| (v as f32).to_le_bytes()).collect();
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

fn page_data(run: &RunInput, kymo: (f64, f64), chosen: &str) -> PageData {
    let tr = &run.traj;
    let s = &run.summary;
    let n = s.segments;
    let samples = tr.t.len();
    let stride = stride_for(samples);
    let idx = frame_indices(samples, stride);
    let t: Vec<f64> = idx.iter().map(|&k| tr.t[k]).collect();
    let x = base64_f32(idx.iter().flat_map(|&k| (0..=n).map(move |j| tr.x[j][k])));
    let volt = base64_f32(idx.iter().flat_map(|&k| (0..n).map(move |i| tr.volt[i][k])));
    let finite = |v: Option<f64>| v.filter(|x| x.is_finite());
    let json = json!({
        "topology": s.topology,
        "segments": n,
        "method": s.method,
        "complete": s.complete,
        "period": finite(s.period),
        "crawl_speed": s.crawl_speed,
        "wave_speed": s.wave_speed,
        "v_fold": finite(s.v_fold),
        "s_switch": finite(s.s_switch),
        "samples": samples,
        "stride": stride,
        "frames": idx.len(),
        "t": base64_f32(t.iter().copied()),
        "x": x,
        "V": volt,
        "window": [kymo.0, kymo.1],
        "window_chosen": chosen,
    });
    PageData {
        json,
        samples,
        frames: idx.len(),
        stride,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_keep_both_ends_and_stay_within_the_cap() {
        for samples in [1, 2, 3, 4999, 5000, 5001, 8001, 12345] {
            let stride = stride_for(samples);
            let idx = frame_indices(samples, stride);
            assert_eq!(idx[0], 0);
            assert_eq!(*idx.last().unwrap(), samples - 1);
            assert!(
                idx.len() <= MAX_FRAMES + 1,
                "{samples}: {} frames",
                idx.len()
            );
            assert!(idx.windows(2).all(|w| w[1] > w[0] && w[1] - w[0] <= stride));
        }
        assert_eq!(stride_for(8001), 2);
        assert_eq!(stride_for(5000), 1);
        assert_eq!(stride_for(5001), 2);
    }

    #[test]
    fn float32_frames_decode_to_the_values() {
        let text = base64_f32([1.5, -2.25, 0.1].into_iter());
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(text)
            .unwrap();
        let back: Vec<f32> = bytes
            .chunks(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(back, vec![1.5f32, -2.25, 0.1f32]);
    }
}

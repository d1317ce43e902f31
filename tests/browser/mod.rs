//! Debian's chromium, headless, for tests/view.rs and the browser benchmarks
//! (benches/view.rs, benches/live.rs), and what those benchmarks share.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

use headless_chrome::{Browser, LaunchOptions};

/// `CHROMIUM`, or Debian's `/usr/bin/chromium` (not checked to exist).
pub fn chromium_path() -> PathBuf {
    std::env::var_os("CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"))
}

/// The browser at `path`, headless, `width` x `height`, without the background services
/// that try the (closed) network.
pub fn launch(path: &Path, (width, height): (u32, u32)) -> Browser {
    let args: Vec<&std::ffi::OsStr> = [
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
    ]
    .iter()
    .map(std::ffi::OsStr::new)
    .collect();
    Browser::new(LaunchOptions {
        path: Some(path.to_path_buf()),
        headless: true,
        sandbox: false,
        window_size: Some((width, height)),
        args,
        idle_browser_timeout: Duration::from_secs(300),
        ..LaunchOptions::default()
    })
    .expect("chromium starts")
}

/// The browser for a benchmark, or `None` with a message (benchmarks then do nothing).
pub fn for_bench() -> Option<PathBuf> {
    let path = chromium_path();
    if path.is_file() {
        Some(path)
    } else {
        eprintln!("no browser at {}: set CHROMIUM", path.display());
        None
    }
}

/// The release `crawler` binary the benchmarks run (built by `cargo build --release`).
pub fn release_crawler() -> PathBuf {
    let exe = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/release/crawler");
    assert!(
        exe.is_file(),
        "build the release binary first: cargo build --release"
    );
    exe
}

/// The median (the upper one of an even count).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The page address `crawler run --live` (the running `child`, its stderr going to
/// `stderr`) prints as `live view: URL (...)`; the child is killed and the caller panics
/// when none comes within 30 s.
pub fn live_url(child: &mut Child, stderr: &Path) -> String {
    let start = Instant::now();
    loop {
        let text = std::fs::read_to_string(stderr).unwrap_or_default();
        if let Some(line) = text.lines().find(|l| l.starts_with("live view: ")) {
            let url = line["live view: ".len()..]
                .split(' ')
                .next()
                .unwrap_or_default();
            return url.to_string();
        }
        if start.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("crawler run --live printed no address: {text}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

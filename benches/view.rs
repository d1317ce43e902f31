//! The page of `crawler view` in a real browser: how long a view of a 64-segment,
//! t_end 400 run takes to open (file to first drawn frame) and the frame rate it plays at.
//!
//! `cargo bench --bench view` (needs `/usr/bin/chromium` or `CHROMIUM=path`, and the
//! release `crawler` binary: `cargo build --release` first). It runs the chain with the
//! overlap scheme in one process (`simulate --method lockstep`, a few seconds), writes the
//! page, opens it in headless chromium five times and prints the medians.

use std::process::Command;
use std::time::{Duration, Instant};

#[path = "../tests/browser/mod.rs"]
mod browser;

const SEGMENTS: usize = 64;

/// A 64-segment travelling-wave chain (the bundled chains' coupling, alternating start).
fn topology() -> String {
    let mut t = format!(
        "name = \"chain{SEGMENTS}_wave\"\nsegments = {SEGMENTS}\n\n[time]\nt_end = 400.0\nh = 0.01\nsample_every = 0.05\nscheme = \"overlap\"\n"
    );
    for i in 1..=SEGMENTS {
        let v0 = if i % 2 == 1 { 2.0 } else { -2.0 };
        t += &format!("\n[[segment]]\nid = {i}\nv0 = {v0:.1}\n");
    }
    for i in 1..SEGMENTS {
        t += &format!(
            "\n[[edge]]\nfrom = {}\nto = {i}\nsignal = \"strain\"\ngain = -20000.0\n",
            i + 1
        );
        t += &format!(
            "\n[[edge]]\nfrom = {i}\nto = {}\nsignal = \"strain\"\ngain = 20000.0\n",
            i + 1
        );
    }
    t
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().expect("crawler runs");
    assert!(
        out.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn main() {
    let Some(browser_path) = browser::for_bench() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let topo = dir.path().join("chain64.toml");
    std::fs::write(&topo, topology()).unwrap();
    let out = dir.path().join("run");
    let start = Instant::now();
    run(Command::new(browser::release_crawler())
        .args(["simulate", "--method", "lockstep", "--out"])
        .arg(&out)
        .arg(&topo));
    println!(
        "run of {SEGMENTS} segments, t_end 400: {:.1} s",
        start.elapsed().as_secs_f64()
    );
    let said = run(Command::new(browser::release_crawler())
        .arg("view")
        .arg(&out));
    let page = out.join("view.html");
    let bytes = std::fs::metadata(&page).unwrap().len();
    println!("{}page: {:.2} MB", said, bytes as f64 / 1e6);

    let browser = browser::launch(&browser_path, (1280, 900));
    let url = format!("file://{}", page.display());
    let (mut opens, mut rates, mut ticks) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..5 {
        let tab = browser.new_tab().unwrap();
        tab.navigate_to(&url)
            .unwrap()
            .wait_until_navigated()
            .unwrap();
        let eval = |js: &str| -> f64 {
            let v = tab.evaluate(js, false).unwrap().value;
            v.and_then(|v| v.as_f64()).unwrap_or(f64::NAN)
        };
        // From the navigation's start (performance's time origin) to the first frame drawn.
        let t0 = Instant::now();
        while eval("window.crawlerView ? window.crawlerView.state().draws : 0") < 1.0 {
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "the page never drew"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        opens.push(eval("window.crawlerView.state().firstDrawMs"));
        // Play at 1x (one period in 2 s, ~65 frames of data a second) for 3 s.
        tab.evaluate("window.crawlerView.play()", false).unwrap();
        std::thread::sleep(Duration::from_millis(500));
        let d0 = eval("window.crawlerView.state().draws");
        let w0 = Instant::now();
        std::thread::sleep(Duration::from_secs(3));
        let d1 = eval("window.crawlerView.state().draws");
        rates.push((d1 - d0) / w0.elapsed().as_secs_f64());
        ticks.push(eval("window.crawlerView.state().fps"));
        tab.close(false).unwrap();
    }
    println!(
        "open (navigation start to first frame): median {:.0} ms of {:?}",
        browser::median(opens.clone()),
        opens.iter().map(|x| x.round()).collect::<Vec<_>>()
    );
    println!(
        "playing: {:.1} frames drawn/s (median), {:.0} animation callbacks/s",
        browser::median(rates),
        browser::median(ticks)
    );
}

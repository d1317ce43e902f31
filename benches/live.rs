//! What watching costs a run: `crawler run --live` with a page connected (headless
//! chromium) against the same `crawler run` without `--live`, in turn, on chain8_direct.
//!
//! `cargo bench --bench live` (needs `/usr/bin/chromium` or `CHROMIUM=path`, and the
//! release `crawler` binary: `cargo build --release` first). Prints each pair's whole-
//! command wall time and the run's stepping time (summary.json
//! `distributed.stepping_seconds`), the browser's CPU time while it watched, and the
//! medians of the ratios. `LIVE_T_END=1600`: a longer run.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

#[path = "../tests/browser/mod.rs"]
mod browser;

const PAIRS: usize = 5;

fn stepping(out: &Path) -> f64 {
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["distributed"]["stepping_seconds"].as_f64().unwrap()
}

/// CPU seconds (user + system) of every chromium process so far.
fn browser_cpu() -> f64 {
    let tick = 100.0; // USER_HZ on Linux
    let mut total = 0.0;
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else {
            continue;
        };
        let Some((name, rest)) = stat.split_once(") ") else {
            continue;
        };
        if !(name.ends_with("(chromium") || name.ends_with("(chrome")) {
            continue;
        }
        let f: Vec<&str> = rest.split(' ').collect();
        // Fields 14 and 15 of stat (utime, stime): 12 and 13 after the state field.
        let t: f64 = f[11].parse::<f64>().unwrap_or(0.0) + f[12].parse::<f64>().unwrap_or(0.0);
        total += t / tick;
    }
    total
}

fn main() {
    let Some(browser_path) = browser::for_bench() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // LIVE_T_END: a longer run than the bundled t_end 400, where opening the page weighs less.
    let mut topo = Path::new(env!("CARGO_MANIFEST_DIR")).join("topologies/chain8_direct.toml");
    if let Ok(t_end) = std::env::var("LIVE_T_END") {
        let text = std::fs::read_to_string(&topo).unwrap();
        let longer = text.replace("\nt_end = 400.0\n", &format!("\nt_end = {t_end}\n"));
        assert_ne!(text, longer, "chain8_direct.toml sets t_end = 400.0");
        topo = dir.path().join("chain8_direct.toml");
        std::fs::write(&topo, longer).unwrap();
    }
    // LIVE_BROWSER_PREFIX="nice -n 19" or "chrt --idle 0": the browser (and every process
    // it starts) run under that prefix, as a watcher that should take only the cores' idle
    // time is run.
    let browser_path = match std::env::var("LIVE_BROWSER_PREFIX") {
        Ok(prefix) => {
            let wrapper = dir.path().join("chromium-prefixed");
            std::fs::write(
                &wrapper,
                format!(
                    "#!/bin/sh\nexec {prefix} {} \"$@\"\n",
                    browser_path.display()
                ),
            )
            .unwrap();
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&wrapper, std::fs::Permissions::from_mode(0o755)).unwrap();
            println!("browser under: {prefix}");
            wrapper
        }
        Err(_) => browser_path,
    };
    let browser = browser::launch(&browser_path, (1200, 900));
    let (mut wall_ratio, mut step_ratio) = (Vec::new(), Vec::new());
    for pair in 0..PAIRS {
        // Without --live.
        let plain = dir.path().join(format!("plain{pair}"));
        let start = Instant::now();
        let status = Command::new(browser::release_crawler())
            .args(["run", "--quiet", "--out"])
            .arg(&plain)
            .arg(&topo)
            .stdout(Stdio::null())
            .status()
            .unwrap();
        assert!(status.success());
        let plain_wall = start.elapsed().as_secs_f64();
        // With --live and a page.
        let watched = dir.path().join(format!("live{pair}"));
        let err = dir.path().join(format!("live{pair}.stderr"));
        let cpu0 = browser_cpu();
        let start = Instant::now();
        let mut child = Command::new(browser::release_crawler())
            .args(["run", "--quiet", "--live", "--out"])
            .arg(&watched)
            .arg(&topo)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&err).unwrap())
            .spawn()
            .unwrap();
        let url = browser::live_url(&mut child, &err);
        let tab = browser.new_tab().unwrap();
        tab.navigate_to(&url).unwrap();
        assert!(child.wait().unwrap().success());
        let live_wall = start.elapsed().as_secs_f64();
        let cpu = browser_cpu() - cpu0;
        let read = |what: &str| {
            tab.evaluate(&format!("window.crawlerView.state().{what}"), false)
                .unwrap()
                .value
                .and_then(|v| v.as_f64())
                .unwrap_or(0.0)
        };
        let (frames, drawn) = (read("received"), read("drawn"));
        tab.close(false).unwrap();
        let (a, b) = (stepping(&watched), stepping(&plain));
        println!(
            "pair {pair}: whole command {live_wall:.3} s watched / {plain_wall:.3} s plain, stepping {a:.3} / {b:.3} s, {frames} frames received, {drawn} drawn ({:.1}/s of the stepping time), browser CPU {cpu:.2} s ({:.0} % of a core)",
            drawn / a,
            100.0 * cpu / live_wall
        );
        wall_ratio.push(live_wall / plain_wall);
        step_ratio.push(a / b);
    }
    println!(
        "watched / plain, medians of {PAIRS} pairs: whole command {:.3}, stepping {:.3}",
        browser::median(wall_ratio),
        browser::median(step_ratio)
    );
}

//! What opening a run to other programs costs it: `crawler run --open` (no client; then
//! with the Python watcher of examples/python reading every row) against the same
//! `crawler run`, in turn, on chain8_direct.
//!
//! `cargo bench --bench open` (needs the release `crawler` binary, `cargo build --release`
//! first; the watched variant needs python3 with iceoryx2 0.10 and is skipped, saying so,
//! without it). Prints each triple's whole-command wall times and the medians of the
//! ratios to the plain run. `OPEN_T_END=1600`: a longer run.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

#[path = "../tests/browser/mod.rs"]
mod browser;

const TRIPLES: usize = 5;

fn timed(args: &[&str], out: &Path, topo: &Path) -> f64 {
    let start = Instant::now();
    let status = Command::new(browser::release_crawler())
        .args(["run", "--quiet", "--out"])
        .arg(out)
        .args(args)
        .arg(topo)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    start.elapsed().as_secs_f64()
}

fn main() {
    let dir = tempfile::tempdir().unwrap();
    let mut topo = Path::new(env!("CARGO_MANIFEST_DIR")).join("topologies/chain8_direct.toml");
    if let Ok(t_end) = std::env::var("OPEN_T_END") {
        let text = std::fs::read_to_string(&topo).unwrap();
        let longer = text.replace("\nt_end = 400.0\n", &format!("\nt_end = {t_end}\n"));
        assert_ne!(text, longer, "chain8_direct.toml sets t_end = 400.0");
        topo = dir.path().join("chain8_direct.toml");
        std::fs::write(&topo, longer).unwrap();
    }
    let python = Command::new("python3")
        .args(["-c", "import iceoryx2"])
        .status()
        .is_ok_and(|s| s.success());
    if !python {
        println!("no python3 with iceoryx2: the watched runs are skipped");
    }
    let watcher = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/python/watch_voltages.py");
    let (mut open_ratio, mut watched_ratio) = (Vec::new(), Vec::new());
    println!("triple  plain s  open s  watched s");
    for i in 0..TRIPLES {
        let plain = timed(&[], &dir.path().join(format!("plain{i}")), &topo);
        let open = timed(&["--open"], &dir.path().join(format!("open{i}")), &topo);
        let mut watched = f64::NAN;
        if python {
            let id = format!("bench-open-{}-{i}", std::process::id());
            let mut client = Command::new("python3")
                .arg(&watcher)
                .arg(&id)
                .stdout(Stdio::null())
                .spawn()
                .unwrap();
            watched = timed(
                &["--open", "--run-id", &id],
                &dir.path().join(format!("watched{i}")),
                &topo,
            );
            assert!(client.wait().unwrap().success());
            watched_ratio.push(watched / plain);
        }
        open_ratio.push(open / plain);
        println!("{i:>6}  {plain:7.3}  {open:6.3}  {watched:9.3}");
    }
    println!(
        "median wall ratio to the plain run: --open {:.3}",
        browser::median(open_ratio)
    );
    if python {
        println!(
            "median wall ratio to the plain run: --open with a Python reader of every row {:.3}",
            browser::median(watched_ratio)
        );
    }
}

//! `crawler view DIR`: the page it writes, driven in a real browser (Debian's chromium,
//! headless, over the DevTools protocol), and its bad input.
//!
//! The browser tests need `/usr/bin/chromium` (or `CHROMIUM=path`): `.ci/run` installs
//! it. Without one they fail under CI (`CI` set) and say they were skipped elsewhere.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use headless_chrome::browser::tab::Tab;
use headless_chrome::protocol::cdp::types::Event;
use headless_chrome::protocol::cdp::Page::CaptureScreenshotFormatOption;
mod browser;
mod common;
use common::{children, crawler, repo};

/// The browser, or `None` (skipped) outside CI when there is none.
fn chromium() -> Option<PathBuf> {
    let path = browser::chromium_path();
    if path.is_file() {
        return Some(path);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "{} is missing: .ci/run installs Debian's chromium",
        path.display()
    );
    eprintln!("skipped: no browser at {}", path.display());
    None
}

/// A bundled topology run to `t_end` in `dir`: the run directory.
fn short_run(dir: &Path, topology: &str, t_end: &str) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("topologies").join(topology)).unwrap();
    assert!(text.contains("\nt_end = 400.0\n"), "{topology}");
    let topo = dir.join(topology);
    std::fs::write(
        &topo,
        text.replace("\nt_end = 400.0\n", &format!("\nt_end = {t_end}\n")),
    )
    .unwrap();
    let out = dir.join("run");
    crawler(
        dir,
        &[
            "simulate",
            topo.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    )
    .expect_code(0);
    out
}

/// A short run of `topology` with `crawler view` on it: the run directory.
fn viewed_run(dir: &Path, topology: &str, t_end: &str) -> PathBuf {
    let out = short_run(dir, topology, t_end);
    let view = crawler(dir, &["view", out.to_str().unwrap()]);
    view.expect_code(0);
    assert!(view.stdout.contains("view.html"), "{}", view.explain());
    out
}

/// What the page reports about itself (`window.crawlerView.state()`), as JSON.
fn state(tab: &Tab) -> serde_json::Value {
    let v = tab
        .evaluate("JSON.stringify(window.crawlerView.state())", false)
        .expect("the page answers");
    let text = v.value.and_then(|v| v.as_str().map(str::to_owned));
    serde_json::from_str(&text.expect("a string")).expect("JSON")
}

fn number(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("state.{key} in {v}"))
}

/// Wait until `ready(state)`, at most 20 s (a loaded machine).
fn wait_for(
    tab: &Tab,
    what: &str,
    ready: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let start = Instant::now();
    loop {
        let s = state(tab);
        if ready(&s) {
            return s;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "{what}: {s}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The page of a 4-segment run loads from disk with no console error or exception, its
/// animation advances when Play is clicked (frame, time and body positions change; two
/// screenshots differ), and a click on the scrubber moves the shown time and the traces'
/// cursor there. The screenshots are left in target/view-test/ to be looked at.
#[test]
fn the_view_plays_and_scrubs_in_a_real_browser() {
    let Some(browser_path) = chromium() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run = viewed_run(dir.path(), "chain4_direct.toml", "80");
    let page = run.join("view.html");
    let html = std::fs::read_to_string(&page).unwrap();
    // Self-contained: nothing is fetched.
    for fetch in ["src=\"http", "href=\"http", "src=\"//", "<link", "import("] {
        assert!(!html.contains(fetch), "view.html has {fetch:?}");
    }

    let browser = browser::launch(&browser_path, (1200, 900));
    let tab = browser.new_tab().unwrap();
    let problems = Arc::new(Mutex::new(Vec::<String>::new()));
    let seen = problems.clone();
    tab.add_event_listener(Arc::new(move |event: &Event| {
        let problem = match event {
            Event::RuntimeExceptionThrown(e) => Some(format!("exception: {:?}", e.params)),
            Event::RuntimeConsoleAPICalled(e) => {
                let kind = format!("{:?}", e.params.Type);
                (kind.contains("Error") || kind.contains("Warning"))
                    .then(|| format!("console {kind}: {:?}", e.params.args))
            }
            Event::LogEntryAdded(e) => {
                let level = format!("{:?}", e.params.entry.level);
                level
                    .contains("Error")
                    .then(|| format!("log {level}: {}", e.params.entry.text))
            }
            _ => None,
        };
        if let Some(p) = problem {
            seen.lock().unwrap().push(p);
        }
    }))
    .unwrap();
    tab.enable_runtime().unwrap();
    tab.enable_log().unwrap();
    let url = format!("file://{}", page.display());
    tab.navigate_to(&url)
        .unwrap()
        .wait_until_navigated()
        .unwrap();

    let first = wait_for(&tab, "first frame drawn", |s| number(s, "draws") >= 1.0);
    assert_eq!(number(&first, "frame"), 0.0, "{first}");
    assert_eq!(first["playing"], false, "{first}");
    let frames = number(&first, "frames");
    assert!(frames > 100.0, "{first}");
    let body_at_start = tab
        .evaluate("JSON.stringify(window.crawlerView.bodyX())", false)
        .unwrap()
        .value;

    let out = repo().join("target").join("view-test");
    std::fs::create_dir_all(&out).unwrap();
    let shot = |name: &str| {
        let png = tab
            .capture_screenshot(CaptureScreenshotFormatOption::Png, None, None, true)
            .unwrap();
        std::fs::write(out.join(name), &png).unwrap();
        png
    };
    let still = shot("view-start.png");

    // Play.
    tab.find_element("#play").unwrap().click().unwrap();
    let playing = wait_for(&tab, "the animation advances", |s| {
        s["playing"] == true && number(s, "frame") >= 20.0
    });
    assert!(
        number(&playing, "time") > number(&first, "time"),
        "{playing}"
    );
    let body_now = tab
        .evaluate("JSON.stringify(window.crawlerView.bodyX())", false)
        .unwrap()
        .value;
    assert_ne!(body_now, body_at_start, "the body moved");
    let moving = shot("view-playing.png");
    assert_ne!(still, moving, "two screenshots of a playing page differ");

    // Pause, then scrub: a click at three quarters of the scrubber's track.
    tab.find_element("#play").unwrap().click().unwrap();
    let paused = wait_for(&tab, "paused", |s| s["playing"] == false);
    let scrub = tab.find_element("#scrub").unwrap();
    let bx = scrub.get_box_model().unwrap();
    let (x, y) = (
        bx.content.top_left.x + 0.75 * bx.content.width(),
        bx.content.top_left.y + bx.content.height() / 2.0,
    );
    tab.click_point(headless_chrome::browser::tab::point::Point { x, y })
        .unwrap();
    let scrubbed = wait_for(&tab, "the scrubber moves the time", |s| {
        (number(s, "frame") - number(&paused, "frame")).abs() > 0.2 * frames
    });
    let fraction = number(&scrubbed, "frame") / (frames - 1.0);
    assert!(
        (fraction - 0.75).abs() < 0.05,
        "a click at 3/4 of the track shows frame {} of {frames}",
        number(&scrubbed, "frame")
    );
    assert!(
        number(&scrubbed, "cursorX") > number(&paused, "cursorX") + 50.0,
        "the traces' cursor moved right: {paused} -> {scrubbed}"
    );
    shot("view-scrubbed.png");

    let problems = problems.lock().unwrap();
    assert!(problems.is_empty(), "console: {problems:#?}");
}

/// Bad input: no run there, no or a broken trajectory.csv, an unreadable one, a bad
/// window: a located error and exit code 2, and no page written.
#[test]
fn bad_view_input_is_a_located_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = short_run(d, "chain4_direct.toml", "5.0");
    let good = std::fs::read_to_string(run.join("trajectory.csv")).unwrap();
    let case = |name: &str, trajectory: Option<&str>| -> PathBuf {
        let c = d.join(name);
        std::fs::create_dir_all(&c).unwrap();
        for f in ["summary.json", "events.csv"] {
            std::fs::copy(run.join(f), c.join(f)).unwrap();
        }
        if let Some(t) = trajectory {
            std::fs::write(c.join("trajectory.csv"), t).unwrap();
        }
        c
    };
    let mut lines: Vec<&str> = good.lines().collect();
    let last = lines.pop().unwrap();
    let truncated = format!("{}\n{}", lines.join("\n"), &last[..last.len() / 2]);
    // The first data row's second field.
    let non_numeric = {
        let mut rows: Vec<String> = good.lines().map(str::to_owned).collect();
        let mut f: Vec<&str> = rows[1].split(',').collect();
        f[1] = "abc";
        rows[1] = f.join(",");
        rows.join("\n")
    };
    let unreadable = case("unreadable", None);
    std::fs::create_dir(unreadable.join("trajectory.csv")).unwrap();
    let cases: Vec<(PathBuf, Vec<String>)> = vec![
        (d.join("nothing"), vec!["not a run output directory".into()]),
        (
            case("missing", None),
            vec!["trajectory.csv".into(), "cannot read".into()],
        ),
        (
            case("truncated", Some(&truncated)),
            vec!["trajectory.csv, line".into()],
        ),
        (
            case("non_numeric", Some(&non_numeric)),
            vec!["trajectory.csv, line 2".into(), "abc".into()],
        ),
        (unreadable, vec!["cannot read".into()]),
    ];
    for (c, wants) in &cases {
        let wants: Vec<&str> = wants.iter().map(String::as_str).collect();
        crawler(d, &["view", c.to_str().unwrap()]).expect(2, &wants);
        assert!(!c.join("view.html").exists(), "{}", c.display());
    }
    for window in ["30:40", "3:1", "x:2"] {
        crawler(d, &["view", run.to_str().unwrap(), "--window", window]).expect(2, &["window"]);
    }
    assert!(!run.join("view.html").exists());
}

/// `crawler run --live` started in `dir` (stderr to a file), without fail-over (a killed
/// segment stops the run): the child and the page's URL it printed.
fn live_run(dir: &Path, topology: &Path, out: &Path) -> (std::process::Child, String) {
    let err = dir.join("live.stderr");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args(["run", "--quiet", "--live", "--max-restarts", "0", "--out"])
        .arg(out)
        .arg(topology)
        .current_dir(dir)
        .stdin(std::process::Stdio::null())
        .stdout(std::fs::File::create(dir.join("live.stdout")).unwrap())
        .stderr(std::fs::File::create(&err).unwrap())
        .spawn()
        .expect("crawler runs");
    let url = browser::live_url(&mut child, &err);
    assert!(url.starts_with("http://127.0.0.1:"), "{url}");
    (child, url)
}

/// The live page of a real `crawler run` (chain4_direct, t_end 800: several seconds, so a
/// page slow to start on a loaded machine still joins while the run goes): it
/// receives frames while the run goes (progress, latency), a second page closed mid-run
/// does not disturb the run, and when the run ends the page shows its final state: every
/// sample of trajectory.csv, the last one the run's end, marked complete.
#[test]
fn the_live_page_follows_a_real_run_to_its_end() {
    let Some(browser_path) = chromium() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let text = std::fs::read_to_string(repo().join("topologies/chain4_direct.toml")).unwrap();
    let topo = d.join("chain4_direct.toml");
    std::fs::write(
        &topo,
        text.replace("\nt_end = 400.0\n", "\nt_end = 800.0\n"),
    )
    .unwrap();
    let out = d.join("run");
    let browser = browser::launch(&browser_path, (1200, 900));
    let (tab, other) = (browser.new_tab().unwrap(), browser.new_tab().unwrap());
    let (mut child, url) = live_run(d, &topo, &out);
    other.navigate_to(&url).unwrap();
    tab.navigate_to(&url)
        .unwrap()
        .wait_until_navigated()
        .unwrap();
    wait_for(&tab, "a frame arrives", |s| number(s, "received") >= 1.0);
    other.close(false).unwrap();
    let ended = wait_for(&tab, "the run's end arrives", |s| !s["ended"].is_null());
    // Frames came while the run went: the first at a step before the last.
    assert!(number(&ended, "received") >= 2.0, "{ended}");
    assert!(
        number(&ended, "firstDone") < number(&ended, "steps"),
        "{ended}"
    );
    let status = child.wait().unwrap();
    assert!(status.success(), "crawler run --live: {status}");
    assert_eq!(ended["ended"]["complete"], true, "{ended}");
    let meta = tab
        .evaluate("document.getElementById('meta').textContent", false)
        .unwrap()
        .value
        .unwrap();
    assert!(meta.as_str().unwrap().contains("run complete"), "{meta}");

    // Every sample of trajectory.csv, the last one shown.
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|f| f.parse().unwrap()).collect())
        .collect();
    assert_eq!(number(&ended, "frames") as usize, rows.len(), "{ended}");
    assert_eq!(number(&ended, "frame") as usize, rows.len() - 1, "{ended}");
    let last = rows.last().unwrap();
    assert_eq!(number(&ended, "time"), last[0]);
    let body: Vec<f64> = serde_json::from_str(
        tab.evaluate("JSON.stringify(window.crawlerView.bodyX())", false)
            .unwrap()
            .value
            .unwrap()
            .as_str()
            .unwrap(),
    )
    .unwrap();
    assert_eq!(body.len(), 5);
    for (j, x) in body.iter().enumerate() {
        assert!(
            (x - last[1 + j]).abs() <= 1e-9 * last[1 + j].abs().max(1.0),
            "x{j}: {x} vs {}",
            last[1 + j]
        );
    }
    std::fs::create_dir_all(repo().join("target/view-test")).unwrap();
    let png = tab
        .capture_screenshot(CaptureScreenshotFormatOption::Png, None, None, true)
        .unwrap();
    std::fs::write(repo().join("target/view-test/live-ended.png"), png).unwrap();
}

/// `--live` that cannot listen (an address in use, a malformed one) is a configuration
/// error before the run starts: exit 2, the address named, no output written. A run whose
/// page never connects ends as any run.
#[test]
fn live_runs_refuse_bad_addresses_and_need_no_page() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let topo = repo().join("topologies/single.toml");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port().to_string();
    let out = d.join("out");
    for (addr, want) in [
        (port.as_str(), "cannot listen there"),
        ("localhost:x", "expected PORT"),
    ] {
        let r = crawler(
            d,
            &[
                "run",
                "--quiet",
                "--live",
                addr,
                "--out",
                out.to_str().unwrap(),
                topo.to_str().unwrap(),
            ],
        );
        r.expect(2, &["--live", want]);
        assert!(!out.exists(), "{}", r.explain());
    }
    let text = std::fs::read_to_string(&topo).unwrap();
    let short = d.join("single.toml");
    std::fs::write(
        &short,
        text.replace("\nt_end = 200.0\n", "\nt_end = 20.0\n"),
    )
    .unwrap();
    assert_ne!(text, std::fs::read_to_string(&short).unwrap());
    let r = crawler(
        d,
        &[
            "run",
            "--quiet",
            "--live",
            "--out",
            out.to_str().unwrap(),
            short.to_str().unwrap(),
        ],
    );
    r.expect(0, &["live view: http://127.0.0.1:"]);
    assert!(out.join("trajectory.csv").is_file());
}

/// A live run that stops early (one of its segment processes killed) ends its page with
/// the reason: not complete, "run stopped: segment process ... died", and the run's
/// outputs hold what was computed (exit 1).
#[test]
fn the_live_page_says_why_a_run_stopped() {
    let Some(browser_path) = chromium() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let topo = repo().join("topologies/chain4_direct.toml");
    let out = d.join("run");
    let browser = browser::launch(&browser_path, (1200, 900));
    let tab = browser.new_tab().unwrap();
    let (mut child, url) = live_run(d, &topo, &out);
    tab.navigate_to(&url)
        .unwrap()
        .wait_until_navigated()
        .unwrap();
    wait_for(&tab, "a frame arrives", |s| number(s, "received") >= 1.0);
    let segment = children(child.id())
        .into_iter()
        .find(|&p| {
            std::fs::read(format!("/proc/{p}/cmdline"))
                .is_ok_and(|c| String::from_utf8_lossy(&c).contains("segment"))
        })
        .expect("a segment process of the run");
    assert!(std::process::Command::new("kill")
        .args(["-9", &segment.to_string()])
        .status()
        .unwrap()
        .success());
    let ended = wait_for(&tab, "the run's end arrives", |s| !s["ended"].is_null());
    assert_eq!(child.wait().unwrap().code(), Some(1));
    assert_eq!(ended["ended"]["complete"], false, "{ended}");
    let reason = ended["ended"]["reason"].as_str().unwrap_or_default();
    assert!(
        reason.contains("segment process") && reason.contains("died"),
        "{ended}"
    );
    let meta = tab
        .evaluate("document.getElementById('meta').textContent", false)
        .unwrap()
        .value
        .unwrap();
    assert!(
        meta.as_str()
            .unwrap()
            .contains("run stopped: segment process"),
        "{meta}"
    );
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("\"complete\": false"), "{summary}");
}

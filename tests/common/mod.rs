//! Helpers shared by the end-to-end tests of the `crawler` binary (each test file that
//! declares `mod common;` uses some of them).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A file's text; a missing file fails the test with its path.
pub fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// How long any one command of [`crawler`] may take (each needs well under a second).
pub const TIMEOUT: Duration = Duration::from_secs(60);

/// Run `crawler args...` in `dir`, killing it after [`TIMEOUT`]. Output goes to files, so
/// a chatty command cannot block on a full pipe.
pub fn crawler(dir: &Path, args: &[&str]) -> Run {
    let out_path = dir.join(".stdout");
    let err_path = dir.join(".stderr");
    let mut child = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .spawn()
        .expect("the crawler binary runs");
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        if start.elapsed() > TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "crawler {} did not finish within {TIMEOUT:?}",
                args.join(" ")
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let read = |p: &Path| String::from_utf8_lossy(&std::fs::read(p).unwrap()).into_owned();
    Run {
        what: format!("crawler {}", args.join(" ")),
        code: status.code(),
        stdout: read(&out_path),
        stderr: read(&err_path),
    }
}

/// Children of `pid` (scanning /proc/*/stat for the parent pid).
pub fn children(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) else {
            continue;
        };
        // Field 4 (after the parenthesised command name) is the parent pid.
        if let Some(rest) = stat.rsplit_once(") ") {
            let fields: Vec<&str> = rest.1.split_whitespace().collect();
            if fields.get(1).and_then(|f| f.parse::<u32>().ok()) == Some(pid) {
                out.push(p);
            }
        }
    }
    out.sort_unstable();
    out
}

/// A finished command with everything needed to explain a failure.
pub struct Run {
    /// The command line.
    pub what: String,
    /// Its exit code (`None`: ended by a signal).
    pub code: Option<i32>,
    /// What it printed.
    pub stdout: String,
    /// What it printed on stderr.
    pub stderr: String,
}

impl Run {
    /// Command, status and both outputs, for assertion messages.
    pub fn explain(&self) -> String {
        format!(
            "command: {}\nstatus: {:?}\n--- stdout\n{}\n--- stderr\n{}",
            self.what, self.code, self.stdout, self.stderr
        )
    }

    /// Exit code `code` and no panic.
    pub fn expect_code(&self, code: i32) -> &Self {
        self.expect(code, &[])
    }

    /// Exit code `code`, no panic, and every `wants` substring in stderr.
    pub fn expect(&self, code: i32, wants: &[&str]) -> &Self {
        assert_eq!(self.code, Some(code), "{}", self.explain());
        assert!(!self.stderr.contains("panicked"), "{}", self.explain());
        for want in wants {
            assert!(
                self.stderr.contains(want),
                "stderr lacks {want:?}\n{}",
                self.explain()
            );
        }
        self
    }
}

/// The `*.toml` files of `tests/data/<dir>`, each with its `# expect:` substrings (at
/// least one per file, and at least `min` files).
pub fn corpus(dir: &str, min: usize) -> Vec<(PathBuf, Vec<String>)> {
    let dir = repo().join("tests/data").join(dir);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(
        files.len() >= min,
        "{}: only {} files",
        dir.display(),
        files.len()
    );
    files
        .into_iter()
        .map(|f| {
            let text = std::fs::read_to_string(&f).unwrap();
            let expects: Vec<String> = text
                .lines()
                .filter_map(|l| l.strip_prefix("# expect:"))
                .map(|e| e.trim().to_string())
                .collect();
            assert!(
                !expects.is_empty(),
                "{} has no '# expect:' line",
                f.display()
            );
            (f, expects)
        })
        .collect()
}

/// `python3` with iceoryx2 0.10, or a failure that says how to get it.
pub fn python() -> &'static str {
    let ok = Command::new("python3")
        .args(["-c", "import iceoryx2, importlib.metadata as m; assert m.version('iceoryx2').startswith('0.10')"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "these tests run the Python clients of examples/python: they need python3 with \
         iceoryx2 0.10 (pip install iceoryx2==0.10.0; .ci/run installs it)"
    );
    "python3"
}

/// A Python client of examples/python with `args`, its stdout and stderr to files in `dir`.
pub fn client(dir: &Path, script: &str, args: &[&str]) -> (Child, PathBuf) {
    let out = dir.join(format!("{script}.out"));
    let child = Command::new(python())
        .arg(repo().join("examples/python").join(script))
        .args(args)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out).unwrap())
        .stderr(std::fs::File::create(dir.join(format!("{script}.err"))).unwrap())
        .spawn()
        .expect("python3 runs");
    (child, out)
}

/// The arguments of examples/python/steer_pulse.py (after the run id) that steer one
/// pulse into segment 2 once the run has passed t = 40.
pub const PULSE_INTO_2: [&str; 10] = [
    "--segment",
    "2",
    "--current",
    "-1.5",
    "--duration",
    "4",
    "--after",
    "40",
    "--margin",
    "30",
];

/// The CPU latency request device (Linux PM QoS).
pub const CPU_LATENCY: &str = "/dev/cpu_dma_latency";

/// The machine's CPU latency limit now (the smallest request held; 2,000,000,000 when
/// none is), if the device can be read.
pub fn cpu_latency_now() -> Option<i32> {
    use std::io::Read as _;
    let mut bytes = [0u8; 4];
    std::fs::File::open(CPU_LATENCY)
        .and_then(|mut f| f.read_exact(&mut bytes))
        .ok()?;
    Some(i32::from_ne_bytes(bytes))
}

/// Whether this process could make a CPU latency request: the device opens for writing
/// (opening alone requests nothing).
pub fn cpu_latency_writable() -> bool {
    std::fs::OpenOptions::new()
        .write(true)
        .open(CPU_LATENCY)
        .is_ok()
}

/// Read the CPU latency limit every millisecond until `child` exits (killed after
/// [`TIMEOUT`]); the smallest value seen meanwhile and whether it exited with 0.
pub fn cpu_latency_while(child: &mut Child) -> (Option<i32>, bool) {
    let start = Instant::now();
    let mut least: Option<i32> = None;
    loop {
        if let Some(now) = cpu_latency_now() {
            least = Some(least.map_or(now, |l| l.min(now)));
        }
        if let Some(status) = child.try_wait().expect("wait") {
            return (least, status.success());
        }
        if start.elapsed() > TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the child did not finish within {TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// `run` refused a CPU latency request it may not make: exit 2, naming the device.
pub fn expect_cpu_latency_refused(run: &Run) {
    run.expect_code(2);
    assert!(
        run.stderr
            .contains("--cpu-latency 0: cannot open /dev/cpu_dma_latency"),
        "{}",
        run.explain()
    );
}

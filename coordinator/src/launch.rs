//! Spawning and supervising the segment processes of one run.
//!
//! Every child is the `crawler` binary itself (`current_exe()`) running the hidden
//! `segment` subcommand, so `crawler run` works straight after `cargo run --release`. The
//! children's stderr goes to one file each in the run directory, shown when a child fails.
//! Dropping [`Children`] kills and reaps whatever is still running: no orphan survives the
//! coordinator's failure paths.
//!
//! The children run in one process group of their own, so the Ctrl-C a terminal sends to
//! its foreground group reaches only the coordinator, which then stops the run gracefully
//! (see [`crate::interrupt`]) instead of seeing its segments die under it. Job control
//! still reaches them: [`forward_job_control`] makes a Ctrl-Z (SIGTSTP) of the coordinator
//! stop the children's group first, and its SIGCONT (`fg`, `bg`) continue it.

use std::ffi::OsString;
use std::fs::File;
use std::io;
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::Once;
use std::time::{Duration, Instant};

/// The process group of the running children (0: none).
static CHILD_GROUP: AtomicI32 = AtomicI32::new(0);

/// The arguments of a segment process reading its config from `config`.
pub fn segment_args(config: impl Into<OsString>) -> Vec<OsString> {
    vec!["segment".into(), "--config".into(), config.into()]
}

/// From now on, SIGTSTP stops the children's process group and then this process, and
/// SIGCONT continues the group (idempotent).
pub fn forward_job_control() -> io::Result<()> {
    static ONCE: Once = Once::new();
    let mut result = Ok(());
    ONCE.call_once(|| {
        // SAFETY: the actions only load an atomic and call kill(2) / raise(3), which are
        // async-signal-safe.
        result = unsafe {
            signal_hook::low_level::register(libc::SIGTSTP, || {
                let group = CHILD_GROUP.load(Ordering::SeqCst);
                if group > 0 {
                    libc::kill(-group, libc::SIGSTOP);
                }
                libc::raise(libc::SIGSTOP);
            })
            .and_then(|_| {
                signal_hook::low_level::register(libc::SIGCONT, || {
                    let group = CHILD_GROUP.load(Ordering::SeqCst);
                    if group > 0 {
                        libc::kill(-group, libc::SIGCONT);
                    }
                })
            })
            .map(|_| ())
        };
    });
    result
}

/// One spawned segment process.
#[derive(Debug)]
struct Running {
    id: usize,
    child: Child,
    stderr: PathBuf,
    status: Option<ExitStatus>,
}

impl Running {
    /// What the child wrote to stderr so far (empty when unreadable).
    fn stderr_text(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }
}

/// The segment processes of a run.
#[derive(Debug)]
pub struct Children {
    running: Vec<Running>,
}

impl Children {
    /// Spawn `exe args(id)` for every id, stderr to `dir/segment-<id>.stderr`.
    pub fn spawn(
        exe: &Path,
        dir: &Path,
        ids: impl IntoIterator<Item = usize>,
        args: impl Fn(usize) -> Vec<OsString>,
    ) -> io::Result<Self> {
        let mut c = Children {
            running: Vec::new(),
        };
        for id in ids {
            let stderr = dir.join(format!("segment-{id}.stderr"));
            // The first child starts the group, the others join it.
            let group = c.running.first().map_or(0, |r| r.child.id() as i32);
            let child = Command::new(exe)
                .args(args(id))
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(File::create(&stderr)?)
                .process_group(group)
                .spawn()?;
            if group == 0 {
                CHILD_GROUP.store(child.id() as i32, Ordering::SeqCst);
            }
            c.running.push(Running {
                id,
                child,
                stderr,
                status: None,
            });
        }
        Ok(c)
    }

    /// Spawn `exe args` again for child `id`, which has exited (fail-over): into the same
    /// process group, its stderr appended to its file. Returns the new pid.
    pub fn respawn(&mut self, id: usize, exe: &Path, args: Vec<OsString>) -> io::Result<u32> {
        let r = self
            .running
            .iter_mut()
            .find(|r| r.id == id)
            .ok_or_else(|| io::Error::other(format!("no child {id}")))?;
        let stderr = std::fs::OpenOptions::new().append(true).open(&r.stderr)?;
        let group = CHILD_GROUP.load(Ordering::SeqCst);
        let spawn = |group: i32| {
            Command::new(exe)
                .args(&args)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(stderr.try_clone()?)
                .process_group(group)
                .spawn()
        };
        let child = match spawn(group) {
            // Every process of the group has died (setpgid: EPERM): a group of its own,
            // which the others respawned after it join.
            Err(e) if group != 0 && e.kind() == io::ErrorKind::PermissionDenied => {
                let child = spawn(0)?;
                CHILD_GROUP.store(child.id() as i32, Ordering::SeqCst);
                child
            }
            other => other?,
        };
        r.child = child;
        r.status = None;
        Ok(r.child.id())
    }

    /// Whether child `id` is one of these.
    pub fn has(&self, id: usize) -> bool {
        self.running.iter().any(|r| r.id == id)
    }

    /// Kill and reap child `id` (fail-over restarts it).
    pub fn kill_one(&mut self, id: usize) {
        if let Some(r) = self.running.iter_mut().find(|r| r.id == id) {
            if r.status.is_none() {
                let _ = r.child.kill();
                r.status = r.child.wait().ok();
            }
        }
    }

    /// Process ids of the children (for tests that check nothing is left behind).
    pub fn pids(&self) -> Vec<u32> {
        self.running.iter().map(|r| r.child.id()).collect()
    }

    /// Note the exit status of every child that has exited since the last look.
    fn reap(&mut self) {
        for r in &mut self.running {
            if r.status.is_none() {
                if let Ok(Some(s)) = r.child.try_wait() {
                    r.status = Some(s);
                }
            }
        }
    }

    /// The first child found to have exited unsuccessfully: its id, status and stderr.
    pub fn failed(&mut self) -> Option<(usize, ExitStatus, String)> {
        self.reap();
        for r in &self.running {
            if let Some(s) = r.status {
                if !s.success() {
                    let text = r.stderr_text();
                    return Some((r.id, s, tail(&text, 20)));
                }
            }
        }
        None
    }

    /// How many children have exited (reaping those that just did), without reading
    /// their stderr as [`Children::exited`] does.
    pub fn exited_count(&mut self) -> usize {
        self.reap();
        self.running.iter().filter(|r| r.status.is_some()).count()
    }

    /// Every child that has exited: its id, pid, status, and the end of its stderr (`ids`
    /// and order as spawned).
    pub fn exited(&mut self) -> Vec<(usize, u32, ExitStatus, String)> {
        self.reap();
        let mut out = Vec::new();
        for r in &self.running {
            if let Some(s) = r.status {
                let text = r.stderr_text();
                out.push((r.id, r.child.id(), s, tail(&text, 20)));
            }
        }
        out
    }

    /// What each child wrote to stderr (the last 5 lines), for those that wrote anything:
    /// (id, text), in spawn order.
    pub fn stderr_tails(&self) -> Vec<(usize, String)> {
        self.running
            .iter()
            .filter_map(|r| {
                let text = r.stderr_text();
                let text = tail(text.trim_end(), 5);
                (!text.is_empty()).then_some((r.id, text))
            })
            .collect()
    }

    /// The children that are still running but stopped (SIGSTOP, or traced), from the state
    /// letter of `/proc/<pid>/stat` (`T` or `t`): their ids.
    pub fn stopped(&self) -> Vec<usize> {
        self.running
            .iter()
            .filter(|r| r.status.is_none())
            .filter(|r| matches!(process_state(r.child.id()), Some('T' | 't')))
            .map(|r| r.id)
            .collect()
    }

    /// Wait until every child has exited, at most `timeout`; true when all exited.
    pub fn wait_all(&mut self, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        loop {
            self.reap();
            if self.running.iter().all(|r| r.status.is_some()) {
                return true;
            }
            if Instant::now() >= deadline {
                return false;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Whether every child exited successfully (after [`Children::wait_all`]).
    pub fn all_succeeded(&self) -> bool {
        self.running
            .iter()
            .all(|r| r.status.is_some_and(|s| s.success()))
    }

    /// Kill and reap every child still running.
    pub fn kill_all(&mut self) {
        CHILD_GROUP.store(0, Ordering::SeqCst);
        for r in &mut self.running {
            if r.status.is_none() {
                let _ = r.child.kill();
                r.status = r.child.wait().ok();
            }
        }
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        self.kill_all();
    }
}

/// The state letter of a process (`R`, `S`, `T`, ...), from `/proc/<pid>/stat`.
fn process_state(pid: u32) -> Option<char> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name is parenthesised and may contain anything: the state follows the
    // last ')'.
    stat.rsplit_once(") ")?.1.chars().next()
}

/// The last `lines` lines of `text`.
fn tail(text: &str, lines: usize) -> String {
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

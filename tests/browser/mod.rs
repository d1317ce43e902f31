//! Debian's chromium, headless, for tests/view.rs and benches/view.rs.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::time::Duration;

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

//! `--cpu-latency MICROSECONDS`: the kernel's CPU latency request (Linux PM QoS,
//! `/dev/cpu_dma_latency`) for as long as a run goes.
//!
//! A segment that waits for a neighbour's message on another host leaves its core idle,
//! and an idle core goes to sleep: waking it is part of every crossing (on this project's
//! 2-core VM about 50 us; on boards with deep idle states it can be hundreds). Writing a
//! latency to `/dev/cpu_dma_latency` and keeping the file open asks the kernel's cpuidle
//! governor to use only idle states that wake within it; `0` keeps idle cores polling.
//! The request is the machine's (every CPU) and lasts while the file is open: the kernel
//! drops it when the process closes it or dies, so a killed run leaves nothing behind.
//! A polling idle core draws power and, in a VM, keeps its vCPU busy: this is opt-in.
//!
//! Opening the device needs write access to it (root, or a udev rule for a group).

use std::fs::{File, OpenOptions};
use std::io::Write as _;
use std::path::Path;

/// The device of the CPU latency request.
pub const DEVICE: &str = "/dev/cpu_dma_latency";

/// The largest request accepted, in microseconds (a second: beyond any idle state's exit
/// latency).
pub const MAX_US: u32 = 1_000_000;

/// The command-line option, shared by `crawler run`, `crawler host` and `crawler bench
/// hosts`.
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct Args {
    /// Ask the kernel (Linux PM QoS, /dev/cpu_dma_latency) to keep this machine's CPUs
    /// able to wake within MICROSECONDS while the run goes, 0 to 1000000; 0 keeps idle
    /// cores polling. Cuts the wake-up of a core that waits for another host (at the cost
    /// of power). Needs write access to the device, e.g. root (docs/hosts.md, "Waking idle
    /// cores").
    #[arg(long = "cpu-latency", value_name = "MICROSECONDS", value_parser = clap::value_parser!(u32).range(0..=MAX_US as i64))]
    pub cpu_latency: Option<u32>,
}

impl Args {
    /// Make the request now, if one was asked for.
    pub fn request(&self) -> Result<Option<CpuLatency>, String> {
        self.cpu_latency.map(CpuLatency::request).transpose()
    }

    /// Check that the request can be made later ([`CpuLatency::check`]), if asked for.
    pub fn check(&self) -> Result<(), String> {
        self.cpu_latency.map_or(Ok(()), CpuLatency::check)
    }
}

/// A CPU latency request, held until dropped.
#[derive(Debug)]
pub struct CpuLatency {
    _device: File,
    us: u32,
}

impl CpuLatency {
    /// Ask for at most `us` microseconds of CPU wake-up latency until this is dropped.
    pub fn request(us: u32) -> Result<CpuLatency, String> {
        Self::request_at(Path::new(DEVICE), us)
    }

    /// Whether a request could be made: the device opens for writing (opening alone asks
    /// nothing: a request without a value is the kernel's default, no constraint).
    pub fn check(us: u32) -> Result<(), String> {
        open(Path::new(DEVICE), us).map(drop)
    }

    /// The request's microseconds.
    pub fn us(&self) -> u32 {
        self.us
    }

    /// [`CpuLatency::request`] on `path` (the device, or a file in the tests).
    fn request_at(path: &Path, us: u32) -> Result<CpuLatency, String> {
        let mut device = open(path, us)?;
        // The kernel reads a native-endian s32 (or its text in hexadecimal).
        let value = i32::try_from(us).expect("at most MAX_US");
        device
            .write_all(&value.to_ne_bytes())
            .map_err(|e| format!("--cpu-latency {us}: cannot write {}: {e}", path.display()))?;
        Ok(CpuLatency {
            _device: device,
            us,
        })
    }
}

fn open(path: &Path, us: u32) -> Result<File, String> {
    OpenOptions::new().write(true).open(path).map_err(|e| {
        let why = match e.kind() {
            std::io::ErrorKind::NotFound => {
                "this system has no CPU latency request (it is Linux's PM QoS)".to_string()
            }
            std::io::ErrorKind::PermissionDenied => format!(
                "the request needs write access to {} (root, or a udev rule giving it to a \
                 group); docs/hosts.md, \"Waking idle cores\"",
                path.display()
            ),
            _ => "see docs/hosts.md, \"Waking idle cores\"".to_string(),
        };
        format!(
            "--cpu-latency {us}: cannot open {}: {e}: {why}",
            path.display()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_writes_its_microseconds_as_the_kernel_reads_them() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("device");
        std::fs::write(&path, b"").unwrap();
        let held = CpuLatency::request_at(&path, 75).unwrap();
        assert_eq!(held.us(), 75);
        assert_eq!(std::fs::read(&path).unwrap(), 75i32.to_ne_bytes());
    }

    #[test]
    fn a_device_that_cannot_be_opened_is_named_with_the_reason() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("absent");
        let e = CpuLatency::request_at(&path, 0).unwrap_err();
        assert!(e.starts_with("--cpu-latency 0: cannot open "), "{e}");
        assert!(e.contains(&path.display().to_string()), "{e}");
        assert!(e.contains("no CPU latency request"), "{e}");
    }
}

//! Smoke tests of `crawler bench`: the output has every key of INTERFACE.md and the
//! statistics are consistent. No timing thresholds.

use std::path::Path;
use std::process::Command;
use std::sync::Mutex;

/// The latency benchmark spins on both cores: never run two at once.
static SERIAL: Mutex<()> = Mutex::new(());

const TRANSPORTS: [&str; 4] = [
    "iceoryx2_spin",
    "iceoryx2_blocking",
    "unix_datagram",
    "tcp_loopback",
];

#[test]
fn bench_latency_json_has_every_transport_and_key() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let out = Command::new(env!("CARGO_BIN_EXE_crawler"))
        .args(["bench", "latency", "--json", "--round-trips", "200"])
        .output()
        .expect("crawler runs");
    assert!(
        out.status.success(),
        "crawler bench latency failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["bench"], "latency");
    assert_eq!(v["payload_bytes"], 64);
    for key in ["cpu", "cores", "kernel"] {
        assert!(!v["machine"][key].is_null(), "machine.{key} missing");
    }
    for t in TRANSPORTS {
        let s = &v["transports"][t];
        assert!(s.is_object(), "transport {t} missing in {v}");
        assert_eq!(s["round_trips"], 200, "{t}");
        let f = |k: &str| {
            s[k].as_f64()
                .unwrap_or_else(|| panic!("{t}.{k} missing or not a number"))
        };
        let (p50, p99, p999, max) = (f("p50_us"), f("p99_us"), f("p999_us"), f("max_us"));
        assert!(f("mean_us") > 0.0, "{t}");
        assert!(
            0.0 < p50 && p50 <= p99 && p99 <= p999 && p999 <= max,
            "{t}: p50 {p50} p99 {p99} p99.9 {p999} max {max}"
        );
    }
}

#[test]
fn latency_run_checks_and_counts() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let r = coordinator::bench::latency::run(Path::new(env!("CARGO_BIN_EXE_crawler")), 200, 20)
        .expect("latency benchmark runs");
    assert_eq!(r.transports.len(), TRANSPORTS.len());
    for t in TRANSPORTS {
        let s = &r.transports[t];
        assert_eq!(s.round_trips, 200);
        assert_eq!(s.warmup, 20);
        assert!(0.0 < s.min_us && s.min_us <= s.p50_us && s.p999_us <= s.max_us);
    }
}

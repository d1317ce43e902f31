//! The bare transports of `crawler bench latency`: round trips of the 64-byte segment
//! message between the measuring process and one child process (`crawler latency-peer`),
//! for four transports one after the other:
//!
//! - `iceoryx2_spin`: the project's [`Outbox`] / [`Peers`] on `ipc::Service`, the receiver
//!   busy-polls ([`WaitStrategy::BusyPoll`]);
//! - `iceoryx2_blocking`: the same with [`WaitStrategy::Blocking`] (event-service wake-ups in
//!   bounded slices);
//! - `unix_datagram`: a pair of bound `UnixDatagram` sockets, blocking receives;
//! - `tcp_loopback`: one TCP connection on 127.0.0.1 with `TCP_NODELAY`, blocking reads.
//!
//! The message is [`Boundary`] with `step` = sequence number and every other field a
//! function of it ([`message`]). The echo side checks every message it receives (consecutive
//! sequence numbers, exact payload) before echoing it; the measuring side checks every echo.
//! Any mismatch is an error, so no number can come from skipped work. Warm-up round trips
//! are excluded; every measured one goes to the caller's sink (the coordinator's statistics).

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, ensure, Context};
use iceoryx2::prelude::ipc;

use super::housekeeping;
use super::names::{Kind, RunId};
use super::ports::{Outbox, Peers, WaitStrategy};
use crate::local::{Boundary, OwnState};

/// Every single wait (one message, one connection, the child's exit) is bounded by this.
pub const WAIT: Duration = Duration::from_secs(5);
/// How long the two sides wait for each other's iceoryx2 ports (a cold start takes tens of
/// ms, a loaded machine more).
pub const CONNECT: Duration = Duration::from_secs(10);
/// Payload size in bytes.
pub const PAYLOAD_BYTES: usize = std::mem::size_of::<Boundary>();
const _: () = assert!(PAYLOAD_BYTES == 64);

/// The measuring side's segment id on the iceoryx2 services.
const ME: u32 = 0;
/// The echo side's segment id.
const PEER: u32 = 1;

/// The transports, in measurement order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Transport {
    /// iceoryx2 publish-subscribe, receivers busy-poll.
    Iceoryx2Spin,
    /// iceoryx2 publish-subscribe with event-service wake-ups.
    Iceoryx2Blocking,
    /// Unix datagram sockets.
    UnixDatagram,
    /// TCP on 127.0.0.1 with TCP_NODELAY.
    TcpLoopback,
}

impl Transport {
    /// All transports, in measurement order.
    pub const ALL: [Transport; 4] = [
        Transport::Iceoryx2Spin,
        Transport::Iceoryx2Blocking,
        Transport::UnixDatagram,
        Transport::TcpLoopback,
    ];

    /// The name in the report and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2Spin => "iceoryx2_spin",
            Transport::Iceoryx2Blocking => "iceoryx2_blocking",
            Transport::UnixDatagram => "unix_datagram",
            Transport::TcpLoopback => "tcp_loopback",
        }
    }
}

impl std::str::FromStr for Transport {
    type Err = String;

    /// A name of [`Transport::name`].
    fn from_str(s: &str) -> Result<Self, String> {
        Transport::ALL
            .into_iter()
            .find(|t| t.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Transport::ALL.iter().map(|t| t.name()).collect();
                format!("unknown transport {s:?} (one of {})", names.join(", "))
            })
    }
}

/// The message with sequence number `k`: every field is a function of `k`.
pub fn message(k: u64) -> Boundary {
    let s = k as f64;
    Boundary {
        step: k,
        segment: k ^ 0xa5a5_a5a5_a5a5_a5a5,
        t: s * 0.01,
        state: OwnState {
            x: s * 0.5,
            v: -s,
            voltage: s * 0.25 + 1.0,
            x_tail: s * 2.0,
            v_tail: s * 1e-3,
        },
    }
}

fn encode(m: &Boundary) -> [u8; PAYLOAD_BYTES] {
    let words = [
        m.step,
        m.segment,
        m.t.to_bits(),
        m.state.x.to_bits(),
        m.state.v.to_bits(),
        m.state.voltage.to_bits(),
        m.state.x_tail.to_bits(),
        m.state.v_tail.to_bits(),
    ];
    let mut out = [0u8; PAYLOAD_BYTES];
    for (chunk, w) in out.chunks_exact_mut(8).zip(words) {
        chunk.copy_from_slice(&w.to_ne_bytes());
    }
    out
}

fn decode(b: &[u8; PAYLOAD_BYTES]) -> Boundary {
    let w = |i: usize| u64::from_ne_bytes(b[8 * i..8 * i + 8].try_into().expect("8 bytes"));
    Boundary {
        step: w(0),
        segment: w(1),
        t: f64::from_bits(w(2)),
        state: OwnState {
            x: f64::from_bits(w(3)),
            v: f64::from_bits(w(4)),
            voltage: f64::from_bits(w(5)),
            x_tail: f64::from_bits(w(6)),
            v_tail: f64::from_bits(w(7)),
        },
    }
}

/// Error unless `got` is exactly message `k` (bit for bit).
fn check(side: &str, k: u64, got: &Boundary) -> anyhow::Result<()> {
    ensure!(
        encode(got) == encode(&message(k)),
        "{side}: expected message {k}, got {got:?}"
    );
    Ok(())
}

/// One transport's ping-pong: `send(k)` then `recv(k)` (which waits for and checks the
/// echo), timed per round trip.
trait PingPong {
    fn send(&mut self, m: &Boundary) -> anyhow::Result<()>;
    fn recv(&mut self, k: u64) -> anyhow::Result<Boundary>;
}

fn ping_pong(
    p: &mut dyn PingPong,
    round_trips: usize,
    warmup: usize,
    samples: &mut dyn FnMut(f64),
) -> anyhow::Result<()> {
    for k in 0..(warmup + round_trips) as u64 {
        let m = message(k);
        let t0 = Instant::now();
        p.send(&m)?;
        let echo = p.recv(k)?;
        let dt = t0.elapsed();
        check("measuring side", k, &echo)?;
        if k as usize >= warmup {
            samples(dt.as_secs_f64() * 1e6);
        }
    }
    Ok(())
}

fn echo(p: &mut dyn PingPong, total: usize) -> anyhow::Result<()> {
    for k in 0..total as u64 {
        let m = p.recv(k)?;
        check("echo side", k, &m)?;
        p.send(&m)?;
    }
    Ok(())
}

/// iceoryx2: the project's outbox to the other side and its peers (one source).
struct Iox {
    outbox: Outbox<ipc::Service, Boundary>,
    peers: Peers<ipc::Service, Boundary>,
    strategy: WaitStrategy,
    // Dropped last: the ports above belong to it.
    _node: iceoryx2::prelude::Node<ipc::Service>,
}

impl Iox {
    fn connect(run: &RunId, me: u32, other: u32, strategy: WaitStrategy) -> anyhow::Result<Self> {
        let node = housekeeping::node::<ipc::Service>(run, &format!("latency-{me}"))?;
        let peers = Peers::create(&node, run, Kind::Boundary, me, &[other])?;
        let outbox = Outbox::create(&node, run, Kind::Boundary, me, &[other])?;
        outbox.wait_for_subscribers(1, CONNECT)?;
        peers.wait_for_publishers(CONNECT)?;
        Ok(Self {
            outbox,
            peers,
            strategy,
            _node: node,
        })
    }
}

impl PingPong for Iox {
    fn send(&mut self, m: &Boundary) -> anyhow::Result<()> {
        Ok(self.outbox.publish(m)?)
    }

    fn recv(&mut self, k: u64) -> anyhow::Result<Boundary> {
        let got = self.peers.recv_step(k, WAIT, self.strategy)?;
        ensure!(
            got.len() == 1,
            "expected one message of step {k}, got {}",
            got.len()
        );
        Ok(got[0])
    }
}

struct Datagram {
    socket: UnixDatagram,
    to: PathBuf,
}

impl PingPong for Datagram {
    fn send(&mut self, m: &Boundary) -> anyhow::Result<()> {
        let n = self.socket.send_to(&encode(m), &self.to)?;
        ensure!(n == PAYLOAD_BYTES, "sent {n} of {PAYLOAD_BYTES} bytes");
        Ok(())
    }

    fn recv(&mut self, k: u64) -> anyhow::Result<Boundary> {
        let mut buf = [0u8; PAYLOAD_BYTES + 1];
        let n = self
            .socket
            .recv(&mut buf)
            .with_context(|| format!("waiting for datagram {k}"))?;
        ensure!(n == PAYLOAD_BYTES, "datagram {k} has {n} bytes");
        Ok(decode(buf[..PAYLOAD_BYTES].try_into().expect("64 bytes")))
    }
}

struct Tcp(TcpStream);

impl Tcp {
    fn new(stream: TcpStream) -> anyhow::Result<Self> {
        stream.set_nonblocking(false)?;
        stream.set_nodelay(true)?;
        stream.set_read_timeout(Some(WAIT))?;
        stream.set_write_timeout(Some(WAIT))?;
        Ok(Self(stream))
    }
}

impl PingPong for Tcp {
    fn send(&mut self, m: &Boundary) -> anyhow::Result<()> {
        Ok(self.0.write_all(&encode(m))?)
    }

    fn recv(&mut self, k: u64) -> anyhow::Result<Boundary> {
        let mut buf = [0u8; PAYLOAD_BYTES];
        self.0
            .read_exact(&mut buf)
            .with_context(|| format!("waiting for TCP message {k}"))?;
        Ok(decode(&buf))
    }
}

/// What the echo side is told on its command line.
#[derive(Debug, Clone)]
pub struct Peer {
    /// Which transport.
    pub transport: Transport,
    /// Run id of the shared-memory services.
    pub run: String,
    /// Measured round trips.
    pub round_trips: usize,
    /// Warm-up round trips.
    pub warmup: usize,
    /// Socket directory (unix_datagram) or host:port (tcp_loopback).
    pub addr: Option<String>,
}

/// The echo side, `crawler latency-peer`: connect, echo `warmup + round_trips` checked
/// messages, exit. Prints nothing on stdout.
pub fn peer(a: Peer) -> anyhow::Result<()> {
    housekeeping::init_logging();
    let total = a.warmup + a.round_trips;
    let addr = || {
        a.addr
            .clone()
            .context("--addr is required for this transport")
    };
    match a.transport {
        Transport::Iceoryx2Spin | Transport::Iceoryx2Blocking => {
            let run = RunId::new(&a.run)?;
            let strategy = if a.transport == Transport::Iceoryx2Spin {
                WaitStrategy::BusyPoll
            } else {
                WaitStrategy::Blocking
            };
            let mut p = Iox::connect(&run, PEER, ME, strategy)?;
            echo(&mut p, total)
        }
        Transport::UnixDatagram => {
            let dir = PathBuf::from(addr()?);
            let socket = UnixDatagram::bind(dir.join("peer.sock"))?;
            socket.set_read_timeout(Some(WAIT))?;
            let mut p = Datagram {
                socket,
                to: dir.join("main.sock"),
            };
            // Hello: tells the measuring side this socket is bound.
            p.socket.send_to(&[0], &p.to)?;
            echo(&mut p, total)
        }
        Transport::TcpLoopback => {
            let stream = TcpStream::connect_timeout(&addr()?.parse()?, WAIT)?;
            let mut p = Tcp::new(stream)?;
            echo(&mut p, total)
        }
    }
}

/// The child process; killed on drop unless it has exited.
struct ChildGuard(Option<Child>);

impl ChildGuard {
    /// Wait (bounded by [`WAIT`]) for a successful exit.
    fn finish(mut self) -> anyhow::Result<()> {
        let mut child = self.0.take().expect("finish is called once");
        let start = Instant::now();
        loop {
            if let Some(status) = child.try_wait()? {
                let mut err = String::new();
                if let Some(mut e) = child.stderr.take() {
                    let _ = e.read_to_string(&mut err);
                }
                ensure!(
                    status.success(),
                    "latency peer failed ({status}): {}",
                    err.trim()
                );
                return Ok(());
            }
            if start.elapsed() > WAIT {
                let _ = child.kill();
                let _ = child.wait();
                bail!("latency peer did not exit within {WAIT:?}; killed");
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Kill the child and return what it wrote on stderr.
    fn kill(mut self) -> String {
        let mut err = String::new();
        if let Some(mut child) = self.0.take() {
            let _ = child.kill();
            let _ = child.wait();
            if let Some(mut e) = child.stderr.take() {
                let _ = e.read_to_string(&mut err);
            }
        }
        err
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(child) = &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn spawn(
    exe: &Path,
    t: Transport,
    run: &RunId,
    round_trips: usize,
    warmup: usize,
    addr: Option<&str>,
) -> anyhow::Result<ChildGuard> {
    let mut cmd = Command::new(exe);
    cmd.args([
        "latency-peer",
        "--transport",
        t.name(),
        "--run",
        run.as_str(),
    ])
    .args(["--round-trips", &round_trips.to_string()])
    .args(["--warmup", &warmup.to_string()]);
    if let Some(addr) = addr {
        cmd.args(["--addr", addr]);
    }
    let child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("could not start {} latency-peer", exe.display()))?;
    Ok(ChildGuard(Some(child)))
}

/// Measure one transport against a fresh `exe latency-peer` child: every measured round
/// trip (warm-up ones excluded), in microseconds, goes to `samples`.
pub fn measure(
    exe: &Path,
    t: Transport,
    round_trips: usize,
    warmup: usize,
    samples: &mut dyn FnMut(f64),
) -> anyhow::Result<()> {
    let run = RunId::unique();
    let result = match t {
        Transport::Iceoryx2Spin | Transport::Iceoryx2Blocking => {
            let strategy = if t == Transport::Iceoryx2Spin {
                WaitStrategy::BusyPoll
            } else {
                WaitStrategy::Blocking
            };
            let child = spawn(exe, t, &run, round_trips, warmup, None)?;
            let r = Iox::connect(&run, ME, PEER, strategy)
                .and_then(|mut p| ping_pong(&mut p, round_trips, warmup, samples));
            let r = finish(child, r);
            let c = housekeeping::cleanup::<ipc::Service>(&run);
            r?;
            c.context("iceoryx2 cleanup")?;
            Ok(())
        }
        Transport::UnixDatagram => {
            let dir = std::env::temp_dir().join(format!("crawler-latency-{run}"));
            std::fs::create_dir(&dir).with_context(|| format!("creating {}", dir.display()))?;
            let r = (|| {
                let socket = UnixDatagram::bind(dir.join("main.sock"))?;
                socket.set_read_timeout(Some(WAIT))?;
                let dir_str = dir.to_str().context("temp dir is not UTF-8")?;
                let child = spawn(exe, t, &run, round_trips, warmup, Some(dir_str))?;
                let r = (|| {
                    let mut hello = [0u8; 8];
                    let n = socket
                        .recv(&mut hello)
                        .context("waiting for the peer's hello")?;
                    ensure!(n == 1 && hello[0] == 0, "unexpected hello of {n} bytes");
                    let mut p = Datagram {
                        socket,
                        to: dir.join("peer.sock"),
                    };
                    ping_pong(&mut p, round_trips, warmup, samples)
                })();
                finish(child, r)
            })();
            let _ = std::fs::remove_dir_all(&dir);
            r
        }
        Transport::TcpLoopback => {
            let listener = TcpListener::bind("127.0.0.1:0")?;
            let addr = listener.local_addr()?.to_string();
            let child = spawn(exe, t, &run, round_trips, warmup, Some(&addr))?;
            let r = (|| {
                listener.set_nonblocking(true)?;
                let start = Instant::now();
                let stream = loop {
                    match listener.accept() {
                        Ok((s, _)) => break s,
                        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                            ensure!(
                                start.elapsed() < WAIT,
                                "the peer did not connect within {WAIT:?}"
                            );
                            std::thread::sleep(Duration::from_micros(200));
                        }
                        Err(e) => return Err(e.into()),
                    }
                };
                let mut p = Tcp::new(stream)?;
                ping_pong(&mut p, round_trips, warmup, samples)
            })();
            finish(child, r)
        }
    };
    result.with_context(|| format!("transport {}", t.name()))
}

/// On success wait for the child's clean exit; on failure kill it and attach its stderr.
fn finish(child: ChildGuard, r: anyhow::Result<()>) -> anyhow::Result<()> {
    match r {
        Ok(()) => {
            child.finish()?;
            Ok(())
        }
        Err(e) => {
            let err = child.kill();
            let err = err.trim();
            if err.is_empty() {
                Err(e)
            } else {
                Err(e.context(format!("latency peer stderr: {err}")))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoding_round_trips() {
        let m = message(12345);
        assert_eq!(decode(&encode(&m)), m);
        assert!(check("t", 12345, &m).is_ok());
        assert!(check("t", 12346, &m).is_err());
    }

    #[test]
    fn transport_names_read_back() {
        for t in Transport::ALL {
            assert_eq!(t.name().parse::<Transport>(), Ok(t));
        }
        assert!("carrier_pigeon".parse::<Transport>().is_err());
    }
}

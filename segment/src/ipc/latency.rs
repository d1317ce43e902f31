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
    /// iceoryx2 publish-subscribe of byte slices of any size: the sender writes into a
    /// loaned shared-memory sample, the receiver checks the sample in place; receivers
    /// busy-poll. Only in the payload sweep.
    Iceoryx2Loan,
    /// Unix datagram sockets.
    UnixDatagram,
    /// TCP on 127.0.0.1 with TCP_NODELAY.
    TcpLoopback,
}

impl Transport {
    /// All transports, in measurement order.
    /// The transports of the payload sweep, in measurement order.
    pub const PAYLOAD: [Transport; 3] = [
        Transport::Iceoryx2Loan,
        Transport::UnixDatagram,
        Transport::TcpLoopback,
    ];

    /// The transports of the 64-byte segment message, in measurement order.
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
            Transport::Iceoryx2Loan => "iceoryx2_loan",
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
            .chain([Transport::Iceoryx2Loan])
            .find(|t| t.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Transport::ALL
                    .iter()
                    .chain(&[Transport::Iceoryx2Loan])
                    .map(|t| t.name())
                    .collect();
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

#[cfg(test)]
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

/// Byte `j` of message `k` when it is longer than the segment message: the 64 bytes of
/// [`message`]`(k)`, then bytes that are a function of `(k, j)`.
fn fill(k: u64, out: &mut [u8]) {
    let head = encode(&message(k));
    let n = head.len().min(out.len());
    out[..n].copy_from_slice(&head[..n]);
    for (j, b) in out.iter_mut().enumerate().skip(n) {
        *b = pattern(k, j);
    }
}

fn pattern(k: u64, j: usize) -> u8 {
    (k.wrapping_mul(31) ^ (j as u64).wrapping_mul(7) ^ (j as u64 >> 8)) as u8
}

/// Error unless `got` is exactly message `k` of its length.
fn verify(side: &str, k: u64, got: &[u8], len: usize) -> anyhow::Result<()> {
    ensure!(
        got.len() == len,
        "{side}: message {k} has {} bytes, not {len}",
        got.len()
    );
    let head = encode(&message(k));
    let n = head.len().min(len);
    let bad = (0..len).find(|&j| got[j] != if j < n { head[j] } else { pattern(k, j) });
    ensure!(
        bad.is_none(),
        "{side}: message {k} differs at byte {}",
        bad.unwrap_or(0)
    );
    Ok(())
}

/// One transport's ping-pong of messages of `len` bytes: `send(k)` then `recv(k)` (which
/// waits for message `k` and checks every byte of it).
trait PingPong {
    fn send(&mut self, k: u64, len: usize) -> anyhow::Result<()>;
    fn recv(&mut self, k: u64, len: usize, side: &str) -> anyhow::Result<()>;
}

fn ping_pong(
    p: &mut dyn PingPong,
    len: usize,
    round_trips: usize,
    warmup: usize,
    samples: &mut dyn FnMut(f64),
) -> anyhow::Result<()> {
    for k in 0..(warmup + round_trips) as u64 {
        let t0 = Instant::now();
        p.send(k, len)?;
        p.recv(k, len, "measuring side")?;
        let dt = t0.elapsed();
        if k as usize >= warmup {
            samples(dt.as_secs_f64() * 1e6);
        }
    }
    Ok(())
}

fn echo(p: &mut dyn PingPong, len: usize, total: usize) -> anyhow::Result<()> {
    for k in 0..total as u64 {
        p.recv(k, len, "echo side")?;
        p.send(k, len)?;
    }
    Ok(())
}

/// iceoryx2: the project's outbox to the other side and its peers (one source); the
/// segment message only.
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
    fn send(&mut self, k: u64, len: usize) -> anyhow::Result<()> {
        ensure!(
            len == PAYLOAD_BYTES,
            "the segment message has {PAYLOAD_BYTES} bytes"
        );
        Ok(self.outbox.publish(&message(k))?)
    }

    fn recv(&mut self, k: u64, _len: usize, side: &str) -> anyhow::Result<()> {
        let got = self.peers.recv_step(k, WAIT, self.strategy)?;
        ensure!(
            got.len() == 1,
            "expected one message of step {k}, got {}",
            got.len()
        );
        check(side, k, &got[0])
    }
}

/// The shared-memory side of transport `t` for participant `me` talking to `other`
/// (messages of `payload` bytes).
fn shared_memory(
    t: Transport,
    run: &RunId,
    me: u32,
    other: u32,
    payload: usize,
) -> anyhow::Result<Box<dyn PingPong>> {
    Ok(match t {
        Transport::Iceoryx2Spin => Box::new(Iox::connect(run, me, other, WaitStrategy::BusyPoll)?),
        Transport::Iceoryx2Blocking => {
            Box::new(Iox::connect(run, me, other, WaitStrategy::Blocking)?)
        }
        Transport::Iceoryx2Loan => Box::new(IoxSlice::connect(run, me, other, payload)?),
        Transport::UnixDatagram | Transport::TcpLoopback => {
            bail!("{} is not a shared-memory transport", t.name())
        }
    })
}

type Bytes = [u8];

/// iceoryx2 byte slices: a publisher that writes each message into a loaned sample and a
/// subscriber that checks each sample in place.
struct IoxSlice {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, Bytes, ()>,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, Bytes, ()>,
    // Dropped last: the ports above belong to it.
    _node: iceoryx2::prelude::Node<ipc::Service>,
}

impl IoxSlice {
    fn connect(run: &RunId, me: u32, other: u32, len: usize) -> anyhow::Result<Self> {
        use iceoryx2::prelude::PortFactory as _;
        let node = housekeeping::node::<ipc::Service>(run, &format!("latency-{me}"))?;
        let open = |owner: u32| {
            node.service_builder(&super::names::service(run, Kind::Boundary, owner))
                .publish_subscribe::<Bytes>()
                .max_publishers(1)
                .max_subscribers(1)
                .subscriber_max_buffer_size(2)
                .history_size(0)
                .open_or_create()
        };
        let mine = open(me)?;
        let theirs = open(other)?;
        let publisher = mine
            .publisher_builder()
            .initial_max_slice_len(len)
            .create()?;
        let subscriber = theirs.subscriber_builder().create()?;
        let start = Instant::now();
        while mine.dynamic_config().number_of_subscribers() < 1
            || theirs.dynamic_config().number_of_publishers() < 1
        {
            ensure!(
                start.elapsed() < CONNECT,
                "the peer did not connect within {CONNECT:?}"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
        // Connect the subscriber to the publisher now there (see `Inbox::connect`).
        subscriber.has_samples()?;
        Ok(Self {
            publisher,
            subscriber,
            _node: node,
        })
    }
}

impl PingPong for IoxSlice {
    fn send(&mut self, k: u64, len: usize) -> anyhow::Result<()> {
        let mut sample = self.publisher.loan_slice_uninit(len)?;
        let head = encode(&message(k));
        let n = head.len().min(len);
        for (j, b) in sample.payload_mut().iter_mut().enumerate() {
            b.write(if j < n { head[j] } else { pattern(k, j) });
        }
        // SAFETY: every byte of the payload was written just above.
        let sample = unsafe { sample.assume_init() };
        sample.send()?;
        Ok(())
    }

    fn recv(&mut self, k: u64, len: usize, side: &str) -> anyhow::Result<()> {
        let start = Instant::now();
        loop {
            if let Some(sample) = self.subscriber.receive()? {
                return verify(side, k, sample.payload(), len);
            }
            ensure!(
                start.elapsed() < WAIT,
                "{side}: message {k} did not arrive within {WAIT:?}"
            );
            std::hint::spin_loop();
        }
    }
}

struct Datagram {
    socket: UnixDatagram,
    to: PathBuf,
    buf: Vec<u8>,
}

impl PingPong for Datagram {
    fn send(&mut self, k: u64, len: usize) -> anyhow::Result<()> {
        self.buf.resize(len + 1, 0);
        fill(k, &mut self.buf[..len]);
        let n = self.socket.send_to(&self.buf[..len], &self.to)?;
        ensure!(n == len, "sent {n} of {len} bytes");
        Ok(())
    }

    fn recv(&mut self, k: u64, len: usize, side: &str) -> anyhow::Result<()> {
        self.buf.resize(len + 1, 0);
        let n = self
            .socket
            .recv(&mut self.buf)
            .with_context(|| format!("waiting for datagram {k}"))?;
        verify(side, k, &self.buf[..n], len)
    }
}

struct Tcp(TcpStream, Vec<u8>);

impl Tcp {
    fn new(stream: TcpStream) -> anyhow::Result<Self> {
        stream.set_nonblocking(false)?;
        stream.set_nodelay(true)?;
        stream.set_read_timeout(Some(WAIT))?;
        stream.set_write_timeout(Some(WAIT))?;
        Ok(Self(stream, Vec::new()))
    }
}

impl PingPong for Tcp {
    fn send(&mut self, k: u64, len: usize) -> anyhow::Result<()> {
        self.1.resize(len, 0);
        fill(k, &mut self.1);
        Ok(self.0.write_all(&self.1)?)
    }

    fn recv(&mut self, k: u64, len: usize, side: &str) -> anyhow::Result<()> {
        self.1.resize(len, 0);
        self.0
            .read_exact(&mut self.1)
            .with_context(|| format!("waiting for TCP message {k}"))?;
        verify(side, k, &self.1, len)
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
    /// Message size in bytes ([`PAYLOAD_BYTES`] for the segment message).
    pub payload: usize,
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
        Transport::Iceoryx2Spin | Transport::Iceoryx2Blocking | Transport::Iceoryx2Loan => {
            let run = RunId::new(&a.run)?;
            let mut p = shared_memory(a.transport, &run, PEER, ME, a.payload)?;
            echo(&mut *p, a.payload, total)
        }
        Transport::UnixDatagram => {
            let dir = PathBuf::from(addr()?);
            let socket = UnixDatagram::bind(dir.join("peer.sock"))?;
            socket.set_read_timeout(Some(WAIT))?;
            let mut p = Datagram {
                socket,
                to: dir.join("main.sock"),
                buf: Vec::new(),
            };
            // Hello: tells the measuring side this socket is bound.
            p.socket.send_to(&[0], &p.to)?;
            echo(&mut p, a.payload, total)
        }
        Transport::TcpLoopback => {
            let stream = TcpStream::connect_timeout(&addr()?.parse()?, WAIT)?;
            let mut p = Tcp::new(stream)?;
            echo(&mut p, a.payload, total)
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
    payload: usize,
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
    .args(["--warmup", &warmup.to_string()])
    .args(["--payload", &payload.to_string()]);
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

/// Measure one transport with the 64-byte segment message against a fresh
/// `exe latency-peer` child: every measured round trip (warm-up ones excluded), in
/// microseconds, goes to `samples`.
pub fn measure(
    exe: &Path,
    t: Transport,
    round_trips: usize,
    warmup: usize,
    samples: &mut dyn FnMut(f64),
) -> anyhow::Result<()> {
    measure_payload(exe, t, PAYLOAD_BYTES, round_trips, warmup, samples)
}

/// The largest message of the payload sweep: 64 KiB (a Unix datagram's default limit is
/// a little above).
pub const MAX_PAYLOAD: usize = 64 * 1024;

/// Measure one transport with messages of `payload` bytes (the shared-memory transports
/// of the segment message take exactly [`PAYLOAD_BYTES`]; [`Transport::Iceoryx2Loan`],
/// Unix datagrams and TCP take 1 to [`MAX_PAYLOAD`]).
pub fn measure_payload(
    exe: &Path,
    t: Transport,
    payload: usize,
    round_trips: usize,
    warmup: usize,
    samples: &mut dyn FnMut(f64),
) -> anyhow::Result<()> {
    ensure!(
        (1..=MAX_PAYLOAD).contains(&payload),
        "a message has 1 to {MAX_PAYLOAD} bytes, not {payload}"
    );
    let run = RunId::unique();
    let result = match t {
        Transport::Iceoryx2Spin | Transport::Iceoryx2Blocking | Transport::Iceoryx2Loan => {
            let child = spawn(exe, t, &run, round_trips, warmup, payload, None)?;
            let r = shared_memory(t, &run, ME, PEER, payload)
                .and_then(|mut p| ping_pong(&mut *p, payload, round_trips, warmup, samples));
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
                let child = spawn(exe, t, &run, round_trips, warmup, payload, Some(dir_str))?;
                let r = (|| {
                    let mut hello = [0u8; 8];
                    let n = socket
                        .recv(&mut hello)
                        .context("waiting for the peer's hello")?;
                    ensure!(n == 1 && hello[0] == 0, "unexpected hello of {n} bytes");
                    let mut p = Datagram {
                        socket,
                        to: dir.join("peer.sock"),
                        buf: Vec::new(),
                    };
                    ping_pong(&mut p, payload, round_trips, warmup, samples)
                })();
                finish(child, r)
            })();
            let _ = std::fs::remove_dir_all(&dir);
            r
        }
        Transport::TcpLoopback => {
            let listener = TcpListener::bind("127.0.0.1:0")?;
            let addr = listener.local_addr()?.to_string();
            let child = spawn(exe, t, &run, round_trips, warmup, payload, Some(&addr))?;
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
                ping_pong(&mut p, payload, round_trips, warmup, samples)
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

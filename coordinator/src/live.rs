//! `crawler run --live [ADDR]`: the page of `crawler view`, served while the run goes and
//! fed with the coordinator's telemetry over a WebSocket.
//!
//! HTTP is tiny_http's, the WebSocket tungstenite's (the upgrade handshake is tiny_http's
//! `upgrade` with tungstenite's accept key; frames are tungstenite's). `GET /` is the page,
//! `GET /events` the WebSocket: one JSON text message per frame (at most one per
//! [`FRAME_EVERY`]; the newest [`KEPT`] are kept for pages that fall behind, a page
//! further behind skips the oldest: it never slows the run), then one `end` message when
//! the run ends, then a close.
//!
//! The run never waits for a page: the collect loop offers a frame when one is due
//! ([`Feed::due`], a clock read) and goes on; every connection has its own thread that
//! sends the frames it has not had when there are new ones. A frame is serialised once
//! and shared by every page's thread. A page that disconnects ends its thread only.
//! After the run, [`Live::finish`] sends the end to every connected page and waits up to
//! [`END_GRACE`] for them to have it.

use std::collections::VecDeque;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use tungstenite::protocol::Role;
use tungstenite::{Message, Utf8Bytes, WebSocket};

/// The most frames a second a page gets: one every 40 ms (25 frames/s).
pub const FRAME_EVERY: Duration = Duration::from_millis(40);
/// How long [`Live::finish`] waits for connected pages to receive the end.
pub const END_GRACE: Duration = Duration::from_secs(2);

/// Why the live server could not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The address is not `PORT`, `HOST:PORT` or `[IPV6]:PORT`.
    #[error("--live {0:?}: expected PORT, HOST:PORT or [IPV6]:PORT (an IP address, e.g. 127.0.0.1:8080)")]
    Address(String),
    /// Binding failed (in use, not an address of this machine, no permission).
    #[error("--live {addr}: cannot listen there: {reason}")]
    Bind {
        /// The address asked for.
        addr: SocketAddr,
        /// The system's reason.
        reason: String,
    },
}

/// `--live`'s value: `PORT` (on 127.0.0.1), `HOST:PORT` or `[IPV6]:PORT`; `""` is
/// 127.0.0.1 on a free port.
pub fn parse_addr(text: &str) -> Result<SocketAddr, LiveError> {
    let text = text.trim();
    if text.is_empty() {
        return Ok(SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), 0));
    }
    if let Ok(port) = text.parse::<u16>() {
        return Ok(SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), port));
    }
    text.parse::<SocketAddr>()
        .map_err(|_| LiveError::Address(text.to_string()))
}

/// Frames kept for pages that fall behind (about 10 s at [`FRAME_EVERY`]); a page further
/// behind skips the oldest.
const KEPT: usize = 256;

/// What the pages are sent.
#[derive(Debug, Default)]
struct FeedState {
    /// Frames published so far, and the newest [`KEPT`] of them as JSON with their number.
    seq: u64,
    frames: VecDeque<(u64, Utf8Bytes)>,
    /// The end message, once the run ended.
    end: Option<Utf8Bytes>,
    /// When the newest frame was published.
    last: Option<Instant>,
    /// Pages connected now.
    connected: usize,
}

/// The newest state of the run, shared by the collect loop and the pages' threads.
#[derive(Debug, Default)]
pub struct Feed {
    state: Mutex<FeedState>,
    changed: Condvar,
}

impl Feed {
    fn lock(&self) -> MutexGuard<'_, FeedState> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Whether a frame is due (the last is [`FRAME_EVERY`] old, or none was published).
    pub fn due(&self) -> bool {
        self.lock().last.is_none_or(|t| t.elapsed() >= FRAME_EVERY)
    }

    /// Publish a frame ([`frame`]'s JSON).
    pub fn publish(&self, frame: &Value) {
        let text = Utf8Bytes::from(frame.to_string());
        let mut s = self.lock();
        s.seq += 1;
        let seq = s.seq;
        if s.frames.len() == KEPT {
            s.frames.pop_front();
        }
        s.frames.push_back((seq, text));
        s.last = Some(Instant::now());
        drop(s);
        self.changed.notify_all();
    }

    fn end(&self, end: &Value) {
        self.lock().end = Some(Utf8Bytes::from(end.to_string()));
        self.changed.notify_all();
    }

    /// Serve one page's WebSocket until the run's end was sent or the page went away:
    /// every kept frame it has not had, in order, then the end.
    fn serve(&self, mut ws: WebSocket<Box<dyn tiny_http::ReadWrite + Send>>) {
        self.lock().connected += 1;
        let mut seen = 0;
        let mut pending: Vec<Utf8Bytes> = Vec::new();
        'page: loop {
            let end = {
                let mut s = self.lock();
                while s.seq == seen && s.end.is_none() {
                    s = self
                        .changed
                        .wait_timeout(s, Duration::from_millis(250))
                        .unwrap_or_else(PoisonError::into_inner)
                        .0;
                }
                pending.extend(
                    s.frames
                        .iter()
                        .filter(|(k, _)| *k > seen)
                        .map(|(_, f)| f.clone()),
                );
                seen = s.seq;
                s.end.clone()
            };
            for f in pending.drain(..) {
                if ws.send(Message::Text(f)).is_err() {
                    break 'page;
                }
            }
            if let Some(e) = end {
                let _ = ws.send(Message::Text(e));
                let _ = ws.close(None);
                let _ = ws.flush();
                break;
            }
        }
        self.lock().connected -= 1;
        self.changed.notify_all();
    }
}

/// A frame: the last communication point every segment reported (`t`, mass positions
/// `x` tail to head, voltages `V`), the steps completed of all, the neighbour-update
/// latency so far (p50 / p99 in us) and how many steps each segment is behind the one
/// furthest on.
pub fn frame(
    t: f64,
    x: &[f64],
    voltages: &[f64],
    (done, steps): (u64, u64),
    latency: Option<(f64, f64)>,
    reported: &[u64],
) -> Value {
    let lead = reported.iter().copied().max().unwrap_or(0);
    let behind: Vec<u64> = reported.iter().map(|&r| lead - r).collect();
    json!({
        "t": t,
        "x": x,
        "V": voltages,
        "done": done,
        "steps": steps,
        "latency_us": latency.map(|(p50, p99)| json!({"p50": p50, "p99": p99})),
        "behind": behind,
    })
}

/// The server of one run.
pub struct Live {
    server: Arc<tiny_http::Server>,
    feed: Arc<Feed>,
    accept: Option<JoinHandle<()>>,
    addr: SocketAddr,
}

impl Live {
    /// Listen on `addr` and serve `page` (the live page, complete) and the events.
    pub fn start(addr: SocketAddr, page: String) -> Result<Live, LiveError> {
        let server = tiny_http::Server::http(addr).map_err(|e| LiveError::Bind {
            addr,
            reason: e.to_string(),
        })?;
        let bound = server
            .server_addr()
            .to_ip()
            .ok_or_else(|| LiveError::Bind {
                addr,
                reason: "not an IP address".into(),
            })?;
        let server = Arc::new(server);
        let feed = Arc::new(Feed::default());
        let page: Arc<str> = page.into();
        let (srv, fd) = (server.clone(), feed.clone());
        let accept = std::thread::Builder::new()
            .name("live-accept".into())
            .spawn(move || {
                for request in srv.incoming_requests() {
                    let (fd, page) = (fd.clone(), page.clone());
                    let _ = std::thread::Builder::new()
                        .name("live-page".into())
                        .spawn(move || respond(request, &fd, &page));
                }
            })
            .map_err(|e| LiveError::Bind {
                addr,
                reason: e.to_string(),
            })?;
        Ok(Live {
            server,
            feed,
            accept: Some(accept),
            addr: bound,
        })
    }

    /// The page's address, `http://HOST:PORT/`.
    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    /// Whether it listens on a loopback address only.
    pub fn loopback(&self) -> bool {
        self.addr.ip().is_loopback()
    }

    /// The feed the collect loop publishes to.
    pub fn feed(&self) -> Arc<Feed> {
        self.feed.clone()
    }

    /// Send `end` to every connected page, wait up to [`END_GRACE`] for them to have it
    /// (or go away), and stop serving.
    pub fn finish(mut self, end: &Value) {
        self.feed.end(end);
        let deadline = Instant::now() + END_GRACE;
        let mut s = self.feed.lock();
        while s.connected > 0 && Instant::now() < deadline {
            s = self
                .feed
                .changed
                .wait_timeout(s, Duration::from_millis(20))
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
        drop(s);
        self.stop();
    }

    fn stop(&mut self) {
        self.server.unblock();
        if let Some(t) = self.accept.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        self.stop();
    }
}

/// One request: the page, the events' WebSocket, or 404.
fn respond(request: tiny_http::Request, feed: &Feed, page: &str) {
    let header = |name: &str| {
        request
            .headers()
            .iter()
            .find(|h| h.field.as_str().as_str().eq_ignore_ascii_case(name))
            .map(|h| h.value.as_str().to_string())
    };
    let html = || {
        tiny_http::Header::from_bytes(&b"Content-Type"[..], &b"text/html; charset=utf-8"[..])
            .expect("a valid header")
    };
    match request.url() {
        "/" | "/index.html" => {
            let _ = request.respond(tiny_http::Response::from_string(page).with_header(html()));
        }
        "/events" => {
            let upgrade = header("Upgrade").is_some_and(|u| u.eq_ignore_ascii_case("websocket"));
            let Some(key) = header("Sec-WebSocket-Key").filter(|_| upgrade) else {
                let _ = request.respond(
                    tiny_http::Response::from_string("a WebSocket endpoint").with_status_code(400),
                );
                return;
            };
            let accept = tungstenite::handshake::derive_accept_key(key.as_bytes());
            let response = tiny_http::Response::empty(101).with_header(
                tiny_http::Header::from_bytes(&b"Sec-WebSocket-Accept"[..], accept.as_bytes())
                    .expect("a valid header"),
            );
            let stream = request.upgrade("websocket", response);
            feed.serve(WebSocket::from_raw_socket(stream, Role::Server, None));
        }
        _ => {
            let _ = request
                .respond(tiny_http::Response::from_string("not found").with_status_code(404));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_default_to_loopback() {
        let lo = |p| SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), p);
        assert_eq!(parse_addr("").unwrap(), lo(0));
        assert_eq!(parse_addr("8080").unwrap(), lo(8080));
        assert_eq!(parse_addr("0.0.0.0:9").unwrap().port(), 9);
        assert_eq!(parse_addr("[::1]:7").unwrap().port(), 7);
        for bad in ["localhost:80", "1.2.3:4", "99999", "x"] {
            assert!(
                matches!(parse_addr(bad), Err(LiveError::Address(_))),
                "{bad}"
            );
        }
    }

    #[test]
    fn frames_say_how_far_each_segment_is_behind() {
        let f = frame(
            1.5,
            &[0.0, 1.0],
            &[0.5],
            (150, 400),
            Some((30.0, 900.0)),
            &[152, 149, 152],
        );
        assert_eq!(f["behind"], json!([0, 3, 0]));
        assert_eq!(f["latency_us"]["p99"], json!(900.0));
        assert_eq!(f["done"], json!(150));
    }

    #[test]
    fn an_address_in_use_is_refused() {
        let first = Live::start(parse_addr("").unwrap(), "page".into()).unwrap();
        let taken = first.addr;
        match Live::start(taken, "page".into()) {
            Err(LiveError::Bind { addr, .. }) => assert_eq!(addr, taken),
            Err(e) => panic!("{e}"),
            Ok(_) => panic!("{taken} was bound twice"),
        }
    }
}

//! Placement files (`crawler run TOPOLOGY --hosts HOSTS.toml`): which machine runs which
//! segments of a chain. Only the file model and its validation live here.
//!
//! ```toml
//! zenoh_config = "zenoh.json5"        # optional; relative to the hosts file's directory
//!
//! [[host]]
//! name = "a"                          # 1..=32 bytes of [A-Za-z0-9_-], unique
//! connect = "tcp/127.0.0.1:7447"      # a zenoh endpoint, unique
//! segments = [1, 2]                   # 1-based segment ids, non-empty, each placed once
//! ```
//!
//! Segments placed on no host run on the coordinator's host. Like topology files, a file
//! is read in two stages: a strict serde parse (syntax, types, unknown keys:
//! [`HostsError::Parse`]), then one pass collecting *every* rule violation of the file,
//! each located by line and column ([`HostsError::Invalid`]).

use std::collections::HashMap;
use std::fmt;
use std::net::Ipv6Addr;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use thiserror::Error;
use toml::Spanned;

use crate::topology::{line_col, Problem, Table, Tables};

/// The protocols a host's `connect` endpoint may use: the zenoh transports this build has
/// (the `zenoh` features of the root Cargo.toml). Not udp (zenoh's UDP links are not
/// reliable, and a run's messages must not be lost), nor quic or ws (not built in).
pub const PROTOCOLS: [&str; 3] = ["tcp", "tls", "unixsock-stream"];

/// The longest host name, in bytes.
pub const MAX_NAME_LEN: usize = 32;

/// A checked placement file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HostsFile {
    /// The file path as given (or the `source` passed to [`parse`]).
    pub source: String,
    /// The hosts, in file order.
    pub hosts: Vec<HostSpec>,
    /// The zenoh JSON5 config file of the coordinator's session, resolved against the
    /// hosts file's directory; it existed when the file was checked.
    pub zenoh_config: Option<PathBuf>,
}

/// One `[[host]]`: a machine running an agent, and the segments it runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HostSpec {
    /// Unique name ([`check_host_name`]).
    pub name: String,
    /// The agent's zenoh endpoint ([`check_endpoint`]), unique among hosts.
    pub connect: String,
    /// 1-based segment ids of the topology, non-empty, none placed elsewhere.
    pub segments: Vec<usize>,
    /// Where the `connect` value is in the hosts file: 1-based (line, column); `None` for
    /// a host built in code. Errors about reaching the host point there
    /// ([`HostsFile::connect_location`]).
    pub connect_at: Option<(usize, usize)>,
}

impl HostsFile {
    /// Index into `hosts` of the host that runs `segment` (1-based); `None` = the
    /// coordinator's host.
    pub fn host_of(&self, segment: usize) -> Option<usize> {
        self.hosts
            .iter()
            .position(|h| h.segments.contains(&segment))
    }

    /// Where host `k`'s `connect` value is, as the checker locates its problems:
    /// `file:line:column` (the file alone for a host built in code).
    pub fn connect_location(&self, k: usize) -> String {
        let at = self.hosts[k].connect_at;
        At(&self.source, at.map(|a| a.0), at.map(|a| a.1)).to_string()
    }
}

/// Why a hosts file could not be loaded.
#[derive(Debug, Error)]
pub enum HostsError {
    /// The file could not be read.
    #[error("{}: cannot read the hosts file: {error}", path.display())]
    Read {
        /// The path as given.
        path: PathBuf,
        /// The I/O error.
        #[source]
        error: std::io::Error,
    },
    /// Not valid TOML, a value of the wrong type, an unknown key or a missing key.
    #[error("{}", Located(path, problem))]
    Parse {
        /// The source (file path as given).
        path: String,
        /// toml's message, located.
        problem: Problem,
        /// toml's error (boxed: it is large).
        #[source]
        error: Box<toml::de::Error>,
    },
    /// The file parsed but breaks the rules; every problem, in file order.
    #[error("{}", Problems(path, problems))]
    Invalid {
        /// The source (file path as given).
        path: String,
        /// Every problem of the file, in file order.
        problems: Vec<Problem>,
    },
}

impl HostsError {
    /// One message per problem, each `path:line:column: message` where located.
    pub fn messages(&self) -> Vec<String> {
        match self {
            HostsError::Invalid { path, problems } => problems
                .iter()
                .map(|p| Located(path, p).to_string())
                .collect(),
            other => vec![other.to_string()],
        }
    }
}

/// `path:line:column` (`path:line`, or `path` alone, where less is known).
struct At<'a>(&'a str, Option<usize>, Option<usize>);

impl fmt::Display for At<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let At(path, line, column) = self;
        write!(f, "{path}")?;
        if let Some(line) = line {
            write!(f, ":{line}")?;
            if let Some(column) = column {
                write!(f, ":{column}")?;
            }
        }
        Ok(())
    }
}

/// `path:line:column: message` (compiler style).
struct Located<'a>(&'a str, &'a Problem);

impl fmt::Display for Located<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let Located(path, p) = self;
        write!(f, "{}: {}", At(path, p.line, p.column), p.message)
    }
}

/// Every problem as [`Located`], one per line.
struct Problems<'a>(&'a str, &'a [Problem]);

impl fmt::Display for Problems<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, p) in self.1.iter().enumerate() {
            if i > 0 {
                f.write_str("\n")?;
            }
            write!(f, "{}", Located(self.0, p))?;
        }
        Ok(())
    }
}

/// Read and check the hosts file at `path` for a topology of `segments` segments; a
/// relative `zenoh_config` is resolved against the file's directory.
pub fn load(path: &Path, segments: usize) -> Result<HostsFile, HostsError> {
    let text = std::fs::read_to_string(path).map_err(|error| HostsError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    let base_dir = path.parent().unwrap_or(Path::new(""));
    parse(&text, &path.display().to_string(), base_dir, segments)
}

/// Parse and check a hosts file given as text; `source` names it in errors, `base_dir`
/// resolves a relative `zenoh_config`, `segments` is the topology's segment count.
pub fn parse(
    text: &str,
    source: &str,
    base_dir: &Path,
    segments: usize,
) -> Result<HostsFile, HostsError> {
    let raw: RawHosts = toml::from_str(text).map_err(|error| HostsError::Parse {
        path: source.to_string(),
        problem: locate(text, error.span(), one_line(error.message())),
        error: Box::new(error),
    })?;
    let mut ck = Checker {
        text,
        problems: Vec::new(),
    };
    let file = ck.file(raw, source, base_dir, segments);
    if ck.problems.is_empty() {
        return Ok(file);
    }
    ck.problems
        .sort_by_key(|p| (p.line.unwrap_or(0), p.column.unwrap_or(0)));
    Err(HostsError::Invalid {
        path: source.to_string(),
        problems: ck.problems,
    })
}

/// Check a zenoh endpoint `<protocol>/<address>` (also for `crawler host --listen EP`):
/// protocol one of [`PROTOCOLS`]; the address `host:port` (IPv6 as `[::1]:7447`, port
/// 1..=65535) for all but `unixsock-stream`, whose address is a socket path. zenoh's
/// `?metadata` and `#config` suffixes are not accepted.
pub fn check_endpoint(endpoint: &str) -> Result<(), String> {
    let example = "e.g. \"tcp/127.0.0.1:7447\"";
    if let Some(i) = endpoint.find(['#', '?']) {
        return Err(format!(
            "{endpoint:?}: the zenoh metadata suffix {:?} is not accepted here (no `?...` or \
             `#key=value`); give only <protocol>/<address>, {example}",
            &endpoint[i..]
        ));
    }
    let Some((protocol, address)) = endpoint.split_once('/') else {
        return Err(format!(
            "{endpoint:?} is not a zenoh endpoint: expected <protocol>/<address>, {example}"
        ));
    };
    if !PROTOCOLS.contains(&protocol) {
        return Err(format!(
            "{endpoint:?}: unknown protocol {protocol:?} (expected one of {})",
            PROTOCOLS.join(", ")
        ));
    }
    if address.is_empty() {
        return Err(format!(
            "{endpoint:?}: the address after {protocol}/ is empty"
        ));
    }
    if protocol == "unixsock-stream" {
        return Ok(());
    }
    let bad = |why: String| Err(format!("{endpoint:?}: {why}, {example}"));
    let Some((host, port)) = address.rsplit_once(':') else {
        return bad(format!(
            "the address {address:?} has no port (<host>:<port>)"
        ));
    };
    if let Some(inner) = host.strip_prefix('[') {
        let ok = inner
            .strip_suffix(']')
            .is_some_and(|ip| ip.parse::<Ipv6Addr>().is_ok());
        if !ok {
            return Err(format!(
                "{endpoint:?}: {host:?} is not a bracketed IPv6 address such as [::1]"
            ));
        }
    } else if host.is_empty() {
        return bad(format!(
            "the address {address:?} has no host before the port"
        ));
    } else if host.contains(':') {
        return Err(format!(
            "{endpoint:?}: the IPv6 address {host:?} must be in brackets, as in \"tcp/[::1]:7447\""
        ));
    } else if let Some(c) = host
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_')))
    {
        return bad(format!("the host {host:?} has the character {c:?}"));
    }
    match port.parse::<u16>() {
        Ok(p) if p >= 1 && port.bytes().all(|b| b.is_ascii_digit()) => Ok(()),
        _ => bad(format!("the port {port:?} is not an integer 1..=65535")),
    }
}

/// Check a host name: 1..=[`MAX_NAME_LEN`] bytes of `[A-Za-z0-9_-]`.
pub fn check_host_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("the name is empty (give 1 to 32 characters of A-Z a-z 0-9 _ -)".into());
    }
    if name.len() > MAX_NAME_LEN {
        return Err(format!(
            "the name {name:?} is {} bytes long, at most {MAX_NAME_LEN}",
            name.len()
        ));
    }
    match name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '-')))
    {
        Some(c) => Err(format!(
            "the name {name:?} has the character {c:?} (only A-Z a-z 0-9 _ - are allowed)"
        )),
        None => Ok(()),
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHosts {
    zenoh_config: Option<Spanned<String>>,
    #[serde(default)]
    host: Tables<Table<RawHost>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHost {
    name: Spanned<String>,
    connect: Spanned<String>,
    segments: Spanned<Vec<Spanned<i64>>>,
}

fn locate(text: &str, span: Option<Range<usize>>, message: String) -> Problem {
    // A problem toml cannot locate is reported at the start of the file.
    let (line, column) = line_col(text, span.map_or(0, |s| s.start));
    Problem {
        line: Some(line),
        column: Some(column),
        message,
    }
}

/// The validation pass: collects located problems while building the checked file.
struct Checker<'a> {
    text: &'a str,
    problems: Vec<Problem>,
}

impl Checker<'_> {
    fn report(&mut self, span: Range<usize>, message: String) {
        self.problems.push(locate(self.text, Some(span), message));
    }

    fn line(&self, span: &Range<usize>) -> usize {
        line_col(self.text, span.start).0
    }

    fn file(&mut self, raw: RawHosts, source: &str, base_dir: &Path, n: usize) -> HostsFile {
        let zenoh_config = raw.zenoh_config.map(|v| {
            let path = base_dir.join(v.get_ref());
            if v.get_ref().is_empty() {
                self.report(v.span(), "zenoh_config: the path is empty".into());
            } else if !path.is_file() {
                self.report(
                    v.span(),
                    format!(
                        "zenoh_config: no such file: {} (a relative path is relative to the \
                         hosts file's directory)",
                        path.display()
                    ),
                );
            }
            path
        });
        if raw.host.is_empty() {
            self.report(
                0..0,
                "no [[host]]: place segments on at least one host, e.g. [[host]] name = \"a\" \
                 connect = \"tcp/127.0.0.1:7447\" segments = [1, 2]"
                    .into(),
            );
        }
        // First occurrences: name -> line, endpoint -> (host, line),
        // segment -> (host index, span).
        let mut names: HashMap<&str, usize> = HashMap::new();
        let mut endpoints: HashMap<&str, (String, usize)> = HashMap::new();
        let mut placed: HashMap<i64, (usize, Range<usize>)> = HashMap::new();
        let mut hosts = Vec::new();
        for (i, host) in raw.host.iter().enumerate() {
            let (name, connect) = (host.name.get_ref(), host.connect.get_ref());
            let name_check = check_host_name(name);
            // The host by name, or by position when the name is invalid.
            let who = match name_check {
                Ok(()) => format!("{name:?}"),
                Err(_) => format!("{}", i + 1),
            };
            let label = format!("[[host]] {who}");
            if let Err(m) = name_check {
                self.report(host.name.span(), format!("{label}: name: {m}"));
            } else if let Some(&first) = names.get(name.as_str()) {
                self.report(
                    host.name.span(),
                    format!("{label}: name: another host is named {name:?} (line {first})"),
                );
            } else {
                names.insert(name, self.line(&host.name.span()));
            }
            if let Err(m) = check_endpoint(connect) {
                self.report(host.connect.span(), format!("{label}: connect: {m}"));
            } else if let Some((first, line)) = endpoints.get(connect.as_str()) {
                self.report(
                    host.connect.span(),
                    format!(
                        "{label}: connect: host {first} (line {line}) already has the endpoint \
                         {connect:?} (one agent cannot be two hosts)"
                    ),
                );
            } else {
                endpoints.insert(connect, (who, self.line(&host.connect.span())));
            }
            let list = &host.segments;
            if list.get_ref().is_empty() {
                self.report(
                    list.span(),
                    format!(
                        "{label}: segments: the list is empty (give the 1-based ids of the \
                         segments this host runs, e.g. segments = [1, 2])"
                    ),
                );
            }
            let mut segments = Vec::new();
            for s in list.get_ref() {
                let id = *s.get_ref();
                let Some(ok) = usize::try_from(id).ok().filter(|&k| (1..=n).contains(&k)) else {
                    self.report(
                        s.span(),
                        format!("{label}: segment {id} is not in the topology: {}", ids(n)),
                    );
                    continue;
                };
                match placed.get(&id) {
                    Some((j, first)) if *j == i => {
                        let (l, c) = line_col(self.text, first.start);
                        self.report(
                            s.span(),
                            format!(
                                "{label}: segment {id} is listed twice (first at line {l}, \
                                 column {c})"
                            ),
                        );
                    }
                    Some((j, first)) => {
                        let other = &raw.host[*j].name;
                        let line = self.line(first);
                        self.report(
                            s.span(),
                            format!(
                                "{label}: segment {id} is already placed on host {:?} (line \
                                 {line})",
                                other.get_ref()
                            ),
                        );
                    }
                    None => {
                        placed.insert(id, (i, s.span()));
                        segments.push(ok);
                    }
                }
            }
            hosts.push(HostSpec {
                name: name.clone(),
                connect: connect.clone(),
                segments,
                connect_at: Some(line_col(self.text, host.connect.span().start)),
            });
        }
        HostsFile {
            source: source.to_string(),
            hosts,
            zenoh_config,
        }
    }
}

/// toml's message on one line ("invalid table header: expected `.`, `]]`").
fn one_line(message: &str) -> String {
    let lines: Vec<&str> = message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    lines.join(": ")
}

/// "it has 4 segments (ids 1-4)".
fn ids(n: usize) -> String {
    match n {
        0 => "it has no segments".into(),
        1 => "it has 1 segment (id 1)".into(),
        n => format!("it has {n} segments (ids 1-{n})"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: &str = "[[host]]\nname = \"a\"\nconnect = \"tcp/127.0.0.1:7447\"\nsegments = [1, 2]\n";

    fn ok(text: &str) -> HostsFile {
        parse(text, "hosts.toml", Path::new("."), 4).unwrap_or_else(|e| panic!("{e}"))
    }

    /// The messages of a file that must fail.
    fn bad(text: &str) -> Vec<String> {
        match parse(text, "hosts.toml", Path::new("."), 4) {
            Ok(f) => panic!("accepted: {f:?}"),
            Err(e) => e.messages(),
        }
    }

    fn host(name: &str, connect: &str, segments: &str) -> String {
        format!("[[host]]\nname = \"{name}\"\nconnect = \"{connect}\"\nsegments = {segments}\n")
    }

    #[test]
    fn accepts_a_file_and_places_segments() {
        let f = ok(&(A.to_string() + &host("b", "tls/[::1]:7448", "[4]")));
        assert_eq!(f.hosts.len(), 2);
        assert_eq!(f.hosts[1].connect, "tls/[::1]:7448");
        assert_eq!(f.hosts[0].segments, vec![1, 2]);
        assert_eq!(
            (1..=4).map(|s| f.host_of(s)).collect::<Vec<_>>(),
            [Some(0), Some(0), None, Some(1)]
        );
        assert_eq!(f.host_of(0), None);
        assert_eq!(f.zenoh_config, None);
        // Errors about reaching a host point at its `connect` value.
        assert_eq!(f.hosts[1].connect_at, Some((7, 11)));
        assert_eq!(f.connect_location(1), "hosts.toml:7:11");
        let mut built = f.clone();
        built.hosts[1].connect_at = None;
        assert_eq!(built.connect_location(1), "hosts.toml");
    }

    #[test]
    fn endpoints() {
        for ep in [
            "tcp/127.0.0.1:7447",
            "tcp/localhost:1",
            "tls/my-host.example.org:65535",
            "tcp/[::1]:7447",
            "tls/[fe80::1]:7447",
            "unixsock-stream//tmp/crawler.sock",
        ] {
            assert_eq!(check_endpoint(ep), Ok(()), "{ep}");
        }
        for (ep, want) in [
            ("127.0.0.1:7447", "expected <protocol>/<address>"),
            ("http/127.0.0.1:80", "unknown protocol \"http\""),
            ("udp/[::1]:7447", "unknown protocol \"udp\""),
            (
                "quic/10.0.0.2:7447",
                "expected one of tcp, tls, unixsock-stream",
            ),
            ("tcp/", "address after tcp/ is empty"),
            ("tcp/127.0.0.1", "has no port"),
            ("tcp/:7447", "no host"),
            ("tcp/127.0.0.1:0", "port \"0\""),
            ("tcp/127.0.0.1:65536", "port \"65536\""),
            ("tcp/127.0.0.1:+80", "port \"+80\""),
            ("tcp/127.0.0.1:x", "port \"x\""),
            ("tcp/::1:7447", "must be in brackets"),
            ("tcp/[::1:7447", "bracketed IPv6"),
            ("tcp/[nope]:7447", "bracketed IPv6"),
            ("tcp/a b:7447", "character ' '"),
            (
                "tcp/127.0.0.1:7447#iface=eth0",
                "metadata suffix \"#iface=eth0\"",
            ),
            ("tcp/127.0.0.1:7447?prio=1", "metadata suffix"),
            ("unixsock-stream/", "is empty"),
        ] {
            let m = check_endpoint(ep).expect_err(ep);
            assert!(m.contains(want), "{ep}: {m}");
        }
    }

    #[test]
    fn host_names() {
        for n in ["a", "node-1_B", &"x".repeat(32)] {
            assert_eq!(check_host_name(n), Ok(()));
        }
        assert!(check_host_name("").unwrap_err().contains("empty"));
        assert!(check_host_name(&"x".repeat(33))
            .unwrap_err()
            .contains("33 bytes"));
        assert!(check_host_name("a.b").unwrap_err().contains("'.'"));
        assert!(check_host_name("é").unwrap_err().contains("'é'"));
    }

    #[test]
    fn bad_name_and_duplicate_name() {
        let m = bad(&host("a b", "tcp/h:1", "[1]"));
        assert_eq!(m.len(), 1);
        assert!(
            m[0].starts_with("hosts.toml:2:8: [[host]] 1: name:"),
            "{m:?}"
        );
        let m = bad(&(A.to_string() + &host("a", "tcp/h:2", "[3]")));
        assert_eq!(
            m,
            ["hosts.toml:6:8: [[host]] \"a\": name: another host is named \"a\" (line 2)"]
        );
    }

    #[test]
    fn same_endpoint() {
        let m = bad(&(A.to_string() + &host("b", "tcp/127.0.0.1:7447", "[3]")));
        assert_eq!(m.len(), 1);
        assert!(m[0].starts_with("hosts.toml:7:11: [[host]] \"b\": connect: host \"a\" (line 3)"));
        assert!(m[0].contains("one agent cannot be two hosts"));
    }

    #[test]
    fn segments_rules() {
        let m = bad(&host("a", "tcp/h:1", "[]"));
        assert!(
            m[0].contains("4:12: [[host]] \"a\": segments: the list is empty"),
            "{m:?}"
        );
        let m = bad(&host("a", "tcp/h:1", "[9, 0, -1]"));
        assert_eq!(m.len(), 3);
        assert!(m[0].ends_with(
            "4:13: [[host]] \"a\": segment 9 is not in the topology: it has 4 segments (ids 1-4)"
        ));
        assert!(m[1].contains("segment 0 is not"));
        assert!(m[2].contains("segment -1 is not"));
        let m = bad(&host("a", "tcp/h:1", "[1, 2, 1]"));
        assert_eq!(
            m,
            ["hosts.toml:4:19: [[host]] \"a\": segment 1 is listed twice (first at line 4, column 13)"]
        );
        let m = bad(&(A.to_string() + &host("b", "tcp/h:2", "[3, 2]")));
        assert_eq!(
            m,
            ["hosts.toml:8:16: [[host]] \"b\": segment 2 is already placed on host \"a\" (line 4)"]
        );
    }

    #[test]
    fn one_segment_topology_message() {
        let e = parse(&host("a", "tcp/h:1", "[2]"), "h", Path::new("."), 1).unwrap_err();
        assert!(e.to_string().contains("it has 1 segment (id 1)"), "{e}");
    }

    #[test]
    fn no_host_and_unknown_keys_are_located() {
        assert_eq!(
            bad("# nothing\n")[0].split(": ").next(),
            Some("hosts.toml:1:1")
        );
        for (text, want) in [
            (
                format!("{A}port = 1\n"),
                "hosts.toml:5:1: unknown field `port`",
            ),
            (
                format!("hosts = 1\n{A}"),
                "hosts.toml:1:1: unknown field `hosts`",
            ),
            (A[..A.len() - 18].to_string(), "missing field `segments`"),
            (host("a", "tcp/h:1", "[\"1\"]"), "hosts.toml:4:13:"),
            ("[host]\nname = \"a\"\n".into(), "hosts.toml:1:1:"),
        ] {
            let e = parse(&text, "hosts.toml", Path::new("."), 4).unwrap_err();
            assert!(matches!(e, HostsError::Parse { .. }), "{e}");
            assert!(e.to_string().contains(want), "{text}: {e}");
        }
    }

    #[test]
    fn every_problem_in_file_order() {
        let text = A.to_string() + &host("a", "tcp/127.0.0.1:7447", "[2, 7]");
        let m = bad(&text);
        let at: Vec<&str> = m.iter().map(|m| m.split(": ").next().unwrap()).collect();
        assert_eq!(
            at,
            [
                "hosts.toml:6:8",
                "hosts.toml:7:11",
                "hosts.toml:8:13",
                "hosts.toml:8:16"
            ]
        );
        let e = parse(&text, "hosts.toml", Path::new("."), 4).unwrap_err();
        assert_eq!(e.to_string(), m.join("\n"));
    }

    #[test]
    fn zenoh_config_is_resolved_and_must_exist() {
        let dir = tempfile::tempdir().unwrap();
        let text = format!("zenoh_config = \"zenoh.json5\"\n{A}");
        let m = match parse(&text, "hosts.toml", dir.path(), 4) {
            Err(e) => e.messages(),
            Ok(f) => panic!("{f:?}"),
        };
        assert!(
            m[0].starts_with("hosts.toml:1:16: zenoh_config: no such file"),
            "{m:?}"
        );
        std::fs::write(dir.path().join("zenoh.json5"), "{}").unwrap();
        let f = parse(&text, "hosts.toml", dir.path(), 4).unwrap();
        assert_eq!(f.zenoh_config, Some(dir.path().join("zenoh.json5")));
        // load: relative to the hosts file's directory, not the working directory.
        let path = dir.path().join("hosts.toml");
        std::fs::write(&path, &text).unwrap();
        assert_eq!(load(&path, 4).unwrap().zenoh_config, f.zenoh_config);
        assert!(bad(&format!("zenoh_config = \"\"\n{A}"))[0].contains("path is empty"));
    }

    #[test]
    fn unreadable_file() {
        let e = load(Path::new("/nonexistent/hosts.toml"), 4).unwrap_err();
        assert!(matches!(e, HostsError::Read { .. }));
        assert!(e.to_string().contains("cannot read the hosts file"));
    }

    proptest::proptest! {
        /// No input panics: any endpoint, name or file text gives `Ok` or a message.
        #[test]
        fn no_panics(text in "(\\PC|\n|\\[|\\]|=|\"|#|:|/){0,80}", n in 0usize..6) {
            let _ = check_endpoint(&text);
            let _ = check_host_name(&text);
            let _ = parse(&text, "h", Path::new("."), n);
            let _ = parse(&format!("{A}{text}"), "h", Path::new("."), n);
            let line = format!("[[host]]\nname = \"{text}\"\nconnect = \"{text}\"\nsegments = [1]\n");
            let _ = parse(&line, "h", Path::new("."), n).map_err(|e| e.to_string());
        }
    }
}

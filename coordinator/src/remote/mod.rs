//! Runs on several hosts (cargo feature `hosts`): the agent a user starts on every machine
//! (`crawler host`, [`agent`]), the coordinator's end ([`Remote`]), and what they say to
//! each other over zenoh ([`protocol`]).
//!
//! Two planes, both on one zenoh session per process:
//! - **Data**: every host's [`Relay`] (the transport's, `segment::ipc::relay`) carries
//!   the run's shared-memory services between the hosts' domains over zenoh. The segments run
//!   unchanged; only where the bytes travel changes, so the outputs are byte-identical to
//!   the one-host run.
//! - **Control**: the coordinator asks each agent to start its segments (a zenoh query
//!   carrying their configs), the agents publish their status every [`STATUS_PERIOD`]
//!   (which doubles as their heartbeat), the coordinator publishes its own heartbeat, and
//!   a stop query ends a host's part of the run.
//!
//! Zenoh is configured with explicit endpoints only: multicast scouting is off and the
//! coordinator listens nowhere ([`zenoh_config`]), so a process joins only the peers it
//! is told about (and, through zenoh's gossip over those connections, the other agents of
//! the same run).

pub mod agent;
pub mod placement;
pub mod protocol;

use std::path::Path;
use std::time::Duration;

pub use placement::{plan, sessions_closed, HostPlan, Hosted, Remote, RemoteError};
pub use segment::ipc::relay::{Relay, RelayPlan};

/// How often an agent publishes its status and the coordinator its heartbeat.
pub const STATUS_PERIOD: Duration = Duration::from_millis(100);

/// A host or coordinator not heard of for this long is lost.
pub const LEASE: Duration = Duration::from_secs(3);

/// How long the coordinator waits for an agent's answer to a query.
pub const QUERY_TIMEOUT: Duration = Duration::from_secs(5);

/// The zenoh key of `what` of the agent `host` (its queryables: `hello`, `start`, `stop`).
pub fn agent_key(host: &str, what: &str) -> String {
    format!("crawler/host/{host}/{what}")
}

/// The key an agent publishes its status of `run` on.
pub fn status_key(run: &str, host: &str) -> String {
    format!("crawler/run/{run}/status/{host}")
}

/// The key the coordinator of `run` publishes its heartbeat on.
pub fn heartbeat_key(run: &str) -> String {
    format!("crawler/run/{run}/coordinator")
}

/// The key of the start barrier's probe of `host` (`None`: the coordinator) in `run`.
pub fn sync_key(run: &str, host: Option<&str>) -> String {
    match host {
        Some(h) => format!("crawler/run/{run}/sync/host/{h}"),
        None => format!("crawler/run/{run}/sync/coordinator"),
    }
}

/// What a zenoh session of this project is: the coordinator (a router between the agents)
/// or an agent (a peer listening on its endpoint).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// `crawler run --hosts`: connects to every agent.
    Coordinator,
    /// `crawler host`: listens.
    Agent,
}

/// The zenoh config of a session: `base` (a JSON5 zenoh config file, e.g. with TLS
/// settings) or zenoh's defaults, then the role's mode, the endpoints, and multicast
/// scouting off.
pub fn zenoh_config(
    role: Role,
    endpoints: &[String],
    base: Option<&Path>,
) -> Result<zenoh::Config, String> {
    let mut config = match base {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| format!("{}: not a zenoh config: {e}", path.display()))?,
        None => zenoh::Config::default(),
    };
    let list = serde_json::to_string(endpoints).map_err(|e| e.to_string())?;
    let (mode, key) = match role {
        Role::Coordinator => ("\"router\"", "connect/endpoints"),
        Role::Agent => ("\"peer\"", "listen/endpoints"),
    };
    let set = |config: &mut zenoh::Config, key: &str, value: &str| {
        config
            .insert_json5(key, value)
            .map_err(|e| format!("zenoh config {key} = {value}: {e}"))
    };
    set(&mut config, "mode", mode)?;
    set(&mut config, key, &list)?;
    set(&mut config, "scouting/multicast/enabled", "false")?;
    // Zenoh drops a put whose transmission queue is full (congestion control `drop`, the
    // default); the run's messages must not be lost, so its puts wait for room instead.
    // (With `express` puts, which fill the queue faster, chain4_direct over a local agent
    // lost a round message.) A base config's own overwrites are kept.
    let own = config
        .get_json("qos/publication")
        .is_ok_and(|v| v.trim() != "[]");
    if !own {
        set(
            &mut config,
            "qos/publication",
            r#"[{key_exprs: ["**"], config: {congestion_control: "block"}}]"#,
        )?;
    }
    if role == Role::Coordinator {
        // A router listens on 7447 by default; the coordinator needs no listener (and
        // two coordinators on one machine must not meet there).
        set(&mut config, "listen/endpoints", "[]")?;
        // Keep trying an endpoint that is not up yet; `Remote::connect` says which one
        // does not answer.
        set(&mut config, "connect/exit_on_failure", "false")?;
        // A router's session sleeps `scouting/delay` (500 ms by default) before it returns
        // from `open`, scouting or not. The coordinator scouts nothing (explicit endpoints)
        // and asks each agent who it is until it answers (`hello`), so it need not wait:
        // half a second of every multi-host run (BENCHMARKS.md, "Several hosts"). A base
        // config's own delay is kept.
        let delay_given = config
            .get_json("scouting/delay")
            .is_ok_and(|v| v.trim() != "null");
        if !delay_given {
            set(&mut config, "scouting/delay", "0")?;
        }
    }
    Ok(config)
}

/// The largest payload (bytes) of one zenoh message on a session that uses zenoh's
/// `lowlatency` transport: that transport neither batches nor fragments, and its receiver
/// drops the link on a message beyond its batch of 65,535 bytes (headers included).
pub const LOWLATENCY_PAYLOAD: usize = 60_000;

/// The largest payload a session of `config` carries in one message: `None` (zenoh
/// fragments what is large), or [`LOWLATENCY_PAYLOAD`] with the `lowlatency` transport
/// (`transport/unicast/lowlatency: true`, which every host of a run must set alike).
pub fn payload_limit(config: &zenoh::Config) -> Option<usize> {
    let on = config
        .get_json("transport/unicast/lowlatency")
        .is_ok_and(|v| v.trim() == "true");
    on.then_some(LOWLATENCY_PAYLOAD)
}

/// The start barrier's probe of one participant: a subscriber on its own key, declared
/// once its relay bridged everything, and a publisher to every other participant's key.
/// Zenoh delivers a session's declarations in order, so once this participant's
/// publishers match every other participant's probe subscriber, it knows every channel
/// subscriber that the others' relays declared before them: nothing published from now
/// on is dropped for want of a known subscriber.
pub struct Barrier {
    _probe: zenoh::pubsub::Subscriber<()>,
    others: Vec<zenoh::pubsub::Publisher<'static>>,
}

impl Barrier {
    /// Declare `me`'s probe in `run` and publishers to the `others`' probes.
    pub fn declare(
        session: &zenoh::Session,
        run: &str,
        me: Option<&str>,
        others: &[Option<String>],
    ) -> zenoh::Result<Barrier> {
        use zenoh::Wait as _;
        let probe = session
            .declare_subscriber(sync_key(run, me))
            .callback(|_| {})
            .wait()?;
        let mut publishers = Vec::new();
        for other in others {
            publishers.push(
                session
                    .declare_publisher(sync_key(run, other.as_deref()))
                    .wait()?,
            );
        }
        Ok(Barrier {
            _probe: probe,
            others: publishers,
        })
    }

    /// Whether every other participant's probe is known here.
    pub fn passed(&self) -> bool {
        use zenoh::Wait as _;
        self.others
            .iter()
            .all(|p| p.matching_status().wait().is_ok_and(|m| m.matching()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_lowlatency_transport_limits_a_message() {
        let dir = tempfile::tempdir().unwrap();
        let plain = zenoh_config(Role::Coordinator, &[], None).unwrap();
        assert_eq!(payload_limit(&plain), None);
        let base = dir.path().join("z.json5");
        std::fs::write(
            &base,
            "{ transport: { unicast: { lowlatency: true, qos: { enabled: false } } } }",
        )
        .unwrap();
        let low = zenoh_config(Role::Agent, &["tcp/127.0.0.1:7000".into()], Some(&base)).unwrap();
        assert_eq!(payload_limit(&low), Some(LOWLATENCY_PAYLOAD));
    }

    #[test]
    fn the_run_s_puts_wait_for_room_unless_the_base_config_says_otherwise() {
        let ours = zenoh_config(Role::Agent, &["tcp/127.0.0.1:7000".into()], None).unwrap();
        let q = ours.get_json("qos/publication").unwrap();
        assert!(q.contains("\"block\""), "{q}");
        let dir = tempfile::tempdir().unwrap();
        let base = dir.path().join("z.json5");
        std::fs::write(
            &base,
            r#"{ qos: { publication: [ { key_exprs: ["a/**"], config: { priority: "data_high" } } ] } }"#,
        )
        .unwrap();
        let theirs = zenoh_config(Role::Coordinator, &[], Some(&base)).unwrap();
        let q = theirs.get_json("qos/publication").unwrap();
        assert!(q.contains("data_high") && !q.contains("block"), "{q}");
        assert_eq!(
            theirs.get_json("scouting/multicast/enabled").unwrap(),
            "false"
        );
    }

    #[test]
    fn the_coordinator_does_not_sleep_in_open_unless_the_base_config_says_so() {
        let ours = zenoh_config(Role::Coordinator, &["tcp/127.0.0.1:7000".into()], None).unwrap();
        assert_eq!(ours.get_json("scouting/delay").unwrap(), "0");
        // The agent's peer session returns as soon as it has connected: left alone.
        let agent = zenoh_config(Role::Agent, &["tcp/127.0.0.1:7000".into()], None).unwrap();
        assert_eq!(
            agent.get_json("scouting/delay").unwrap(),
            zenoh::Config::default().get_json("scouting/delay").unwrap()
        );
        let dir = tempfile::tempdir().unwrap();
        let base = dir.path().join("z.json5");
        std::fs::write(&base, "{ scouting: { delay: 250 } }").unwrap();
        let theirs = zenoh_config(Role::Coordinator, &[], Some(&base)).unwrap();
        assert_eq!(theirs.get_json("scouting/delay").unwrap(), "250");
    }
}

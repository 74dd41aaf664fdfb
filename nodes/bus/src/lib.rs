//! The one package that depends on Zenoh: session set-up (peer mode,
//! explicit endpoints, no multicast or gossip scouting, no shared memory, a
//! short lease), the protocol's [`Transport`] over a Zenoh session, and the
//! master's scenario queryable. Everything the nodes say to each other is
//! in `railcosim-protocol`; this crate only carries it.
//!
//! Everything here uses Zenoh's blocking API (`Wait`): the coupling is strict
//! lock-step, so the nodes need no async runtime of their own.

mod endpoints;
mod router;
mod scenario_query;
pub mod security;

pub use endpoints::resolve_listening;
pub use railcosim_protocol::{Transport, TransportError};
pub use router::{open_router, Router};
pub use scenario_query::{fetch_scenario, serve_scenario, ScenarioQueryable};
pub use security::{make_certs, Role};

use railcosim_msgs::keys;
use railcosim_protocol::transport::{ChannelInlet, Inlet, Outlet, Sample, SampleKind, Token};
use std::path::PathBuf;
use std::sync::mpsc::channel;
use std::time::Duration;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("bad run id `{0}`: use letters, digits, '-' and '_' (at most 64)")]
    RunId(String),
    #[error("--zenoh-config {file}: {reason}")]
    ConfigFile { file: String, reason: String },
    #[error("bad endpoint `{0}`: expected tcp/HOST:PORT (or tls/HOST:PORT with --tls)")]
    Endpoint(String),
    #[error("--tls: {0}")]
    Tls(String),
    #[error("--mode {0}: a client connects to a router and does not listen (drop --listen)")]
    ClientListens(String),
    #[error("{0}")]
    Protocol(#[from] railcosim_protocol::ProtocolError),
    #[error("{0}")]
    Transport(#[from] TransportError),
}

fn z(e: zenoh::Error) -> BusError {
    BusError::Zenoh(e.to_string())
}

fn zt(e: zenoh::Error) -> TransportError {
    TransportError::Failed(e.to_string())
}

/// Zenoh's session modes that railcosim uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Nodes connect to each other (the master listens, the others connect).
    Peer,
    /// Through a router (`railcosim router`): one known endpoint.
    Client,
    /// The router itself.
    Router,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// How a node joins the bus.
#[derive(Debug, Clone, PartialEq)]
pub struct BusOptions {
    pub run_id: String,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447` (port 0: any free port).
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// A Zenoh JSON5 configuration file; the options above are applied over it.
    pub config_file: Option<String>,
    /// Link lease (ms): a peer that hangs is declared gone after this.
    pub lease_ms: u64,
    /// Session mode; `None`: the configuration file's, else peer.
    pub mode: Option<Mode>,
    /// TLS with mutual authentication and access control by role: the
    /// directory `railcosim certs` made.
    pub tls: Option<PathBuf>,
    /// This node's role (its certificate under `tls`).
    pub role: Role,
}

impl BusOptions {
    /// Plain TCP, peer mode, the default lease: tests and tools on loopback.
    pub fn plain(run_id: &str, listen: Vec<String>, connect: Vec<String>, role: Role) -> Self {
        BusOptions {
            run_id: run_id.to_string(),
            listen,
            connect,
            config_file: None,
            lease_ms: 1000,
            mode: None,
            tls: None,
            role,
        }
    }
}

/// The Zenoh configuration of a node: the file's, with ours over it.
pub fn config(o: &BusOptions) -> Result<zenoh::Config, BusError> {
    let mut c = match &o.config_file {
        Some(f) => {
            // Zenoh's own error names a path inside its crate; name the file.
            std::fs::metadata(f).map_err(|e| BusError::ConfigFile {
                file: f.clone(),
                reason: e.to_string(),
            })?;
            zenoh::Config::from_file(f).map_err(|e| BusError::ConfigFile {
                file: f.clone(),
                reason: e.to_string(),
            })?
        }
        None => zenoh::Config::default(),
    };
    fn set<T: serde::Serialize>(c: &mut zenoh::Config, key: &str, v: T) -> Result<(), BusError> {
        // JSON is JSON5: serde_json writes the value, quoting and escaping it.
        let text = serde_json::to_string(&v).map_err(|e| BusError::Zenoh(e.to_string()))?;
        c.insert_json5(key, &text).map_err(z)
    }
    // A file's mode and gossip stand unless a flag says otherwise (a routed
    // set-up may need them); without a file: peer, no gossip.
    let mode = o.mode.or(o.config_file.is_none().then_some(Mode::Peer));
    if let Some(m) = mode {
        set(&mut c, "mode", m.name())?;
    }
    if o.config_file.is_none() {
        set(&mut c, "scouting/gossip/enabled", false)?;
        // Zenoh's peers listen on every interface by default: a node listens
        // only where it is told to.
        if o.listen.is_empty() {
            set(&mut c, "listen/endpoints", Vec::<String>::new())?;
        }
    }
    set(&mut c, "scouting/multicast/enabled", false)?;
    set(&mut c, "transport/shared_memory/enabled", false)?;
    set(&mut c, "transport/link/tx/lease", o.lease_ms)?;
    set(&mut c, "transport/link/tx/keep_alive", 4)?;
    if mode == Some(Mode::Client) && !o.listen.is_empty() {
        return Err(BusError::ClientListens(o.listen.join(" ")));
    }
    let listen = endpoints(&o.listen, o.tls.is_some())?;
    let connect = endpoints(&o.connect, o.tls.is_some())?;
    if !listen.is_empty() {
        set(&mut c, "listen/endpoints", &listen)?;
    }
    if !connect.is_empty() {
        set(&mut c, "connect/endpoints", &connect)?;
    }
    if let Some(dir) = &o.tls {
        let files = security::TlsFiles::of(dir, o.role)?;
        c.insert_json5("transport/link/tls", &files.zenoh_section().to_string())
            .map_err(z)?;
        c.insert_json5(
            "access_control",
            &security::access_control(security::IdentifiedBy::CertCommonName).to_string(),
        )
        .map_err(z)?;
    }
    Ok(c)
}

/// Endpoints checked (`tcp/HOST:PORT`, or `tls/…` under TLS, where a `tcp/`
/// endpoint is taken as TLS: a secured node speaks nothing else).
pub fn endpoints(given: &[String], tls: bool) -> Result<Vec<String>, BusError> {
    given
        .iter()
        .map(|e| {
            let (proto, addr) = e
                .split_once('/')
                .ok_or_else(|| BusError::Endpoint(e.clone()))?;
            let ok_proto = proto == "tcp" || (tls && proto == "tls");
            if !ok_proto || !addr.contains(':') {
                return Err(BusError::Endpoint(e.clone()));
            }
            Ok(if tls {
                format!("tls/{addr}")
            } else {
                e.clone()
            })
        })
        .collect()
}

/// The endpoints a session opened with `o` listens on, as bound (a port 0
/// resolved to the port it got; `tcp/` as `tls/` under TLS).
pub fn listening(o: &BusOptions) -> Result<Vec<String>, BusError> {
    resolve_listening(&endpoints(&o.listen, o.tls.is_some())?)
}

/// A node's Zenoh session as the protocol's transport.
pub struct ZenohTransport {
    session: Session,
}

/// Open a session for a run.
pub fn open(o: &BusOptions) -> Result<ZenohTransport, BusError> {
    if !keys::valid_run_id(&o.run_id) {
        return Err(BusError::RunId(o.run_id.clone()));
    }
    let session = zenoh::open(config(o)?).wait().map_err(z)?;
    Ok(ZenohTransport { session })
}

impl ZenohTransport {
    pub fn session(&self) -> &Session {
        &self.session
    }
}

/// How long closing a session may take. Zenoh's default (10 s) is spent in
/// full when a peer hangs (SIGSTOP), which made a node report its lost
/// master 11 s late; a graceful close on a live link takes milliseconds.
const CLOSE_TIMEOUT: Duration = Duration::from_millis(250);

impl Drop for ZenohTransport {
    fn drop(&mut self) {
        // Zenoh's own close timeout is not in its stable API: close on a
        // thread and wait for it at most CLOSE_TIMEOUT.
        let session = self.session.clone();
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let _ = tx.send(session.close().wait());
        });
        match rx.recv_timeout(CLOSE_TIMEOUT) {
            Ok(Err(e)) => tracing::debug!("closing the Zenoh session: {e}"),
            Err(_) => tracing::debug!(
                "closing the Zenoh session took over {} ms (a peer hangs)",
                CLOSE_TIMEOUT.as_millis()
            ),
            Ok(Ok(())) => {}
        }
    }
}

struct ZOutlet {
    key: String,
    p: Publisher<'static>,
}

impl Outlet for ZOutlet {
    fn put(&self, payload: Vec<u8>) -> Result<(), TransportError> {
        self.p.put(payload).wait().map_err(zt)
    }
    fn key(&self) -> &str {
        &self.key
    }
}

struct ZToken(#[allow(dead_code)] zenoh::liveliness::LivelinessToken);
impl Token for ZToken {}

fn to_sample(s: &zenoh::sample::Sample) -> Sample {
    Sample {
        key: s.key_expr().as_str().to_string(),
        payload: s.payload().to_bytes().into_owned(),
        kind: match s.kind() {
            zenoh::sample::SampleKind::Put => SampleKind::Put,
            zenoh::sample::SampleKind::Delete => SampleKind::Delete,
        },
    }
}

impl Transport for ZenohTransport {
    /// A publisher that never drops (congestion control: block) and sends
    /// at once (express: not held back to batch with later messages; every
    /// message of the lock-step path is waited for by someone).
    fn publisher(&self, key: &str) -> Result<Box<dyn Outlet>, TransportError> {
        let p = self
            .session
            .declare_publisher(key.to_string())
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(zt)?;
        Ok(Box::new(ZOutlet {
            key: key.to_string(),
            p,
        }))
    }
    fn subscribe(&self, key_expr: &str) -> Result<Box<dyn Inlet>, TransportError> {
        let (tx, rx) = channel();
        let sub = self
            .session
            .declare_subscriber(key_expr.to_string())
            .callback(move |s| {
                let _ = tx.send(to_sample(&s));
            })
            .wait()
            .map_err(zt)?;
        // Samples arrive on Zenoh's thread and queue unbounded: a receiver
        // that falls behind never blocks the publishers.
        Ok(Box::new(ChannelInlet::new(
            key_expr,
            rx,
            Some(Box::new(sub)),
        )))
    }
    fn token(&self, key: &str) -> Result<Box<dyn Token>, TransportError> {
        let t = self
            .session
            .liveliness()
            .declare_token(key.to_string())
            .wait()
            .map_err(zt)?;
        Ok(Box::new(ZToken(t)))
    }
    fn watch_tokens(&self, key_expr: &str) -> Result<Box<dyn Inlet>, TransportError> {
        let (tx, rx) = channel();
        let sub = self
            .session
            .liveliness()
            .declare_subscriber(key_expr.to_string())
            .history(true)
            .callback(move |s| {
                let _ = tx.send(to_sample(&s));
            })
            .wait()
            .map_err(zt)?;
        Ok(Box::new(ChannelInlet::new(
            format!("liveliness {key_expr}"),
            rx,
            Some(Box::new(sub)),
        )))
    }
}

impl ZenohTransport {
    /// Wait until some subscriber matches `key` (a put before that is lost
    /// silently). For tests and the bench's raw round trip; the protocol
    /// itself repeats what must arrive.
    pub fn wait_subscriber(&self, key: &str, timeout: Duration) -> Result<(), BusError> {
        let p = self
            .session
            .declare_publisher(key.to_string())
            .wait()
            .map_err(z)?;
        let t0 = std::time::Instant::now();
        while !p.matching_status().wait().map_err(z)?.matching() {
            if t0.elapsed() > timeout {
                return Err(BusError::Zenoh(format!(
                    "timed out after {} s waiting for a subscriber of {key}",
                    timeout.as_secs_f64()
                )));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(())
    }
}

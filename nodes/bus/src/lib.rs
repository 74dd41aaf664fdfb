//! Zenoh plumbing for railcosim's nodes: session set-up (peer mode, explicit
//! endpoints, no multicast or gossip scouting, no shared memory, a short
//! lease), typed publishing and receiving of `railcosim-msgs` messages,
//! liveliness, and [`RemoteVehicle`]: a vehicle on the bus behind the
//! coupling master's `VehicleParticipant` interface.
//!
//! Everything here uses Zenoh's blocking API (`Wait`): the coupling is strict
//! lock-step, so the nodes need no async runtime of their own.

use railcosim_msgs::vehicle_to_master::{CarAcc, Wheel};
use railcosim_msgs::{encode, keys, Message, WireError};
use std::time::{Duration, Instant};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("bad run id `{0}`: use letters, digits, '-' and '_' (at most 64)")]
    RunId(String),
    #[error("{0}")]
    Wire(#[from] WireError),
    #[error("timed out after {seconds} s waiting for {what}")]
    Timeout { what: String, seconds: f64 },
    #[error("{node} node lost (its liveliness token went away) {when}")]
    Lost { node: String, when: String },
    #[error("{0}")]
    Refused(String),
    /// The master ended the run with a failure, or went away.
    #[error("{0}")]
    Stopped(String),
    #[error("the vehicle model failed: {0}")]
    Model(String),
}

pub use zenoh::pubsub::Publisher as ZPublisher;
pub use zenoh::sample::Sample as ZSample;
pub use zenoh::Session as ZSession;

mod remote;
mod scenario_query;
mod serve;
/// The interface a vehicle model implements, re-exported so that a vehicle
/// node needs only this crate and `railcosim-msgs`.
pub use railcosim_coupling::{CarAcceleration, ParticipantError, VehicleParticipant, WheelState};
pub use remote::{describe_vehicle, RemoteVehicle};
pub use scenario_query::{fetch_scenario, serve_scenario, ScenarioQueryable};
pub use serve::{hello_of, serve_vehicle, wheels_of, VehicleIdentity};

/// Declare this node's liveliness token; the node is alive while it is held.
pub fn announce(
    s: &Session,
    run_id: &str,
    node: &str,
) -> Result<zenoh::liveliness::LivelinessToken, BusError> {
    s.liveliness()
        .declare_token(keys::alive(run_id, node))
        .wait()
        .map_err(z)
}

pub fn z(e: zenoh::Error) -> BusError {
    BusError::Zenoh(e.to_string())
}

/// How a node joins the bus.
#[derive(Debug, Clone, PartialEq)]
pub struct BusOptions {
    pub run_id: String,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// A Zenoh JSON5 configuration file; the options above are applied over it.
    pub config_file: Option<String>,
    /// Link lease (ms): a peer that hangs is declared gone after this.
    pub lease_ms: u64,
}

/// Open a session for a run.
pub fn open(o: &BusOptions) -> Result<Session, BusError> {
    if !keys::valid_run_id(&o.run_id) {
        return Err(BusError::RunId(o.run_id.clone()));
    }
    let mut c = match &o.config_file {
        Some(f) => zenoh::Config::from_file(f).map_err(z)?,
        None => zenoh::Config::default(),
    };
    let set = |c: &mut zenoh::Config, k: &str, v: String| c.insert_json5(k, &v).map_err(z);
    set(&mut c, "mode", "\"peer\"".into())?;
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "scouting/gossip/enabled", "false".into())?;
    set(&mut c, "transport/shared_memory/enabled", "false".into())?;
    set(&mut c, "transport/link/tx/lease", o.lease_ms.to_string())?;
    set(&mut c, "transport/link/tx/keep_alive", "4".into())?;
    let list = |v: &[String]| {
        format!(
            "[{}]",
            v.iter()
                .map(|e| format!("\"{e}\""))
                .collect::<Vec<_>>()
                .join(",")
        )
    };
    if !o.listen.is_empty() {
        set(&mut c, "listen/endpoints", list(&o.listen))?;
    }
    if !o.connect.is_empty() {
        set(&mut c, "connect/endpoints", list(&o.connect))?;
    }
    zenoh::open(c).wait().map_err(z)
}

/// A publisher that never drops (congestion control: block).
pub fn publisher(s: &Session, key: String) -> Result<Publisher<'static>, BusError> {
    s.declare_publisher(key)
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(z)
}

pub fn put<M: Message>(p: &Publisher<'_>, m: &M) -> Result<(), BusError> {
    p.put(encode(m)).wait().map_err(z)
}

/// Wait until some subscriber matches `p` (a put before that is lost silently).
pub fn wait_matching(p: &Publisher<'_>, timeout: Duration) -> Result<(), BusError> {
    let t0 = Instant::now();
    while !p.matching_status().wait().map_err(z)?.matching() {
        if t0.elapsed() > timeout {
            return Err(BusError::Timeout {
                what: format!("a subscriber of {}", p.key_expr()),
                seconds: timeout.as_secs_f64(),
            });
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(())
}

/// Put raw bytes (tests of malformed payloads; the nodes use [`put`]).
pub fn put_raw(p: &Publisher<'_>, bytes: Vec<u8>) -> Result<(), BusError> {
    p.put(bytes).wait().map_err(z)
}

pub type Inbox = Subscriber<FifoChannelHandler<Sample>>;

pub fn subscribe(s: &Session, key: String) -> Result<Inbox, BusError> {
    s.declare_subscriber(key).wait().map_err(z)
}

/// A subscriber that hands every sample to `f` on Zenoh's own thread (no
/// queue that could fill and block the publishers).
pub fn subscribe_callback(
    s: &Session,
    key: String,
    f: impl Fn(Sample) + Send + Sync + 'static,
) -> Result<Subscriber<()>, BusError> {
    s.declare_subscriber(key).callback(f).wait().map_err(z)
}

/// The last key chunk of a sample (`.../wheels` → `wheels`).
pub fn suffix(s: &Sample) -> String {
    s.key_expr()
        .as_str()
        .rsplit('/')
        .next()
        .unwrap_or("")
        .to_string()
}

pub fn payload(s: &Sample) -> Vec<u8> {
    s.payload().to_bytes().into_owned()
}

/// Watches the liveliness tokens of a run.
pub struct Liveliness {
    sub: Inbox,
    alive: Vec<String>,
}

impl Liveliness {
    pub fn new(s: &Session, run_id: &str) -> Result<Self, BusError> {
        let sub = s
            .liveliness()
            .declare_subscriber(keys::alive_all(run_id))
            .history(true)
            .wait()
            .map_err(z)?;
        Ok(Liveliness {
            sub,
            alive: Vec::new(),
        })
    }

    /// Take pending events; returns the nodes that went away.
    pub fn poll(&mut self) -> Vec<String> {
        let mut gone = Vec::new();
        while let Ok(Some(s)) = self.sub.try_recv() {
            let node = suffix(&s);
            match s.kind() {
                SampleKind::Put => {
                    if !self.alive.contains(&node) {
                        self.alive.push(node);
                    }
                }
                SampleKind::Delete => {
                    self.alive.retain(|n| n != &node);
                    gone.push(node);
                }
            }
        }
        gone
    }

    pub fn is_alive(&mut self, node: &str) -> bool {
        self.poll();
        self.alive.iter().any(|n| n == node)
    }

    /// Wait until `node` has a token.
    pub fn wait_for(&mut self, node: &str, timeout: Duration) -> Result<(), BusError> {
        let t0 = Instant::now();
        while !self.is_alive(node) {
            if t0.elapsed() > timeout {
                return Err(BusError::Timeout {
                    what: format!("the {node} node to join"),
                    seconds: timeout.as_secs_f64(),
                });
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(())
    }
}

pub fn wheel_to_wire(w: &WheelState) -> Wheel {
    Wheel {
        x_m: w.x_m,
        w_m: w.w_m,
        v_ms: w.v_ms,
        prescribed_force_n: w.prescribed_force_n,
        assumed_force_n: w.assumed_force_n,
        compliance_m_per_n: w.compliance_m_per_n,
    }
}

pub fn car_to_wire(c: &CarAcceleration) -> CarAcc {
    CarAcc {
        centre_ms2: c.centre_ms2,
        front_ms2: c.front_ms2,
        rear_ms2: c.rear_ms2,
    }
}

pub fn car_from_wire(c: &CarAcc) -> CarAcceleration {
    CarAcceleration {
        centre_ms2: c.centre_ms2,
        front_ms2: c.front_ms2,
        rear_ms2: c.rear_ms2,
    }
}

pub fn wheel_from_wire(w: &Wheel) -> WheelState {
    WheelState {
        x_m: w.x_m,
        w_m: w.w_m,
        v_ms: w.v_ms,
        prescribed_force_n: w.prescribed_force_n,
        assumed_force_n: w.assumed_force_n,
        compliance_m_per_n: w.compliance_m_per_n,
    }
}

/// The key chunk before the last (`.../vehicle_to_master/<vid>/hello` → `<vid>`).
pub fn parent_chunk(s: &Sample) -> String {
    let mut it = s.key_expr().as_str().rsplit('/');
    it.next();
    it.next().unwrap_or("").to_string()
}

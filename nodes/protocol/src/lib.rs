//! railcosim's protocol without I/O (docs/protocol.md): who may join a run
//! ([`Admission`]), the master's handshake and its view of a remote vehicle
//! ([`RemoteVehicle`]), the vehicle's serve loop ([`serve_vehicle`]), the
//! recorded participant of the
//! in-process run ([`Recorded`]), and the conversions between the coupling's
//! types and the wire's. Everything talks through the [`Transport`] trait:
//! Zenoh implements it in `railcosim-bus`, [`memory`] in process for tests.

pub mod admission;
pub mod master;
pub mod memory;
pub mod presence;
pub mod record;
pub mod remote;
pub mod serve;
pub mod transport;
pub mod wire;

pub use admission::{Admission, Decision};
pub use presence::Presence;
pub use record::{Recorded, SharedSink, Sink};
pub use remote::RemoteVehicle;
pub use serve::serve_vehicle;
pub use transport::{Inlet, Outlet, Sample, SampleKind, Token, Transport, TransportError};
pub use wire::{
    car_from_wire, car_to_wire, committed_of, describe_vehicle, hello_of, per_step,
    response_from_wire, response_to_wire, step_message, wheel_from_wire, wheel_to_wire, wheels_of,
    VehicleIdentity,
};

/// The interface a vehicle model implements, re-exported so that a vehicle
/// node needs only this crate, `railcosim-bus` and `railcosim-msgs`.
pub use railcosim_coupling::{
    AffineResponse, CarAcceleration, ParticipantError, ResponseBlock, VehicleParticipant,
    WheelState,
};

use railcosim_msgs::node_to_launcher::FailureKind;
use railcosim_msgs::WireError;

#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    #[error("{0}")]
    Transport(#[from] TransportError),
    #[error("{0}")]
    Wire(#[from] WireError),
    #[error("timed out after {seconds} s waiting for {what}")]
    Timeout { what: String, seconds: f64 },
    #[error("{node} node lost (its liveliness token went away) {when}")]
    Lost { node: String, when: String },
    /// A participant was refused (handshake), or a message was.
    #[error("{0}")]
    Refused(String),
    /// The master ended the run with a failure, or went away.
    #[error("{0}")]
    Stopped(String),
    #[error("the vehicle model failed: {0}")]
    Model(String),
    /// An id that cannot be a key chunk.
    #[error("{0}")]
    BadId(String),
}

impl ProtocolError {
    /// What kind of failure it is, for the node's launcher.
    pub fn kind(&self) -> FailureKind {
        match self {
            ProtocolError::Transport(_) => FailureKind::Transport,
            ProtocolError::Wire(_) | ProtocolError::Refused(_) => FailureKind::Refused,
            ProtocolError::Timeout { .. } => FailureKind::Timeout,
            ProtocolError::Lost { .. } => FailureKind::Lost,
            // The master ended the run with a failure: it reports it.
            ProtocolError::Stopped(_) => FailureKind::Other,
            ProtocolError::Model(_) => FailureKind::Model,
            ProtocolError::BadId(_) => FailureKind::BadInput,
        }
    }
}

#[cfg(test)]
mod tests;

//! The wire contract between railcosim's processes (byte layouts in
//! docs/protocol.md).
//!
//! serde types encoded with bincode 2 in a fixed-width little-endian
//! configuration: every integer and float has its natural width, a sequence
//! is a u64 length then its elements, a string is a u64 length then UTF-8
//! bytes, an `Option` is a u8 tag (0/1) then the value. One module per
//! direction, named for who talks to whom. Decoding refuses a wrong protocol
//! version, a truncated or oversized payload and non-finite numbers, with an
//! error that names what is wrong.

pub mod json_shapes;
pub mod keys;
pub mod logger_to_master;
pub mod master_to_logger;
pub mod master_to_nodes;
pub mod master_to_vehicle;
pub mod monitor_to_nodes;
pub mod node_to_launcher;
pub mod to_monitor;
pub mod vehicle_to_master;

use serde::{de::DeserializeOwned, Deserialize, Serialize};

/// Version of this contract; a node that speaks another is refused at
/// handshake. 3: coupling windows, the affine response, commits that carry
/// the converged forces and are answered.
pub const PROTOCOL_VERSION: u32 = 3;

/// Largest payload any message may have (bytes): a window of 1000 steps of
/// 64 cars is 6 MB of wheel states; the journal of a window carries all of a
/// window's messages.
pub const MAX_PAYLOAD_BYTES: usize = 16 << 20;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    #[error("{what}: payload of {len} bytes exceeds the {max}-byte limit")]
    Oversized {
        what: &'static str,
        len: usize,
        max: usize,
    },
    #[error("{what}: cannot decode ({detail}); truncated or not a {what}")]
    Malformed { what: &'static str, detail: String },
    #[error("{what}: {extra} bytes after the message")]
    Trailing { what: &'static str, extra: usize },
    #[error("{what}: protocol version {got}, this node speaks {expected}")]
    Version {
        what: &'static str,
        got: u32,
        expected: u32,
    },
    #[error("{what}: {field} is not finite ({value})")]
    NonFinite {
        what: &'static str,
        field: String,
        value: f64,
    },
    #[error("{what}: {field} has {got} entries for {steps} steps (steps: 1 to 2000, two windows of the largest; entries a multiple of it)")]
    Uneven {
        what: &'static str,
        field: &'static str,
        got: usize,
        steps: u32,
    },
    #[error("{what}: {field} has {got} entries, expected {expected}")]
    Count {
        what: &'static str,
        field: &'static str,
        got: usize,
        expected: usize,
    },
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
        .with_limit::<MAX_PAYLOAD_BYTES>()
}

/// Every message: its name for errors, its version and its own checks.
pub trait Message: Serialize + DeserializeOwned {
    const NAME: &'static str;
    /// Its fields in wire order with their types (`name Type, …`): the MCAP
    /// schema text and docs/protocol.md say the same (a test checks the
    /// names against the serde fields).
    const LAYOUT: &'static str;
    fn protocol(&self) -> u32;
    /// Finite numbers, consistent counts.
    fn check(&self) -> Result<(), WireError>;
}

/// The layout of the types the messages share, in the same notation as
/// [`Message::LAYOUT`].
pub const SHARED_LAYOUT: &str = "StepHeader { protocol u32, step u64, iteration u32 }; \
Wheel { x_m f64, w_m f64, v_ms f64, prescribed_force_n Option<f64>, assumed_force_n f64 }; \
CarAcc { centre_ms2 f64, front_ms2 f64, rear_ms2 f64 }; \
Response { exact bool, lags u32, blocks Vec<ResponseBlock> }; \
ResponseBlock { first u32, wheels u32, compliance_m_per_n Vec<f64> }";

/// Header of every per-step message: who, which step, which iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StepHeader {
    pub protocol: u32,
    /// The step being computed (1 = the first step after the initial
    /// state); the first step of a window.
    pub step: u64,
    /// Exchange within the window, from 1; 0 for a commit.
    pub iteration: u32,
}

impl StepHeader {
    pub fn new(step: u64, iteration: u32) -> Self {
        StepHeader {
            protocol: PROTOCOL_VERSION,
            step,
            iteration,
        }
    }
}

pub fn encode<M: Message>(m: &M) -> Vec<u8> {
    bincode::serde::encode_to_vec(m, config()).expect("messages are serialisable")
}

pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, WireError> {
    if bytes.len() > MAX_PAYLOAD_BYTES {
        return Err(WireError::Oversized {
            what: M::NAME,
            len: bytes.len(),
            max: MAX_PAYLOAD_BYTES,
        });
    }
    // The version is the first field of every message: check it before the
    // rest, so that a newer layout is reported as a version mismatch.
    if bytes.len() >= 4 {
        let v = u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
        if v != PROTOCOL_VERSION {
            return Err(WireError::Version {
                what: M::NAME,
                got: v,
                expected: PROTOCOL_VERSION,
            });
        }
    }
    let (m, used): (M, usize) =
        bincode::serde::decode_from_slice(bytes, config()).map_err(|e| WireError::Malformed {
            what: M::NAME,
            detail: e.to_string(),
        })?;
    if used != bytes.len() {
        return Err(WireError::Trailing {
            what: M::NAME,
            extra: bytes.len() - used,
        });
    }
    m.check()?;
    Ok(m)
}

/// The `StepHeader` a per-step payload starts with, read without decoding
/// the rest: lets a receiver tell a wrong answer to *its* request (a fault of
/// the sender) from stray bytes.
pub fn peek_header(bytes: &[u8]) -> Option<StepHeader> {
    let b = bytes.get(0..16)?;
    Some(StepHeader {
        protocol: u32::from_le_bytes(b[0..4].try_into().ok()?),
        step: u64::from_le_bytes(b[4..12].try_into().ok()?),
        iteration: u32::from_le_bytes(b[12..16].try_into().ok()?),
    })
}

pub(crate) fn finite(
    what: &'static str,
    field: impl FnOnce() -> String,
    v: f64,
) -> Result<(), WireError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(WireError::NonFinite {
            what,
            field: field(),
            value: v,
        })
    }
}

#[cfg(test)]
mod tests;

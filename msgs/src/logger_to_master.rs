//! The logger's answer to the master (UTF-8 JSON, not bincode: any client
//! can read it).

use serde::{Deserialize, Serialize};

/// On `keys::logger_done`: the log is written and closed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoggerDone {
    /// Committed steps written.
    pub steps: u64,
    /// The MCAP file.
    pub path: String,
}

impl LoggerDone {
    pub fn to_json(&self) -> Vec<u8> {
        serde_json::to_vec(self).expect("a LoggerDone serialises")
    }
    pub fn from_json(bytes: &[u8]) -> Result<Self, serde_json::Error> {
        serde_json::from_slice(bytes)
    }
}

//! Track and bridge physics (docs/MODEL.md §1, §3-§5): a UIC60 rail pair lumped
//! into one Timoshenko beam on discrete pads, sleepers and ballast (linear or
//! cubic), on rigid ground off the bridge and on the bridge's modes over it;
//! the bridge as a Timoshenko beam, simply or elastically supported; random
//! irregularity; Hertz wheel-rail contact with loss of contact.
//!
//! The step interface has the vehicle's shape: from the committed state and
//! the wheels' contact-point states, compute the contact forces of the next
//! step ([`TrackBridge::solve`]), then [`TrackBridge::commit`].

// Numerical kernels index vectors the way the equations do.
#![allow(clippy::needless_range_loop)]

pub mod bridge;
pub mod irregularity;
pub mod rail;
mod system;

pub use system::{irregularity_profile, Location, TrackBridge, TrackSnapshot, TrackState};

use railcosim_coupling::{ParticipantError, TrackParticipant, TrackReport, WheelState};
use railcosim_scenario::{BridgeSupport, Scenario};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    #[error("wheel at x = {x_m} m is off the modelled rail [{start_m}, {end_m}] m; lengthen run.rail_margin_m")]
    OffRail { x_m: f64, start_m: f64, end_m: f64 },
    #[error("expected {expected} wheel states, got {got}")]
    WheelCount { expected: usize, got: usize },
    #[error("wheel {wheel}: non-finite state value {value}")]
    NonFinite { wheel: usize, value: f64 },
    #[error("step {step}: Newton iterations did not converge in {iterations}")]
    NotConverged { step: u64, iterations: usize },
    #[error("step {step}: the Hertz contact of wheel {wheel} with its compliance did not converge in {iterations} iterations")]
    ContactNotConverged {
        step: u64,
        wheel: usize,
        iterations: usize,
    },
    #[error("solver: {0}")]
    Solver(railcosim_dynamics::DynamicsError),
    #[error("commit without a preceding solve")]
    NothingToCommit,
    #[error("restoring a checkpoint: {0}")]
    Snapshot(String),
}

impl TrackParticipant for TrackBridge {
    fn name(&self) -> String {
        "track-bridge".into()
    }
    fn solve(&mut self, wheels: &[WheelState]) -> Result<Vec<f64>, ParticipantError> {
        TrackBridge::solve(self, wheels)
            .map_err(|e| ParticipantError::model("track-bridge", e.to_string()))
    }
    fn commit(&mut self) -> Result<TrackReport, ParticipantError> {
        TrackBridge::commit(self)
            .map_err(|e| ParticipantError::model("track-bridge", e.to_string()))
    }
    fn mark(&mut self) {
        TrackBridge::mark(self)
    }
    fn rewind(&mut self) {
        TrackBridge::rewind(self)
    }
}

/// One natural frequency of the bridge, for `railcosim modes`.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeMode {
    pub freq_hz: f64,
    pub description: String,
}

/// The bridge's natural frequencies as the scenario defines it (none for a rigid bridge).
pub fn bridge_modes(s: &Scenario) -> Vec<BridgeMode> {
    let Some(b) = bridge::BridgeModes::new(&s.bridge) else {
        return Vec::new();
    };
    let mut out: Vec<BridgeMode> = b
        .omega
        .iter()
        .zip(&b.descriptions)
        .map(|(w, d)| BridgeMode {
            freq_hz: w / (2.0 * std::f64::consts::PI),
            description: d.clone(),
        })
        .collect();
    if s.bridge.support == BridgeSupport::Elastic {
        let k = bridge::support_stiffness(&s.bridge);
        for m in &mut out {
            m.description.push_str(&format!(", K_E-S = {:.4e} N/m", k));
        }
    }
    out
}

#[cfg(test)]
mod tests;

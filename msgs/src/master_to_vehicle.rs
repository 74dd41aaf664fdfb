//! Messages from the coupling master (in `track-bridge-node`) to a vehicle.

use crate::vehicle_to_master::multiple_of_steps;
use crate::{finite, Message, StepHeader, WireError, PROTOCOL_VERSION};
use serde::{Deserialize, Serialize};

/// Answer to a vehicle's hello: accepted, or refused with the reason.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Welcome {
    pub protocol: u32,
    pub accepted: bool,
    pub reason: String,
}

impl Message for Welcome {
    const NAME: &'static str = "Welcome";
    const LAYOUT: &'static str = "protocol u32, accepted bool, reason String";
    fn protocol(&self) -> u32 {
        self.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        Ok(())
    }
}

/// Predict the window `header.step … header.step + steps − 1` from the
/// committed step under these contact forces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Advance {
    pub header: StepHeader,
    pub steps: u32,
    /// Step-major: `steps` × one per wheelset of the vehicle, front to rear
    /// (N, compression positive).
    pub contact_forces_n: Vec<f64>,
}

impl Message for Advance {
    const NAME: &'static str = "Advance";
    const LAYOUT: &'static str = "header StepHeader, steps u32, contact_forces_n Vec<f64>";
    fn protocol(&self) -> u32 {
        self.header.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        multiple_of_steps(
            Self::NAME,
            "contact_forces_n",
            self.contact_forces_n.len(),
            self.steps,
        )?;
        check_forces(Self::NAME, &self.contact_forces_n)
    }
}

fn check_forces(what: &'static str, f: &[f64]) -> Result<(), WireError> {
    for (j, f) in f.iter().enumerate() {
        finite(what, || format!("contact_forces_n[{j}]"), *f)?;
    }
    Ok(())
}

/// Commit the window that starts at `header.step`: the last prediction, or
/// (`contact_forces_n` given: an exact affine response) the window advanced
/// again under these converged forces. Answered with `Committed`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Commit {
    pub header: StepHeader,
    pub steps: u32,
    pub contact_forces_n: Option<Vec<f64>>,
}

impl Message for Commit {
    const NAME: &'static str = "Commit";
    const LAYOUT: &'static str = "header StepHeader, steps u32, contact_forces_n Option<Vec<f64>>";
    fn protocol(&self) -> u32 {
        self.header.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        match &self.contact_forces_n {
            Some(f) => {
                multiple_of_steps(Self::NAME, "contact_forces_n", f.len(), self.steps)?;
                check_forces(Self::NAME, f)
            }
            None => multiple_of_steps(Self::NAME, "steps", 0, self.steps),
        }
    }
}

impl Welcome {
    pub fn accept() -> Self {
        Welcome {
            protocol: PROTOCOL_VERSION,
            accepted: true,
            reason: String::new(),
        }
    }
    pub fn refuse(reason: impl Into<String>) -> Self {
        Welcome {
            protocol: PROTOCOL_VERSION,
            accepted: false,
            reason: reason.into(),
        }
    }
}

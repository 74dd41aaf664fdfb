//! Messages from the coupling master (in `track-bridge-node`) to a vehicle.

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

/// Advance from the committed step to `header.step` under these contact forces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Advance {
    pub header: StepHeader,
    /// One per wheelset of the vehicle, front to rear (N, compression positive).
    pub contact_forces_n: Vec<f64>,
}

impl Message for Advance {
    const NAME: &'static str = "Advance";
    const LAYOUT: &'static str = "header StepHeader, contact_forces_n Vec<f64>";
    fn protocol(&self) -> u32 {
        self.header.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        for (j, f) in self.contact_forces_n.iter().enumerate() {
            finite(Self::NAME, || format!("contact_forces_n[{j}]"), *f)?;
        }
        Ok(())
    }
}

/// Commit the prediction of `header.step`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Commit {
    pub header: StepHeader,
}

impl Message for Commit {
    const NAME: &'static str = "Commit";
    const LAYOUT: &'static str = "header StepHeader";
    fn protocol(&self) -> u32 {
        self.header.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        Ok(())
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

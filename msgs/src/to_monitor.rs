//! Messages from the master to the comfort monitor and the logger.

use crate::vehicle_to_master::{check_cars, CarAcc};
use crate::{finite, Message, StepHeader, WireError};
use serde::{Deserialize, Serialize};

/// One committed step, for the monitor and the logger.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// `iteration` = the coupling iterations the step took.
    pub header: StepHeader,
    pub t_s: f64,
    pub cars: Vec<CarAcc>,
    pub midspan_deflection_m: f64,
    pub midspan_acc_ms2: f64,
    pub contact_forces_n: Vec<f64>,
    pub coupling_residual: f64,
    /// Position (m) and irregularity (m) under the leading wheelset.
    pub front_x_m: f64,
    pub front_irregularity_m: f64,
}

impl Message for Step {
    const NAME: &'static str = "Step";
    const LAYOUT: &'static str = "header StepHeader, t_s f64, cars Vec<CarAcc>, midspan_deflection_m f64, midspan_acc_ms2 f64, contact_forces_n Vec<f64>, coupling_residual f64, front_x_m f64, front_irregularity_m f64";
    fn protocol(&self) -> u32 {
        self.header.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        check_cars(Self::NAME, &self.cars)?;
        finite(Self::NAME, || "t_s".into(), self.t_s)?;
        finite(
            Self::NAME,
            || "midspan_deflection_m".into(),
            self.midspan_deflection_m,
        )?;
        finite(
            Self::NAME,
            || "midspan_acc_ms2".into(),
            self.midspan_acc_ms2,
        )?;
        for (j, f) in self.contact_forces_n.iter().enumerate() {
            finite(Self::NAME, || format!("contact_forces_n[{j}]"), *f)?;
        }
        finite(
            Self::NAME,
            || "coupling_residual".into(),
            self.coupling_residual,
        )?;
        finite(Self::NAME, || "front_x_m".into(), self.front_x_m)?;
        finite(
            Self::NAME,
            || "front_irregularity_m".into(),
            self.front_irregularity_m,
        )?;
        Ok(())
    }
}

/// Committed steps in order, sent per coupling window (or every few steps):
/// the monitor's stream, off the coupling's critical path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Steps {
    pub protocol: u32,
    pub steps: Vec<Step>,
}

impl Message for Steps {
    const NAME: &'static str = "Steps";
    const LAYOUT: &'static str = "protocol u32, steps Vec<Step>";
    fn protocol(&self) -> u32 {
        self.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        for s in &self.steps {
            if s.header.protocol != self.protocol {
                return Err(WireError::Malformed {
                    what: Self::NAME,
                    detail: format!("step {} has protocol {}", s.header.step, s.header.protocol),
                });
            }
            s.check()?;
        }
        Ok(())
    }
}

/// The run is over: `ok` with the summary as JSON, or stopped with the reason.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct End {
    pub protocol: u32,
    pub ok: bool,
    pub steps: u64,
    pub reason: String,
    pub summary_json: String,
}

impl Message for End {
    const NAME: &'static str = "End";
    const LAYOUT: &'static str =
        "protocol u32, ok bool, steps u64, reason String, summary_json String";
    fn protocol(&self) -> u32 {
        self.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        Ok(())
    }
}

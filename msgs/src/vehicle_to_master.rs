//! Messages from a vehicle to the coupling master.

use crate::{finite, Message, StepHeader, WireError};
use serde::{Deserialize, Serialize};

/// First message of a vehicle: who it is and what it was built from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    pub protocol: u32,
    /// Digest of the scenario the vehicle loaded (`railcosim validate-scenario` prints it).
    pub scenario_digest: String,
    /// Free text: `sks300`, `sprung-mass`, `python sprung-mass`, …
    pub model: String,
    /// The train's car this vehicle starts with (1-based); it owns the cars
    /// `first_car ..= first_car + cars - 1`.
    pub first_car: u32,
    pub cars: u32,
    pub wheelsets: u32,
    /// Contact forces at static equilibrium (N), one per wheelset.
    pub static_forces_n: Vec<f64>,
    /// Wheel states at step 0 (where the train starts).
    pub initial_wheels: Vec<Wheel>,
}

impl Message for Hello {
    const NAME: &'static str = "Hello";
    const LAYOUT: &'static str = "protocol u32, scenario_digest String, model String, first_car u32, cars u32, wheelsets u32, static_forces_n Vec<f64>, initial_wheels Vec<Wheel>";
    fn protocol(&self) -> u32 {
        self.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        if self.first_car == 0 {
            return Err(WireError::Malformed {
                what: Self::NAME,
                detail: "first_car is 0 (cars count from 1)".into(),
            });
        }
        expect_count(
            Self::NAME,
            "static_forces_n",
            self.static_forces_n.len(),
            self.wheelsets as usize,
        )?;
        expect_count(
            Self::NAME,
            "initial_wheels",
            self.initial_wheels.len(),
            self.wheelsets as usize,
        )?;
        for (j, f) in self.static_forces_n.iter().enumerate() {
            finite(Self::NAME, || format!("static_forces_n[{j}]"), *f)?;
        }
        Wheels {
            header: StepHeader::new(0, 0),
            wheels: self.initial_wheels.clone(),
            cars: Vec::new(),
        }
        .check()
        .map_err(|e| match e {
            WireError::NonFinite { field, value, .. } => WireError::NonFinite {
                what: Self::NAME,
                field: field.replace("wheels", "initial_wheels"),
                value,
            },
            e => e,
        })
    }
}

/// One wheelset's predicted contact-point state (the coupling crate's `WheelState`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Wheel {
    /// Position along the track (m), bridge entrance = 0.
    pub x_m: f64,
    /// Vertical displacement from static equilibrium (m, down positive).
    pub w_m: f64,
    /// Vertical velocity (m/s, down positive).
    pub v_ms: f64,
    /// Some(F) for a prescribed contact force (moving-force model).
    pub prescribed_force_n: Option<f64>,
    /// The contact force the prediction was made with (N).
    pub assumed_force_n: f64,
    /// ∂w/∂F over the step (m/N, ≤ 0), or 0 when unknown.
    pub compliance_m_per_n: f64,
}

/// The answer to an `Advance`: one wheel state per wheelset, and the
/// car-body accelerations of the predicted state (they become the committed
/// step's when the master commits it, so a commit needs no answer).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Wheels {
    pub header: StepHeader,
    pub wheels: Vec<Wheel>,
    pub cars: Vec<CarAcc>,
}

impl Message for Wheels {
    const NAME: &'static str = "Wheels";
    const LAYOUT: &'static str = "header StepHeader, wheels Vec<Wheel>, cars Vec<CarAcc>";
    fn protocol(&self) -> u32 {
        self.header.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        for (j, w) in self.wheels.iter().enumerate() {
            let p = w.prescribed_force_n.unwrap_or(0.0);
            for (name, v) in [
                ("x_m", w.x_m),
                ("w_m", w.w_m),
                ("v_ms", w.v_ms),
                ("prescribed_force_n", p),
                ("assumed_force_n", w.assumed_force_n),
                ("compliance_m_per_n", w.compliance_m_per_n),
            ] {
                finite(Self::NAME, || format!("wheels[{j}].{name}"), v)?;
            }
        }
        check_cars(Self::NAME, &self.cars)
    }
}

/// Vertical car-body accelerations of one car (m/s², down positive).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CarAcc {
    pub centre_ms2: f64,
    pub front_ms2: f64,
    pub rear_ms2: f64,
}

impl CarAcc {
    /// (centre, front, rear), the order the comfort monitor takes.
    pub fn triple(&self) -> (f64, f64, f64) {
        (self.centre_ms2, self.front_ms2, self.rear_ms2)
    }
}

pub(crate) fn check_cars(what: &'static str, cars: &[CarAcc]) -> Result<(), WireError> {
    for (i, c) in cars.iter().enumerate() {
        for (name, v) in [
            ("centre_ms2", c.centre_ms2),
            ("front_ms2", c.front_ms2),
            ("rear_ms2", c.rear_ms2),
        ] {
            finite(what, || format!("cars[{i}].{name}"), v)?;
        }
    }
    Ok(())
}

/// Refuse a message whose sequence does not have the expected length.
pub fn expect_count(
    what: &'static str,
    field: &'static str,
    got: usize,
    expected: usize,
) -> Result<(), WireError> {
    if got == expected {
        Ok(())
    } else {
        Err(WireError::Count {
            what,
            field,
            got,
            expected,
        })
    }
}

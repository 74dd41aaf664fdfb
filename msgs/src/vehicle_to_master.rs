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
    /// The vehicle's affine response, if it offers one (docs/protocol.md,
    /// "The affine response"); None: the master iterates plainly.
    pub response: Option<Response>,
}

/// The largest coupling window (steps; `coupling.window_steps`).
pub const MAX_WINDOW_STEPS: u32 = 1000;
/// Most lags a response may give, and most steps a message may carry: two
/// windows of the largest, what the master's lookahead asks for; and the
/// largest response block (wheelsets): what bounds a hello's work before it
/// is used (the payload cap bounds their product).
pub const MAX_LAGS: u32 = 2 * MAX_WINDOW_STEPS;
pub const MAX_BLOCK_WHEELS: u32 = 64;

/// How the vehicle's wheelset displacements respond to its contact forces
/// over a window (the coupling crate's `AffineResponse`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Response {
    /// The vehicle's steps are linear in its contact forces: the master
    /// commits under the forces it converged against this response.
    pub exact: bool,
    /// Matrices per block: H_0 … H_{lags−1}.
    pub lags: u32,
    pub blocks: Vec<ResponseBlock>,
}

/// Wheelsets `first .. first + wheels` (0-based, within the vehicle) and
/// their Markov parameters, lag-major then row-major: entry l·w² + r·w + c
/// is ∂w_{n+l}[r]/∂F_n[c] (m/N).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResponseBlock {
    pub first: u32,
    pub wheels: u32,
    pub compliance_m_per_n: Vec<f64>,
}

impl Message for Hello {
    const NAME: &'static str = "Hello";
    const LAYOUT: &'static str = "protocol u32, scenario_digest String, model String, first_car u32, cars u32, wheelsets u32, static_forces_n Vec<f64>, initial_wheels Vec<Wheel>, response Option<Response>";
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
        if let Some(r) = &self.response {
            check_response(r, self.wheelsets)?;
        }
        Wheels {
            header: StepHeader::new(0, 0),
            steps: 1,
            wheels: self.initial_wheels.clone(),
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
}

/// The answer to an `Advance`: the predicted wheel states of every step of
/// the window, step-major (`steps` × wheelsets).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Wheels {
    pub header: StepHeader,
    pub steps: u32,
    pub wheels: Vec<Wheel>,
}

impl Message for Wheels {
    const NAME: &'static str = "Wheels";
    const LAYOUT: &'static str = "header StepHeader, steps u32, wheels Vec<Wheel>";
    fn protocol(&self) -> u32 {
        self.header.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        multiple_of_steps(Self::NAME, "wheels", self.wheels.len(), self.steps)?;
        for (j, w) in self.wheels.iter().enumerate() {
            let p = w.prescribed_force_n.unwrap_or(0.0);
            for (name, v) in [
                ("x_m", w.x_m),
                ("w_m", w.w_m),
                ("v_ms", w.v_ms),
                ("prescribed_force_n", p),
                ("assumed_force_n", w.assumed_force_n),
            ] {
                finite(Self::NAME, || format!("wheels[{j}].{name}"), v)?;
            }
        }
        Ok(())
    }
}

/// The answer to a `Commit`: the car-body accelerations of every committed
/// step of the window, step-major (`steps` × cars).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Committed {
    pub header: StepHeader,
    pub steps: u32,
    pub cars: Vec<CarAcc>,
}

impl Message for Committed {
    const NAME: &'static str = "Committed";
    const LAYOUT: &'static str = "header StepHeader, steps u32, cars Vec<CarAcc>";
    fn protocol(&self) -> u32 {
        self.header.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        multiple_of_steps(Self::NAME, "cars", self.cars.len(), self.steps)?;
        check_cars(Self::NAME, &self.cars)
    }
}

/// A window's sequence holds `steps` equal parts (and `steps` ≥ 1).
pub(crate) fn multiple_of_steps(
    what: &'static str,
    field: &'static str,
    len: usize,
    steps: u32,
) -> Result<(), WireError> {
    if steps == 0 || steps > MAX_LAGS || !len.is_multiple_of(steps as usize) {
        return Err(WireError::Uneven {
            what,
            field,
            got: len,
            steps,
        });
    }
    Ok(())
}

fn check_response(r: &Response, wheelsets: u32) -> Result<(), WireError> {
    let bad = |detail: String| WireError::Malformed {
        what: Hello::NAME,
        detail,
    };
    if r.lags == 0 || r.lags > MAX_LAGS {
        return Err(bad(format!(
            "response.lags is {} (1 to {MAX_LAGS})",
            r.lags
        )));
    }
    let mut next = 0u64;
    for (i, b) in r.blocks.iter().enumerate() {
        let end = b.first as u64 + b.wheels as u64;
        if b.wheels == 0
            || b.wheels > MAX_BLOCK_WHEELS
            || (b.first as u64) < next
            || end > wheelsets as u64
        {
            return Err(bad(format!(
                "response.blocks[{i}] covers wheelsets {}..{end}: blocks must be 1 to {MAX_BLOCK_WHEELS} wheelsets, in order, without overlap, within the {wheelsets} wheelsets",
                b.first
            )));
        }
        next = end;
        let want = r.lags as usize * (b.wheels as usize).pow(2);
        if b.compliance_m_per_n.len() != want {
            return Err(bad(format!(
                "response.blocks[{i}].compliance_m_per_n has {} entries, expected lags × wheels² = {want}",
                b.compliance_m_per_n.len()
            )));
        }
        for (k, v) in b.compliance_m_per_n.iter().enumerate() {
            finite(
                Hello::NAME,
                || format!("response.blocks[{i}].compliance_m_per_n[{k}]"),
                *v,
            )?;
        }
    }
    Ok(())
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

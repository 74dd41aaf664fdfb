//! Vehicle models: the 10-DOF Shinkansen 300 carriage and a train of them
//! (docs/MODEL.md §2, seed eqs. 1-10), with linear or Berg-rubber suspensions;
//! and two simple models for validation and swapping: moving constant forces
//! and one sprung mass per axle.
//!
//! Each model is pure physics with explicit state ([`VehicleModel`]): advance
//! takes the committed state and returns a new one. [`Participant`] wraps a
//! model into the coupling master's advance/commit interface.
//!
//! Coordinates are displacements from static equilibrium, positive downward;
//! gravity is carried by the static preload of every element and cancels.
//! A contact force is positive in compression (pushes the wheel up).

// Numerical kernels index vectors the way the equations do.
#![allow(clippy::needless_range_loop)]

pub mod modes;
pub mod rubber;
mod simple;
mod sks300;

pub use simple::{MovingForces, SprungMasses};
pub use sks300::{Sks300Train, TrainState};

use railcosim_coupling::{
    AffineResponse, CarAcceleration, ParticipantError, ResponseBlock, VehicleParticipant,
    WheelState,
};
use railcosim_scenario::{CarRange, Scenario, Suspension, VehicleKind};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VehicleError {
    #[error("expected {expected} contact forces, got {got}")]
    ForceCount { expected: usize, got: usize },
    #[error("contact force of wheelset {wheel} is not finite ({value})")]
    NonFiniteForce { wheel: usize, value: f64 },
    #[error("car {car}: {source}")]
    Integration {
        car: usize,
        source: railcosim_dynamics::DynamicsError,
    },
    #[error("rubber calibration of the {which} suspension: {source}")]
    Calibration {
        which: &'static str,
        source: rubber::CalibrationError,
    },
    #[error("commit without a preceding advance")]
    NothingToCommit,
}

/// A vehicle model with explicit state.
pub trait VehicleModel {
    type State: Clone;
    fn wheel_count(&self) -> usize;
    fn car_count(&self) -> usize;
    /// Contact forces at static equilibrium (N), one per wheelset.
    fn static_contact_forces(&self) -> Vec<f64>;
    /// The state at step 0: static equilibrium, at rest.
    fn initial_state(&self) -> Self::State;
    /// State at step n+1 from the committed state at step n under the
    /// contact forces (N) of step n+1.
    fn advance(
        &self,
        committed: &Self::State,
        contact_forces_n: &[f64],
    ) -> Result<Self::State, VehicleError>;
    /// [`VehicleModel::advance`] into `out`, whose storage a model may
    /// reuse (a state from an earlier advance; the same answer).
    fn advance_into(
        &self,
        committed: &Self::State,
        contact_forces_n: &[f64],
        out: &mut Self::State,
    ) -> Result<(), VehicleError> {
        *out = self.advance(committed, contact_forces_n)?;
        Ok(())
    }
    fn wheels(&self, state: &Self::State) -> Vec<WheelState>;
    fn car_accelerations(&self, state: &Self::State) -> Vec<CarAcceleration>;
    /// Groups of wheelsets (first, count) whose displacements respond to
    /// each other's forces; wheelsets in none do not respond.
    fn response_blocks(&self) -> Vec<(usize, usize)>;
}

/// The force increment of the impulse responses (N): large enough that the
/// displacements it causes are far above rounding, small against the loads.
const IMPULSE_N: f64 = 1000.0;

/// The affine response of a linear model over `lags` steps: its Markov
/// parameters, measured as the responses from rest to a force impulse on one
/// wheelset of every block at once (blocks do not respond to each other).
/// `exact`: the model that answers is this linear one (not its equivalent).
pub fn response_of<M: VehicleModel>(
    model: &M,
    lags: usize,
    exact: bool,
) -> Result<AffineResponse, VehicleError> {
    let blocks = model.response_blocks();
    let widest = blocks.iter().map(|b| b.1).max().unwrap_or(0);
    let rest = model.static_contact_forces();
    let mut h: Vec<Vec<f64>> = blocks
        .iter()
        .map(|&(_, w)| vec![0.0; lags * w * w])
        .collect();
    for c in 0..widest {
        let mut kick = rest.clone();
        for &(first, w) in &blocks {
            if c < w {
                kick[first + c] += IMPULSE_N;
            }
        }
        let mut st = model.initial_state();
        for l in 0..lags {
            st = model.advance(&st, if l == 0 { &kick } else { &rest })?;
            let wheels = model.wheels(&st);
            for (hb, &(first, w)) in h.iter_mut().zip(&blocks) {
                if c < w {
                    let du = kick[first + c] - rest[first + c];
                    for r in 0..w {
                        hb[l * w * w + r * w + c] = wheels[first + r].w_m / du;
                    }
                }
            }
        }
    }
    Ok(AffineResponse {
        exact,
        lags,
        blocks: blocks
            .iter()
            .zip(h)
            .map(|(&(first, wheels), compliance_m_per_n)| ResponseBlock {
                first,
                wheels,
                compliance_m_per_n,
            })
            .collect(),
    })
}

/// Check a force vector before it reaches the physics.
pub(crate) fn check_forces(expected: usize, f: &[f64]) -> Result<(), VehicleError> {
    if f.len() != expected {
        return Err(VehicleError::ForceCount {
            expected,
            got: f.len(),
        });
    }
    if let Some((wheel, &value)) = f.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(VehicleError::NonFiniteForce { wheel, value });
    }
    Ok(())
}

/// Where the wheels are: leading wheelset start position, speed, and each
/// wheelset's distance behind the leading one.
#[derive(Debug, Clone, PartialEq)]
pub struct Kinematic {
    pub x_front0_m: f64,
    pub speed_ms: f64,
    pub dt_s: f64,
    pub offsets_m: Vec<f64>,
}

impl Kinematic {
    /// The wheelsets of `cars`; positions are those of the whole train, so a
    /// split train puts every wheel where the unsplit one does, to the bit.
    pub fn for_cars(s: &Scenario, cars: CarRange) -> Self {
        Kinematic {
            x_front0_m: s.front_axle_start_m(),
            speed_ms: s.run.speed_ms(),
            dt_s: s.run.dt_s,
            offsets_m: s.axle_offsets_of_m(cars),
        }
    }

    /// Position of wheelset `j` at step `n` (m).
    pub fn x(&self, j: usize, step: u64) -> f64 {
        self.x_front0_m + self.speed_ms * (step as f64 * self.dt_s) - self.offsets_m[j]
    }
}

/// A model behind the coupling master's advance/commit interface: holds the
/// committed state and the last prediction (one state per step of the window).
pub struct Participant<M: VehicleModel> {
    pub model: M,
    committed: M::State,
    pending: Vec<M::State>,
    /// States done with, whose storage the next advances reuse.
    spare: Vec<M::State>,
    response: Option<AffineResponse>,
    /// Accelerations of the last commit, until the master collects them.
    committed_cars: Option<Vec<Vec<CarAcceleration>>>,
    name: String,
}

impl<M: VehicleModel> Participant<M> {
    pub fn new(model: M, name: impl Into<String>) -> Self {
        let committed = model.initial_state();
        Participant {
            model,
            committed,
            pending: Vec::new(),
            spare: Vec::new(),
            response: None,
            committed_cars: None,
            name: name.into(),
        }
    }

    /// Offer this affine response to the master.
    pub fn with_response(mut self, response: AffineResponse) -> Self {
        self.response = Some(response);
        self
    }

    pub fn committed(&self) -> &M::State {
        &self.committed
    }

    fn fail(&self, e: VehicleError) -> ParticipantError {
        ParticipantError::model(&self.name, e.to_string())
    }

    /// The states of the window's steps from the committed one, into
    /// `pending` (the states it held go to the spares first).
    fn run(&mut self, forces: &[Vec<f64>]) -> Result<(), ParticipantError> {
        self.spare.append(&mut self.pending);
        for f in forces {
            let mut next = self.spare.pop().unwrap_or_else(|| self.committed.clone());
            let from = self.pending.last().unwrap_or(&self.committed);
            if let Err(e) = self.model.advance_into(from, f, &mut next) {
                return Err(self.fail(e));
            }
            self.pending.push(next);
        }
        Ok(())
    }
}

impl<M: VehicleModel> VehicleParticipant for Participant<M> {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn wheel_count(&self) -> usize {
        self.model.wheel_count()
    }
    fn car_count(&self) -> usize {
        self.model.car_count()
    }
    fn static_contact_forces(&self) -> Vec<f64> {
        self.model.static_contact_forces()
    }
    fn committed_wheels(&self) -> Vec<WheelState> {
        self.model.wheels(&self.committed)
    }
    fn response(&self) -> Option<AffineResponse> {
        self.response.clone()
    }
    fn begin_advance(
        &mut self,
        contact_forces_n: &[Vec<f64>],
    ) -> Result<Option<Vec<Vec<WheelState>>>, ParticipantError> {
        self.run(contact_forces_n)?;
        Ok(Some(
            self.pending.iter().map(|s| self.model.wheels(s)).collect(),
        ))
    }
    fn begin_commit(
        &mut self,
        final_forces_n: Option<&[Vec<f64>]>,
    ) -> Result<(), ParticipantError> {
        // With forces: the steps they cover, advanced from the committed
        // state under them (no prediction needed; one may reach beyond them:
        // the master's lookahead).
        if let Some(f) = final_forces_n {
            if f.is_empty() {
                return Err(self.fail(VehicleError::NothingToCommit));
            }
            self.run(f)?;
        }
        if self.pending.is_empty() {
            return Err(self.fail(VehicleError::NothingToCommit));
        }
        let cars = self
            .pending
            .iter()
            .map(|s| self.model.car_accelerations(s))
            .collect();
        // The last state becomes the committed one (moved, not copied); the
        // old committed state and the rest are spares.
        let last = self.pending.pop().expect("not empty");
        self.spare
            .push(std::mem::replace(&mut self.committed, last));
        self.spare.append(&mut self.pending);
        self.committed_cars = Some(cars);
        Ok(())
    }
    fn finish_commit(&mut self) -> Result<Vec<Vec<CarAcceleration>>, ParticipantError> {
        self.committed_cars
            .take()
            .ok_or_else(|| self.fail(VehicleError::NothingToCommit))
    }
}

/// The vehicle the scenario asks for, behind the participant interface.
pub fn build(s: &Scenario) -> Result<Box<dyn VehicleParticipant>, VehicleError> {
    build_cars(s, CarRange::all(s))
}

/// The scenario's vehicle model for the cars `cars` only. Cars are not
/// coupled to each other, so the train split by car gives the same bits.
pub fn build_cars(
    s: &Scenario,
    cars: CarRange,
) -> Result<Box<dyn VehicleParticipant>, VehicleError> {
    // Markov parameters over two coupling windows: the master's lookahead
    // solves a window with a prediction that began a window earlier.
    let lags = 2 * s.coupling.window_steps;
    Ok(match s.train.model {
        VehicleKind::Sks300 => {
            let train = Sks300Train::for_cars(s, cars)?;
            // A rubber suspension offers its equivalent linear car's response.
            let response = if s.train.suspension == Suspension::Linear {
                response_of(&train, lags, true)?
            } else {
                let mut lin = s.clone();
                lin.train.suspension = Suspension::Linear;
                response_of(&Sks300Train::for_cars(&lin, cars)?, lags, false)?
            };
            Box::new(Participant::new(train, "vehicle sks300").with_response(response))
        }
        VehicleKind::MovingForce => {
            let m = MovingForces::for_cars(s, cars);
            let response = response_of(&m, lags, true)?;
            Box::new(Participant::new(m, "vehicle moving-force").with_response(response))
        }
        VehicleKind::SprungMass => {
            let m = SprungMasses::for_cars(s, cars)?;
            let response = response_of(&m, lags, true)?;
            Box::new(Participant::new(m, "vehicle sprung-mass").with_response(response))
        }
    })
}

#[cfg(test)]
mod tests;

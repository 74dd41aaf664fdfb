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

use railcosim_coupling::{CarAcceleration, ParticipantError, VehicleParticipant, WheelState};
use railcosim_scenario::{CarRange, Scenario, VehicleKind};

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
    fn wheels(&self, state: &Self::State) -> Vec<WheelState>;
    fn car_accelerations(&self, state: &Self::State) -> Vec<CarAcceleration>;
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
/// committed state and the last prediction.
pub struct Participant<M: VehicleModel> {
    pub model: M,
    committed: M::State,
    pending: Option<M::State>,
    name: String,
}

impl<M: VehicleModel> Participant<M> {
    pub fn new(model: M, name: impl Into<String>) -> Self {
        let committed = model.initial_state();
        Participant {
            model,
            committed,
            pending: None,
            name: name.into(),
        }
    }

    pub fn committed(&self) -> &M::State {
        &self.committed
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
    fn advance(&mut self, contact_forces_n: &[f64]) -> Result<Vec<WheelState>, ParticipantError> {
        let next = self
            .model
            .advance(&self.committed, contact_forces_n)
            .map_err(|e| ParticipantError::new(&self.name, e.to_string()))?;
        let wheels = self.model.wheels(&next);
        self.pending = Some(next);
        Ok(wheels)
    }
    fn predicted_car_accelerations(&self) -> Vec<CarAcceleration> {
        self.pending
            .as_ref()
            .map(|p| self.model.car_accelerations(p))
            .unwrap_or_default()
    }
    fn commit(&mut self) -> Result<Vec<CarAcceleration>, ParticipantError> {
        let next = self.pending.take().ok_or_else(|| {
            ParticipantError::new(&self.name, VehicleError::NothingToCommit.to_string())
        })?;
        self.committed = next;
        Ok(self.model.car_accelerations(&self.committed))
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
    Ok(match s.train.model {
        VehicleKind::Sks300 => Box::new(Participant::new(
            Sks300Train::for_cars(s, cars)?,
            "vehicle sks300",
        )),
        VehicleKind::MovingForce => Box::new(Participant::new(
            MovingForces::for_cars(s, cars),
            "vehicle moving-force",
        )),
        VehicleKind::SprungMass => Box::new(Participant::new(
            SprungMasses::for_cars(s, cars)?,
            "vehicle sprung-mass",
        )),
    })
}

#[cfg(test)]
mod tests;

//! The co-simulation's two participant interfaces and the coupling master
//! that drives them. Nothing here knows about transport: the master calls
//! `advance`/`solve` and `commit` on whatever answers behind the traits, in
//! one process or across a bus.
//!
//! Sign convention (docs/model.md): vertical displacements positive
//! downward; a contact force is positive in compression, pushing the wheel up
//! and the rail down.

// Numerical kernels index vectors the way the equations do.
#![allow(clippy::needless_range_loop)]

mod master;
pub use master::{CouplingError, CouplingSettings, Master, RelaxationKind, StepReport};

/// State of one wheelset's contact point at the end of a step, as the vehicle
/// predicts it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WheelState {
    /// Position along the track (m), from the bridge entrance in the direction of travel.
    pub x_m: f64,
    /// Vertical displacement of the wheelset from its static equilibrium (m, down positive).
    pub w_m: f64,
    /// Vertical velocity (m/s, down positive).
    pub v_ms: f64,
    /// A moving-force model prescribes its contact force (N) instead of a displacement.
    pub prescribed_force_n: Option<f64>,
    /// The contact force this prediction was made with (N).
    pub assumed_force_n: f64,
    /// ∂w/∂F of this wheelset over the step (m/N; negative: more contact force
    /// lifts the wheel), or 0 when the model does not say. The track uses it
    /// to answer forces consistent with the wheel's own response, which makes
    /// the coupling converge in a few iterations; the converged answer does
    /// not depend on it.
    pub compliance_m_per_n: f64,
}

/// Vertical car-body accelerations of one car at a committed step (m/s², down positive).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CarAcceleration {
    /// At the body centre.
    pub centre_ms2: f64,
    /// Over the front bogie centre.
    pub front_ms2: f64,
    /// Over the rear bogie centre.
    pub rear_ms2: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParticipantError {
    #[error("{participant}: {message}")]
    Failed {
        participant: String,
        message: String,
    },
}

impl ParticipantError {
    pub fn new(participant: impl Into<String>, message: impl Into<String>) -> Self {
        ParticipantError::Failed {
            participant: participant.into(),
            message: message.into(),
        }
    }
}

/// A vehicle model as the coupling master sees it.
pub trait VehicleParticipant {
    /// Name used in error messages and logs.
    fn name(&self) -> String;
    fn wheel_count(&self) -> usize;
    fn car_count(&self) -> usize;
    /// Contact forces (N) at static equilibrium, one per wheelset.
    fn static_contact_forces(&self) -> Vec<f64>;
    /// Contact-point states of the committed step.
    fn committed_wheels(&self) -> Vec<WheelState>;
    /// Predict the contact-point states at step n+1 from the committed step n
    /// under `contact_forces_n` (one per wheelset). Does not commit: the same
    /// request always gives the same answer.
    fn advance(&mut self, contact_forces_n: &[f64]) -> Result<Vec<WheelState>, ParticipantError>;
    /// Start an advance and return without its answer when the answer comes
    /// from elsewhere (`None`), so the master can ask every vehicle before it
    /// waits for any: vehicles in several processes then compute at once.
    /// The default answers at once; the result is the same either way.
    fn begin_advance(
        &mut self,
        contact_forces_n: &[f64],
    ) -> Result<Option<Vec<WheelState>>, ParticipantError> {
        self.advance(contact_forces_n).map(Some)
    }
    /// The answer to the advance that `begin_advance` started with `None`.
    fn finish_advance(&mut self) -> Result<Vec<WheelState>, ParticipantError> {
        Err(ParticipantError::new(
            self.name(),
            "finish_advance without a pending advance",
        ))
    }
    /// Car-body accelerations of the last prediction (what `commit` will
    /// return); empty when there is none.
    fn predicted_car_accelerations(&self) -> Vec<CarAcceleration> {
        Vec::new()
    }
    /// Make the last prediction the committed state; returns the car-body
    /// accelerations of the new step.
    fn commit(&mut self) -> Result<Vec<CarAcceleration>, ParticipantError>;
}

/// What the track-bridge side reports at a committed step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrackReport {
    /// Bridge midspan deflection (m, down positive).
    pub midspan_deflection_m: f64,
    /// Bridge midspan acceleration (m/s², down positive).
    pub midspan_acc_ms2: f64,
    /// Irregularity under the leading wheelset (m).
    pub irregularity_front_m: f64,
    /// Wheelsets out of contact at this step.
    pub wheels_out_of_contact: usize,
}

/// The track-bridge subsystem as the coupling master sees it.
pub trait TrackParticipant {
    fn name(&self) -> String;
    /// Contact forces (N) at step n+1 when the wheels are at `wheels`; does not commit.
    fn solve(&mut self, wheels: &[WheelState]) -> Result<Vec<f64>, ParticipantError>;
    /// Make the last solve the committed state.
    fn commit(&mut self) -> Result<TrackReport, ParticipantError>;
}

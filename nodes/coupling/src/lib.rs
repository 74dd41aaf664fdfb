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
pub use master::{
    CouplingError, CouplingSettings, CouplingState, Master, RelaxationKind, StepReport,
};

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
    /// lifts the wheel), or 0. The master sets it from the vehicle's affine
    /// response (lag 0, diagonal): the track answers forces consistent with
    /// the wheel's own response; the converged answer does not depend on it.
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

/// What went wrong with a participant. The variant decides what a run does
/// next: a node that went away or went silent may be restarted from a
/// checkpoint ([`ParticipantError::node_lost`]); a model's error or a wrong
/// answer would recur. Each names the participant once, and the step it was
/// at where the participant knows it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParticipantError {
    /// Its node went away: its liveliness token was deleted (it died, or
    /// the bus dropped its link).
    #[error("{participant}: lost (its liveliness token went away) at {at}")]
    Lost { participant: String, at: String },
    /// No answer within the step timeout: its node hangs or its link is gone.
    #[error("{participant}: no answer to {at} within {timeout_s} s{}", last_refusal.as_ref().map(|r| format!(" (last refused message: {r})")).unwrap_or_default())]
    NoAnswer {
        participant: String,
        at: String,
        timeout_s: f64,
        /// The last message of it that was refused while waiting, if any.
        last_refusal: Option<String>,
    },
    /// It answered, but wrongly (a count that does not fit, a non-finite
    /// value): the model is wrong, asking again will not help.
    #[error("{participant}: answered {at} wrongly: {why}")]
    WrongAnswer {
        participant: String,
        at: String,
        why: String,
    },
    /// The model itself failed (a solve that diverged, a state it refuses).
    #[error("{participant}: {message}")]
    Model {
        participant: String,
        message: String,
    },
    /// The transport under a remote participant failed.
    #[error("{participant}: transport: {message}")]
    Transport {
        participant: String,
        message: String,
    },
    /// Called out of the advance/commit order (a bug in the caller).
    #[error("{participant}: called out of order: {message}")]
    OutOfOrder {
        participant: String,
        message: String,
    },
}

impl ParticipantError {
    /// The model's own failure.
    pub fn model(participant: impl Into<String>, message: impl Into<String>) -> Self {
        ParticipantError::Model {
            participant: participant.into(),
            message: message.into(),
        }
    }

    /// A call out of the advance/commit order.
    pub fn out_of_order(participant: impl Into<String>, message: impl Into<String>) -> Self {
        ParticipantError::OutOfOrder {
            participant: participant.into(),
            message: message.into(),
        }
    }

    /// The participant as the error names it.
    pub fn participant(&self) -> &str {
        match self {
            ParticipantError::Lost { participant, .. }
            | ParticipantError::NoAnswer { participant, .. }
            | ParticipantError::WrongAnswer { participant, .. }
            | ParticipantError::Model { participant, .. }
            | ParticipantError::Transport { participant, .. }
            | ParticipantError::OutOfOrder { participant, .. } => participant,
        }
    }

    /// Its node died or hung (lost, or silent past the timeout): a new
    /// instance brought to a checkpoint may go on. Every other variant
    /// would happen again.
    pub fn node_lost(&self) -> bool {
        matches!(
            self,
            ParticipantError::Lost { .. } | ParticipantError::NoAnswer { .. }
        )
    }
}

/// One group of wheelsets whose displacements respond to each other's
/// contact forces (one car: its bogies couple its four wheelsets); groups
/// do not respond to each other.
#[derive(Debug, Clone, PartialEq)]
pub struct ResponseBlock {
    /// First wheelset of the group, counted within the vehicle.
    pub first: usize,
    pub wheels: usize,
    /// Markov parameters, lag-major then row-major: entry
    /// `[l][r][c]` (at `l·w² + r·w + c`) is ∂w_{n+l}[r] / ∂F_n[c] (m/N; the
    /// displacement of wheelset r, l steps after a change of the contact force
    /// of wheelset c; negative on the diagonal at lag 0: more force lifts).
    pub compliance_m_per_n: Vec<f64>,
}

/// How a vehicle's wheelset displacements respond to changes of its contact
/// forces over a coupling window: w(F) = w(F⁰) + Σ H_l (F − F⁰) shifted by l
/// steps. With it the master converges the contact against this response
/// locally, and needs one exchange per window from a vehicle whose response
/// is `exact`.
#[derive(Debug, Clone, PartialEq)]
pub struct AffineResponse {
    /// The vehicle's steps are exactly linear in its contact forces (up to
    /// rounding): the master commits under the forces it converged, without
    /// asking again. Otherwise the response preconditions the iteration.
    pub exact: bool,
    /// Lags given (H_0 … H_{lags−1}): at least the window's steps for an exact response.
    pub lags: usize,
    /// Groups covering some or all wheelsets; a wheelset in none does not
    /// respond (a prescribed force).
    pub blocks: Vec<ResponseBlock>,
}

impl AffineResponse {
    /// H_l[r][c] of `block`.
    pub fn at(&self, block: &ResponseBlock, lag: usize, r: usize, c: usize) -> f64 {
        let w = block.wheels;
        block.compliance_m_per_n[lag * w * w + r * w + c]
    }

    /// Check that every block lies within `wheels` wheelsets, has `lags`
    /// matrices and finite entries.
    pub fn check(&self, wheels: usize) -> Result<(), String> {
        let mut next = 0;
        for (i, b) in self.blocks.iter().enumerate() {
            if b.first < next || b.first + b.wheels > wheels || b.wheels == 0 {
                return Err(format!(
                    "response block {i} (wheelsets {}..{}) overlaps another or lies outside the {wheels} wheelsets",
                    b.first,
                    b.first + b.wheels
                ));
            }
            next = b.first + b.wheels;
            let want = self.lags * b.wheels * b.wheels;
            if b.compliance_m_per_n.len() != want {
                return Err(format!(
                    "response block {i} has {} entries, expected lags × wheels² = {want}",
                    b.compliance_m_per_n.len()
                ));
            }
            if let Some(x) = b.compliance_m_per_n.iter().position(|x| !x.is_finite()) {
                return Err(format!("response block {i}: entry {x} is not finite"));
            }
        }
        if self.lags == 0 && !self.blocks.is_empty() {
            return Err("a response with blocks needs at least one lag".into());
        }
        Ok(())
    }
}

/// Steps between two checkpoints of a run checkpointed every `every` steps
/// in coupling windows of `window_steps` (`every` rounded up to whole
/// windows; 0: none). A segment's first step is where a resumed run starts.
pub fn checkpoint_span(every: u64, window_steps: usize) -> u64 {
    let k = window_steps.max(1) as u64;
    every.div_ceil(k) * k
}

/// A vehicle model as the coupling master sees it. A window of K steps is
/// one exchange: `begin_advance` predicts steps n+1 … n+K from the committed
/// step n under K force vectors; `begin_commit` makes a window committed.
/// The `begin_`/`finish_` pairs let the master ask every vehicle before it
/// waits for any (vehicles in several processes compute at once) and send a
/// commit and the next window's advance before waiting for either answer.
pub trait VehicleParticipant {
    /// Name used in error messages and logs.
    fn name(&self) -> String;
    fn wheel_count(&self) -> usize;
    fn car_count(&self) -> usize;
    /// Contact forces (N) at static equilibrium, one per wheelset.
    fn static_contact_forces(&self) -> Vec<f64>;
    /// Contact-point states of the committed step.
    fn committed_wheels(&self) -> Vec<WheelState>;
    /// The vehicle's affine response, if it offers one (asked once).
    fn response(&self) -> Option<AffineResponse> {
        None
    }
    /// Start predicting steps n+1 … n+K from the committed step n, under
    /// `contact_forces_n[k]` at step n+1+k (one per wheelset). Does not
    /// commit: the same request always gives the same answer. `Some` when the
    /// answer is at hand, `None` when it comes from elsewhere.
    fn begin_advance(
        &mut self,
        contact_forces_n: &[Vec<f64>],
    ) -> Result<Option<Vec<Vec<WheelState>>>, ParticipantError>;
    /// The answer to the advance that `begin_advance` started with `None`.
    fn finish_advance(&mut self) -> Result<Vec<Vec<WheelState>>, ParticipantError> {
        Err(ParticipantError::out_of_order(
            self.name(),
            "finish_advance without a pending advance",
        ))
    }
    /// Both halves at once.
    fn advance(
        &mut self,
        contact_forces_n: &[Vec<f64>],
    ) -> Result<Vec<Vec<WheelState>>, ParticipantError> {
        match self.begin_advance(contact_forces_n)? {
            Some(w) => Ok(w),
            None => self.finish_advance(),
        }
    }
    /// Commit the last prediction's window; with `final_forces_n` (an exact
    /// affine response), first advance the window again under those forces,
    /// which the master converged against the response.
    fn begin_commit(&mut self, final_forces_n: Option<&[Vec<f64>]>)
        -> Result<(), ParticipantError>;
    /// Car-body accelerations of every step the last commit committed.
    fn finish_commit(&mut self) -> Result<Vec<Vec<CarAcceleration>>, ParticipantError>;
    /// A vehicle coupled explicitly (stepped once per window, under the
    /// forces of the first advance): the largest relative difference so far
    /// between those forces and the ones the window converged to. None: the
    /// vehicle is coupled implicitly, as every model of ours is.
    fn explicit_residual(&self) -> Option<f64> {
        None
    }
}

/// The part of [`VehicleParticipant`] that a wrapper (a recorder, a timer)
/// passes unchanged to the vehicle in its field `$inner`: who it is, its
/// wheels and cars, its static loads, its committed state and its response.
/// Used inside the wrapper's `impl VehicleParticipant`.
#[macro_export]
macro_rules! delegate_vehicle_description {
    ($inner:ident) => {
        fn name(&self) -> String {
            self.$inner.name()
        }
        fn wheel_count(&self) -> usize {
            self.$inner.wheel_count()
        }
        fn car_count(&self) -> usize {
            self.$inner.car_count()
        }
        fn static_contact_forces(&self) -> Vec<f64> {
            self.$inner.static_contact_forces()
        }
        fn committed_wheels(&self) -> Vec<$crate::WheelState> {
            self.$inner.committed_wheels()
        }
        fn response(&self) -> Option<$crate::AffineResponse> {
            self.$inner.response()
        }
        fn explicit_residual(&self) -> Option<f64> {
            self.$inner.explicit_residual()
        }
    };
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
    /// Remember the committed state: a coupling window starts here.
    fn mark(&mut self);
    /// Back to the marked state (a window is iterated again). Nothing
    /// changes when no step was committed since the mark.
    fn rewind(&mut self);
}

#[cfg(test)]
mod tests;

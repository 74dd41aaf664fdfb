//! Serial-implicit Dirichlet-Neumann coupling (what preCICE calls
//! serial-implicit): per step, the vehicle advances under the current contact
//! forces, the track answers new forces for those wheel states, and the
//! forces are relaxed until their relative change is below a tolerance.

use crate::{
    CarAcceleration, ParticipantError, TrackParticipant, TrackReport, VehicleParticipant,
    WheelState,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RelaxationKind {
    Constant,
    Aitken,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CouplingSettings {
    /// At most this many iterations per step; 1 is the explicit staggered scheme.
    pub max_iterations: usize,
    /// Converged when ‖F̃ − F‖₂ / ‖F̃‖₂ is below this.
    pub tolerance: f64,
    pub relaxation: RelaxationKind,
    /// Constant factor, or Aitken's starting factor.
    pub relaxation_factor: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CouplingError {
    #[error("step {step}, iteration {iteration}: {source}")]
    Participant {
        step: u64,
        iteration: usize,
        source: ParticipantError,
    },
    #[error("step {step}: {what} returned {got} values, expected {expected}")]
    Shape {
        step: u64,
        what: String,
        got: usize,
        expected: usize,
    },
    #[error("step {step}, iteration {iteration}: non-finite contact force at wheel {wheel}")]
    NonFinite {
        step: u64,
        iteration: usize,
        wheel: usize,
    },
}

/// What one coupled step did.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// Step index reached (1 after the first step).
    pub step: u64,
    pub iterations: usize,
    /// Final relative residual of the contact forces.
    pub residual: f64,
    pub converged: bool,
    /// Converged contact forces (N), one per wheelset over all vehicles.
    pub contact_forces_n: Vec<f64>,
    /// Wheel states the vehicles committed.
    pub wheels: Vec<WheelState>,
    /// Car-body accelerations, all cars of all vehicles in train order.
    pub cars: Vec<CarAcceleration>,
    pub track: TrackReport,
}

/// The coupling master: owns the participants and the committed contact forces.
pub struct Master<T: TrackParticipant> {
    pub track: T,
    pub vehicles: Vec<Box<dyn VehicleParticipant>>,
    pub settings: CouplingSettings,
    forces: Vec<f64>,
    /// Forces of the step before `forces`, for the predictor.
    previous: Option<Vec<f64>>,
    step: u64,
}

impl<T: TrackParticipant> Master<T> {
    /// `initial_forces_n`: contact forces of the committed step 0 (one per
    /// wheelset of all vehicles, in order).
    pub fn new(
        track: T,
        vehicles: Vec<Box<dyn VehicleParticipant>>,
        settings: CouplingSettings,
        initial_forces_n: Vec<f64>,
    ) -> Self {
        Master {
            track,
            vehicles,
            settings,
            forces: initial_forces_n,
            previous: None,
            step: 0,
        }
    }

    pub fn step_index(&self) -> u64 {
        self.step
    }

    pub fn forces(&self) -> &[f64] {
        &self.forces
    }

    fn advance_all(
        &mut self,
        forces: &[f64],
        iteration: usize,
    ) -> Result<Vec<WheelState>, CouplingError> {
        let step = self.step + 1;
        let err = |source| CouplingError::Participant {
            step,
            iteration,
            source,
        };
        // Ask every vehicle first, then collect: remote vehicles work in parallel.
        let mut answers = Vec::with_capacity(self.vehicles.len());
        let mut off = 0;
        for v in self.vehicles.iter_mut() {
            let n = v.wheel_count();
            let part = forces.get(off..off + n).ok_or(CouplingError::Shape {
                step,
                what: "the vehicles".into(),
                got: forces.len(),
                expected: off + n,
            })?;
            answers.push(v.begin_advance(part).map_err(err)?);
            off += n;
        }
        let mut wheels = Vec::with_capacity(forces.len());
        for (v, a) in self.vehicles.iter_mut().zip(answers) {
            let n = v.wheel_count();
            let w = match a {
                Some(w) => w,
                None => v.finish_advance().map_err(err)?,
            };
            if w.len() != n {
                return Err(CouplingError::Shape {
                    step,
                    what: format!("vehicle {}", v.name()),
                    got: w.len(),
                    expected: n,
                });
            }
            wheels.extend(w);
        }
        Ok(wheels)
    }

    /// Advance the coupled system by one step and commit it.
    pub fn step(&mut self) -> Result<StepReport, CouplingError> {
        let step = self.step + 1;
        let s = self.settings;
        let n = self.forces.len();
        // First guess: linear extrapolation of the last two steps' forces
        // (implicit coupling only; the explicit scheme uses the last forces).
        let mut f = match (&self.previous, s.max_iterations > 1) {
            (Some(p), true) => self
                .forces
                .iter()
                .zip(p)
                .map(|(a, b)| 2.0 * a - b)
                .collect(),
            _ => self.forces.clone(),
        };
        let mut prev_r: Option<Vec<f64>> = None;
        let mut omega = s.relaxation_factor;
        let mut iterations = 0;
        let mut residual;
        let mut wheels;
        let mut f_track;
        loop {
            iterations += 1;
            wheels = self.advance_all(&f, iterations)?;
            let f_new = self
                .track
                .solve(&wheels)
                .map_err(|source| CouplingError::Participant {
                    step,
                    iteration: iterations,
                    source,
                })?;
            if f_new.len() != n {
                return Err(CouplingError::Shape {
                    step,
                    what: format!("track {}", self.track.name()),
                    got: f_new.len(),
                    expected: n,
                });
            }
            if let Some(wheel) = f_new.iter().position(|x| !x.is_finite()) {
                return Err(CouplingError::NonFinite {
                    step,
                    iteration: iterations,
                    wheel,
                });
            }
            f_track = f_new;
            let f_new = &f_track;
            let r: Vec<f64> = f_new.iter().zip(&f).map(|(a, b)| a - b).collect();
            let norm_r = r.iter().map(|x| x * x).sum::<f64>().sqrt();
            let norm_f = f_new.iter().map(|x| x * x).sum::<f64>().sqrt();
            residual = if norm_f > 0.0 {
                norm_r / norm_f
            } else {
                norm_r
            };
            tracing::trace!(
                step,
                iteration = iterations,
                residual,
                omega,
                "coupling iteration"
            );
            if residual <= s.tolerance || iterations >= s.max_iterations {
                break;
            }
            if s.relaxation == RelaxationKind::Aitken {
                if let Some(pr) = &prev_r {
                    let mut num = 0.0;
                    let mut den = 0.0;
                    for i in 0..n {
                        let d = r[i] - pr[i];
                        num += pr[i] * d;
                        den += d * d;
                    }
                    if den > 0.0 {
                        omega = -omega * num / den;
                    }
                }
            }
            for i in 0..n {
                f[i] += omega * r[i];
            }
            prev_r = Some(r);
        }
        // Commit: the vehicle's last prediction (made under `f`) and the
        // track's last solve (made for those wheels).
        let mut cars = Vec::new();
        for v in self.vehicles.iter_mut() {
            let c = v.commit().map_err(|source| CouplingError::Participant {
                step,
                iteration: iterations,
                source,
            })?;
            if c.len() != v.car_count() {
                return Err(CouplingError::Shape {
                    step,
                    what: format!("the commit of {}", v.name()),
                    got: c.len(),
                    expected: v.car_count(),
                });
            }
            cars.extend(c);
        }
        let track = self
            .track
            .commit()
            .map_err(|source| CouplingError::Participant {
                step,
                iteration: iterations,
                source,
            })?;
        // The next step starts from the track's last answer: for
        // max_iterations = 1 this is the explicit staggered scheme, and when
        // converged it equals the forces the vehicle was advanced with.
        let forces = f_track;
        self.previous = Some(std::mem::replace(&mut self.forces, forces.clone()));
        self.step = step;
        Ok(StepReport {
            step,
            iterations,
            residual,
            converged: residual <= s.tolerance,
            contact_forces_n: forces,
            wheels,
            cars,
            track,
        })
    }
}

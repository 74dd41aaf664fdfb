//! Serial-implicit Dirichlet-Neumann coupling over windows of K steps (a
//! waveform iteration; K = 1 is per-step coupling). Per window, the vehicles
//! advance K steps under a force trajectory (one exchange); the track then
//! solves the window's steps one after the other against the vehicles'
//! affine response — the wheels' free trajectory plus their compliance to
//! force changes, lagged over the window and coupled within a car — so the
//! contact converges with the track locally, without the network. A vehicle
//! whose response is exact commits under those forces: one exchange per
//! window. Otherwise (a nonlinear vehicle; the response is its equivalent
//! linear one) the window is exchanged again under the forces the track
//! answered until they change by less than the tolerance — with no response
//! at all, relaxed (constant or Aitken) as in preCICE's serial-implicit
//! coupling.

mod block;
mod segments;
use block::Block;

use crate::{
    AffineResponse, CarAcceleration, ParticipantError, TrackParticipant, TrackReport,
    VehicleParticipant, WheelState,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RelaxationKind {
    Constant,
    Aitken,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CouplingSettings {
    /// At most this many exchanges per window (and track solves per step
    /// against the response); 1 is the explicit staggered scheme.
    pub max_iterations: usize,
    /// Converged when ‖F̃ − F‖₂ / ‖F̃‖₂ is below this.
    pub tolerance: f64,
    pub relaxation: RelaxationKind,
    /// Constant factor, or Aitken's starting factor.
    pub relaxation_factor: f64,
    /// Steps per coupling window (K ≥ 1).
    pub window_steps: usize,
    /// Use the vehicles' affine responses (coupling.wheel_compliance).
    pub use_response: bool,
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
    #[error("{vehicle}: its affine response is unusable: {reason}")]
    Response { vehicle: String, reason: String },
}

impl CouplingError {
    /// The participant whose failure it is, where it is one.
    pub fn participant(&self) -> Option<&ParticipantError> {
        match self {
            CouplingError::Participant { source, .. } => Some(source),
            _ => None,
        }
    }

    /// The step it happened at, where known.
    pub fn step(&self) -> Option<u64> {
        match self {
            CouplingError::Participant { step, .. }
            | CouplingError::Shape { step, .. }
            | CouplingError::NonFinite { step, .. } => Some(*step),
            CouplingError::Response { .. } => None,
        }
    }
}

/// What one coupled step did.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// Step index reached (1 after the first step).
    pub step: u64,
    /// Track solves this step took (coupling iterations of the contact).
    pub iterations: usize,
    /// Exchanges with the vehicles (network round trips when they are
    /// remote) of the window this step opens; 0 on the window's other steps.
    pub exchanges: usize,
    /// Final relative residual of the contact forces.
    pub residual: f64,
    pub converged: bool,
    /// Converged contact forces (N), one per wheelset over all vehicles.
    pub contact_forces_n: Vec<f64>,
    /// Wheel states the track was solved for.
    pub wheels: Vec<WheelState>,
    /// Car-body accelerations, all cars of all vehicles in train order.
    pub cars: Vec<CarAcceleration>,
    pub track: TrackReport,
}

/// The coupling master's state between two checkpointed segments.
#[derive(Debug, Clone, PartialEq)]
pub struct CouplingState {
    /// Steps committed.
    pub step: u64,
    /// Contact forces of the last committed step (N), every wheelset.
    pub forces_n: Vec<f64>,
    /// Of the step before it, for the predictor.
    pub previous_forces_n: Option<Vec<f64>>,
}

/// A window committed in the track, waiting for the vehicles' accelerations.
struct Committed {
    first: u64,
    forces: Vec<Vec<f64>>,
    wheels: Vec<Vec<WheelState>>,
    track: Vec<TrackReport>,
    solves: Vec<usize>,
    exchanges: usize,
    residual: f64,
    tolerance: f64,
}

/// How far an exact response's prediction may be from the vehicle's answer,
/// relative to the magnitudes both were computed from: |w| before and after
/// and Σ_l Σ_c |H_l[r][c]|·(|F| + |F⁰|), the lag terms in full forces (the
/// vehicle integrates the full forces; the response's sum cancels terms of
/// that size). Measured on the default crossing (10 SKS300 cars, 9 450
/// steps): at most 1.3e-11 of it at K = 50, 1.4e-12 at K = 200, 2.8e-13 for
/// sprung masses at K = 50; relative to the wheel's own displacement (the
/// old scale, which passes through zero) the same rounding was 4e-9 and
/// stopped the run. 1e-9 leaves a factor 75, and still catches a response a
/// millionth off (`a_response_a_millionth_off_is_refused`).
const EXACT_TOLERANCE: f64 = 1e-9;

/// The coupling master: owns the participants and the committed contact forces.
pub struct Master<T: TrackParticipant> {
    pub track: T,
    pub vehicles: Vec<Box<dyn VehicleParticipant>>,
    pub settings: CouplingSettings,
    blocks: Vec<Block>,
    /// Every vehicle's response is exact (lags: the fewest any gives).
    exact: Option<usize>,
    /// Some block couples wheelsets at lag 0: the track's per-wheel
    /// compliance leaves a remainder that the master iterates.
    coupled: bool,
    forces: Vec<f64>,
    /// Forces of the step before `forces`, for the predictor.
    previous: Option<Vec<f64>>,
    step: u64,
    /// The next window's advance, sent before the last commit's answer.
    in_flight: Option<Vec<Vec<f64>>>,
    answers: Vec<Option<Vec<Vec<WheelState>>>>,
}

fn relative(a: &[f64], b: &[f64]) -> f64 {
    let norm_r = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt();
    let norm_f = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    if norm_f > 0.0 {
        norm_r / norm_f
    } else {
        norm_r
    }
}

impl<T: TrackParticipant> Master<T> {
    /// `initial_forces_n`: contact forces of the committed step 0 (one per
    /// wheelset of all vehicles, in order).
    pub fn new(
        track: T,
        vehicles: Vec<Box<dyn VehicleParticipant>>,
        settings: CouplingSettings,
        initial_forces_n: Vec<f64>,
    ) -> Result<Self, CouplingError> {
        let mut blocks = Vec::new();
        let mut exact = Some(usize::MAX);
        let mut off = 0;
        for v in &vehicles {
            let response: Option<AffineResponse> = v.response().filter(|_| settings.use_response);
            match response {
                Some(r) => {
                    r.check(v.wheel_count())
                        .map_err(|reason| CouplingError::Response {
                            vehicle: v.name(),
                            reason,
                        })?;
                    exact = match (exact, r.exact) {
                        (Some(l), true) if r.blocks.is_empty() => Some(l),
                        (Some(l), true) => Some(l.min(r.lags)),
                        _ => None,
                    };
                    for b in r.blocks {
                        blocks.push(Block {
                            first: off + b.first,
                            wheels: b.wheels,
                            lags: r.lags,
                            h: b.compliance_m_per_n,
                        });
                    }
                }
                None => exact = None,
            }
            off += v.wheel_count();
        }
        let coupled = blocks
            .iter()
            .any(|b| (0..b.wheels).any(|r| (0..b.wheels).any(|c| r != c && b.h(0, r, c) != 0.0)));
        let answers = vehicles.iter().map(|_| None).collect();
        Ok(Master {
            track,
            vehicles,
            settings: CouplingSettings {
                window_steps: settings.window_steps.max(1),
                ..settings
            },
            blocks,
            exact,
            coupled,
            forces: initial_forces_n,
            previous: None,
            step: 0,
            in_flight: None,
            answers,
        })
    }

    pub fn step_index(&self) -> u64 {
        self.step
    }

    pub fn forces(&self) -> &[f64] {
        &self.forces
    }

    /// First guess for the next `k` steps: linear extrapolation of the last
    /// two steps' forces (implicit coupling only; the explicit scheme holds
    /// the last forces).
    fn predict(&self, k: usize) -> Vec<Vec<f64>> {
        (1..=k)
            .map(
                |i| match (&self.previous, self.settings.max_iterations > 1) {
                    (Some(p), true) => self
                        .forces
                        .iter()
                        .zip(p)
                        .map(|(a, b)| a + i as f64 * (a - b))
                        .collect(),
                    _ => self.forces.clone(),
                },
            )
            .collect()
    }

    fn err(&self, iteration: usize) -> impl Fn(ParticipantError) -> CouplingError {
        let step = self.step + 1;
        move |source| CouplingError::Participant {
            step,
            iteration,
            source,
        }
    }

    /// Ask every vehicle for the window under `forces` (K × all wheelsets).
    fn begin_all(&mut self, forces: &[Vec<f64>], iteration: usize) -> Result<(), CouplingError> {
        let err = self.err(iteration);
        let mut off = 0;
        for (v, answer) in self.vehicles.iter_mut().zip(self.answers.iter_mut()) {
            let n = v.wheel_count();
            let part: Vec<Vec<f64>> = forces.iter().map(|f| f[off..off + n].to_vec()).collect();
            *answer = v.begin_advance(&part).map_err(&err)?;
            off += n;
        }
        Ok(())
    }

    /// Collect the answers: K × all wheelsets.
    fn finish_all(
        &mut self,
        k: usize,
        iteration: usize,
    ) -> Result<Vec<Vec<WheelState>>, CouplingError> {
        let err = self.err(iteration);
        let step = self.step + 1;
        let mut wheels: Vec<Vec<WheelState>> = vec![Vec::new(); k];
        for (v, answer) in self.vehicles.iter_mut().zip(self.answers.iter_mut()) {
            let w = match answer.take() {
                Some(w) => w,
                None => v.finish_advance().map_err(&err)?,
            };
            let n = v.wheel_count();
            if w.len() != k || w.iter().any(|s| s.len() != n) {
                return Err(CouplingError::Shape {
                    step,
                    what: format!("vehicle {}", v.name()),
                    got: w.iter().map(Vec::len).sum(),
                    expected: k * n,
                });
            }
            for (all, mine) in wheels.iter_mut().zip(w) {
                all.extend(mine);
            }
        }
        Ok(wheels)
    }

    /// Solve the window's steps for the vehicles' answer `free` (made under
    /// `f`) against their response; commits all but the last step in the
    /// track. Returns the forces, the wheels solved for, the reports of the
    /// committed steps and the contact's residual against the response.
    #[allow(clippy::type_complexity)]
    #[allow(clippy::too_many_arguments)]
    fn pass(
        &mut self,
        f: &[Vec<f64>],
        free: &[Vec<WheelState>],
        prefix: &[Vec<f64>],
        k: usize,
        solves: &mut [usize],
        iteration: usize,
    ) -> Result<(Vec<Vec<f64>>, Vec<Vec<WheelState>>, Vec<TrackReport>, f64), CouplingError> {
        let s = self.settings;
        let p = prefix.len();
        // The answer's first `p` steps are committed already, under `prefix`:
        // their differences from `f` enter through the lags.
        let mut ft: Vec<Vec<f64>> = prefix.to_vec();
        let mut used = Vec::with_capacity(k);
        let mut reports = Vec::with_capacity(k);
        let mut residual: f64 = 0.0;
        // Each block's shifts (its wheelsets'), one block at a time.
        let mut shift = vec![0.0; self.blocks.iter().map(|b| b.wheels).max().unwrap_or(0)];
        for i in p..p + k {
            let step = self.step + 1 + (i - p) as u64;
            let mut base = free[i].clone();
            for w in base.iter_mut() {
                w.compliance_m_per_n = 0.0;
            }
            for b in &self.blocks {
                b.shifts(i, 1..=i, false, |m| &ft[m], f, &mut shift);
                for r in 0..b.wheels {
                    let w = &mut base[b.first + r];
                    w.w_m += shift[r];
                    w.compliance_m_per_n = b.h(0, r, r);
                    w.assumed_force_n = f[i][b.first + r];
                }
            }
            // The lag-0 coupling is evaluated at a guess of this step's
            // forces: extrapolated from the window's solved steps.
            let mut guess: Vec<f64> = match i {
                0 => f[0].clone(),
                1 => (0..f[1].len())
                    .map(|j| ft[0][j] + f[1][j] - f[0][j])
                    .collect(),
                _ => (0..f[i].len())
                    .map(|j| 2.0 * ft[i - 1][j] - ft[i - 2][j])
                    .collect(),
            };
            let mut wheels;
            let mut inner = 0;
            loop {
                inner += 1;
                wheels = base.clone();
                if self.coupled {
                    for b in &self.blocks {
                        b.shifts(i, 0..=0, true, |_| &guess, f, &mut shift);
                        for r in 0..b.wheels {
                            wheels[b.first + r].w_m += shift[r];
                        }
                    }
                }
                let answer =
                    self.track
                        .solve(&wheels)
                        .map_err(|source| CouplingError::Participant {
                            step,
                            iteration,
                            source,
                        })?;
                solves[i - p] += 1;
                if answer.len() != guess.len() {
                    return Err(CouplingError::Shape {
                        step,
                        what: format!("track {}", self.track.name()),
                        got: answer.len(),
                        expected: guess.len(),
                    });
                }
                if let Some(wheel) = answer.iter().position(|x| !x.is_finite()) {
                    return Err(CouplingError::NonFinite {
                        step,
                        iteration,
                        wheel,
                    });
                }
                let change = relative(&answer, &guess);
                guess = answer;
                if !self.coupled || change <= s.tolerance || inner >= s.max_iterations {
                    if self.coupled {
                        residual = residual.max(change);
                    }
                    break;
                }
            }
            ft.push(guess);
            used.push(wheels);
            if i + 1 < p + k {
                reports.push(
                    self.track
                        .commit()
                        .map_err(|source| CouplingError::Participant {
                            step,
                            iteration,
                            source,
                        })?,
                );
            }
        }
        Ok((ft.split_off(p), used, reports, residual))
    }

    /// Commit the track's last solve (step `last`).
    fn commit_track(&mut self, last: u64, exchanges: usize) -> Result<TrackReport, CouplingError> {
        self.track
            .commit()
            .map_err(|source| CouplingError::Participant {
                step: last,
                iteration: exchanges,
                source,
            })
    }

    /// Send every vehicle its commit: under the converged forces `ft` (its
    /// share of them) when given, else of its last prediction.
    fn begin_commit_all(
        &mut self,
        ft: &[Vec<f64>],
        exact: bool,
        exchanges: usize,
    ) -> Result<(), CouplingError> {
        let err = self.err(exchanges);
        let mut off = 0;
        for v in self.vehicles.iter_mut() {
            let n = v.wheel_count();
            let mine: Vec<Vec<f64>> = ft.iter().map(|x| x[off..off + n].to_vec()).collect();
            v.begin_commit(exact.then_some(&mine[..])).map_err(&err)?;
            off += n;
        }
        Ok(())
    }

    /// The car-body accelerations of the `k` steps from `first` the vehicles committed last.
    fn finish_commit_all(
        &mut self,
        first: u64,
        k: usize,
        exchanges: usize,
    ) -> Result<Vec<Vec<CarAcceleration>>, CouplingError> {
        let err = self.err(exchanges);
        let mut cars: Vec<Vec<CarAcceleration>> = vec![Vec::new(); k];
        for v in self.vehicles.iter_mut() {
            let c = v.finish_commit().map_err(&err)?;
            if c.len() != k || c.iter().any(|x| x.len() != v.car_count()) {
                return Err(CouplingError::Shape {
                    step: first,
                    what: format!("the commit of {}", v.name()),
                    got: c.iter().map(Vec::len).sum(),
                    expected: k * v.car_count(),
                });
            }
            for (all, mine) in cars.iter_mut().zip(c) {
                all.extend(mine);
            }
        }
        Ok(cars)
    }

    /// The committed window's forces become the predictor's history.
    fn committed(&mut self, ft: &[Vec<f64>]) {
        let k = ft.len();
        self.previous = Some(if k >= 2 {
            ft[k - 2].clone()
        } else {
            self.forces.clone()
        });
        self.forces = ft[k - 1].clone();
        self.step += k as u64;
    }

    /// The reports of a committed window.
    fn reports(window: Committed, cars: Vec<Vec<CarAcceleration>>) -> Vec<StepReport> {
        let converged = window.residual <= window.tolerance;
        window
            .forces
            .into_iter()
            .zip(window.wheels)
            .zip(cars)
            .zip(window.track)
            .enumerate()
            .map(|(i, (((forces, wheels), cars), track))| StepReport {
                step: window.first + i as u64,
                iterations: window.solves[i],
                exchanges: if i == 0 { window.exchanges } else { 0 },
                residual: window.residual,
                converged,
                contact_forces_n: forces,
                wheels,
                cars,
                track,
            })
            .collect()
    }

    /// Couple the next `k` steps (one window) and commit them; `next`: the
    /// steps of the window after this one (0 at the end of the run), whose
    /// advance goes out with this window's commit.
    fn window(&mut self, k: usize, next: usize) -> Result<Vec<StepReport>, CouplingError> {
        let k = k.max(1);
        let s = self.settings;
        let first = self.step + 1;
        // One exchange suffices when every response is exact over the window.
        let exact = self.exact.is_some_and(|l| self.blocks.is_empty() || l >= k);
        let mut f = match self.in_flight.take() {
            Some(f) if f.len() == k => f,
            _ => {
                let f = self.predict(k);
                self.begin_all(&f, 1)?;
                f
            }
        };
        // Only a window of several steps that may be iterated is ever
        // rewound (the mark copies the track's state).
        if !exact && k > 1 {
            self.track.mark();
        }
        let mut solves = vec![0usize; k];
        let mut exchanges = 0;
        let mut prev_r: Option<Vec<f64>> = None;
        let mut omega = s.relaxation_factor;
        let (ft, used, mut track, residual) = loop {
            exchanges += 1;
            let free = self.finish_all(k, exchanges)?;
            let (ft, used, reports, inner) =
                self.pass(&f, &free, &[], k, &mut solves, exchanges)?;
            let flat_t: Vec<f64> = ft.iter().flatten().copied().collect();
            let flat_f: Vec<f64> = f.iter().flatten().copied().collect();
            let residual = if exact {
                inner
            } else {
                relative(&flat_t, &flat_f)
            };
            tracing::trace!(step = first, exchanges, residual, omega, "coupling window");
            if exact || residual <= s.tolerance || exchanges >= s.max_iterations {
                break (ft, used, reports, residual);
            }
            if self.blocks.is_empty() {
                // No response: relax the fixed-point iteration.
                let r: Vec<f64> = flat_t.iter().zip(&flat_f).map(|(a, b)| a - b).collect();
                if s.relaxation == RelaxationKind::Aitken {
                    if let Some(pr) = &prev_r {
                        let (mut num, mut den) = (0.0, 0.0);
                        for (a, b) in r.iter().zip(pr) {
                            let d = a - b;
                            num += b * d;
                            den += d * d;
                        }
                        if den > 0.0 {
                            omega = -omega * num / den;
                        }
                    }
                }
                let n = self.forces.len();
                for (i, fi) in f.iter_mut().enumerate() {
                    for (j, x) in fi.iter_mut().enumerate() {
                        *x += omega * r[i * n + j];
                    }
                }
                prev_r = Some(r);
            } else {
                // The response is the Jacobian's model: the track's answer is
                // the next iterate (a quasi-Newton step).
                f = ft;
            }
            // A one-step pass commits nothing: the track's next solve of the
            // step starts from its last answer.
            if k > 1 {
                self.track.rewind();
            }
            self.begin_all(&f, exchanges + 1)?;
        };
        let last = first + k as u64 - 1;
        track.push(self.commit_track(last, exchanges)?);
        // Commit the vehicles: under the converged forces when their
        // response is exact, else their last prediction.
        self.begin_commit_all(&ft, exact, exchanges)?;
        self.committed(&ft);
        if next > 0 {
            let f_next = self.predict(next);
            self.begin_all(&f_next, 1)?;
            self.in_flight = Some(f_next);
        }
        let cars = self.finish_commit_all(first, k, exchanges)?;
        Ok(Self::reports(
            Committed {
                first,
                forces: ft,
                wheels: used,
                track,
                solves,
                exchanges,
                residual,
                tolerance: s.tolerance,
            },
            cars,
        ))
    }

    /// An exact response predicts the vehicles' answers: `next` (from the
    /// state after `prefix`'s steps, under its own forces) must match what
    /// `old` and the response say for the steps of `solved` (the window just
    /// solved, whose forces in `next` may differ from the ones `old` was made
    /// with). A vehicle whose response is not what it says would otherwise be
    /// committed under wrong forces without anyone noticing.
    fn check_exact(
        &self,
        old: &(Vec<Vec<f64>>, Vec<Vec<WheelState>>),
        prefix: &[Vec<f64>],
        solved: &[Vec<f64>],
        next: &(Vec<Vec<f64>>, Vec<Vec<WheelState>>),
        first: u64,
    ) -> Result<(), CouplingError> {
        let (f_old, w_old) = old;
        let (f_new, w_new) = next;
        let p = prefix.len();
        // The forces behind `next`'s steps: the committed prefix, then its own.
        let actual = |i: usize| -> &[f64] {
            if i < p {
                &prefix[i]
            } else {
                &f_new[i - p]
            }
        };
        let widest = self.blocks.iter().map(|b| b.wheels).max().unwrap_or(0);
        let (mut shift, mut size) = (vec![0.0; widest], vec![0.0; widest]);
        for (i, w_here) in w_new.iter().enumerate().take(solved.len()) {
            let at = p + i;
            for b in &self.blocks {
                b.shifts(at, 0..=at, false, actual, f_old, &mut shift);
                b.shift_magnitudes(at, actual, f_old, &mut size);
                for r in 0..b.wheels {
                    let before = w_old[at][b.first + r].w_m;
                    let predicted = before + shift[r];
                    let got = w_here[b.first + r].w_m;
                    let scale = before.abs() + got.abs() + size[r];
                    if (got - predicted).abs() > EXACT_TOLERANCE * scale {
                        let j = b.first + r;
                        let who = self.vehicle_of(j);
                        return Err(CouplingError::Response {
                            vehicle: who,
                            reason: format!(
                                "it says its response is exact, but at step {} wheelset {j} moved {got:e} m where the response predicts {predicted:e} m: answer exact = false (or send no response)",
                                first + i as u64
                            ),
                        });
                    }
                }
            }
        }
        Ok(())
    }

    /// The name of the vehicle that owns wheelset `j` (master numbering).
    fn vehicle_of(&self, j: usize) -> String {
        let mut off = 0;
        for v in &self.vehicles {
            off += v.wheel_count();
            if j < off {
                return v.name();
            }
        }
        String::new()
    }
}

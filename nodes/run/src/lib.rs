//! One crossing in one process: build the vehicle and the track-bridge from a
//! scenario, drive them with the coupling master step by step, feed the
//! comfort monitor, and summarise. The distributed run puts the same pieces
//! behind a bus; this crate knows nothing about transport.

mod reply;
pub mod resume;
pub use reply::scenario_reply;
pub use resume::{fast_forward, Restore, WindowInput};

use railcosim_comfort::{CarIndicators, Indicators, Monitor};
use railcosim_coupling::{
    CouplingError, CouplingSettings, Master, ParticipantError, RelaxationKind, StepReport,
    VehicleParticipant,
};
use railcosim_msgs::node_to_launcher::{Failure, FailureKind};
use railcosim_scenario::{Relaxation, Scenario};
use railcosim_track_bridge::{TrackBridge, TrackError};
use railcosim_vehicle::VehicleError;
use serde::{Deserialize, Serialize};

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("vehicle: {0}")]
    Vehicle(VehicleError),
    #[error("track-bridge: {0}")]
    Track(TrackError),
    #[error("coupling: {0}")]
    Coupling(CouplingError),
    /// The log to resume is unusable, or lacks what this run needs.
    #[error("resume: {0}")]
    Resume(String),
    /// A resumed run's participant is not the one the log recorded.
    #[error("resume: {0}")]
    Refused(String),
}

impl RunError {
    /// The failure as a launcher acts on it: what happened (the variant
    /// decides: a lost or silent participant, a wrong answer, a model's
    /// error), to whom, at which step; reported by `node`.
    pub fn failure(&self, node: &str) -> Failure {
        let (kind, participant, step) = match self {
            RunError::Vehicle(_) | RunError::Track(_) => (FailureKind::Model, None, None),
            RunError::Resume(_) => (FailureKind::BadInput, None, None),
            RunError::Refused(_) => (FailureKind::Refused, None, None),
            RunError::Coupling(c) => {
                let kind = match c {
                    CouplingError::Participant { source, .. } => participant_kind(source),
                    CouplingError::Shape { .. } | CouplingError::NonFinite { .. } => {
                        FailureKind::WrongAnswer
                    }
                    CouplingError::Response { .. } => FailureKind::Model,
                };
                (
                    kind,
                    c.participant().map(|p| p.participant().to_string()),
                    c.step(),
                )
            }
        };
        Failure {
            participant,
            step,
            ..Failure::new(kind, node, self)
        }
    }

    /// A participant's node died or hung: a new instance may go on from a
    /// checkpoint.
    pub fn node_lost(&self) -> bool {
        matches!(self, RunError::Coupling(c) if c.participant().is_some_and(|p| p.node_lost()))
    }
}

/// The kind of a participant's failure.
pub fn participant_kind(e: &ParticipantError) -> FailureKind {
    match e {
        ParticipantError::Lost { .. } => FailureKind::Lost,
        ParticipantError::NoAnswer { .. } => FailureKind::NoAnswer,
        ParticipantError::WrongAnswer { .. } => FailureKind::WrongAnswer,
        ParticipantError::Model { .. } => FailureKind::Model,
        ParticipantError::Transport { .. } => FailureKind::Transport,
        ParticipantError::OutOfOrder { .. } => FailureKind::Other,
    }
}

/// Per car: the three points' indicators.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CarSummary {
    pub car: usize,
    pub centre: Indicators,
    pub front: Indicators,
    pub rear: Indicators,
}

/// The summary of a crossing; the keys of docs/DESIGN.md "Command line", SI units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The scenario's name (free text, as its file gives it).
    pub scenario_name: String,
    /// The run that happened, from the resolved values (overrides included).
    pub run_description: String,
    pub scenario_digest: String,
    pub vehicle: String,
    pub speed_kmh: f64,
    /// Train's worst car: largest max acceleration over all cars and points (m/s²).
    pub max_acc_ms2: f64,
    /// Train's worst W_z over all cars and points.
    pub sperling_wz: f64,
    /// Dominant frequency where W_z is worst (Hz).
    pub dominant_freq_hz: f64,
    pub worst_car: usize,
    /// The train's worst of each standard's indicator over all cars and
    /// points (EN 12299, ISO 2631-1, EN 1990 A2).
    #[serde(flatten)]
    pub standards: railcosim_comfort::standards::StandardIndicators,
    pub cars: Vec<CarSummary>,
    pub bridge_midspan_max_deflection_m: f64,
    /// Peak midspan acceleration, unfiltered: every mode the model has (m/s²).
    pub bridge_midspan_max_acc_ms2: f64,
    /// EN 1990 A2.4.4.2.1: the peak midspan acceleration with the frequencies
    /// up to `bridge_deck_cutoff_hz` (zero-phase low pass; 0 for a rigid bridge).
    pub bridge_deck_acc_en1990_ms2: f64,
    /// The greatest of 30 Hz, 1.5 × the first and the third mode's frequency (Hz).
    pub bridge_deck_cutoff_hz: f64,
    /// 3.5 m/s² on ballasted track (the model's), 5 without a track (direct fastening).
    pub bridge_deck_acc_limit_ms2: f64,
    pub bridge_deck_acc_ok: bool,
    /// Times a wheelset lost contact (in → out transitions).
    pub contact_losses: u64,
    /// Wheelset-steps out of contact.
    pub contact_loss_steps: u64,
    /// Track solves per step: the contact's coupling iterations.
    pub coupling_iterations_mean: f64,
    pub coupling_iterations_max: usize,
    /// Exchanges with the vehicles per step (network round trips when they are remote).
    pub round_trips_per_step: f64,
    /// Steps per coupling window.
    pub coupling_window_steps: usize,
    pub coupling_residual_max: f64,
    /// Steps where the coupling stopped at max_iterations above tolerance.
    pub coupling_unconverged_steps: u64,
    /// With a vehicle coupled explicitly (an FMU without state get/set,
    /// `--fmu-explicit`): the largest difference between the forces it was
    /// stepped with and those the window converged to, relative to the
    /// larger of the forces and the static wheel load.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicle_explicit_residual_max: Option<f64>,
    pub steps: u64,
    pub dt_s: f64,
    pub sim_time_s: f64,
    /// Wall-clock values: the only non-deterministic fields.
    pub wall_time_s: f64,
    pub real_time_factor: f64,
}

impl Summary {
    /// The summary without its wall-clock fields: what determinism compares.
    pub fn deterministic(&self) -> Summary {
        Summary {
            wall_time_s: 0.0,
            real_time_factor: 0.0,
            ..self.clone()
        }
    }
}

/// Time histories for CSV (every `history_every` steps).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct History {
    pub t_s: Vec<f64>,
    pub midspan_deflection_m: Vec<f64>,
    pub midspan_acc_ms2: Vec<f64>,
    /// Per sample: per car (centre, front, rear).
    pub cars: Vec<Vec<(f64, f64, f64)>>,
    pub contact_forces_n: Vec<Vec<f64>>,
    pub front_x_m: Vec<f64>,
    pub front_irregularity_m: Vec<f64>,
    pub iterations: Vec<usize>,
    pub residuals: Vec<f64>,
}

/// EN 1990 A2.4.4.2.1 for the bridge of `s`: the cut-off of the deck
/// acceleration (Hz; None for a rigid bridge) and its limit (m/s²).
pub fn deck_cutoff_and_limit(s: &Scenario) -> (Option<f64>, f64) {
    use railcosim_comfort::standards as st;
    let limit = st::en1990_deck_acc_limit_ms2(s.track.present);
    let Some(modes) = railcosim_track_bridge::bridge::BridgeModes::new(&s.bridge) else {
        return (None, limit);
    };
    let hz = |w: f64| w / (2.0 * std::f64::consts::PI);
    // The member's modes, ascending (elastic supports: bounce and pitch
    // first); with fewer than three, the highest the model has.
    let f0 = modes.omega.first().copied().map(hz).unwrap_or(0.0);
    let f3 = modes
        .omega
        .get(2)
        .or(modes.omega.last())
        .copied()
        .map(hz)
        .unwrap_or(0.0);
    (Some(st::en1990_deck_cutoff_hz(f0, f3)), limit)
}

/// Running totals over the steps: shared by every way a run is driven.
#[derive(Debug, Clone)]
pub struct Accumulator {
    pub monitor: Monitor,
    pub history: Option<History>,
    history_every: usize,
    dt_s: f64,
    iterations_sum: u64,
    iterations_max: usize,
    exchanges: u64,
    residual_max: f64,
    unconverged: u64,
    defl_max: f64,
    acc_max: f64,
    /// Midspan acceleration of every step (m/s²): EN 1990's filtered peak.
    deck_acc: Vec<f64>,
    out_steps: u64,
    steps: u64,
}

impl Accumulator {
    pub fn new(s: &Scenario, cars: usize, keep_history: bool) -> Self {
        Accumulator {
            monitor: Monitor::new(cars, s.run.dt_s),
            history: keep_history.then(History::default),
            history_every: s.output.history_every,
            dt_s: s.run.dt_s,
            iterations_sum: 0,
            iterations_max: 0,
            exchanges: 0,
            residual_max: 0.0,
            unconverged: 0,
            defl_max: 0.0,
            acc_max: 0.0,
            deck_acc: Vec::new(),
            out_steps: 0,
            steps: 0,
        }
    }

    pub fn push(&mut self, r: &StepReport) {
        let acc: Vec<(f64, f64, f64)> = r
            .cars
            .iter()
            .map(|c| (c.centre_ms2, c.front_ms2, c.rear_ms2))
            .collect();
        self.monitor.push(&acc);
        self.steps += 1;
        self.iterations_sum += r.iterations as u64;
        self.iterations_max = self.iterations_max.max(r.iterations);
        self.exchanges += r.exchanges as u64;
        self.residual_max = self.residual_max.max(r.residual);
        if !r.converged {
            self.unconverged += 1;
        }
        self.defl_max = self.defl_max.max(r.track.midspan_deflection_m.abs());
        self.acc_max = self.acc_max.max(r.track.midspan_acc_ms2.abs());
        self.deck_acc.push(r.track.midspan_acc_ms2);
        self.out_steps += r.track.wheels_out_of_contact as u64;
        if let Some(h) = &mut self.history {
            if r.step.is_multiple_of(self.history_every as u64) {
                h.t_s.push(r.step as f64 * self.dt_s);
                h.midspan_deflection_m.push(r.track.midspan_deflection_m);
                h.midspan_acc_ms2.push(r.track.midspan_acc_ms2);
                h.cars.push(acc);
                h.contact_forces_n.push(r.contact_forces_n.clone());
                h.front_x_m
                    .push(r.wheels.first().map(|w| w.x_m).unwrap_or(0.0));
                h.front_irregularity_m.push(r.track.irregularity_front_m);
                h.iterations.push(r.iterations);
                h.residuals.push(r.residual);
            }
        }
    }

    /// The running totals, for a checkpoint.
    pub fn totals(&self) -> railcosim_msgs::master_to_logger::RunTotals {
        railcosim_msgs::master_to_logger::RunTotals {
            steps: self.steps,
            iterations_sum: self.iterations_sum,
            iterations_max: self.iterations_max as u64,
            exchanges: self.exchanges,
            residual_max: self.residual_max,
            unconverged: self.unconverged,
            deflection_max_m: self.defl_max,
            acceleration_max_ms2: self.acc_max,
            out_of_contact_steps: self.out_steps,
        }
    }

    /// Back to a checkpoint: its totals, and the comfort samples and the
    /// histories of the recorded steps before it (all a step report puts in
    /// them is in the step message).
    pub fn restore(
        &mut self,
        t: &railcosim_msgs::master_to_logger::RunTotals,
        steps: &[railcosim_msgs::to_monitor::Step],
    ) -> Result<(), String> {
        let cars = self.monitor.car_count();
        for st in steps {
            if st.cars.len() != cars {
                return Err(format!(
                    "step {} has {} cars, the train {cars}",
                    st.header.step,
                    st.cars.len()
                ));
            }
            let acc: Vec<(f64, f64, f64)> = st.cars.iter().map(|c| c.triple()).collect();
            self.monitor.push(&acc);
            self.deck_acc.push(st.midspan_acc_ms2);
            if let Some(h) = &mut self.history {
                if st.header.step.is_multiple_of(self.history_every as u64) {
                    h.t_s.push(st.header.step as f64 * self.dt_s);
                    h.midspan_deflection_m.push(st.midspan_deflection_m);
                    h.midspan_acc_ms2.push(st.midspan_acc_ms2);
                    h.cars.push(acc);
                    h.contact_forces_n.push(st.contact_forces_n.clone());
                    h.front_x_m.push(st.front_x_m);
                    h.front_irregularity_m.push(st.front_irregularity_m);
                    h.iterations.push(st.header.iteration as usize);
                    h.residuals.push(st.coupling_residual);
                }
            }
        }
        self.steps = t.steps;
        self.iterations_sum = t.iterations_sum;
        self.iterations_max = t.iterations_max as usize;
        self.exchanges = t.exchanges;
        self.residual_max = t.residual_max;
        self.unconverged = t.unconverged;
        self.defl_max = t.deflection_max_m;
        self.acc_max = t.acceleration_max_ms2;
        self.out_steps = t.out_of_contact_steps;
        Ok(())
    }

    /// EN 1990 A2.4.4.2.1's deck check: (filtered peak, cut-off, limit).
    fn deck_check(&self, s: &Scenario) -> (f64, f64, f64) {
        let (cutoff, limit) = deck_cutoff_and_limit(s);
        let Some(cutoff) = cutoff else {
            return (0.0, 0.0, limit);
        };
        let filtered = railcosim_comfort::standards::zero_phase_low_pass(
            &self.deck_acc,
            1.0 / self.dt_s,
            cutoff,
        );
        let peak = filtered.iter().fold(0.0f64, |m, a| m.max(a.abs()));
        (peak, cutoff, limit)
    }

    pub fn summary(
        &self,
        s: &Scenario,
        vehicle: &str,
        contact_losses: u64,
        wall_time_s: f64,
    ) -> Summary {
        let per_car: Vec<CarIndicators> = self.monitor.summarize();
        let cars: Vec<CarSummary> = per_car
            .iter()
            .enumerate()
            .map(|(i, c)| CarSummary {
                car: i + 1,
                centre: c.centre,
                front: c.front,
                rear: c.rear,
            })
            .collect();
        let worst: Vec<Indicators> = per_car.iter().map(|c| c.worst()).collect();
        let worst_car = worst
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.sperling_wz.total_cmp(&b.1.sperling_wz))
            .map(|(i, _)| i)
            .unwrap_or(0);
        let sim_time_s = self.steps as f64 * self.dt_s;
        let deck = self.deck_check(s);
        Summary {
            scenario_name: s.name.clone(),
            run_description: s.description(),
            scenario_digest: s.digest(),
            vehicle: vehicle.to_string(),
            speed_kmh: s.run.speed_kmh,
            max_acc_ms2: worst.iter().map(|w| w.max_acc_ms2).fold(0.0, f64::max),
            sperling_wz: worst.get(worst_car).map(|w| w.sperling_wz).unwrap_or(0.0),
            dominant_freq_hz: worst
                .get(worst_car)
                .map(|w| w.dominant_freq_hz)
                .unwrap_or(0.0),
            worst_car: worst_car + 1,
            standards: railcosim_comfort::standards::StandardIndicators::worst(
                &worst.iter().map(|w| w.standards).collect::<Vec<_>>(),
            )
            .unwrap_or(railcosim_comfort::standards::StandardIndicators::of(
                &[],
                1.0,
                0.0,
            )),
            cars,
            bridge_midspan_max_deflection_m: self.defl_max,
            bridge_midspan_max_acc_ms2: self.acc_max,
            bridge_deck_acc_en1990_ms2: deck.0,
            bridge_deck_cutoff_hz: deck.1,
            bridge_deck_acc_limit_ms2: deck.2,
            bridge_deck_acc_ok: deck.0 <= deck.2,
            contact_losses,
            contact_loss_steps: self.out_steps,
            coupling_iterations_mean: if self.steps > 0 {
                self.iterations_sum as f64 / self.steps as f64
            } else {
                0.0
            },
            coupling_iterations_max: self.iterations_max,
            round_trips_per_step: if self.steps > 0 {
                self.exchanges as f64 / self.steps as f64
            } else {
                0.0
            },
            coupling_window_steps: s.coupling.window_steps,
            coupling_residual_max: self.residual_max,
            coupling_unconverged_steps: self.unconverged,
            vehicle_explicit_residual_max: None,
            steps: self.steps,
            dt_s: self.dt_s,
            sim_time_s,
            wall_time_s,
            real_time_factor: if wall_time_s > 0.0 {
                sim_time_s / wall_time_s
            } else {
                0.0
            },
        }
    }
}

impl From<VehicleError> for RunError {
    fn from(e: VehicleError) -> Self {
        RunError::Vehicle(e)
    }
}

impl From<TrackError> for RunError {
    fn from(e: TrackError) -> Self {
        RunError::Track(e)
    }
}

impl From<CouplingError> for RunError {
    fn from(e: CouplingError) -> Self {
        RunError::Coupling(e)
    }
}

pub fn coupling_settings(s: &Scenario) -> CouplingSettings {
    CouplingSettings {
        max_iterations: s.coupling.max_iterations,
        tolerance: s.coupling.tolerance,
        relaxation: match s.coupling.relaxation {
            Relaxation::Constant => RelaxationKind::Constant,
            Relaxation::Aitken => RelaxationKind::Aitken,
        },
        relaxation_factor: s.coupling.relaxation_factor,
        window_steps: s.coupling.window_steps,
        use_response: s.coupling.wheel_compliance,
    }
}

/// Build the track-bridge for a set of vehicles (their committed wheels and static forces).
pub fn build_track(
    s: &Scenario,
    vehicles: &[Box<dyn VehicleParticipant>],
) -> Result<TrackBridge, TrackError> {
    let wheels: Vec<_> = vehicles.iter().flat_map(|v| v.committed_wheels()).collect();
    let forces: Vec<f64> = vehicles
        .iter()
        .flat_map(|v| v.static_contact_forces())
        .collect();
    TrackBridge::new(s, &wheels, &forces)
}

/// Everything a finished in-process run gives.
pub struct Outcome {
    pub summary: Summary,
    pub history: Option<History>,
}

/// Run the crossing of `s` in this process. `progress(step, total)` is
/// called after every step; `clock()` gives wall time in seconds (only for
/// the summary's wall-clock fields).
pub fn run_in_process(
    s: &Scenario,
    keep_history: bool,
    progress: &mut dyn FnMut(u64, u64),
    clock: &dyn Fn() -> f64,
) -> Result<Outcome, RunError> {
    let vehicle = railcosim_vehicle::build(s)?;
    drive(
        s,
        vec![vehicle],
        keep_history,
        &mut |r, total| progress(r.step, total),
        clock,
    )
}

/// Couple these vehicles with the scenario's track-bridge over the whole
/// crossing: the one loop that both the in-process run and the distributed
/// master run, so they give the same bits. `on_step` sees every committed step.
pub fn drive(
    s: &Scenario,
    vehicles: Vec<Box<dyn VehicleParticipant>>,
    keep_history: bool,
    on_step: &mut dyn FnMut(&StepReport, u64),
    clock: &dyn Fn() -> f64,
) -> Result<Outcome, RunError> {
    drive_until(s, vehicles, keep_history, on_step, clock, &|| false)
}

/// As [`drive`], ending at a coupling window's end once `stop()` says so;
/// the summary is then of the steps committed (`steps` below the run's).
pub fn drive_until(
    s: &Scenario,
    vehicles: Vec<Box<dyn VehicleParticipant>>,
    keep_history: bool,
    on_step: &mut dyn FnMut(&StepReport, u64),
    clock: &dyn Fn() -> f64,
    stop: &dyn Fn() -> bool,
) -> Result<Outcome, RunError> {
    drive_with(
        s,
        vehicles,
        Drive {
            keep_history,
            on_step,
            on_checkpoint: &mut |_| {},
            clock,
            stop,
            restore: None,
        },
    )
}

/// How [`drive_with`] drives a run.
pub struct Drive<'a> {
    pub keep_history: bool,
    /// Every committed step, with the run's total.
    pub on_step: &'a mut dyn FnMut(&StepReport, u64),
    /// The state at every `run.checkpoint_every` steps (see [`resume`]).
    pub on_checkpoint: &'a mut dyn FnMut(&railcosim_msgs::master_to_logger::Checkpoint),
    /// Wall time (s), for the summary's wall-clock fields only.
    pub clock: &'a dyn Fn() -> f64,
    /// End at the next window's end (a user's signal).
    pub stop: &'a dyn Fn() -> bool,
    /// Start from this checkpoint; the vehicles must be at its step
    /// ([`fast_forward`]). `on_step` sees the steps after it only.
    pub restore: Option<&'a Restore>,
}

/// The one loop of every run: in-process, distributed master, resumed.
pub fn drive_with(
    s: &Scenario,
    vehicles: Vec<Box<dyn VehicleParticipant>>,
    d: Drive,
) -> Result<Outcome, RunError> {
    let t0 = (d.clock)();
    // A train split over several participants of one model is still that
    // model: consecutive equal names are one.
    let mut names: Vec<String> = vehicles.iter().map(|v| v.name()).collect();
    names.dedup();
    let vname = names.join(" + ");
    let initial: Vec<f64> = vehicles
        .iter()
        .flat_map(|v| v.static_contact_forces())
        .collect();
    // The track starts where the train did at step 0 (a resumed run's
    // vehicles are at the checkpoint already).
    let track = match d.restore {
        Some(r) if r.initial_wheels.len() != initial.len() => {
            return Err(RunError::Resume(format!(
                "the log's hellos have {} wheelsets, this run's vehicles {}",
                r.initial_wheels.len(),
                initial.len()
            )))
        }
        Some(r) => TrackBridge::new(s, &r.initial_wheels, &initial)?,
        None => build_track(s, &vehicles)?,
    };
    let cars = vehicles.iter().map(|v| v.car_count()).sum();
    let mut master = Master::new(track, vehicles, coupling_settings(s), initial)?;
    let mut acc = Accumulator::new(s, cars, d.keep_history);
    if let Some(r) = d.restore {
        resume::restore(s, &mut master, &mut acc, r)?;
    }
    let total = s.run_steps();
    // The checkpoint needs the totals at the segment's end: the master
    // reports a window before it reaches its checkpoint.
    let acc = std::cell::RefCell::new(acc);
    let on_step = d.on_step;
    let on_checkpoint = d.on_checkpoint;
    master.run_checkpointed(
        total,
        s.run.checkpoint_every as u64,
        &mut |window| {
            let mut a = acc.borrow_mut();
            for r in window {
                a.push(r);
                on_step(r, total);
            }
        },
        &mut |m| on_checkpoint(&resume::checkpoint_of(s, m, &acc.borrow())),
        d.stop,
    )?;
    let acc = acc.into_inner();
    let wall = (d.clock)() - t0;
    let mut summary = acc.summary(s, &vname, master.track.contact_loss_events, wall);
    summary.vehicle_explicit_residual_max = master
        .vehicles
        .iter()
        .filter_map(|v| v.explicit_residual())
        .reduce(f64::max);
    Ok(Outcome {
        summary,
        history: acc.history,
    })
}

#[cfg(test)]
mod tests;

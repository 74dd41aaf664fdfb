//! `railcosim bench`: wall time per coupled step and real-time factor of the
//! in-process co-simulation, how they grow with the number of cars and the
//! rail length, and where the time goes. All cases run side by side in one
//! invocation, so their ratios are comparable on a noisy machine.

use crate::{CliError, ScenarioArgs};
use anyhow::Context;
use clap::Args;
use railcosim_coupling::{
    CarAcceleration, Master, ParticipantError, TrackParticipant, TrackReport, VehicleParticipant,
    WheelState,
};
use railcosim_scenario::Scenario;
use std::cell::Cell;
use std::rc::Rc;
use std::time::Instant;

#[derive(Args)]
pub struct BenchArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Coupled steps timed per case (from the start of the crossing).
    #[arg(long, default_value_t = 1500)]
    pub steps: u64,
    /// Also write the table as JSON.
    #[arg(long)]
    pub json: Option<String>,
    /// Only the base case (no sweeps over cars and rail length).
    #[arg(long)]
    pub quick: bool,
}

struct TimedVehicle {
    inner: Box<dyn VehicleParticipant>,
    spent: Rc<Cell<f64>>,
}

impl VehicleParticipant for TimedVehicle {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn wheel_count(&self) -> usize {
        self.inner.wheel_count()
    }
    fn car_count(&self) -> usize {
        self.inner.car_count()
    }
    fn static_contact_forces(&self) -> Vec<f64> {
        self.inner.static_contact_forces()
    }
    fn committed_wheels(&self) -> Vec<WheelState> {
        self.inner.committed_wheels()
    }
    fn advance(&mut self, f: &[f64]) -> Result<Vec<WheelState>, ParticipantError> {
        let t = Instant::now();
        let r = self.inner.advance(f);
        self.spent.set(self.spent.get() + t.elapsed().as_secs_f64());
        r
    }
    fn commit(&mut self) -> Result<Vec<CarAcceleration>, ParticipantError> {
        let t = Instant::now();
        let r = self.inner.commit();
        self.spent.set(self.spent.get() + t.elapsed().as_secs_f64());
        r
    }
}

struct TimedTrack {
    inner: railcosim_track_bridge::TrackBridge,
    spent: Rc<Cell<f64>>,
}

impl TrackParticipant for TimedTrack {
    fn name(&self) -> String {
        TrackParticipant::name(&self.inner)
    }
    fn solve(&mut self, w: &[WheelState]) -> Result<Vec<f64>, ParticipantError> {
        let t = Instant::now();
        let r = TrackParticipant::solve(&mut self.inner, w);
        self.spent.set(self.spent.get() + t.elapsed().as_secs_f64());
        r
    }
    fn commit(&mut self) -> Result<TrackReport, ParticipantError> {
        let t = Instant::now();
        let r = TrackParticipant::commit(&mut self.inner);
        self.spent.set(self.spent.get() + t.elapsed().as_secs_f64());
        r
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct Case {
    pub case: String,
    pub cars: usize,
    pub rail_length_m: f64,
    pub band_dofs: usize,
    pub bridge_modes: usize,
    pub steps: u64,
    pub step_us: f64,
    pub vehicle_share: f64,
    pub track_share: f64,
    pub coupling_iterations_mean: f64,
    pub newton_iterations_per_solve: f64,
    pub coupling_residual_max: f64,
    pub real_time_factor: f64,
    pub full_crossing_steps: u64,
    pub full_crossing_wall_s_estimate: f64,
}

fn time_case(label: &str, s: &Scenario, steps: u64) -> anyhow::Result<Case> {
    let steps = steps.min(s.run_steps());
    let v_spent = Rc::new(Cell::new(0.0));
    let t_spent = Rc::new(Cell::new(0.0));
    let vehicle = railcosim_vehicle::build(s)?;
    let vehicles: Vec<Box<dyn VehicleParticipant>> = vec![Box::new(TimedVehicle {
        inner: vehicle,
        spent: v_spent.clone(),
    })];
    let track = railcosim_run::build_track(s, &vehicles)?;
    let (n, m) = track.dofs();
    let rail = track.rail_nodes();
    let rail_length_m = if rail.is_empty() {
        0.0
    } else {
        rail[rail.len() - 1] - rail[0]
    };
    let initial: Vec<f64> = vehicles
        .iter()
        .flat_map(|v| v.static_contact_forces())
        .collect();
    let mut master = Master::new(
        TimedTrack {
            inner: track,
            spent: t_spent.clone(),
        },
        vehicles,
        railcosim_run::coupling_settings(s),
        initial,
    );
    let t0 = Instant::now();
    let mut iters = 0u64;
    let mut residual_max: f64 = 0.0;
    for _ in 0..steps {
        let r = master.step().context("bench step")?;
        iters += r.iterations as u64;
        residual_max = residual_max.max(r.residual);
    }
    let wall = t0.elapsed().as_secs_f64();
    let per = wall / steps as f64;
    Ok(Case {
        case: label.to_string(),
        cars: s.train.cars,
        rail_length_m,
        band_dofs: n,
        bridge_modes: m,
        steps,
        step_us: per * 1e6,
        vehicle_share: v_spent.get() / wall,
        track_share: t_spent.get() / wall,
        coupling_iterations_mean: iters as f64 / steps as f64,
        coupling_residual_max: residual_max,
        newton_iterations_per_solve: master.track.inner.newton_iterations_total as f64
            / master.track.inner.solves.max(1) as f64,
        real_time_factor: s.run.dt_s / per,
        full_crossing_steps: s.run_steps(),
        full_crossing_wall_s_estimate: per * s.run_steps() as f64,
    })
}

pub fn bench(a: BenchArgs) -> Result<(), CliError> {
    let base = a.scenario.load()?;
    let with = |extra: &[String]| -> Result<Scenario, CliError> {
        let mut o = a.scenario.overrides();
        o.extend(extra.iter().cloned());
        Scenario::load(a.scenario.scenario.as_deref(), &o).map_err(|e| CliError::BadInput(e.into()))
    };
    let mut cases = vec![("base".to_string(), base.clone())];
    if !a.quick {
        let other = if base.track.model == railcosim_scenario::TrackModel::Linear {
            "nonlinear"
        } else {
            "linear"
        };
        cases.push((
            format!("track {other}"),
            with(&[format!("track.model=\"{other}\"")])?,
        ));
        for cars in [1usize, 5, 10, 20] {
            if cars != base.train.cars {
                cases.push((
                    format!("{cars} cars"),
                    with(&[format!("train.cars={cars}")])?,
                ));
            }
        }
        for extra in [100.0, 300.0] {
            let margin = base.run.rail_margin_m + extra;
            cases.push((
                format!("rail +{}m", 2.0 * extra),
                with(&[format!("run.rail_margin_m={margin}")])?,
            ));
        }
    }
    outln!(
        "railcosim bench (in-process): {} steps per case, dt = {} s",
        a.steps,
        base.run.dt_s
    );
    outln!(
        "  {:<18} {:>4} {:>8} {:>6} {:>10} {:>8} {:>8} {:>6} {:>7} {:>7} {:>12}",
        "case",
        "cars",
        "rail m",
        "DOFs",
        "µs/step",
        "vehicle",
        "track",
        "iters",
        "newton",
        "RTF",
        "crossing s"
    );
    let mut rows = Vec::new();
    for (label, s) in &cases {
        let c = time_case(label, s, a.steps).map_err(CliError::Failed)?;
        outln!(
            "  {:<18} {:>4} {:>8.0} {:>6} {:>10.1} {:>7.0}% {:>7.0}% {:>6.2} {:>7.2} {:>7.2} {:>12.1}",
            c.case,
            c.cars,
            c.rail_length_m,
            c.band_dofs + c.bridge_modes,
            c.step_us,
            100.0 * c.vehicle_share,
            100.0 * c.track_share,
            c.coupling_iterations_mean,
            c.newton_iterations_per_solve,
            c.real_time_factor,
            c.full_crossing_wall_s_estimate
        );
        rows.push(c);
    }
    for c in &rows {
        outln!(
            "  {}: worst coupling residual {:.2e}",
            c.case,
            c.coupling_residual_max
        );
    }
    outln!("  RTF = simulated time / wall time (> 1 is faster than real time); vehicle/track = share of wall time inside each participant.");
    if let Some(p) = &a.json {
        crate::commands::write_json(p, &rows)?;
    }
    Ok(())
}

//! `railcosim bench`: wall time per coupled step and real-time factor of the
//! in-process co-simulation, how they grow with the number of cars and the
//! rail length, and where the time goes. All cases run side by side in one
//! invocation, so their ratios are comparable on a noisy machine.

mod assess;
mod fmu;
mod instructions;
mod latency;
use latency::latency_bench;
pub use latency::{echo, raw_round_trip, EchoArgs};

use crate::{CliError, ScenarioArgs};
use anyhow::Context;
use clap::Args;
use railcosim_coupling::{
    CarAcceleration, Master, ParticipantError, TrackParticipant, TrackReport, VehicleParticipant,
    WheelState,
};
use railcosim_launch::{Nodes, Participants, Plan};
use railcosim_protocol::Transport;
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
    /// Skip the distributed comparison (full crossings in-process and over Zenoh).
    #[arg(long)]
    pub no_distributed: bool,
    /// Benchmark the fig7/fig8 speed sweep instead: this list of speeds
    /// (a --vary list, e.g. 100:400:100) on 1 core and on all, then the
    /// predicted wall time of a full 0-400 km/h curve at 10 km/h.
    #[arg(long, value_name = "SPEEDS")]
    pub sweep: Option<String>,
    /// With --sweep: the job counts to time it with (default: 1 and all
    /// cores); e.g. `--sweep 10:400:10 --sweep-jobs 2` times the full curve
    /// itself on 2 cores.
    #[arg(long, value_name = "N,N", value_delimiter = ',', requires = "sweep")]
    pub sweep_jobs: Vec<usize>,
    /// Benchmark the coupling over slow links instead: these added round
    /// trips (ms, e.g. 0,1,10) on the vehicle's link (a TCP delay proxy), full
    /// crossings distributed at each coupling window of --windows, beside the
    /// in-process run at the same windows.
    #[arg(long, value_name = "MS,MS", value_delimiter = ',')]
    pub latency: Vec<f64>,
    /// Time the base case's vehicle as an FMU instead (`railcosim fmu
    /// export` of it) against the built-in one, in process and as a node.
    #[arg(long)]
    pub fmu: bool,
    /// Time the EN 1991-2 check instead (`railcosim assess`): a moving-load
    /// crossing by train length, the default HSLM envelope on 1 core and on
    /// all, and a co-simulated crossing.
    #[arg(long)]
    pub assess: bool,
    /// Count instructions instead (valgrind's callgrind), per phase (set-up,
    /// coupled steps, summary): the default crossing, the nonlinear track,
    /// 1 and 20 cars; with --quick a 2-car 300-step run only.
    #[arg(long)]
    pub instructions: bool,
    /// With --instructions: a previous run's --json, for the ratios.
    #[arg(long, value_name = "FILE", requires = "instructions")]
    pub compare: Option<String>,
    /// With --latency: the coupling windows (steps) to time.
    #[arg(
        long,
        value_name = "K,K",
        value_delimiter = ',',
        default_value = "1,10,50"
    )]
    pub windows: Vec<usize>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct Distributed {
    pub steps: u64,
    pub coupling_iterations_mean: f64,
    pub in_process_step_us: f64,
    pub distributed_step_us: f64,
    /// The same without the logger (`--no-log`).
    pub distributed_no_log_step_us: f64,
    /// What writing the log costs the master: with / without − 1.
    pub logger_cost_fraction: f64,
    pub distributed_pinned_step_us: Option<f64>,
    pub payload_bytes: usize,
    pub raw_round_trip_median_us: f64,
    pub raw_round_trip_p90_us: f64,
    pub raw_round_trip_pinned_median_us: Option<f64>,
    pub bus_overhead_per_step_us: f64,
    /// 1.3 × round trips per step × raw round trip: a bound on the overhead.
    pub overhead_bound_us: f64,
    pub in_process_real_time_factor: f64,
    pub distributed_real_time_factor: f64,
}

struct TimedVehicle {
    inner: Box<dyn VehicleParticipant>,
    spent: Rc<Cell<f64>>,
}

impl VehicleParticipant for TimedVehicle {
    railcosim_coupling::delegate_vehicle_description!(inner);
    fn begin_advance(
        &mut self,
        f: &[Vec<f64>],
    ) -> Result<Option<Vec<Vec<WheelState>>>, ParticipantError> {
        let t = Instant::now();
        let r = self.inner.advance(f);
        self.spent.set(self.spent.get() + t.elapsed().as_secs_f64());
        r.map(Some)
    }
    fn begin_commit(&mut self, f: Option<&[Vec<f64>]>) -> Result<(), ParticipantError> {
        let t = Instant::now();
        let r = self.inner.begin_commit(f);
        self.spent.set(self.spent.get() + t.elapsed().as_secs_f64());
        r
    }
    fn finish_commit(&mut self) -> Result<Vec<Vec<CarAcceleration>>, ParticipantError> {
        self.inner.finish_commit()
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
    fn mark(&mut self) {
        self.inner.mark()
    }
    fn rewind(&mut self) {
        self.inner.rewind()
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
    /// Exchanges with the vehicle per step.
    pub round_trips_per_step: f64,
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
    )?;
    let t0 = Instant::now();
    let mut iters = 0u64;
    let mut exchanges = 0u64;
    let mut residual_max: f64 = 0.0;
    // The run's own loop (windows, lookahead), as `drive` runs it.
    master
        .run(steps, &mut |window| {
            for r in window {
                iters += r.iterations as u64;
                exchanges += r.exchanges as u64;
                residual_max = residual_max.max(r.residual);
            }
        })
        .context("bench step")?;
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
        round_trips_per_step: exchanges as f64 / steps as f64,
        coupling_residual_max: residual_max,
        newton_iterations_per_solve: master.track.inner.newton_iterations_total as f64
            / master.track.inner.solves.max(1) as f64,
        real_time_factor: s.run.dt_s / per,
        full_crossing_steps: s.run_steps(),
        full_crossing_wall_s_estimate: per * s.run_steps() as f64,
    })
}

pub fn bench(a: BenchArgs) -> Result<(), CliError> {
    if let Some(sp) = &a.sweep {
        return sweep_bench(&a, sp);
    }
    if !a.latency.is_empty() {
        return latency_bench(&a);
    }
    if a.fmu {
        return fmu::fmu_bench(&a);
    }
    if a.assess {
        return assess::assess_bench(&a);
    }
    if a.instructions {
        return instructions::instructions_bench(&a);
    }
    let base = a.scenario.load()?;
    let with = |extra: &[String]| -> Result<Scenario, CliError> {
        let mut o = a.scenario.overrides();
        o.extend(extra.iter().cloned());
        Scenario::load(a.scenario.scenario.as_deref(), &o).map_err(|e| CliError::BadInput(e.into()))
    };
    let mut cases = vec![("base".to_string(), base.clone())];
    // The moving window's gain, side by side.
    if base.run.moving_window {
        cases.push((
            "whole rail solved".to_string(),
            with(&["run.moving_window=false".to_string()])?,
        ));
    }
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
        "  {:<18} {:>4} {:>8} {:>6} {:>10} {:>8} {:>8} {:>6} {:>6} {:>7} {:>7} {:>12}",
        "case",
        "cars",
        "rail m",
        "DOFs",
        "µs/step",
        "vehicle",
        "track",
        "iters",
        "trips",
        "newton",
        "RTF",
        "crossing s"
    );
    let mut rows = Vec::new();
    for (label, s) in &cases {
        let c = time_case(label, s, a.steps).map_err(CliError::Failed)?;
        outln!(
            "  {:<18} {:>4} {:>8.0} {:>6} {:>10.1} {:>7.0}% {:>7.0}% {:>6.2} {:>6.3} {:>7.2} {:>7.2} {:>12.1}",
            c.case,
            c.cars,
            c.rail_length_m,
            c.band_dofs + c.bridge_modes,
            c.step_us,
            100.0 * c.vehicle_share,
            100.0 * c.track_share,
            c.coupling_iterations_mean,
            c.round_trips_per_step,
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
    outln!("  RTF = simulated time / wall time (> 1 is faster than real time); vehicle/track = share of wall time inside each participant; iters = track solves per step, trips = exchanges with the vehicle per step.");
    let dist = if a.no_distributed {
        None
    } else {
        Some(distributed(&base).map_err(CliError::Failed)?)
    };
    if let Some(p) = &a.json {
        crate::print::write_json(
            p,
            &serde_json::json!({ "cases": rows, "distributed": dist }),
        )?;
    }
    Ok(())
}

/// Full crossings of the base scenario: in-process, distributed (spread and
/// pinned to one core), and the raw Zenoh round trip of a `Wheels` payload.
fn distributed(s: &Scenario) -> anyhow::Result<Distributed> {
    outln!(
        "distributed vs in-process, full crossing of the base case ({} steps):",
        s.run_steps()
    );
    let inproc = session(s, Participants::InProcess, false)?;
    let dist_run = |pin: bool, log: bool| -> anyhow::Result<railcosim_run::Summary> {
        let nodes = Nodes {
            pin_core: pin.then_some(0),
            ..Nodes::default()
        };
        session(s, Participants::Nodes(nodes), log)
    };
    // With and without the logger, alternated (A B A B) so drift on a
    // shared machine falls on both; the faster of each pair is kept.
    let mut with_log: Vec<railcosim_run::Summary> = Vec::new();
    let mut without: Vec<railcosim_run::Summary> = Vec::new();
    for _ in 0..2 {
        with_log.push(dist_run(false, true)?);
        without.push(dist_run(false, false)?);
    }
    let fastest = |v: Vec<railcosim_run::Summary>| {
        v.into_iter()
            .min_by(|a, b| a.wall_time_s.total_cmp(&b.wall_time_s))
            .expect("two runs")
    };
    let (spread, no_log) = (fastest(with_log), fastest(without));
    let pinned = dist_run(true, true).ok();
    let wheels = 4 * s.train.cars;
    let payload = 16 + 8 + wheels * 41;
    let (rtt, p90) = raw_round_trip(payload, 2000, None)?;
    let rtt_pinned = raw_round_trip(payload, 2000, Some(0)).ok().map(|r| r.0);
    let per = |x: &railcosim_run::Summary| x.wall_time_s / x.steps as f64 * 1e6;
    let d = Distributed {
        steps: inproc.steps,
        coupling_iterations_mean: inproc.coupling_iterations_mean,
        in_process_step_us: per(&inproc),
        distributed_step_us: per(&spread),
        distributed_no_log_step_us: per(&no_log),
        logger_cost_fraction: per(&spread) / per(&no_log) - 1.0,
        distributed_pinned_step_us: pinned.as_ref().map(per),
        payload_bytes: payload,
        raw_round_trip_median_us: rtt,
        raw_round_trip_p90_us: p90,
        raw_round_trip_pinned_median_us: rtt_pinned,
        bus_overhead_per_step_us: per(&spread) - per(&inproc),
        overhead_bound_us: 1.3 * inproc.round_trips_per_step * rtt,
        in_process_real_time_factor: inproc.real_time_factor,
        distributed_real_time_factor: spread.real_time_factor,
    };
    if spread.deterministic() != inproc.deterministic() {
        anyhow::bail!("the distributed summary differs from the in-process one");
    }
    outln!(
        "  in-process:            {:9.1} µs/step  (RTF {:.2}), {:.2} coupling iterations/step, {:.2} round trips/step",
        d.in_process_step_us,
        d.in_process_real_time_factor,
        d.coupling_iterations_mean,
        inproc.round_trips_per_step
    );
    outln!(
        "  distributed (spread):  {:9.1} µs/step  (RTF {:.2}); summary bit-identical to in-process",
        d.distributed_step_us,
        d.distributed_real_time_factor
    );
    outln!(
        "  distributed, no log:   {:9.1} µs/step: the MCAP logger costs the master {:+.1}% (target ≤ 3%)",
        d.distributed_no_log_step_us,
        100.0 * d.logger_cost_fraction
    );
    if let Some(p) = d.distributed_pinned_step_us {
        outln!("  distributed (1 core):  {:9.1} µs/step", p);
    }
    outln!(
        "  raw Zenoh round trip of {} B: median {:.1} µs, p90 {:.1} µs (spread){}",
        payload,
        rtt,
        p90,
        rtt_pinned
            .map(|r| format!(", median {r:.1} µs on one core"))
            .unwrap_or_default()
    );
    outln!(
        "  bus overhead per step: {:.1} µs against 1.3 × round trips per step × raw round trip = {:.1} µs (a window is one exchange: its commit goes out with the next advance)",
        d.bus_overhead_per_step_us,
        d.overhead_bound_us
    );
    Ok(d)
}

/// One crossing of `s` by a session of `participants` (with a log, in a
/// scratch directory, when `log`); its summary.
pub(crate) fn session(
    s: &Scenario,
    participants: Participants,
    log: bool,
) -> anyhow::Result<railcosim_run::Summary> {
    let dir = std::env::temp_dir().join(format!("railcosim-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let plan = Plan {
        participants,
        log: log.then(|| dir.join("bench.mcap")),
        ..Plan::in_process(s.clone())
    };
    Ok(railcosim_launch::supervise(&plan)?.summary)
}

/// The speed sweep of one track condition: wall time on 1 and on all cores,
/// the time per run against speed (a run's steps grow as 1/v), and the
/// prediction for a full 0-400 km/h curve at 10 km/h resolution.
fn sweep_bench(a: &BenchArgs, speeds: &str) -> Result<(), CliError> {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let run = railcosim_studies::sweep::SweepSpec {
        scenario_file: a.scenario.scenario.clone(),
        overrides: a.scenario.overrides(),
        vary: vec![format!("speed_kmh={speeds}")],
        jobs: None,
        shard: None,
        quiet: true,
        progress: None,
    };
    let mut by_jobs = Vec::new();
    let mut per_run: Vec<(f64, f64)> = Vec::new();
    let mut job_counts = match a.sweep_jobs.is_empty() {
        true if cores > 1 => vec![1, cores],
        true => vec![1],
        false => a.sweep_jobs.clone(),
    };
    if let Some(j) = job_counts.iter().find(|&&j| j == 0) {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--sweep-jobs {j}: a job count is at least 1"
        )));
    }
    job_counts.dedup();
    let first_jobs = job_counts[0];
    for jobs in job_counts {
        let plan = railcosim_studies::sweep::plan(&run).map_err(crate::studies::study_error)?;
        let t0 = Instant::now();
        let mut runs = Vec::new();
        railcosim_studies::sweep::execute(plan.points, jobs, true, None, |p, r| {
            let s = r.map_err(|e| {
                railcosim_studies::StudyError::Failed(format!("run {}: {e}", p.index))
            })?;
            runs.push((s.speed_kmh, s.wall_time_s));
            Ok(())
        })
        .map_err(crate::studies::study_error)?;
        let wall = t0.elapsed().as_secs_f64();
        if jobs == first_jobs {
            per_run = runs;
        }
        by_jobs.push((jobs, wall));
    }
    per_run.sort_by(|x, y| x.0.total_cmp(&y.0));
    // T(v) = c0 + c1/v by least squares (the steps of a run are (L/v)/dt).
    let inverse: Vec<(f64, f64)> = per_run.iter().map(|(v, t)| (1.0 / v, *t)).collect();
    let line = railcosim_studies::conclusions::line_fit(&inverse);
    let (c0, c1) = (line.intercept, line.slope);
    // The fit is of the runs' times under `first_jobs` concurrent jobs.
    let fit_full: f64 = (1..=40).map(|k| c0 + c1 / (10.0 * k as f64)).sum();
    let speedup = by_jobs
        .iter()
        .find(|b| b.0 == 1)
        .zip(by_jobs.iter().find(|b| b.0 == cores))
        .filter(|(one, all)| one.0 != all.0)
        .map(|(one, all)| one.1 / all.1);
    outln!("railcosim bench --sweep {speeds}: speed sweep of the base scenario's track condition");
    for (v, w) in &per_run {
        outln!("  {v:>6.0} km/h: {w:8.1} s per run ({first_jobs} job(s) at once)");
    }
    for (j, w) in &by_jobs {
        outln!(
            "  {j} job(s): {w:8.1} s wall for the {} runs",
            per_run.len()
        );
    }
    outln!("  fit of the time per run: T(v) = {c0:.1} s + {c1:.0} s·(km/h)/v");
    if let Some(sp) = speedup {
        outln!(
            "  speed-up from 1 to {cores} cores: {sp:.2}×; predicted full curve 10-400 km/h at 10 km/h (40 runs): {:.0} s on 1 core, {:.0} s on {cores} (target 300 s)",
            fit_full,
            fit_full / sp
        );
    } else {
        outln!(
            "  the fit summed over a full curve 10-400 km/h at 10 km/h: {fit_full:.0} s of run time at {first_jobs} job(s) at once"
        );
    }
    let speedup = speedup.unwrap_or(f64::NAN);
    let serial_full = fit_full;
    if let Some(p) = &a.json {
        crate::print::write_json(
            p,
            &serde_json::json!({
                "per_run": per_run, "by_jobs": by_jobs, "speedup": speedup,
                "fit_c0_s": c0, "fit_c1_s_kmh": c1,
                "predicted_full_curve_serial_s": serial_full,
                "predicted_full_curve_parallel_s": serial_full / speedup,
            }),
        )?;
    }
    Ok(())
}

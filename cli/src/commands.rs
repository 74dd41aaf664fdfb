//! The physics commands: run, modes, rubber, validate-scenario.

use crate::plot::{self, Chart, Limit, Series};
use crate::{CliError, ScenarioArgs};
use anyhow::{Context, Result};
use clap::Args;
use railcosim_cli::record::{whole_train_id, Recorded, SharedLog};
use railcosim_cli::runlog::{scenario_reply, RunLog};
use railcosim_cli::step_message;
use railcosim_cli::Progress;
use railcosim_comfort::comfort_label;
use railcosim_msgs::to_monitor::End;
use railcosim_msgs::{encode, PROTOCOL_VERSION};
use railcosim_run::Summary;
use railcosim_scenario::Scenario;
use railcosim_vehicle::rubber;
use std::cell::RefCell;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::Instant;

#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Write the summary as JSON.
    #[arg(long)]
    pub summary_json: Option<String>,
    /// Write time histories (bridge.csv, cars.csv, contacts.csv, irregularity.csv) here.
    #[arg(long)]
    pub csv: Option<String>,
    /// Run every participant in this process instead of as four nodes over Zenoh.
    #[arg(long)]
    pub in_process: bool,
    /// Run id of the distributed run (default: run-<pid>).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Pin every node of the distributed run to this CPU core (taskset): in
    /// strict lock-step only one node computes at a time.
    #[arg(long)]
    pub pin_core: Option<usize>,
    /// Split the train over this many built-in vehicle nodes (contiguous
    /// cars each, as even as possible); the summary is the same bits.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub vehicle_nodes: usize,
    /// Start this command (through `sh -c`) as the vehicle instead of the
    /// built-in vehicle node; repeat for several. `{run_id}`, `{connect}` and
    /// `{scenario}` in it are replaced (also given as RAILCOSIM_RUN_ID,
    /// RAILCOSIM_CONNECT, RAILCOSIM_SCENARIO); together the commands' vehicles
    /// must own every car once.
    #[arg(long, value_name = "COMMAND")]
    pub vehicle_cmd: Vec<String>,
    /// Write the run's MCAP log here (default: logs/<run-id>.mcap).
    #[arg(long)]
    pub out: Option<String>,
    /// Write no log (the distributed run then has no logger node).
    #[arg(long)]
    pub no_log: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl RunArgs {
    /// The run id: given, or run-<pid>.
    pub fn run_id(&self) -> String {
        self.run_id
            .clone()
            .unwrap_or_else(|| format!("run-{}", std::process::id()))
    }

    /// Where the log goes, unless --no-log.
    pub fn log_path(&self, run_id: &str) -> Option<String> {
        (!self.no_log).then(|| {
            self.out
                .clone()
                .unwrap_or_else(|| format!("logs/{run_id}.mcap"))
        })
    }
}

pub fn wall_clock() -> impl Fn() -> f64 {
    let t0 = Instant::now();
    move || t0.elapsed().as_secs_f64()
}

pub fn run(a: RunArgs) -> Result<(), CliError> {
    if !a.in_process {
        return crate::distributed::run(a);
    }
    let s = a.scenario.load()?;
    let total = s.run_steps();
    let run_id = a.run_id();
    // The same log as the distributed run's: the wire messages the vehicle
    // would exchange with the master, every step, the end.
    let log: SharedLog = Rc::new(RefCell::new(match a.log_path(&run_id) {
        Some(p) => Some(
            RunLog::create(
                Path::new(&p),
                &run_id,
                &scenario_reply(&s, a.scenario.scenario.as_deref(), &a.scenario.overrides()),
            )
            .map_err(CliError::Failed)?,
        ),
        None => None,
    }));
    let vehicle = railcosim_vehicle::build(&s)
        .map_err(|e| CliError::BadInput(anyhow::anyhow!("vehicle: {e}")))?;
    let vehicle =
        Recorded::new(vehicle, &whole_train_id(&s), log.clone()).map_err(CliError::Failed)?;
    let mut progress = Progress::new(total, a.quiet);
    let clock = wall_clock();
    let mut log_error: Option<anyhow::Error> = None;
    let dt = s.run.dt_s;
    let result = railcosim_run::drive(
        &s,
        vec![Box::new(vehicle)],
        a.csv.is_some(),
        &mut |r, _| {
            if let Some(l) = log.borrow_mut().as_mut() {
                if log_error.is_none() {
                    if let Err(e) = l.push("to_monitor/step", encode(&step_message(r, dt))) {
                        log_error = Some(e);
                    }
                }
            }
            progress.update(r.step)
        },
        &clock,
    );
    let end = match &result {
        Ok(o) => End {
            protocol: PROTOCOL_VERSION,
            ok: true,
            steps: o.summary.steps,
            reason: String::new(),
            summary_json: serde_json::to_string_pretty(&o.summary).context("summary")?,
        },
        Err(e) => End {
            protocol: PROTOCOL_VERSION,
            ok: false,
            steps: 0,
            reason: e.to_string(),
            summary_json: String::new(),
        },
    };
    if let Some(mut l) = log.borrow_mut().take() {
        l.push("control/end", encode(&end))
            .map_err(CliError::Failed)?;
        l.finish(end.ok).map_err(CliError::Failed)?;
    }
    if let Some(e) = log_error {
        return Err(CliError::Failed(e.context("writing the log")));
    }
    let outcome =
        result.map_err(|e| CliError::Failed(anyhow::Error::new(e).context("the run failed")))?;
    progress.finish();
    out!("{}", format_summary(&s, &outcome.summary));
    if let Some(p) = &a.summary_json {
        write_json(p, &outcome.summary)?;
    }
    if let (Some(dir), Some(h)) = (&a.csv, &outcome.history) {
        railcosim_cli::histories::write(Path::new(dir), h)
            .with_context(|| format!("writing CSV to {dir}"))?;
    }
    Ok(())
}

pub fn write_json(path: &str, value: &impl serde::Serialize) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(value).context("serialising JSON")?;
    std::fs::write(path, text + "\n").with_context(|| format!("writing {path}"))?;
    Ok(())
}

pub fn format_summary(s: &Scenario, r: &Summary) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "railcosim run: {}", s.name);
    let _ = writeln!(
        o,
        "  vehicle {} x {} cars, {:.1} km/h, track {} class {}, bridge {}{}",
        r.vehicle,
        s.train.cars,
        r.speed_kmh,
        if s.track.present {
            format!("{:?}", s.track.model).to_lowercase()
        } else {
            "absent".into()
        },
        s.track.irregularity.label(),
        if s.bridge.rigid {
            "rigid".to_string()
        } else {
            format!("{:?}", s.bridge.support).to_lowercase()
        },
        if s.bridge.support == railcosim_scenario::BridgeSupport::Elastic {
            format!(" (γ_sup = {})", s.bridge.support_ratio)
        } else {
            String::new()
        },
    );
    let _ = writeln!(o, "  scenario digest {}", r.scenario_digest);
    let _ = writeln!(o, "  car  point    max acc (m/s²)   W_z    dominant (Hz)");
    for c in &r.cars {
        for (name, p) in [
            ("centre", &c.centre),
            ("front", &c.front),
            ("rear", &c.rear),
        ] {
            let _ = writeln!(
                o,
                "  {:>3}  {:<7} {:>14.4} {:>7.3} {:>12.3}",
                c.car, name, p.max_acc_ms2, p.sperling_wz, p.dominant_freq_hz
            );
        }
    }
    let g = 9.81;
    let _ = writeln!(
        o,
        "  train worst: max acc {:.4} m/s² ({:.3} g; limits 0.05 g SNCF, 1 m/s² Eurocode), W_z {:.3} in car {} ({}), dominant {:.3} Hz",
        r.max_acc_ms2,
        r.max_acc_ms2 / g,
        r.sperling_wz,
        r.worst_car,
        comfort_label(r.sperling_wz),
        r.dominant_freq_hz
    );
    let _ = writeln!(
        o,
        "  bridge midspan: max deflection {:.3} mm, max acceleration {:.4} m/s²",
        r.bridge_midspan_max_deflection_m * 1e3,
        r.bridge_midspan_max_acc_ms2
    );
    let _ = writeln!(
        o,
        "  contact losses: {} ({} wheelset-steps out of contact)",
        r.contact_losses, r.contact_loss_steps
    );
    let _ = writeln!(
        o,
        "  coupling: {:.2} iterations mean, {} max, worst residual {:.2e}, {} steps unconverged",
        r.coupling_iterations_mean,
        r.coupling_iterations_max,
        r.coupling_residual_max,
        r.coupling_unconverged_steps
    );
    let _ = writeln!(
        o,
        "  {} steps of {} s = {:.3} s simulated in {:.2} s wall (real-time factor {:.2})",
        r.steps, r.dt_s, r.sim_time_s, r.wall_time_s, r.real_time_factor
    );
    o
}

#[derive(serde::Serialize)]
struct ModeJson {
    freq_hz: f64,
    description: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    damped_freq_hz: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    damping_ratio: Option<f64>,
}

pub fn modes(args: &ScenarioArgs, json: bool) -> Result<(), CliError> {
    let s = args.load()?;
    let vehicle = railcosim_vehicle::modes::vehicle_modes(&s);
    let bridge = railcosim_track_bridge::bridge_modes(&s);
    if json {
        let v: Vec<ModeJson> = vehicle
            .iter()
            .map(|m| ModeJson {
                freq_hz: m.freq_hz,
                description: m.description.clone(),
                damped_freq_hz: m.damped_freq_hz,
                damping_ratio: m.damping_ratio,
            })
            .collect();
        let b: Vec<ModeJson> = bridge
            .iter()
            .map(|m| ModeJson {
                freq_hz: m.freq_hz,
                description: m.description.clone(),
                damped_freq_hz: None,
                damping_ratio: None,
            })
            .collect();
        let out = serde_json::json!({ "vehicle": v, "bridge": b });
        outln!("{}", serde_json::to_string_pretty(&out).context("JSON")?);
        return Ok(());
    }
    outln!("Vehicle ({}, one car on a rigid rail, wheelsets on the linearised Hertz contact; suspension at its type-1 values)", s.train.model);
    outln!(
        "  {:>9}  {:>10}  {:>6}  description",
        "f (Hz)",
        "damped",
        "ζ"
    );
    for m in &vehicle {
        let d = m
            .damped_freq_hz
            .map(|d| format!("{d:10.3}"))
            .unwrap_or_else(|| format!("{:>10}", "-"));
        let z = m
            .damping_ratio
            .map(|z| format!("{z:6.3}"))
            .unwrap_or_else(|| format!("{:>6}", "-"));
        outln!("  {:9.3}  {d}  {z}  {}", m.freq_hz, m.description);
    }
    if vehicle.is_empty() {
        outln!("  (a moving-force model has no modes)");
    }
    let c = &s.train.car;
    outln!(
        "  bogie-passing frequency v/(2 L_c) at {:.1} km/h: {:.3} Hz",
        s.run.speed_kmh,
        s.run.speed_ms() / (2.0 * c.half_bogie_distance_m)
    );
    outln!(
        "Bridge ({})",
        if s.bridge.rigid {
            "rigid: no modes"
        } else {
            "Timoshenko beam"
        }
    );
    for m in &bridge {
        outln!("  {:9.3}  {}", m.freq_hz, m.description);
    }
    Ok(())
}

pub fn rubber(args: &ScenarioArgs, out: &str) -> Result<(), CliError> {
    let s = args.load()?;
    let car = &s.train.car;
    let dir = PathBuf::from(out);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {out}"))?;
    let grid = &s.train.rubber_calibration;
    let mut csv = String::from("suspension,frequency_hz,amplitude_m,displacement_m,force_n\n");
    for (which, shape, k, c) in [
        (
            "secondary",
            &s.train.rubber_secondary,
            car.secondary_stiffness_n_per_m,
            car.secondary_damping_ns_per_m,
        ),
        (
            "primary",
            &s.train.rubber_primary,
            car.primary_stiffness_n_per_m,
            car.primary_damping_ns_per_m,
        ),
    ] {
        let cal = rubber::calibrate(shape, grid, k, c)
            .map_err(|e| CliError::BadInput(anyhow::anyhow!("{which}: {e}")))?;
        let p = cal.params;
        outln!(
            "Berg rubber element, {which} suspension (used by suspension type {})",
            if which == "secondary" { 2 } else { 3 }
        );
        outln!(
            "  shape (scenario): x2 = {:.3e} m, F_fmax/(k_e x2) = {}, tau = c_v/k_v = {:.3e} s",
            shape.friction_x2_m,
            shape.friction_force_ratio,
            shape.maxwell_tau_s
        );
        outln!("  calibrated: k_e = {:.4e} N/m, F_fmax = {:.4e} N, k_v = {:.4e} N/m, c_v = {:.4e} N·s/m", p.k_e, p.f_fmax, p.k_v, p.c_v);
        outln!(
            "  equivalent linear averaged over 0-{} mm, 0-{} Hz ({}x{} midpoints): k = {:.4e} N/m (type 1: {:.4e}), c = {:.4e} N·s/m (type 1: {:.4e})",
            grid.max_amplitude_m * 1e3,
            grid.max_frequency_hz,
            grid.amplitude_points,
            grid.frequency_points,
            cal.mean_k,
            k,
            cal.mean_c,
            c
        );
        let mut series = Vec::new();
        let amp = 1e-3;
        outln!("  at 1 mm amplitude:  f (Hz)   k_eq (N/m)    c_eq (N·s/m)   energy/cycle (J)");
        for f in [1.0, 5.0, 10.0, 20.0] {
            let l = rubber::harmonic_loop(&p, amp, f, 10, 400);
            outln!(
                "                     {f:6.1}   {:.4e}    {:.4e}    {:.4e}",
                l.k_eq,
                l.c_eq,
                l.energy_j
            );
            for (x, fo) in l.displacement_m.iter().zip(&l.force_n) {
                let _ = writeln!(csv, "{which},{f},{amp},{x:e},{fo:e}");
            }
            series.push(Series {
                name: format!("{f} Hz"),
                points: l
                    .displacement_m
                    .iter()
                    .zip(&l.force_n)
                    .map(|(x, fo)| (x * 1e3, fo / 1e3))
                    .collect(),
            });
        }
        let stem = dir.join(format!("rubber_loops_{which}"));
        plot::write(
            &stem,
            &Chart {
                title: &format!("Berg rubber element ({which}), 1 mm amplitude (seed Fig. 5)"),
                x_label: "displacement (mm)",
                y_label: "force (kN)",
                series,
                limits: Vec::<Limit>::new(),
            },
        )?;
        outln!("  loops: {}.png, {}.svg", stem.display(), stem.display());
    }
    let csv_path = dir.join("rubber_loops.csv");
    std::fs::write(&csv_path, csv).with_context(|| format!("writing {}", csv_path.display()))?;
    outln!("loops CSV: {}", csv_path.display());
    Ok(())
}

pub fn validate(file: &str, set: &[String]) -> Result<(), CliError> {
    let s = Scenario::load(Some(file), set).map_err(|e| CliError::BadInput(e.into()))?;
    outln!(
        "{file}: valid ({}; digest {}; {} steps)",
        s.name,
        s.digest(),
        s.run_steps()
    );
    Ok(())
}

//! The physics commands that run no crossing: modes, rubber, validate-scenario.

use crate::{CliError, ScenarioArgs};
use anyhow::Context;
use railcosim_scenario::Scenario;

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

pub fn rubber(args: &railcosim_args::ScenarioFileArgs, out: &str) -> Result<(), CliError> {
    let s = args.load()?;
    let dir = std::path::PathBuf::from(out);
    let reports =
        railcosim_studies::rubber::write(&s, &dir).map_err(crate::studies::study_error)?;
    let grid = &s.train.rubber_calibration;
    for r in &reports {
        let (shape, p) = (&r.shape, &r.params);
        outln!(
            "Berg rubber element, {} suspension (used by suspension type {})",
            r.which,
            r.suspension_type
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
            r.mean_k,
            r.linear_k,
            r.mean_c,
            r.linear_c
        );
        outln!("  at 1 mm amplitude:  f (Hz)   k_eq (N/m)    c_eq (N·s/m)   energy/cycle (J)");
        for l in &r.loops {
            outln!(
                "                     {:6.1}   {:.4e}    {:.4e}    {:.4e}",
                l.frequency_hz,
                l.k_eq_n_per_m,
                l.c_eq_ns_per_m,
                l.energy_j
            );
        }
        outln!("  loops: {}.png, {}.svg", r.plot_stem, r.plot_stem);
    }
    outln!("loops CSV: {}", dir.join("rubber_loops.csv").display());
    Ok(())
}

pub fn validate(file: &str, set: &[String]) -> Result<(), CliError> {
    let s = Scenario::load(Some(file), set).map_err(|e| CliError::BadInput(e.into()))?;
    let e = s.estimate();
    outln!(
        "{file}: valid ({}; digest {}; {} steps; about {:.0} MB: an irregularity grid of {} samples, {:.0} rail nodes)",
        s.name,
        s.digest(),
        s.run_steps(),
        e.memory_bytes / 1e6,
        e.irregularity_samples,
        e.rail_nodes
    );
    Ok(())
}

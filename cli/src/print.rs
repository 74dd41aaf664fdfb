//! How results are printed: the run summary as text, JSON files.

use crate::CliError;
use anyhow::Context;
use railcosim_comfort::comfort_label;
use railcosim_run::Summary;
use railcosim_scenario::Scenario;
use std::fmt::Write as _;

pub fn write_json(path: &str, value: &impl serde::Serialize) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(value).context("serialising JSON")?;
    std::fs::write(path, text + "\n").with_context(|| format!("writing {path}"))?;
    Ok(())
}

pub fn format_summary(s: &Scenario, r: &Summary) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "railcosim run: {}", r.run_description);
    if s.name != r.run_description {
        let _ = writeln!(o, "  from scenario: {}", s.name);
    }
    let _ = writeln!(o, "  model: {}", r.vehicle);
    let _ = writeln!(o, "  scenario digest {}", r.scenario_digest);
    let _ = writeln!(
        o,
        "  car  point    max acc (m/s²)   W_z    dominant (Hz)   Wb rms   C_Cz   Wk rms   VDV (m/s^1.75)  EN 1990"
    );
    for c in &r.cars {
        for (name, p) in [
            ("centre", &c.centre),
            ("front", &c.front),
            ("rear", &c.rear),
        ] {
            let st = &p.standards;
            let _ = writeln!(
                o,
                "  {:>3}  {:<7} {:>14.4} {:>7.3} {:>12.3} {:>10.4} {:>6.4} {:>8.4} {:>10.4}      {}",
                c.car,
                name,
                p.max_acc_ms2,
                p.sperling_wz,
                p.dominant_freq_hz,
                st.en12299_wb_rms_ms2,
                st.en12299_cc_z_ms2,
                st.iso2631_wk_rms_ms2,
                st.iso2631_vdv_ms175,
                st.en1990_comfort_level.label()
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
    let st = &r.standards;
    let window = if st.en12299_cc_z_full_window {
        "largest 5 s window"
    } else {
        "the whole crossing: shorter than one 5 s window"
    };
    let crest = if st.iso2631_crest_factor > railcosim_comfort::standards::CREST_FACTOR_LIMIT {
        "above 9: the VDV is the measure"
    } else {
        "at most 9: the r.m.s. is the measure"
    };
    let _ = writeln!(
        o,
        "  standards, train worst: EN 12299 Wb r.m.s. {:.4} m/s², C_Cz {:.4} m/s² ({window}); ISO 2631-1 Wk r.m.s. {:.4} m/s², VDV {:.4} m/s^1.75, crest factor {:.2} ({crest}); EN 1990 A2 passenger comfort: {} (b_v {:.3} m/s²; very good ≤ 1.0, good ≤ 1.3, acceptable ≤ 2.0)",
        st.en12299_wb_rms_ms2,
        st.en12299_cc_z_ms2,
        st.iso2631_wk_rms_ms2,
        st.iso2631_vdv_ms175,
        st.iso2631_crest_factor,
        st.en1990_comfort_level.label(),
        r.max_acc_ms2
    );
    let _ = writeln!(
        o,
        "  bridge midspan: max deflection {:.3} mm, max acceleration {:.4} m/s² unfiltered (every mode of the model)",
        r.bridge_midspan_max_deflection_m * 1e3,
        r.bridge_midspan_max_acc_ms2
    );
    if r.bridge_deck_cutoff_hz > 0.0 {
        let _ = writeln!(
            o,
            "  EN 1990 A2.4.4.2.1 deck acceleration: {:.4} m/s² up to {:.1} Hz, limit {} m/s² ({}): {}",
            r.bridge_deck_acc_en1990_ms2,
            r.bridge_deck_cutoff_hz,
            r.bridge_deck_acc_limit_ms2,
            if s.track.present {
                "ballasted track"
            } else {
                "no track modelled: direct fastening"
            },
            if r.bridge_deck_acc_ok { "ok" } else { "EXCEEDED" }
        );
    }
    let _ = writeln!(
        o,
        "  contact losses: {} ({} wheelset-steps out of contact)",
        r.contact_losses, r.contact_loss_steps
    );
    let _ = writeln!(
        o,
        "  coupling: {:.2} iterations mean, {} max, worst residual {:.2e}, {} steps unconverged; windows of {} steps, {:.3} round trips to the vehicles per step",
        r.coupling_iterations_mean,
        r.coupling_iterations_max,
        r.coupling_residual_max,
        r.coupling_unconverged_steps,
        r.coupling_window_steps,
        r.round_trips_per_step
    );
    if let Some(e) = r.vehicle_explicit_residual_max {
        let _ = writeln!(
            o,
            "  explicit coupling of the vehicle (--fmu-explicit): forces stepped with vs converged differ by up to {e:.2e} of the static load"
        );
    }
    let _ = writeln!(
        o,
        "  {} steps of {} s = {:.3} s simulated in {:.2} s wall (real-time factor {:.2})",
        r.steps, r.dt_s, r.sim_time_s, r.wall_time_s, r.real_time_factor
    );
    o
}

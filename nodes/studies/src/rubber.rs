//! The Berg rubber element of the seed's Fig. 5: calibrated parameters,
//! equivalent linear values, and force-displacement loops (CSV, PNG, SVG).

use crate::plot::{self, Chart, Series};
use crate::{io, write_csv, StudyError};
use railcosim_scenario::Scenario;
use railcosim_vehicle::rubber;
use std::path::Path;

/// One loop's numbers at 1 mm amplitude.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopRow {
    pub frequency_hz: f64,
    pub k_eq_n_per_m: f64,
    pub c_eq_ns_per_m: f64,
    pub energy_j: f64,
}

/// One suspension's element: calibration and loops.
#[derive(Debug, Clone)]
pub struct RubberReport {
    /// "secondary" or "primary".
    pub which: &'static str,
    /// The suspension type that uses it (2 or 3).
    pub suspension_type: u8,
    pub shape: railcosim_scenario::RubberShape,
    pub params: rubber::BergParams,
    pub mean_k: f64,
    pub mean_c: f64,
    /// The type-1 values it is calibrated to.
    pub linear_k: f64,
    pub linear_c: f64,
    pub loops: Vec<LoopRow>,
    /// The plot's stem (`.png`, `.svg`).
    pub plot_stem: String,
}

/// Amplitude of the drawn loops (m).
pub const LOOP_AMPLITUDE_M: f64 = 1e-3;

/// Calibrate both elements of `s`, draw their loops into `dir`, and write
/// `dir/rubber_loops.csv`.
pub fn write(s: &Scenario, dir: &Path) -> Result<Vec<RubberReport>, StudyError> {
    let car = &s.train.car;
    std::fs::create_dir_all(dir).map_err(|e| io(dir.display(), e))?;
    let grid = &s.train.rubber_calibration;
    let mut rows = Vec::new();
    let mut reports = Vec::new();
    for (which, suspension_type, shape, k, c) in [
        (
            "secondary",
            2,
            &s.train.rubber_secondary,
            car.secondary_stiffness_n_per_m,
            car.secondary_damping_ns_per_m,
        ),
        (
            "primary",
            3,
            &s.train.rubber_primary,
            car.primary_stiffness_n_per_m,
            car.primary_damping_ns_per_m,
        ),
    ] {
        let cal = rubber::calibrate(shape, grid, k, c)
            .map_err(|e| StudyError::Input(format!("{which}: {e}")))?;
        let p = cal.params;
        let mut series = Vec::new();
        let mut loops = Vec::new();
        let amp = LOOP_AMPLITUDE_M;
        for f in [1.0, 5.0, 10.0, 20.0] {
            let l = rubber::harmonic_loop(&p, amp, f, 10, 400);
            loops.push(LoopRow {
                frequency_hz: f,
                k_eq_n_per_m: l.k_eq,
                c_eq_ns_per_m: l.c_eq,
                energy_j: l.energy_j,
            });
            for (x, fo) in l.displacement_m.iter().zip(&l.force_n) {
                rows.push(vec![
                    which.to_string(),
                    f.to_string(),
                    amp.to_string(),
                    format!("{x:e}"),
                    format!("{fo:e}"),
                ]);
            }
            series.push(Series::new(
                format!("{f} Hz"),
                l.displacement_m
                    .iter()
                    .zip(&l.force_n)
                    .map(|(x, fo)| (x * 1e3, fo / 1e3))
                    .collect(),
            ));
        }
        let stem = dir.join(format!("rubber_loops_{which}"));
        plot::write(
            &stem,
            &Chart {
                title: &format!("Berg rubber element ({which}), 1 mm amplitude (seed Fig. 5)"),
                x_label: "displacement (mm)",
                y_label: "force (kN)",
                series,
                limits: Vec::new(),
                ..Default::default()
            },
        )?;
        reports.push(RubberReport {
            which,
            suspension_type,
            shape: shape.clone(),
            params: p,
            mean_k: cal.mean_k,
            mean_c: cal.mean_c,
            linear_k: k,
            linear_c: c,
            loops,
            plot_stem: stem.display().to_string(),
        });
    }
    write_csv(
        &dir.join("rubber_loops.csv"),
        &[
            "suspension",
            "frequency_hz",
            "amplitude_m",
            "displacement_m",
            "force_n",
        ],
        rows,
    )?;
    Ok(reports)
}

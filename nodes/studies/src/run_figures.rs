//! The figures of one run (`run --plots DIR`, `export --plots DIR`), PNG and
//! SVG: the midspan deflection, the deck acceleration raw and as EN 1990
//! counts it with its limit, the worst car's body accelerations, the
//! contact forces with the losses marked, and the Sperling-weighted spectrum
//! with the dominant frequency marked.

use crate::plot::{self, Chart, Limit, Series};
use crate::StudyError;
use railcosim_comfort::{sperling_weight, standards, Monitor};
use railcosim_scenario::Scenario;
use rustfft::{num_complex::Complex, FftPlanner};
use std::path::{Path, PathBuf};

/// A run's histories, one entry per committed step (SI units).
#[derive(Debug, Clone, Default)]
pub struct RunSeries {
    pub t_s: Vec<f64>,
    pub midspan_deflection_m: Vec<f64>,
    pub midspan_acc_ms2: Vec<f64>,
    /// Per step, per car: (centre, front, rear) vertical accelerations.
    pub cars: Vec<Vec<(f64, f64, f64)>>,
    /// Per step, per wheelset (N).
    pub contact_forces_n: Vec<Vec<f64>>,
}

/// Most points drawn per curve: a figure of 10⁵ segments says no more than
/// one of 4 000 (each point kept is the extreme of its stride, so peaks stay).
const MAX_POINTS: usize = 4000;

fn thin(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    let n = x.len().min(y.len());
    let stride = n.div_ceil(MAX_POINTS).max(1);
    (0..n)
        .step_by(stride)
        .map(|i| {
            let end = (i + stride).min(n);
            let k = (i..end)
                .max_by(|&a, &b| y[a].abs().total_cmp(&y[b].abs()))
                .unwrap_or(i);
            (x[k], y[k])
        })
        .collect()
}

/// Write the five figures into `dir`; returns the stems written.
pub fn write_run_figures(
    r: &RunSeries,
    s: &Scenario,
    dir: &Path,
) -> Result<Vec<PathBuf>, StudyError> {
    let n = r.t_s.len();
    if n < 2 {
        return Err(StudyError::Input(format!(
            "{n} committed steps: nothing to plot"
        )));
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| StudyError::Failed(format!("{}: {e}", dir.display())))?;
    let dt = s.run.dt_s;
    let fs = 1.0 / dt;
    let mut written = Vec::new();
    let mut out = |name: &str, c: Chart| -> Result<(), StudyError> {
        let stem = dir.join(name);
        plot::write(&stem, &c)?;
        written.push(stem);
        Ok(())
    };

    // 1. Midspan deflection (mm, downward positive as the model's w).
    let mm: Vec<f64> = r.midspan_deflection_m.iter().map(|w| w * 1e3).collect();
    out(
        "midspan_deflection",
        Chart {
            title: "Bridge midspan deflection",
            x_label: "time (s)",
            y_label: "deflection (mm)",
            series: vec![Series::new("midspan".to_string(), thin(&r.t_s, &mm))],
            limits: vec![],
            ..Default::default()
        },
    )?;

    // 2. Deck acceleration: raw, and EN 1990's (zero-phase low pass at its cut-off).
    let (cutoff, limit) = railcosim_run::deck_cutoff_and_limit(s);
    let mut series = vec![Series::new(
        "unfiltered (every mode of the model)".to_string(),
        thin(&r.t_s, &r.midspan_acc_ms2),
    )];
    if let Some(fc) = cutoff {
        let f = standards::zero_phase_low_pass(&r.midspan_acc_ms2, fs, fc);
        series.push(Series::new(
            format!("EN 1990 A2: up to {fc:.1} Hz"),
            thin(&r.t_s, &f),
        ));
    }
    out(
        "deck_acceleration",
        Chart {
            title: "Bridge deck acceleration at midspan",
            x_label: "time (s)",
            y_label: "acceleration (m/s²)",
            series,
            limits: vec![
                Limit {
                    name: format!("EN 1990 limit ±{limit} m/s²"),
                    y: limit,
                },
                Limit {
                    name: format!("−{limit} m/s²"),
                    y: -limit,
                },
            ],
            ..Default::default()
        },
    )?;

    // 3. The worst car (largest W_z over its points): its three accelerations.
    let cars = r.cars.first().map(|c| c.len()).unwrap_or(0);
    let mut m = Monitor::new(cars, dt);
    for step in &r.cars {
        m.push(step);
    }
    let per_car = m.summarize();
    let worst = per_car
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.worst().sperling_wz.total_cmp(&b.1.worst().sperling_wz))
        .map(|(i, _)| i)
        .unwrap_or(0);
    let point = |k: usize| -> Vec<f64> {
        r.cars
            .iter()
            .map(|c| c.get(worst).map(|p| [p.0, p.1, p.2][k]).unwrap_or(0.0))
            .collect()
    };
    let title = format!(
        "Car-body vertical acceleration, car {} (largest W_z)",
        worst + 1
    );
    out(
        "car_accelerations",
        Chart {
            title: &title,
            x_label: "time (s)",
            y_label: "acceleration (m/s²)",
            series: ["centre", "front bogie", "rear bogie"]
                .iter()
                .enumerate()
                .map(|(k, name)| Series::new(name.to_string(), thin(&r.t_s, &point(k))))
                .collect(),
            limits: vec![Limit {
                name: "1 m/s²: EN 1990 'very good'".into(),
                y: 1.0,
            }],
            ..Default::default()
        },
    )?;

    // 4. Contact forces: the leading wheelset's and the smallest of all; a
    // loss of contact is where the smallest reaches 0.
    let lead: Vec<f64> = r
        .contact_forces_n
        .iter()
        .map(|f| f.first().copied().unwrap_or(0.0) / 1e3)
        .collect();
    let least: Vec<f64> = r
        .contact_forces_n
        .iter()
        .map(|f| f.iter().copied().fold(f64::MAX, f64::min).min(1e12) / 1e3)
        .collect();
    let losses = r
        .contact_forces_n
        .iter()
        .filter(|f| f.iter().any(|&x| x <= 0.0))
        .count();
    let lost_title =
        format!("Wheel-rail contact forces ({losses} steps with a wheelset out of contact)");
    out(
        "contact_forces",
        Chart {
            title: &lost_title,
            x_label: "time (s)",
            y_label: "contact force (kN)",
            series: vec![
                Series::new("leading wheelset".to_string(), thin(&r.t_s, &lead)),
                Series::new(
                    "smallest of all wheelsets".to_string(),
                    thin(&r.t_s, &least),
                ),
            ],
            limits: vec![Limit {
                name: "0 kN: contact lost".into(),
                y: 0.0,
            }],
            ..Default::default()
        },
    )?;

    // 5. The Sperling-weighted amplitude spectrum of the worst car's worst
    // point, up to 30 Hz, with its dominant frequency.
    let c = &per_car[worst.min(per_car.len().saturating_sub(1))];
    let pts = [c.centre, c.front, c.rear];
    let k = (0..3)
        .max_by(|&a, &b| pts[a].sperling_wz.total_cmp(&pts[b].sperling_wz))
        .unwrap_or(0);
    let x = point(k);
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let len = x.len().next_power_of_two();
    let mut buf: Vec<Complex<f64>> = x.iter().map(|v| Complex::new(v - mean, 0.0)).collect();
    buf.resize(len, Complex::new(0.0, 0.0));
    FftPlanner::new().plan_fft_forward(len).process(&mut buf);
    let df = fs / len as f64;
    let spectrum: Vec<(f64, f64)> = (1..=len / 2)
        .map(|i| i as f64 * df)
        .take_while(|&f| f <= 30.0)
        .map(|f| {
            let i = (f / df).round() as usize;
            (f, 2.0 * buf[i].norm() / x.len() as f64 * sperling_weight(f))
        })
        .collect();
    let top = spectrum.iter().map(|p| p.1).fold(0.0f64, f64::max);
    let fd = pts[k].dominant_freq_hz;
    let name = ["centre", "front bogie", "rear bogie"][k];
    let title = format!("Sperling-weighted spectrum, car {} {name}", worst + 1);
    out(
        "weighted_spectrum",
        Chart {
            title: &title,
            x_label: "frequency (Hz)",
            y_label: "weighted amplitude (m/s²)",
            series: vec![
                Series::new(format!("W_z {:.2}", pts[k].sperling_wz), spectrum),
                Series::new(format!("dominant {fd:.2} Hz"), vec![(fd, 0.0), (fd, top)]),
            ],
            limits: vec![],
            ..Default::default()
        },
    )?;
    Ok(written)
}

//! Natural frequencies and mode shapes of one car on a rigid rail (wheelsets
//! on their linearised Hertz springs, docs/MODEL.md §3), with the suspension at
//! its type-1 (equivalent linear) values.

use crate::sks300::Car;
use crate::SprungMasses;
use nalgebra::{DMatrix, DVector};
use railcosim_scenario::{Scenario, VehicleKind};
use std::f64::consts::PI;

#[derive(Debug, Clone, PartialEq)]
pub struct Mode {
    /// Undamped natural frequency (Hz).
    pub freq_hz: f64,
    /// Damped frequency (Hz) and damping ratio of the state-space eigenvalue
    /// whose |λ| is nearest this mode's ω (within 30%); None when no
    /// oscillatory eigenvalue is near (an overdamped mode).
    pub damped_freq_hz: Option<f64>,
    pub damping_ratio: Option<f64>,
    pub description: String,
    /// Mass-normalised shape.
    pub shape: Vec<f64>,
}

/// Undamped modes of M ẍ + K x = 0 with M diagonal, sorted by frequency:
/// the symmetric problem M^-½ K M^-½ y = ω² y.
pub fn undamped(m: &DMatrix<f64>, k: &DMatrix<f64>) -> Vec<(f64, DVector<f64>)> {
    let n = m.nrows();
    let inv_sqrt: Vec<f64> = (0..n).map(|i| 1.0 / m[(i, i)].sqrt()).collect();
    let a = DMatrix::from_fn(n, n, |i, j| k[(i, j)] * inv_sqrt[i] * inv_sqrt[j]);
    let eig = a.symmetric_eigen();
    let mut out: Vec<(f64, DVector<f64>)> = (0..n)
        .map(|c| {
            let w2 = eig.eigenvalues[c].max(0.0);
            let y = eig.eigenvectors.column(c);
            let x = DVector::from_fn(n, |i, _| y[i] * inv_sqrt[i]);
            (w2.sqrt() / (2.0 * PI), x)
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// Oscillatory eigenvalues of the first-order form, as (|λ|/2π Hz, damped
/// frequency Hz, damping ratio), sorted by |λ|.
pub fn damped(m: &DMatrix<f64>, c: &DMatrix<f64>, k: &DMatrix<f64>) -> Vec<(f64, f64, f64)> {
    let n = m.nrows();
    let minv = DMatrix::from_fn(n, n, |i, j| if i == j { 1.0 / m[(i, i)] } else { 0.0 });
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, n), (n, n)).fill_with_identity();
    a.view_mut((n, 0), (n, n)).copy_from(&(-&minv * k));
    a.view_mut((n, n), (n, n)).copy_from(&(-&minv * c));
    let mut out: Vec<(f64, f64, f64)> = a
        .complex_eigenvalues()
        .iter()
        .filter(|l| l.im > 1e-9)
        .map(|l| (l.norm() / (2.0 * PI), l.im / (2.0 * PI), -l.re / l.norm()))
        .collect();
    out.sort_by(|p, q| p.0.total_cmp(&q.0));
    out
}

/// Name a mode by where its kinetic energy is.
fn describe_sks300(x: &DVector<f64>, m: &DMatrix<f64>) -> String {
    let e: Vec<f64> = (0..x.len()).map(|i| m[(i, i)] * x[i] * x[i]).collect();
    let total: f64 = e.iter().sum();
    let groups: [(&str, f64); 5] = [
        ("car-body bounce", e[0]),
        ("car-body pitch", e[1]),
        ("bogie bounce", e[2] + e[4]),
        ("bogie pitch", e[3] + e[5]),
        ("wheelset bounce", e[6..10].iter().sum()),
    ];
    let (name, share) = groups
        .iter()
        .cloned()
        .fold(("", -1.0), |b, g| if g.1 > b.1 { g } else { b });
    let phase = match name {
        "bogie bounce" => Some(x[2] * x[4]),
        "bogie pitch" => Some(x[3] * x[5]),
        "wheelset bounce" => Some((x[6] + x[7]) * (x[8] + x[9])),
        _ => None,
    };
    let phase = match phase {
        Some(p) if p > 0.0 => ", front and rear in phase",
        Some(_) => ", front and rear in antiphase",
        None => "",
    };
    format!(
        "{name}{phase} ({:.0}% of kinetic energy)",
        100.0 * share / total
    )
}

/// The vehicle's modes for the scenario's model (one car: all cars are
/// identical and uncoupled).
pub fn vehicle_modes(s: &Scenario) -> Vec<Mode> {
    let kc = s.linear_contact_stiffness_n_per_m();
    match s.train.model {
        VehicleKind::MovingForce => Vec::new(),
        VehicleKind::Sks300 => {
            let (m, mut k, c) = Car::equivalent_linear(s);
            for j in 6..10 {
                k[(j, j)] += kc;
            }
            let und = undamped(&m, &k);
            let dmp = damped(&m, &c, &k);
            modes_from(&m, und, dmp, describe_sks300)
        }
        VehicleKind::SprungMass => {
            let sm = SprungMasses::new(s).expect("valid scenario");
            let (m, c, k) = sm.matrices();
            let mut k = k.clone();
            k[(1, 1)] += kc;
            let und = undamped(m, &k);
            let dmp = damped(m, c, &k);
            modes_from(m, und, dmp, |x, _| {
                if x[0].abs() * 10.0 > x[1].abs() {
                    "sprung-mass bounce".to_string()
                } else {
                    "wheelset bounce on the contact".to_string()
                }
            })
        }
    }
}

/// Modes whose frequencies agree to this (relative) are one degenerate
/// frequency: any combination of their shapes is a mode too, so naming each
/// one's phase pattern would be arbitrary.
const DEGENERATE: f64 = 1e-6;

fn modes_from(
    m: &DMatrix<f64>,
    und: Vec<(f64, DVector<f64>)>,
    dmp: Vec<(f64, f64, f64)>,
    describe: impl Fn(&DVector<f64>, &DMatrix<f64>) -> String,
) -> Vec<Mode> {
    let mut modes = modes_of(m, und, dmp, describe);
    let mut i = 0;
    while i < modes.len() {
        let f = modes[i].freq_hz;
        let n = modes[i..]
            .iter()
            .take_while(|x| (x.freq_hz / f - 1.0).abs() < DEGENERATE)
            .count();
        if n > 1 {
            // The mode's kind without the phase pattern (the part before ", "
            // or " (").
            let d = &modes[i].description;
            let kind = d.split([',', '(']).next().unwrap_or(d).trim().to_string();
            for (k, x) in modes[i..i + n].iter_mut().enumerate() {
                x.description = format!(
                    "{kind}, {} of {n} at one frequency (degenerate: any combination of them is a mode)",
                    k + 1
                );
            }
        }
        i += n;
    }
    modes
}

fn modes_of(
    m: &DMatrix<f64>,
    und: Vec<(f64, DVector<f64>)>,
    dmp: Vec<(f64, f64, f64)>,
    describe: impl Fn(&DVector<f64>, &DMatrix<f64>) -> String,
) -> Vec<Mode> {
    und.into_iter()
        .map(|(f, x)| {
            let near = dmp
                .iter()
                .filter(|d| (d.0 / f - 1.0).abs() < 0.3)
                .min_by(|p, q| (p.0 - f).abs().total_cmp(&(q.0 - f).abs()));
            Mode {
                freq_hz: f,
                damped_freq_hz: near.map(|d| d.1),
                damping_ratio: near.map(|d| d.2),
                description: describe(&x, m),
                shape: x.iter().copied().collect(),
            }
        })
        .collect()
}

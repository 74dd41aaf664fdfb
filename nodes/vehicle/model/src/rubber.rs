//! Berg's rubber spring (Berg 1997/2001; seed §3.3, eq. 24): an elastic
//! spring, a smooth friction element with memory and a Maxwell element, in
//! parallel. Its parameters are lost with the seed's Table 6; [`calibrate`]
//! fixes their scale by the seed's method: the equivalent linear spring and
//! damper, averaged over amplitudes 0-A_max and frequencies 0-f_max
//! (damping by equal energy per cycle), equal the type-1 (k, c).

use railcosim_scenario::{RubberCalibration, RubberShape};
use std::f64::consts::PI;

/// Berg element parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BergParams {
    /// Elastic stiffness k_e (N/m).
    pub k_e: f64,
    /// Maximum friction force F_fmax (N).
    pub f_fmax: f64,
    /// Displacement to reach F_fmax/2 from rest, x₂ (m).
    pub x2: f64,
    /// Maxwell spring k_v (N/m).
    pub k_v: f64,
    /// Maxwell dashpot c_v (N·s/m).
    pub c_v: f64,
}

/// History of one element at a committed step.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct BergMemory {
    /// Displacement at the committed step (m).
    pub x: f64,
    /// Friction force at the committed step (N).
    pub f_f: f64,
    /// Displacement and friction force at the last reversal.
    pub x_s: f64,
    pub f_fs: f64,
    /// +1 loading, −1 unloading, 0 from rest.
    pub dir: i8,
    /// Maxwell force at the committed step (N).
    pub f_v: f64,
}

/// Element force at a trial displacement, its tangent and the new history.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BergEval {
    pub force: f64,
    pub friction: f64,
    pub maxwell: f64,
    /// dF/dx at the trial point (N/m).
    pub tangent: f64,
    pub memory: BergMemory,
}

impl BergParams {
    pub fn maxwell_tau_s(&self) -> f64 {
        self.c_v / self.k_v
    }

    /// Friction force at `x` on the branch that started at (x_s, F_fs) moving in `dir`.
    /// Returns (F_f, dF_f/dx).
    pub fn friction_branch(&self, x: f64, x_s: f64, f_fs: f64, dir: i8) -> (f64, f64) {
        let fmax = self.f_fmax;
        if fmax == 0.0 {
            return (0.0, 0.0);
        }
        let alpha = f_fs / fmax;
        let u = x - x_s;
        if dir >= 0 {
            let a = self.x2 * (1.0 - alpha);
            let f = f_fs + u / (a + u) * (fmax - f_fs);
            (f, a / (a + u).powi(2) * (fmax - f_fs))
        } else {
            let b = self.x2 * (1.0 + alpha);
            let f = f_fs + u / (b - u) * (fmax + f_fs);
            (f, b / (b - u).powi(2) * (fmax + f_fs))
        }
    }

    /// Friction force at `x` reached from the committed history, its tangent,
    /// and the history updated to `x` (a reversal at the committed point when
    /// the direction of motion changes: F_f is continuous there).
    pub fn friction_step(&self, x: f64, committed: &BergMemory) -> (f64, f64, BergMemory) {
        let mut mem = *committed;
        let dx = x - committed.x;
        let (f, df) = if dx == 0.0 {
            (
                committed.f_f,
                self.friction_branch(x, mem.x_s, mem.f_fs, mem.dir.max(0)).1,
            )
        } else {
            let dir: i8 = if dx > 0.0 { 1 } else { -1 };
            if dir != committed.dir {
                mem.x_s = committed.x;
                mem.f_fs = committed.f_f;
                mem.dir = dir;
            }
            self.friction_branch(x, mem.x_s, mem.f_fs, mem.dir)
        };
        mem.x = x;
        mem.f_f = f;
        (f, df, mem)
    }

    /// Evaluate at trial displacement `x` reached from `committed` over `dt`
    /// (the displacement is taken linear in time over the step, which makes
    /// the Maxwell update exact).
    pub fn eval(&self, x: f64, committed: &BergMemory, dt: f64) -> BergEval {
        let dx = x - committed.x;
        let (f_f, df, mut mem) = self.friction_step(x, committed);
        let tau = self.maxwell_tau_s();
        let e = (-dt / tau).exp();
        let g = if dt > 0.0 {
            self.k_v * tau * (1.0 - e) / dt
        } else {
            self.k_v
        };
        let f_v = e * committed.f_v + g * dx;
        mem.f_v = f_v;
        BergEval {
            force: self.k_e * x + f_f + f_v,
            friction: f_f,
            maxwell: f_v,
            tangent: self.k_e + df + g,
            memory: mem,
        }
    }
}

/// One steady harmonic cycle x = A sin(ωt), simulated with `eval`.
#[derive(Debug, Clone, PartialEq)]
pub struct Loop {
    pub displacement_m: Vec<f64>,
    pub force_n: Vec<f64>,
    /// Equivalent stiffness: in-phase first harmonic / A (N/m).
    pub k_eq: f64,
    /// Equivalent damping by equal energy per cycle, E / (π ω A²) (N·s/m).
    pub c_eq: f64,
    /// Energy dissipated over the cycle, ∮F dx (J).
    pub energy_j: f64,
}

/// Simulate `cycles` cycles with `steps` steps each and return the last one.
pub fn harmonic_loop(
    p: &BergParams,
    amplitude_m: f64,
    freq_hz: f64,
    cycles: usize,
    steps: usize,
) -> Loop {
    let omega = 2.0 * PI * freq_hz;
    let dt = 1.0 / (freq_hz * steps as f64);
    let mut mem = BergMemory::default();
    let mut xs = Vec::with_capacity(steps + 1);
    let mut fs = Vec::with_capacity(steps + 1);
    let total = cycles * steps;
    for n in 1..=total {
        let x = amplitude_m * (omega * n as f64 * dt).sin();
        let ev = p.eval(x, &mem, dt);
        mem = ev.memory;
        if n >= total - steps {
            xs.push(x);
            fs.push(ev.force);
        }
    }
    // Trapezoidal Fourier coefficients over the closed cycle (first point = last point).
    let (mut s_sin, mut energy) = (0.0, 0.0);
    for i in 0..steps {
        let th = 2.0 * PI * (i as f64) / steps as f64;
        s_sin += fs[i] * th.sin();
        energy += 0.5 * (fs[i] + fs[i + 1]) * (xs[i + 1] - xs[i]);
    }
    let h = 2.0 * PI / steps as f64;
    Loop {
        displacement_m: xs,
        force_n: fs,
        k_eq: s_sin * h / (PI * amplitude_m),
        c_eq: energy / (PI * omega * amplitude_m * amplitude_m),
        energy_j: energy,
    }
}

/// Midpoints of the calibration grid: (amplitudes m, frequencies Hz).
pub fn calibration_grid(c: &RubberCalibration) -> (Vec<f64>, Vec<f64>) {
    let a = (0..c.amplitude_points)
        .map(|i| (i as f64 + 0.5) / c.amplitude_points as f64 * c.max_amplitude_m)
        .collect();
    let f = (0..c.frequency_points)
        .map(|i| (i as f64 + 0.5) / c.frequency_points as f64 * c.max_frequency_hz)
        .collect();
    (a, f)
}

/// Steady friction-only loop (rate independent), for the calibration.
/// Returns (k_eq, energy per cycle) of the friction element alone.
fn friction_equivalent(p: &BergParams, a: f64) -> (f64, f64) {
    let steps = 1024;
    let mut mem = BergMemory::default();
    let (mut s_sin, mut energy) = (0.0, 0.0);
    let mut prev = (0.0, 0.0);
    // The loop from rest settles geometrically onto the steady one: run 30
    // cycles and measure the last.
    let cycles = 30;
    for n in 1..=(cycles * steps) {
        let th = 2.0 * PI * n as f64 / steps as f64;
        let x = a * th.sin();
        let (f, _, m) = p.friction_step(x, &mem);
        mem = m;
        if n > (cycles - 1) * steps {
            s_sin += f * th.sin();
            energy += 0.5 * (f + prev.1) * (x - prev.0);
        }
        prev = (x, f);
    }
    let h = 2.0 * PI / steps as f64;
    (s_sin * h / (PI * a), energy)
}

/// The calibrated element and how well it reproduces the targets.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub params: BergParams,
    pub target_k: f64,
    pub target_c: f64,
    /// Grid averages of the calibrated element (closed-form Maxwell, simulated friction).
    pub mean_k: f64,
    pub mean_c: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error("rubber shape cannot match k = {k} N/m, c = {c} N·s/m: the solution needs {what} = {value:e} < 0; lower friction_force_ratio or raise maxwell_tau_s")]
    Infeasible {
        k: f64,
        c: f64,
        what: &'static str,
        value: f64,
    },
}

/// Fix k_e, F_fmax, k_v, c_v from the shape so that the grid-averaged
/// equivalent (k, c) equals (`k`, `c`).
///
/// With k_e = s, F_fmax = r·s·x₂ and c_v = d, k_v = d/τ, every equivalent
/// value is linear in (s, d) (friction is homogeneous in F_fmax at fixed x₂,
/// Maxwell is linear), so the averages are a 2×2 linear system.
pub fn calibrate(
    shape: &RubberShape,
    grid: &RubberCalibration,
    k: f64,
    c: f64,
) -> Result<Calibration, CalibrationError> {
    let (amps, freqs) = calibration_grid(grid);
    let unit_friction = BergParams {
        k_e: 0.0,
        f_fmax: shape.friction_force_ratio * shape.friction_x2_m,
        x2: shape.friction_x2_m,
        k_v: 1.0,
        c_v: 0.0,
    };
    let tau = shape.maxwell_tau_s;
    let (mut ks1, mut cs1, mut kd1, mut cd1) = (0.0, 0.0, 0.0, 0.0);
    let count = (amps.len() * freqs.len()) as f64;
    for &a in &amps {
        let (kf, ef) = if unit_friction.f_fmax > 0.0 {
            friction_equivalent(&unit_friction, a)
        } else {
            (0.0, 0.0)
        };
        for &f in &freqs {
            let w = 2.0 * PI * f;
            let wt2 = (w * tau).powi(2);
            ks1 += 1.0 + kf;
            cs1 += ef / (PI * w * a * a);
            // Maxwell with c_v = 1: k = (1/τ)·(ωτ)²/(1+(ωτ)²), c = 1/(1+(ωτ)²).
            kd1 += wt2 / (tau * (1.0 + wt2));
            cd1 += 1.0 / (1.0 + wt2);
        }
    }
    let (ks1, cs1, kd1, cd1) = (ks1 / count, cs1 / count, kd1 / count, cd1 / count);
    let det = ks1 * cd1 - kd1 * cs1;
    let s = (k * cd1 - kd1 * c) / det;
    let d = (ks1 * c - cs1 * k) / det;
    if s <= 0.0 {
        return Err(CalibrationError::Infeasible {
            k,
            c,
            what: "k_e",
            value: s,
        });
    }
    if d < 0.0 {
        return Err(CalibrationError::Infeasible {
            k,
            c,
            what: "c_v",
            value: d,
        });
    }
    let params = BergParams {
        k_e: s,
        f_fmax: shape.friction_force_ratio * s * shape.friction_x2_m,
        x2: shape.friction_x2_m,
        k_v: if d > 0.0 { d / tau } else { 1.0 },
        c_v: d,
    };
    Ok(Calibration {
        params,
        target_k: k,
        target_c: c,
        mean_k: s * ks1 + d * kd1,
        mean_c: s * cs1 + d * cd1,
    })
}

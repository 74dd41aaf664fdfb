//! Random vertical track irregularity from the PSD of seed eq. 22 (docs/MODEL.md §3).
//!
//! Spectral representation (Au, Wang & Cheung 2002):
//! r(x) = Σ_k sqrt(4·S(Ω_k)·ΔΩ)·cos(Ω_k·x − θ_k), θ_k uniform in [0, 2π) from
//! ChaCha8 seeded by the scenario. S is read as two-sided (hence the 4). With
//! Ω_k = k·ΔΩ on a grid of N points spaced dx, the sum is one inverse FFT;
//! ΔΩ = 2π/(N·dx) and the grid is longer than the rail, so the profile never
//! repeats over a run. Between grid points the profile is interpolated by a
//! cubic (Catmull-Rom). Sign: r is the downward deviation of the rail surface.

use railcosim_scenario::{Psd, TrackClass};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rustfft::{num_complex::Complex, FftPlanner};

thread_local! {
    /// rustfft's plans by length, kept per thread: the sweeps and studies
    /// draw a profile per crossing, and planning the transform (its twiddle
    /// factors) was half of a crossing's set-up, the same for every seed
    /// (issue 33). A plan depends on the length and the CPU only, so a kept
    /// one gives the bits a fresh one would.
    static PLANNER: std::cell::RefCell<FftPlanner<f64>> = std::cell::RefCell::new(FftPlanner::new());
}
use std::f64::consts::PI;

/// Shortest period of the generated profile (m): longer than any rail a
/// 20-car crossing needs, so every run of a seed sees the same profile.
pub const MIN_PERIOD_M: f64 = 2560.0;

/// S(Ω) of seed eq. 22 (m²/(rad/m)).
pub fn psd(a: f64, p: &Psd, omega: f64) -> f64 {
    let (o1, o2) = (p.omega1_rad_per_m, p.omega2_rad_per_m);
    a * o2 * o2 / ((omega * omega + o1 * o1) * (omega * omega + o2 * o2))
}

/// Expected rms (m) of the profile: sqrt(2·∫S dΩ) over the wavelength band
/// (each component contributes amplitude²/2 = 2·S·ΔΩ), by Simpson's rule on
/// a log-spaced variable.
pub fn expected_rms(a: f64, p: &Psd) -> f64 {
    let lo = (2.0 * PI / p.max_wavelength_m).ln();
    let hi = (2.0 * PI / p.min_wavelength_m).ln();
    let n = 4000;
    let h = (hi - lo) / n as f64;
    let mut sum = 0.0;
    for i in 0..=n {
        let u = lo + i as f64 * h;
        let w = if i == 0 || i == n {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        let om = u.exp();
        sum += w * psd(a, p, om) * om;
    }
    (2.0 * sum * h / 3.0).sqrt()
}

/// A sampled profile on x = x0 + i·dx.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    pub x0_m: f64,
    pub dx_m: f64,
    pub values_m: Vec<f64>,
    /// ΔΩ of the generating sum (rad/m); 0 for a smooth track.
    pub delta_omega: f64,
    /// Fade-in: r = 0 before `ramp_start_m`, full after `ramp_start_m + ramp_m`.
    pub ramp_start_m: f64,
    pub ramp_m: f64,
}

impl Profile {
    pub fn smooth() -> Self {
        Profile {
            x0_m: 0.0,
            dx_m: 1.0,
            values_m: Vec::new(),
            delta_omega: 0.0,
            ramp_start_m: f64::NEG_INFINITY,
            ramp_m: 0.0,
        }
    }

    /// Generate a profile covering [x_start, x_end] for a class; `Smooth`
    /// gives r = 0. The grid is centred on x = 0 (the bridge entrance) and is
    /// at least `MIN_PERIOD_M` long, so the profile at a given x depends on
    /// the seed only, not on how much rail a run models.
    pub fn generate(class: TrackClass, p: &Psd, seed: u64, x_start: f64, x_end: f64) -> Profile {
        let Some(a) = class.psd_a() else {
            return Profile::smooth();
        };
        let dx = p.sample_spacing_m;
        let mut n = ((MIN_PERIOD_M / dx).ceil() as usize).next_power_of_two();
        while -(n as f64) * dx / 2.0 > x_start - 4.0 * dx
            || (n as f64) * dx / 2.0 < x_end + 4.0 * dx
        {
            n *= 2;
        }
        let needed = n;
        let x_start = -(n as f64) * dx / 2.0 + 4.0 * dx;
        let d_omega = 2.0 * PI / (n as f64 * dx);
        let (om_min, om_max) = (2.0 * PI / p.max_wavelength_m, 2.0 * PI / p.min_wavelength_m);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // r_g = Re Σ_k a_k e^{−iθ_k} e^{i 2π k g / N}: an inverse DFT of
        // c_k = a_k e^{−iθ_k}. Phases are drawn for every k in the band, in order.
        let mut spec = vec![Complex::new(0.0, 0.0); n];
        for (k, c) in spec.iter_mut().enumerate().take(n / 2).skip(1) {
            let om = k as f64 * d_omega;
            if om < om_min || om > om_max {
                continue;
            }
            let amp = (4.0 * psd(a, p, om) * d_omega).sqrt();
            let theta = rng.random::<f64>() * 2.0 * PI;
            *c = Complex::from_polar(amp, -theta);
        }
        PLANNER
            .with(|p| p.borrow_mut().plan_fft_inverse(n))
            .process(&mut spec);
        Profile {
            x0_m: x_start - 4.0 * dx,
            dx_m: dx,
            values_m: spec.iter().take(needed).map(|c| c.re).collect(),
            delta_omega: d_omega,
            ramp_start_m: f64::NEG_INFINITY,
            ramp_m: 0.0,
        }
    }

    /// Fade the profile in with a raised cosine from `start_m` over `length_m`.
    pub fn with_ramp(mut self, start_m: f64, length_m: f64) -> Self {
        self.ramp_start_m = start_m;
        self.ramp_m = length_m;
        self
    }

    fn ramp(&self, x: f64) -> f64 {
        if x <= self.ramp_start_m {
            0.0
        } else if self.ramp_m <= 0.0 || x >= self.ramp_start_m + self.ramp_m {
            1.0
        } else {
            0.5 - 0.5 * (PI * (x - self.ramp_start_m) / self.ramp_m).cos()
        }
    }

    /// r(x) (m), cubic interpolation; 0 for a smooth track.
    pub fn at(&self, x: f64) -> f64 {
        if self.values_m.len() < 4 {
            return 0.0;
        }
        let s = (x - self.x0_m) / self.dx_m;
        let i = (s.floor() as isize).clamp(1, self.values_m.len() as isize - 3) as usize;
        let t = s - i as f64;
        let (p0, p1, p2, p3) = (
            self.values_m[i - 1],
            self.values_m[i],
            self.values_m[i + 1],
            self.values_m[i + 2],
        );
        // Catmull-Rom
        self.ramp(x)
            * 0.5
            * (2.0 * p1
                + (-p0 + p2) * t
                + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t * t
                + (-p0 + 3.0 * p1 - 3.0 * p2 + p3) * t * t * t)
    }

    pub fn rms(&self) -> f64 {
        if self.values_m.is_empty() {
            return 0.0;
        }
        (self.values_m.iter().map(|v| v * v).sum::<f64>() / self.values_m.len() as f64).sqrt()
    }
}

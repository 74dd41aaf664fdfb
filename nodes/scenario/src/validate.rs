//! Range checks of a deserialized scenario. Each refusal names the field, the
//! value and what is allowed; all refusals are collected, not just the first.

use crate::{Beam, BridgeSupport, Scenario};
use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub struct ValidationIssue {
    pub field: String,
    pub value: String,
    pub allowed: String,
}

impl fmt::Display for ValidationIssue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {}: {}", self.field, self.value, self.allowed)
    }
}

struct Checker {
    issues: Vec<ValidationIssue>,
}

impl Checker {
    fn refuse(&mut self, field: &str, value: impl fmt::Display, allowed: impl Into<String>) {
        self.issues.push(ValidationIssue {
            field: field.to_string(),
            value: value.to_string(),
            allowed: allowed.into(),
        });
    }

    /// A finite number in [lo, hi] (either end open when `lo_open` / `hi_open`).
    fn range(&mut self, field: &str, v: f64, lo: f64, hi: f64, lo_open: bool, unit: &str) {
        if !v.is_finite() {
            self.refuse(field, v, "must be a finite number");
            return;
        }
        let below = if lo_open { v <= lo } else { v < lo };
        if below || v > hi {
            let lo_b = if lo_open { "(" } else { "[" };
            let hi_s = if hi.is_infinite() {
                "∞)".to_string()
            } else {
                format!("{hi}]")
            };
            self.refuse(field, v, format!("allowed {lo_b}{lo}, {hi_s} {unit}"));
        }
    }

    fn positive(&mut self, field: &str, v: f64, unit: &str) {
        self.range(field, v, 0.0, f64::INFINITY, true, unit);
    }

    fn non_negative(&mut self, field: &str, v: f64, unit: &str) {
        self.range(field, v, 0.0, f64::INFINITY, false, unit);
    }

    fn count(&mut self, field: &str, v: usize, lo: usize, hi: usize) {
        if v < lo || v > hi {
            self.refuse(field, v, format!("allowed {lo} to {hi}"));
        }
    }

    fn beam(&mut self, prefix: &str, b: &Beam) {
        self.positive(
            &format!("{prefix}.youngs_modulus_pa"),
            b.youngs_modulus_pa,
            "Pa",
        );
        self.positive(
            &format!("{prefix}.shear_modulus_pa"),
            b.shear_modulus_pa,
            "Pa",
        );
        self.positive(&format!("{prefix}.density_kg_m3"), b.density_kg_m3, "kg/m³");
        self.positive(&format!("{prefix}.area_m2"), b.area_m2, "m²");
        self.positive(
            &format!("{prefix}.second_moment_m4"),
            b.second_moment_m4,
            "m⁴",
        );
        self.range(
            &format!("{prefix}.shear_coefficient"),
            b.shear_coefficient,
            0.0,
            1.0,
            true,
            "",
        );
    }
}

pub(crate) fn check(s: &Scenario) -> Vec<ValidationIssue> {
    let mut c = Checker { issues: Vec::new() };

    // Train
    let t = &s.train;
    c.count("train.cars", t.cars, 1, 64);
    c.positive("train.car_spacing_m", t.car_spacing_m, "m");
    // train.suspension is one of the three types by its type (Suspension).
    let car = &t.car;
    c.positive("train.car.body_mass_kg", car.body_mass_kg, "kg");
    c.positive(
        "train.car.body_pitch_inertia_kgm2",
        car.body_pitch_inertia_kgm2,
        "kg·m²",
    );
    c.positive("train.car.bogie_mass_kg", car.bogie_mass_kg, "kg");
    c.positive(
        "train.car.bogie_pitch_inertia_kgm2",
        car.bogie_pitch_inertia_kgm2,
        "kg·m²",
    );
    c.positive("train.car.wheelset_mass_kg", car.wheelset_mass_kg, "kg");
    c.positive(
        "train.car.primary_stiffness_n_per_m",
        car.primary_stiffness_n_per_m,
        "N/m",
    );
    c.non_negative(
        "train.car.primary_damping_ns_per_m",
        car.primary_damping_ns_per_m,
        "N·s/m",
    );
    c.positive(
        "train.car.secondary_stiffness_n_per_m",
        car.secondary_stiffness_n_per_m,
        "N/m",
    );
    c.non_negative(
        "train.car.secondary_damping_ns_per_m",
        car.secondary_damping_ns_per_m,
        "N·s/m",
    );
    c.positive(
        "train.car.half_bogie_distance_m",
        car.half_bogie_distance_m,
        "m",
    );
    c.positive("train.car.half_wheelbase_m", car.half_wheelbase_m, "m");
    if car.half_wheelbase_m.is_finite()
        && car.half_bogie_distance_m.is_finite()
        && car.half_wheelbase_m >= car.half_bogie_distance_m
    {
        c.refuse(
            "train.car.half_wheelbase_m",
            car.half_wheelbase_m,
            format!(
                "must be less than train.car.half_bogie_distance_m = {}",
                car.half_bogie_distance_m
            ),
        );
    }
    let span = 2.0 * (car.half_bogie_distance_m + car.half_wheelbase_m);
    if t.car_spacing_m.is_finite() && span.is_finite() && t.car_spacing_m <= span {
        c.refuse(
            "train.car_spacing_m",
            t.car_spacing_m,
            format!(
                "must exceed the first-to-last axle distance of a car, 2 × \
                 (train.car.half_bogie_distance_m + train.car.half_wheelbase_m) = {span} m"
            ),
        );
    }
    for (name, r) in [
        ("train.rubber_secondary", &t.rubber_secondary),
        ("train.rubber_primary", &t.rubber_primary),
    ] {
        c.range(
            &format!("{name}.friction_x2_m"),
            r.friction_x2_m,
            0.0,
            0.05,
            true,
            "m",
        );
        c.range(
            &format!("{name}.friction_force_ratio"),
            r.friction_force_ratio,
            0.0,
            100.0,
            false,
            "",
        );
        c.range(
            &format!("{name}.maxwell_tau_s"),
            r.maxwell_tau_s,
            0.0,
            1.0,
            true,
            "s",
        );
    }
    let rc = &t.rubber_calibration;
    c.range(
        "train.rubber_calibration.max_amplitude_m",
        rc.max_amplitude_m,
        0.0,
        0.1,
        true,
        "m",
    );
    c.range(
        "train.rubber_calibration.max_frequency_hz",
        rc.max_frequency_hz,
        0.0,
        200.0,
        true,
        "Hz",
    );
    c.count(
        "train.rubber_calibration.amplitude_points",
        rc.amplitude_points,
        1,
        200,
    );
    c.count(
        "train.rubber_calibration.frequency_points",
        rc.frequency_points,
        1,
        400,
    );

    // Track
    let tr = &s.track;
    c.count("track.rails", tr.rails as usize, 1, 2);
    c.beam("track.rail", &tr.rail);
    c.count("track.elements_per_bay", tr.elements_per_bay, 1, 8);
    let sp = &tr.support;
    c.range(
        "track.support.sleeper_spacing_m",
        sp.sleeper_spacing_m,
        0.2,
        2.0,
        false,
        "m",
    );
    c.positive("track.support.sleeper_mass_kg", sp.sleeper_mass_kg, "kg");
    c.positive(
        "track.support.pad_stiffness_n_per_m",
        sp.pad_stiffness_n_per_m,
        "N/m",
    );
    c.non_negative(
        "track.support.pad_damping_ns_per_m",
        sp.pad_damping_ns_per_m,
        "N·s/m",
    );
    c.positive(
        "track.support.ballast_stiffness_n_per_m",
        sp.ballast_stiffness_n_per_m,
        "N/m",
    );
    c.non_negative(
        "track.support.ballast_damping_ns_per_m",
        sp.ballast_damping_ns_per_m,
        "N·s/m",
    );
    c.positive(
        "track.support.pad_linear_stiffness_n_per_m",
        sp.pad_linear_stiffness_n_per_m,
        "N/m",
    );
    c.non_negative(
        "track.support.pad_cubic_stiffness_n_per_m3",
        sp.pad_cubic_stiffness_n_per_m3,
        "N/m³",
    );
    c.positive(
        "track.support.ballast_linear_stiffness_n_per_m",
        sp.ballast_linear_stiffness_n_per_m,
        "N/m",
    );
    c.non_negative(
        "track.support.ballast_cubic_stiffness_n_per_m3",
        sp.ballast_cubic_stiffness_n_per_m3,
        "N/m³",
    );
    let p = &tr.psd;
    c.non_negative("track.psd.ramp_m", p.ramp_m, "m");
    c.positive("track.psd.omega1_rad_per_m", p.omega1_rad_per_m, "rad/m");
    c.positive("track.psd.omega2_rad_per_m", p.omega2_rad_per_m, "rad/m");
    c.positive("track.psd.min_wavelength_m", p.min_wavelength_m, "m");
    c.positive("track.psd.max_wavelength_m", p.max_wavelength_m, "m");
    if p.min_wavelength_m.is_finite()
        && p.max_wavelength_m.is_finite()
        && p.min_wavelength_m >= p.max_wavelength_m
    {
        c.refuse(
            "track.psd.min_wavelength_m",
            p.min_wavelength_m,
            format!(
                "must be less than track.psd.max_wavelength_m = {}",
                p.max_wavelength_m
            ),
        );
    }
    if p.sample_spacing_m.is_finite() && p.min_wavelength_m.is_finite() {
        c.range(
            "track.psd.sample_spacing_m",
            p.sample_spacing_m,
            0.0,
            p.min_wavelength_m / 4.0,
            true,
            "m (at least 4 samples per shortest wavelength, track.psd.min_wavelength_m)",
        );
    } else {
        c.refuse(
            "track.psd.sample_spacing_m",
            p.sample_spacing_m,
            "must be a finite number",
        );
    }

    // Bridge
    let b = &s.bridge;
    c.range("bridge.length_m", b.length_m, 1.0, 500.0, false, "m");
    c.beam("bridge.section", &b.section);
    c.range("bridge.damping_ratio", b.damping_ratio, 0.0, 0.5, false, "");
    c.count("bridge.modes", b.modes, 1, 60);
    c.range(
        "bridge.support_ratio",
        b.support_ratio,
        0.0,
        1.0e3,
        false,
        "",
    );
    if b.support == BridgeSupport::Elastic && b.support_ratio == 0.0 {
        c.refuse(
            "bridge.support_ratio",
            b.support_ratio,
            "must be > 0 for an elastic support (γ_sup = 0 is bridge.support = \"simply-supported\")",
        );
    }
    if b.rigid && !tr.present {
        c.refuse(
            "track.present",
            false,
            "a rigid bridge needs the track (no track and a rigid bridge leave nothing to deform)",
        );
    }

    // Contact
    c.positive(
        "contact.hertz_constant_n_per_m1_5",
        s.contact.hertz_constant_n_per_m1_5,
        "N/m^1.5",
    );
    c.count(
        "contact.contacts_per_wheelset",
        s.contact.contacts_per_wheelset as usize,
        1,
        2,
    );

    // Run
    let r = &s.run;
    c.range("run.speed_kmh", r.speed_kmh, 1.0, 600.0, false, "km/h");
    c.non_negative("run.approach_m", r.approach_m, "m");
    c.non_negative("run.settling_m", r.settling_m, "m");
    c.non_negative("run.rail_margin_m", r.rail_margin_m, "m");
    if !r.dt_s.is_finite() || r.dt_s <= 0.0 {
        c.refuse("run.dt_s", r.dt_s, "must be a finite number > 0 s");
    } else if c.issues.is_empty() {
        // The stiffest physics the integrator must follow is a wheelset on its
        // Hertz contact (docs/MODEL.md §3, ~190 Hz for the SKS300): ask for at least
        // 10 steps per period, where average-acceleration Newmark's period
        // error is (ωΔt)²/12 ≈ 3%.
        let f_c = s.contact_frequency_hz();
        let dt_max = 1.0 / (10.0 * f_c);
        if r.dt_s > dt_max {
            c.refuse(
                "run.dt_s",
                r.dt_s,
                format!(
                    "too large for the wheel-rail contact dynamics ({f_c:.1} Hz): allowed (0, {dt_max:.3e}] s, at least 10 steps per contact period (the frequency is set by contact.hertz_constant_n_per_m1_5, train.car.wheelset_mass_kg and the static axle load, from train.car.body_mass_kg and train.car.bogie_mass_kg)"
                ),
            );
        }
    }

    // Integration and coupling
    let i = &s.integration;
    c.range(
        "integration.newmark_gamma",
        i.newmark_gamma,
        0.5,
        1.0,
        false,
        "(unconditionally stable: γ ≥ 1/2)",
    );
    if i.newmark_beta.is_finite() && i.newmark_gamma.is_finite() {
        let lo = 0.25 * (0.5 + i.newmark_gamma).powi(2);
        if i.newmark_beta < lo || i.newmark_beta > 0.5 {
            c.refuse(
                "integration.newmark_beta",
                i.newmark_beta,
                format!(
                    "allowed [{lo}, 0.5] for unconditional stability with γ = {}",
                    i.newmark_gamma
                ),
            );
        }
    } else {
        c.refuse(
            "integration.newmark_beta",
            i.newmark_beta,
            "must be a finite number",
        );
    }
    c.count(
        "integration.newton_max_iterations",
        i.newton_max_iterations,
        1,
        1000,
    );
    c.range(
        "integration.newton_tolerance",
        i.newton_tolerance,
        0.0,
        1e-3,
        true,
        "",
    );
    let k = &s.coupling;
    c.count("coupling.max_iterations", k.max_iterations, 1, 1000);
    // A window's messages carry K × wheelsets values and its response K
    // matrices per car: 1000 bounds both.
    c.count("coupling.window_steps", k.window_steps, 1, 1000);
    c.count(
        "run.checkpoint_every",
        s.run.checkpoint_every,
        0,
        100_000_000,
    );
    c.range("coupling.tolerance", k.tolerance, 0.0, 1.0, true, "");
    c.range(
        "coupling.relaxation_factor",
        k.relaxation_factor,
        0.0,
        1.0,
        true,
        "",
    );
    c.count("output.history_every", s.output.history_every, 1, 1_000_000);

    c.issues
}

//! Bounded work, checked before it starts: the steps and the memory a
//! scenario needs, estimated from its fields in floating point (no product
//! that can overflow), against limits a user raises explicitly
//! (`--max-steps`, `--max-memory-gb`). Values that pass every range check
//! could still ask for 3.8e12 steps (`run.dt_s = 1e-12`) or 549 GB of
//! irregularity grid (`track.psd.sample_spacing_m = 1e-7`): issue 14.

use crate::{Scenario, ValidationIssue};

/// Limits on one crossing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Time steps of the crossing (the default: about 7 h at 0.5 ms a step).
    pub max_steps: u64,
    /// Estimated memory (bytes).
    pub max_memory_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_steps: 50_000_000,
            max_memory_bytes: 4_000_000_000,
        }
    }
}

/// What a scenario needs (estimates; `memory_bytes` is an upper-side
/// estimate calibrated on this code, see the constants).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub steps: f64,
    /// Samples of the irregularity grid (a power of two; 0 on smooth track).
    pub irregularity_samples: f64,
    /// Rail finite-element nodes (0 without a track).
    pub rail_nodes: f64,
    pub memory_bytes: f64,
}

/// Resident memory of a run before its model (binary, allocator, Zenoh).
const BASE_BYTES: f64 = 96.0 * 1048576.0;
/// Per irregularity sample: the complex spectrum (16 B), the FFT's scratch
/// (16 B) and the profile (8 B). Measured: a 2^23-sample grid (approach
/// 8 km) costs 352 MB over the default run's.
const PER_SAMPLE_BYTES: f64 = 48.0;
/// Per rail node: its two DOFs (and a share of a sleeper's) in the system's
/// matrices, factors and state vectors, generously.
const PER_RAIL_NODE_BYTES: f64 = 4096.0;
/// Per step and car: the car-body accelerations kept for the comfort
/// indicators (3 points) and the time histories (CSV), generously.
const PER_STEP_CAR_BYTES: f64 = 256.0;

impl Scenario {
    /// The steps and memory this scenario needs.
    pub fn estimate(&self) -> Estimate {
        let r = &self.run;
        let span = self.axle_span_m();
        let steps = self.run_steps_f64();
        // The rail's extent, as `rail_extent_m` computes it, in f64.
        let x0 = -r.approach_m - span - r.rail_margin_m;
        let x1 = -r.approach_m + steps * r.dt_s * r.speed_ms() + r.rail_margin_m;
        let irregularity_samples = if self.track.irregularity.psd_a().is_some() {
            // As irregularity::Profile::generate: a power of two covering the
            // rail symmetrically about x = 0, at least 2560 m.
            let dx = self.track.psd.sample_spacing_m;
            let need = (2560.0 / dx).max(2.0 * (x0.abs().max(x1.abs()) + 4.0 * dx) / dx);
            2f64.powf(need.log2().ceil())
        } else {
            0.0
        };
        let rail_nodes = if self.track.present {
            (x1 - x0) / self.track.support.sleeper_spacing_m * self.track.elements_per_bay as f64
        } else {
            0.0
        };
        let memory_bytes = BASE_BYTES
            + PER_SAMPLE_BYTES * irregularity_samples
            + PER_RAIL_NODE_BYTES * rail_nodes
            + PER_STEP_CAR_BYTES * steps * self.train.cars as f64;
        Estimate {
            steps,
            irregularity_samples,
            rail_nodes,
            memory_bytes,
        }
    }

    /// Refusals of a scenario whose work exceeds `limits`. Each names the
    /// field that drives the estimate furthest from the default scenario
    /// (the one to change), its value, the estimate and its limit.
    pub fn over_budget(&self, limits: &Limits) -> Vec<ValidationIssue> {
        let e = self.estimate();
        // NaN (it cannot be: the range checks ran first) counts as over.
        let over = |x: f64, limit: u64| x.is_nan() || x > limit as f64;
        let r = &self.run;
        let t = &self.train;
        // What the steps grow with: the distance run (approach, bridge, the
        // train, settling) and 1/(speed × dt).
        let distance = [
            Driver::grows("run.approach_m", r.approach_m, |d| d.run.approach_m),
            Driver::grows("bridge.length_m", self.bridge.length_m, |d| {
                d.bridge.length_m
            }),
            Driver::grows("train.car_spacing_m", t.car_spacing_m, |d| {
                d.train.car_spacing_m
            }),
            Driver::grows("train.cars", t.cars as f64, |d| d.train.cars as f64),
            Driver::grows("run.settling_m", r.settling_m, |d| d.run.settling_m),
        ];
        let time = [
            Driver::shrinks("run.dt_s", r.dt_s, |d| d.run.dt_s),
            Driver::shrinks("run.speed_kmh", r.speed_kmh, |d| d.run.speed_kmh),
        ];
        let mut out = Vec::new();
        const STEPS_FROM: &str = "the steps are the distance (run.approach_m + \
             bridge.length_m + the train, train.cars × train.car_spacing_m, + run.settling_m) \
             over run.speed_kmh × run.dt_s";
        if over(e.steps, limits.max_steps) {
            out.push(match furthest(distance.iter().chain(&time)) {
                Some((field, value)) => ValidationIssue {
                    field: field.into(),
                    value: value.to_string(),
                    allowed: format!(
                        "the run would take {:.3e} steps, at most {} allowed: change {field} \
                         (or --max-steps raises the limit); {STEPS_FROM}",
                        e.steps, limits.max_steps
                    ),
                },
                // No field beyond the default's: the limit was lowered.
                None => ValidationIssue {
                    field: "run".into(),
                    value: format!("{:.3e} steps", e.steps),
                    allowed: format!(
                        "at most {} steps (--max-steps raises it); {STEPS_FROM}",
                        limits.max_steps
                    ),
                },
            });
        }
        if over(e.memory_bytes, limits.max_memory_bytes) {
            // The rail's extent grows with the distance and its margin; the
            // grid and the rail's nodes with their densities; what is kept
            // with the steps and the cars.
            let density = [
                Driver::grows("run.rail_margin_m", r.rail_margin_m, |d| {
                    d.run.rail_margin_m
                }),
                Driver::shrinks(
                    "track.psd.sample_spacing_m",
                    self.track.psd.sample_spacing_m,
                    |d| d.track.psd.sample_spacing_m,
                ),
                Driver::shrinks(
                    "track.support.sleeper_spacing_m",
                    self.track.support.sleeper_spacing_m,
                    |d| d.track.support.sleeper_spacing_m,
                ),
                Driver::grows(
                    "track.elements_per_bay",
                    self.track.elements_per_bay as f64,
                    |d| d.track.elements_per_bay as f64,
                ),
            ];
            let (field, value, change) =
                match furthest(distance.iter().chain(&time).chain(&density)) {
                    Some((field, value)) => (
                        field.to_string(),
                        value.to_string(),
                        format!("change {field} (or --max-memory-gb raises the limit)"),
                    ),
                    // No field beyond the default's: the limit was lowered.
                    None => (
                        "memory".into(),
                        format!("about {:.3e} bytes", e.memory_bytes),
                        "--max-memory-gb raises the limit".into(),
                    ),
                };
            out.push(ValidationIssue {
                field,
                value,
                allowed: format!(
                    "the run would need about {:.3e} bytes of memory, at most {:.1} GB allowed: \
                     {change}; the estimate: an \
                     irregularity grid of {:.3e} samples (the rail's extent, from run.approach_m, \
                     bridge.length_m, the train, run.settling_m and run.rail_margin_m, over \
                     track.psd.sample_spacing_m), {:.3e} rail nodes \
                     (track.support.sleeper_spacing_m, track.elements_per_bay) and {:.3e} steps \
                     of {} cars kept",
                    e.memory_bytes,
                    limits.max_memory_bytes as f64 / 1e9,
                    e.irregularity_samples,
                    e.rail_nodes,
                    e.steps,
                    self.train.cars
                ),
            });
        }
        out
    }
}

/// A field an estimate grows with (or with its inverse), beside its value
/// in the default scenario.
struct Driver {
    field: &'static str,
    value: f64,
    /// How many times the default's share of the estimate this field asks for.
    factor: f64,
}

impl Driver {
    fn new(field: &'static str, value: f64, default: f64, grows: bool) -> Self {
        let factor = if grows {
            value / default
        } else {
            default / value
        };
        Driver {
            field,
            value,
            // A default of 0 (or a NaN) says nothing about this field.
            factor: if factor.is_finite() { factor } else { 0.0 },
        }
    }

    fn grows(field: &'static str, value: f64, of: fn(&Scenario) -> f64) -> Self {
        Self::new(field, value, of(default()), true)
    }

    fn shrinks(field: &'static str, value: f64, of: fn(&Scenario) -> f64) -> Self {
        Self::new(field, value, of(default()), false)
    }
}

/// The embedded default scenario, unvalidated (validation calls this).
fn default() -> &'static Scenario {
    static DEFAULT: std::sync::OnceLock<Scenario> = std::sync::OnceLock::new();
    DEFAULT.get_or_init(|| {
        toml::from_str(crate::DEFAULT_SCENARIO_TOML).expect("embedded default scenario parses")
    })
}

/// The driver furthest beyond its default value (the first on a tie), if
/// any is beyond it.
fn furthest<'a>(drivers: impl Iterator<Item = &'a Driver>) -> Option<(&'static str, f64)> {
    let mut best: Option<&Driver> = None;
    for d in drivers {
        if d.factor > 1.0 && best.is_none_or(|b| d.factor > b.factor) {
            best = Some(d);
        }
    }
    best.map(|d| (d.field, d.value))
}

//! Scenario: every input of a railcosim run, loaded from TOML and validated.
//!
//! A scenario is plain data (serde). Loading goes TOML text → table → `--set`
//! overrides → typed [`Scenario`] (unknown fields refused) → [`Scenario::validate`].
//! Every refusal names the field, the value and what is allowed. SI units
//! inside; `speed_kmh` is the one edge value and is converted by
//! [`RunSettings::speed_ms`].

use serde::{Deserialize, Serialize};
use std::fmt;

pub mod digest;
mod validate;
pub use validate::ValidationIssue;

/// The cars `first..=last` of the train (1-based) that one vehicle
/// participant owns: a train can be split over processes by car.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CarRange {
    pub first: usize,
    pub last: usize,
}

impl CarRange {
    /// The whole train of `s`.
    pub fn all(s: &Scenario) -> Self {
        CarRange {
            first: 1,
            last: s.train.cars,
        }
    }

    pub fn count(&self) -> usize {
        self.last + 1 - self.first
    }

    /// Index of the first wheelset in the train (0-based).
    pub fn first_wheelset(&self) -> usize {
        4 * (self.first - 1)
    }

    /// `A-B` or `A` (1-based, inclusive) or `all`, within a train of `cars`.
    pub fn parse(text: &str, cars: usize) -> Result<Self, String> {
        let bad =
            || format!("--cars `{text}`: expected A-B or A with 1 <= A <= B <= {cars}, or `all`");
        if text.trim() == "all" {
            return Ok(CarRange {
                first: 1,
                last: cars,
            });
        }
        let (a, b) = match text.split_once('-') {
            Some((a, b)) => (a, b),
            None => (text, text),
        };
        let first: usize = a.trim().parse().map_err(|_| bad())?;
        let last: usize = b.trim().parse().map_err(|_| bad())?;
        if first == 0 || first > last || last > cars {
            return Err(bad());
        }
        Ok(CarRange { first, last })
    }
}

impl fmt::Display for CarRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}-{}", self.first, self.last)
    }
}

/// The paper's case (10 SKS300 cars, type-1 suspension, linear track, class 5,
/// simply supported bridge, 300 km/h), embedded so that a fresh checkout runs
/// without any file.
pub const DEFAULT_SCENARIO_TOML: &str = include_str!("../../../scenarios/default.toml");

/// Standard gravity (m/s²).
pub const GRAVITY_MS2: f64 = 9.81;

#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario file {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("scenario is not valid TOML: {0}")]
    Toml(String),
    #[error("scenario field error: {0}")]
    Schema(String),
    #[error("bad override `{0}`: expected FIELD=VALUE, e.g. run.speed_kmh=200")]
    OverrideSyntax(String),
    #[error("override `{field}`: {reason}")]
    OverridePath { field: String, reason: String },
    #[error("invalid scenario:\n{}", .0.iter().map(|i| format!("  - {i}")).collect::<Vec<_>>().join("\n"))]
    Invalid(Vec<ValidationIssue>),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Free text shown in summaries.
    pub name: String,
    pub train: Train,
    pub track: Track,
    pub bridge: Bridge,
    pub contact: Contact,
    pub run: RunSettings,
    pub integration: Integration,
    pub coupling: Coupling,
    pub output: Output,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VehicleKind {
    /// Shinkansen 300: 10 DOF per carriage (MODEL.md §2).
    Sks300,
    /// Constant vertical forces at the axles (the static axle loads).
    MovingForce,
    /// One sprung mass on a spring-damper over one wheelset mass, per axle.
    SprungMass,
}

impl fmt::Display for VehicleKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            VehicleKind::Sks300 => "sks300",
            VehicleKind::MovingForce => "moving-force",
            VehicleKind::SprungMass => "sprung-mass",
        })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Train {
    pub model: VehicleKind,
    /// Number of carriages.
    pub cars: usize,
    /// Distance between corresponding axles of consecutive cars (m).
    pub car_spacing_m: f64,
    /// 1 linear; 2 Berg rubber secondary; 3 Berg rubber primary (MODEL.md §2).
    pub suspension: u8,
    pub car: CarBody,
    /// Berg element shape of the secondary suspension (used by type 2).
    pub rubber_secondary: RubberShape,
    /// Berg element shape of the primary suspension (used by type 3).
    pub rubber_primary: RubberShape,
    /// Averaging grid of the equivalent-linear calibration (seed §3.3).
    pub rubber_calibration: RubberCalibration,
}

/// Whole-car values of one SKS300 carriage (Wu & Yang 2003 via TTB-2D).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CarBody {
    pub body_mass_kg: f64,
    pub body_pitch_inertia_kgm2: f64,
    pub bogie_mass_kg: f64,
    pub bogie_pitch_inertia_kgm2: f64,
    pub wheelset_mass_kg: f64,
    /// Per wheelset (N/m).
    pub primary_stiffness_n_per_m: f64,
    /// Per wheelset (N·s/m).
    pub primary_damping_ns_per_m: f64,
    /// Per bogie (N/m).
    pub secondary_stiffness_n_per_m: f64,
    /// Per bogie (N·s/m).
    pub secondary_damping_ns_per_m: f64,
    /// Half the bogie-centre distance L_c (m).
    pub half_bogie_distance_m: f64,
    /// Half the wheelbase L_t (m).
    pub half_wheelbase_m: f64,
}

/// Shape of a Berg rubber element; its scale is fixed by calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RubberShape {
    /// Displacement x₂ at which the friction force reaches half its maximum from rest (m).
    pub friction_x2_m: f64,
    /// F_fmax / (k_e · x₂): how strong friction is against the elastic spring (-).
    pub friction_force_ratio: f64,
    /// Maxwell relaxation time c_v / k_v (s).
    pub maxwell_tau_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RubberCalibration {
    /// Upper end of the amplitude interval (m); the seed averages over 0-5 mm.
    pub max_amplitude_m: f64,
    /// Upper end of the frequency interval (Hz); the seed averages over 0-20 Hz.
    pub max_frequency_hz: f64,
    /// Midpoint-rule points over the amplitude interval.
    pub amplitude_points: usize,
    /// Midpoint-rule points over the frequency interval.
    pub frequency_points: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrackModel {
    Linear,
    Nonlinear,
}

/// Irregularity class of seed Table 4 (FRA classes; 6 is the best), or none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum TrackClass {
    #[serde(rename = "smooth")]
    Smooth,
    #[serde(rename = "4")]
    Class4,
    #[serde(rename = "5")]
    Class5,
    #[serde(rename = "6")]
    Class6,
}

impl TrackClass {
    /// Roughness coefficient A of seed eq. 22 (m²·rad/m), MODEL.md §3.
    pub fn psd_a(self) -> Option<f64> {
        match self {
            TrackClass::Smooth => None,
            TrackClass::Class4 => Some(2.39e-5),
            TrackClass::Class5 => Some(9.35e-6),
            TrackClass::Class6 => Some(1.5e-6),
        }
    }
    pub fn label(self) -> &'static str {
        match self {
            TrackClass::Smooth => "smooth",
            TrackClass::Class4 => "4",
            TrackClass::Class5 => "5",
            TrackClass::Class6 => "6",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Track {
    /// false: the wheels run on the bridge beam itself (seed Fig. 9 case 1).
    pub present: bool,
    pub model: TrackModel,
    pub irregularity: TrackClass,
    /// Seed of the irregularity generator (ChaCha8).
    pub seed: u64,
    /// Rails lumped into one beam (MODEL.md §1: 2).
    pub rails: u32,
    pub rail: Beam,
    /// Timoshenko rail elements between two sleepers.
    pub elements_per_bay: usize,
    pub support: Support,
    pub psd: Psd,
}

/// Timoshenko beam section (values for one rail, or the bridge girder).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Beam {
    pub youngs_modulus_pa: f64,
    pub shear_modulus_pa: f64,
    pub density_kg_m3: f64,
    pub area_m2: f64,
    pub second_moment_m4: f64,
    pub shear_coefficient: f64,
}

/// Discrete rail support, per rail seat (MODEL.md §3; Dahlberg 2002 via the seed's Table 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Support {
    pub sleeper_spacing_m: f64,
    pub sleeper_mass_kg: f64,
    pub pad_stiffness_n_per_m: f64,
    pub pad_damping_ns_per_m: f64,
    pub ballast_stiffness_n_per_m: f64,
    pub ballast_damping_ns_per_m: f64,
    pub pad_linear_stiffness_n_per_m: f64,
    pub pad_cubic_stiffness_n_per_m3: f64,
    pub ballast_linear_stiffness_n_per_m: f64,
    pub ballast_cubic_stiffness_n_per_m3: f64,
}

/// Irregularity spectrum parameters (seed eq. 22, Table 4) and sampling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Psd {
    pub omega1_rad_per_m: f64,
    pub omega2_rad_per_m: f64,
    pub min_wavelength_m: f64,
    pub max_wavelength_m: f64,
    /// Grid spacing of the generated profile (m); the profile is one inverse
    /// FFT over a period longer than the rail, so it never repeats on the run.
    pub sample_spacing_m: f64,
    /// The profile fades in (raised cosine) over this distance ahead of the
    /// leading wheelset's start, so that the train starts at rest on smooth rail (m).
    pub ramp_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BridgeSupport {
    SimplySupported,
    Elastic,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bridge {
    /// true: the bridge does not move (seed Fig. 9 case 2).
    pub rigid: bool,
    pub support: BridgeSupport,
    /// γ_sup = K_ref / K_E-S with K_ref = 294.71 MN/m (seed eq. 31-32); used when elastic.
    pub support_ratio: f64,
    pub length_m: f64,
    pub section: Beam,
    /// Modal damping ratio of every bridge mode (-); the seed gives none.
    pub damping_ratio: f64,
    /// Flexural modes kept in the Galerkin expansion.
    pub modes: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Contact {
    /// Hertz constant C_H of one wheel on one rail (N/m^1.5), seed eq. 23.
    pub hertz_constant_n_per_m1_5: f64,
    /// Hertz contacts in parallel per wheelset on the lumped rail (MODEL.md §1: 2).
    pub contacts_per_wheelset: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSettings {
    /// Train speed (km/h), constant.
    pub speed_kmh: f64,
    /// Time step (s).
    pub dt_s: f64,
    /// Distance of the front axle before the bridge entrance at t = 0 (m).
    pub approach_m: f64,
    /// Distance the last axle runs past the bridge exit before the run ends (m).
    pub settling_m: f64,
    /// Rail beyond the outermost axles at start and end (m), so that the rail ends do not matter.
    pub rail_margin_m: f64,
    /// Solve, each step, only the rail within `rail_margin_m` of the
    /// outermost axles and hold the rest at rest (docs/model.md); false
    /// solves the whole modelled rail every step.
    #[serde(default = "default_true")]
    pub moving_window: bool,
}

fn default_true() -> bool {
    true
}

impl RunSettings {
    pub fn speed_ms(&self) -> f64 {
        self.speed_kmh / 3.6
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Integration {
    /// Newmark β (1/4: average acceleration).
    pub newmark_beta: f64,
    /// Newmark γ (1/2).
    pub newmark_gamma: f64,
    /// Newton iterations inside one subsystem step, at most.
    pub newton_max_iterations: usize,
    /// Newton stops when the displacement increment is below this times max(1 mm, |u|) (-).
    pub newton_tolerance: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Relaxation {
    Constant,
    Aitken,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Coupling {
    /// Coupling iterations per step at most (1 = explicit, serial staggered).
    pub max_iterations: usize,
    /// Converged when ‖ΔF‖₂ / ‖F‖₂ of the contact forces is below this (-).
    pub tolerance: f64,
    pub relaxation: Relaxation,
    /// Constant relaxation factor, or Aitken's first factor (0 < ω ≤ 1).
    pub relaxation_factor: f64,
    /// The track answers forces consistent with each wheel's reported step
    /// compliance (fewer iterations; the converged answer is the same).
    /// false: plain Dirichlet-Neumann.
    pub wheel_compliance: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Keep every n-th step in time histories (CSV); 1 keeps all.
    pub history_every: usize,
}

impl Scenario {
    /// The embedded default scenario.
    pub fn default_scenario() -> Scenario {
        Self::from_toml_str(DEFAULT_SCENARIO_TOML, &[]).expect("embedded default scenario is valid")
    }

    /// Parse, apply `FIELD=VALUE` overrides, deserialize and validate.
    pub fn from_toml_str(text: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e| ScenarioError::Toml(e.to_string()))?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        let scenario: Scenario = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| ScenarioError::Schema(e.message().to_string()))?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// Read a file (or the embedded default when `path` is None).
    pub fn load(path: Option<&str>, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        match path {
            None => Self::from_toml_str(DEFAULT_SCENARIO_TOML, overrides),
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|source| ScenarioError::Io {
                    path: p.to_string(),
                    source,
                })?;
                Self::from_toml_str(&text, overrides)
            }
        }
    }

    /// Canonical TOML of the resolved scenario (what a digest is taken over).
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("scenario serializes")
    }

    /// FNV-1a 64-bit digest of the canonical TOML: the same scenario gives the
    /// same digest on every machine (no hash-map order, no randomness).
    pub fn digest(&self) -> String {
        let h = digest::fnv1a(self.to_toml_string().as_bytes(), digest::FNV_OFFSET);
        format!("{h:016x}")
    }

    pub fn validate(&self) -> Result<(), ScenarioError> {
        let issues = validate::check(self);
        if issues.is_empty() {
            Ok(())
        } else {
            Err(ScenarioError::Invalid(issues))
        }
    }

    /// Static load of one wheelset (N): a quarter body, half a bogie, the wheelset.
    pub fn static_axle_load_n(&self) -> f64 {
        let c = &self.train.car;
        (c.body_mass_kg / 4.0 + c.bogie_mass_kg / 2.0 + c.wheelset_mass_kg) * GRAVITY_MS2
    }

    /// Linearised Hertz stiffness of one wheelset at its static load (N/m):
    /// n contacts in parallel, each dF/dδ = 1.5·C_H^(2/3)·P^(1/3).
    pub fn linear_contact_stiffness_n_per_m(&self) -> f64 {
        let n = self.contact.contacts_per_wheelset.max(1) as f64;
        let p = self.static_axle_load_n() / n;
        n * 1.5 * self.contact.hertz_constant_n_per_m1_5.powf(2.0 / 3.0) * p.powf(1.0 / 3.0)
    }

    /// Offsets of the four wheelsets of a car from its centre (m, forward
    /// positive): front bogie front/rear axle, rear bogie front/rear axle.
    pub fn car_axle_offsets_m(&self) -> [f64; 4] {
        let (lc, lt) = (
            self.train.car.half_bogie_distance_m,
            self.train.car.half_wheelbase_m,
        );
        [lc + lt, lc - lt, -lc + lt, -lc - lt]
    }

    /// Distance of every wheelset behind the leading one (m), car by car, front to rear.
    pub fn axle_offsets_m(&self) -> Vec<f64> {
        let o = self.car_axle_offsets_m();
        (0..self.train.cars)
            .flat_map(|i| o.map(|x| o[0] - x + i as f64 * self.train.car_spacing_m))
            .collect()
    }

    /// Distance behind the train's leading wheelset (m) of the wheelsets of `cars`.
    pub fn axle_offsets_of_m(&self, cars: CarRange) -> Vec<f64> {
        self.axle_offsets_m()[cars.first_wheelset()..4 * cars.last].to_vec()
    }

    /// Leading wheelset to last wheelset (m).
    pub fn axle_span_m(&self) -> f64 {
        self.axle_offsets_m().last().copied().unwrap_or(0.0)
    }

    /// Track coordinate of the leading wheelset at t = 0 (m): the bridge
    /// entrance is x = 0 and the train runs towards +x.
    pub fn front_axle_start_m(&self) -> f64 {
        -self.run.approach_m
    }

    /// Steps of the crossing: from the start until the last wheelset is
    /// `settling_m` past the bridge exit.
    pub fn run_steps(&self) -> u64 {
        let dist =
            self.run.approach_m + self.bridge.length_m + self.axle_span_m() + self.run.settling_m;
        (dist / self.run.speed_ms() / self.run.dt_s).ceil() as u64
    }

    /// Rail extent (m): from behind the last wheelset at start to ahead of the
    /// leading wheelset at the end, each with `rail_margin_m` to spare.
    pub fn rail_extent_m(&self) -> (f64, f64) {
        let start = self.front_axle_start_m() - self.axle_span_m() - self.run.rail_margin_m;
        let end = self.front_axle_start_m()
            + self.run_steps() as f64 * self.run.dt_s * self.run.speed_ms()
            + self.run.rail_margin_m;
        (start, end)
    }

    /// Natural frequency of a wheelset on its linearised contact (Hz).
    pub fn contact_frequency_hz(&self) -> f64 {
        (self.linear_contact_stiffness_n_per_m() / self.train.car.wheelset_mass_kg).sqrt()
            / (2.0 * std::f64::consts::PI)
    }
}

/// Set `a.b.c = value` in a TOML table. The value is read as TOML (number,
/// boolean, string, array); a bare word that is not TOML is taken as a string.
fn apply_override(table: &mut toml::Table, text: &str) -> Result<(), ScenarioError> {
    let (path, raw) = text
        .split_once('=')
        .ok_or_else(|| ScenarioError::OverrideSyntax(text.to_string()))?;
    let path = path.trim();
    let raw = raw.trim();
    if path.is_empty() {
        return Err(ScenarioError::OverrideSyntax(text.to_string()));
    }
    let value = parse_override_value(raw);
    let keys: Vec<&str> = path.split('.').collect();
    let mut cur = table;
    for (i, key) in keys.iter().enumerate() {
        if i + 1 == keys.len() {
            if !cur.contains_key(*key) {
                return Err(ScenarioError::OverridePath {
                    field: path.to_string(),
                    reason: format!(
                        "no field `{key}` here; known: {}",
                        cur.keys().cloned().collect::<Vec<_>>().join(", ")
                    ),
                });
            }
            // Keep the type of the field: an integer field given 2.0 stays refused by serde,
            // but a float field given 200 becomes 200.0.
            let value = match (&cur[*key], value) {
                (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
                (toml::Value::String(_), toml::Value::Integer(i)) => {
                    toml::Value::String(i.to_string())
                }
                (_, v) => v,
            };
            cur.insert(key.to_string(), value);
            return Ok(());
        }
        match cur.get_mut(*key) {
            Some(toml::Value::Table(t)) => cur = t,
            _ => {
                return Err(ScenarioError::OverridePath {
                    field: path.to_string(),
                    reason: format!("`{key}` is not a section of the scenario"),
                })
            }
        }
    }
    unreachable!("loop returns at the last key")
}

fn parse_override_value(raw: &str) -> toml::Value {
    let doc = format!("v = {raw}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or(toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

#[cfg(test)]
mod tests;

//! The scenario's schema: every input of a run, as plain serde data with
//! its unit and its source beside it. Unknown fields are refused.

use serde::{Deserialize, Serialize};
use std::fmt;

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

/// The paper's three suspension types; written as their number (1, 2, 3)
/// in a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "i64", into = "u8")]
pub enum Suspension {
    /// Type 1: linear primary and secondary springs and dampers.
    Linear,
    /// Type 2: a Berg rubber element in the secondary suspension.
    RubberSecondary,
    /// Type 3: a Berg rubber element in the primary suspension.
    RubberPrimary,
}

impl Suspension {
    /// The paper's number of the type.
    pub fn number(self) -> u8 {
        match self {
            Suspension::Linear => 1,
            Suspension::RubberSecondary => 2,
            Suspension::RubberPrimary => 3,
        }
    }
}

impl From<Suspension> for u8 {
    fn from(s: Suspension) -> u8 {
        s.number()
    }
}

impl TryFrom<i64> for Suspension {
    type Error = String;
    fn try_from(v: i64) -> Result<Self, String> {
        match v {
            1 => Ok(Suspension::Linear),
            2 => Ok(Suspension::RubberSecondary),
            3 => Ok(Suspension::RubberPrimary),
            _ => Err(format!(
                "train.suspension = {v}: allowed 1 (linear), 2 (rubber secondary), 3 (rubber primary)"
            )),
        }
    }
}

impl fmt::Display for Suspension {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.number())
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
    /// 1 linear; 2 Berg rubber secondary; 3 Berg rubber primary (docs/model.md).
    pub suspension: Suspension,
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

impl fmt::Display for TrackModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            TrackModel::Linear => "linear",
            TrackModel::Nonlinear => "nonlinear",
        })
    }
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

impl fmt::Display for BridgeSupport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            BridgeSupport::SimplySupported => "simply supported",
            BridgeSupport::Elastic => "elastically supported",
        })
    }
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
    /// Steps between checkpoints (rounded up to whole coupling windows; 0:
    /// none): the run's state is logged there and `railcosim resume`
    /// restarts from the latest (docs/logs.md). At the default step, 500
    /// steps (0.2 s) bound the work a resume repeats to about 5% of the
    /// default crossing. It sets where the coupling's lookahead restarts,
    /// so it is part of the scenario.
    #[serde(default = "default_checkpoint_every")]
    pub checkpoint_every: usize,
    /// Stop after this many steps (0: the whole crossing): a quick look at
    /// the start of a run, e.g. to compare coupling settings. Left out of
    /// the canonical TOML when 0, so a whole crossing's digest is the same
    /// as before the field existed.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub stop_after_steps: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

fn default_checkpoint_every() -> usize {
    500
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
    /// Newton on the wheels' contact forces (docs/model.md "Solution"),
    /// converged 1000× tighter: on the linear track alone, with the rail's
    /// linear part factored once per window; on the nonlinear track with
    /// the cubic pads' and ballast's remainder over their tangent iterated
    /// outside. false: global iterations over the window (as wheels on the
    /// beam always use).
    #[serde(default = "default_true")]
    pub contact_newton: bool,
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
    /// Steps per coupling window (`--coupling-window`): the vehicles are
    /// exchanged with once per window, not per step (docs/model.md,
    /// "Coupling windows"). 1 is per-step coupling.
    #[serde(default = "one_step")]
    pub window_steps: usize,
}

fn one_step() -> usize {
    1
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Keep every n-th step in time histories (CSV); 1 keeps all.
    pub history_every: usize,
}

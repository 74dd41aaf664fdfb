//! What the comfort monitor publishes for anyone (UTF-8 JSON).

use serde::{Deserialize, Serialize};

/// On `keys::monitor_running`, every `--every` steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonitorRunning {
    pub step: u64,
    pub t_s: f64,
    /// Largest |car-body acceleration| so far, over every car and point (m/s²).
    pub running_max_acc_ms2: f64,
    /// Bridge midspan deflection at this step (m, down positive).
    pub midspan_deflection_m: f64,
}

/// Comfort indicators at one point of a car body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointComfort {
    pub max_acc_ms2: f64,
    pub sperling_wz: f64,
    pub dominant_freq_hz: f64,
    /// EN 12299: r.m.s. of the Wb-weighted acceleration (m/s²).
    pub en12299_wb_rms_ms2: f64,
    /// EN 12299: largest 5 s r.m.s. of the Wb-weighted acceleration (m/s²).
    pub en12299_cc_z_ms2: f64,
    /// ISO 2631-1: r.m.s. of the Wk-weighted acceleration (m/s²).
    pub iso2631_wk_rms_ms2: f64,
    /// ISO 2631-1: vibration dose value (m/s^1.75).
    pub iso2631_vdv_ms175: f64,
    /// EN 1990 A2: `very good`, `good`, `acceptable` or `beyond`.
    pub en1990_comfort_level: String,
}

/// One car: body centre, over the front and over the rear bogie.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CarComfort {
    pub centre: PointComfort,
    pub front: PointComfort,
    pub rear: PointComfort,
}

/// On `keys::monitor_summary` at the end (and the monitor's `--out` file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonitorSummary {
    pub steps: u64,
    pub cars: Vec<CarComfort>,
}

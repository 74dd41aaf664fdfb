//! What the master answers any node that asks (UTF-8 JSON on the scenario
//! queryable, `keys::scenario`): the resolved scenario, its digest, how it
//! was given, and the derived numbers an external model needs, so a model in
//! any language reads exactly the master's parameters without parsing TOML.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioReply {
    pub protocol: u32,
    /// The digest to echo in the hello.
    pub digest: String,
    /// The resolved scenario, every field (docs/model.md names them).
    pub scenario: serde_json::Value,
    /// The same as TOML: `Scenario::from_toml_str` of it gives the same digest.
    pub resolved_toml: String,
    pub given: Given,
    pub derived: Derived,
    /// A resumed run: the log it continues (absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resumed_from: Option<ResumedFrom>,
}

/// The run a resumed run continues: its log, its run id, and the step of
/// the checkpoint it restarted from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResumedFrom {
    pub log: String,
    pub run_id: String,
    pub step: u64,
}

/// How the scenario was given to the master.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Given {
    /// The scenario file, or null for the embedded default.
    pub file: Option<String>,
    /// Its text, or null.
    pub file_text: Option<String>,
    /// `FIELD=VALUE` overrides, in the order applied.
    pub overrides: Vec<String>,
}

/// Numbers derived from the scenario, in SI units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Derived {
    pub cars: usize,
    pub wheelsets: usize,
    pub dt_s: f64,
    pub steps: u64,
    pub speed_ms: f64,
    /// The leading wheelset's position at step 0 (m, bridge entrance = 0).
    pub front_axle_start_m: f64,
    /// Each wheelset's distance behind the leading one (m).
    pub axle_offsets_m: Vec<f64>,
    /// Static load per wheelset (N).
    pub static_axle_load_n: f64,
}

impl ScenarioReply {
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a ScenarioReply serialises")
    }
    pub fn from_json(bytes: &[u8]) -> Result<Self, serde_json::Error> {
        serde_json::from_slice(bytes)
    }
}

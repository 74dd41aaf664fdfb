//! The scenario as the master describes it to every other node (the
//! scenario query's answer and the log's metadata): `ScenarioReply`.

use railcosim_msgs::master_to_nodes::{Derived, Given, ScenarioReply};
use railcosim_scenario::Scenario;

/// The reply for `s`, given as `given_file` (None: the embedded default)
/// with `overrides` applied; the file's text is included when it reads.
pub fn scenario_reply(
    s: &Scenario,
    given_file: Option<&str>,
    overrides: &[String],
) -> ScenarioReply {
    ScenarioReply {
        protocol: railcosim_msgs::PROTOCOL_VERSION,
        digest: s.digest(),
        scenario: serde_json::to_value(s).expect("a scenario serialises"),
        resolved_toml: s.to_toml_string(),
        given: Given {
            file: given_file.map(str::to_string),
            file_text: given_file.and_then(|p| std::fs::read_to_string(p).ok()),
            overrides: overrides.to_vec(),
        },
        derived: Derived {
            cars: s.train.cars,
            wheelsets: 4 * s.train.cars,
            dt_s: s.run.dt_s,
            steps: s.run_steps(),
            speed_ms: s.run.speed_ms(),
            front_axle_start_m: s.front_axle_start_m(),
            axle_offsets_m: s.axle_offsets_m(),
            static_axle_load_n: s.static_axle_load_n(),
        },
    }
}

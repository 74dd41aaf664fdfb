//! The scenario as the master describes it to every other node (the
//! scenario query's answer and the log's metadata): `ScenarioReply`.

use railcosim_msgs::master_to_nodes::{Derived, Given, ScenarioReply};
use railcosim_scenario::Scenario;

/// The reply for `s`, given as `given` (the file, its text and the
/// overrides: the binary that read them says so).
pub fn scenario_reply(s: &Scenario, given: Given) -> ScenarioReply {
    ScenarioReply {
        protocol: railcosim_msgs::PROTOCOL_VERSION,
        digest: s.digest(),
        scenario: serde_json::to_value(s).expect("a scenario serialises"),
        resolved_toml: s.to_toml_string(),
        given,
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
        resumed_from: None,
    }
}

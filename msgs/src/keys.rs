//! Key expressions, defined once. Everything of a run lives under
//! `railcosim/<run-id>/`, so two runs on one network never see each other.

/// Root of every key of a run.
pub fn root(run_id: &str) -> String {
    format!("railcosim/{run_id}")
}
/// Vehicle `vid` → master: hello (handshake). `vid` is one key chunk naming
/// the vehicle participant, by default its cars (`cars-1-5`).
pub fn vehicle_hello(run_id: &str, vid: &str) -> String {
    format!("railcosim/{run_id}/vehicle_to_master/{vid}/hello")
}
/// Every vehicle's hello (the master's handshake subscription).
pub fn vehicle_hello_all(run_id: &str) -> String {
    format!("railcosim/{run_id}/vehicle_to_master/*/hello")
}
/// Master → vehicle `vid`: handshake answer.
pub fn vehicle_welcome(run_id: &str, vid: &str) -> String {
    format!("railcosim/{run_id}/master_to_vehicle/{vid}/welcome")
}
/// Master → vehicle `vid`: advance under these forces.
pub fn advance(run_id: &str, vid: &str) -> String {
    format!("railcosim/{run_id}/master_to_vehicle/{vid}/advance")
}
/// Master → vehicle `vid`: commit the last prediction.
pub fn commit(run_id: &str, vid: &str) -> String {
    format!("railcosim/{run_id}/master_to_vehicle/{vid}/commit")
}
/// Vehicle `vid` → master: predicted wheel states.
pub fn wheels(run_id: &str, vid: &str) -> String {
    format!("railcosim/{run_id}/vehicle_to_master/{vid}/wheels")
}
/// Everything the master sends vehicle `vid` (its subscription).
pub fn to_vehicle(run_id: &str, vid: &str) -> String {
    format!("railcosim/{run_id}/master_to_vehicle/{vid}/*")
}
/// Master's queryable: the resolved scenario as JSON (`ScenarioReply`), so
/// a model in any language reads exactly the master's parameters.
pub fn scenario(run_id: &str) -> String {
    format!("railcosim/{run_id}/master/scenario")
}
/// Master → logger: the journal of the master's messages (`Journal`).
pub fn journal(run_id: &str) -> String {
    format!("railcosim/{run_id}/master_to_logger/journal")
}
/// Vehicle `vid` → master: the committed window's car-body accelerations.
pub fn committed(run_id: &str, vid: &str) -> String {
    format!("railcosim/{run_id}/vehicle_to_master/{vid}/committed")
}
/// Logger → master: the log is written and closed (UTF-8 JSON `{"steps": n, …}`).
pub fn logger_done(run_id: &str) -> String {
    format!("railcosim/{run_id}/logger/done")
}
/// The liveliness node name of vehicle `vid`.
pub fn vehicle_node(vid: &str) -> String {
    format!("vehicle-{vid}")
}
/// The default vehicle id of the cars `first..=last` (1-based).
pub fn vehicle_id(first_car: usize, last_car: usize) -> String {
    format!("cars-{first_car}-{last_car}")
}
/// Master → monitor: committed steps (`Steps`, per window or a few).
pub fn steps(run_id: &str) -> String {
    format!("railcosim/{run_id}/to_monitor/steps")
}
/// Master → everyone: the run is over (or stopped, with the reason).
pub fn end(run_id: &str) -> String {
    format!("railcosim/{run_id}/control/end")
}
/// Monitor → anyone: running indicators (UTF-8 JSON).
pub fn monitor_running(run_id: &str) -> String {
    format!("railcosim/{run_id}/monitor/running")
}
/// Monitor → anyone: final per-car indicators (UTF-8 JSON).
pub fn monitor_summary(run_id: &str) -> String {
    format!("railcosim/{run_id}/monitor/summary")
}
/// Liveliness token of a node (`track-bridge`, `vehicle-<vid>`, `comfort-monitor`, `mcap-logger`).
pub fn alive(run_id: &str, node: &str) -> String {
    format!("railcosim/{run_id}/alive/{node}")
}
/// Every liveliness token of a run.
pub fn alive_all(run_id: &str) -> String {
    format!("railcosim/{run_id}/alive/*")
}

/// A run id (or vehicle id) is one key chunk: letters, digits, '-', '_'.
pub fn valid_run_id(run_id: &str) -> bool {
    !run_id.is_empty()
        && run_id.len() <= 64
        && run_id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

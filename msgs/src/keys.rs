//! Key expressions, defined once. Everything of a run lives under
//! `railcosim/<run-id>/`, so two runs on one network never see each other.

/// Root of every key of a run.
pub fn root(run_id: &str) -> String {
    format!("railcosim/{run_id}")
}
/// Vehicle → master: hello (handshake).
pub fn vehicle_hello(run_id: &str) -> String {
    format!("railcosim/{run_id}/vehicle_to_master/hello")
}
/// Master → vehicle: handshake answer.
pub fn vehicle_welcome(run_id: &str) -> String {
    format!("railcosim/{run_id}/master_to_vehicle/welcome")
}
/// Master → vehicle: advance under these forces.
pub fn advance(run_id: &str) -> String {
    format!("railcosim/{run_id}/master_to_vehicle/advance")
}
/// Master → vehicle: commit the last prediction.
pub fn commit(run_id: &str) -> String {
    format!("railcosim/{run_id}/master_to_vehicle/commit")
}
/// Vehicle → master: predicted wheel states.
pub fn wheels(run_id: &str) -> String {
    format!("railcosim/{run_id}/vehicle_to_master/wheels")
}
/// Master → monitor and logger: one committed step.
pub fn step(run_id: &str) -> String {
    format!("railcosim/{run_id}/to_monitor/step")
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
/// Liveliness token of a node (`track-bridge`, `vehicle`, `comfort-monitor`, `mcap-logger`).
pub fn alive(run_id: &str, node: &str) -> String {
    format!("railcosim/{run_id}/alive/{node}")
}
/// Every liveliness token of a run.
pub fn alive_all(run_id: &str) -> String {
    format!("railcosim/{run_id}/alive/*")
}

/// A run id is one key chunk: letters, digits, '-', '_'.
pub fn valid_run_id(run_id: &str) -> bool {
    !run_id.is_empty()
        && run_id.len() <= 64
        && run_id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

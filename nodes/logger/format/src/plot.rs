//! The JSON channels a viewer plots (Foxglove, the Python `mcap` reader):
//! derived from each committed `Step`, with a JSON Schema each.

use crate::LogMessage;
use railcosim_msgs::to_monitor::Step;
use serde_json::json;

/// (topic, JSON Schema) of every plot channel.
pub const PLOT_TOPICS: &[(&str, &str)] = &[
    (
        "plot/cars",
        r#"{"title":"Car-body vertical accelerations (m/s², down positive), index = car - 1","type":"object","properties":{"t_s":{"type":"number"},"centre_ms2":{"type":"array","items":{"type":"number"}},"front_ms2":{"type":"array","items":{"type":"number"}},"rear_ms2":{"type":"array","items":{"type":"number"}}},"required":["t_s","centre_ms2","front_ms2","rear_ms2"]}"#,
    ),
    (
        "plot/contact_forces",
        r#"{"title":"Wheel-rail contact forces (N, compression positive), index = wheelset, front to rear","type":"object","properties":{"t_s":{"type":"number"},"forces_n":{"type":"array","items":{"type":"number"}}},"required":["t_s","forces_n"]}"#,
    ),
    (
        "plot/bridge",
        r#"{"title":"Bridge midspan deflection (m) and acceleration (m/s²), down positive","type":"object","properties":{"t_s":{"type":"number"},"midspan_deflection_m":{"type":"number"},"midspan_acc_ms2":{"type":"number"}},"required":["t_s","midspan_deflection_m","midspan_acc_ms2"]}"#,
    ),
    (
        "plot/irregularity",
        r#"{"title":"Position (m) and vertical irregularity (m) under the leading wheelset","type":"object","properties":{"t_s":{"type":"number"},"front_x_m":{"type":"number"},"front_irregularity_m":{"type":"number"}},"required":["t_s","front_x_m","front_irregularity_m"]}"#,
    ),
    (
        "plot/coupling",
        r#"{"title":"Coupling iterations and final relative force residual of the step","type":"object","properties":{"t_s":{"type":"number"},"iterations":{"type":"integer"},"residual":{"type":"number"}},"required":["t_s","iterations","residual"]}"#,
    ),
    (
        "plot/comfort",
        r#"{"title":"Ride comfort per car (index = car - 1): Sperling W_z and max |acceleration| (m/s²), worst of centre, front and rear; running every 1000 steps, and final (running = false, with every indicator in cars)","type":"object","properties":{"t_s":{"type":"number"},"running":{"type":"boolean"},"sperling_wz":{"type":"array","items":{"type":"number"}},"max_acc_ms2":{"type":"array","items":{"type":"number"}},"cars":{"type":"array","items":{"type":"object"}}},"required":["t_s","running","sperling_wz","max_acc_ms2"]}"#,
    ),
];

pub(crate) fn schema_of(topic: &str) -> Option<String> {
    PLOT_TOPICS
        .iter()
        .find(|(t, _)| *t == topic)
        .map(|(_, s)| s.to_string())
}

/// The plot messages of one committed step.
pub fn plot_messages(s: &Step, log_time_ns: u64, publish_time_ns: u64) -> Vec<LogMessage> {
    let step = s.header.step;
    let m = |topic: &str, v: serde_json::Value| LogMessage {
        topic: topic.into(),
        step,
        log_time_ns,
        publish_time_ns,
        data: v.to_string().into_bytes(),
    };
    vec![
        m(
            "plot/cars",
            json!({
                "t_s": s.t_s,
                "centre_ms2": s.cars.iter().map(|c| c.centre_ms2).collect::<Vec<_>>(),
                "front_ms2": s.cars.iter().map(|c| c.front_ms2).collect::<Vec<_>>(),
                "rear_ms2": s.cars.iter().map(|c| c.rear_ms2).collect::<Vec<_>>(),
            }),
        ),
        m(
            "plot/contact_forces",
            json!({"t_s": s.t_s, "forces_n": s.contact_forces_n}),
        ),
        m(
            "plot/bridge",
            json!({
                "t_s": s.t_s,
                "midspan_deflection_m": s.midspan_deflection_m,
                "midspan_acc_ms2": s.midspan_acc_ms2,
            }),
        ),
        m(
            "plot/irregularity",
            json!({
                "t_s": s.t_s,
                "front_x_m": s.front_x_m,
                "front_irregularity_m": s.front_irregularity_m,
            }),
        ),
        m(
            "plot/coupling",
            json!({
                "t_s": s.t_s,
                "iterations": s.header.iteration,
                "residual": s.coupling_residual,
            }),
        ),
    ]
}

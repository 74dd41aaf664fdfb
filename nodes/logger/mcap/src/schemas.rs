//! The JSON channels' schemas (under `plot/`): part of the format, so a
//! reader knows every channel without the code that fills them.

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

fn schema_of(topic: &str) -> Option<String> {
    PLOT_TOPICS
        .iter()
        .find(|(t, _)| *t == topic)
        .map(|(_, s)| s.to_string())
}

/// A plot channel's schema as the log names it: (name, encoding, text).
pub fn plot_schema(topic: &str) -> Option<(String, &'static str, String)> {
    schema_of(topic).map(|js| {
        (
            format!("railcosim.{}", topic.replace('/', ".")),
            "jsonschema",
            js,
        )
    })
}

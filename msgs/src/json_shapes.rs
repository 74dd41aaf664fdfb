//! The shapes of the JSON messages (scenario reply, logger confirmation,
//! monitor messages) as docs/protocol.md shows them, computed from the
//! types: a test keeps the page and the types in step.

use serde::Serialize;
use serde_json::Value;

/// The shape of a JSON value: `number`, `string`, `bool`, `[item]`,
/// `{ "key": shape, … }` (keys sorted), `null`.
fn shape(v: &Value) -> String {
    match v {
        Value::Null => "null".into(),
        Value::Bool(_) => "bool".into(),
        Value::Number(_) => "number".into(),
        Value::String(_) => "string".into(),
        Value::Array(a) => format!("[{}]", a.first().map(shape).unwrap_or_default()),
        Value::Object(o) => {
            let f: Vec<String> = o
                .iter()
                .map(|(k, v)| format!("\"{k}\": {}", shape(v)))
                .collect();
            format!("{{ {} }}", f.join(", "))
        }
    }
}

/// Two samples' shapes as one: a field that is null in one and not in the
/// other is `shape|null`.
fn merge(a: &Value, b: &Value) -> String {
    match (a, b) {
        (Value::Null, Value::Null) => "null".into(),
        (Value::Null, x) | (x, Value::Null) => format!("{}|null", shape(x)),
        (Value::Object(x), Value::Object(y)) => {
            let f: Vec<String> = x
                .iter()
                .map(|(k, v)| format!("\"{k}\": {}", merge(v, y.get(k).unwrap_or(&Value::Null))))
                .collect();
            format!("{{ {} }}", f.join(", "))
        }
        (x, _) => shape(x),
    }
}

/// `name: shape` of a type, from a sample with every option set and one
/// with none.
pub fn describe<T: Serialize>(name: &str, full: &T, empty: &T) -> String {
    let (a, b) = (
        serde_json::to_value(full).expect("serialises"),
        serde_json::to_value(empty).expect("serialises"),
    );
    format!("{name}: {}", merge(&a, &b))
}

#[cfg(test)]
mod tests {
    use super::describe;
    use crate::logger_to_master::LoggerDone;
    use crate::master_to_nodes::{Derived, Given, ResumedFrom, ScenarioReply};
    use crate::monitor_to_nodes::{CarComfort, MonitorRunning, MonitorSummary, PointComfort};

    /// The block of docs/protocol.md between its json-shapes markers.
    fn documented() -> String {
        let page = include_str!("../../docs/protocol.md");
        let (_, rest) = page
            .split_once("<!-- json-shapes:begin -->")
            .expect("docs/protocol.md has a json-shapes block");
        let (block, _) = rest
            .split_once("<!-- json-shapes:end -->")
            .expect("its end");
        block
            .trim()
            .trim_start_matches("```text")
            .trim_end_matches("```")
            .trim()
            .to_string()
    }

    fn shapes() -> String {
        let given = |some: bool| Given {
            file: some.then(|| "s.toml".into()),
            file_text: some.then(|| "name = \"x\"".into()),
            overrides: vec!["run.speed_kmh=250".into()],
        };
        let reply = |some: bool| ScenarioReply {
            protocol: 2,
            digest: "0123456789abcdef".into(),
            scenario: serde_json::json!({}),
            resolved_toml: String::new(),
            given: given(some),
            derived: Derived {
                cars: 1,
                wheelsets: 4,
                dt_s: 4e-4,
                steps: 1,
                speed_ms: 1.0,
                front_axle_start_m: -20.0,
                axle_offsets_m: vec![0.0],
                static_axle_load_n: 1.0,
            },
            resumed_from: some.then(|| ResumedFrom {
                log: "logs/run-1.mcap".into(),
                run_id: "run-1".into(),
                step: 500,
            }),
        };
        let p = PointComfort {
            max_acc_ms2: 1.0,
            sperling_wz: 2.0,
            dominant_freq_hz: 3.0,
            en12299_wb_rms_ms2: 0.1,
            en12299_cc_z_ms2: 0.2,
            iso2631_wk_rms_ms2: 0.3,
            iso2631_vdv_ms175: 0.4,
            en1990_comfort_level: "very good".into(),
        };
        let summary = MonitorSummary {
            steps: 1,
            cars: vec![CarComfort {
                centre: p.clone(),
                front: p.clone(),
                rear: p,
            }],
        };
        let running = MonitorRunning {
            step: 250,
            t_s: 0.1,
            running_max_acc_ms2: 1.0,
            midspan_deflection_m: 1e-3,
        };
        let done = LoggerDone {
            steps: 1,
            path: "logs/run.mcap".into(),
        };
        [
            describe("ScenarioReply", &reply(true), &reply(false)),
            describe("LoggerDone", &done, &done),
            describe("MonitorRunning", &running, &running),
            describe("MonitorSummary", &summary, &summary),
        ]
        .join("\n")
    }

    #[test]
    fn docs_protocol_md_shows_the_json_messages_as_the_types_are() {
        let (doc, types) = (documented(), shapes());
        assert!(
            doc == types,
            "docs/protocol.md's json-shapes block is out of date; it should read:\n{types}"
        );
    }

    #[test]
    fn the_json_messages_refuse_unknown_fields() {
        let e = LoggerDone::from_json(br#"{"steps": 1, "path": "x", "extra": 2}"#).unwrap_err();
        assert!(e.to_string().contains("unknown field `extra`"), "{e}");
        assert!(ScenarioReply::from_json(b"{}").is_err());
    }
}

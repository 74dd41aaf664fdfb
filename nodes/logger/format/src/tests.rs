use super::*;
use railcosim_msgs::encode;

#[test]
fn diff_names_the_summary_field_where_two_ends_differ() {
    use crate::diff::{compare_logs, StepDifference};
    use railcosim_msgs::to_monitor::End;
    let toml = railcosim_scenario::Scenario::default_scenario().to_toml_string();
    let log = |summary: &str| {
        let mut c = LogContents::default();
        c.metadata.insert(
            META_SCENARIO.into(),
            [("resolved_toml".to_string(), toml.clone())].into(),
        );
        c.messages.push(LogMessage {
            topic: "control/end".into(),
            step: 3,
            log_time_ns: 0,
            publish_time_ns: 0,
            data: encode(&End {
                protocol: railcosim_msgs::PROTOCOL_VERSION,
                ok: true,
                steps: 3,
                reason: String::new(),
                summary_json: summary.into(),
            }),
        });
        c
    };
    // The wall clock is not compared; another value is, by its name.
    let a = log(r#"{"sperling_wz": 2.5, "wall_time_s": 1.0}"#);
    let b = log(r#"{"sperling_wz": 2.5, "wall_time_s": 7.0}"#);
    assert!(compare_logs(&a, &b).unwrap().identical());
    let c = log(r#"{"sperling_wz": 2.6, "wall_time_s": 1.0}"#);
    match compare_logs(&a, &c).unwrap().first_difference {
        Some(StepDifference::Field {
            step,
            channel,
            field,
            ..
        }) => {
            assert_eq!((step, channel.as_str()), (3, "control/end"));
            assert_eq!(
                field,
                (
                    "summary_json.sperling_wz".into(),
                    "2.5".into(),
                    "2.6".into()
                )
            );
        }
        d => panic!("{d:?}"),
    }
}

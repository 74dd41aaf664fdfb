//! What a log holds: channels, counts, time span, the run's metadata and
//! summary, complete or not.

use crate::{LogContents, META_LOGGER, META_RUN, META_SUMMARY};
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Debug, Clone, Serialize)]
pub struct Channel {
    pub topic: String,
    pub messages: u64,
    pub bytes: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Attachment {
    pub name: String,
    pub media_type: String,
    pub bytes: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Inspection {
    pub complete: bool,
    /// "complete", or why not.
    pub status: String,
    pub finished_file: bool,
    pub recovered: bool,
    pub last_step: u64,
    pub expected_steps: Option<u64>,
    /// First and last log time (s).
    pub time_span_s: [f64; 2],
    pub messages: usize,
    pub channels: Vec<Channel>,
    pub metadata: Vec<String>,
    pub attachments: Vec<Attachment>,
    pub run: BTreeMap<String, String>,
    pub summary: Option<serde_json::Value>,
    /// A resumed run's: the log it continues (`log`, `run_id`, `step`).
    pub resumed_from: Option<BTreeMap<String, String>>,
    /// Checkpoints: how many, the last one's step, bytes in all.
    pub checkpoints: (u64, u64, u64),
}

pub fn inspect(c: &LogContents) -> Inspection {
    let mut channels: BTreeMap<String, (u64, u64)> = BTreeMap::new();
    for m in &c.messages {
        let e = channels.entry(m.topic.clone()).or_default();
        e.0 += 1;
        e.1 += m.data.len() as u64;
    }
    let t0 = c.messages.iter().map(|m| m.log_time_ns).min().unwrap_or(0);
    let t1 = c.messages.iter().map(|m| m.log_time_ns).max().unwrap_or(0);
    let run = c.metadata.get(META_RUN).cloned().unwrap_or_default();
    let expected: Option<u64> = run.get("steps").and_then(|s| s.parse().ok());
    let summary = c
        .metadata
        .get(META_SUMMARY)
        .and_then(|m| m.get("summary_json"))
        .and_then(|s| serde_json::from_str(s).ok());
    let recovered = c
        .metadata
        .get(META_LOGGER)
        .and_then(|m| m.get("recovered"))
        .is_some();
    let status = if c.complete() {
        "complete".to_string()
    } else {
        format!(
            "INCOMPLETE: {} (last step {} of {})",
            c.truncated.clone().unwrap_or_else(|| if recovered {
                "recovered from a truncated log".into()
            } else {
                "the run did not end well".into()
            }),
            c.last_step(),
            expected.map(|e| e.to_string()).unwrap_or("?".into())
        )
    };
    Inspection {
        complete: c.complete(),
        status,
        finished_file: c.finished,
        recovered,
        last_step: c.last_step(),
        expected_steps: expected,
        time_span_s: [t0 as f64 * 1e-9, t1 as f64 * 1e-9],
        messages: c.messages.len(),
        channels: channels
            .into_iter()
            .map(|(topic, (messages, bytes))| Channel {
                topic,
                messages,
                bytes,
            })
            .collect(),
        metadata: c.metadata.keys().cloned().collect(),
        attachments: c
            .attachments
            .iter()
            .map(|(n, m, d)| Attachment {
                name: n.clone(),
                media_type: m.clone(),
                bytes: d.len(),
            })
            .collect(),
        run,
        summary,
        resumed_from: c.metadata.get(crate::META_RESUME).cloned(),
        checkpoints: c
            .topic(railcosim_msgs::master_to_logger::CHECKPOINT_TOPIC)
            .fold((0, 0, 0), |(n, _, b), m| {
                (n + 1, m.step, b + m.data.len() as u64)
            }),
    }
}

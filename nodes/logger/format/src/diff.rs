//! Are two logs the same run, and where do they first differ: scenarios
//! field by field, then per-step digests over the wire messages in a
//! canonical order (the order in which a logger heard the vehicles of one
//! step does not matter, what they said does).

use crate::{message_type, scenario_of, LogContents, LogError};
use railcosim_msgs::master_to_vehicle::{Advance, Commit, Welcome};
use railcosim_msgs::to_monitor::{End, Step};
use railcosim_msgs::vehicle_to_master::{Committed, Hello, Wheels};
use railcosim_msgs::{decode, encode};
use railcosim_scenario::digest::fnv1a;
use std::collections::BTreeMap;

/// A message decoded to JSON (for reports and field-by-field comparison);
/// an End's summary is parsed, and its wall-clock fields dropped when `det`.
pub fn to_json(topic: &str, data: &[u8], det: bool) -> serde_json::Value {
    fn j<M: railcosim_msgs::Message>(d: &[u8]) -> serde_json::Value {
        match decode::<M>(d) {
            Ok(m) => serde_json::to_value(&m).unwrap_or_default(),
            Err(e) => serde_json::json!({ "undecodable": e.to_string() }),
        }
    }
    match message_type(topic) {
        "Hello" => j::<Hello>(data),
        "Welcome" => j::<Welcome>(data),
        "Advance" => j::<Advance>(data),
        "Wheels" => j::<Wheels>(data),
        "Commit" => j::<Commit>(data),
        "Committed" => j::<Committed>(data),
        "Step" => j::<Step>(data),
        "End" => {
            let mut v = j::<End>(data);
            if let Some(s) = v.get("summary_json").and_then(|s| s.as_str()) {
                let mut sj: serde_json::Value = serde_json::from_str(s).unwrap_or_default();
                if det {
                    if let Some(o) = sj.as_object_mut() {
                        o.remove("wall_time_s");
                        o.remove("real_time_factor");
                    }
                }
                v["summary_json"] = sj;
            }
            v
        }
        _ => serde_json::from_slice(data).unwrap_or_else(|_| serde_json::json!(data)),
    }
}

/// A field where two values differ: (path, first value, second value).
pub type FieldDifference = (String, String, String);

/// The first path where two JSON values differ, with the two values.
pub fn first_difference(
    a: &serde_json::Value,
    b: &serde_json::Value,
    path: String,
) -> Option<FieldDifference> {
    use serde_json::Value::*;
    match (a, b) {
        (Object(x), Object(y)) => {
            for (k, va) in x {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match y.get(k) {
                    Some(vb) => {
                        if let Some(d) = first_difference(va, vb, p) {
                            return Some(d);
                        }
                    }
                    None => return Some((p, va.to_string(), "(missing)".into())),
                }
            }
            y.keys()
                .find(|k| !x.contains_key(*k))
                .map(|k| (format!("{path}.{k}"), "(missing)".into(), y[k].to_string()))
        }
        (Array(x), Array(y)) => {
            if x.len() != y.len() {
                return Some((
                    format!("{path} (length)"),
                    x.len().to_string(),
                    y.len().to_string(),
                ));
            }
            x.iter()
                .zip(y)
                .enumerate()
                .find_map(|(i, (p, q))| first_difference(p, q, format!("{path}[{i}]")))
        }
        _ if a == b => None,
        _ => Some((path, a.to_string(), b.to_string())),
    }
}

type StepMessages = BTreeMap<u64, Vec<(String, Vec<u8>)>>;

/// The wire messages of each step in a canonical order (topic, then bytes).
fn canonical_steps(c: &LogContents) -> StepMessages {
    let mut by: StepMessages = BTreeMap::new();
    for m in &c.messages {
        if m.topic.starts_with("plot/") {
            continue; // derived from the steps
        }
        let data = match message_type(&m.topic) {
            // The summary's wall-clock fields are the only non-deterministic bytes.
            "End" => to_json(&m.topic, &m.data, true).to_string().into_bytes(),
            // The scenarios are compared on their own (by field): here the
            // question is which step the runs first differ at.
            "Hello" => match decode::<Hello>(&m.data) {
                Ok(mut h) => {
                    h.scenario_digest.clear();
                    encode(&h)
                }
                Err(_) => m.data.clone(),
            },
            _ => m.data.clone(),
        };
        by.entry(m.step).or_default().push((m.topic.clone(), data));
    }
    for v in by.values_mut() {
        v.sort();
    }
    by
}

/// One step's digest: topic, length and bytes of each message, in order.
fn digest(msgs: &[(String, Vec<u8>)]) -> u64 {
    let mut h = railcosim_scenario::digest::FNV_OFFSET;
    for (t, d) in msgs {
        h = fnv1a(t.as_bytes(), h);
        h = fnv1a(&(d.len() as u64).to_le_bytes(), h);
        h = fnv1a(d, h);
    }
    h
}

/// Where two logs first differ.
#[derive(Debug, Clone, PartialEq)]
pub enum StepDifference {
    /// The step is in one log only (`in_first`: it is in the first).
    Missing { step: u64, in_first: bool },
    /// The same channel with other contents.
    Field {
        step: u64,
        /// The coupling iteration, for advances and wheels.
        iteration: Option<u32>,
        channel: String,
        field: FieldDifference,
    },
    /// Message `index` of the step is on other channels.
    Channel {
        step: u64,
        index: usize,
        first: Option<String>,
        second: Option<String>,
    },
}

impl StepDifference {
    pub fn step(&self) -> u64 {
        match self {
            StepDifference::Missing { step, .. }
            | StepDifference::Field { step, .. }
            | StepDifference::Channel { step, .. } => *step,
        }
    }
}

/// What `diff` found.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// The first scenario field that differs, and the two digests.
    pub scenario: Option<(FieldDifference, String, String)>,
    pub first_difference: Option<StepDifference>,
    /// Wire messages and steps of the first log.
    pub messages: usize,
    pub steps: u64,
}

impl Comparison {
    pub fn identical(&self) -> bool {
        self.scenario.is_none() && self.first_difference.is_none()
    }
}

/// Compare two logs.
pub fn compare_logs(a: &LogContents, b: &LogContents) -> Result<Comparison, LogError> {
    let (ca, cb) = (scenario_of(a)?, scenario_of(b)?);
    let json = |s| serde_json::to_value(s).map_err(|e| LogError::Content(e.to_string()));
    let scenario = first_difference(&json(&ca)?, &json(&cb)?, String::new())
        .map(|d| (d, ca.digest(), cb.digest()));
    let (sa, sb) = (canonical_steps(a), canonical_steps(b));
    let mut steps: Vec<u64> = sa.keys().chain(sb.keys()).copied().collect();
    steps.sort();
    steps.dedup();
    let mut first = None;
    for step in steps {
        let (ga, gb) = (sa.get(&step), sb.get(&step));
        if ga.map(|g| digest(g)) == gb.map(|g| digest(g)) {
            continue;
        }
        let (Some(ga), Some(gb)) = (ga, gb) else {
            first = Some(StepDifference::Missing {
                step,
                in_first: ga.is_some(),
            });
            break;
        };
        for i in 0..ga.len().max(gb.len()) {
            match (ga.get(i), gb.get(i)) {
                (Some((ta, xa)), Some((tb, xb))) if ta == tb && xa == xb => continue,
                (Some((ta, xa)), Some((tb, xb))) if ta == tb => {
                    // The canonical bytes of an End are its JSON already.
                    let json = |t: &str, x: &[u8]| match message_type(t) {
                        "End" => serde_json::from_slice(x).unwrap_or_default(),
                        _ => to_json(t, x, true),
                    };
                    let (ja, jb) = (json(ta, xa), json(tb, xb));
                    let iteration = railcosim_msgs::peek_header(xa)
                        .filter(|_| matches!(message_type(ta), "Advance" | "Wheels"))
                        .map(|h| h.iteration);
                    let field = first_difference(&ja, &jb, String::new()).unwrap_or((
                        "(bytes)".into(),
                        format!("{xa:?}"),
                        format!("{xb:?}"),
                    ));
                    first = Some(StepDifference::Field {
                        step,
                        iteration,
                        channel: ta.clone(),
                        field,
                    });
                }
                (x, y) => {
                    first = Some(StepDifference::Channel {
                        step,
                        index: i,
                        first: x.map(|m| m.0.clone()),
                        second: y.map(|m| m.0.clone()),
                    });
                }
            }
            break;
        }
        break;
    }
    Ok(Comparison {
        scenario,
        first_difference: first,
        messages: sa.values().map(|v| v.len()).sum(),
        steps: sa.keys().max().copied().unwrap_or(0),
    })
}

//! The log commands: inspect, diff, replay, recover, export.

use crate::CliError;
use anyhow::{anyhow, Context};
use clap::Args;
use railcosim_bus::{car_from_wire, hello_of, wheel_from_wire, wheels_of, VehicleIdentity};
use railcosim_cli::step_message;
use railcosim_coupling::{CarAcceleration, ParticipantError, VehicleParticipant, WheelState};
use railcosim_log::{LogContents, LogMessage, META_LOGGER, META_RUN, META_SCENARIO, META_SUMMARY};
use railcosim_msgs::master_to_vehicle::{Advance, Commit, Welcome};
use railcosim_msgs::to_monitor::{End, Step};
use railcosim_msgs::vehicle_to_master::{Hello, Wheels};
use railcosim_msgs::{decode, encode, StepHeader};
use railcosim_scenario::{CarRange, Scenario};
use std::cell::RefCell;
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::rc::Rc;

fn load(path: &str) -> Result<LogContents, CliError> {
    railcosim_log::read(Path::new(path)).map_err(|e| CliError::BadInput(e.into()))
}

fn scenario_of(c: &LogContents, path: &str) -> Result<Scenario, CliError> {
    let toml = c
        .metadata
        .get(META_SCENARIO)
        .and_then(|m| m.get("resolved_toml"))
        .ok_or_else(|| CliError::BadInput(anyhow!("{path}: no scenario in the log's metadata")))?;
    Scenario::from_toml_str(toml, &[])
        .map_err(|e| CliError::BadInput(anyhow!("{path}: the logged scenario: {e}")))
}

/// A message decoded to JSON (for reports and field-by-field comparison);
/// an End's summary is parsed, and its wall-clock fields dropped when `det`.
fn to_json(topic: &str, data: &[u8], det: bool) -> serde_json::Value {
    fn j<M: railcosim_msgs::Message>(d: &[u8]) -> serde_json::Value {
        match decode::<M>(d) {
            Ok(m) => serde_json::to_value(&m).unwrap_or_default(),
            Err(e) => serde_json::json!({ "undecodable": e.to_string() }),
        }
    }
    match railcosim_log::message_type(topic) {
        "Hello" => j::<Hello>(data),
        "Welcome" => j::<Welcome>(data),
        "Advance" => j::<Advance>(data),
        "Wheels" => j::<Wheels>(data),
        "Commit" => j::<Commit>(data),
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

/// The first path where two JSON values differ, with the two values.
fn first_difference(
    a: &serde_json::Value,
    b: &serde_json::Value,
    path: String,
) -> Option<(String, String, String)> {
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

// ---------------------------------------------------------------- inspect

#[derive(Args)]
pub struct InspectArgs {
    pub log: String,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn inspect(a: InspectArgs) -> Result<(), CliError> {
    let c = load(&a.log)?;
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
    let summary: Option<serde_json::Value> = c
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
    if a.json {
        let v = serde_json::json!({
            "complete": c.complete(),
            "status": status,
            "finished_file": c.finished,
            "recovered": recovered,
            "last_step": c.last_step(),
            "expected_steps": expected,
            "time_span_s": [t0 as f64 * 1e-9, t1 as f64 * 1e-9],
            "channels": channels.iter().map(|(k, (n, b))| serde_json::json!({"topic": k, "messages": n, "bytes": b})).collect::<Vec<_>>(),
            "metadata": c.metadata.keys().collect::<Vec<_>>(),
            "attachments": c.attachments.iter().map(|(n, m, d)| serde_json::json!({"name": n, "media_type": m, "bytes": d.len()})).collect::<Vec<_>>(),
            "run": run,
            "summary": summary,
        });
        outln!("{}", serde_json::to_string_pretty(&v).context("JSON")?);
        return Ok(());
    }
    outln!("{}: {status}", a.log);
    for k in [
        "run_id",
        "railcosim_version",
        "git_revision",
        "protocol",
        "seed",
        "dt_s",
    ] {
        if let Some(v) = run.get(k) {
            outln!("  {k}: {v}");
        }
    }
    outln!(
        "  time span {:.4} s – {:.4} s, {} steps, {} messages",
        t0 as f64 * 1e-9,
        t1 as f64 * 1e-9,
        c.last_step(),
        c.messages.len()
    );
    outln!("  channels:");
    for (k, (n, b)) in &channels {
        outln!("    {k:<44} {n:>8} messages {b:>12} bytes");
    }
    outln!(
        "  attachments: {}",
        c.attachments
            .iter()
            .map(|(n, _, d)| format!("{n} ({} bytes)", d.len()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if let Some(s) = summary {
        outln!(
            "  summary: W_z {} (car {}), max acc {} m/s², midspan {} m, vehicle {}",
            s["sperling_wz"],
            s["worst_car"],
            s["max_acc_ms2"],
            s["bridge_midspan_max_deflection_m"],
            s["vehicle"]
        );
    }
    Ok(())
}

// ---------------------------------------------------------------- diff

#[derive(Args)]
pub struct DiffArgs {
    pub a: String,
    pub b: String,
}

/// The wire messages of each step in a canonical order (topic, then bytes):
/// the order in which a logger received messages of one step from several
/// vehicles does not matter, what they say does.
fn canonical_steps(c: &LogContents) -> BTreeMap<u64, Vec<(String, Vec<u8>)>> {
    let mut by: BTreeMap<u64, Vec<(String, Vec<u8>)>> = BTreeMap::new();
    for m in &c.messages {
        if m.topic.starts_with("plot/") {
            continue; // derived from the steps
        }
        let data = match railcosim_log::message_type(&m.topic) {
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

fn digest(msgs: &[(String, Vec<u8>)]) -> u64 {
    let mut h = railcosim_log::FNV_OFFSET;
    for (t, d) in msgs {
        h = railcosim_log::fnv1a(t.as_bytes(), h);
        h = railcosim_log::fnv1a(&(d.len() as u64).to_le_bytes(), h);
        h = railcosim_log::fnv1a(d, h);
    }
    h
}

pub fn diff(a: DiffArgs) -> Result<(), CliError> {
    let (la, lb) = (load(&a.a)?, load(&a.b)?);
    let (ca, cb) = (scenario_of(&la, &a.a)?, scenario_of(&lb, &a.b)?);
    let scen = first_difference(
        &serde_json::to_value(&ca).context("scenario")?,
        &serde_json::to_value(&cb).context("scenario")?,
        String::new(),
    );
    if let Some((field, x, y)) = &scen {
        outln!(
            "scenarios differ: {field}: {x} vs {y} (digests {} vs {})",
            ca.digest(),
            cb.digest()
        );
    }
    let (sa, sb) = (canonical_steps(&la), canonical_steps(&lb));
    let steps: Vec<u64> = {
        let mut s: Vec<u64> = sa.keys().chain(sb.keys()).copied().collect();
        s.sort();
        s.dedup();
        s
    };
    for step in steps {
        let (ga, gb) = (sa.get(&step), sb.get(&step));
        let (da, db) = (ga.map(|g| digest(g)), gb.map(|g| digest(g)));
        if da == db {
            continue;
        }
        let (Some(ga), Some(gb)) = (ga, gb) else {
            let (has, lacks) = if ga.is_some() {
                (&a.a, &a.b)
            } else {
                (&a.b, &a.a)
            };
            outln!("differ: step {step} is in {has} and not in {lacks}");
            return Err(CliError::Failed(anyhow!(
                "the logs differ from step {step}"
            )));
        };
        for i in 0..ga.len().max(gb.len()) {
            match (ga.get(i), gb.get(i)) {
                (Some((ta, xa)), Some((tb, xb))) if ta == tb && xa == xb => continue,
                (Some((ta, xa)), Some((tb, xb))) if ta == tb => {
                    let (ja, jb) = (to_json(ta, xa, true), to_json(tb, xb, true));
                    let it = railcosim_msgs::peek_header(xa)
                        .filter(|_| matches!(railcosim_log::message_type(ta), "Advance" | "Wheels"))
                        .map(|h| format!(", iteration {}", h.iteration))
                        .unwrap_or_default();
                    let (field, va, vb) = first_difference(&ja, &jb, String::new()).unwrap_or((
                        "(bytes)".into(),
                        format!("{xa:?}"),
                        format!("{xb:?}"),
                    ));
                    outln!("differ: step {step}{it}, channel {ta}, field {field}: {va} vs {vb}");
                }
                (x, y) => {
                    let t = |m: Option<&(String, Vec<u8>)>| {
                        m.map(|m| m.0.clone()).unwrap_or("(nothing)".into())
                    };
                    outln!(
                        "differ: step {step}: message {i} of the step is on {} vs {}",
                        t(x),
                        t(y)
                    );
                }
            }
            return Err(CliError::Failed(anyhow!(
                "the logs differ from step {step}"
            )));
        }
    }
    let n = sa.keys().max().copied().unwrap_or(0);
    if scen.is_some() {
        outln!("the messages of all {n} steps are identical all the same");
        return Err(CliError::Failed(anyhow!("the logs' scenarios differ")));
    }
    outln!(
        "identical: {} messages over {n} steps (per-step digests of the wire messages; plot channels are derived from them)",
        sa.values().map(|v| v.len()).sum::<usize>()
    );
    Ok(())
}

// ---------------------------------------------------------------- recover

#[derive(Args)]
pub struct RecoverArgs {
    pub log: String,
    /// Where the recovered log goes (default: LOG with .recovered.mcap).
    #[arg(long)]
    pub out: Option<String>,
}

pub fn recover(a: RecoverArgs) -> Result<(), CliError> {
    let c = load(&a.log)?;
    if c.finished && c.truncated.is_none() {
        outln!(
            "{}: already a finished MCAP file; nothing to recover",
            a.log
        );
        return Ok(());
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| format!("{}.recovered.mcap", a.log.trim_end_matches(".mcap")));
    let last = c.last_step();
    let logger: BTreeMap<String, String> = [
        ("complete".to_string(), "false".to_string()),
        ("recovered".to_string(), "true".to_string()),
        ("steps".to_string(), last.to_string()),
        (
            "truncated".to_string(),
            c.truncated.clone().unwrap_or_default(),
        ),
    ]
    .into();
    railcosim_log::rewrite(&c, Path::new(&out), logger).map_err(|e| CliError::Failed(e.into()))?;
    outln!(
        "{out}: {} messages up to step {last} recovered from {} ({})",
        c.messages.len(),
        a.log,
        c.truncated.unwrap_or_default()
    );
    Ok(())
}

// ---------------------------------------------------------------- export

#[derive(Args)]
pub struct ExportArgs {
    pub log: String,
    /// Directory for the CSV files (one per plot channel).
    #[arg(long)]
    pub csv: String,
}

pub fn export(a: ExportArgs) -> Result<(), CliError> {
    let c = load(&a.log)?;
    let dir = Path::new(&a.csv);
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", a.csv))?;
    let mut written = Vec::new();
    for (topic, _) in railcosim_log::PLOT_TOPICS {
        if *topic == "plot/comfort" {
            continue;
        }
        let rows: Vec<serde_json::Value> = c
            .topic(topic)
            .filter_map(|m| serde_json::from_slice(&m.data).ok())
            .collect();
        let Some(first) = rows.first() else { continue };
        // Columns: scalars as they are, arrays as name{i} (1-based).
        let mut cols: Vec<(String, String, Option<usize>)> = Vec::new();
        if let Some(o) = first.as_object() {
            for (k, v) in o {
                match v.as_array() {
                    Some(arr) => {
                        for i in 0..arr.len() {
                            cols.push((format!("{k}{}", i + 1), k.clone(), Some(i)));
                        }
                    }
                    None => cols.push((k.clone(), k.clone(), None)),
                }
            }
        }
        // t_s first.
        cols.sort_by_key(|c| c.0 != "t_s");
        let mut text = cols
            .iter()
            .map(|c| c.0.as_str())
            .collect::<Vec<_>>()
            .join(",");
        text.push('\n');
        for r in &rows {
            let line: Vec<String> = cols
                .iter()
                .map(|(_, k, i)| {
                    let v = match i {
                        Some(i) => &r[k][*i],
                        None => &r[k],
                    };
                    v.to_string()
                })
                .collect();
            text.push_str(&line.join(","));
            text.push('\n');
        }
        let name = format!("{}.csv", topic.trim_start_matches("plot/"));
        std::fs::write(dir.join(&name), text).with_context(|| format!("writing {name}"))?;
        written.push(format!("{name} ({} rows)", rows.len()));
    }
    outln!("{}: {}", a.csv, written.join(", "));
    Ok(())
}

// ---------------------------------------------------------------- replay

#[derive(Args)]
pub struct ReplayArgs {
    pub log: String,
    /// The node to re-run against the recorded inputs: vehicle or track-bridge.
    #[arg(long)]
    pub node: String,
}

/// The first difference a replay found.
#[derive(Debug)]
struct Mismatch {
    step: u64,
    iteration: u32,
    channel: String,
    field: String,
    recorded: String,
    replayed: String,
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "step {}, iteration {}, channel {}, field {}: recorded {} vs replayed {}",
            self.step, self.iteration, self.channel, self.field, self.recorded, self.replayed
        )
    }
}

fn compare(topic: &str, recorded: &[u8], replayed: &[u8]) -> Option<Mismatch> {
    if recorded == replayed {
        return None;
    }
    let h = railcosim_msgs::peek_header(recorded).unwrap_or(StepHeader::new(0, 0));
    let (field, a, b) = first_difference(
        &to_json(topic, recorded, false),
        &to_json(topic, replayed, false),
        String::new(),
    )
    .unwrap_or((
        "(bytes)".into(),
        format!("{recorded:?}"),
        format!("{replayed:?}"),
    ));
    Some(Mismatch {
        step: h.step,
        iteration: h.iteration,
        channel: topic.into(),
        field,
        recorded: a,
        replayed: b,
    })
}

/// The vehicles of a log: (vid, hello), in train order.
fn vehicles_of(c: &LogContents) -> Result<Vec<(String, Hello)>, CliError> {
    let mut v = Vec::new();
    for m in &c.messages {
        if railcosim_log::message_type(&m.topic) == "Hello" {
            let vid = m.topic.split('/').nth(1).unwrap_or("").to_string();
            let h: Hello = decode(&m.data)
                .map_err(|e| CliError::BadInput(anyhow!("the log's hello on {}: {e}", m.topic)))?;
            v.push((vid, h));
        }
    }
    if v.is_empty() {
        return Err(CliError::BadInput(anyhow!("the log has no vehicle hello")));
    }
    v.sort_by_key(|(_, h)| h.first_car);
    Ok(v)
}

pub fn replay(a: ReplayArgs) -> Result<(), CliError> {
    let c = load(&a.log)?;
    let s = scenario_of(&c, &a.log)?;
    let result = match a.node.as_str() {
        "vehicle" => replay_vehicles(&c, &s)?,
        "track-bridge" => replay_track(&c, &s)?,
        other => {
            return Err(CliError::BadInput(anyhow!(
                "--node {other}: expected vehicle or track-bridge"
            )))
        }
    };
    let note = if c.complete() {
        String::new()
    } else {
        format!(
            " (the log is incomplete: it ends at step {})",
            c.last_step()
        )
    };
    match result {
        (compared, None) => {
            outln!(
                "identical: the {} node replayed {compared} messages bit for bit{note}",
                a.node
            );
            Ok(())
        }
        (compared, Some(m)) => {
            outln!("differ after {compared} identical messages: {m}");
            Err(CliError::Failed(anyhow!(
                "the replay of the {} node differs at {m}",
                a.node
            )))
        }
    }
}

/// Rebuild each vehicle from the logged scenario and its cars, feed it the
/// recorded advances and commits, and compare its hello and every answer.
fn replay_vehicles(c: &LogContents, s: &Scenario) -> Result<(u64, Option<Mismatch>), CliError> {
    struct V {
        model: Box<dyn VehicleParticipant>,
        expected: VecDeque<Vec<u8>>,
    }
    let mut vs: BTreeMap<String, V> = BTreeMap::new();
    let mut compared = 0u64;
    for (vid, h) in vehicles_of(c)? {
        let range = CarRange {
            first: h.first_car as usize,
            last: (h.first_car + h.cars - 1) as usize,
        };
        let model = railcosim_vehicle::build_cars(s, range)
            .map_err(|e| CliError::BadInput(anyhow!("rebuilding vehicle {vid}: {e}")))?;
        if model.name() != h.model {
            return Err(CliError::BadInput(anyhow!(
                "vehicle {vid} is `{}`, not one of railcosim's models (it rebuilds as `{}`): replay that model with its own tools",
                h.model,
                model.name()
            )));
        }
        let mut id = VehicleIdentity::new(vid.clone(), h.first_car, s.digest());
        id.protocol = h.protocol;
        let topic = format!("vehicle_to_master/{vid}/hello");
        if let Some(m) = compare(&topic, &encode(&h), &encode(&hello_of(&id, &*model))) {
            return Ok((compared, Some(m)));
        }
        compared += 1;
        vs.insert(
            vid,
            V {
                model,
                expected: VecDeque::new(),
            },
        );
    }
    for m in &c.messages {
        let mut parts = m.topic.splitn(3, '/');
        let (dir, vid, _) = (parts.next(), parts.next(), parts.next());
        let Some(v) = vid.and_then(|vid| vs.get_mut(vid)) else {
            continue;
        };
        match (dir, railcosim_log::message_type(&m.topic)) {
            (Some("master_to_vehicle"), "Advance") => {
                let adv: Advance = decode(&m.data)
                    .map_err(|e| CliError::BadInput(anyhow!("recorded advance: {e}")))?;
                let w = v
                    .model
                    .advance(&adv.contact_forces_n)
                    .map_err(|e| CliError::Failed(anyhow!("replayed vehicle: {e}")))?;
                v.expected
                    .push_back(encode(&wheels_of(adv.header, &w, &*v.model)));
            }
            (Some("vehicle_to_master"), "Wheels") => {
                let Some(replayed) = v.expected.pop_front() else {
                    return Err(CliError::Failed(anyhow!(
                        "recorded wheels at step {} without an advance before them",
                        m.step
                    )));
                };
                if let Some(x) = compare(&m.topic, &m.data, &replayed) {
                    return Ok((compared, Some(x)));
                }
                compared += 1;
            }
            (Some("master_to_vehicle"), "Commit") => {
                v.model
                    .commit()
                    .map_err(|e| CliError::Failed(anyhow!("replayed vehicle: {e}")))?;
            }
            _ => {}
        }
    }
    Ok((compared, None))
}

/// What a replayed track-bridge node shares with its recorded vehicles.
#[derive(Default)]
struct TrackReplay {
    compared: u64,
    mismatch: Option<Mismatch>,
    /// The log ran out (an incomplete log): stop there.
    exhausted: bool,
}

/// A vehicle that answers with what the log recorded, and checks that the
/// master asks exactly what it asked then.
struct Recorded {
    vid: String,
    hello: Hello,
    /// (advance bytes, wheels bytes) in order.
    exchanges: VecDeque<(Vec<u8>, Vec<u8>)>,
    committed: u64,
    iteration: u32,
    cars: Vec<CarAcceleration>,
    state: Rc<RefCell<TrackReplay>>,
}

impl VehicleParticipant for Recorded {
    fn name(&self) -> String {
        self.hello.model.clone()
    }
    fn wheel_count(&self) -> usize {
        self.hello.wheelsets as usize
    }
    fn car_count(&self) -> usize {
        self.hello.cars as usize
    }
    fn static_contact_forces(&self) -> Vec<f64> {
        self.hello.static_forces_n.clone()
    }
    fn committed_wheels(&self) -> Vec<WheelState> {
        self.hello
            .initial_wheels
            .iter()
            .map(wheel_from_wire)
            .collect()
    }
    fn advance(&mut self, f: &[f64]) -> Result<Vec<WheelState>, ParticipantError> {
        self.iteration += 1;
        let header = StepHeader::new(self.committed + 1, self.iteration);
        let asked = encode(&Advance {
            header,
            contact_forces_n: f.to_vec(),
        });
        let stop = |why: &str| ParticipantError::new("replay", why.to_string());
        let Some((adv, wheels)) = self.exchanges.pop_front() else {
            self.state.borrow_mut().exhausted = true;
            return Err(stop("the log ends here"));
        };
        let topic = format!("master_to_vehicle/{}/advance", self.vid);
        if let Some(m) = compare(&topic, &adv, &asked) {
            self.state.borrow_mut().mismatch = Some(m);
            return Err(stop("mismatch"));
        }
        self.state.borrow_mut().compared += 1;
        let w: Wheels =
            decode(&wheels).map_err(|e| ParticipantError::new("replay", e.to_string()))?;
        self.cars = w.cars.iter().map(car_from_wire).collect();
        Ok(w.wheels.iter().map(wheel_from_wire).collect())
    }
    fn predicted_car_accelerations(&self) -> Vec<CarAcceleration> {
        self.cars.clone()
    }
    fn commit(&mut self) -> Result<Vec<CarAcceleration>, ParticipantError> {
        self.committed += 1;
        self.iteration = 0;
        Ok(self.cars.clone())
    }
}

/// Re-run the coupling master and the track-bridge from the logged scenario
/// against the recorded vehicle answers; compare every advance it sends and
/// every committed step.
fn replay_track(c: &LogContents, s: &Scenario) -> Result<(u64, Option<Mismatch>), CliError> {
    let state = Rc::new(RefCell::new(TrackReplay::default()));
    let mut vehicles: Vec<Box<dyn VehicleParticipant>> = Vec::new();
    for (vid, hello) in vehicles_of(c)? {
        let (ka, kw) = (
            format!("master_to_vehicle/{vid}/advance"),
            format!("vehicle_to_master/{vid}/wheels"),
        );
        let adv: Vec<&LogMessage> = c.topic(&ka).collect();
        let whe: Vec<&LogMessage> = c.topic(&kw).collect();
        let exchanges = adv
            .iter()
            .zip(&whe)
            .map(|(a, w)| (a.data.clone(), w.data.clone()))
            .collect();
        vehicles.push(Box::new(Recorded {
            vid,
            hello,
            exchanges,
            committed: 0,
            iteration: 0,
            cars: Vec::new(),
            state: state.clone(),
        }));
    }
    let mut steps = c.topic("to_monitor/step").map(|m| m.data.clone());
    let dt = s.run.dt_s;
    let st = state.clone();
    let r = railcosim_run::drive(
        s,
        vehicles,
        false,
        &mut |r, _| {
            let mut b = st.borrow_mut();
            if b.mismatch.is_some() {
                return;
            }
            match steps.next() {
                Some(rec) => {
                    match compare("to_monitor/step", &rec, &encode(&step_message(r, dt))) {
                        Some(m) => b.mismatch = Some(m),
                        None => b.compared += 1,
                    }
                }
                None => b.exhausted = true,
            }
        },
        &|| 0.0,
    );
    let mut b = state.borrow_mut();
    if let Err(e) = r {
        if b.mismatch.is_none() && !b.exhausted {
            return Err(CliError::Failed(anyhow!(
                "the replayed track-bridge node failed: {e}"
            )));
        }
    }
    Ok((b.compared, b.mismatch.take()))
}

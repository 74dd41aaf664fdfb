//! A run's MCAP log as both the mcap-logger node and the in-process run
//! write it: the wire messages in the master's order, plot channels from
//! each step, metadata and attachments that make the file self-contained.

use crate::tables::num;
use crate::{
    message_type, LogError, LogMessage, LogWriter, PlotFeed, META_LOGGER, META_RUN, META_SCENARIO,
    META_SUMMARY,
};
use railcosim_msgs::master_to_nodes::ScenarioReply;
use railcosim_msgs::master_to_vehicle::{Advance, Commit, Welcome};
use railcosim_msgs::to_monitor::{End, Step};
use railcosim_msgs::vehicle_to_master::{Committed, Hello, Wheels};
use railcosim_msgs::{decode, peek_header, PROTOCOL_VERSION};
use railcosim_scenario::Scenario;
use std::collections::BTreeMap;
use std::path::Path;

/// Steps between chunk flushes: a killed logger loses at most this many.
pub const FLUSH_EVERY_STEPS: u64 = 250;

fn wall_ns() -> u64 {
    // The only wall-clock value in a log: MCAP's publish_time.
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

pub struct RunLog {
    w: LogWriter,
    /// The plot channels derived from each step.
    plots: PlotFeed,
    /// Running comfort indicators from the steps (W_z so far per car).
    comfort: Option<railcosim_comfort::Monitor>,
    /// Last payload of each handshake topic: repeats are not written.
    last_handshake: BTreeMap<String, Vec<u8>>,
    pub steps: u64,
}

impl RunLog {
    /// Create the log for the run described by `reply` (the master's
    /// scenario reply).
    pub fn create(path: &Path, run_id: &str, reply: &ScenarioReply) -> Result<RunLog, LogError> {
        let toml_text = reply.resolved_toml.as_str();
        let s = Scenario::from_toml_str(toml_text, &[])
            .map_err(|e| LogError::Content(format!("the scenario reply's resolved TOML: {e}")))?;
        let mut w = LogWriter::create(path, FLUSH_EVERY_STEPS)?;
        let m = |pairs: &[(&str, String)]| -> BTreeMap<String, String> {
            pairs
                .iter()
                .map(|(k, v)| (k.to_string(), v.clone()))
                .collect()
        };
        w.metadata(
            META_RUN,
            m(&[
                ("run_id", run_id.to_string()),
                ("railcosim_version", env!("CARGO_PKG_VERSION").to_string()),
                ("git_revision", env!("RAILCOSIM_GIT_REV").to_string()),
                ("protocol", PROTOCOL_VERSION.to_string()),
                ("seed", s.track.seed.to_string()),
                ("dt_s", format!("{:e}", s.run.dt_s)),
                ("steps", s.run_steps().to_string()),
                (
                    "coupling",
                    serde_json::to_string(&s.coupling).unwrap_or_default(),
                ),
            ]),
        )?;
        w.metadata(
            META_SCENARIO,
            m(&[
                ("digest", s.digest()),
                ("resolved_toml", toml_text.to_string()),
                (
                    "given",
                    serde_json::to_string(&reply.given).unwrap_or_default(),
                ),
            ]),
        )?;
        if let Some(r) = &reply.resumed_from {
            w.metadata(
                crate::META_RESUME,
                m(&[
                    ("log", r.log.clone()),
                    ("run_id", r.run_id.clone()),
                    ("step", r.step.to_string()),
                ]),
            )?;
        }
        w.attach(
            "scenario.resolved.toml",
            "application/toml",
            toml_text.as_bytes(),
        )?;
        if let Some(text) = &reply.given.file_text {
            w.attach("scenario.given.toml", "application/toml", text.as_bytes())?;
        }
        let profile = railcosim_track_bridge::irregularity_profile(&s);
        let (x0, x1) = s.rail_extent_m();
        let n = ((x1 - x0) / 0.01).floor() as usize;
        let mut csv = csv::Writer::from_writer(Vec::new());
        let csv_err = |e: csv::Error| LogError::Csv {
            path: "irregularity.csv (attachment)".into(),
            reason: e.to_string(),
        };
        csv.write_record(["x_m", "irregularity_m"])
            .map_err(csv_err)?;
        for i in 0..=n {
            let x = x0 + i as f64 * 0.01;
            csv.write_record([num(x), num(profile.at(x))])
                .map_err(csv_err)?;
        }
        let csv = csv
            .into_inner()
            .map_err(|e| csv_err(e.into_error().into()))?;
        w.attach("irregularity.csv", "text/csv", &csv)?;
        Ok(RunLog {
            w,
            plots: PlotFeed::new(s.run.dt_s),
            comfort: None,
            last_handshake: BTreeMap::new(),
            steps: 0,
        })
    }

    /// One wire message, topic relative to the run's root. Returns the End
    /// when this was it (the caller then calls [`RunLog::finish`]).
    pub fn push(&mut self, topic: &str, data: Vec<u8>) -> Result<Option<End>, LogError> {
        let ty = message_type(topic);
        // Only well-formed messages go in the log (a third party's garbage
        // on the bus does not); each is decoded once, the step and the end
        // kept for what follows.
        let malformed = |e: railcosim_msgs::WireError| {
            LogError::Content(format!("refused a malformed {}: {e}", ty.to_lowercase()))
        };
        let mut step_msg: Option<Step> = None;
        let mut end: Option<End> = None;
        let mut checkpoint_step = None;
        match ty {
            "Hello" => {
                decode::<Hello>(&data).map_err(malformed)?;
            }
            "Welcome" => {
                decode::<Welcome>(&data).map_err(malformed)?;
            }
            "Advance" => {
                decode::<Advance>(&data).map_err(malformed)?;
            }
            "Wheels" => {
                decode::<Wheels>(&data).map_err(malformed)?;
            }
            "Commit" => {
                decode::<Commit>(&data).map_err(malformed)?;
            }
            "Committed" => {
                decode::<Committed>(&data).map_err(malformed)?;
            }
            "Step" => step_msg = Some(decode(&data).map_err(malformed)?),
            "End" => end = Some(decode(&data).map_err(malformed)?),
            "Checkpoint" => {
                let c: railcosim_msgs::master_to_logger::Checkpoint =
                    decode(&data).map_err(malformed)?;
                checkpoint_step = Some(c.step);
            }
            _ => {}
        }
        if matches!(ty, "Hello" | "Welcome") {
            if self.last_handshake.get(topic) == Some(&data) {
                return Ok(None);
            }
            self.last_handshake.insert(topic.to_string(), data.clone());
        }
        let step = match (ty, &end) {
            (_, Some(e)) => e.steps,
            ("Checkpoint", _) => checkpoint_step.unwrap_or(0),
            ("Advance" | "Wheels" | "Commit" | "Committed" | "Step", _) => {
                peek_header(&data).map(|h| h.step).unwrap_or(0)
            }
            _ => 0,
        };
        let (t, p) = (self.plots.log_time_ns(step), wall_ns());
        self.w.write(&LogMessage {
            topic: topic.to_string(),
            step,
            log_time_ns: t,
            publish_time_ns: p,
            data,
        })?;
        if let Some(s) = step_msg {
            let dt = self.plots.dt_s();
            let mon = self
                .comfort
                .get_or_insert_with(|| railcosim_comfort::Monitor::new(s.cars.len(), dt));
            let acc: Vec<_> = s.cars.iter().map(|c| c.triple()).collect();
            mon.push(&acc);
            for m in self.plots.step(&s, p, mon) {
                self.w.write(&m)?;
            }
            self.steps = self.steps.max(step);
        }
        if let Some(e) = &end {
            if let Some(m) = self.plots.end(e, p)? {
                self.w.write(&m)?;
                self.w.metadata(
                    META_SUMMARY,
                    [("summary_json".to_string(), e.summary_json.clone())].into(),
                )?;
            }
        }
        Ok(end)
    }

    /// Close the file: complete when the run ended well.
    pub fn finish(mut self, ok: bool) -> Result<u64, LogError> {
        let steps = self.steps;
        self.w.metadata(
            META_LOGGER,
            [
                ("complete".to_string(), ok.to_string()),
                ("steps".to_string(), steps.to_string()),
                ("messages".to_string(), self.w.messages.to_string()),
            ]
            .into(),
        )?;
        self.w.finish()?;
        Ok(steps)
    }
}

/// The in-process run records its vehicles' traffic straight into its log.
impl railcosim_protocol::Sink for RunLog {
    fn push(&mut self, topic: &str, data: Vec<u8>) -> Result<(), String> {
        RunLog::push(self, topic, data)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
}

//! The JSON channels a viewer plots (Foxglove, the Python `mcap` reader):
//! derived from each committed `Step`, with a JSON Schema each.

use crate::{LogError, LogMessage, COMFORT_EVERY_STEPS};
use railcosim_msgs::to_monitor::{End, Step};
use serde_json::json;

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

/// The plot channels of a run, step by step, exactly as its log holds them:
/// the logger writes these messages into the MCAP file and the comfort
/// monitor's live view streams the same bytes, so what a viewer plots live
/// is what a replay of the log plots.
pub struct PlotFeed {
    dt_s: f64,
    dt_ns: u64,
}

impl PlotFeed {
    /// For a run of time step `dt_s` (s).
    pub fn new(dt_s: f64) -> PlotFeed {
        PlotFeed {
            dt_s,
            dt_ns: (dt_s * 1e9).round() as u64,
        }
    }

    /// The run's time step (s).
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// A message's log time: the simulation time of its step (ns).
    pub fn log_time_ns(&self, step: u64) -> u64 {
        step * self.dt_ns
    }

    /// The plot messages of one committed step; every
    /// [`COMFORT_EVERY_STEPS`] steps the running comfort too, from the
    /// caller's `comfort`, which has already taken this step (the process's
    /// one monitor of the run, so no indicator is computed twice).
    pub fn step(
        &self,
        s: &Step,
        publish_time_ns: u64,
        comfort: &railcosim_comfort::Monitor,
    ) -> Vec<LogMessage> {
        let step = s.header.step;
        let t = self.log_time_ns(step);
        let mut out = plot_messages(s, t, publish_time_ns);
        if step.is_multiple_of(COMFORT_EVERY_STEPS) {
            let ind = comfort.running();
            let v = json!({
                "t_s": s.t_s,
                "running": true,
                "sperling_wz": ind.iter().map(|c| c.0).collect::<Vec<_>>(),
                "max_acc_ms2": ind.iter().map(|c| c.1).collect::<Vec<_>>(),
            });
            out.push(comfort_message(step, t, publish_time_ns, v));
        }
        out
    }

    /// The final comfort message of a run that ended well (every indicator
    /// per car and point, from the master's summary); None for a failed run.
    pub fn end(&self, e: &End, publish_time_ns: u64) -> Result<Option<LogMessage>, LogError> {
        if !e.ok {
            return Ok(None);
        }
        let v: serde_json::Value = serde_json::from_str(&e.summary_json)
            .map_err(|x| LogError::Content(format!("the end's summary: {x}")))?;
        // Per car, the worst of its three positions.
        let worst = |field: &str| {
            v["cars"].as_array().map(|c| {
                c.iter()
                    .map(|x| {
                        ["centre", "front", "rear"]
                            .iter()
                            .filter_map(|p| x[p][field].as_f64())
                            .fold(0.0, f64::max)
                    })
                    .collect::<Vec<_>>()
            })
        };
        let step = e.steps;
        Ok(Some(comfort_message(
            step,
            self.log_time_ns(step),
            publish_time_ns,
            json!({
                "t_s": step as f64 * self.dt_s,
                "running": false,
                "cars": v["cars"],
                "sperling_wz": worst("sperling_wz"),
                "max_acc_ms2": worst("max_acc_ms2"),
                "train_sperling_wz": v["sperling_wz"],
                "train_max_acc_ms2": v["max_acc_ms2"],
            }),
        )))
    }
}

fn comfort_message(
    step: u64,
    log_time_ns: u64,
    publish_time_ns: u64,
    v: serde_json::Value,
) -> LogMessage {
    LogMessage {
        topic: "plot/comfort".into(),
        step,
        log_time_ns,
        publish_time_ns,
        data: v.to_string().into_bytes(),
    }
}

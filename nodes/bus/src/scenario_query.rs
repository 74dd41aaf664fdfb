//! The resolved scenario on the bus: the master answers queries on
//! `railcosim/<run>/master/scenario` with JSON, so a vehicle written in any
//! language reads exactly the master's parameters (and the digest to echo in
//! its hello) without parsing TOML or applying our defaults.

use crate::{z, BusError};
use railcosim_msgs::keys;
use std::time::Duration;
use zenoh::query::Queryable;
use zenoh::{Session, Wait};

pub type ScenarioQueryable = Queryable<()>;

/// Answer every query for the scenario with `json` (UTF-8) until dropped.
pub fn serve_scenario(
    s: &Session,
    run_id: &str,
    json: String,
) -> Result<ScenarioQueryable, BusError> {
    let key = keys::scenario(run_id);
    let k2 = key.clone();
    s.declare_queryable(key)
        .callback(move |q| {
            if let Err(e) = q.reply(k2.clone(), json.clone()).wait() {
                tracing::warn!("answering a scenario query: {e}");
            }
        })
        .wait()
        .map_err(z)
}

/// Ask the master for the scenario (retrying until `timeout`: the master may
/// not be up yet). Returns the parsed JSON.
pub fn fetch_scenario(
    s: &Session,
    run_id: &str,
    timeout: Duration,
) -> Result<serde_json::Value, BusError> {
    let t0 = std::time::Instant::now();
    let key = keys::scenario(run_id);
    loop {
        let replies = s
            .get(&key)
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(z)?;
        while let Ok(reply) = replies.recv() {
            match reply.result() {
                Ok(sample) => {
                    let bytes = sample.payload().to_bytes();
                    return serde_json::from_slice(&bytes).map_err(|e| {
                        BusError::Refused(format!("the scenario reply is not JSON: {e}"))
                    });
                }
                Err(e) => tracing::warn!("scenario query error: {e:?}"),
            }
        }
        if t0.elapsed() > timeout {
            return Err(BusError::Timeout {
                what: format!("an answer on {key}"),
                seconds: timeout.as_secs_f64(),
            });
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

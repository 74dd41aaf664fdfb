//! The resolved scenario on the bus: the master answers queries on
//! `railcosim/<run>/master/scenario` with a `ScenarioReply` (JSON), so a
//! vehicle written in any language reads exactly the master's parameters
//! (and the digest to echo in its hello) without parsing TOML or applying
//! our defaults.

use crate::{z, BusError, ZenohTransport};
use railcosim_msgs::keys;
use railcosim_msgs::master_to_nodes::ScenarioReply;
use railcosim_protocol::ProtocolError;
use std::time::Duration;
use zenoh::query::Queryable;
use zenoh::Wait;

pub type ScenarioQueryable = Queryable<()>;

/// Answer every query for the scenario with `reply` until dropped.
pub fn serve_scenario(
    t: &ZenohTransport,
    run_id: &str,
    reply: &ScenarioReply,
) -> Result<ScenarioQueryable, BusError> {
    let key = keys::scenario(run_id);
    let k2 = key.clone();
    let json = reply.to_json();
    t.session()
        .declare_queryable(key)
        .callback(move |q| {
            if let Err(e) = q.reply(k2.clone(), json.clone()).wait() {
                tracing::warn!("answering a scenario query: {e}");
            }
        })
        .wait()
        .map_err(z)
}

/// Ask the master for the scenario (retrying until `timeout`: the master may
/// not be up yet).
pub fn fetch_scenario(
    t: &ZenohTransport,
    run_id: &str,
    timeout: Duration,
) -> Result<ScenarioReply, BusError> {
    let t0 = std::time::Instant::now();
    let key = keys::scenario(run_id);
    loop {
        let replies = t
            .session()
            .get(&key)
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(z)?;
        while let Ok(reply) = replies.recv() {
            match reply.result() {
                Ok(sample) => {
                    let bytes = sample.payload().to_bytes();
                    return ScenarioReply::from_json(&bytes).map_err(|e| {
                        ProtocolError::Refused(format!("the scenario reply on {key}: {e}")).into()
                    });
                }
                Err(e) => tracing::warn!("scenario query error: {e:?}"),
            }
        }
        if t0.elapsed() > timeout {
            return Err(ProtocolError::Timeout {
                what: format!("an answer on {key}"),
                seconds: timeout.as_secs_f64(),
            }
            .into());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

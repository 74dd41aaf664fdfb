//! The master's side of the protocol around the coupling loop: the
//! handshake (admission over the transport), the end of the run, and the
//! logger's confirmation.

use crate::admission::{Admission, Decision};
use crate::presence::Presence;
use crate::remote::RemoteVehicle;
use crate::transport::{Inlet, Transport};
use crate::ProtocolError;
use railcosim_msgs::logger_to_master::LoggerDone;
use railcosim_msgs::master_to_vehicle::Welcome;
use railcosim_msgs::{encode, keys};
use std::time::{Duration, Instant};

/// Wait for hellos (on `hellos`, subscribed to `keys::vehicle_hello_all`)
/// until the vehicles' cars cover the train exactly once; welcome each that
/// fits. One that does not is refused (told why, and reported) and the wait
/// goes on: a stranger's hello must not end a run. Returns the vehicles in
/// train order; at the timeout, the error names the cars nobody owns and the
/// refusals.
pub fn handshake(
    t: &dyn Transport,
    run_id: &str,
    admission: &mut Admission,
    hellos: &dyn Inlet,
    timeout: Duration,
    step_timeout: Duration,
) -> Result<Vec<RemoteVehicle>, ProtocolError> {
    let mut joined: Vec<RemoteVehicle> = Vec::new();
    let mut refused: Vec<String> = Vec::new();
    let t0 = Instant::now();
    while !admission.complete() {
        let left = timeout.saturating_sub(t0.elapsed());
        if left.is_zero() {
            let missing: Vec<String> = admission
                .missing_cars()
                .iter()
                .map(|c| c.to_string())
                .collect();
            let also = match refused.as_slice() {
                [] => String::new(),
                r => format!(" (refused meanwhile: {})", r.join("; ")),
            };
            return Err(ProtocolError::Timeout {
                what: format!(
                    "vehicle nodes for cars {} of the {}-car train{also}",
                    missing.join(","),
                    admission.train_cars()
                ),
                seconds: timeout.as_secs_f64(),
            });
        }
        let Some(sample) = hellos.recv_timeout(left.min(Duration::from_millis(200)))? else {
            continue;
        };
        let vid = sample.parent_chunk().to_string();
        let welcome = t.publisher(&keys::vehicle_welcome(run_id, &vid))?;
        match admission.offer(&vid, &sample.payload) {
            Decision::Repeat => welcome.put(encode(&Welcome::accept()))?,
            Decision::Refuse { who, reason } => {
                let _ = welcome.put(encode(&Welcome::refuse(reason.clone())));
                let line = format!("refused {who}: {reason}");
                eprintln!("track-bridge-node: {line}");
                // Bounded: a flood of bad hellos must not grow the message.
                if refused.len() < 8 && !refused.contains(&line) {
                    refused.push(line);
                }
            }
            Decision::Admit(hello) => {
                let who = crate::wire::describe_vehicle(&vid, &hello);
                // Our subscription to its answers first, then the welcome.
                let v = RemoteVehicle::new(t, run_id, &vid, hello, step_timeout)?;
                welcome.put(encode(&Welcome::accept()))?;
                tracing::info!("{who} joined");
                joined.push(v);
            }
        }
    }
    joined.sort_by_key(|v| v.hello().first_car);
    Ok(joined)
}

/// Wait for the logger's confirmation that it wrote every step and closed its file.
pub fn wait_logger(
    done: &dyn Inlet,
    steps: u64,
    live: &mut Presence,
    timeout: Duration,
) -> Result<LoggerDone, ProtocolError> {
    let t0 = Instant::now();
    loop {
        if let Some(s) = done.recv_timeout(Duration::from_millis(100))? {
            let d = match LoggerDone::from_json(&s.payload) {
                Ok(d) => d,
                Err(e) => {
                    // Not the logger's (or not well-formed): reported, and the wait goes on.
                    eprintln!("track-bridge-node: refused a malformed logger confirmation: {e}");
                    continue;
                }
            };
            if d.steps != steps {
                return Err(ProtocolError::Refused(format!(
                    "the logger wrote {} steps of {steps}",
                    d.steps
                )));
            }
            return Ok(d);
        }
        if !live.is_alive("mcap-logger") {
            return Err(ProtocolError::Lost {
                node: "mcap-logger".into(),
                when: "before it confirmed the log".into(),
            });
        }
        if t0.elapsed() > timeout {
            return Err(ProtocolError::Timeout {
                what: "the logger's confirmation of the log".into(),
                seconds: timeout.as_secs_f64(),
            });
        }
    }
}

//! The vehicle side of the protocol: hello until welcomed, then answer every
//! advance with a window's wheels and every commit with its car-body
//! accelerations, until the master ends the run. Any `VehicleParticipant` can be
//! served; vehicle-node and examples/rust-vehicle both use this loop.

use crate::presence::Presence;
use crate::transport::Transport;
use crate::wire::{committed_of, hello_of, per_step, wheels_of, VehicleIdentity};
use crate::ProtocolError;
use railcosim_coupling::VehicleParticipant;
use railcosim_msgs::master_to_vehicle::{Advance, Commit, Welcome};
use railcosim_msgs::to_monitor::End;
use railcosim_msgs::vehicle_to_master::expect_count;
use railcosim_msgs::{decode, encode, keys, StepHeader};
use std::time::{Duration, Instant};

/// Serve `vehicle` in run `run_id` until the master ends it; returns the
/// number of committed steps.
pub fn serve_vehicle(
    t: &dyn Transport,
    run_id: &str,
    id: &VehicleIdentity,
    vehicle: &mut dyn VehicleParticipant,
) -> Result<u64, ProtocolError> {
    if !keys::valid_run_id(&id.vid) {
        return Err(ProtocolError::BadId(format!(
            "bad vehicle id `{}`: use letters, digits, '-' and '_'",
            id.vid
        )));
    }
    let inbox = t.subscribe(&keys::to_vehicle(run_id, &id.vid))?;
    let end = t.subscribe(&keys::end(run_id))?;
    let hello_pub = t.publisher(&keys::vehicle_hello(run_id, &id.vid))?;
    let wheels_pub = t.publisher(&keys::wheels(run_id, &id.vid))?;
    let committed_pub = t.publisher(&keys::committed(run_id, &id.vid))?;
    let mut live = Presence::new(t, run_id)?;
    // The token last: a peer that sees it already knows our subscriptions.
    let _token = t.token(&keys::alive(run_id, &keys::vehicle_node(&id.vid)))?;

    let hello = encode(&hello_of(id, vehicle));
    // Handshake: repeat the hello until the master answers (a first put
    // before the master's subscription has arrived is lost silently).
    let t0 = Instant::now();
    loop {
        if t0.elapsed() > id.welcome_timeout {
            return Err(ProtocolError::Timeout {
                what: "the track-bridge node's welcome".into(),
                seconds: id.welcome_timeout.as_secs_f64(),
            });
        }
        hello_pub.put(hello.clone())?;
        match inbox.recv_timeout(Duration::from_millis(200))? {
            Some(sample) if sample.suffix() == "welcome" => {
                let w: Welcome = decode(&sample.payload)?;
                if !w.accepted {
                    return Err(ProtocolError::Refused(format!(
                        "refused by the track-bridge node: {}",
                        w.reason
                    )));
                }
                break;
            }
            _ => {}
        }
    }
    tracing::info!(vid = %id.vid, "welcomed; serving");

    let n = vehicle.wheel_count();
    let mut committed_step = 0u64;
    // The last advance answered, with its answer: a repeat of it is answered
    // again without recomputing, an older one (a duplicate that arrives late)
    // is refused, so the prediction a commit commits is always the latest.
    let mut predicted: Option<(StepHeader, u32, Vec<u8>)> = None;
    // The last commit's answer: a repeat of that commit is answered again.
    let mut last_commit: Option<(StepHeader, Vec<u8>)> = None;
    loop {
        if let Some(sample) = end.try_recv()? {
            match decode::<End>(&sample.payload) {
                Ok(e) if e.ok => return Ok(committed_step),
                Ok(e) => {
                    return Err(ProtocolError::Stopped(format!(
                        "the run stopped: {}",
                        e.reason
                    )))
                }
                Err(e) => eprintln!("vehicle-node: refused a malformed end: {e}"),
            }
        }
        if live.poll().iter().any(|g| g == "track-bridge") {
            return Err(ProtocolError::Lost {
                node: "track-bridge".into(),
                when: format!("after step {committed_step}"),
            });
        }
        let Some(sample) = inbox.recv_timeout(Duration::from_millis(100))? else {
            continue;
        };
        let bytes = &sample.payload;
        match sample.suffix() {
            "advance" => {
                let m: Advance = match decode(bytes) {
                    Ok(m) => m,
                    Err(e) => {
                        eprintln!("vehicle-node: refused a malformed advance: {e}");
                        continue;
                    }
                };
                let steps = m.steps as usize;
                if let Err(e) = expect_count(
                    "Advance",
                    "contact_forces_n",
                    m.contact_forces_n.len(),
                    steps * n,
                ) {
                    eprintln!("vehicle-node: refused an advance: {e}");
                    continue;
                }
                if m.header.step != committed_step + 1 {
                    eprintln!(
                        "vehicle-node: refused an advance of step {} (committed: {committed_step})",
                        m.header.step
                    );
                    continue;
                }
                match &predicted {
                    Some((h, _, answer)) if *h == m.header => {
                        wheels_pub.put(answer.clone())?;
                        continue;
                    }
                    Some((h, _, _)) if h.iteration >= m.header.iteration => {
                        eprintln!(
                            "vehicle-node: refused a stale advance of step {}, iteration {} (answered iteration {})",
                            m.header.step, m.header.iteration, h.iteration
                        );
                        continue;
                    }
                    _ => {}
                }
                let wheels = vehicle
                    .advance(&per_step(&m.contact_forces_n, steps))
                    .map_err(|e| ProtocolError::Model(e.to_string()))?;
                let answer = encode(&wheels_of(m.header, &wheels));
                wheels_pub.put(answer.clone())?;
                predicted = Some((m.header, m.steps, answer));
            }
            "commit" => {
                let m: Commit = match decode(bytes) {
                    Ok(m) => m,
                    Err(e) => {
                        eprintln!("vehicle-node: refused a malformed commit: {e}");
                        continue;
                    }
                };
                if let Some((h, answer)) = &last_commit {
                    if *h == m.header {
                        committed_pub.put(answer.clone())?;
                        continue;
                    }
                }
                let fits = match (&m.contact_forces_n, &predicted) {
                    // The last prediction, whole.
                    (None, Some((h, steps, _))) => h.step == m.header.step && *steps == m.steps,
                    (None, None) => false,
                    // Forces for the steps to commit: advanced again from the committed state.
                    (Some(f), _) => f.len() == m.steps as usize * n,
                };
                if m.header.step != committed_step + 1 || !fits {
                    eprintln!(
                        "vehicle-node: refused a commit of step {} ({} steps; committed: {committed_step})",
                        m.header.step, m.steps
                    );
                    continue;
                }
                let forces = m
                    .contact_forces_n
                    .as_ref()
                    .map(|f| per_step(f, m.steps as usize));
                vehicle
                    .begin_commit(forces.as_deref())
                    .map_err(|e| ProtocolError::Model(e.to_string()))?;
                let cars = vehicle
                    .finish_commit()
                    .map_err(|e| ProtocolError::Model(e.to_string()))?;
                let answer = encode(&committed_of(m.header, &cars));
                committed_pub.put(answer.clone())?;
                committed_step += m.steps as u64;
                predicted = None;
                last_commit = Some((m.header, answer));
            }
            _ => {}
        }
    }
}

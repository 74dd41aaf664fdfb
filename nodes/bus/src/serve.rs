//! The vehicle side of the protocol: hello until welcomed, then answer every
//! advance with wheels (and the predicted car-body accelerations), commit on
//! commit, until the master ends the run. Any `VehicleParticipant` can be
//! served; `vehicle-node` and examples/rust-vehicle both use this loop.

use crate::{
    announce, car_to_wire, payload, publisher, put, subscribe, suffix, wheel_to_wire, BusError,
    Liveliness,
};
use railcosim_coupling::VehicleParticipant;
use railcosim_msgs::master_to_vehicle::{Advance, Commit, Welcome};
use railcosim_msgs::to_monitor::End;
use railcosim_msgs::vehicle_to_master::{expect_count, Hello, Wheels};
use railcosim_msgs::{decode, keys, StepHeader, PROTOCOL_VERSION};
use std::time::{Duration, Instant};
use zenoh::Session;

/// Who a vehicle is on the bus.
#[derive(Debug, Clone)]
pub struct VehicleIdentity {
    /// Key chunk of this participant (`keys::vehicle_id(first, last)` by default).
    pub vid: String,
    /// First car of the train this vehicle owns (1-based).
    pub first_car: u32,
    /// Digest of the scenario the model was built from.
    pub scenario_digest: String,
    /// Protocol version announced in the hello (ours unless testing the handshake).
    pub protocol: u32,
    /// Give up when no welcome came within this.
    pub welcome_timeout: Duration,
}

impl VehicleIdentity {
    pub fn new(vid: impl Into<String>, first_car: u32, scenario_digest: impl Into<String>) -> Self {
        VehicleIdentity {
            vid: vid.into(),
            first_car,
            scenario_digest: scenario_digest.into(),
            protocol: PROTOCOL_VERSION,
            welcome_timeout: Duration::from_secs(30),
        }
    }
}

/// The hello a vehicle sends: who it is and what it was built from.
pub fn hello_of(id: &VehicleIdentity, vehicle: &dyn VehicleParticipant) -> Hello {
    Hello {
        protocol: id.protocol,
        scenario_digest: id.scenario_digest.clone(),
        model: vehicle.name(),
        first_car: id.first_car,
        cars: vehicle.car_count() as u32,
        wheelsets: vehicle.wheel_count() as u32,
        static_forces_n: vehicle.static_contact_forces(),
        initial_wheels: vehicle
            .committed_wheels()
            .iter()
            .map(wheel_to_wire)
            .collect(),
    }
}

/// The wheels message answering an advance (`header`) with a prediction.
pub fn wheels_of(
    header: StepHeader,
    wheels: &[railcosim_coupling::WheelState],
    vehicle: &dyn VehicleParticipant,
) -> Wheels {
    Wheels {
        header,
        wheels: wheels.iter().map(wheel_to_wire).collect(),
        cars: vehicle
            .predicted_car_accelerations()
            .iter()
            .map(car_to_wire)
            .collect(),
    }
}

/// Serve `vehicle` in run `run_id` until the master ends it; returns the
/// number of committed steps.
pub fn serve_vehicle(
    session: &Session,
    run_id: &str,
    id: &VehicleIdentity,
    vehicle: &mut dyn VehicleParticipant,
) -> Result<u64, BusError> {
    if !keys::valid_run_id(&id.vid) {
        return Err(BusError::Refused(format!(
            "bad vehicle id `{}`: use letters, digits, '-' and '_'",
            id.vid
        )));
    }
    let inbox = subscribe(session, keys::to_vehicle(run_id, &id.vid))?;
    let end = subscribe(session, keys::end(run_id))?;
    let hello_pub = publisher(session, keys::vehicle_hello(run_id, &id.vid))?;
    let wheels_pub = publisher(session, keys::wheels(run_id, &id.vid))?;
    let mut live = Liveliness::new(session, run_id)?;
    // The token last: a peer that sees it already knows our subscriptions.
    let _token = announce(session, run_id, &keys::vehicle_node(&id.vid))?;

    let hello = hello_of(id, vehicle);
    // Handshake: repeat the hello until the master answers (a first put
    // before the master's subscription has arrived is lost silently).
    let t0 = Instant::now();
    loop {
        if t0.elapsed() > id.welcome_timeout {
            return Err(BusError::Timeout {
                what: "the track-bridge node's welcome".into(),
                seconds: id.welcome_timeout.as_secs_f64(),
            });
        }
        put(&hello_pub, &hello)?;
        match inbox.recv_timeout(Duration::from_millis(200)) {
            Ok(Some(sample)) if suffix(&sample) == "welcome" => {
                let w: Welcome = decode(&payload(&sample))?;
                if !w.accepted {
                    return Err(BusError::Refused(format!(
                        "refused by the track-bridge node: {}",
                        w.reason
                    )));
                }
                break;
            }
            Ok(_) => {}
            Err(e) => return Err(BusError::Zenoh(format!("bus closed: {e}"))),
        }
    }
    tracing::info!(vid = %id.vid, "welcomed; serving");

    let n = vehicle.wheel_count();
    let mut committed_step = 0u64;
    let mut predicted: Option<StepHeader> = None;
    loop {
        if let Ok(Some(sample)) = end.try_recv() {
            match decode::<End>(&payload(&sample)) {
                Ok(e) if e.ok => return Ok(committed_step),
                Ok(e) => return Err(BusError::Stopped(format!("the run stopped: {}", e.reason))),
                Err(e) => eprintln!("vehicle-node: refused a malformed end: {e}"),
            }
        }
        if live.poll().iter().any(|g| g == "track-bridge") {
            return Err(BusError::Lost {
                node: "track-bridge".into(),
                when: format!("after step {committed_step}"),
            });
        }
        let sample = match inbox.recv_timeout(Duration::from_millis(100)) {
            Ok(Some(s)) => s,
            Ok(None) => continue,
            Err(e) => return Err(BusError::Zenoh(format!("bus closed: {e}"))),
        };
        let bytes = payload(&sample);
        match suffix(&sample).as_str() {
            "advance" => {
                let m: Advance = match decode(&bytes) {
                    Ok(m) => m,
                    Err(e) => {
                        eprintln!("vehicle-node: refused a malformed advance: {e}");
                        continue;
                    }
                };
                if let Err(e) =
                    expect_count("Advance", "contact_forces_n", m.contact_forces_n.len(), n)
                {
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
                let wheels = vehicle
                    .advance(&m.contact_forces_n)
                    .map_err(|e| BusError::Model(e.to_string()))?;
                predicted = Some(m.header);
                put(&wheels_pub, &wheels_of(m.header, &wheels, vehicle))?;
            }
            "commit" => {
                let m: Commit = match decode(&bytes) {
                    Ok(m) => m,
                    Err(e) => {
                        eprintln!("vehicle-node: refused a malformed commit: {e}");
                        continue;
                    }
                };
                if m.header.step != committed_step + 1
                    || predicted.map(|p| p.step) != Some(m.header.step)
                {
                    eprintln!(
                        "vehicle-node: refused a commit of step {} (committed: {committed_step})",
                        m.header.step
                    );
                    continue;
                }
                // No answer: the master already has this step's car-body
                // accelerations (they came with the wheels).
                vehicle
                    .commit()
                    .map_err(|e| BusError::Model(e.to_string()))?;
                committed_step += 1;
                predicted = None;
            }
            _ => {}
        }
    }
}

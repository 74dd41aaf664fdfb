//! vehicle-node: a railcosim vehicle model on the bus. Says hello (protocol
//! version, scenario digest, wheelsets, static forces, initial wheels), then
//! answers `advance` with predicted wheel states and `commit` with car-body
//! accelerations until the master ends the run.

use anyhow::anyhow;
use clap::Parser;
use railcosim_bus::{self as bus, BusError};
use railcosim_cli::{failed, BusArgs, CliError, ScenarioArgs};
use railcosim_msgs::master_to_vehicle::{Advance, Commit, Welcome};
use railcosim_msgs::to_monitor::End;
use railcosim_msgs::vehicle_to_master::{expect_count, Hello, Wheels};
use railcosim_msgs::{decode, keys, StepHeader, PROTOCOL_VERSION};
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(name = "vehicle-node", version, about = "railcosim vehicle model node")]
struct Args {
    #[command(flatten)]
    bus: BusArgs,
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Vehicle model: sks300, moving-force or sprung-mass (default: the scenario's).
    #[arg(long)]
    model: Option<String>,
    /// Give up if the master has not welcomed us within this many seconds.
    #[arg(long, default_value_t = 30.0)]
    timeout_s: f64,
    /// For tests of the handshake: announce this protocol version instead of ours.
    #[arg(long, hide = true)]
    announce_protocol: Option<u32>,
}

fn main() -> std::process::ExitCode {
    railcosim_cli::init_logging();
    railcosim_cli::exit_with(run(Args::parse()))
}

fn run(a: Args) -> Result<(), CliError> {
    let mut sa = a.scenario.clone();
    if let Some(m) = &a.model {
        sa.vehicle = Some(m.clone());
    }
    let s = sa.load()?;
    let mut vehicle =
        railcosim_vehicle::build(&s).map_err(|e| CliError::BadInput(anyhow!("vehicle: {e}")))?;
    let run_id = a.bus.run_id.clone();
    let session = bus::open(&a.bus.options()).map_err(|e| CliError::BadInput(e.into()))?;
    let inbox = bus::subscribe(
        &session,
        format!("{}/master_to_vehicle/*", keys::root(&run_id)),
    )
    .map_err(failed)?;
    let end = bus::subscribe(&session, keys::end(&run_id)).map_err(failed)?;
    let hello_pub = bus::publisher(&session, keys::vehicle_hello(&run_id)).map_err(failed)?;
    let wheels_pub = bus::publisher(&session, keys::wheels(&run_id)).map_err(failed)?;
    let mut live = bus::Liveliness::new(&session, &run_id).map_err(failed)?;
    // The token last: a peer that sees it already knows our subscriptions.
    let _token = bus::announce(&session, &run_id, "vehicle").map_err(failed)?;

    let hello = Hello {
        protocol: a.announce_protocol.unwrap_or(PROTOCOL_VERSION),
        scenario_digest: s.digest(),
        model: vehicle.name(),
        wheelsets: vehicle.wheel_count() as u32,
        cars: vehicle.car_count() as u32,
        static_forces_n: vehicle.static_contact_forces(),
        initial_wheels: vehicle
            .committed_wheels()
            .iter()
            .map(bus::wheel_to_wire)
            .collect(),
    };
    // Handshake: repeat the hello until the master answers (a first put
    // before the master's subscription has arrived is lost silently).
    let t0 = Instant::now();
    let timeout = Duration::from_secs_f64(a.timeout_s);
    loop {
        if t0.elapsed() > timeout {
            return Err(failed(BusError::Timeout {
                what: "the track-bridge node's welcome".into(),
                seconds: a.timeout_s,
            }));
        }
        bus::put(&hello_pub, &hello).map_err(failed)?;
        match inbox.recv_timeout(Duration::from_millis(200)) {
            Ok(Some(sample)) if bus::suffix(&sample) == "welcome" => {
                let w: Welcome = decode(&bus::payload(&sample)).map_err(failed)?;
                if !w.accepted {
                    return Err(failed(anyhow!(
                        "refused by the track-bridge node: {}",
                        w.reason
                    )));
                }
                break;
            }
            Ok(_) => {}
            Err(e) => return Err(failed(anyhow!("bus closed: {e}"))),
        }
    }
    tracing::info!("welcomed; serving");

    let n = vehicle.wheel_count();
    let mut committed_step = 0u64;
    let mut predicted: Option<StepHeader> = None;
    loop {
        if let Ok(Some(sample)) = end.try_recv() {
            match decode::<End>(&bus::payload(&sample)) {
                Ok(e) if e.ok => return Ok(()),
                Ok(e) => return Err(failed(anyhow!("the run stopped: {}", e.reason))),
                Err(e) => eprintln!("vehicle-node: refused a malformed end: {e}"),
            }
        }
        if live.poll().iter().any(|g| g == "track-bridge") {
            return Err(failed(anyhow!("track-bridge node lost (its liveliness token went away) after step {committed_step}")));
        }
        let sample = match inbox.recv_timeout(Duration::from_millis(100)) {
            Ok(Some(s)) => s,
            Ok(None) => continue,
            Err(e) => return Err(failed(anyhow!("bus closed: {e}"))),
        };
        let bytes = bus::payload(&sample);
        match bus::suffix(&sample).as_str() {
            "advance" => {
                let m: Advance = match decode(&bytes) {
                    Ok(m) => m,
                    Err(e) => {
                        tracing::error!("refused a malformed advance: {e}");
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
                    .map_err(|e| failed(anyhow!("{e}")))?;
                predicted = Some(m.header);
                bus::put(
                    &wheels_pub,
                    &Wheels {
                        header: m.header,
                        wheels: wheels.iter().map(bus::wheel_to_wire).collect(),
                        cars: vehicle
                            .predicted_car_accelerations()
                            .iter()
                            .map(bus::car_to_wire)
                            .collect(),
                    },
                )
                .map_err(failed)?;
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
                vehicle.commit().map_err(|e| failed(anyhow!("{e}")))?;
                committed_step += 1;
                predicted = None;
            }
            _ => {}
        }
    }
}

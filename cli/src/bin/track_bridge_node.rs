//! track-bridge-node: the track-bridge subsystem and the coupling master.
//! Answers scenario queries, waits for vehicle hellos until their cars cover
//! the train exactly once (checking protocol version, scenario digest and
//! counts of each), then drives the crossing step by step over the bus with
//! the same loop as the in-process run, publishing every committed step to
//! the comfort monitor and the logger, and the summary at the end.

use anyhow::anyhow;
use clap::Parser;
use railcosim_bus::{self as bus, BusError, RemoteVehicle};
use railcosim_cli::{failed, BusArgs, CliError, ScenarioArgs};
use railcosim_coupling::VehicleParticipant;
use railcosim_msgs::master_to_vehicle::Welcome;
use railcosim_msgs::to_monitor::End;
use railcosim_msgs::vehicle_to_master::Hello;
use railcosim_msgs::{decode, keys, WireError, PROTOCOL_VERSION};
use railcosim_scenario::Scenario;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    name = "track-bridge-node",
    version,
    about = "railcosim track-bridge node and coupling master"
)]
struct Args {
    #[command(flatten)]
    bus: BusArgs,
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Also wait for these nodes before step 0 (comma-separated: comfort-monitor,mcap-logger).
    #[arg(long, value_delimiter = ',')]
    wait_for: Vec<String>,
    /// Start-up timeout (s): the vehicle's hello and the nodes of --wait-for.
    #[arg(long, default_value_t = 30.0)]
    startup_timeout_s: f64,
    /// A vehicle that does not answer an advance or commit within this is lost (s).
    #[arg(long, default_value_t = 5.0)]
    step_timeout_s: f64,
    /// Write the summary as JSON.
    #[arg(long)]
    summary_json: Option<String>,
    /// Write time histories (CSV) here.
    #[arg(long)]
    csv: Option<String>,
    /// Show a progress bar on stderr (after the run has lasted a second).
    #[arg(long)]
    progress: bool,
}

fn main() -> std::process::ExitCode {
    railcosim_cli::init_logging();
    railcosim_cli::exit_with(run(Args::parse()))
}

fn run(a: Args) -> Result<(), CliError> {
    let s = a.scenario.load()?;
    let run_id = a.bus.run_id.clone();
    let session = bus::open(&a.bus.options()).map_err(|e| CliError::BadInput(e.into()))?;
    let hellos = bus::subscribe(&session, keys::vehicle_hello_all(&run_id)).map_err(failed)?;
    let reply = railcosim_cli::runlog::scenario_reply(
        &s,
        a.scenario.scenario.as_deref(),
        &a.scenario.overrides(),
    );
    let _scenario_q = bus::serve_scenario(&session, &run_id, reply).map_err(failed)?;
    // A logger hears the master only (peers do not forward): the master
    // relays what it accepted from the vehicles, in the order it used it.
    let relay = a.wait_for.iter().any(|n| n == "mcap-logger");
    let logger_done = bus::subscribe(&session, keys::logger_done(&run_id)).map_err(failed)?;
    let step_pub = bus::publisher(&session, keys::step(&run_id)).map_err(failed)?;
    let end_pub = bus::publisher(&session, keys::end(&run_id)).map_err(failed)?;
    let mut live = bus::Liveliness::new(&session, &run_id).map_err(failed)?;
    // The token last: a peer that sees it already knows our subscriptions.
    let _token = bus::announce(&session, &run_id, "track-bridge").map_err(failed)?;

    let mut vehicle_nodes: Vec<String> = Vec::new();
    let result = (|| -> Result<railcosim_run::Outcome, CliError> {
        // The others first, so that a logger sees the handshake too.
        for node in &a.wait_for {
            live.wait_for(node, Duration::from_secs_f64(a.startup_timeout_s))
                .map_err(failed)?;
        }
        let vehicles = handshake(
            &s,
            &session,
            &run_id,
            &hellos,
            Duration::from_secs_f64(a.startup_timeout_s),
            Duration::from_secs_f64(a.step_timeout_s),
            relay,
        )?;
        drop(hellos);
        vehicle_nodes = vehicles
            .iter()
            .map(|v| keys::vehicle_node(v.id()))
            .collect();
        let vehicles: Vec<Box<dyn VehicleParticipant>> = vehicles
            .into_iter()
            .map(|v| Box::new(v) as Box<dyn VehicleParticipant>)
            .collect();
        let clock = {
            let t0 = Instant::now();
            move || t0.elapsed().as_secs_f64()
        };
        let mut publish_error: Option<BusError> = None;
        let mut progress = railcosim_cli::Progress::new(s.run_steps(), !a.progress);
        let dt = s.run.dt_s;
        let outcome = railcosim_run::drive(
            &s,
            vehicles,
            a.csv.is_some(),
            &mut |r, _| {
                let m = railcosim_cli::step_message(r, dt);
                if publish_error.is_none() {
                    if let Err(e) = bus::put(&step_pub, &m) {
                        publish_error = Some(e);
                    }
                }
                progress.update(r.step);
            },
            &clock,
        )
        .map_err(|e| failed(anyhow!("{e}")))?;
        progress.finish();
        if let Some(e) = publish_error {
            return Err(failed(e));
        }
        Ok(outcome)
    })();

    match result {
        Ok(outcome) => {
            let json = serde_json::to_string_pretty(&outcome.summary)
                .map_err(|e| failed(anyhow!("{e}")))?;
            let end = End {
                protocol: PROTOCOL_VERSION,
                ok: true,
                steps: outcome.summary.steps,
                reason: String::new(),
                summary_json: json.clone(),
            };
            bus::put(&end_pub, &end).map_err(failed)?;
            if relay {
                // Nothing lost: the run is over when the logger has written it all.
                wait_logger(&logger_done, outcome.summary.steps, &mut live)?;
            }
            if let Some(p) = &a.summary_json {
                std::fs::write(p, json + "\n").map_err(|e| failed(anyhow!("writing {p}: {e}")))?;
            }
            if let (Some(dir), Some(h)) = (&a.csv, &outcome.history) {
                railcosim_cli::histories::write(std::path::Path::new(dir), h).map_err(failed)?;
            }
            // Give the others a moment to receive the end before the session closes.
            let t0 = Instant::now();
            while vehicle_nodes.iter().any(|n| live.is_alive(n))
                && t0.elapsed() < Duration::from_secs(2)
            {
                std::thread::sleep(Duration::from_millis(10));
            }
            Ok(())
        }
        Err(e) => {
            let (CliError::BadInput(m) | CliError::Failed(m)) = &e;
            let _ = bus::put(
                &end_pub,
                &End {
                    protocol: PROTOCOL_VERSION,
                    ok: false,
                    steps: 0,
                    reason: format!("{m:#}"),
                    summary_json: String::new(),
                },
            );
            std::thread::sleep(Duration::from_millis(100));
            Err(e)
        }
    }
}

/// Wait for hellos until the vehicles' cars cover the train exactly once;
/// welcome each that fits, refuse (and stop) on the first that does not.
/// Returns the vehicles in train order.
fn handshake(
    s: &Scenario,
    session: &bus::ZSession,
    run_id: &str,
    hellos: &bus::Inbox,
    timeout: Duration,
    step_timeout: Duration,
    relay: bool,
) -> Result<Vec<RemoteVehicle>, CliError> {
    let train = s.train.cars as u32;
    let mut joined: Vec<RemoteVehicle> = Vec::new();
    let t0 = Instant::now();
    let covered = |j: &[RemoteVehicle]| j.iter().map(|v| v.hello().cars).sum::<u32>();
    while covered(&joined) < train {
        let left = timeout.saturating_sub(t0.elapsed());
        if left.is_zero() {
            let mut owned = vec![false; train as usize];
            for v in &joined {
                let h = v.hello();
                for c in h.first_car..h.first_car + h.cars {
                    owned[c as usize - 1] = true;
                }
            }
            let missing: Vec<String> = (1..=train)
                .filter(|c| !owned[*c as usize - 1])
                .map(|c| c.to_string())
                .collect();
            return Err(failed(BusError::Timeout {
                what: format!(
                    "vehicle nodes for cars {} of the {train}-car train",
                    missing.join(",")
                ),
                seconds: timeout.as_secs_f64(),
            }));
        }
        let sample = match hellos.recv_timeout(left.min(Duration::from_millis(200))) {
            Ok(Some(x)) => x,
            Ok(None) => continue,
            Err(e) => return Err(failed(anyhow!("bus closed: {e}"))),
        };
        let vid = bus::parent_chunk(&sample);
        let welcome =
            bus::publisher(session, keys::vehicle_welcome(run_id, &vid)).map_err(failed)?;
        if joined.iter().any(|v| v.id() == vid) {
            // A repeated hello (sent before our welcome arrived): welcome again.
            bus::put(&welcome, &Welcome::accept()).map_err(failed)?;
            continue;
        }
        let refuse = |who: String, reason: String| -> CliError {
            let _ = bus::put(&welcome, &Welcome::refuse(reason.clone()));
            std::thread::sleep(Duration::from_millis(100));
            failed(anyhow!("refused {who}: {reason}"))
        };
        let hello: Hello = match decode(&bus::payload(&sample)) {
            Ok(h) => h,
            Err(WireError::Version { got, expected, .. }) => {
                return Err(refuse(
                    format!("vehicle {vid}"),
                    format!("protocol version {got}, the track-bridge node speaks {expected}"),
                ))
            }
            Err(e) => {
                return Err(refuse(
                    format!("vehicle {vid}"),
                    format!("malformed hello: {e}"),
                ))
            }
        };
        let who = bus::describe_vehicle(&vid, &hello);
        if hello.scenario_digest != s.digest() {
            return Err(refuse(who, format!(
                "scenario digest {} differs from the track-bridge node's {} (the two were given different scenarios)",
                hello.scenario_digest,
                s.digest()
            )));
        }
        let last = hello.first_car as u64 + hello.cars as u64 - 1;
        if hello.cars == 0 || last > train as u64 {
            return Err(refuse(who, format!("cars outside the {train}-car train")));
        }
        if hello.wheelsets != 4 * hello.cars {
            return Err(refuse(
                who,
                format!(
                    "{} wheelsets for {} cars (4 per car)",
                    hello.wheelsets, hello.cars
                ),
            ));
        }
        if let Some(o) = joined.iter().find(|v| {
            let h = v.hello();
            hello.first_car < h.first_car + h.cars && h.first_car < hello.first_car + hello.cars
        }) {
            return Err(refuse(
                who,
                format!(
                    "its cars overlap those of {} (each car must be owned once)",
                    bus::describe_vehicle(o.id(), o.hello())
                ),
            ));
        }
        // Our subscription to its answers first, then the welcome.
        let v = RemoteVehicle::new(session, run_id, &vid, hello, step_timeout, relay)
            .map_err(failed)?;
        bus::put(&welcome, &Welcome::accept()).map_err(failed)?;
        tracing::info!("{who} joined");
        joined.push(v);
    }
    joined.sort_by_key(|v| v.hello().first_car);
    Ok(joined)
}

/// Wait for the logger's confirmation that it wrote every step and closed its file.
fn wait_logger(done: &bus::Inbox, steps: u64, live: &mut bus::Liveliness) -> Result<(), CliError> {
    let t0 = Instant::now();
    loop {
        if let Ok(Some(s)) = done.recv_timeout(Duration::from_millis(100)) {
            let v: serde_json::Value = serde_json::from_slice(&bus::payload(&s))
                .map_err(|e| failed(anyhow!("malformed logger confirmation: {e}")))?;
            let written = v["steps"].as_u64().unwrap_or(0);
            if written != steps {
                return Err(failed(anyhow!(
                    "the logger wrote {written} steps of {steps}"
                )));
            }
            return Ok(());
        }
        if !live.is_alive("mcap-logger") {
            return Err(failed(anyhow!(
                "mcap-logger lost before it confirmed the log"
            )));
        }
        if t0.elapsed() > Duration::from_secs(60) {
            return Err(failed(anyhow!(
                "the logger did not confirm the log within 60 s"
            )));
        }
    }
}

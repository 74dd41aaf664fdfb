//! track-bridge-node: the track-bridge subsystem and the coupling master.
//! Waits for a vehicle's hello, checks protocol version, scenario digest and
//! wheelset count, then drives the crossing step by step over the bus with the
//! same loop as the in-process run, publishing every committed step to the
//! comfort monitor and the logger, and the summary at the end.

use anyhow::anyhow;
use clap::Parser;
use railcosim_bus::{self as bus, BusError, RemoteVehicle};
use railcosim_cli::{failed, BusArgs, CliError, ScenarioArgs};
use railcosim_coupling::VehicleParticipant;
use railcosim_msgs::master_to_vehicle::Welcome;
use railcosim_msgs::to_monitor::{End, Step};
use railcosim_msgs::vehicle_to_master::Hello;
use railcosim_msgs::{decode, keys, StepHeader, WireError, PROTOCOL_VERSION};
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
    let inbox = bus::subscribe(
        &session,
        format!("{}/vehicle_to_master/*", keys::root(&run_id)),
    )
    .map_err(failed)?;
    let welcome = bus::publisher(&session, keys::vehicle_welcome(&run_id)).map_err(failed)?;
    let step_pub = bus::publisher(&session, keys::step(&run_id)).map_err(failed)?;
    let end_pub = bus::publisher(&session, keys::end(&run_id)).map_err(failed)?;
    let mut live = bus::Liveliness::new(&session, &run_id).map_err(failed)?;
    // The token last: a peer that sees it already knows our subscriptions.
    let _token = bus::announce(&session, &run_id, "track-bridge").map_err(failed)?;

    let result = (|| -> Result<railcosim_run::Outcome, CliError> {
        let hello = handshake(
            &s,
            &inbox,
            &welcome,
            Duration::from_secs_f64(a.startup_timeout_s),
        )?;
        for node in &a.wait_for {
            live.wait_for(node, Duration::from_secs_f64(a.startup_timeout_s))
                .map_err(failed)?;
        }
        let wheels = hello
            .initial_wheels
            .iter()
            .map(bus::wheel_from_wire)
            .collect();
        let vehicle = RemoteVehicle::new(
            &session,
            &run_id,
            hello,
            wheels,
            inbox,
            Duration::from_secs_f64(a.step_timeout_s),
        )
        .map_err(failed)?;
        let vehicles: Vec<Box<dyn VehicleParticipant>> = vec![Box::new(vehicle)];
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
                let m = Step {
                    header: StepHeader::new(r.step, r.iterations as u32),
                    t_s: r.step as f64 * dt,
                    cars: r.cars.iter().map(bus::car_to_wire).collect(),
                    midspan_deflection_m: r.track.midspan_deflection_m,
                    midspan_acc_ms2: r.track.midspan_acc_ms2,
                    contact_forces_n: r.contact_forces_n.clone(),
                    coupling_residual: r.residual,
                };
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
            if let Some(p) = &a.summary_json {
                std::fs::write(p, json + "\n").map_err(|e| failed(anyhow!("writing {p}: {e}")))?;
            }
            if let (Some(dir), Some(h)) = (&a.csv, &outcome.history) {
                railcosim_cli::histories::write(std::path::Path::new(dir), h).map_err(failed)?;
            }
            // Give the others a moment to receive the end before the session closes.
            let t0 = Instant::now();
            while live.is_alive("vehicle") && t0.elapsed() < Duration::from_secs(2) {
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

/// Wait for a hello, check it, answer welcome or refusal.
fn handshake(
    s: &railcosim_scenario::Scenario,
    inbox: &bus::Inbox,
    welcome: &bus::ZPublisher<'_>,
    timeout: Duration,
) -> Result<Hello, CliError> {
    let t0 = Instant::now();
    loop {
        let left = timeout.saturating_sub(t0.elapsed());
        if left.is_zero() {
            return Err(failed(BusError::Timeout {
                what: "a vehicle node's hello".into(),
                seconds: timeout.as_secs_f64(),
            }));
        }
        let sample = match inbox.recv_timeout(left.min(Duration::from_millis(200))) {
            Ok(Some(x)) => x,
            Ok(None) => continue,
            Err(e) => return Err(failed(anyhow!("bus closed: {e}"))),
        };
        if bus::suffix(&sample) != "hello" {
            continue;
        }
        let refuse = |reason: String| -> CliError {
            let _ = bus::put(welcome, &Welcome::refuse(reason.clone()));
            std::thread::sleep(Duration::from_millis(100));
            failed(anyhow!("refused the vehicle node: {reason}"))
        };
        let hello: Hello = match decode(&bus::payload(&sample)) {
            Ok(h) => h,
            Err(WireError::Version { got, expected, .. }) => {
                return Err(refuse(format!(
                    "protocol version {got}, the track-bridge node speaks {expected}"
                )))
            }
            Err(e) => return Err(refuse(format!("malformed hello: {e}"))),
        };
        if hello.scenario_digest != s.digest() {
            return Err(refuse(format!(
                "scenario digest {} differs from the track-bridge node's {} (the two were given different scenarios)",
                hello.scenario_digest,
                s.digest()
            )));
        }
        let expected = 4 * s.train.cars;
        if hello.wheelsets as usize != expected {
            return Err(refuse(format!(
                "{} wheelsets, the scenario has {expected}",
                hello.wheelsets
            )));
        }
        bus::put(welcome, &Welcome::accept()).map_err(failed)?;
        return Ok(hello);
    }
}

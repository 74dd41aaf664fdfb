//! mcap-logger: writes every message of a run to an MCAP file (zstd chunks,
//! one channel per key expression with its schema, JSON plot channels,
//! metadata and attachments that make the file self-contained). Receives on a
//! thread of its own into an unbounded queue, so that writing never holds the
//! master up; flushes a chunk every FLUSH_EVERY_STEPS steps, so a kill loses at
//! most that many. At the end it confirms to the master what it wrote.

use anyhow::anyhow;
use clap::Parser;
use railcosim_bus::{self as bus, BusError};
use railcosim_cli::runlog::RunLog;
use railcosim_cli::{failed, BusArgs, CliError};
use railcosim_msgs::keys;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

#[derive(Parser)]
#[command(name = "mcap-logger", version, about = "railcosim MCAP logger")]
struct Args {
    #[command(flatten)]
    bus: BusArgs,
    /// The MCAP file to write (default: logs/<run-id>.mcap).
    #[arg(long)]
    out: Option<String>,
    /// Give up if the master's scenario query is not answered within this (s).
    #[arg(long, default_value_t = 30.0)]
    startup_timeout_s: f64,
}

fn main() -> std::process::ExitCode {
    railcosim_cli::init_logging();
    railcosim_cli::exit_with(run(Args::parse()))
}

fn run(a: Args) -> Result<(), CliError> {
    let run_id = a.bus.run_id.clone();
    let out = PathBuf::from(
        a.out
            .clone()
            .unwrap_or_else(|| format!("logs/{run_id}.mcap")),
    );
    let session = bus::open(&a.bus.options()).map_err(|e| CliError::BadInput(e.into()))?;
    let root = keys::root(&run_id);
    // Receive on Zenoh's thread into an unbounded queue: never block the master.
    let (tx, rx) = mpsc::channel::<(String, Vec<u8>)>();
    let _sub = bus::subscribe_callback(&session, format!("{root}/**"), move |s| {
        let _ = tx.send((s.key_expr().as_str().to_string(), bus::payload(&s)));
    })
    .map_err(failed)?;
    let mut live = bus::Liveliness::new(&session, &run_id).map_err(failed)?;
    let done = bus::publisher(&session, keys::logger_done(&run_id)).map_err(failed)?;
    let reply = bus::fetch_scenario(
        &session,
        &run_id,
        Duration::from_secs_f64(a.startup_timeout_s),
    )
    .map_err(failed)?;
    let mut log = RunLog::create(&out, &run_id, &reply.to_string()).map_err(failed)?;
    // The token last: the master waits for it before the handshake.
    let _token = bus::announce(&session, &run_id, "mcap-logger").map_err(failed)?;
    let prefix = format!("{root}/");
    let mut master_seen = false;
    loop {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok((key, data)) => {
                let below = key.strip_prefix(&prefix).unwrap_or(&key);
                // What the master sends, and what it relays from the vehicles
                // (accepted, in the order it used them); nothing else.
                let topic = match below.strip_prefix("relay/") {
                    Some(t) => t,
                    None if below.starts_with("master_to_vehicle/")
                        || below.starts_with("to_monitor/")
                        || below.starts_with("control/") =>
                    {
                        below
                    }
                    None => continue,
                };
                match log.push(topic, data) {
                    Ok(Some(end)) => {
                        let steps = log.finish(end.ok).map_err(failed)?;
                        let msg = serde_json::json!({
                            "steps": steps,
                            "path": out.display().to_string(),
                        });
                        bus::put_raw(&done, msg.to_string().into_bytes()).map_err(failed)?;
                        eprintln!("mcap-logger: wrote {} ({steps} steps)", out.display());
                        // Let the confirmation leave before the session closes.
                        std::thread::sleep(Duration::from_millis(200));
                        return if end.ok {
                            Ok(())
                        } else {
                            Err(failed(anyhow!("the run stopped: {}", end.reason)))
                        };
                    }
                    Ok(None) => {}
                    Err(e) => eprintln!("mcap-logger: {e:#} (on {topic})"),
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                return Err(failed(anyhow!("bus closed")));
            }
        }
        master_seen |= live.is_alive("track-bridge");
        if master_seen && !live.is_alive("track-bridge") {
            // Keep what we have: a complete file of every step received.
            let steps = log.steps;
            let _ = log.finish(false);
            return Err(failed(BusError::Lost {
                node: "track-bridge".into(),
                when: format!("after step {steps} (the log keeps every step received)"),
            }));
        }
    }
}

//! mcap-logger: subscribes to everything of a run and, for now, counts what
//! it receives per key expression (the MCAP file is the next issue). Prints
//! the counts as JSON at the end of the run.

use anyhow::anyhow;
use clap::Parser;
use railcosim_bus as bus;
use railcosim_cli::{failed, BusArgs, CliError};
use railcosim_msgs::to_monitor::End;
use railcosim_msgs::{decode, keys};
use std::collections::BTreeMap;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "mcap-logger",
    version,
    about = "railcosim logger (counts messages per key)"
)]
struct Args {
    #[command(flatten)]
    bus: BusArgs,
    /// Write the counts as JSON here (default: stdout).
    #[arg(long)]
    out: Option<String>,
}

fn main() -> std::process::ExitCode {
    railcosim_cli::init_logging();
    railcosim_cli::exit_with(run(Args::parse()))
}

fn run(a: Args) -> Result<(), CliError> {
    let run_id = a.bus.run_id.clone();
    let session = bus::open(&a.bus.options()).map_err(|e| CliError::BadInput(e.into()))?;
    let all = bus::subscribe(&session, format!("{}/**", keys::root(&run_id))).map_err(failed)?;
    let mut live = bus::Liveliness::new(&session, &run_id).map_err(failed)?;
    let _token = bus::announce(&session, &run_id, "mcap-logger").map_err(failed)?;
    // BTreeMap: the counts print in key order, the same every run.
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut bytes = 0u64;
    let mut master_seen = false;
    let end_key = keys::end(&run_id);
    loop {
        match all.recv_timeout(Duration::from_millis(100)) {
            Ok(Some(s)) => {
                let key = s.key_expr().as_str().to_string();
                let payload = bus::payload(&s);
                bytes += payload.len() as u64;
                *counts.entry(key.clone()).or_default() += 1;
                if key == end_key {
                    let e: End = match decode(&payload) {
                        Ok(e) => e,
                        Err(e) => {
                            eprintln!("mcap-logger: refused a malformed end: {e}");
                            continue;
                        }
                    };
                    let json = serde_json::to_string_pretty(
                        &serde_json::json!({ "ok": e.ok, "messages": counts, "bytes": bytes }),
                    )
                    .map_err(|e| failed(anyhow!("{e}")))?;
                    match &a.out {
                        Some(p) => std::fs::write(p, json + "\n")
                            .map_err(|e| failed(anyhow!("writing {p}: {e}")))?,
                        None => println!("{json}"),
                    }
                    return if e.ok {
                        Ok(())
                    } else {
                        Err(failed(anyhow!("the run stopped: {}", e.reason)))
                    };
                }
            }
            Ok(None) => {}
            Err(e) => return Err(failed(anyhow!("bus closed: {e}"))),
        }
        master_seen |= live.is_alive("track-bridge");
        if master_seen && !live.is_alive("track-bridge") {
            return Err(failed(anyhow!("track-bridge node lost (its liveliness token went away); counts so far: {counts:?}")));
        }
    }
}

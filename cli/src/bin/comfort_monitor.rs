//! comfort-monitor: subscribes to the committed steps of a run, keeps the
//! comfort indicators per car (Sperling W_z, maximum acceleration, dominant
//! frequency), prints running values while the run goes on and the final
//! per-car indicators (JSON on stdout) at the end.

use anyhow::anyhow;
use clap::Parser;
use railcosim_bus as bus;
use railcosim_cli::{failed, BusArgs, CliError};
use railcosim_comfort::Monitor;
use railcosim_msgs::to_monitor::{End, Step};
use railcosim_msgs::{decode, keys};
use std::time::Duration;

#[derive(Parser)]
#[command(name = "comfort-monitor", version, about = "railcosim comfort monitor")]
struct Args {
    #[command(flatten)]
    bus: BusArgs,
    /// Time step of the run (s): the sample interval of the accelerations.
    #[arg(long)]
    dt: f64,
    /// Publish (and with --verbose print) the running indicators every this many steps.
    #[arg(long, default_value_t = 250)]
    every: u64,
    /// Print the running indicators on stderr too.
    #[arg(long)]
    verbose: bool,
    /// Write the final per-car indicators as JSON here (default: stdout).
    #[arg(long)]
    out: Option<String>,
}

fn main() -> std::process::ExitCode {
    railcosim_cli::init_logging();
    railcosim_cli::exit_with(run(Args::parse()))
}

fn run(a: Args) -> Result<(), CliError> {
    if !(a.dt.is_finite() && a.dt > 0.0) {
        return Err(CliError::BadInput(anyhow!(
            "--dt {}: must be a finite number > 0 s",
            a.dt
        )));
    }
    let run_id = a.bus.run_id.clone();
    let session = bus::open(&a.bus.options()).map_err(|e| CliError::BadInput(e.into()))?;
    let steps = bus::subscribe(&session, keys::step(&run_id)).map_err(failed)?;
    let end = bus::subscribe(&session, keys::end(&run_id)).map_err(failed)?;
    let mut live = bus::Liveliness::new(&session, &run_id).map_err(failed)?;
    let running = bus::publisher(&session, keys::monitor_running(&run_id)).map_err(failed)?;
    let final_pub = bus::publisher(&session, keys::monitor_summary(&run_id)).map_err(failed)?;
    let _token = bus::announce(&session, &run_id, "comfort-monitor").map_err(failed)?;
    let out = Out {
        running: &running,
        every: a.every,
        verbose: a.verbose,
    };
    let mut monitor: Option<Monitor> = None;
    let mut last = 0u64;
    let mut master_seen = false;
    loop {
        if let Ok(Some(sample)) = end.try_recv() {
            // Drain the steps published before the end.
            while let Ok(Some(s)) = steps.try_recv() {
                take(&s, &mut monitor, &mut last, a.dt, &out);
            }
            let e: End = match decode(&bus::payload(&sample)) {
                Ok(e) => e,
                Err(e) => {
                    eprintln!("comfort-monitor: refused a malformed end: {e}");
                    continue;
                }
            };
            if !e.ok {
                return Err(failed(anyhow!("the run stopped: {}", e.reason)));
            }
            let per_car = monitor.as_ref().map(|m| m.summarize()).unwrap_or_default();
            let json = serde_json::to_string_pretty(
                &serde_json::json!({ "steps": last, "cars": per_car }),
            )
            .map_err(|e| failed(anyhow!("{e}")))?;
            bus::put_raw(&final_pub, json.clone().into_bytes()).map_err(failed)?;
            match &a.out {
                Some(p) => std::fs::write(p, json + "\n")
                    .map_err(|e| failed(anyhow!("writing {p}: {e}")))?,
                None => println!("{json}"),
            }
            return Ok(());
        }
        master_seen |= live.is_alive("track-bridge");
        if master_seen && !live.is_alive("track-bridge") {
            return Err(failed(anyhow!(
                "track-bridge node lost (its liveliness token went away) after step {last}"
            )));
        }
        if let Ok(Some(s)) = steps.recv_timeout(Duration::from_millis(100)) {
            take(&s, &mut monitor, &mut last, a.dt, &out);
        }
    }
}

/// Where the running indicators go.
struct Out<'a> {
    running: &'a bus::ZPublisher<'a>,
    every: u64,
    verbose: bool,
}

fn take(sample: &bus::ZSample, monitor: &mut Option<Monitor>, last: &mut u64, dt: f64, out: &Out) {
    let m: Step = match decode(&bus::payload(sample)) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("comfort-monitor: refused a malformed step: {e}");
            return;
        }
    };
    if m.header.step != *last + 1 {
        eprintln!(
            "comfort-monitor: step {} out of order (last {})",
            m.header.step, *last
        );
        return;
    }
    let mon = monitor.get_or_insert_with(|| Monitor::new(m.cars.len(), dt));
    let acc: Vec<_> = m.cars.iter().map(|c| c.triple()).collect();
    mon.push(&acc);
    *last = m.header.step;
    if out.every > 0 && m.header.step.is_multiple_of(out.every) {
        let json = serde_json::json!({
            "step": m.header.step,
            "t_s": m.t_s,
            "running_max_acc_ms2": mon.running_max_acc(),
            "midspan_deflection_m": m.midspan_deflection_m,
        })
        .to_string();
        if out.verbose {
            eprintln!("comfort-monitor: {json}");
        }
        let _ = bus::put_raw(out.running, json.into_bytes());
    }
}

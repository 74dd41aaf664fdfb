//! comfort-monitor: subscribes to the committed steps of a run, keeps the
//! comfort indicators per car (Sperling W_z, maximum acceleration, dominant
//! frequency), publishes running values while the run goes on and the final
//! per-car indicators (JSON on stdout, or --out) at the end. With --live,
//! it serves the run's plot channels to Foxglove as they come (live.rs).

mod live;

use anyhow::anyhow;
use clap::Parser;
use railcosim_args::{failed, BusArgs, CliError};
use railcosim_comfort::{Indicators, Monitor};
use railcosim_msgs::monitor_to_nodes::{CarComfort, MonitorRunning, MonitorSummary, PointComfort};
use railcosim_msgs::to_monitor::{End, Step, Steps};
use railcosim_msgs::{decode, keys};
use railcosim_protocol::{Outlet, Presence, ProtocolError, Sample, Transport};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "comfort-monitor",
    version,
    about = "railcosim comfort monitor: Sperling W_z, maximum acceleration and dominant frequency per car, from the committed steps"
)]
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
    /// Give up if the track-bridge node has not appeared within this (s).
    #[arg(long, default_value_t = 30.0)]
    startup_timeout_s: f64,
    /// Lower this node's CPU priority by this (nice): it is off the
    /// coupling's critical path and must not slow it (0: unchanged).
    #[arg(long, default_value_t = 10)]
    nice: i32,
    /// Serve a live view of the run (Foxglove WebSocket protocol) on
    /// HOST:PORT (port 0: any free port; the URL is printed on stderr).
    #[arg(long, value_name = "HOST:PORT")]
    live: Option<String>,
    /// Hold the run until this many live-view clients have subscribed.
    #[arg(long, default_value_t = 0, requires = "live")]
    live_wait_clients: usize,
    /// Give up waiting for the live-view clients after this (s).
    #[arg(long, default_value_t = 120.0)]
    live_wait_timeout_s: f64,
    /// Messages queued per live-view client; a slower client loses the oldest.
    #[arg(long, default_value_t = 200_000)]
    live_backlog: usize,
    /// After the end, serve the connected live-view clients until they
    /// leave, or this long (s).
    #[arg(long, default_value_t = 10.0)]
    live_linger_s: f64,
}

fn main() -> std::process::ExitCode {
    railcosim_args::init_logging();
    let a = Args::parse();
    let bus = a.bus.clone();
    railcosim_args::node_exit("comfort-monitor", &bus, run(a))
}

fn point(i: &Indicators) -> PointComfort {
    let st = &i.standards;
    PointComfort {
        max_acc_ms2: i.max_acc_ms2,
        sperling_wz: i.sperling_wz,
        dominant_freq_hz: i.dominant_freq_hz,
        en12299_wb_rms_ms2: st.en12299_wb_rms_ms2,
        en12299_cc_z_ms2: st.en12299_cc_z_ms2,
        iso2631_wk_rms_ms2: st.iso2631_wk_rms_ms2,
        iso2631_vdv_ms175: st.iso2631_vdv_ms175,
        en1990_comfort_level: st.en1990_comfort_level.label().into(),
    }
}

fn run(a: Args) -> Result<(), CliError> {
    if !(a.dt.is_finite() && a.dt > 0.0) {
        return Err(CliError::BadInput(anyhow!(
            "--dt {}: must be a finite number > 0 s",
            a.dt
        )));
    }
    let startup = railcosim_args::seconds("startup-timeout-s", a.startup_timeout_s)?;
    railcosim_args::lower_priority(a.nice);
    let view = match &a.live {
        Some(addr) => {
            let o = live::LiveOptions {
                addr: addr.clone(),
                backlog: a.live_backlog,
                wait_clients: a.live_wait_clients,
                wait_timeout: railcosim_args::seconds(
                    "live-wait-timeout-s",
                    a.live_wait_timeout_s,
                )?,
                linger: railcosim_args::seconds("live-linger-s", a.live_linger_s)?,
            };
            let (l, url) = live::Live::start(&o, a.dt).map_err(CliError::BadInput)?;
            eprintln!("comfort-monitor: live view on {url} (Foxglove: open connection, Foxglove WebSocket)");
            if o.wait_clients > 0 {
                eprintln!(
                    "comfort-monitor: waiting for {} live-view client(s) to subscribe",
                    o.wait_clients
                );
                l.wait_for_clients(o.wait_clients, o.wait_timeout)
                    .map_err(failed)?;
            }
            Some(l)
        }
        None => None,
    };
    let run_id = a.bus.run_id.clone();
    let bus = a.bus.open("comfort-monitor")?;
    let started = std::time::Instant::now();
    let steps = bus.subscribe(&keys::steps(&run_id)).map_err(failed)?;
    let end = bus.subscribe(&keys::end(&run_id)).map_err(failed)?;
    let mut live = Presence::new(&bus, &run_id).map_err(failed)?;
    let running = bus
        .publisher(&keys::monitor_running(&run_id))
        .map_err(failed)?;
    let final_pub = bus
        .publisher(&keys::monitor_summary(&run_id))
        .map_err(failed)?;
    let _token = bus
        .token(&keys::alive(&run_id, "comfort-monitor"))
        .map_err(failed)?;
    let out = Out {
        running: running.as_ref(),
        every: a.every,
        verbose: a.verbose,
    };
    let mut monitor: Option<Monitor> = None;
    let mut last = 0u64;
    let mut master_seen = false;
    loop {
        if let Some(sample) = end.try_recv().map_err(failed)? {
            // Drain the steps published before the end.
            while let Ok(Some(s)) = steps.try_recv() {
                take(&s, &mut monitor, &mut last, a.dt, &out, &view);
            }
            let e: End = match decode(&sample.payload) {
                Ok(e) => e,
                Err(e) => {
                    eprintln!("comfort-monitor: refused a malformed end: {e}");
                    continue;
                }
            };
            if !e.ok {
                return Err(failed(anyhow!("the run stopped: {}", e.reason)));
            }
            let summary = MonitorSummary {
                steps: last,
                cars: monitor
                    .as_ref()
                    .map(|m| m.summarize())
                    .unwrap_or_default()
                    .iter()
                    .map(|c| CarComfort {
                        centre: point(&c.centre),
                        front: point(&c.front),
                        rear: point(&c.rear),
                    })
                    .collect(),
            };
            let json =
                serde_json::to_string_pretty(&summary).map_err(|e| failed(anyhow!("{e}")))?;
            final_pub.put(json.clone().into_bytes()).map_err(failed)?;
            match &a.out {
                Some(p) => std::fs::write(p, json + "\n")
                    .map_err(|e| failed(anyhow!("writing {p}: {e}")))?,
                None => println!("{json}"),
            }
            if let Some(l) = &view {
                l.end(&e);
            }
            return Ok(());
        }
        master_seen |= live.is_alive("track-bridge");
        if !master_seen && started.elapsed() > startup {
            return Err(failed(ProtocolError::Timeout {
                what: "the track-bridge node to join".into(),
                seconds: startup.as_secs_f64(),
            }));
        }
        if master_seen && !live.is_alive("track-bridge") {
            return Err(failed(ProtocolError::Lost {
                node: "track-bridge".into(),
                when: format!("after step {last}"),
            }));
        }
        if let Some(s) = steps
            .recv_timeout(Duration::from_millis(100))
            .map_err(failed)?
        {
            take(&s, &mut monitor, &mut last, a.dt, &out, &view);
        }
    }
}

/// Where the running indicators go.
struct Out<'a> {
    running: &'a dyn Outlet,
    every: u64,
    verbose: bool,
}

/// A batch of committed steps (one coupling window or a few).
fn take(
    sample: &Sample,
    monitor: &mut Option<Monitor>,
    last: &mut u64,
    dt: f64,
    out: &Out,
    view: &Option<live::Live>,
) {
    let batch: Steps = match decode(&sample.payload) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("comfort-monitor: refused a malformed batch of steps: {e}");
            return;
        }
    };
    if batch.steps.first().map(|m| m.header.step) != Some(*last + 1)
        || batch
            .steps
            .windows(2)
            .any(|w| w[1].header.step != w[0].header.step + 1)
    {
        eprintln!(
            "comfort-monitor: refused a batch of steps out of order (steps {:?}…; last {})",
            batch.steps.first().map(|m| m.header.step),
            *last
        );
        return;
    }
    for m in &batch.steps {
        take_step(m, monitor, last, dt, out);
        if let (Some(l), Some(mon)) = (view.as_ref(), monitor.as_ref()) {
            l.step(m, mon);
        }
    }
}

fn take_step(m: &Step, monitor: &mut Option<Monitor>, last: &mut u64, dt: f64, out: &Out) {
    let mon = monitor.get_or_insert_with(|| Monitor::new(m.cars.len(), dt));
    let acc: Vec<_> = m.cars.iter().map(|c| c.triple()).collect();
    mon.push(&acc);
    *last = m.header.step;
    if out.every > 0 && m.header.step.is_multiple_of(out.every) {
        let r = MonitorRunning {
            step: m.header.step,
            t_s: m.t_s,
            running_max_acc_ms2: mon.running_max_acc(),
            midspan_deflection_m: m.midspan_deflection_m,
        };
        let json = serde_json::to_string(&r).unwrap_or_default();
        if out.verbose {
            eprintln!("comfort-monitor: {json}");
        }
        let _ = out.running.put(json.into_bytes());
    }
}

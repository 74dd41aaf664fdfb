//! `bench --latency` and the raw round trip: full crossings over a delayed
//! vehicle link at every coupling window beside the in-process run, and
//! Zenoh's own ping-pong (`bench-echo` at the other end).

use super::*;

/// One row of the latency bench.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LatencyRow {
    pub added_round_trip_ms: f64,
    pub window_steps: usize,
    pub step_ms: f64,
    pub real_time_factor: f64,
    pub round_trips_per_step: f64,
    /// RTF over the in-process RTF at the same window.
    pub rtf_ratio: f64,
}

/// `bench --latency`: full crossings with a delayed vehicle link at every
/// coupling window, beside the in-process run at the same windows; each
/// distributed summary must equal its in-process twin bit for bit.
pub(super) fn latency_bench(a: &BenchArgs) -> Result<(), CliError> {
    let base = a.scenario.load()?;
    if let Some(d) = a.latency.iter().find(|d| !(d.is_finite() && **d >= 0.0)) {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--latency {d}: a round trip is a finite number of ms ≥ 0"
        )));
    }
    let with_k = |k: usize| -> Result<Scenario, CliError> {
        let mut o = a.scenario.overrides();
        o.push(format!("coupling.window_steps={k}"));
        Scenario::load(a.scenario.scenario.as_deref(), &o).map_err(|e| CliError::BadInput(e.into()))
    };
    outln!(
        "railcosim bench --latency: {} steps of {} s per crossing; the vehicle's link delayed by a TCP proxy",
        base.run_steps(),
        base.run.dt_s
    );
    let mut inproc = Vec::new();
    for &k in &a.windows {
        let s = with_k(k)?;
        let r = session(&s, Participants::InProcess, false)?;
        outln!(
            "  in-process, K = {k:<3}: {:7.3} ms/step, RTF {:.3}",
            1e3 * r.wall_time_s / r.steps as f64,
            r.real_time_factor
        );
        inproc.push((k, r));
    }
    let mut rows = Vec::new();
    for &d in &a.latency {
        for (k, twin) in &inproc {
            let nodes = Nodes {
                link_delay: Some(std::time::Duration::from_secs_f64(d / 1e3)),
                ..Nodes::default()
            };
            let r = session(&with_k(*k)?, Participants::Nodes(nodes), false)?;
            if r.deterministic() != twin.deterministic() {
                return Err(CliError::Failed(anyhow::anyhow!(
                    "K = {k}, {d} ms: the distributed summary differs from the in-process one"
                )));
            }
            let row = LatencyRow {
                added_round_trip_ms: d,
                window_steps: *k,
                step_ms: 1e3 * r.wall_time_s / r.steps as f64,
                real_time_factor: r.real_time_factor,
                round_trips_per_step: r.round_trips_per_step,
                rtf_ratio: r.real_time_factor / twin.real_time_factor,
            };
            outln!(
                "  +{d:>5} ms, K = {k:<3}: {:7.3} ms/step, RTF {:.3} ({:.2} × in-process), {:.3} round trips/step; bit-identical to in-process",
                row.step_ms,
                row.real_time_factor,
                row.rtf_ratio,
                row.round_trips_per_step
            );
            rows.push(row);
        }
    }
    outln!("  summary (K = 1 and the best K per added round trip):");
    outln!(
        "  {:>8} {:>10} {:>8} {:>6} {:>10} {:>8} {:>10}",
        "+RTT ms",
        "K=1 ms/st",
        "RTF",
        "best K",
        "ms/step",
        "RTF",
        "× in-proc"
    );
    for &d in &a.latency {
        let of_d: Vec<&LatencyRow> = rows.iter().filter(|r| r.added_round_trip_ms == d).collect();
        let one = of_d.iter().find(|r| r.window_steps == 1);
        let best = of_d
            .iter()
            .max_by(|x, y| x.real_time_factor.total_cmp(&y.real_time_factor));
        if let Some(b) = best {
            outln!(
                "  {:>8} {:>10} {:>8} {:>6} {:>10.3} {:>8.3} {:>10.2}",
                d,
                one.map(|r| format!("{:.3}", r.step_ms))
                    .unwrap_or("-".into()),
                one.map(|r| format!("{:.3}", r.real_time_factor))
                    .unwrap_or("-".into()),
                b.window_steps,
                b.step_ms,
                b.real_time_factor,
                b.rtf_ratio
            );
        }
    }
    if let Some(p) = &a.json {
        crate::print::write_json(p, &serde_json::json!({ "latency": rows }))?;
    }
    Ok(())
}

/// Arguments of the hidden `bench-echo` helper: the other end of the raw
/// Zenoh round trip.
#[derive(Args)]
pub struct EchoArgs {
    #[command(flatten)]
    pub bus: railcosim_args::BusArgs,
}

/// Echo every payload of `…/bench/ping` back on `…/bench/pong`; stop on an empty one.
pub fn echo(a: EchoArgs) -> Result<(), CliError> {
    let run_id = a.bus.run_id.clone();
    let bus = a.bus.open("bench-echo")?;
    let root = railcosim_msgs::keys::root(&run_id);
    let f = |e: railcosim_protocol::TransportError| CliError::Failed(e.into());
    let ping = bus.subscribe(&format!("{root}/bench/ping")).map_err(f)?;
    let pong = bus.publisher(&format!("{root}/bench/pong")).map_err(f)?;
    let _t = bus
        .token(&railcosim_msgs::keys::alive(&run_id, "bench-echo"))
        .map_err(f)?;
    loop {
        match ping.recv_timeout(std::time::Duration::from_secs(30)) {
            Ok(Some(s)) => {
                if s.payload.is_empty() {
                    return Ok(());
                }
                pong.put(s.payload).map_err(f)?;
            }
            _ => {
                return Err(CliError::Failed(anyhow::anyhow!(
                    "bench-echo: no ping for 30 s"
                )))
            }
        }
    }
}

/// A child process that is killed when this is dropped (an error on the way).
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Median and 90th percentile (µs) of `n` ping-pongs of `bytes` bytes with a
/// `bench-echo` child process, on loopback.
pub fn raw_round_trip(
    bytes: usize,
    n: usize,
    pin_core: Option<usize>,
) -> anyhow::Result<(f64, f64)> {
    let run_id = format!("bench-{}", std::process::id());
    let listen = vec!["tcp/127.0.0.1:0".to_string()];
    let bus = railcosim_bus::open(&railcosim_bus::BusOptions::plain(
        &run_id,
        listen.clone(),
        vec![],
        railcosim_bus::Role::Master,
    ))?;
    let ep = railcosim_bus::resolve_listening(&listen)?.remove(0);
    let root = railcosim_msgs::keys::root(&run_id);
    let ping = bus.publisher(&format!("{root}/bench/ping"))?;
    let pong = bus.subscribe(&format!("{root}/bench/pong"))?;
    let mut live = railcosim_protocol::Presence::new(&bus, &run_id)?;
    let exe = std::env::current_exe()?;
    let mut cmd = match pin_core {
        Some(c) => {
            let mut t = std::process::Command::new("taskset");
            t.arg("-c").arg(c.to_string()).arg(&exe);
            t
        }
        None => std::process::Command::new(&exe),
    };
    let mut child = KillOnDrop(
        cmd.args(["bench-echo", "--run-id", &run_id, "--connect", &ep])
            .spawn()?,
    );
    live.wait_for("bench-echo", std::time::Duration::from_secs(10))?;
    let payload = vec![0x5au8; bytes];
    let mut times = Vec::with_capacity(n);
    // Warm-up, and make sure the echo's subscription has arrived.
    let mut warm = 0;
    while warm < 50 {
        ping.put(payload.clone())?;
        if let Ok(Some(_)) = pong.recv_timeout(std::time::Duration::from_millis(200)) {
            warm += 1;
        }
    }
    for _ in 0..n {
        let t = Instant::now();
        ping.put(payload.clone())?;
        pong.recv_timeout(std::time::Duration::from_secs(5))?
            .ok_or_else(|| anyhow::anyhow!("no pong from bench-echo within 5 s"))?;
        times.push(t.elapsed().as_secs_f64() * 1e6);
    }
    ping.put(Vec::new())?;
    let _ = child.0.wait();
    times.sort_by(f64::total_cmp);
    Ok((times[n / 2], times[n * 9 / 10]))
}

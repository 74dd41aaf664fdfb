//! Process-level tests of the distributed co-simulation: real nodes, real
//! Zenoh sessions on loopback (each listener on port 0, its port read back
//! from the node), real faults, injected once the run has reached a step.

mod common;
use common::{pids_with, text, tmp, Proc};
use railcosim_protocol::Transport;

use std::path::PathBuf;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_railcosim");

fn bin(name: &str) -> PathBuf {
    PathBuf::from(BIN).parent().unwrap().join(name)
}

/// Listen on a port the kernel picks; the node prints it.
const ANY_PORT: &str = "tcp/127.0.0.1:0";

/// A one-car crossing of ~1800 steps: a few seconds.
fn short() -> Vec<String> {
    common::one_car_class6()
        .into_iter()
        .map(String::from)
        .collect()
}

/// A longer one (3 cars at 100 km/h, ~9 200 steps, ~5-10 s distributed here)
/// for the fault tests: long enough to be hit mid-run. (At 300 km/h, ~3 000
/// steps, a run ended within the 2 s a test waits once the track solve got
/// 5× faster.)
fn long() -> Vec<String> {
    [
        "--cars",
        "3",
        "--speed-kmh",
        "100",
        "--set",
        "run.approach_m=5",
        "--set",
        "run.settling_m=5",
        "--track-class",
        "6",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

/// The same flags for a vehicle node, whose `--cars` names the cars it owns:
/// the train's size is `--train-cars` there.
fn for_vehicle(flags: Vec<String>) -> Vec<String> {
    flags
        .into_iter()
        .map(|f| {
            if f == "--cars" {
                "--train-cars".into()
            } else {
                f
            }
        })
        .collect()
}

fn summary(path: &std::path::Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v["wall_time_s"] = 0.into();
    v["real_time_factor"] = 0.into();
    v
}

fn railcosim(args: &[String]) -> Output {
    common::cmd(BIN).args(args).output().unwrap()
}

fn run_summary(
    dir: &std::path::Path,
    name: &str,
    extra: &[&str],
    in_process: bool,
) -> serde_json::Value {
    let json = dir.join(format!("{name}.json"));
    let mut args: Vec<String> = vec![
        "run".into(),
        "--quiet".into(),
        "--summary-json".into(),
        json.to_string_lossy().into(),
    ];
    if in_process {
        args.push("--in-process".into());
    }
    args.extend(short());
    args.extend(extra.iter().map(|s| s.to_string()));
    let out = railcosim(&args);
    assert!(out.status.success(), "{name}: {}", text(&out.stderr));
    summary(&json)
}

fn signal(pid: u32, sig: &str) {
    Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .unwrap();
}

#[test]
fn distributed_run_equals_in_process_bit_for_bit_and_runs_do_not_interfere() {
    let dir = tmp("equal");
    let inproc = run_summary(&dir, "inproc", &[], true);
    let inproc2 = run_summary(&dir, "inproc2", &["--seed", "2"], true);
    // Two distributed runs at once, with different run ids and different seeds.
    let (a, b) = std::thread::scope(|sc| {
        let d = &dir;
        let h1 = sc.spawn(move || run_summary(d, "dist1", &["--run-id", "eq-a"], false));
        let h2 =
            sc.spawn(move || run_summary(d, "dist2", &["--run-id", "eq-b", "--seed", "2"], false));
        (h1.join().unwrap(), h2.join().unwrap())
    });
    assert_eq!(a, inproc, "distributed vs in-process");
    assert_eq!(b, inproc2, "the concurrent run with another seed");
    assert_ne!(a, b);
    // Coupling windows, for the linear car and the Berg rubber car (whose
    // windows are iterated), split over two vehicle nodes: the same bits.
    for (name, extra) in [
        ("window", &["--coupling-window", "13"][..]),
        (
            "window-rubber",
            &["--coupling-window", "13", "--suspension", "3"][..],
        ),
    ] {
        let inproc = run_summary(&dir, &format!("{name}-in"), extra, true);
        let mut split = extra.to_vec();
        split.extend(["--vehicle-nodes", "2", "--set", "train.cars=2"]);
        let mut split_in = extra.to_vec();
        split_in.extend(["--set", "train.cars=2"]);
        let d = run_summary(&dir, &format!("{name}-d"), extra, false);
        assert_eq!(d, inproc, "{name}: distributed vs in-process");
        assert_eq!(d["coupling_window_steps"], 13);
        let ds = run_summary(&dir, &format!("{name}-split"), &split, false);
        let is = run_summary(&dir, &format!("{name}-split-in"), &split_in, true);
        assert_eq!(ds, is, "{name}: split over two vehicle nodes");
    }
}

fn spawn(name: &str, args: &[String]) -> Proc {
    let mut c = Command::new(bin(name));
    c.args(args);
    Proc::spawn(c)
}

fn node_args(run_id: &str, bus: &str, endpoint: &str) -> Vec<String> {
    vec![
        "--run-id".into(),
        run_id.into(),
        bus.into(),
        endpoint.into(),
    ]
}

/// Report progress every this many steps (the event a fault test waits for).
const REPORT: &str = "500";

/// The stderr line of a step the fault tests wait for before they strike.
fn reached(l: &str) -> bool {
    l.contains(": step 1000 of")
}

#[test]
fn nodes_started_in_any_order_give_the_same_result() {
    let dir = tmp("order");
    let inproc = run_summary(&dir, "inproc", &[], true);
    let id = "order";
    let json = dir.join("master.json");
    // The vehicle and the monitor first, listening; the master last, connecting to them.
    let mut v = node_args(id, "--listen", ANY_PORT);
    v.extend(for_vehicle(short()));
    let vehicle = spawn("vehicle-node", &v);
    let mut m = node_args(id, "--listen", ANY_PORT);
    m.extend([
        "--dt".into(),
        "4e-4".into(),
        "--out".into(),
        dir.join("mon.json").to_string_lossy().into(),
    ]);
    let monitor = spawn("comfort-monitor", &m);
    let mut t = node_args(id, "--connect", &vehicle.endpoint());
    t.extend(["--connect".into(), monitor.endpoint()]);
    t.extend(short());
    t.extend([
        "--summary-json".into(),
        json.to_string_lossy().into(),
        "--wait-for".into(),
        "comfort-monitor".into(),
    ]);
    let (st, err) = spawn("track-bridge-node", &t).finish();
    assert!(st.success(), "{err}");
    assert!(vehicle.finish().0.success());
    assert!(monitor.finish().0.success());
    assert_eq!(summary(&json), inproc);
    // The monitor's indicators equal the master's, every one of every point.
    let mon: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("mon.json")).unwrap()).unwrap();
    for p in ["centre", "front", "rear"] {
        let m = mon["cars"][0][p].as_object().unwrap();
        assert_eq!(m.len(), 8, "{m:?}");
        for (k, v) in m {
            assert_eq!(*v, inproc["cars"][0][p][k], "{p}.{k}");
        }
    }
}

/// Kill (or stop) one node of a `railcosim run` once the run has reached
/// step 1000: the CLI must exit non-zero within 5 s naming the node, and
/// leave no process behind.
fn fault(node: &str, sig: &str, run_id: &str) {
    let mut args = vec![
        "run".to_string(),
        "--quiet".into(),
        "--report-every".into(),
        REPORT.into(),
        "--run-id".into(),
        run_id.into(),
    ];
    args.extend(long());
    let mut c = common::cmd(BIN);
    c.args(&args);
    let cli = Proc::spawn(c);
    cli.wait_line("step 1000", Duration::from_secs(60), reached);
    let needle = format!("{node} --run-id {run_id}");
    let pid = *pids_with(&needle)
        .first()
        .unwrap_or_else(|| panic!("{node} is not running at step 1000"));
    let killed = Instant::now();
    signal(pid, sig);
    let (status, err) = cli.finish();
    let took = killed.elapsed();
    assert!(
        !status.success(),
        "{node}: the CLI succeeded after the fault: {err}"
    );
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(took < Duration::from_secs(5), "{node} {sig}: took {took:?}");
    let named = match node {
        "vehicle-node" => err.contains("vehicle"),
        "track-bridge-node" => err.contains("track-bridge"),
        other => err.contains(other),
    };
    assert!(named, "{node}: the message does not name it: {err}");
    assert!(!err.contains("panicked"), "{err}");
    // The CLI has reaped every node it started before it exits.
    let left: Vec<u32> = pids_with(&format!("--run-id {run_id}"));
    for p in &left {
        signal(*p, "-9");
    }
    assert!(left.is_empty(), "{node}: processes left behind: {left:?}");
}

#[test]
fn killing_any_node_stops_the_run_with_its_name() {
    fault("vehicle-node", "-9", "kill-vehicle");
    fault("track-bridge-node", "-9", "kill-master");
    fault("comfort-monitor", "-9", "kill-monitor");
    fault("mcap-logger", "-9", "kill-logger");
}

#[test]
fn a_hung_vehicle_is_detected() {
    // SIGSTOP: the process lives but answers nothing; its 1 s lease expires.
    fault("vehicle-node", "-STOP", "hang-vehicle");
}

#[test]
fn a_lost_master_stops_a_standalone_vehicle() {
    let id = "lost-master";
    let mut t = node_args(id, "--listen", ANY_PORT);
    t.extend(long());
    t.extend(["--report-every".into(), REPORT.into()]);
    let mut master = spawn("track-bridge-node", &t);
    let mut v = node_args(id, "--connect", &master.endpoint());
    v.extend(for_vehicle(long()));
    let vehicle = spawn("vehicle-node", &v);
    master.wait_line("step 1000", Duration::from_secs(60), reached);
    master.child.kill().unwrap();
    master.child.wait().unwrap();
    let t0 = Instant::now();
    let (st, err) = vehicle.finish();
    assert!(t0.elapsed() < Duration::from_secs(5));
    assert_eq!(st.code(), Some(1));
    assert!(err.contains("track-bridge node lost"), "{err}");
}

fn handshake_refused(vehicle_extra: &[&str], expect: &str) {
    let id = format!("hs-{}", vehicle_extra.join("").replace(['.', '=', '-'], ""));
    let mut t = node_args(&id, "--listen", ANY_PORT);
    t.extend(short());
    // The master refuses the vehicle and waits on for the train's cars.
    t.extend(["--startup-timeout-s".into(), "3".into()]);
    let master = spawn("track-bridge-node", &t);
    let mut v = node_args(&id, "--connect", &master.endpoint());
    v.extend(for_vehicle(short()));
    v.extend(vehicle_extra.iter().map(|s| s.to_string()));
    let vehicle = spawn("vehicle-node", &v);
    let (ms, me) = master.finish();
    let (vs, ve) = vehicle.finish();
    assert_eq!(ms.code(), Some(1), "{me}");
    assert_eq!(vs.code(), Some(1), "{ve}");
    assert!(me.contains(expect), "master: {me}");
    assert!(
        ve.contains("refused by the track-bridge node") && ve.contains(expect),
        "vehicle: {ve}"
    );
}

#[test]
fn handshake_refuses_other_scenario_and_protocol() {
    handshake_refused(&["--set", "run.speed_kmh=299"], "scenario digest");
    handshake_refused(&["--announce-protocol", "99"], "protocol version 99");
}

#[test]
fn malformed_payloads_are_refused_without_a_crash() {
    let dir = tmp("malformed");
    let id = "malformed";
    let json = dir.join("master.json");
    let mut t = node_args(id, "--listen", ANY_PORT);
    t.extend(long());
    t.extend([
        "--summary-json".into(),
        json.to_string_lossy().into(),
        "--wait-for".into(),
        "comfort-monitor,mcap-logger".into(),
    ]);
    let master = spawn("track-bridge-node", &t);
    let em = master.endpoint();
    let mut v = node_args(id, "--connect", &em);
    v.extend(["--listen".into(), ANY_PORT.into()]);
    v.extend(for_vehicle(long()));
    let vehicle = spawn("vehicle-node", &v);
    let ev = vehicle.endpoint();
    let mut mo = node_args(id, "--connect", &em);
    mo.extend([
        "--listen".into(),
        ANY_PORT.into(),
        "--dt".into(),
        "4e-4".into(),
        "--out".into(),
        dir.join("mon.json").to_string_lossy().into(),
    ]);
    let monitor = spawn("comfort-monitor", &mo);
    let emo = monitor.endpoint();
    let mut lo = node_args(id, "--connect", &em);
    lo.extend([
        "--listen".into(),
        ANY_PORT.into(),
        "--out".into(),
        dir.join("log.json").to_string_lossy().into(),
    ]);
    let logger = spawn("mcap-logger", &lo);
    let elo = logger.endpoint();
    // A third party on the bus, sending garbage to all of them, and a copy
    // of every message any of them sends, on its key, right after it.
    let options = railcosim_bus::BusOptions::plain(
        id,
        vec![],
        vec![em.clone(), ev.clone(), emo.clone(), elo.clone()],
        railcosim_bus::Role::Master,
    );
    let bus = railcosim_bus::open(&options).unwrap();
    let copier_stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let copier = {
        let stop = copier_stop.clone();
        let root = railcosim_msgs::keys::root(id);
        let bus = railcosim_bus::open(&options).unwrap();
        std::thread::spawn(move || {
            use std::hash::{BuildHasher, Hasher};
            let all = bus.subscribe(&format!("{root}/**")).unwrap();
            let mut outlets: std::collections::BTreeMap<
                String,
                Box<dyn railcosim_protocol::Outlet>,
            > = Default::default();
            // Our own copies come back to us: copy each (key, bytes) once.
            let mut copied = std::collections::BTreeSet::new();
            let seed = std::hash::RandomState::new();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let Some(m) = all.recv_timeout(Duration::from_millis(50)).unwrap() else {
                    continue;
                };
                let mut h = seed.build_hasher();
                h.write(m.key.as_bytes());
                h.write(&m.payload);
                if copied.insert(h.finish()) {
                    let out = outlets
                        .entry(m.key.clone())
                        .or_insert_with(|| bus.publisher(&m.key).unwrap());
                    out.put(m.payload).unwrap();
                }
            }
            copied.len()
        })
    };
    // Every node's subscriptions are known here once its token is (each
    // declares its token after its subscriptions).
    let mut live = railcosim_protocol::Presence::new(&bus, id).unwrap();
    for n in [
        "track-bridge",
        "vehicle-cars-1-3",
        "comfort-monitor",
        "mcap-logger",
    ] {
        live.wait_for(n, Duration::from_secs(20)).unwrap();
    }
    // Wait until the run is under way (the first committed step is out).
    let steps = bus.subscribe(&railcosim_msgs::keys::steps(id)).unwrap();
    assert!(
        steps
            .recv_timeout(Duration::from_secs(20))
            .unwrap()
            .is_some(),
        "the run never started"
    );
    drop(steps);
    let keys = railcosim_msgs::keys::root(id);
    let advance = railcosim_msgs::encode(&railcosim_msgs::master_to_vehicle::Advance {
        header: railcosim_msgs::StepHeader::new(1, 1),
        steps: 1,
        contact_forces_n: vec![f64::NAN; 40],
    });
    let mut wrong_version = advance.clone();
    wrong_version[0..4].copy_from_slice(&7u32.to_le_bytes());
    let payloads: Vec<(String, Vec<u8>)> = vec![
        (
            format!("{keys}/master_to_vehicle/cars-1-3/advance"),
            vec![1, 2, 3],
        ),
        (
            format!("{keys}/master_to_vehicle/cars-1-3/advance"),
            wrong_version,
        ),
        (
            format!("{keys}/master_to_vehicle/cars-1-3/advance"),
            advance,
        ),
        (
            format!("{keys}/master_to_vehicle/cars-1-3/commit"),
            vec![0; 3],
        ),
        (
            format!("{keys}/vehicle_to_master/cars-1-3/wheels"),
            vec![1, 0, 0, 0, 9],
        ),
        (
            format!("{keys}/vehicle_to_master/cars-1-3/committed"),
            vec![],
        ),
        (format!("{keys}/to_monitor/steps"), vec![1, 0, 0, 0, 1, 2]),
        (
            format!("{keys}/master_to_logger/journal"),
            vec![3, 0, 0, 0, 7],
        ),
        (format!("{keys}/control/end"), vec![9, 9, 9]),
    ];
    for (k, p) in &payloads {
        bus.wait_subscriber(k, Duration::from_secs(10)).unwrap();
        bus.publisher(k).unwrap().put(p.clone()).unwrap();
    }
    let (ms, me) = master.finish();
    let (vs, ve) = vehicle.finish();
    let (mons, mne) = monitor.finish();
    let (logs, lge) = logger.finish();
    copier_stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let copies = copier.join().unwrap();
    assert!(copies > 1000, "the copier copied only {copies} messages");
    assert!(ms.success(), "master: {me}");
    assert!(vs.success(), "vehicle: {ve}");
    assert!(mons.success(), "monitor: {mne}");
    assert!(logs.success(), "logger: {lge}");
    assert!(
        mne.contains("refused a malformed batch of steps")
            && mne.contains("refused a malformed end"),
        "monitor: {mne}"
    );
    assert!(
        lge.contains("refused a malformed journal") && lge.contains("refused journal 2"),
        "logger: {lge}"
    );
    assert!(ve.contains("refused a malformed advance"), "vehicle: {ve}");
    assert!(me.contains("refused a malformed"), "master: {me}");
    assert!(!me.contains("panicked") && !ve.contains("panicked"));
    // The garbage changed nothing: the long run's summary equals its in-process twin.
    let mut args: Vec<String> = vec![
        "run".into(),
        "--quiet".into(),
        "--in-process".into(),
        "--summary-json".into(),
    ];
    let twin = dir.join("twin.json");
    args.push(twin.to_string_lossy().into());
    let twin_log = dir.join("twin.mcap");
    args.extend(["--out".into(), twin_log.to_string_lossy().into()]);
    args.extend(long());
    assert!(railcosim(&args).status.success());
    assert_eq!(summary(&json), summary(&twin));
    // … and so did the copies: the log holds each message once.
    let o = railcosim(&[
        "diff".into(),
        dir.join("log.json").to_string_lossy().into(),
        twin_log.to_string_lossy().into(),
    ]);
    assert!(o.status.success(), "{}{}", text(&o.stdout), text(&o.stderr));
    assert!(text(&o.stdout).contains("identical"), "{}", text(&o.stdout));
}

/// The run session as a library: the same plan's scenario, in process and
/// as nodes (the train split over two vehicle nodes), gives the same bits;
/// resumed from the distributed log's checkpoint, the same again, and the
/// log continues the first one.
#[test]
fn the_session_library_gives_the_same_bits_in_process_as_nodes_and_resumed() {
    use railcosim_launch::{supervise, Nodes, Plan, Vehicles};
    let s = railcosim_scenario::Scenario::load(
        None,
        &[
            "train.cars=2".to_string(),
            "run.approach_m=5".into(),
            "run.settling_m=5".into(),
            "run.checkpoint_every=500".into(),
        ],
    )
    .unwrap();
    let dir = tmp("session");
    let alone = supervise(&Plan::in_process(s.clone())).unwrap();
    let nodes = || Nodes {
        vehicles: Vehicles::Split(2),
        bin_dir: Some(PathBuf::from(BIN).parent().unwrap().to_path_buf()),
        ..Nodes::default()
    };
    let log = dir.join("run.mcap");
    let apart = supervise(&Plan {
        log: Some(log.clone()),
        run_id: "session-a".into(),
        ..Plan::nodes(s.clone(), nodes())
    })
    .unwrap();
    assert_eq!(apart.summary.deterministic(), alone.summary.deterministic());
    let resumed = supervise(&Plan {
        log: Some(dir.join("resumed.mcap")),
        resume: Some(log),
        run_id: "session-b".into(),
        ..Plan::nodes(s, nodes())
    })
    .unwrap();
    assert_eq!(
        resumed.summary.deterministic(),
        alone.summary.deterministic()
    );
}

//! Resume after a lost node, end to end: real runs over Zenoh, a node
//! killed with SIGKILL at a step chosen at random (waited for as the master
//! reports it, never by time), `railcosim resume` from the log the run left,
//! and the result compared with an uninterrupted run's: the summary and the
//! per-step digests of every wire message (`railcosim diff`), bit for bit.

mod common;
use common::{pids_with, text, tmp, Proc};

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

const BIN: &str = env!("CARGO_BIN_EXE_railcosim");

/// 3 cars at 100 km/h on class-6 track: ~9 200 steps, 18 checkpoints.
fn crossing() -> Vec<String> {
    let mut v = strings(&["--cars", "3", "--speed-kmh", "100"]);
    v.extend(strings(&common::SHORT_ENDS));
    v
}

/// The master reports every this many steps: the events a test strikes on.
const REPORT: u64 = 100;

fn railcosim(args: &[String]) -> Output {
    common::cmd(BIN).args(args).output().unwrap()
}

fn strings(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

fn path(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

/// The summary without its wall-clock fields and restarts: what must equal.
fn summary(p: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    let o = v.as_object_mut().unwrap();
    for k in ["wall_time_s", "real_time_factor", "restarts"] {
        o.remove(k);
    }
    v
}

/// A step at random in [lo, hi), a multiple of REPORT: printed, and taken
/// from RAILCOSIM_TEST_KILL_STEP when set (to repeat a failure).
fn random_step(lo: u64, hi: u64) -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let r = std::env::var("RAILCOSIM_TEST_KILL_STEP")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            let mut h = std::collections::hash_map::RandomState::new().build_hasher();
            h.write_u64(lo);
            let n = (hi - lo) / REPORT;
            lo + (h.finish() % n) * REPORT
        });
    eprintln!("killing at step {r} (RAILCOSIM_TEST_KILL_STEP={r} repeats it)");
    r
}

/// An uninterrupted distributed run: its log and summary.
fn reference(dir: &Path, name: &str, extra: &[&str]) -> (PathBuf, PathBuf) {
    let (log, json) = (
        dir.join(format!("{name}.mcap")),
        dir.join(format!("{name}.json")),
    );
    let mut a = strings(&["run", "--quiet", "--out"]);
    a.extend([path(&log), "--summary-json".into(), path(&json)]);
    a.extend(crossing());
    a.extend(strings(extra));
    let o = railcosim(&a);
    assert!(o.status.success(), "{name}: {}", text(&o.stderr));
    (log, json)
}

/// `railcosim run …` reporting its steps, with `run_id`.
fn start(run_id: &str, log: &Path, json: &Path, extra: &[&str]) -> Proc {
    let mut a = strings(&["run", "--quiet", "--report-every"]);
    a.extend([
        REPORT.to_string(),
        "--run-id".into(),
        run_id.into(),
        "--out".into(),
        path(log),
        "--summary-json".into(),
        path(json),
    ]);
    a.extend(crossing());
    a.extend(strings(extra));
    let mut c = common::cmd(BIN);
    c.args(&a);
    Proc::spawn(c)
}

/// SIGKILL the process of `node` in run `run_id` (the first whose command
/// line matches, plus `also` in it).
fn kill(node: &str, run_id: &str, also: &str) {
    let pids: Vec<u32> = pids_with(&format!("{node} --run-id {run_id}"))
        .into_iter()
        .filter(|p| {
            std::fs::read(format!("/proc/{p}/cmdline"))
                .map(|c| {
                    String::from_utf8_lossy(&c)
                        .replace('\0', " ")
                        .contains(also)
                })
                .unwrap_or(false)
        })
        .collect();
    let pid = *pids
        .first()
        .unwrap_or_else(|| panic!("{node} ({also}) of {run_id} is not running"));
    Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap();
}

fn step_line(step: u64) -> impl Fn(&str) -> bool {
    let want = format!("track-bridge-node: step {step} of");
    move |l: &str| l.contains(&want)
}

fn assert_identical(a: &Path, b: &Path) {
    let o = railcosim(&["diff".into(), path(a), path(b)]);
    assert!(
        o.status.success(),
        "{} vs {}: {}{}",
        a.display(),
        b.display(),
        text(&o.stdout),
        text(&o.stderr)
    );
    assert!(
        text(&o.stdout).starts_with("identical"),
        "{}",
        text(&o.stdout)
    );
}

/// Kill `node` at a random step, resume from the log the run left, compare.
/// `extra` goes to the run and the resume, `scenario` (scenario flags) to
/// the run alone: a resume runs the log's scenario.
fn kill_and_resume(
    dir: &Path,
    node: &str,
    also: &str,
    extra: &[&str],
    scenario: &[&str],
    reference: &(PathBuf, PathBuf),
) {
    let tag = format!("{node}{}", also.replace(' ', ""));
    let run_id = format!("resume-{}", tag.replace(['-', '_'], ""));
    let (log, json) = (
        dir.join(format!("{tag}.mcap")),
        dir.join(format!("{tag}.json")),
    );
    let run: Vec<&str> = extra.iter().chain(scenario).copied().collect();
    let cli = start(&run_id, &log, &json, &run);
    let at = random_step(1000, 8000);
    cli.wait_line(
        &format!("step {at}"),
        Duration::from_secs(120),
        step_line(at),
    );
    kill(node, &run_id, also);
    let (st, err) = cli.finish();
    assert_eq!(st.code(), Some(1), "{tag}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    // The log the lost run left: every step up to about the kill.
    let inspect = text(&railcosim(&["inspect".into(), path(&log)]).stdout);
    assert!(inspect.contains("checkpoints: "), "{tag}: {inspect}");
    let (resumed, rjson) = (
        dir.join(format!("{tag}-resumed.mcap")),
        dir.join(format!("{tag}-resumed.json")),
    );
    let mut a = strings(&["resume", "--quiet"]);
    a.extend([
        path(&log),
        "--out".into(),
        path(&resumed),
        "--summary-json".into(),
        path(&rjson),
    ]);
    a.extend(strings(extra));
    let o = railcosim(&a);
    assert!(o.status.success(), "{tag}: resume: {}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("track-bridge-node: resumed at step "),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(summary(&rjson), summary(&reference.1), "{tag}");
    assert_identical(&reference.0, &resumed);
    let inspect = text(&railcosim(&["inspect".into(), path(&resumed)]).stdout);
    assert!(
        inspect.contains(": complete") && inspect.contains("resumed: continues "),
        "{inspect}"
    );
    // The continuation needs the log it continues, and says so.
    let away = dir.join(format!("{tag}.moved"));
    std::fs::rename(&log, &away).unwrap();
    let o = railcosim(&["diff".into(), path(&reference.0), path(&resumed)]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains(&format!(
            "continues {}",
            path(
                &std::fs::canonicalize(dir)
                    .unwrap()
                    .join(format!("{tag}.mcap"))
            )
        )),
        "{}",
        text(&o.stderr)
    );
    std::fs::rename(&away, &log).unwrap();
}

#[test]
fn a_run_that_lost_any_node_resumes_to_the_uninterrupted_bits() {
    let dir = tmp("resume-kill");
    let whole = reference(&dir, "whole", &[]);
    for node in [
        "vehicle-node",
        "track-bridge-node",
        "comfort-monitor",
        "mcap-logger",
    ] {
        kill_and_resume(&dir, node, "", &[], &[], &whole);
    }
    // A train split over two vehicle processes; one of them is lost.
    let split = reference(&dir, "split", &["--vehicle-nodes", "2"]);
    kill_and_resume(
        &dir,
        "vehicle-node",
        "--cars 3-3",
        &["--vehicle-nodes", "2"],
        &[],
        &split,
    );
}

/// The nonlinear track keeps a step's matrix for later steps
/// (contact_cubic.rs): a run that lost its track node resumes to the same
/// bits with checkpoints every 250 steps, not a multiple of the four a
/// matrix serves.
#[test]
fn a_nonlinear_track_that_lost_its_node_resumes_to_the_uninterrupted_bits() {
    let dir = tmp("resume-nonlinear");
    let nl = [
        "--track-model",
        "nonlinear",
        "--set",
        "run.checkpoint_every=250",
    ];
    let whole = reference(&dir, "whole", &nl);
    kill_and_resume(&dir, "track-bridge-node", "", &[], &nl, &whole);
}

#[test]
fn restart_survives_two_kills_of_the_vehicle_with_the_same_bits() {
    let dir = tmp("resume-restart");
    let whole = reference(&dir, "whole", &[]);
    let (log, json) = (dir.join("r.mcap"), dir.join("r.json"));
    let cli = start("restart-twice", &log, &json, &["--restart", "2"]);
    let first = random_step(1000, 4000);
    cli.wait_line("the first step", Duration::from_secs(120), step_line(first));
    kill("vehicle-node", "restart-twice", "");
    cli.wait_line("the resume", Duration::from_secs(60), |l| {
        l.contains("track-bridge-node: resumed at step")
    });
    let second = random_step(5000, 8000);
    cli.wait_line(
        "the second step",
        Duration::from_secs(120),
        step_line(second),
    );
    kill("vehicle-node", "restart-twice", "");
    let (st, err, out) = cli.finish_with_stdout();
    assert!(st.success(), "{err}");
    assert!(out.contains("restart 2: "), "{out}");
    assert_eq!(summary(&json), summary(&whole.1));
    assert_identical(&whole.0, &log);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let r = v["restarts"].as_array().unwrap();
    assert_eq!(r.len(), 2, "{v}");
    for (x, at) in r.iter().zip([first, second]) {
        let from = x["resumed_from_step"].as_u64().unwrap();
        let reached = x["reached_step"].as_u64().unwrap();
        // The latest checkpoint (every 500 steps) the lost log holds: at most
        // a checkpoint and a journal batch (64 steps) before the step it reached.
        assert!(
            from % 500 == 0 && from <= reached && reached - from < 564,
            "{x}"
        );
        assert!(reached >= at - REPORT, "{x} (killed after step {at})");
        assert!(x["cause"].as_str().unwrap().contains("vehicle"), "{x}");
        assert!(Path::new(x["lost_log"].as_str().unwrap()).exists(), "{x}");
    }
}

fn node(name: &str, args: &[String]) -> Proc {
    let mut c = Command::new(PathBuf::from(BIN).parent().unwrap().join(name));
    c.args(args);
    Proc::spawn(c)
}

/// The Python example vehicle (eclipse-zenoh from PyPI) on run `run_id`.
fn python_vehicle(run_id: &str, endpoint: &str) -> Proc {
    let mut c = Command::new(common::python());
    c.arg(common::repo().join("examples/python-vehicle/railcosim_vehicle.py"))
        .args(["--run-id", run_id, "--connect", endpoint]);
    Proc::spawn(c)
}

#[test]
fn a_python_vehicle_killed_mid_run_rejoins_with_the_same_bits() {
    let dir = tmp("resume-rejoin");
    let mut flags = strings(&[
        "--vehicle",
        "sprung-mass",
        "--cars",
        "2",
        "--speed-kmh",
        "150",
    ]);
    flags.extend(strings(&common::SHORT_ENDS));
    // Uninterrupted, through railcosim run.
    let script = common::repo().join("examples/python-vehicle/railcosim_vehicle.py");
    let (whole_log, whole_json) = (dir.join("whole.mcap"), dir.join("whole.json"));
    let mut a = strings(&["run", "--quiet", "--out"]);
    a.extend([
        path(&whole_log),
        "--summary-json".into(),
        path(&whole_json),
        "--vehicle-cmd".into(),
        format!(
            "{} {} --run-id {{run_id}} --zenoh-config {{zenoh_config}}",
            common::python(),
            script.display()
        ),
    ]);
    a.extend(flags.clone());
    let o = railcosim(&a);
    assert!(o.status.success(), "{}", text(&o.stderr));
    // By hand, the master waiting for a lost vehicle to rejoin.
    let id = "rejoin-py";
    let (log, json) = (dir.join("rejoin.mcap"), dir.join("rejoin.json"));
    let mut m = strings(&["--run-id", id, "--listen", "tcp/127.0.0.1:0"]);
    m.extend(flags.clone());
    m.extend([
        "--wait-for".into(),
        "comfort-monitor,mcap-logger".into(),
        "--rejoin-timeout-s".into(),
        "60".into(),
        "--report-every".into(),
        REPORT.to_string(),
        "--summary-json".into(),
        path(&json),
    ]);
    let master = node("track-bridge-node", &m);
    let ep = master.endpoint();
    let monitor = node(
        "comfort-monitor",
        &strings(&["--run-id", id, "--connect", &ep, "--dt", "4e-4"]),
    );
    let logger = node(
        "mcap-logger",
        &[
            strings(&["--run-id", id, "--connect", &ep, "--out"]),
            vec![path(&log)],
        ]
        .concat(),
    );
    let first = python_vehicle(id, &ep);
    let at = random_step(1000, 4500);
    master.wait_line(
        &format!("step {at}"),
        Duration::from_secs(120),
        step_line(at),
    );
    drop(first); // SIGKILL (Proc's drop)
    master.wait_line("the loss", Duration::from_secs(30), |l| {
        l.contains("waiting up to 60 s for a vehicle to rejoin")
    });
    let second = python_vehicle(id, &ep);
    master.wait_line("the rejoin", Duration::from_secs(60), |l| {
        l.contains("track-bridge-node: rejoined at step ")
    });
    let (st, err) = master.finish();
    assert!(st.success(), "{err}");
    for p in [second, monitor, logger] {
        let (st, e) = p.finish();
        assert!(st.success(), "{e}");
    }
    assert_eq!(summary(&json), summary(&whole_json));
    assert_identical(&whole_log, &log);
}

//! External and split vehicles: a Python model (eclipse-zenoh from PyPI,
//! written from docs/protocol.md), the Rust template of examples/, the
//! built-in train split over several vehicle processes, and models that
//! answer wrongly. Real nodes, real Zenoh sessions on loopback.

mod common;
use common::{python, repo, text, tmp};

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_railcosim");

/// The Python vehicle as a `--vehicle-cmd`, with extra flags.
fn python_vehicle(extra: &str) -> String {
    let script = repo().join("examples/python-vehicle/railcosim_vehicle.py");
    format!(
        "{} {} --run-id {{run_id}} --zenoh-config {{zenoh_config}} {extra}",
        python(),
        script.display()
    )
}

fn run(args: &[&str]) -> Output {
    common::cmd(BIN).args(args).output().unwrap()
}

fn flags(s: &str) -> Vec<String> {
    s.split_whitespace().map(String::from).collect()
}

/// Run and return the summary without its wall-clock fields.
fn summary_of(dir: &Path, name: &str, args: &[String]) -> serde_json::Value {
    let json = dir.join(format!("{name}.json"));
    let mut a: Vec<String> = vec![
        "run".into(),
        "--quiet".into(),
        "--summary-json".into(),
        json.to_string_lossy().into(),
    ];
    a.extend(args.iter().cloned());
    let refs: Vec<&str> = a.iter().map(|s| s.as_str()).collect();
    let out = run(&refs);
    assert!(out.status.success(), "{name}: {}", text(&out.stderr));
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    v["wall_time_s"] = 0.into();
    v["real_time_factor"] = 0.into();
    v
}

fn python_has_zenoh() {
    let ok = Command::new(python())
        .args(["-c", "import zenoh"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(
        ok,
        "{} cannot import zenoh: `pip install eclipse-zenoh` (launch-scripts/test.sh does)",
        python()
    );
}

fn csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let t = std::fs::read_to_string(path).unwrap();
    let mut lines = t.lines();
    let head = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    (head, rows)
}

/// The Python sprung-mass model against the built-in one, both distributed,
/// every step written (history_every = 1). They are not bit-identical: the
/// Python code inverts the 2×2 effective matrix in closed form where nalgebra
/// factorises it with LU, so results differ by rounding (~1e-16 per step).
/// The coupling tolerance is 1e-12 so that this rounding cannot change the
/// converged answer by more than ~1e-12 either (at the default 1e-7 a
/// rounding-level difference may decide one iteration more or less, which
/// moves the answer by up to the tolerance). Each signal is compared relative
/// to its own peak over the run, since a pointwise relative error is
/// undefined where the signal crosses zero.
#[test]
fn python_vehicle_matches_the_builtin_sprung_mass() {
    python_has_zenoh();
    let dir = tmp("python");
    let common = flags(
        "--vehicle sprung-mass --cars 2 --set run.approach_m=5 --set run.settling_m=5 \
         --track-class 6 --set output.history_every=1 --set coupling.tolerance=1e-12 \
         --set coupling.max_iterations=30",
    );
    let (rs, py) = (dir.join("rs"), dir.join("py"));
    let mut a = common.clone();
    a.extend(["--csv".into(), rs.to_string_lossy().into()]);
    let s_rs = summary_of(&dir, "rs", &a);
    let mut b = common.clone();
    b.extend([
        "--csv".into(),
        py.to_string_lossy().into(),
        "--vehicle-cmd".into(),
        python_vehicle(""),
    ]);
    let s_py = summary_of(&dir, "py", &b);
    assert_eq!(s_py["vehicle"], "python sprung-mass");
    // It offers an exact response (one exchange per step, the first of each
    // checkpointed segment of 500 steps serving two: the master's
    // lookahead), and speaks windows.
    let steps = s_py["steps"].as_f64().unwrap();
    let segments = (steps / 500.0).ceil();
    assert_eq!(s_py["round_trips_per_step"], (steps - segments) / steps);
    let mut w = common.clone();
    w.extend(["--coupling-window".into(), "9".into()]);
    let w_rs = summary_of(&dir, "rs-window", &w);
    w.extend(["--vehicle-cmd".into(), python_vehicle("")]);
    let w_py = summary_of(&dir, "py-window", &w);
    assert_eq!(w_py["round_trips_per_step"], w_rs["round_trips_per_step"]);
    assert!(w_py["round_trips_per_step"].as_f64().unwrap() < 0.12);
    for key in [
        "sperling_wz",
        "max_acc_ms2",
        "bridge_midspan_max_deflection_m",
    ] {
        let (a, b) = (w_rs[key].as_f64().unwrap(), w_py[key].as_f64().unwrap());
        assert!((a - b).abs() <= 1e-9 * a.abs(), "window, {key}: {a} vs {b}");
    }
    assert_eq!(s_rs["steps"], s_py["steps"]);
    for file in ["bridge.csv", "cars.csv"] {
        let (head, x) = csv(&rs.join(file));
        let (head2, y) = csv(&py.join(file));
        assert_eq!(head, head2);
        assert_eq!(x.len(), y.len(), "{file}: every step is there");
        assert_eq!(x.len() as u64, s_rs["steps"].as_u64().unwrap());
        for c in 1..head.len() {
            let peak = x.iter().map(|r| r[c].abs()).fold(0.0, f64::max);
            assert!(peak > 0.0, "{file} {} is all zero", head[c]);
            for (i, (p, q)) in x.iter().zip(&y).enumerate() {
                assert_eq!(p[0], q[0], "same time");
                let rel = (p[c] - q[c]).abs() / peak;
                assert!(
                    rel <= 1e-9,
                    "{file} {} step {}: {} vs {} ({rel:.1e} of the peak)",
                    head[c],
                    i + 1,
                    p[c],
                    q[c]
                );
            }
        }
    }
}

/// A 10-car SKS300 train (shortened: 400 km/h, dt 0.5 ms) in one, two and ten
/// vehicle processes: the cars are independent and each is integrated by the
/// same code in any split, and the master collects the wheels in train
/// order, so the summary is the same bits.
#[test]
fn the_train_split_over_processes_gives_the_same_bits() {
    let dir = tmp("split");
    let s = flags(
        "--cars 10 --speed-kmh 400 --dt 5e-4 --set run.approach_m=5 --set run.settling_m=5 \
         --track-class 6",
    );
    let one = summary_of(&dir, "one", &s);
    for n in ["2", "10"] {
        let mut a = s.clone();
        a.extend(["--vehicle-nodes".into(), n.into()]);
        let split = summary_of(&dir, &format!("split{n}"), &a);
        assert_eq!(split, one, "split over {n} vehicle nodes");
    }
    assert_eq!(one["vehicle"], "vehicle sks300");
    assert_eq!(one["cars"].as_array().unwrap().len(), 10);
}

/// Mixed models in one train: the built-in SKS300 for car 1 and the Python
/// sprung-mass model for car 2, each in its own process. The summary names
/// both models and has indicators for both cars.
#[test]
fn a_train_can_mix_builtin_and_external_cars() {
    python_has_zenoh();
    let dir = tmp("mixed");
    let mut a = flags("--cars 2 --set run.approach_m=5 --set run.settling_m=5 --track-class 6");
    a.extend([
        "--vehicle-cmd".into(),
        format!(
            "{} --run-id {{run_id}} --zenoh-config {{zenoh_config}} --scenario {{scenario}} --cars 1-1",
            PathBuf::from(BIN)
                .parent()
                .unwrap()
                .join("vehicle-node")
                .display()
        ),
        "--vehicle-cmd".into(),
        python_vehicle("--cars 2-2"),
    ]);
    let mixed = summary_of(&dir, "mixed", &a);
    assert_eq!(mixed["vehicle"], "vehicle sks300 + python sprung-mass");
    let cars = mixed["cars"].as_array().unwrap();
    assert_eq!(cars.len(), 2);
    for c in cars {
        assert!(c["centre"]["sperling_wz"].as_f64().unwrap() > 0.0);
    }
    // The same mixed train with coupling windows: one exchange per window
    // (both offer exact responses), the answer within the tolerance.
    a.extend(["--coupling-window".into(), "8".into()]);
    let windowed = summary_of(&dir, "mixed-window", &a);
    // (The first of each checkpointed segment, 500 steps = 63 windows of 8
    // rounded up, serves two windows: the lookahead starts again there.)
    let steps = mixed["steps"].as_f64().unwrap();
    let segments = (steps / 504.0).ceil();
    assert_eq!(
        windowed["round_trips_per_step"].as_f64().unwrap(),
        ((steps / 8.0).ceil() - segments) / steps
    );
    for key in [
        "sperling_wz",
        "max_acc_ms2",
        "bridge_midspan_max_deflection_m",
    ] {
        let (x, y) = (
            mixed[key].as_f64().unwrap(),
            windowed[key].as_f64().unwrap(),
        );
        assert!((x - y).abs() <= 1e-6 * x.abs(), "{key}: {x} vs {y}");
    }
}

/// examples/rust-vehicle (depends on msgs and bus only) is the moving-force
/// model: the same bits as the built-in one.
#[test]
fn the_rust_template_equals_the_builtin_moving_force() {
    // `cargo test --workspace` builds it (its package has an integration
    // test); run alone, this test builds that one package.
    let exe = PathBuf::from(BIN).parent().unwrap().join("rust-vehicle");
    if !exe.exists() {
        let built = std::process::Command::new(env!("CARGO"))
            .args(["build", "--release", "-p", "railcosim-example-rust-vehicle"])
            .arg("--manifest-path")
            .arg(repo().join("Cargo.toml"))
            .status()
            .unwrap();
        assert!(built.success(), "building examples/rust-vehicle failed");
    }
    assert!(exe.exists(), "{} not built", exe.display());
    let dir = tmp("template");
    let s = flags(
        "--vehicle moving-force --cars 2 --set run.approach_m=5 --set run.settling_m=5 \
         --track-class 6",
    );
    let builtin = summary_of(&dir, "builtin", &s);
    let mut a = s.clone();
    a.extend([
        "--vehicle-cmd".into(),
        format!(
            "{} --run-id {{run_id}} --zenoh-config {{zenoh_config}}",
            exe.display()
        ),
    ]);
    let mut template = summary_of(&dir, "template", &a);
    assert_eq!(template["vehicle"], "vehicle moving-force (rust template)");
    template["vehicle"] = builtin["vehicle"].clone();
    assert_eq!(template, builtin);
}

/// An external model that answers wrongly: the run stops (exit 1) with a
/// message naming the participant and the fault, and no process is left.
fn wrong_model(fault: &str, expect: &[&str]) {
    let out = run(&[
        "run",
        "--quiet",
        "--vehicle",
        "sprung-mass",
        "--cars",
        "2",
        "--set",
        "run.approach_m=5",
        "--set",
        "run.settling_m=5",
        "--vehicle-cmd",
        &python_vehicle(&format!("--fault {fault} --fault-step 20")),
    ]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{fault}: {err}");
    for e in expect {
        assert!(err.contains(e), "{fault}: no `{e}` in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_wrong_external_model_is_named_with_its_fault() {
    python_has_zenoh();
    let who = "vehicle python sprung-mass, cars 1-2";
    // The fault starts at step 20; the master asks for two steps at a time
    // (its lookahead), so the answer that holds step 20 is the one for 19-20.
    wrong_model(
        "wrong-wheel-count",
        &[
            who,
            "answered step 19, iteration 1 wrongly",
            "wheels has 15 entries for 2 steps",
        ],
    );
    wrong_model(
        "nan",
        &[
            who,
            "answered step 19, iteration 1 wrongly",
            "assumed_force_n is not finite",
        ],
    );
    wrong_model("silent", &[who, "no answer to step 19, iteration 1"]);
    wrong_model(
        "protocol",
        &[
            "vehicle node cars-1-2",
            "protocol version 99; the track-bridge node speaks protocol 3 only",
        ],
    );
}

/// The handshake: overlapping cars are refused; cars nobody owns are named.
#[test]
fn the_handshake_checks_the_cars_cover_the_train_once() {
    let node = PathBuf::from(BIN).parent().unwrap().join("vehicle-node");
    let v = |cars: &str| {
        format!(
            "{} --run-id {{run_id}} --zenoh-config {{zenoh_config}} --scenario {{scenario}} --cars {cars}",
            node.display()
        )
    };
    let base = ["run", "--quiet", "--cars", "3", "--set", "run.approach_m=5"];
    let mut a: Vec<String> = base.iter().map(|s| s.to_string()).collect();
    a.extend([
        "--vehicle-cmd".into(),
        v("1-2"),
        "--vehicle-cmd".into(),
        v("2-3"),
    ]);
    let refs: Vec<&str> = a.iter().map(|s| s.as_str()).collect();
    let out = run(&refs);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("overlap"), "{err}");
    assert!(err.contains("each car must be owned once"), "{err}");

    // Car 2 of a 2-car train has no vehicle: the master names it and stops.
    let dir = PathBuf::from(BIN).parent().unwrap().to_path_buf();
    let mut mc = Command::new(dir.join("track-bridge-node"));
    mc.args([
        "--run-id",
        "gap",
        "--listen",
        "tcp/127.0.0.1:0",
        "--startup-timeout-s",
        "3",
    ])
    .args(["--cars", "2", "--set", "run.approach_m=5"]);
    let master = common::Proc::spawn(mc);
    let mut vc = Command::new(dir.join("vehicle-node"));
    vc.args([
        "--run-id",
        "gap",
        "--connect",
        &master.endpoint(),
        "--cars",
        "1-1",
    ])
    .args(["--train-cars", "2", "--set", "run.approach_m=5"]);
    let vehicle = common::Proc::spawn(vc);
    let (ms, me) = master.finish();
    let (vs, _) = vehicle.finish();
    assert_eq!(ms.code(), Some(1), "{me}");
    assert!(
        me.contains("vehicle nodes for cars 2 of the 2-car train"),
        "{me}"
    );
    assert_eq!(vs.code(), Some(1), "the vehicle hears the end");
}

//! Coupling windows hold on every train (issue 34): the default 10-car
//! train and the paper's other configurations at K ∈ {1, 2, 5, 10, 20, 50},
//! in process and distributed (real nodes on loopback), each against the
//! in-process K = 1 run of its configuration, and the full default crossing
//! at K = 50 both ways.
//!
//! The bar is issue 13's: W_z, the maximum car-body acceleration and the
//! bridge's midspan deflection and acceleration within 1e-6 relative. An
//! exact vehicle's windows change nothing but rounding (~1e-12 measured,
//! docs/model.md "Coupling"); a Berg rubber car's windows are iterated to
//! the coupling tolerance (1e-7 on the forces), which moves the indicators
//! by well under 1e-6.

mod common;
use common::{cmd, text, tmp};

const BIN: &str = env!("CARGO_BIN_EXE_railcosim");

/// The windows of the matrix.
const WINDOWS: [usize; 6] = [1, 2, 5, 10, 20, 50];

/// The first 600 steps of the default crossing with the front axle starting
/// at the bridge entrance: 20 m in, the leading car's wheelsets on the
/// bridge and the deck moving.
const START: [&str; 4] = [
    "--set",
    "run.approach_m=0",
    "--set",
    "run.stop_after_steps=600",
];

/// The indicators a window must not change.
const KEYS: [&str; 4] = [
    "sperling_wz",
    "max_acc_ms2",
    "bridge_midspan_max_deflection_m",
    "bridge_midspan_max_acc_ms2",
];

/// One run's summary (the process must succeed).
fn summary(name: &str, args: &[&str]) -> serde_json::Value {
    let dir = tmp(name);
    let json = dir.join("summary.json");
    let out = cmd(BIN)
        .args(["run", "--no-log", "--quiet", "--summary-json"])
        .arg(&json)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{name} {args:?}: {}",
        text(&out.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    s
}

/// The largest relative difference of the indicators between two runs.
fn worst(a: &serde_json::Value, b: &serde_json::Value) -> (f64, &'static str) {
    let mut w = (0.0, "");
    for k in KEYS {
        let (x, y) = (a[k].as_f64().unwrap(), b[k].as_f64().unwrap());
        assert!(y.abs() > 0.0, "{k} is 0: nothing is compared");
        let d = (x - y).abs() / y.abs();
        if d > w.0 || d.is_nan() {
            w = (d, k);
        }
    }
    w
}

/// Every window of the matrix for one configuration, in process and
/// distributed, against its in-process K = 1 run. `split`: the train on
/// three vehicle nodes (distributed only).
fn matrix(name: &str, config: &[&str], split: bool) {
    let base: Vec<&str> = START.iter().chain(config).copied().collect();
    let reference = summary(
        &format!("{name}-ref"),
        &[&base[..], &["--in-process"]].concat(),
    );
    assert_eq!(reference["steps"], 600, "{name}");
    for k in WINDOWS {
        let ks = k.to_string();
        let mut modes: Vec<(&str, Vec<&str>)> = Vec::new();
        if !split {
            modes.push(("in-process", vec!["--in-process"]));
        }
        modes.push((
            "distributed",
            if split {
                vec!["--vehicle-nodes", "3"]
            } else {
                vec![]
            },
        ));
        for (mode, extra) in modes {
            let args = [&base[..], &["--coupling-window", &ks], &extra[..]].concat();
            let s = summary(&format!("{name}-{k}-{mode}"), &args);
            assert_eq!(s["steps"], 600, "{name}, K = {k}, {mode}");
            assert_eq!(s["coupling_window_steps"], k, "{name}, K = {k}, {mode}");
            let (d, key) = worst(&s, &reference);
            assert!(
                d <= 1e-6,
                "{name}, K = {k}, {mode}: {key} differs from K = 1 by {d:e} relative"
            );
        }
    }
}

#[test]
fn windows_hold_on_the_default_train() {
    matrix("default", &[], false);
}

#[test]
fn windows_hold_on_the_nonlinear_track() {
    matrix("nonlinear", &["--track-model", "nonlinear"], false);
}

#[test]
fn windows_hold_on_the_elastic_bridge() {
    matrix(
        "elastic",
        &["--bridge", "elastic", "--support-ratio", "1"],
        false,
    );
}

#[test]
fn windows_hold_on_the_rubber_secondary_suspension() {
    matrix("type2", &["--suspension", "2"], false);
}

#[test]
fn windows_hold_on_the_rubber_primary_suspension() {
    matrix("type3", &["--suspension", "3"], false);
}

#[test]
fn windows_hold_on_the_train_split_over_three_nodes() {
    matrix("split", &[], true);
}

/// The whole default crossing at K = 50, in process and distributed (the
/// distributed run with the lookahead across a link: every answer checked
/// against the response), against per-step coupling.
#[test]
fn the_full_default_crossing_holds_at_k_50() {
    let one = summary("full-1", &["--in-process"]);
    for (mode, extra) in [("in-process", &["--in-process"][..]), ("distributed", &[])] {
        let s = summary(
            &format!("full-50-{mode}"),
            &[&["--coupling-window", "50"][..], extra].concat(),
        );
        assert_eq!(s["steps"], one["steps"], "{mode}");
        let (d, key) = worst(&s, &one);
        assert!(d <= 1e-6, "K = 50, {mode}: {key} differs by {d:e}");
    }
}

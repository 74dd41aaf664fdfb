//! Process-level tests of the `railcosim` binary: exit codes, error
//! messages, JSON and CSV outputs, plots, determinism across processes.

mod common;
use common::{text, tmp};

use std::path::PathBuf;
use std::process::Output;

fn railcosim(args: &[&str]) -> Output {
    common::cmd(env!("CARGO_BIN_EXE_railcosim"))
        .args(args)
        .output()
        .expect("railcosim runs")
}

/// Bad input: exit code 2, the cause named, no panic.
fn assert_refused(out: &Output, needle: &str) {
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains(needle), "expected `{needle}` in: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn validate_scenario_accepts_the_default_and_refuses_bad_values() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/default.toml");
    let out = railcosim(&["validate-scenario", root.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("valid"));

    let dir = tmp("validate");
    let bad = dir.join("bad.toml");
    let s = std::fs::read_to_string(&root)
        .unwrap()
        .replace("body_mass_kg = 41750.0", "body_mass_kg = -41750.0");
    std::fs::write(&bad, s).unwrap();
    assert_refused(
        &railcosim(&["validate-scenario", bad.to_str().unwrap()]),
        "train.car.body_mass_kg = -41750",
    );
    assert_refused(
        &railcosim(&["validate-scenario", "/nonexistent/scenario.toml"]),
        "cannot read scenario file",
    );
}

#[test]
fn run_refuses_bad_input_with_exit_code_2() {
    assert_refused(
        &railcosim(&["run", "--set", "train.cars=0"]),
        "train.cars = 0",
    );
    assert_refused(
        &railcosim(&["run", "--track-class", "7"]),
        "track.irregularity = \"7\": unknown variant `7`",
    );
    // Refusals that used to name nothing (issue 14): serde's type errors,
    // a NaN flag, a negative number taken for a flag.
    assert_refused(
        &railcosim(&["run", "--set", "train.cars=-1"]),
        "train.cars = -1: invalid value",
    );
    assert_refused(
        &railcosim(&["run", "--bridge", "foo"]),
        "bridge.support = \"foo\": unknown variant",
    );
    assert_refused(&railcosim(&["run", "--dt", "nan"]), "run.dt_s = NaN");
    // Bounded work: refused before anything is built, the limit named.
    assert_refused(
        &railcosim(&["run", "--set", "track.psd.sample_spacing_m=1e-7"]),
        "--max-memory-gb",
    );
    assert_refused(
        &railcosim(&["run", "--cars", "1", "--max-steps", "100"]),
        "at most 100 steps (--max-steps raises it)",
    );
    assert_refused(
        &railcosim(&["run", "--speed-kmh", "-5"]),
        "run.speed_kmh = -5",
    );
    assert_refused(
        &railcosim(&["run", "--dt", "0.01"]),
        "too large for the wheel-rail contact dynamics",
    );
    assert_refused(
        &railcosim(&["run", "--set", "bridge.length_m=nan"]),
        "bridge.length_m = NaN",
    );
    assert_refused(
        &railcosim(&["run", "--set", "no.such.field=1"]),
        "`no` is not a section",
    );
    assert_eq!(railcosim(&["run", "--no-such-flag"]).status.code(), Some(2));
    assert_refused(
        &railcosim(&["run", "--coupling-window", "0"]),
        "coupling.window_steps = 0: allowed 1 to 1000",
    );
    assert_refused(
        &railcosim(&["run", "--quiet", "--no-log", "--link-delay-ms=-5"]),
        "--link-delay-ms -5: an added round trip is 0 to 60000 ms",
    );
    assert_refused(
        &railcosim(&["bench", "--latency", "nan"]),
        "--latency NaN: a round trip is a finite number of ms",
    );
}

#[test]
fn modes_json_lists_vehicle_and_bridge() {
    let out = railcosim(&["modes", "--json"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let veh = v["vehicle"].as_array().unwrap();
    let br = v["bridge"].as_array().unwrap();
    assert_eq!(veh.len(), 10);
    assert!((veh[0]["freq_hz"].as_f64().unwrap() - 0.72).abs() < 0.01);
    assert!(veh[0]["description"]
        .as_str()
        .unwrap()
        .contains("car-body bounce"));
    assert!((br[0]["freq_hz"].as_f64().unwrap() - 4.70).abs() < 0.01);
    // The elastic bridge lists two more (rigid-body) modes.
    let out = railcosim(&["modes", "--json", "--support-ratio", "1"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["bridge"].as_array().unwrap().len(), br.len() + 2);
}

#[test]
fn rubber_writes_loops_as_csv_and_plots() {
    let dir = tmp("rubber");
    let out = railcosim(&["rubber", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("calibrated: k_e ="), "{stdout}");
    let csv = std::fs::read_to_string(dir.join("rubber_loops.csv")).unwrap();
    assert!(csv.starts_with("suspension,frequency_hz,amplitude_m,displacement_m,force_n"));
    assert!(csv.lines().count() > 1000);
    for which in ["secondary", "primary"] {
        let png = std::fs::read(dir.join(format!("rubber_loops_{which}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let svg = std::fs::read_to_string(dir.join(format!("rubber_loops_{which}.svg"))).unwrap();
        assert!(svg.contains("<svg") && svg.contains("displacement (mm)"));
    }
}

#[test]
fn run_writes_summary_json_and_histories_deterministically() {
    let dir = tmp("run");
    let mut summaries = Vec::new();
    for i in 0..2 {
        let json = dir.join(format!("summary{i}.json"));
        let csv = dir.join(format!("csv{i}"));
        let mut args = vec![
            "run",
            "--in-process",
            "--quiet",
            "--summary-json",
            json.to_str().unwrap(),
            "--csv",
            csv.to_str().unwrap(),
        ];
        args.extend(common::one_car_class6());
        let out = railcosim(&args);
        assert!(out.status.success(), "{}", text(&out.stderr));
        assert!(text(&out.stdout).contains("train worst"));
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        for key in [
            "max_acc_ms2",
            "sperling_wz",
            "dominant_freq_hz",
            "cars",
            "bridge_midspan_max_deflection_m",
            "bridge_midspan_max_acc_ms2",
            "contact_losses",
            "coupling_iterations_mean",
            "coupling_iterations_max",
            "coupling_residual_max",
            "steps",
            "dt_s",
            "sim_time_s",
            "wall_time_s",
            "real_time_factor",
            "scenario_digest",
        ] {
            assert!(!v[key].is_null(), "summary lacks {key}");
        }
        let car = &v["cars"][0];
        for p in ["centre", "front", "rear"] {
            for k in ["max_acc_ms2", "sperling_wz", "dominant_freq_hz"] {
                assert!(car[p][k].is_number(), "cars[0].{p}.{k}");
            }
        }
        let head = |f: &str| {
            std::fs::read_to_string(csv.join(f))
                .unwrap()
                .lines()
                .next()
                .unwrap()
                .to_string()
        };
        assert_eq!(
            head("bridge.csv"),
            "t_s,midspan_deflection_m,midspan_acc_ms2"
        );
        assert_eq!(
            head("cars.csv"),
            "t_s,car1_centre_acc_ms2,car1_front_acc_ms2,car1_rear_acc_ms2"
        );
        assert_eq!(
            head("contacts.csv"),
            "t_s,wheel1_force_n,wheel2_force_n,wheel3_force_n,wheel4_force_n"
        );
        let rows = std::fs::read_to_string(csv.join("cars.csv"))
            .unwrap()
            .lines()
            .count()
            - 1;
        assert_eq!(rows as u64, v["steps"].as_u64().unwrap());
        // Wall-clock fields are the only ones allowed to differ.
        v["wall_time_s"] = 0.into();
        v["real_time_factor"] = 0.into();
        summaries.push(v);
    }
    assert_eq!(summaries[0], summaries[1], "two processes, one answer");
}

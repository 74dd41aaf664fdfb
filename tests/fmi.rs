//! Vehicles as FMUs (issue 31): our own models exported as FMI 2.0
//! co-simulation FMUs by `railcosim fmu export`, loaded back through
//! `--vehicle-fmu`, give the built-in vehicle's bits; a broken FMU is
//! refused with the FMU, the variable or call and what was expected named.
//!
//! The bar for our linear models is bit identity: the FMU runs the same
//! code on the same inputs, and the importer measures the response the
//! built-in measures (an impulse of 1000 N on each wheelset from rest).

mod common;
use common::fmi::*;
use common::{cmd, python, text, tmp};
use std::path::Path;

#[test]
fn an_exported_vehicle_runs_as_an_fmu_with_the_built_in_bits() {
    let dir = tmp("fmi-bits");
    for (tag, scenario) in [
        ("sks300-k1", vec!["--cars", "2"]),
        ("sks300-k10", vec!["--cars", "2", "--coupling-window", "10"]),
        ("sprung-k1", vec!["--cars", "2", "--vehicle", "sprung-mass"]),
        (
            "sks300-250-k4",
            vec![
                "--cars",
                "3",
                "--speed-kmh",
                "250",
                "--coupling-window",
                "4",
            ],
        ),
    ] {
        let fmu = export(&dir, &format!("{tag}.fmu"), &scenario);
        let built_in = summary(&dir, &format!("{tag}-built-in"), &scenario, None);
        let through_fmu = summary(&dir, &format!("{tag}-fmu"), &scenario, Some(&fmu));
        // A crossing that moved: the comparison is not of zeros.
        assert!(built_in["max_acc_ms2"].as_f64().unwrap() > 1e-3, "{tag}");
        assert_eq!(built_in, through_fmu, "{tag}: the FMU's run differs");
    }
}

/// A Berg rubber car (suspension 3) whose FMU does not offer its linear
/// equivalent (the parameter renamed away, as a foreign FMU would lack it):
/// its response is measured from the nonlinear car itself, found inexact by
/// the linearity probe and used as a preconditioner; the built-in offers its
/// equivalent linear car's. Both converge to the coupling tolerance (1e-7 on
/// the forces), so the indicators agree to issue 13's bar of 1e-6 relative
/// (measured ~1e-8), not to the bit.
#[test]
fn a_nonlinear_fmu_converges_to_the_built_in_answer() {
    let dir = tmp("fmi-rubber");
    let scenario = ["--cars", "2", "--suspension", "3"];
    let with_twin = export(&dir, "rubber.fmu", &scenario);
    let fmu = dir.join("rubber-alone.fmu");
    broken(
        &with_twin,
        &fmu,
        "md.replace('railcosim.linear_equivalent', 'vendor.unknown_parameter')",
        "",
    );
    let a = summary(&dir, "built-in", &scenario, None);
    let b = summary(&dir, "fmu", &scenario, Some(&fmu));
    assert_ne!(a, b, "the response differs, so do the iterations");
    assert_eq!(a["coupling_unconverged_steps"], 0);
    assert_eq!(b["coupling_unconverged_steps"], 0);
    for car in 0..2 {
        for point in ["centre", "front", "rear"] {
            for key in ["sperling_wz", "max_acc_ms2"] {
                let (x, y) = (
                    a["cars"][car][point][key].as_f64().unwrap(),
                    b["cars"][car][point][key].as_f64().unwrap(),
                );
                assert!(
                    (x - y).abs() <= 1e-6 * x.abs(),
                    "car {car} {point} {key}: {x} vs {y}"
                );
            }
        }
    }
    for key in [
        "sperling_wz",
        "max_acc_ms2",
        "bridge_midspan_max_deflection_m",
        "bridge_midspan_max_acc_ms2",
    ] {
        let (x, y) = (a[key].as_f64().unwrap(), b[key].as_f64().unwrap());
        assert!((x - y).abs() <= 1e-6 * x.abs(), "{key}: {x} vs {y}");
    }
}

#[test]
fn a_broken_fmu_is_refused_naming_what_is_wrong() {
    let dir = tmp("fmi-bad");
    let good = export(&dir, "good.fmu", &["--cars", "2"]);
    let not_zip = dir.join("not-a-zip.fmu");
    std::fs::write(&not_zip, "this is not an FMU").unwrap();
    let (code, err) = refused(&not_zip, &["--cars", "2"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("not-a-zip.fmu") && err.contains("zip archive"),
        "{err}"
    );

    let cases: [(&str, &str, &str); 10] = [
        ("md[:300]", "", "modelDescription.xml is not well-formed XML"),
        ("'<other/>'", "", "the root element is <other>"),
        (
            "re.sub(r'(name=\"wheel_x_m\\[1\\]\".*?)<Real/>', r'\\1<Integer/>', md, count=1, flags=re.S)",
            "",
            "wheel_x_m[1] is not a Real variable",
        ),
        ("md.replace('wheel_w_m[2]', 'wheel_q_m[2]')", "", "no variable wheel_w_m[2]"),
        (
            "md.replace('name=\"wheel_v_ms[1]\" valueReference=\"24\" description=\"vertical velocity (m/s, down positive)\" causality=\"output\"', 'name=\"wheel_v_ms[1]\" valueReference=\"24\" description=\"x\" causality=\"input\"')",
            "",
            "wheel_v_ms[1] has causality Input; expected Output",
        ),
        ("md.replace('<CoSimulation', '<ModelExchange')", "", "model exchange only"),
        ("md.replace('fmiVersion=\"2.0\"', 'fmiVersion=\"3.0\"')", "", "FMI 3.0"),
        ("md", "binaries/", "no binary for this platform"),
        ("md", "modelDescription.xml", "no modelDescription.xml"),
        (
            "md.replace('canGetAndSetFMUstate=\"true\"', 'canGetAndSetFMUstate=\"false\"')",
            "",
            "canGetAndSetFMUstate is false",
        ),
    ];
    for (i, (edit, drop, want)) in cases.iter().enumerate() {
        let bad = dir.join(format!("bad-{i}.fmu"));
        broken(&good, &bad, edit, drop);
        let (code, err) = refused(&bad, &["--cars", "2"]);
        assert_eq!(code, Some(2), "case {i} ({want}): {err}");
        assert!(err.contains(want), "case {i}: expected `{want}` in: {err}");
        assert!(
            err.contains(&format!("bad-{i}.fmu")),
            "case {i} names the FMU: {err}"
        );
    }

    // An FMU that does not fit the scenario: its cars, its geometry.
    let (code, err) = refused(&good, &["--cars", "3"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("2 car(s) between them") && err.contains("has 3"),
        "{err}"
    );
    let (code, err) = refused(&good, &["--cars", "2", "--set", "train.car_spacing_m=26"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("wheel_x_m[5]"), "{err}");
    // A step size it cannot take, stated: refused before the run.
    let (code, err) = refused(&good, &["--cars", "2", "--dt", "2e-4"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("it steps at 0.0004 s only"), "{err}");
    // Not stated (no DefaultExperiment): the FMU's doStep answers fmi2Error,
    // a failure of the run (exit 1) naming the call and quoting the FMU.
    let silent = dir.join("no-default-experiment.fmu");
    broken(
        &good,
        &silent,
        "re.sub(r'<DefaultExperiment[^>]*/>', '', md)",
        "",
    );
    let (code, err) = refused(&silent, &["--cars", "2", "--dt", "2e-4"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("fmi2DoStep(t = 0 s) returned fmi2Error")
            && err.contains("this FMU steps at the scenario's dt = 0.0004 s only"),
        "{err}"
    );
}

/// By default the FMU runs in a vehicle node of its own over Zenoh (foreign
/// native code: if it dies, only its node does); the bits are those of the
/// FMU loaded in process, and a resume from the node run's log (the FMU
/// replayed from its recorded inputs) finishes with the same summary.
#[test]
fn an_fmu_in_its_own_vehicle_node_gives_the_same_bits_and_resumes() {
    for (tag, scenario) in [
        ("linear-k10", ["--cars", "2", "--coupling-window", "10"]),
        ("rubber-k1", ["--cars", "2", "--suspension", "3"]),
    ] {
        node_run_and_resume(tag, &scenario);
    }
}

fn node_run_and_resume(tag: &str, scenario: &[&str]) {
    let dir = tmp(&format!("fmi-node-{tag}"));
    let fmu = export(&dir, "sks300.fmu", scenario);
    // The built-in in process: the node's FMU gives its bits too.
    let built_in = summary(&dir, "built-in", scenario, None);
    let in_process = summary(&dir, "in-process", scenario, Some(&fmu));
    assert_eq!(built_in, in_process, "{tag}: the FMU in process differs");
    let log = dir.join("node.mcap");
    let json = dir.join("node.json");
    let o = cmd(BIN)
        .args(["run", "--quiet", "--vehicle-fmu"])
        .arg(&fmu)
        .arg("--out")
        .arg(&log)
        .arg("--summary-json")
        .arg(&json)
        .args(scenario)
        .args(SHORT)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let read = |p: &Path| {
        assert_eq!(read_json(p)["vehicle"], "fmu railcosim_vehicle");
        read_summary(p)
    };
    assert_eq!(read(&json), in_process, "the vehicle node's run differs");
    let resumed = dir.join("resumed.json");
    let o = cmd(BIN)
        .args(["resume", "--quiet", "--vehicle-fmu"])
        .arg(&fmu)
        .arg(&log)
        .arg("--out")
        .arg(dir.join("resumed.mcap"))
        .arg("--summary-json")
        .arg(&resumed)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("resumed at step 500"),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(read(&resumed), in_process, "the resumed run differs");
}

/// fmpy (PyPI), a master that is not us, validates the exported FMUs and
/// steps the SKS300 under prescribed contact forces (static load plus a
/// 1000 N, 5 Hz sine); our own vehicle model under the same forces gives
/// the same wheel and body histories. The bar is the 1e-12
/// relative; the same code on the same inputs gives the same bits.
#[test]
fn fmpy_validates_our_fmus_and_steps_the_sks300_as_our_model_does() {
    use railcosim_vehicle::{Sks300Train, VehicleModel};
    let dir = tmp("fmi-fmpy");
    for (name, scenario) in [
        ("sks300.fmu", vec!["--cars", "2"]),
        (
            "sprung.fmu",
            vec!["--cars", "1", "--vehicle", "sprung-mass"],
        ),
    ] {
        let fmu = export(&dir, name, &scenario);
        let o = std::process::Command::new(python())
            .arg(common::repo().join("tests/python/fmpy_drive.py"))
            .arg(&fmu)
            .arg("400")
            .output()
            .unwrap();
        assert!(o.status.success(), "fmpy: {}", text(&o.stderr));
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(
            r["problems"],
            serde_json::json!([]),
            "{name}: fmpy's validation"
        );
        if name != "sks300.fmu" {
            continue;
        }
        let mut overrides: Vec<String> = vec!["train.cars=2".into()];
        overrides.extend(SHORT.iter().skip(1).step_by(2).map(|s| s.to_string()));
        let s = railcosim_scenario::Scenario::load(None, &overrides).unwrap();
        let train = Sks300Train::for_cars(&s, railcosim_scenario::CarRange::all(&s)).unwrap();
        let f64s = |v: &serde_json::Value| -> Vec<f64> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        assert_eq!(f64s(&r["static"]), train.static_contact_forces());
        let mut state = train.initial_state();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs()) || a == b;
        let mut moved = 0.0f64;
        for (n, step) in r["steps"].as_array().unwrap().iter().enumerate() {
            state = train.advance(&state, &f64s(&step["forces"])).unwrap();
            let wheels = train.wheels(&state);
            let cars = train.car_accelerations(&state);
            for (j, w) in wheels.iter().enumerate() {
                let (fw, fv) = (f64s(&step["w"])[j], f64s(&step["v"])[j]);
                assert!(close(w.w_m, fw) && close(w.v_ms, fv), "step {n} wheel {j}");
                moved = moved.max(w.w_m.abs());
            }
            for (c, a) in cars.iter().enumerate() {
                for (key, ours) in [
                    ("centre", a.centre_ms2),
                    ("front", a.front_ms2),
                    ("rear", a.rear_ms2),
                ] {
                    assert!(close(ours, f64s(&step[key])[c]), "step {n} car {c} {key}");
                }
            }
        }
        // 1000 N moves a wheelset by micrometres: the comparison is not of zeros.
        assert!(moved > 1e-7, "{moved}");
    }
}

/// `railcosim bench --fmu` runs (its numbers are the machine's: not
/// checked here) and writes its row, read back strictly.
#[test]
fn bench_fmu_writes_its_row() {
    let dir = tmp("fmi-bench");
    let json = dir.join("bench.json");
    let o = cmd(BIN)
        .args([
            "bench",
            "--fmu",
            "--cars",
            "1",
            "--set",
            "run.stop_after_steps=40",
            "--json",
        ])
        .arg(&json)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v = read_json(&json);
    let row = v["fmu"].as_object().unwrap();
    assert_eq!(row["steps"], 40);
    for k in [
        "built_in_step_us",
        "fmu_step_us",
        "built_in_node_step_us",
        "fmu_node_step_us",
    ] {
        assert!(row[k].as_f64().unwrap() > 0.0, "{k}");
    }
    assert_eq!(row.len(), 7, "{row:?}");
}

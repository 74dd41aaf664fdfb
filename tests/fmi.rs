//! Vehicles as FMUs (issue 31): our own models exported as FMI 2.0
//! co-simulation FMUs by `railcosim fmu export`, loaded back through
//! `--vehicle-fmu`, give the built-in vehicle's bits; a broken FMU is
//! refused with the FMU, the variable or call and what was expected named.
//!
//! The bar for our linear models is bit identity: the FMU runs the same
//! code on the same inputs, and the importer measures the response the
//! built-in measures (an impulse of 1000 N on each wheelset from rest).

mod common;
use common::{cmd, python, text, tmp};
use std::path::{Path, PathBuf};

const BIN: &str = env!("CARGO_BIN_EXE_railcosim");

/// The first 900 steps with the front axle at the bridge entrance: the
/// leading car on the deck, the contact forces changing.
const SHORT: [&str; 4] = [
    "--set",
    "run.approach_m=0",
    "--set",
    "run.stop_after_steps=900",
];

fn export(dir: &Path, name: &str, scenario: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let o = cmd(BIN)
        .args(["fmu", "export", "--out"])
        .arg(&out)
        .args(scenario)
        .args(SHORT)
        .output()
        .unwrap();
    assert!(o.status.success(), "export: {}", text(&o.stderr));
    out
}

/// A run's summary as JSON, without the fields that name the model or the
/// wall clock; `fmu`: the vehicle.
fn summary(dir: &Path, tag: &str, scenario: &[&str], fmu: Option<&Path>) -> serde_json::Value {
    let json = dir.join(format!("{tag}.json"));
    let mut c = cmd(BIN);
    c.args([
        "run",
        "--in-process",
        "--no-log",
        "--quiet",
        "--summary-json",
    ])
    .arg(&json)
    .args(scenario)
    .args(SHORT);
    if let Some(f) = fmu {
        c.arg("--vehicle-fmu").arg(f);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{tag}: {}", text(&o.stderr));
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let m = v.as_object_mut().unwrap();
    for k in ["vehicle", "wall_time_s", "real_time_factor"] {
        assert!(m.remove(k).is_some(), "summary has {k}");
    }
    v
}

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

/// `fmu` with its modelDescription.xml passed through `edit` (a Python
/// expression over `md`), or with the entries of `drop` left out.
fn broken(fmu: &Path, out: &Path, edit: &str, drop: &str) {
    let script = format!(
        r#"
import zipfile, sys, re
src, dst = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(src) as z, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as o:
    for i in z.infolist():
        data = z.read(i.filename)
        if "{drop}" and i.filename.startswith("{drop}"):
            continue
        if i.filename == "modelDescription.xml":
            md = data.decode()
            md = {edit}
            data = md.encode()
        o.writestr(i, data)
"#
    );
    let o = std::process::Command::new(python())
        .arg("-c")
        .arg(script)
        .arg(fmu)
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "python: {}", text(&o.stderr));
}

/// Run `fmu` as the vehicle; its exit code and stderr.
fn refused(fmu: &Path, scenario: &[&str]) -> (Option<i32>, String) {
    let o = cmd(BIN)
        .args([
            "run",
            "--in-process",
            "--no-log",
            "--quiet",
            "--vehicle-fmu",
        ])
        .arg(fmu)
        .args(scenario)
        .args(SHORT)
        .output()
        .unwrap();
    let err = text(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    (o.status.code(), err)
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
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
        let m = v.as_object_mut().unwrap();
        assert_eq!(m["vehicle"], "fmu railcosim_vehicle");
        for k in ["vehicle", "wall_time_s", "real_time_factor"] {
            m.remove(k);
        }
        v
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
/// the same wheel and body histories. The bar is the issue's 1e-12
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

/// A sprung-mass car written in Python from docs/model.md and packaged by
/// pythonfmu (PyPI), the FMU kind users meet most: its binary needs
/// libpython, which railcosim loads first. It runs through --vehicle-fmu
/// and agrees with the built-in sprung-mass to 1e-9 relative on every
/// summary field (the same Newmark in another language: round-off apart;
/// measured 2e-12).
fn python_fmu(dir: &Path) -> PathBuf {
    let o = std::process::Command::new(python())
        .args(["-m", "pythonfmu", "build", "-f"])
        .arg(common::repo().join("tests/python/sprung_mass_fmu.py"))
        .args(["--no-variable-step", "--handle-state", "-d"])
        .arg(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "pythonfmu: {}", text(&o.stderr));
    dir.join("SprungMassCar.fmu")
}

/// Every number of two summaries within `rel` of each other; the worst.
fn within(a: &serde_json::Value, b: &serde_json::Value, rel: f64, at: &str) -> f64 {
    use serde_json::Value::*;
    match (a, b) {
        (Object(x), Object(y)) => {
            assert_eq!(x.len(), y.len(), "{at}");
            x.iter()
                .map(|(k, v)| within(v, &y[k], rel, &format!("{at}.{k}")))
                .fold(0.0, f64::max)
        }
        (Array(x), Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}");
            x.iter()
                .zip(y)
                .map(|(u, v)| within(u, v, rel, at))
                .fold(0.0, f64::max)
        }
        (Number(x), Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            let r = if x == y {
                0.0
            } else {
                (x - y).abs() / x.abs().max(y.abs())
            };
            assert!(r <= rel, "{at}: {x} vs {y} ({r:e} relative)");
            r
        }
        _ => {
            assert_eq!(a, b, "{at}");
            0.0
        }
    }
}

#[test]
fn a_pythonfmu_vehicle_agrees_with_the_built_in_sprung_mass() {
    let dir = tmp("fmi-python");
    let fmu = python_fmu(&dir);
    let scenario = ["--cars", "1", "--vehicle", "sprung-mass"];
    let built_in = summary(&dir, "built-in", &scenario, None);
    let python = summary(&dir, "python", &scenario, Some(&fmu));
    assert!(built_in["max_acc_ms2"].as_f64().unwrap() > 0.1);
    let worst = within(&built_in, &python, 1e-9, "summary");
    eprintln!("python FMU vs built-in: worst {worst:e} relative");
}

/// An FMU that calls abort() in doStep, in its own vehicle node: only the
/// node dies; the master names it and the run ends non-zero (within the
/// liveliness timeout, not the step timeout), and the log keeps the steps
/// committed before it.
#[test]
fn a_crashing_fmu_ends_the_run_named_and_keeps_the_log() {
    let dir = tmp("fmi-crash");
    let fmu = python_fmu(&dir);
    let log = dir.join("crash.mcap");
    let o = cmd(BIN)
        .args(["run", "--quiet", "--vehicle-fmu"])
        .arg(&fmu)
        .arg("--out")
        .arg(&log)
        .args(["--cars", "1", "--vehicle", "sprung-mass"])
        .args(SHORT)
        .env("FAIL_AT_STEP", "300")
        .output()
        .unwrap();
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let last = err.lines().last().unwrap_or_default();
    assert!(
        last.contains("the distributed run failed")
            && last.contains("fmu SprungMassCar, cars 1-1: lost"),
        "the last line names the lost FMU vehicle: {err}"
    );
    // The steps committed before the crash are in the log, readable.
    let o = cmd(BIN)
        .arg("inspect")
        .arg(&log)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let steps = v["last_step"]
        .as_u64()
        .unwrap_or_else(|| panic!("last_step in {v}"));
    assert!((250..300).contains(&steps), "{steps} steps logged");
}

/// A mapping file lets an FMU from another tool play the roles without a
/// rebuild: the Python car with its variables renamed (tyre_load[i],
/// axle_z[i]) and answering up positive (its convention.up_positive = 1, set
/// by the mapping's [set] or by --set fmu.NAME=VALUE) runs through
/// --fmu-map, whose scales of -1 turn its answers back: the same bits as
/// the FMU that speaks docs/fmi.md (a sign flip is exact).
#[test]
fn a_mapping_file_adapts_a_foreign_fmu_to_the_same_bits() {
    let dir = tmp("fmi-map");
    let fmu = python_fmu(&dir);
    let foreign = dir.join("foreign.fmu");
    broken(
        &fmu,
        &foreign,
        "md.replace('\"contact_force_n[', '\"tyre_load[').replace('wheel_w_m[', 'axle_z[')",
        "",
    );
    let scenario = ["--cars", "1", "--vehicle", "sprung-mass"];
    let plain = summary(&dir, "plain", &scenario, Some(&fmu));
    // Refused without the mapping, naming the missing role.
    let (code, err) = refused(&foreign, &scenario);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("no input contact_force_n[1]") && err.contains("--fmu-map"),
        "{err}"
    );
    let roles = r#"
[roles]
contact_force = "tyre_load[{i}]"
wheel_w = "axle_z[{i}]"
[scale]
wheel_w = -1.0
wheel_v = -1.0
car_centre_acc = -1.0
car_front_acc = -1.0
car_rear_acc = -1.0
"#;
    let with_set = dir.join("with-set.toml");
    std::fs::write(
        &with_set,
        format!("{roles}[set]\n\"convention.up_positive\" = 1.0\n"),
    )
    .unwrap();
    let bare = dir.join("bare.toml");
    std::fs::write(&bare, roles).unwrap();
    for (tag, map, extra) in [
        ("mapped-set", &with_set, vec![]),
        (
            "mapped-flag",
            &bare,
            vec!["--set", "fmu.convention.up_positive=1"],
        ),
    ] {
        let json = dir.join(format!("{tag}.json"));
        let o = cmd(BIN)
            .args([
                "run",
                "--in-process",
                "--no-log",
                "--quiet",
                "--vehicle-fmu",
            ])
            .arg(&foreign)
            .arg("--fmu-map")
            .arg(map)
            .arg("--summary-json")
            .arg(&json)
            .args(scenario)
            .args(extra)
            .args(SHORT)
            .output()
            .unwrap();
        assert!(o.status.success(), "{tag}: {}", text(&o.stderr));
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        for k in ["vehicle", "wall_time_s", "real_time_factor"] {
            v.as_object_mut().unwrap().remove(k);
        }
        assert_eq!(v, plain, "{tag}: the mapped FMU's run differs");
    }
    // Without the scales the same FMU answers upside down: another run
    // (the mapping's scales are what made the bits equal).
    let upside_down = dir.join("upside-down.toml");
    std::fs::write(
        &upside_down,
        "[roles]\ncontact_force = \"tyre_load[{i}]\"\nwheel_w = \"axle_z[{i}]\"\n[set]\n\"convention.up_positive\" = 1.0\n",
    )
    .unwrap();
    let json = dir.join("upside-down.json");
    let o = cmd(BIN)
        .args([
            "run",
            "--in-process",
            "--no-log",
            "--quiet",
            "--vehicle-fmu",
        ])
        .arg(&foreign)
        .arg("--fmu-map")
        .arg(&upside_down)
        .arg("--summary-json")
        .arg(&json)
        .args(scenario)
        .args(SHORT)
        .output()
        .unwrap();
    assert!(!text(&o.stderr).contains("panicked"));
    if o.status.success() {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert_ne!(v["max_acc_ms2"], plain["max_acc_ms2"]);
    }
    // A bad mapping: a role that does not exist, a variable that does not.
    for (text_of_map, want) in [
        ("[roles]\nwheel_z = \"a[{i}]\"\n", "wheel_z is not a role"),
        (
            "[set]\n\"no.such\" = 1.0\n",
            "the FMU has no variable no.such",
        ),
        ("[scale]\nwheel_w = 0.0\n", "must be finite and not 0"),
    ] {
        let m = dir.join("bad.toml");
        std::fs::write(&m, text_of_map).unwrap();
        let o = cmd(BIN)
            .args([
                "run",
                "--in-process",
                "--no-log",
                "--quiet",
                "--vehicle-fmu",
            ])
            .arg(&fmu)
            .arg("--fmu-map")
            .arg(&m)
            .args(scenario)
            .args(SHORT)
            .output()
            .unwrap();
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{want}: {err}");
        assert!(err.contains(want), "expected `{want}` in: {err}");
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
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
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

/// An FMU that hangs in doStep, in its own vehicle node: the master gives
/// up after its step timeout (--step-timeout-s, 5 s by default), names the
/// silent FMU vehicle, exits 1, and the hung node does not outlive the run.
#[test]
fn a_hanging_fmu_ends_the_run_named_and_leaves_no_process() {
    let dir = tmp("fmi-hang");
    let fmu = python_fmu(&dir);
    let run_id = format!("fmi-hang-{}", std::process::id());
    let o = cmd(BIN)
        .args([
            "run",
            "--quiet",
            "--no-log",
            "--run-id",
            &run_id,
            "--vehicle-fmu",
        ])
        .arg(&fmu)
        .args(["--cars", "1", "--vehicle", "sprung-mass"])
        .args(SHORT)
        .env("HANG_AT_STEP", "300")
        .output()
        .unwrap();
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let last = err.lines().last().unwrap_or_default();
    assert!(
        last.contains("fmu SprungMassCar, cars 1-1: no answer"),
        "the last line names the silent FMU vehicle: {err}"
    );
    let left = common::pids_with(&run_id);
    assert!(
        common::wait_exited(&left, std::time::Duration::from_secs(10)),
        "processes of the run outlive it: {left:?}"
    );
}

/// An FMU without state get/set (pythonfmu without --handle-state) is
/// refused, the message saying it can only be coupled explicitly; with
/// --fmu-explicit --in-process it is stepped once per window and the
/// summary reports the residual that leaves. Explicit coupling is not the
/// implicit answer: the indicators move (here by under 5 %), and the
/// residual says how far the forces were off.
#[test]
fn an_fmu_without_state_is_coupled_explicitly_when_asked() {
    let dir = tmp("fmi-explicit");
    let o = std::process::Command::new(python())
        .args(["-m", "pythonfmu", "build", "-f"])
        .arg(common::repo().join("tests/python/sprung_mass_fmu.py"))
        .args(["--no-variable-step", "-d"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "pythonfmu: {}", text(&o.stderr));
    let fmu = dir.join("SprungMassCar.fmu");
    let scenario = ["--cars", "1", "--vehicle", "sprung-mass"];
    let (code, err) = refused(&fmu, &scenario);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("canGetAndSetFMUstate is false") && err.contains("--fmu-explicit"),
        "{err}"
    );
    // Explicit coupling is measured in this process only.
    let o = cmd(BIN)
        .args([
            "run",
            "--no-log",
            "--quiet",
            "--fmu-explicit",
            "--vehicle-fmu",
        ])
        .arg(&fmu)
        .args(scenario)
        .args(SHORT)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("give --in-process"));
    let json = dir.join("explicit.json");
    let o = cmd(BIN)
        .args([
            "run",
            "--in-process",
            "--no-log",
            "--quiet",
            "--fmu-explicit",
            "--vehicle-fmu",
        ])
        .arg(&fmu)
        .arg("--summary-json")
        .arg(&json)
        .args(scenario)
        .args(SHORT)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("explicit coupling of the vehicle"));
    let e: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let residual = e["vehicle_explicit_residual_max"].as_f64().unwrap();
    assert!(residual > 0.0 && residual.is_finite(), "{residual}");
    let built_in = summary(&dir, "built-in", &scenario, None);
    assert!(built_in.get("vehicle_explicit_residual_max").is_none());
    for key in ["sperling_wz", "bridge_midspan_max_deflection_m"] {
        let (x, y) = (built_in[key].as_f64().unwrap(), e[key].as_f64().unwrap());
        assert!((x - y).abs() <= 0.05 * x.abs(), "{key}: {x} vs {y}");
    }
}

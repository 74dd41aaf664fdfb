//! Vehicles as FMUs from a third-party tool (issue 31): a sprung-mass car
//! written in Python from docs/model.md and packaged by pythonfmu (PyPI)
//! runs through --vehicle-fmu and agrees with ours; renamed and answering
//! up positive, a mapping file adapts it; crashing, hanging or without
//! state get/set, it is named and the run ends as it should.

mod common;
use common::fmi::*;
use common::{cmd, python, text, tmp};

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
        let rest: Vec<&str> = scenario.iter().chain(&extra).copied().collect();
        let o = run_fmu(&foreign, map_args(map, Some(&json), &rest));
        assert!(o.status.success(), "{tag}: {}", text(&o.stderr));
        assert_eq!(
            read_summary(&json),
            plain,
            "{tag}: the mapped FMU's run differs"
        );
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
    let o = run_fmu(&foreign, map_args(&upside_down, Some(&json), &scenario));
    assert!(!text(&o.stderr).contains("panicked"));
    if o.status.success() {
        let v = read_json(&json);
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
        let o = run_fmu(&fmu, map_args(&m, None, &scenario));
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{want}: {err}");
        assert!(err.contains(want), "expected `{want}` in: {err}");
    }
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
    let e = read_json(&json);
    let residual = e["vehicle_explicit_residual_max"].as_f64().unwrap();
    assert!(residual > 0.0 && residual.is_finite(), "{residual}");
    let built_in = summary(&dir, "built-in", &scenario, None);
    assert!(built_in.get("vehicle_explicit_residual_max").is_none());
    for key in ["sperling_wz", "bridge_midspan_max_deflection_m"] {
        let (x, y) = (built_in[key].as_f64().unwrap(), e[key].as_f64().unwrap());
        assert!((x - y).abs() <= 0.05 * x.abs(), "{key}: {x} vs {y}");
    }
}

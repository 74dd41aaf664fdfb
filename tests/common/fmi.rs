//! Helpers of the FMU tests (tests/fmi.rs, tests/fmi_python.rs): export
//! an FMU, run with one, break one, build the Python one.

use super::{cmd, python, text};
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

pub const BIN: &str = env!("CARGO_BIN_EXE_railcosim");

/// The first 900 steps with the front axle at the bridge entrance: the
/// leading car on the deck, the contact forces changing.
pub const SHORT: [&str; 4] = [
    "--set",
    "run.approach_m=0",
    "--set",
    "run.stop_after_steps=900",
];

pub fn export(dir: &Path, name: &str, scenario: &[&str]) -> PathBuf {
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
pub fn summary(dir: &Path, tag: &str, scenario: &[&str], fmu: Option<&Path>) -> serde_json::Value {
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
    read_summary(&json)
}

/// `fmu` with its modelDescription.xml passed through `edit` (a Python
/// expression over `md`), or with the entries of `drop` left out.
pub fn broken(fmu: &Path, out: &Path, edit: &str, drop: &str) {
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

/// `railcosim run --in-process --no-log --quiet --vehicle-fmu FMU`, then
/// `args` and [`SHORT`].
pub fn run_fmu<S: AsRef<OsStr>>(
    fmu: &Path,
    args: impl IntoIterator<Item = S>,
) -> std::process::Output {
    cmd(BIN)
        .args([
            "run",
            "--in-process",
            "--no-log",
            "--quiet",
            "--vehicle-fmu",
        ])
        .arg(fmu)
        .args(args)
        .args(SHORT)
        .output()
        .unwrap()
}

/// `--fmu-map MAP`, `--summary-json JSON` (when given), then `rest`.
pub fn map_args<'a>(map: &'a Path, json: Option<&'a Path>, rest: &'a [&'a str]) -> Vec<&'a OsStr> {
    let mut v: Vec<&OsStr> = vec!["--fmu-map".as_ref(), map.as_ref()];
    if let Some(j) = json {
        v.extend([OsStr::new("--summary-json"), j.as_ref()]);
    }
    v.extend(rest.iter().map(OsStr::new));
    v
}

/// A JSON file, read strictly.
pub fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// A summary JSON file without the fields that name the model or the wall
/// clock.
pub fn read_summary(p: &Path) -> serde_json::Value {
    let mut v = read_json(p);
    let m = v.as_object_mut().unwrap();
    for k in ["vehicle", "wall_time_s", "real_time_factor"] {
        assert!(m.remove(k).is_some(), "{} has {k}", p.display());
    }
    v
}

/// Run `fmu` as the vehicle; its exit code and stderr.
pub fn refused(fmu: &Path, scenario: &[&str]) -> (Option<i32>, String) {
    let o = run_fmu(fmu, scenario);
    let err = text(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    (o.status.code(), err)
}

/// A sprung-mass car written in Python from docs/model.md and packaged by
/// pythonfmu (PyPI), the FMU kind users meet most: its binary needs
/// libpython, which railcosim loads first. It runs through --vehicle-fmu
/// and agrees with the built-in sprung-mass to 1e-9 relative on every
/// summary field (the same Newmark in another language: round-off apart;
/// measured 2e-12).
pub fn python_fmu(dir: &Path) -> PathBuf {
    let o = std::process::Command::new(python())
        .args(["-m", "pythonfmu", "build", "-f"])
        .arg(super::repo().join("tests/python/sprung_mass_fmu.py"))
        .args(["--no-variable-step", "--handle-state", "-d"])
        .arg(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "pythonfmu: {}", text(&o.stderr));
    dir.join("SprungMassCar.fmu")
}

/// Every number of two summaries within `rel` of each other; the worst.
pub fn within(a: &serde_json::Value, b: &serde_json::Value, rel: f64, at: &str) -> f64 {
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

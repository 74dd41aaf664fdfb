//! MCAP logs, end to end: real runs write them, a third-party reader (the
//! Python `mcap` package) reads them, `replay` re-runs each node against them
//! bit for bit, `diff` compares runs, a killed logger's file recovers.

mod common;
use common::{python, text, tmp};

use std::path::Path;
use std::process::{Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_railcosim");

fn railcosim(args: &[&str]) -> Output {
    common::cmd(BIN).args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let o = railcosim(args);
    assert!(
        o.status.success(),
        "{args:?}: {}{}",
        text(&o.stdout),
        text(&o.stderr)
    );
    text(&o.stdout)
}

/// Two cars, ~2550 steps.
fn short() -> Vec<&'static str> {
    let mut a = vec!["--cars", "2"];
    a.extend(common::SHORT_ENDS);
    a.push("--quiet");
    a
}

fn run_log(dir: &Path, name: &str, extra: &[&str]) -> String {
    let p = dir
        .join(format!("{name}.mcap"))
        .to_string_lossy()
        .into_owned();
    let mut a = vec!["run", "--out", &p];
    a.extend(short());
    a.extend(extra);
    ok(&a);
    p
}

fn read_with_python(mode: &str, log: &str) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/python/read_log.py");
    let o = std::process::Command::new(python())
        .arg(script)
        .args([mode, log])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "python mcap reader ({mode}) failed (pip install -r tests/requirements.txt): {}",
        text(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

fn inspect(log: &str) -> serde_json::Value {
    serde_json::from_str(&ok(&["inspect", log, "--json"])).unwrap()
}

#[test]
fn logs_replay_bit_for_bit_and_runs_diff_identical() {
    let dir = tmp("logs");
    let a = run_log(&dir, "dist-a", &["--run-id", "log-a"]);
    let b = run_log(&dir, "dist-b", &["--run-id", "log-b"]);
    let c = run_log(&dir, "inproc", &["--in-process"]);
    for (x, y) in [(&a, &b), (&a, &c)] {
        let out = ok(&["diff", x, y]);
        assert!(out.starts_with("identical"), "{out}");
    }
    for node in ["vehicle", "track-bridge"] {
        for log in [&a, &c] {
            let out = ok(&["replay", log, "--node", node]);
            assert!(
                out.starts_with("identical") && out.contains("bit for bit"),
                "{out}"
            );
        }
    }
    // A train split over two vehicle nodes: each replays.
    let s = run_log(&dir, "split", &["--vehicle-nodes", "2"]);
    for node in ["vehicle", "track-bridge"] {
        assert!(ok(&["replay", &s, "--node", node]).starts_with("identical"));
    }
    // Coupling windows, distributed and in-process: the same log; it and a
    // split windowed run replay.
    let wd = run_log(&dir, "window-d", &["--coupling-window", "6"]);
    let wi = run_log(
        &dir,
        "window-i",
        &["--coupling-window", "6", "--in-process"],
    );
    let ws = run_log(
        &dir,
        "window-s",
        &["--coupling-window", "6", "--vehicle-nodes", "2"],
    );
    let out = ok(&["diff", &wd, &wi]);
    assert!(out.starts_with("identical"), "{out}");
    for node in ["vehicle", "track-bridge"] {
        for log in [&wd, &ws] {
            let out = ok(&["replay", log, "--node", node]);
            assert!(out.starts_with("identical"), "{out}");
        }
    }
    // What the log holds, as inspect and as a third party see it.
    let i = inspect(&a);
    assert_eq!(i["complete"], true);
    assert_eq!(i["last_step"], i["expected_steps"]);
    let py = read_with_python("complete", &a);
    assert_eq!(py["complete"], "true");
    let steps = i["last_step"].as_u64().unwrap();
    assert_eq!(py["steps"].as_u64(), Some(steps));
    for ch in i["channels"].as_array().unwrap() {
        let topic = ch["topic"].as_str().unwrap();
        assert_eq!(py["channels"][topic], ch["messages"], "{topic}");
    }
    for topic in [
        "plot/cars",
        "plot/contact_forces",
        "plot/bridge",
        "plot/irregularity",
        "plot/coupling",
        "to_monitor/step",
    ] {
        assert_eq!(py["channels"][topic].as_u64(), Some(steps), "{topic}");
    }
    assert!(py["attachments"]
        .as_array()
        .unwrap()
        .iter()
        .any(|x| x == "irregularity.csv"));
    // Export: the plotted signals as CSV, one row per step.
    let csv = dir.join("csv");
    ok(&["export", &a, "--csv", &csv.to_string_lossy()]);
    let bridge = std::fs::read_to_string(csv.join("bridge.csv")).unwrap();
    assert!(bridge.starts_with("t_s,"));
    assert_eq!(bridge.lines().count() as u64, steps + 1);
}

/// Every row of a CSV file read strictly (as many fields as the header);
/// returns the header and the number of rows.
pub fn strict_csv(path: &Path) -> (Vec<String>, usize) {
    let mut r = csv::ReaderBuilder::new()
        .flexible(false)
        .from_path(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let mut n = 0;
    for rec in r.records() {
        rec.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        n += 1;
    }
    (header, n)
}

#[test]
fn export_writes_the_files_of_run_csv() {
    let dir = tmp("export");
    let log = dir.join("run.mcap").to_string_lossy().into_owned();
    let direct = dir.join("direct");
    let mut args = vec!["run", "--in-process", "--out", &log];
    let d = direct.to_string_lossy().into_owned();
    args.extend(["--csv", &d]);
    args.extend(short());
    ok(&args);
    let exported = dir.join("exported");
    ok(&["export", &log, "--csv", &exported.to_string_lossy()]);
    let cars = 2;
    for (f, first) in [
        (
            "bridge.csv",
            vec!["t_s", "midspan_deflection_m", "midspan_acc_ms2"],
        ),
        (
            "cars.csv",
            vec!["t_s", "car1_centre_acc_ms2", "car1_front_acc_ms2"],
        ),
        ("contacts.csv", vec!["t_s", "wheel1_force_n"]),
        (
            "irregularity.csv",
            vec!["t_s", "front_wheel_x_m", "front_wheel_irregularity_m"],
        ),
    ] {
        // The same bytes from the run and from its log.
        let (a, b) = (
            std::fs::read(direct.join(f)).unwrap(),
            std::fs::read(exported.join(f)).unwrap(),
        );
        assert!(a == b, "{f}: run --csv and export differ");
        let (header, rows) = strict_csv(&direct.join(f));
        assert_eq!(header[..first.len()], first[..], "{f}");
        assert!(rows > 100, "{f}: {rows} rows");
    }
    let (h, _) = strict_csv(&direct.join("cars.csv"));
    assert_eq!(h.len(), 1 + 3 * cars);
    let (h, _) = strict_csv(&direct.join("contacts.csv"));
    assert_eq!(h.len(), 1 + 4 * cars);
    // The comfort channel: the running indicators and the final ones per car.
    let (h, rows) = strict_csv(&exported.join("comfort.csv"));
    assert_eq!(
        h,
        [
            "t_s",
            "running",
            "car1_sperling_wz",
            "car1_max_acc_ms2",
            "car2_sperling_wz",
            "car2_max_acc_ms2"
        ]
    );
    assert!(rows >= 1);
}

/// The first step where any exported signal differs (row k = step k).
fn first_differing_row(a: &Path, b: &Path) -> Option<usize> {
    ["contacts.csv", "bridge.csv", "cars.csv", "irregularity.csv"]
        .iter()
        .filter_map(|f| {
            let (x, y) = (
                std::fs::read_to_string(a.join(f)).unwrap(),
                std::fs::read_to_string(b.join(f)).unwrap(),
            );
            x.lines()
                .zip(y.lines())
                .skip(1)
                .position(|(p, q)| p != q)
                .map(|i| i + 1)
        })
        .min()
}

#[test]
fn diff_reports_the_first_step_that_differs() {
    let dir = tmp("diff");
    let a = run_log(&dir, "seed1", &["--in-process", "--seed", "1"]);
    let b = run_log(&dir, "seed2", &["--in-process", "--seed", "2"]);
    let o = railcosim(&["diff", &a, &b]);
    assert_eq!(o.status.code(), Some(1));
    let out = text(&o.stdout);
    assert!(
        out.contains("scenarios differ: track.seed: 1 vs 2"),
        "{out}"
    );
    let step: usize = out
        .split("differ: step ")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no step in: {out}"));
    // Independently: the exported contact forces first differ at that step.
    let (ca, cb) = (dir.join("ca"), dir.join("cb"));
    ok(&["export", &a, "--csv", &ca.to_string_lossy()]);
    ok(&["export", &b, "--csv", &cb.to_string_lossy()]);
    assert_eq!(first_differing_row(&ca, &cb), Some(step), "{out}");
}

#[test]
fn replay_names_the_first_difference() {
    let dir = tmp("tamper");
    let a = run_log(&dir, "a", &["--in-process"]);
    // Change one bit of one recorded wheel displacement and write the log back.
    let mut c = railcosim_log::read(Path::new(&a)).unwrap();
    let k = c
        .messages
        .iter()
        .position(|m| m.topic.ends_with("/wheels") && m.step == 100)
        .unwrap();
    let iteration = railcosim_msgs::peek_header(&c.messages[k].data)
        .unwrap()
        .iteration;
    let write = |c: &railcosim_log::LogContents, name: &str| {
        let t = dir.join(name);
        let meta = [("complete".to_string(), "true".to_string())].into();
        railcosim_log::rewrite(c, &t, meta).unwrap();
        t
    };
    // Wheels: header (16), steps (4), count (8), then 2 steps × 8 wheels of
    // 33 bytes (x_m, w_m, v_ms, Option tag, assumed_force_n). With the
    // master's lookahead the answer for steps 100-101 is used for step 101:
    // change wheel 8 (step 101's first), its w_m.
    assert_eq!(
        railcosim_msgs::peek_header(&c.messages[k].data)
            .unwrap()
            .step,
        100
    );
    let at = 16 + 4 + 8 + 8 * 33 + 8;
    c.messages[k].data[at] ^= 1;
    let t = write(&c, "tampered.mcap");
    let o = railcosim(&["replay", &t.to_string_lossy(), "--node", "vehicle"]);
    assert_eq!(o.status.code(), Some(1));
    let out = text(&o.stdout);
    let expect = format!(
        "step 100, iteration {iteration}, channel vehicle_to_master/cars-1-2/wheels, field wheels[8].w_m"
    );
    assert!(out.contains(&expect), "{out}");
    // The track-bridge node, fed a changed wheel, answers other forces at that
    // step. One ulp of w (~2e-19 m) moves a contact force by ~1 ulp, which the
    // coupling may round away within the step, so this change is 2^24 ulps
    // (~4e-12 m): still far below any physical scale.
    c.messages[k].data[at] ^= 1;
    c.messages[k].data[at + 3] ^= 1;
    let t = write(&c, "tampered-more.mcap");
    // The master notices at once: the next recorded answer's first step
    // (untouched) is not what the vehicle's exact response predicts from
    // the changed one.
    let o = railcosim(&["replay", &t.to_string_lossy(), "--node", "track-bridge"]);
    assert_eq!(o.status.code(), Some(1));
    let out = format!("{}{}", text(&o.stdout), text(&o.stderr));
    assert!(
        out.contains("says its response is exact, but at step 101 wheelset 0 moved"),
        "{out}"
    );
}

#[test]
fn a_killed_logger_leaves_a_log_that_reads_recovers_and_replays() {
    let dir = tmp("killed");
    let log = dir.join("killed.mcap").to_string_lossy().into_owned();
    let id = "killed-logger";
    // Three cars, ~3500 steps: long enough to be hit mid-run.
    let cli = common::cmd(BIN)
        .args([
            "run", "--quiet", "--run-id", id, "--out", &log, "--cars", "3",
        ])
        .args(["--set", "run.approach_m=5", "--set", "run.settling_m=5"])
        .args(["--track-class", "6"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let needle = format!("mcap-logger --run-id {id}");
    let t0 = Instant::now();
    let pid = loop {
        if let Some(p) = common::pids_with(&needle).first() {
            break *p;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "no logger");
        std::thread::sleep(Duration::from_millis(20));
    };
    // Until a few chunks are on disk (flushed every 250 steps).
    let t0 = Instant::now();
    while std::fs::metadata(&log).map(|m| m.len()).unwrap_or(0) < 2_000_000 {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the log does not grow"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::process::Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap();
    let out = cli.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("mcap-logger"));
    // It opens, and says it is incomplete.
    let i = inspect(&log);
    assert_eq!(i["complete"], false);
    assert!(
        i["status"].as_str().unwrap().starts_with("INCOMPLETE"),
        "{i}"
    );
    let last = i["last_step"].as_u64().unwrap();
    assert!(last >= 250, "{i}");
    // A third party's non-seeking reader reads it up to the cut.
    let py = read_with_python("truncated", &log);
    assert!(py["steps"].as_u64().unwrap() >= 250, "{py}");
    // Recover: a finished file with the same messages, still marked incomplete.
    let rec = dir.join("rec.mcap").to_string_lossy().into_owned();
    ok(&["recover", &log, "--out", &rec]);
    let r = inspect(&rec);
    assert_eq!(r["finished_file"], true);
    assert_eq!(r["recovered"], true);
    assert_eq!(r["last_step"], last);
    let py = read_with_python("complete", &rec);
    assert_eq!(py["complete"], "false");
    // And it replays, up to where it stops.
    for node in ["vehicle", "track-bridge"] {
        let out = ok(&["replay", &rec, "--node", node]);
        assert!(
            out.starts_with("identical") && out.contains("incomplete"),
            "{out}"
        );
    }
}

/// `railcosim` under an 8 GB address-space limit: a log that asks for more
/// is an abort here, not a slow machine.
fn railcosim_bounded(args: &[&str]) -> Output {
    let mut c = common::cmd("bash");
    c.args(["-c", "ulimit -v 8388608 && exec \"$@\"", "bash", BIN]);
    c.args(args).output().unwrap()
}

#[test]
fn facts_in_a_log_are_checked_like_live_input() {
    use railcosim_msgs::vehicle_to_master::Hello;
    let dir = tmp("facts");
    let a = run_log(&dir, "a", &["--in-process"]);
    let c = railcosim_log::read(Path::new(&a)).unwrap();
    let write = |c: &railcosim_log::LogContents, name: &str| {
        let t = dir.join(name);
        let meta = [("complete".to_string(), "true".to_string())].into();
        railcosim_log::rewrite(c, &t, meta).unwrap();
        t.to_string_lossy().into_owned()
    };
    let hello_at = c
        .messages
        .iter()
        .position(|m| m.topic.ends_with("/hello"))
        .unwrap();
    let hello: Hello = railcosim_msgs::decode(&c.messages[hello_at].data).unwrap();
    let with_hello = |name: &str, edit: &dyn Fn(&mut Hello)| {
        let mut c = c.clone();
        let mut h = hello.clone();
        edit(&mut h);
        c.messages[hello_at].data = railcosim_msgs::encode(&h);
        write(&c, name)
    };
    let with_scenario = |name: &str, from: &str, to: &str| {
        let mut c = c.clone();
        let toml = c
            .metadata
            .get_mut(railcosim_log::META_SCENARIO)
            .unwrap()
            .get_mut("resolved_toml")
            .unwrap();
        assert!(toml.contains(from), "{from} in {toml}");
        *toml = toml.replacen(from, to, 1);
        write(&c, name)
    };
    // (log, commands, exit code, what the refusal must say)
    let beyond = with_hello("beyond.mcap", &|h| h.first_car = 7);
    let none = with_hello("no-cars.mcap", &|h| h.cars = 0);
    let model = with_hello("model.mcap", &|h| h.static_forces_n[0] += 1.0);
    let cars = with_scenario("cars.mcap", "cars = 2\n", "cars = 4294967295\n");
    let spacing = with_scenario(
        "spacing.mcap",
        "sample_spacing_m = 0.0025\n",
        "sample_spacing_m = 1e-300\n",
    );
    let mut empty = c.clone();
    empty
        .messages
        .retain(|m| !m.topic.starts_with("master_to_vehicle"));
    let empty = write(&empty, "empty.mcap");
    let all: &[&str] = &["vehicle", "track-bridge"];
    let cases: Vec<(&str, &[&str], i32, &str)> = vec![
        (&beyond, all, 2, "cars outside the 2-car train"),
        (&none, all, 2, "cars outside the 2-car train"),
        (&cars, all, 2, "train.cars"),
        (&spacing, all, 2, "track.psd.sample_spacing_m"),
        (&empty, all, 2, "nothing to replay"),
    ];
    for (log, nodes, code, says) in cases {
        for node in nodes.iter() {
            let o = railcosim_bounded(&["replay", log, "--node", node]);
            let out = format!("{}{}", text(&o.stdout), text(&o.stderr));
            assert_eq!(
                o.status.code(),
                Some(code),
                "replay {log} --node {node}: {out}"
            );
            assert!(out.contains(says), "replay {log} --node {node}: {out}");
            assert!(!out.contains("panicked"), "{out}");
        }
        if log != empty {
            let o = railcosim_bounded(&["resume", log, "--in-process", "--quiet"]);
            let out = format!("{}{}", text(&o.stdout), text(&o.stderr));
            assert_eq!(o.status.code(), Some(2), "resume {log}: {out}");
            assert!(!out.contains("panicked"), "{out}");
        }
    }
    // A hello that differs from the rebuilt one names the hello, not a step
    // read from bytes that hold none.
    let o = railcosim_bounded(&["replay", &model, "--node", "vehicle"]);
    let out = format!("{}{}", text(&o.stdout), text(&o.stderr));
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(out.contains("hello, field static_forces_n[0]"), "{out}");
    assert!(!out.contains("iteration"), "{out}");
    let o = railcosim_bounded(&["resume", &model, "--in-process", "--quiet"]);
    let out = format!("{}{}", text(&o.stdout), text(&o.stderr));
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(out.contains("is not the one in the log"), "{out}");
}

#[test]
fn run_and_export_draw_the_five_figures_of_a_run() {
    let dir = tmp("plots");
    let figs = dir.join("run-figs");
    let a = run_log(
        &dir,
        "a",
        &["--in-process", "--plots", &figs.to_string_lossy()],
    );
    let names = [
        "midspan_deflection",
        "deck_acceleration",
        "car_accelerations",
        "contact_forces",
        "weighted_spectrum",
    ];
    for n in names {
        let png = std::fs::read(figs.join(format!("{n}.png"))).unwrap();
        // A PNG of 1200 × 650 (its IHDR), not a blank one: a white page
        // compresses to a few kB, a drawn chart with text and curves to tens.
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{n}");
        let (w, h) = (
            u32::from_be_bytes(png[16..20].try_into().unwrap()),
            u32::from_be_bytes(png[20..24].try_into().unwrap()),
        );
        assert_eq!((w, h), (1200, 650), "{n}");
        assert!(png.len() > 20_000, "{n}.png is {} bytes", png.len());
        let svg = std::fs::read_to_string(figs.join(format!("{n}.svg"))).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.matches("<polyline").count() >= 2,
            "{n}.svg"
        );
    }
    // The same figures from the log alone.
    let again = dir.join("export-figs");
    ok(&["export", &a, "--plots", &again.to_string_lossy()]);
    for n in names {
        assert_eq!(
            std::fs::read(figs.join(format!("{n}.png"))).unwrap(),
            std::fs::read(again.join(format!("{n}.png"))).unwrap(),
            "{n}.png"
        );
    }
    // --plots needs the log it draws from.
    let o = railcosim(&["run", "--in-process", "--no-log", "--plots", "x"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
}

//! The live view, end to end: a real distributed run serves its plot
//! channels over the Foxglove WebSocket protocol; a third-party client (the
//! Python `websockets` package, tests/python/live_view.py, no railcosim
//! code) subscribes before the run starts and records what it is sent; the
//! run's MCAP log, read back with the Python `mcap` package, holds the same
//! channels, schemas and messages, in the same order, with the same times.

mod common;
use common::{python, repo, text, tmp, Proc};

use std::time::Duration;

const BIN: &str = env!("CARGO_BIN_EXE_railcosim");

fn json_of(cmd: &mut std::process::Command, what: &str) -> serde_json::Value {
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{what} failed: {}", text(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn a_live_client_sees_every_sample_the_log_holds() {
    let dir = tmp("live");
    let log = dir.join("live.mcap").to_string_lossy().into_owned();
    let mut run = common::cmd(BIN);
    run.args(["run", "--out", &log, "--cars", "2", "--quiet"])
        .args(common::SHORT_ENDS)
        .args(["--live", "127.0.0.1:0", "--live-wait-clients", "1"]);
    let run = Proc::spawn(run);
    // The monitor prints its URL, then holds the run until a client subscribes.
    let line = run.wait_line("the live view's URL", Duration::from_secs(60), |l| {
        l.contains("live view on ws://")
    });
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("ws://"))
        .unwrap()
        .to_string();
    let got = dir.join("live.json");
    let client = std::process::Command::new(python())
        .arg(repo().join("tests/python/live_view.py"))
        .arg(&url)
        .arg(&got)
        .output()
        .unwrap();
    assert!(
        client.status.success(),
        "the live-view client failed (pip install -r tests/requirements.txt): {}",
        text(&client.stderr)
    );
    let (st, err) = run.finish();
    assert!(st.success(), "the run failed: {err}");

    let live: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&got).unwrap()).unwrap();
    let logged = json_of(
        std::process::Command::new(python())
            .arg(repo().join("tests/python/read_log.py"))
            .args(["plots", &log]),
        "the Python mcap reader",
    );
    let topics = [
        "plot/cars",
        "plot/contact_forces",
        "plot/bridge",
        "plot/irregularity",
        "plot/coupling",
        "plot/comfort",
    ];
    for t in topics {
        // The same channel: encoding, schema name, encoding and text.
        assert_eq!(live["channels"][t], logged["channels"][t], "channel {t}");
        let (a, b) = (
            live["messages"][t].as_array().unwrap(),
            logged["messages"][t].as_array().unwrap(),
        );
        // Every message, in order, with its log time (the simulation time).
        assert_eq!(
            a.len(),
            b.len(),
            "{t}: live {} vs logged {}",
            a.len(),
            b.len()
        );
        for (k, (x, y)) in a.iter().zip(b).enumerate() {
            assert_eq!(x, y, "{t}: message {k} differs");
        }
    }
    // A run of ~2 500 steps, a message per step on each step channel, and
    // the final comfort with every indicator per car.
    let steps = live["messages"]["plot/bridge"].as_array().unwrap().len();
    assert!(steps > 2000, "{steps} steps seen");
    let last = live["messages"]["plot/comfort"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()[1]
        .as_str()
        .unwrap()
        .to_string();
    let last: serde_json::Value = serde_json::from_str(&last).unwrap();
    assert_eq!(last["running"], false);
    assert_eq!(last["cars"].as_array().unwrap().len(), 2);
    assert!(
        last["cars"][0]["centre"]["en12299_wb_rms_ms2"]
            .as_f64()
            .unwrap()
            > 0.0
    );
}

#[test]
fn a_live_view_nobody_opens_gives_up_naming_what_it_waited_for() {
    let o = common::cmd(BIN)
        .args(["run", "--no-log", "--quiet"])
        .args(common::ONE_CAR)
        .args([
            "--live",
            "127.0.0.1:0",
            "--live-wait-clients",
            "1",
            "--live-wait-timeout-s",
            "1",
        ])
        .output()
        .unwrap();
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("waiting for 1 live-view client(s) to subscribe"),
        "{err}"
    );
}

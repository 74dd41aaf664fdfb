//! A bus you can trust: TLS with mutual authentication and access control by
//! role, a router, the default run's per-run secret, liveness both ways, and
//! no process outliving its CLI. Real nodes on real Zenoh sessions, on
//! "hosts" that are network namespaces made here (loopback where they cannot
//! be made, said in the output); the attackers are third-party clients
//! (eclipse-zenoh from PyPI).

mod common;
use common::netns::Hosts;
use common::{pids_with, python, repo, text, tmp, wait_exited, Proc};

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_railcosim");

/// One test at a time: one measures a 2 s bound, one burns the CPU.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}

fn bin(name: &str) -> PathBuf {
    PathBuf::from(BIN).parent().unwrap().join(name)
}

/// One car, class 6, a few thousand steps.
fn scenario() -> Vec<String> {
    ["--set", "train.cars=1"]
        .into_iter()
        .chain(["--set", "run.approach_m=5", "--set", "run.settling_m=5"])
        .chain(["--track-class", "6"])
        .map(String::from)
        .collect()
}

/// The summary without its wall-clock fields.
fn summary(path: &Path) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap();
    v["wall_time_s"] = 0.into();
    v["real_time_factor"] = 0.into();
    v
}

fn in_process(dir: &Path, flags: &[String]) -> serde_json::Value {
    let p = dir.join("in-process.json");
    let out = common::cmd(BIN)
        .args([
            "run",
            "--in-process",
            "--quiet",
            "--no-log",
            "--summary-json",
        ])
        .arg(&p)
        .args(flags)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    summary(&p)
}

fn certs(dir: &Path) -> PathBuf {
    let c = dir.join("certs");
    let out = common::cmd(BIN)
        .args(["certs", "--out"])
        .arg(&c)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    c
}

/// A Zenoh client configuration (JSON) for a third party: TLS with the given
/// certificate files (any may be absent), client mode, fail fast.
fn client_config(
    dir: &Path,
    name: &str,
    endpoint: &str,
    ca: &Path,
    cert: Option<(&Path, &Path)>,
) -> PathBuf {
    let mut tls = serde_json::json!({
        "root_ca_certificate": ca,
        "verify_name_on_connect": false,
        "enable_mtls": true,
    });
    if let Some((pem, key)) = cert {
        tls["connect_certificate"] = serde_json::json!(pem);
        tls["connect_private_key"] = serde_json::json!(key);
    }
    let c = serde_json::json!({
        "mode": "client",
        "connect": {"endpoints": [endpoint], "timeout_ms": 3000, "exit_on_failure": true},
        "scouting": {"multicast": {"enabled": false}},
        "transport": {"link": {"tls": tls}},
    });
    let p = dir.join(format!("{name}.json5"));
    std::fs::write(&p, c.to_string()).unwrap();
    p
}

/// The third party of tests/python/inject.py.
fn injector(hosts: &Hosts, host: usize, config: &Path, run: &str) -> Proc {
    let mut c = hosts.cmd(host, python());
    c.arg(repo().join("tests/python/inject.py"))
        .arg(config)
        .arg(run);
    Proc::spawn(c)
}

/// Start a node on a host; `flags` after the binary.
fn node(hosts: &Hosts, host: usize, name: &str, flags: &[String]) -> Proc {
    let mut c = hosts.cmd(host, bin(name));
    c.args(flags);
    Proc::spawn(c)
}

/// `railcosim router` under TLS on a host, listening on a free port.
fn tls_router(hosts: &Hosts, host: usize, tls: &str) -> Proc {
    let listen = format!("tls/{}:0", hosts.addr(host));
    node(
        hosts,
        host,
        "railcosim",
        &strings(&["router", "--listen", &listen, "--tls", tls]),
    )
}

fn strings(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

/// Wait for a node to end; it must succeed.
fn finish_ok(p: Proc, what: &str) -> String {
    let (st, err) = p.finish();
    assert!(st.success(), "{what} failed ({st}):\n{err}");
    err
}

/// Four hosts: router, master, vehicle, monitor + logger. A TLS run with
/// mutual authentication, peer-to-peer and then routed (every node a client
/// of the router), each the same bits as the in-process run; the log is
/// complete.
#[test]
fn tls_runs_peer_and_routed_give_the_in_process_bits() {
    let _serial = serial();
    let dir = tmp("tls");
    let certs = certs(&dir);
    let tls = certs.to_string_lossy().into_owned();
    let hosts = Hosts::new("tls", 4);
    let (router_h, master_h, vehicle_h, obs_h) = (0, 1, 2, 3);
    let reference = in_process(&dir, &scenario());
    for routed in [false, true] {
        let run = if routed { "tls-routed" } else { "tls-peer" };
        let sum = dir.join(format!("{run}.json"));
        let log = dir.join(format!("{run}.mcap"));
        let _router;
        let (master_bus, client_bus): (Vec<String>, Vec<String>);
        let master;
        if routed {
            let r = tls_router(&hosts, router_h, &tls);
            let ep = r.endpoint();
            _router = Some(r);
            client_bus = strings(&["--mode", "client", "--connect", &ep]);
            master_bus = client_bus.clone();
        } else {
            _router = None;
            master_bus = strings(&["--listen", &format!("tls/{}:0", hosts.addr(master_h))]);
            client_bus = Vec::new();
        }
        let mut m = strings(&["--run-id", run, "--tls", &tls]);
        m.extend(master_bus);
        m.extend(strings(&[
            "--wait-for",
            "comfort-monitor,mcap-logger",
            "--summary-json",
            &sum.to_string_lossy(),
        ]));
        m.extend(scenario());
        let mp = node(&hosts, master_h, "track-bridge-node", &m);
        let client_bus = if routed {
            client_bus
        } else {
            strings(&["--connect", &mp.endpoint()])
        };
        master = mp;
        let with = |extra: &[String]| -> Vec<String> {
            let mut v = strings(&["--run-id", run, "--tls", &tls]);
            v.extend(client_bus.clone());
            v.extend(extra.iter().cloned());
            v
        };
        let vehicle = node(&hosts, vehicle_h, "vehicle-node", &with(&scenario()));
        let monitor = node(
            &hosts,
            obs_h,
            "comfort-monitor",
            &with(&strings(&[
                "--dt",
                "4e-4",
                "--out",
                &dir.join("c.json").to_string_lossy(),
            ])),
        );
        let logger = node(
            &hosts,
            obs_h,
            "mcap-logger",
            &with(&strings(&["--out", &log.to_string_lossy()])),
        );
        finish_ok(master, &format!("{run}: track-bridge-node"));
        finish_ok(vehicle, &format!("{run}: vehicle-node"));
        finish_ok(monitor, &format!("{run}: comfort-monitor"));
        finish_ok(logger, &format!("{run}: mcap-logger"));
        assert_eq!(summary(&sum), reference, "{run}: not the in-process bits");
        let out = common::cmd(BIN).arg("inspect").arg(&log).output().unwrap();
        assert!(
            out.status.success() && text(&out.stdout).contains("complete"),
            "{run}: {}{}",
            text(&out.stdout),
            text(&out.stderr)
        );
    }
}

/// Through a TLS router: a client without a certificate, or with one from
/// another CA, cannot connect; a client with a valid certificate of the
/// wrong role (the monitor's) gets in but cannot publish: its full Python
/// vehicle says hello first and is never heard, its forged End, wheels and
/// steps reach no one. The run finishes with the real vehicle and the
/// in-process bits.
#[test]
fn without_the_right_certificate_no_one_joins_or_publishes() {
    let _serial = serial();
    let dir = tmp("acl");
    let certs = certs(&dir);
    let tls = certs.to_string_lossy().into_owned();
    let other = dir.join("other");
    std::fs::create_dir_all(&other).unwrap();
    let other_ca = {
        let out = common::cmd(BIN)
            .args(["certs", "--out"])
            .arg(other.join("c"))
            .output()
            .unwrap();
        assert!(out.status.success());
        other.join("c")
    };
    let hosts = Hosts::new("acl", 3);
    let (router_h, run_h, evil_h) = (0, 1, 2);
    let router = tls_router(&hosts, router_h, &tls);
    let ep = router.endpoint();
    let run = "acl";
    let sum = dir.join("acl.json");
    let bus = |extra: &[&str]| -> Vec<String> {
        let mut v = strings(&[
            "--run-id",
            run,
            "--tls",
            &tls,
            "--mode",
            "client",
            "--connect",
            &ep,
        ]);
        v.extend(strings(extra));
        v
    };
    let mut m = bus(&[
        "--wait-for",
        "comfort-monitor",
        "--summary-json",
        &sum.to_string_lossy(),
    ]);
    m.extend(scenario());
    let master = node(&hosts, run_h, "track-bridge-node", &m);
    let monitor = node(&hosts, run_h, "comfort-monitor", &bus(&["--dt", "4e-4"]));

    // No certificate; another CA's vehicle certificate: refused.
    let ca = certs.join("ca.pem");
    for (name, cfg) in [
        ("none", client_config(&dir, "none", &ep, &ca, None)),
        (
            "other-ca",
            client_config(
                &dir,
                "other-ca",
                &ep,
                &ca,
                Some((&other_ca.join("vehicle.pem"), &other_ca.join("vehicle.key"))),
            ),
        ),
    ] {
        let p = injector(&hosts, evil_h, &cfg, run);
        let (st, err) = p.finish();
        assert_eq!(st.code(), Some(3), "{name}: expected a refusal:\n{err}");
        assert!(err.contains("refused"), "{name}: {err}");
    }
    // The monitor's certificate: in, but only for the monitor's keys.
    let wrong = client_config(
        &dir,
        "wrong-role",
        &ep,
        &ca,
        Some((
            &certs.join("comfort-monitor.pem"),
            &certs.join("comfort-monitor.key"),
        )),
    );
    let inject = injector(&hosts, evil_h, &wrong, run);
    inject.wait_line("the injector connected", Duration::from_secs(30), |l| {
        l == "connected"
    });
    let mut evil = hosts.cmd(evil_h, python());
    evil.arg(repo().join("examples/python-vehicle/railcosim_vehicle.py"))
        .args(["--run-id", run, "--zenoh-config"])
        .arg(&wrong)
        .args(["--timeout-s", "60"]);
    let evil = Proc::spawn(evil);
    evil.wait_line("the forged vehicle's hello", Duration::from_secs(30), |l| {
        l.contains("saying hello")
    });
    let vehicle = node(&hosts, run_h, "vehicle-node", &{
        let mut v = bus(&[]);
        v.extend(scenario());
        v
    });
    finish_ok(master, "track-bridge-node");
    finish_ok(vehicle, "vehicle-node");
    finish_ok(monitor, "comfort-monitor");
    let got = summary(&sum);
    assert_eq!(
        got["vehicle"], "vehicle sks300",
        "the forged vehicle joined"
    );
    assert_eq!(got, in_process(&dir, &scenario()));
    drop(inject);
    drop(evil);
}

/// A default `railcosim run` (plain TCP on loopback, the per-run secret): a
/// local process that knows its run id and its port cannot connect, neither
/// without credentials nor with a guessed password, and the run's bits are
/// unchanged.
#[test]
fn a_default_run_cannot_be_joined_by_another_local_process() {
    let _serial = serial();
    let dir = tmp("secret");
    let run = format!("secret-{}", std::process::id());
    let sum = dir.join("run.json");
    let mut c = common::cmd(BIN);
    c.args([
        "run",
        "--no-log",
        "--report-every",
        "100",
        "--run-id",
        &run,
        "--summary-json",
    ])
    .arg(&sum)
    .args(scenario());
    let cli = Proc::spawn(c);
    cli.wait_line("step 100", Duration::from_secs(60), |l| {
        l.contains("step 100 ")
    });
    // The attacker's view: the master's pid and port from /proc.
    let master = pids_with(&format!("track-bridge-node --run-id {run}"));
    assert_eq!(master.len(), 1, "{master:?}");
    let port = listening_port(master[0]).expect("the master's port");
    for (name, auth) in [
        ("no credentials", serde_json::Value::Null),
        (
            "a guessed password",
            serde_json::json!({"usrpwd": {"user": "vehicle", "password": "guess"}}),
        ),
    ] {
        let mut cfg = serde_json::json!({
            "mode": "peer",
            "listen": {"endpoints": []},
            "connect": {"endpoints": [format!("tcp/127.0.0.1:{port}")], "timeout_ms": 3000,
                        "exit_on_failure": true},
            "scouting": {"multicast": {"enabled": false}},
        });
        if !auth.is_null() {
            cfg["transport"] = serde_json::json!({"auth": auth});
        }
        let p = dir.join("attacker.json5");
        std::fs::write(&p, cfg.to_string()).unwrap();
        let mut c = Command::new(python());
        c.arg(repo().join("tests/python/inject.py"))
            .arg(&p)
            .arg(&run);
        let (st, err) = Proc::spawn(c).finish();
        assert_eq!(st.code(), Some(3), "{name}: the attacker got in:\n{err}");
    }
    finish_ok(cli, "railcosim run");
    assert_eq!(summary(&sum), in_process(&dir, &scenario()));
}

/// The port a process listens on (TCP, from /proc/PID/net/tcp and its fds).
fn listening_port(pid: u32) -> Option<u16> {
    let inodes: Vec<String> = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .ok()?
        .flatten()
        .filter_map(|e| std::fs::read_link(e.path()).ok())
        .filter_map(|l| {
            let l = l.to_string_lossy().into_owned();
            l.strip_prefix("socket:[")?
                .strip_suffix(']')
                .map(str::to_string)
        })
        .collect();
    let tcp = std::fs::read_to_string(format!("/proc/{pid}/net/tcp")).ok()?;
    tcp.lines().skip(1).find_map(|line| {
        let f: Vec<&str> = line.split_whitespace().collect();
        (f.len() > 9 && f[3] == "0A" && inodes.iter().any(|i| i == f[9]))
            .then(|| u16::from_str_radix(f[1].split(':').nth(1)?, 16).ok())
            .flatten()
    })
}

/// A hung master (SIGSTOP) is reported by the vehicle and the monitor
/// within 2 s, naming the lease.
#[test]
fn a_hung_master_is_reported_within_two_seconds() {
    let _serial = serial();
    let run = format!("hung-{}", std::process::id());
    let long: Vec<String> = strings(&["--set", "train.cars=3", "--speed-kmh", "100"]);
    let mut m = strings(&[
        "--run-id",
        &run,
        "--listen",
        "tcp/127.0.0.1:0",
        "--wait-for",
        "comfort-monitor",
        "--report-every",
        "200",
    ]);
    m.extend(long.clone());
    let local = |name: &str, flags: &[String]| {
        let mut c = common::cmd(bin(name));
        c.args(flags);
        Proc::spawn(c)
    };
    let master = local("track-bridge-node", &m);
    let ep = master.endpoint();
    let mut v = strings(&["--run-id", &run, "--connect", &ep]);
    v.extend(long);
    let vehicle = local("vehicle-node", &v);
    let monitor = local(
        "comfort-monitor",
        &strings(&["--run-id", &run, "--connect", &ep, "--dt", "4e-4"]),
    );
    master.wait_line("step 200", Duration::from_secs(60), |l| {
        l.contains("step 200 ")
    });
    // SAFETY: kill(2) on our child.
    unsafe {
        libc::kill(master.child.id() as libc::pid_t, libc::SIGSTOP);
    }
    let stopped = Instant::now();
    for (p, what) in [(&vehicle, "vehicle-node"), (&monitor, "comfort-monitor")] {
        let line = p.wait_line(
            &format!("{what}'s report of the lost master"),
            Duration::from_secs(10),
            |l| l.contains("track-bridge node lost"),
        );
        let after = stopped.elapsed();
        assert!(
            after < Duration::from_secs(2),
            "{what} took {after:?}: {line}"
        );
        assert!(
            line.contains("lease is 1000 ms") && line.contains("--lease-ms"),
            "{line}"
        );
    }
    unsafe {
        libc::kill(master.child.id() as libc::pid_t, libc::SIGKILL);
    }
}

/// 50 consecutive short runs with the Python example vehicle while two
/// processes burn the CPU: every one finishes (the start-up race of
/// issue 18 failed about 1 run in 4 here).
#[test]
fn fifty_short_runs_with_the_python_vehicle_under_load_all_finish() {
    let _serial = serial();
    let burners: Vec<Proc> = (0..2)
        .map(|_| {
            let mut c = Command::new("sh");
            c.args(["-c", "while :; do :; done"]);
            Proc::spawn(c)
        })
        .collect();
    let vehicle = format!(
        "{} {} --run-id {{run_id}} --zenoh-config {{zenoh_config}}",
        python(),
        repo()
            .join("examples/python-vehicle/railcosim_vehicle.py")
            .display()
    );
    for i in 0..50 {
        let out = common::cmd(BIN)
            .args([
                "run",
                "--quiet",
                "--no-log",
                "--speed-kmh",
                "400",
                "--cars",
                "1",
            ])
            .args(["--set", "run.approach_m=1", "--set", "run.settling_m=1"])
            // What this test is for is each run's start-up and end under
            // load (the handshake's races): 100 steps of each show them.
            .args(["--set", "run.stop_after_steps=100"])
            .args(["--vehicle-cmd", &vehicle])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "run {i} of 50 failed:\n{}",
            text(&out.stderr)
        );
    }
    drop(burners);
}

/// SIGTERM to `railcosim run` stops the whole run cleanly and still prints
/// the summary of what was computed; SIGKILL to it leaves nothing behind
/// either. With and without `exec` in `--vehicle-cmd` (a shell between the
/// CLI and the vehicle), no process of the run survives.
#[test]
fn no_process_of_a_run_survives_its_cli() {
    let _serial = serial();
    let script = repo().join("examples/python-vehicle/railcosim_vehicle.py");
    for (exec, signal) in [
        ("", libc::SIGTERM),
        ("exec ", libc::SIGTERM),
        ("", libc::SIGKILL),
    ] {
        let run = format!("survive-{}-{signal}-{}", std::process::id(), exec.len());
        let vehicle = format!(
            "{exec}{} {} --run-id {{run_id}} --zenoh-config {{zenoh_config}}",
            python(),
            script.display()
        );
        let mut c = common::cmd(BIN);
        c.args(["run", "--report-every", "100", "--run-id", &run])
            .args(["--cars", "3", "--speed-kmh", "100"])
            .args(["--vehicle-cmd", &vehicle]);
        let cli = Proc::spawn(c);
        cli.wait_line("step 100", Duration::from_secs(60), |l| {
            l.contains("step 100 ")
        });
        assert!(!pids_with(&run).is_empty());
        // SAFETY: kill(2) on our child.
        unsafe {
            libc::kill(cli.child.id() as libc::pid_t, signal);
        }
        let (st, err, out) = cli.finish_with_stdout();
        if signal == libc::SIGTERM {
            assert_eq!(st.code(), Some(1), "{err}");
            assert!(
                err.contains("interrupted: the run stopped at step"),
                "{err}"
            );
            assert!(
                out.contains("steps of 0.0004 s"),
                "no summary printed:\n{out}\n{err}"
            );
        }
        // The run's processes end on their own (process groups, PDEATHSIG,
        // a lost master seen within 2 s): wait for the event, bounded.
        assert!(
            wait_exited(&pids_with(&run), Duration::from_secs(15)),
            "{exec}{signal}: still running after the CLI: {:?}",
            pids_with(&run)
        );
    }
}

/// launch-scripts/distributed.sh as the docs say to use it for a secured,
/// routed multi-host run (here every "host" is loopback): the router role
/// first, then master, vehicle, monitor and logger with TLS=DIR and
/// ROUTED=1; the same bits as the in-process run.
#[test]
fn distributed_sh_runs_a_secured_routed_run() {
    let _serial = serial();
    let dir = tmp("script");
    let certs = certs(&dir);
    let script = repo().join("launch-scripts/distributed.sh");
    let b = PathBuf::from(BIN).parent().unwrap().to_path_buf();
    let role = |name: &str, at: &str, extra: &[String]| -> Proc {
        let mut c = Command::new("bash");
        c.arg(&script)
            .args([name, at])
            .args(extra)
            .env("B", &b)
            .env("RUN", "script")
            .env("TLS", &certs)
            .env("ROUTED", "1")
            .env("SUMMARY", dir.join("summary.json"));
        Proc::spawn(c)
    };
    let router = role("router", "127.0.0.1:0", &[]);
    let at = router.endpoint().trim_start_matches("tls/").to_string();
    let master = role("master", &at, &scenario());
    let vehicle = role("vehicle", &at, &scenario());
    let monitor = role("monitor", &at, &[]);
    let log = dir.join("script.mcap");
    let logger = role("logger", &at, &strings(&["--out", &log.to_string_lossy()]));
    finish_ok(master, "distributed.sh master");
    finish_ok(vehicle, "distributed.sh vehicle");
    finish_ok(monitor, "distributed.sh monitor");
    finish_ok(logger, "distributed.sh logger");
    assert_eq!(
        summary(&dir.join("summary.json")),
        in_process(&dir, &scenario())
    );
}

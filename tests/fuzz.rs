//! Fuzzing that stays (issue 14): property tests (proptest) over every input
//! railcosim takes from outside — the message decoders, the scenario loader
//! and its overrides, the log reader — seeded with real inputs (a real run's
//! log and every message in it, the default scenario) and mutated; and the
//! corpus in tests/corpus/, every input that once crashed, aborted or hung a
//! command, replayed on every run.
//!
//! The property is the contract of README: an input is taken or refused with
//! an error, never a panic, an abort or unbounded work; a damaged log never
//! yields a message that was not written. Bounded: `RAILCOSIM_FUZZ_CASES`
//! (default 1000) cases per target (4000 for the message decoders, 125 for
//! whole logs), about 10 s in all here; raise it for a
//! longer hunt. A failing case is shrunk and printed by proptest: add it to
//! the corpus.

mod common;
use common::{repo, text, tmp};

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use railcosim_msgs::master_to_logger::{Checkpoint, Journal};
use railcosim_msgs::master_to_vehicle::{Advance, Commit, Welcome};
use railcosim_msgs::to_monitor::{End, Step, Steps};
use railcosim_msgs::vehicle_to_master::{Committed, Hello, Wheels};
use railcosim_msgs::{decode, encode, Message};
use railcosim_scenario::Scenario;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const BIN: &str = env!("CARGO_BIN_EXE_railcosim");

fn cases() -> u32 {
    std::env::var("RAILCOSIM_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000)
}

fn runner(cases: u32) -> TestRunner {
    TestRunner::new(Config {
        cases,
        // Failures are reported with their input; the corpus is ours.
        failure_persistence: None,
        ..Config::default()
    })
}

fn corpus(kind: &str) -> Vec<PathBuf> {
    let dir = repo().join("tests/corpus").join(kind);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file() && p.file_name().unwrap() != "README.md")
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no corpus in {}", dir.display());
    files
}

/// A real log: two cars on a short crossing, in process (~1 s), with a
/// checkpoint every 200 steps so that the checkpoint channel is in it.
fn real_log() -> &'static (PathBuf, Vec<u8>) {
    static LOG: OnceLock<(PathBuf, Vec<u8>)> = OnceLock::new();
    LOG.get_or_init(|| {
        let dir = tmp("fuzz");
        let p = dir.join("seed.mcap");
        let mut args: Vec<String> = [
            "run",
            "--in-process",
            "--quiet",
            "--cars",
            "2",
            "--set",
            "run.checkpoint_every=200",
            "--out",
        ]
        .map(String::from)
        .to_vec();
        args.push(p.to_string_lossy().into());
        args.extend(common::SHORT_ENDS.map(String::from));
        let o = common::cmd(BIN).args(&args).output().unwrap();
        assert!(o.status.success(), "{}", text(&o.stderr));
        let bytes = std::fs::read(&p).unwrap();
        (p, bytes)
    })
}

// ---------------------------------------------------------------- messages

/// Decode `bytes` as `M`: refused, or a message that encodes to a payload
/// that decodes to itself (nothing accepted that the sender could not have
/// sent).
fn decode_as<M: Message + PartialEq + std::fmt::Debug>(bytes: &[u8]) {
    if let Ok(m) = decode::<M>(bytes) {
        // The layout is canonical: what was taken is what was sent.
        assert_eq!(encode(&m), bytes, "{} re-encodes differently", M::NAME);
        let shown = format!("{m:?}");
        let numbers = without_strings(&shown);
        assert!(
            !numbers.contains("NaN") && !numbers.contains("inf"),
            "{} takes a non-finite number: {shown}",
            M::NAME
        );
    }
}

/// A Debug text without its string literals (a summary's JSON may say "inf").
fn without_strings(debug: &str) -> String {
    let (mut out, mut quoted, mut escaped) = (String::new(), false, false);
    for c in debug.chars() {
        match (quoted, escaped, c) {
            (true, true, _) => escaped = false,
            (true, false, '\\') => escaped = true,
            (_, false, '"') => quoted = !quoted,
            (false, _, c) => out.push(c),
            _ => {}
        }
    }
    out
}

/// Every decoder a node runs on what arrives from the bus.
fn decode_everything(bytes: &[u8]) {
    decode_as::<Hello>(bytes);
    decode_as::<Welcome>(bytes);
    decode_as::<Advance>(bytes);
    decode_as::<Wheels>(bytes);
    decode_as::<Commit>(bytes);
    decode_as::<Committed>(bytes);
    decode_as::<Step>(bytes);
    decode_as::<Steps>(bytes);
    decode_as::<End>(bytes);
    decode_as::<Journal>(bytes);
    decode_as::<Checkpoint>(bytes);
    let _ = railcosim_msgs::peek_header(bytes);
    let _ = railcosim_msgs::logger_to_master::LoggerDone::from_json(bytes);
    let _ = railcosim_msgs::master_to_nodes::ScenarioReply::from_json(bytes);
}

/// What a careless or hostile sender does to a payload.
#[derive(Debug, Clone)]
enum Edit {
    /// Flip bit `bit` of the byte at (fraction of the length) `at`.
    Flip { at: f64, bit: u8 },
    /// Write a u64 there: a length or count field gone wild.
    Length { at: f64, value: u64 },
    /// Cut the payload there.
    Cut { at: f64 },
    /// Append bytes.
    Append(Vec<u8>),
}

fn edit() -> impl Strategy<Value = Edit> {
    let wild = prop_oneof![
        Just(u64::MAX),
        Just(u64::MAX - 8),
        Just(1u64 << 62),
        Just(1u64 << 40),
        Just(1u64 << 24),
        0u64..1 << 20,
    ];
    prop_oneof![
        4 => (0.0..1.0f64, 0u8..8).prop_map(|(at, bit)| Edit::Flip { at, bit }),
        2 => (0.0..1.0f64, wild).prop_map(|(at, value)| Edit::Length { at, value }),
        1 => (0.0..1.0f64).prop_map(|at| Edit::Cut { at }),
        1 => proptest::collection::vec(any::<u8>(), 1..64).prop_map(Edit::Append),
    ]
}

fn apply(bytes: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for e in edits {
        let at = |f: f64, n: usize| ((f * b.len() as f64) as usize).min(b.len().saturating_sub(n));
        match e {
            Edit::Flip { at: f, bit } if !b.is_empty() => {
                let i = at(*f, 1);
                b[i] ^= 1 << bit;
            }
            Edit::Length { at: f, value } if b.len() >= 8 => {
                let i = at(*f, 8);
                b[i..i + 8].copy_from_slice(&value.to_le_bytes());
            }
            Edit::Cut { at: f } => {
                let i = at(*f, 0);
                b.truncate(i);
            }
            Edit::Append(x) => b.extend_from_slice(x),
            _ => {}
        }
    }
    b
}

/// Every distinct message type's payload in the real log (one of each kind
/// of topic), as seeds.
fn message_seeds() -> Vec<Vec<u8>> {
    let c = railcosim_log::read(&real_log().0).unwrap();
    let mut seen = BTreeSet::new();
    let mut seeds = Vec::new();
    for m in &c.messages {
        if m.topic.starts_with("plot/") {
            continue;
        }
        let kind = railcosim_log::message_type(&m.topic);
        // A few of each: the first ones and a later one differ in shape.
        if seen.insert((kind, m.data.len().min(4096) / 64)) && seeds.len() < 200 {
            seeds.push(m.data.clone());
        }
    }
    let kinds: BTreeSet<&str> = c
        .messages
        .iter()
        .map(|m| railcosim_log::message_type(&m.topic))
        .collect();
    for k in [
        "Hello",
        "Welcome",
        "Advance",
        "Wheels",
        "Commit",
        "Committed",
        "Step",
        "Checkpoint",
    ] {
        assert!(kinds.contains(k), "the seed log has no {k}: {kinds:?}");
    }
    seeds
}

#[test]
fn fuzz_message_decoders() {
    let seeds = message_seeds();
    let n = seeds.len();
    let strategy = (0..n, proptest::collection::vec(edit(), 1..6));
    runner(cases() * 4)
        .run(&strategy, |(i, edits)| {
            decode_everything(&apply(&seeds[i], &edits));
            Ok(())
        })
        .unwrap();
    // And bytes from nowhere.
    runner(cases() * 4)
        .run(&proptest::collection::vec(any::<u8>(), 0..512), |b| {
            decode_everything(&b);
            Ok(())
        })
        .unwrap();
}

#[test]
fn corpus_of_messages_is_refused() {
    // Each file is a payload that once stopped a run; every decoder refuses
    // it (none of them is a message anyone could send).
    for f in corpus("messages") {
        let b = std::fs::read(&f).unwrap();
        decode_everything(&b);
        assert!(
            decode::<Hello>(&b).is_err()
                && decode::<Advance>(&b).is_err()
                && decode::<Journal>(&b).is_err(),
            "{} decodes",
            f.display()
        );
    }
    // The 2 MB hello of issue 14, made here rather than kept.
    let big: Vec<u8> = [3, 0, 0, 0]
        .into_iter()
        .chain(vec![0xff; 2 << 20])
        .collect();
    assert!(decode::<Hello>(&big).is_err());
}

// ---------------------------------------------------------------- scenarios

/// Values a hand-edited scenario may hold, in TOML.
fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("1e-12".to_string()),
        Just("1e-300".to_string()),
        Just("1e300".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("99999999999999999999999".to_string()),
        Just("4294967295".to_string()),
        Just("\"x\"".to_string()),
        Just("true".to_string()),
        Just("[]".to_string()),
        Just("{}".to_string()),
        (-1e6..1e6f64).prop_map(|x| format!("{x:e}")),
        (0i64..100_000).prop_map(|x| x.to_string()),
    ]
}

/// Every `key = value` line of the default scenario: (line index, key path).
fn scenario_lines() -> Vec<(usize, String)> {
    let mut section = String::new();
    let mut out = Vec::new();
    for (i, line) in railcosim_scenario::DEFAULT_SCENARIO_TOML
        .lines()
        .enumerate()
    {
        let t = line.trim();
        if let Some(s) = t.strip_prefix('[') {
            section = s.trim_end_matches(']').trim().to_string();
        } else if let Some((k, _)) = t.split_once('=') {
            if !t.starts_with('#') {
                out.push((i, format!("{section}.{}", k.trim())));
            }
        }
    }
    assert!(out.len() > 30);
    out
}

/// Load `text` with `overrides`: taken, or refused with a message; if
/// taken, its work is within the default limits (validation said so).
fn load(text: &str, overrides: &[String]) {
    if let Ok(s) = Scenario::from_toml_str(text, overrides) {
        let (e, l) = (s.estimate(), railcosim_scenario::Limits::default());
        assert!(
            e.steps <= l.max_steps as f64 && e.memory_bytes <= l.max_memory_bytes as f64,
            "taken beyond the limits: {e:?}"
        );
    }
}

#[test]
fn fuzz_scenario_files() {
    let lines: Vec<String> = railcosim_scenario::DEFAULT_SCENARIO_TOML
        .lines()
        .map(String::from)
        .collect();
    let keyed = scenario_lines();
    let n = keyed.len();
    #[derive(Debug, Clone)]
    enum Change {
        Value(usize, String),
        Drop(usize),
        Repeat(usize),
        Bytes(f64, Vec<u8>),
    }
    let change = prop_oneof![
        4 => (0..n, value()).prop_map(|(i, v)| Change::Value(i, v)),
        1 => (0..n).prop_map(Change::Drop),
        1 => (0..n).prop_map(Change::Repeat),
        1 => (0.0..1.0f64, proptest::collection::vec(any::<u8>(), 1..8))
            .prop_map(|(at, b)| Change::Bytes(at, b)),
    ];
    runner(cases())
        .run(&proptest::collection::vec(change, 1..5), |changes| {
            let mut l = lines.clone();
            let mut extra: Vec<(usize, String)> = Vec::new();
            for c in &changes {
                match c {
                    Change::Value(i, v) => {
                        let (at, key) = &keyed[*i];
                        let k = key.rsplit('.').next().unwrap();
                        l[*at] = format!("{k} = {v}");
                    }
                    Change::Drop(i) => l[keyed[*i].0] = String::new(),
                    Change::Repeat(i) => extra.push((keyed[*i].0, l[keyed[*i].0].clone())),
                    Change::Bytes(..) => {}
                }
            }
            for (at, line) in extra {
                l.insert(at, line);
            }
            let mut text = l.join("\n");
            for c in &changes {
                if let Change::Bytes(f, b) = c {
                    let mut raw = text.into_bytes();
                    let at = ((f * raw.len() as f64) as usize).min(raw.len());
                    raw.splice(at..at, b.iter().copied());
                    text = String::from_utf8_lossy(&raw).into_owned();
                }
            }
            load(&text, &[]);
            Ok(())
        })
        .unwrap();
}

#[test]
fn fuzz_scenario_overrides() {
    let keyed = scenario_lines();
    let n = keyed.len();
    let key = prop_oneof![
        8 => (0..n).prop_map(move |i| keyed[i].1.clone()),
        1 => "[a-z_.]{0,24}",
        1 => Just("run".to_string()),
        1 => Just("run.dt_s.x".to_string()),
    ];
    let one = prop_oneof![
        8 => (key, value()).prop_map(|(k, v)| format!("{k}={}", v.trim_matches('"'))),
        1 => "[ -~]{0,40}",
    ];
    runner(cases())
        .run(&proptest::collection::vec(one, 1..4), |o| {
            load(railcosim_scenario::DEFAULT_SCENARIO_TOML, &o);
            Ok(())
        })
        .unwrap();
}

/// `railcosim ARGS` under an 8 GB address-space limit (an input that asks
/// for more aborts here rather than swapping), killed if it has not ended
/// within `DEADLINE`: (exit code, stderr).
fn bounded(args: &[&str]) -> (Option<i32>, String) {
    const DEADLINE: std::time::Duration = std::time::Duration::from_secs(60);
    let mut c = common::cmd("bash");
    c.args(["-c", "ulimit -v 8388608 && exec \"$@\"", "bash", BIN])
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    let mut child = c.spawn().unwrap();
    let err = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut { err }, &mut s).unwrap();
        s
    });
    // Its exit, waited for on a pidfd (an event, not a poll).
    if !common::wait_exited(&[child.id()], DEADLINE) {
        let _ = child.kill();
        panic!("railcosim {args:?} did not end within {DEADLINE:?}");
    }
    let status = child.wait().unwrap();
    (status.code(), reader.join().unwrap())
}

#[test]
fn corpus_of_overrides_is_refused_naming_the_field() {
    // Each line `FIELD=VALUE` once validated and then aborted, hung or named
    // nothing: alone on the default scenario it is refused, naming FIELD.
    for f in corpus("overrides") {
        for line in std::fs::read_to_string(&f).unwrap().lines() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let field = line.split('=').next().unwrap();
            match Scenario::from_toml_str(railcosim_scenario::DEFAULT_SCENARIO_TOML, &[line.into()])
            {
                Ok(_) => panic!("{}: `{line}` is taken", f.display()),
                Err(e) => assert!(
                    e.to_string().contains(field),
                    "{}: `{line}`: {e}",
                    f.display()
                ),
            }
            // And the command a user types: exit 2, the field named.
            let (code, err) = bounded(&["run", "--in-process", "--no-log", "--set", line]);
            assert!(
                code == Some(2) && err.contains(field),
                "run --set {line}: {code:?} {err}"
            );
        }
    }
}

// ---------------------------------------------------------------- logs

/// Read `bytes` as a log: refused, or read as far as it is sound, with no
/// message that the writer did not write; what a command does next with it
/// (the scenario, the resume point) refuses or works, never panics.
fn read_log(bytes: &[u8], path: &Path, written: &BTreeSet<(String, Vec<u8>)>) {
    std::fs::write(path, bytes).unwrap();
    let Ok(c) = railcosim_log::read(path) else {
        return;
    };
    for m in &c.messages {
        assert!(
            written.contains(&(m.topic.clone(), m.data.clone())),
            "a message read from a damaged log was never written: {} at step {}",
            m.topic,
            m.step
        );
    }
    if let Ok(s) = railcosim_log::scenario_of(&c) {
        let _ = railcosim_log::resume_point(&c);
        let _ = s.digest();
    }
    let _ = railcosim_log::inspect::inspect(&c);
    let _ = railcosim_log::read_head(path);
}

#[test]
fn fuzz_the_log_reader() {
    let (p, good) = real_log();
    let written: BTreeSet<(String, Vec<u8>)> = railcosim_log::read(p)
        .unwrap()
        .messages
        .into_iter()
        .map(|m| (m.topic, m.data))
        .collect();
    let dir = tmp("fuzz-logs");
    let q = dir.join("mutated.mcap");
    // Few cases: each reads (and decompresses) a whole log.
    runner((cases() / 8).max(8))
        .run(&proptest::collection::vec(edit(), 1..4), |edits| {
            read_log(&apply(good, &edits), &q, &written);
            Ok(())
        })
        .unwrap();
}

#[test]
fn corpus_of_logs_reads_as_far_as_it_is_sound() {
    // Each file once aborted or panicked every log command. Each command
    // now exits 1 or 2 naming the file, or reads it (exit 0); never 101/134.
    let out = tmp("fuzz-corpus-export");
    let out = out.to_string_lossy();
    for f in corpus("logs") {
        let path = f.to_string_lossy().into_owned();
        for args in [
            vec!["inspect", &path],
            vec!["replay", &path, "--node", "vehicle"],
            vec!["replay", &path, "--node", "track-bridge"],
            vec!["export", &path, "--csv", &out],
            vec!["resume", &path, "--in-process", "--no-log"],
        ] {
            let (code, err) = bounded(&args);
            assert!(
                matches!(code, Some(0..=2)) && !err.contains("panicked"),
                "{args:?}: exit {code:?}: {err}"
            );
            if args[0] == "inspect" {
                // Each is damaged: shown as far as it is sound, then refused.
                assert_eq!(code, Some(2), "{args:?}: {err}");
            }
            if code != Some(0) {
                assert!(
                    err.contains(f.file_name().unwrap().to_str().unwrap()),
                    "{args:?}: {err}"
                );
            }
        }
    }
}

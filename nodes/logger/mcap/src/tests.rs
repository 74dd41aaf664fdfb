use super::*;
use railcosim_msgs::to_monitor::Step;
use railcosim_msgs::vehicle_to_master::CarAcc;
use railcosim_msgs::{encode, StepHeader};

fn step(n: u64) -> Step {
    Step {
        header: StepHeader::new(n, 2),
        t_s: n as f64 * 4e-4,
        cars: vec![CarAcc {
            centre_ms2: 0.1 * n as f64,
            front_ms2: 0.2,
            rear_ms2: -0.3,
        }],
        midspan_deflection_m: 1e-3,
        midspan_acc_ms2: 0.5,
        contact_forces_n: vec![1e5; 4],
        coupling_residual: 1e-9,
        front_x_m: n as f64 * 0.03,
        front_irregularity_m: 1e-4,
    }
}

fn write_steps(path: &Path, n: u64, flush_every: u64, finish: bool) {
    let mut w = LogWriter::create(path, flush_every).unwrap();
    w.metadata(META_RUN, [("run_id".to_string(), "t".to_string())].into())
        .unwrap();
    w.attach("scenario.toml", "application/toml", b"[run]\n")
        .unwrap();
    for k in 1..=n {
        let s = step(k);
        let t = k * 400_000;
        w.write(&LogMessage {
            topic: "to_monitor/step".into(),
            step: k,
            log_time_ns: t,
            publish_time_ns: 7,
            data: encode(&s),
        })
        .unwrap();
        // A JSON channel beside the raw one, as the logger writes them.
        w.write(&LogMessage {
            topic: "plot/cars".into(),
            step: k,
            log_time_ns: t,
            publish_time_ns: 7,
            data: serde_json::json!({
                "t_s": s.t_s,
                "centre_ms2": [s.cars[0].centre_ms2],
                "front_ms2": [s.cars[0].front_ms2],
                "rear_ms2": [s.cars[0].rear_ms2],
            })
            .to_string()
            .into_bytes(),
        })
        .unwrap();
    }
    if finish {
        w.metadata(
            META_LOGGER,
            [("complete".to_string(), "true".to_string())].into(),
        )
        .unwrap();
        w.finish().unwrap();
    } else {
        w.flush().unwrap();
        std::mem::forget(w); // as if killed: no summary, no footer
    }
}

#[test]
fn a_log_reads_back_exactly() {
    let d = std::env::temp_dir().join(format!("railcosim-log-{}", std::process::id()));
    let p = d.join("a.mcap");
    write_steps(&p, 50, 10, true);
    let c = read(&p).unwrap();
    assert!(c.complete(), "{:?}", c.truncated);
    let steps: Vec<_> = c.topic("to_monitor/step").collect();
    assert_eq!(steps.len(), 50);
    assert_eq!(steps[9].data, encode(&step(10)));
    assert_eq!(steps[9].log_time_ns, 4_000_000);
    assert_eq!(steps[9].step, 10);
    assert_eq!(c.topic("plot/cars").count(), 50);
    let j: serde_json::Value =
        serde_json::from_slice(&c.topic("plot/cars").nth(2).unwrap().data).unwrap();
    assert_eq!(j["centre_ms2"][0].as_f64(), Some(0.1 * 3.0));
    assert_eq!(c.metadata[META_RUN]["run_id"], "t");
    assert_eq!(c.attachments[0].0, "scenario.toml");
    let _ = std::fs::remove_dir_all(d);
}

#[test]
fn a_truncated_log_keeps_every_flushed_step_and_recovers() {
    let d = std::env::temp_dir().join(format!("railcosim-logt-{}", std::process::id()));
    let p = d.join("t.mcap");
    write_steps(&p, 95, 10, false);
    // Cut the file inside its last chunk as well: a kill mid-write.
    let mut bytes = std::fs::read(&p).unwrap();
    let full = read(&p).unwrap();
    assert!(!full.complete() && !full.finished);
    let n_full = full.topic("to_monitor/step").count();
    assert!(n_full >= 90, "flushed every 10 steps: {n_full}");
    bytes.truncate(bytes.len() - 100);
    std::fs::write(&p, &bytes).unwrap();
    let cut = read(&p).unwrap();
    assert!(cut.truncated.is_some());
    let n_cut = cut.topic("to_monitor/step").count();
    // At most one chunk (10 steps) more is lost, and what is there is intact.
    assert!(n_cut + 10 >= n_full && n_cut >= 80, "{n_cut} of {n_full}");
    for (k, m) in cut.topic("to_monitor/step").enumerate() {
        assert_eq!(m.data, encode(&step(k as u64 + 1)));
    }
    let q = d.join("r.mcap");
    rewrite(
        &cut,
        &q,
        [("complete".to_string(), "true".to_string())].into(),
    )
    .unwrap();
    let r = read(&q).unwrap();
    assert!(r.finished && r.truncated.is_none());
    assert_eq!(r.topic("to_monitor/step").count(), n_cut);
    assert_eq!(r.attachments.len(), 1);
    let _ = std::fs::remove_dir_all(d);
}

/// A log is hostile input: every single-bit flip of a real log (at a spread
/// of offsets through every record) and every huge length written into a
/// record's length field reads without a panic or an abort; each read
/// either holds exactly the original messages (a flip in a field nothing
/// reads, e.g. a timestamp in the summary section) or reports the damage
/// with its byte offset and keeps a prefix of the original messages.
#[test]
fn a_damaged_log_reads_as_far_as_it_is_sound() {
    let d = std::env::temp_dir().join(format!("railcosim-damage-{}", std::process::id()));
    let p = d.join("a.mcap");
    write_steps(&p, 300, 50, true);
    let good = std::fs::read(&p).unwrap();
    let original = read(&p).unwrap();
    assert!(original.complete());
    let q = d.join("damaged.mcap");
    let mut cases: Vec<Vec<u8>> = Vec::new();
    // Bit flips: about 400 offsets through the file, bit (offset mod 8).
    let stride = (good.len() / 400).max(1);
    for off in (8..good.len()).step_by(stride) {
        let mut b = good.clone();
        b[off] ^= 1 << (off % 8);
        cases.push(b);
    }
    // Huge lengths in every top-level record's length field.
    let mut i = 8;
    while i + 9 <= good.len() {
        let len = u64::from_le_bytes(good[i + 1..i + 9].try_into().unwrap()) as usize;
        for huge in [u64::MAX, 1 << 62, (good.len() as u64) << 8] {
            let mut b = good.clone();
            b[i + 1..i + 9].copy_from_slice(&huge.to_le_bytes());
            cases.push(b);
        }
        i += 9 + len;
        if i + 8 >= good.len() {
            break; // the closing magic
        }
    }
    let (mut intact, mut damaged) = (0, 0);
    for b in &cases {
        std::fs::write(&q, b).unwrap();
        let c = match read(&q) {
            Ok(c) => c,
            // Unreadable from the start (the header record): named, no panic.
            Err(e) => {
                assert!(e.to_string().contains("damaged.mcap"), "{e}");
                damaged += 1;
                continue;
            }
        };
        let n = c.messages.len();
        assert!(n <= original.messages.len());
        for (a, o) in c.messages.iter().zip(&original.messages) {
            assert_eq!(a.data, o.data, "a damaged message was read as sound");
        }
        if n == original.messages.len() && c.truncated.is_none() {
            intact += 1;
        } else {
            damaged += 1;
            let why = c.truncated.clone().unwrap_or_default();
            assert!(!why.is_empty(), "fewer messages and no reason");
        }
    }
    // The flips inside chunks are caught by the CRC: most cases are damage.
    assert!(
        damaged > cases.len() / 2,
        "{damaged} damaged, {intact} intact"
    );
    let _ = std::fs::remove_dir_all(d);
}

/// The panic inside mcap 0.26 that our structural check guards against,
/// as small as it gets (upstream-ready: the file below, and the lines it
/// reaches). A record's length is a u64 from the file;
/// `sans_io/linear_reader.rs:543` computes `OPCODE_LEN_SIZE + len`, which
/// for `len` near `u64::MAX` wraps (release) or overflows (debug), so the
/// reader slices `[9..]` out of a few bytes and panics instead of returning
/// `McapError::RecordTooLarge`. A record length limit in the options does not
/// help: `check_len` passes any length when the limit is unset (the
/// default) and `ChunkFlattener` does not expose one. When this test fails,
/// mcap has fixed it: our check stays (it also bounds chunk sizes).
#[test]
fn a_huge_record_length_panics_inside_mcap_and_not_in_our_reader() {
    let mut file = mcap::MAGIC.to_vec();
    file.push(0x01); // a Header record …
    file.extend_from_slice(&(u64::MAX - 4).to_le_bytes()); // … of 2^64 - 5 bytes
    file.extend_from_slice(&[0; 16]);
    let upstream = std::panic::catch_unwind(|| {
        let r = mcap::read::ChunkFlattener::new_with_options(
            &file,
            mcap::read::Options::IgnoreEndMagic.into(),
        );
        if let Ok(r) = r {
            for rec in r {
                if rec.is_err() {
                    break;
                }
            }
        }
    });
    assert!(
        upstream.is_err(),
        "mcap no longer panics on a huge record length: report it fixed, keep our check"
    );
    let d = std::env::temp_dir().join(format!("railcosim-huge-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join("huge.mcap");
    std::fs::write(&p, &file).unwrap();
    // Read as a log damaged from its first record: nothing in it, the offset
    // and the damage named.
    let e = match read(&p) {
        Ok(c) => {
            assert!(c.messages.is_empty() && c.metadata.is_empty());
            c.truncated.unwrap_or_default()
        }
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("byte 8") && e.contains("its length is damaged"),
        "{e}"
    );
}

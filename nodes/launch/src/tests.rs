use super::*;
use railcosim_scenario::Scenario;

/// A short 2-car crossing: enough steps for a checkpoint and a summary.
fn short() -> Scenario {
    Scenario::load(
        None,
        &[
            "train.cars=2".to_string(),
            "run.stop_after_steps=200".to_string(),
            "run.checkpoint_every=50".to_string(),
        ],
    )
    .unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("railcosim-launch-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The cars in contiguous ranges, as even as possible, first ranges the longer.
#[test]
fn a_train_splits_into_contiguous_even_ranges() {
    let r = |cars, n| {
        split_train(cars, n)
            .unwrap()
            .iter()
            .map(|r| (r.first, r.last))
            .collect::<Vec<_>>()
    };
    assert_eq!(r(10, 1), vec![(1, 10)]);
    assert_eq!(r(10, 3), vec![(1, 4), (5, 7), (8, 10)]);
    assert_eq!(r(2, 2), vec![(1, 1), (2, 2)]);
    for (cars, n) in [(10, 0), (3, 4)] {
        let e = split_train(cars, n).unwrap_err();
        assert_eq!(e.kind(), FailureKind::BadInput);
        assert!(
            e.to_string().contains(&format!("--vehicle-nodes {n}")),
            "{e}"
        );
    }
}

/// What a plan gets wrong is refused before anything starts, naming it.
#[test]
fn a_bad_plan_is_refused_before_anything_starts() {
    let refused = |p: Plan, says: &str| {
        let e = supervise(&p).unwrap_err();
        assert_eq!(e.kind(), FailureKind::BadInput, "{e}");
        assert!(e.to_string().contains(says), "{e}");
    };
    refused(
        Plan {
            run_id: "a b".into(),
            ..Plan::in_process(short())
        },
        "bad --run-id `a b`",
    );
    refused(
        Plan::nodes(
            short(),
            Nodes {
                vehicles: Vehicles::Split(3),
                ..Nodes::default()
            },
        ),
        "--vehicle-nodes 3",
    );
    refused(
        Plan::nodes(
            short(),
            Nodes {
                restarts: 1,
                ..Nodes::default()
            },
        ),
        "--restart resumes from the run's log",
    );
    refused(
        Plan::nodes(
            short(),
            Nodes {
                link_delay: Some(Duration::from_secs(61)),
                ..Nodes::default()
            },
        ),
        "--link-delay-ms 61000",
    );
    let d = tmp("same");
    let log = d.join("a.mcap");
    std::fs::write(&log, b"x").unwrap();
    refused(
        Plan {
            log: Some(log.clone()),
            resume: Some(log),
            ..Plan::in_process(short())
        },
        "is the log being resumed",
    );
}

/// The in-process session is the run library's loop with a log around it:
/// its summary is the bare loop's, bit for bit; its log reads back as a
/// whole run; resumed from that log's checkpoint it gives the same bits.
#[test]
fn the_in_process_session_gives_the_loops_bits_and_resumes_to_them() {
    let s = short();
    let bare = railcosim_run::run_in_process(&s, false, &mut |_, _| {}, &|| 0.0)
        .unwrap()
        .summary;
    let d = tmp("inproc");
    let log = d.join("run.mcap");
    let r = supervise(&Plan {
        log: Some(log.clone()),
        ..Plan::in_process(s.clone())
    })
    .unwrap();
    assert_eq!(r.summary.deterministic(), bare.deterministic());
    assert!(r.restarts.is_empty() && !r.interrupted);
    let c = railcosim_log::read_run(&log).unwrap();
    let p = railcosim_log::resume_point(&c).unwrap();
    assert!(
        p.step() > 0 && p.step().is_multiple_of(50),
        "checkpoint at {}",
        p.step()
    );
    let again = supervise(&Plan {
        log: Some(d.join("resumed.mcap")),
        resume: Some(log),
        ..Plan::in_process(s)
    })
    .unwrap();
    assert_eq!(again.summary.deterministic(), bare.deterministic());
    // The published JSON reads back strictly as a summary.
    let text = r.summary_json().unwrap();
    let back: railcosim_run::Summary = serde_json::from_str(&text).unwrap();
    assert_eq!(back, r.summary);
}

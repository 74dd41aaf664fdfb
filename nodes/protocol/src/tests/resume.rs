//! Resume: a run journaled as the master journals it, restarted from each
//! checkpoint, gives the uninterrupted bits; a vehicle that is not the
//! recorded one is refused.

use super::*;
/// Drive `vehicles` (restored from `restore`), journaling the steps and the
/// checkpoints beside the vehicles' records.
fn drive_journaled(
    s: &Scenario,
    vehicles: Vec<Box<dyn VehicleParticipant>>,
    journal: &std::rc::Rc<std::cell::RefCell<Journal>>,
    restore: Option<&railcosim_run::Restore>,
) -> railcosim_run::Summary {
    let dt = s.run.dt_s;
    let (j2, j3) = (journal.clone(), journal.clone());
    railcosim_run::drive_with(
        s,
        vehicles,
        railcosim_run::Drive {
            keep_history: false,
            on_step: &mut |r, _| {
                j2.borrow_mut()
                    .0
                    .push(("to_monitor/step".into(), encode(&wire::step_message(r, dt))))
            },
            on_checkpoint: &mut |c| {
                j3.borrow_mut()
                    .0
                    .push((railcosim_run::resume::CHECKPOINT_TOPIC.into(), encode(c)))
            },
            clock: &|| 0.0,
            stop: &|| false,
            restore,
        },
    )
    .unwrap()
    .summary
}

/// A run recorded as the master journals it, with its steps and checkpoints.
fn journaled_in_process(
    s: &Scenario,
    split: &[CarRange],
) -> (railcosim_run::Summary, Vec<(String, Vec<u8>)>) {
    let journal = std::rc::Rc::new(std::cell::RefCell::new(Journal::default()));
    let mut vehicles: Vec<Box<dyn VehicleParticipant>> = Vec::new();
    for r in split {
        let v = railcosim_vehicle::build_cars(s, *r).unwrap();
        let id = VehicleIdentity::new(
            keys::vehicle_id(r.first, r.last),
            r.first as u32,
            s.digest(),
        );
        let sink: crate::SharedSink = journal.clone();
        vehicles.push(Box::new(crate::Recorded::new(v, &id, sink).unwrap()));
    }
    let summary = drive_journaled(s, vehicles, &journal, None);
    let records = std::mem::take(&mut journal.borrow_mut().0);
    (summary, records)
}

#[test]
fn a_run_resumed_from_any_checkpoint_gives_the_uninterrupted_bits() {
    // Lookahead (the linear car), iterated windows (the Berg rubber car), a
    // train split over two vehicles; checkpoints every 40 steps.
    for (extra, split) in [
        (&["run.checkpoint_every=40"][..], &[(1, 2)][..]),
        (
            &["run.checkpoint_every=40", "coupling.window_steps=7"][..],
            &[(1, 1), (2, 2)][..],
        ),
        (
            &[
                "run.checkpoint_every=40",
                "train.suspension=3",
                "coupling.window_steps=3",
            ][..],
            &[(1, 2)][..],
        ),
    ] {
        let s = short(2, extra);
        let ranges: Vec<CarRange> = split
            .iter()
            .map(|&(first, last)| CarRange { first, last })
            .collect();
        let (whole, records) = journaled_in_process(&s, &ranges);
        let count = |r: &[(String, Vec<u8>)]| {
            let mut m = std::collections::BTreeMap::new();
            for (t, _) in r {
                *m.entry(t.clone()).or_insert(0) += 1;
            }
            m
        };
        let checkpoints: Vec<usize> = records
            .iter()
            .enumerate()
            .filter(|(_, (t, _))| t == railcosim_run::resume::CHECKPOINT_TOPIC)
            .map(|(i, _)| i)
            .collect();
        assert!(
            checkpoints.len() >= 3,
            "{extra:?}: {} checkpoints",
            checkpoints.len()
        );
        // The log of a run lost a few records after its second checkpoint.
        let cut = checkpoints[1] + 17;
        let point = railcosim_run::resume::resume_point(
            records[..cut]
                .iter()
                .map(|(t, d)| (t.as_str(), d.as_slice())),
        )
        .unwrap();
        let restore = point.restore.clone().expect("a checkpoint");
        let c = restore.checkpoint.step;
        // Rounded up to whole windows.
        let k = s.coupling.window_steps as u64;
        assert_eq!(c, 2 * 40u64.div_ceil(k) * k, "{extra:?}");
        assert_eq!(count(&point.records), count(&records[..checkpoints[1] + 1]));
        assert!(
            point.last_step > c,
            "the cut log holds steps after the checkpoint"
        );
        // Every vehicle built anew and brought to step c by its recorded inputs.
        let journal = std::rc::Rc::new(std::cell::RefCell::new(Journal::default()));
        let mut vehicles: Vec<Box<dyn VehicleParticipant>> = Vec::new();
        for r in &ranges {
            let vid = keys::vehicle_id(r.first, r.last);
            let mut v = railcosim_vehicle::build_cars(&s, *r).unwrap();
            let (hello, script) = &point.vehicles[&vid];
            assert!(!hello.is_empty());
            assert_eq!(railcosim_run::fast_forward(v.as_mut(), script).unwrap(), c);
            let sink: crate::SharedSink = journal.clone();
            vehicles.push(Box::new(crate::Recorded::resumed(v, &vid, sink, c)));
        }
        let resumed = drive_journaled(&s, vehicles, &journal, Some(&restore));
        assert_eq!(resumed.deterministic(), whole.deterministic(), "{extra:?}");
        // The records before the checkpoint and the resumed run's after it
        // are the uninterrupted run's, byte for byte.
        let mut joined = point.records.clone();
        joined.extend(std::mem::take(&mut journal.borrow_mut().0));
        assert_eq!(count(&joined), count(&records), "{extra:?}");
        for (i, (a, b)) in joined.iter().zip(&records).enumerate() {
            assert!(a == b, "{extra:?}: record {i} ({} vs {}) differs", a.0, b.0);
        }
    }
}

#[test]
fn a_vehicle_that_is_not_the_recorded_one_is_refused_when_brought_back() {
    let s = short(1, &["run.checkpoint_every=30"]);
    let (_, records) = journaled_in_process(&s, &[CarRange { first: 1, last: 1 }]);
    let point = railcosim_run::resume::resume_point(
        records.iter().map(|(t, d)| (t.as_str(), d.as_slice())),
    )
    .unwrap();
    let other = short(1, &["run.checkpoint_every=30", "train.suspension=2"]);
    let mut v = railcosim_vehicle::build_cars(&other, CarRange { first: 1, last: 1 }).unwrap();
    let e = railcosim_run::fast_forward(v.as_mut(), &point.vehicles["cars-1-1"].1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not the recorded model"), "{e}");
}

//! The protocol driven with in-memory participants: the admission rules
//! (every refusal docs/protocol.md lists), and whole crossings whose master
//! talks to vehicles served over the in-memory transport, which must give
//! the in-process run's bits.

use crate::admission::{Admission, Decision};
use crate::memory::MemoryBus;
use crate::transport::Transport;
use crate::{master, serve_vehicle, wire, ProtocolError, VehicleIdentity};
use railcosim_coupling::VehicleParticipant;
use railcosim_msgs::vehicle_to_master::{Hello, Wheel};
use railcosim_msgs::{encode, keys, StepHeader, PROTOCOL_VERSION};
use railcosim_scenario::{CarRange, Scenario};
use std::time::Duration;

fn hello(first_car: u32, cars: u32, digest: &str) -> Hello {
    let w = Wheel {
        x_m: 0.0,
        w_m: 0.0,
        v_ms: 0.0,
        prescribed_force_n: None,
        assumed_force_n: 1.0,
    };
    Hello {
        protocol: PROTOCOL_VERSION,
        scenario_digest: digest.into(),
        model: "test".into(),
        first_car,
        cars,
        wheelsets: 4 * cars,
        static_forces_n: vec![1.0; 4 * cars as usize],
        initial_wheels: vec![w; 4 * cars as usize],
        response: None,
    }
}

fn refusal(d: Decision) -> (String, String) {
    match d {
        Decision::Refuse { who, reason } => (who, reason),
        d => panic!("expected a refusal, got {d:?}"),
    }
}

#[test]
fn admission_covers_the_train_once() {
    let mut a = Admission::new(3, "d");
    assert_eq!(a.missing_cars(), vec![1, 2, 3]);
    assert!(matches!(
        a.offer("cars-2-3", &encode(&hello(2, 2, "d"))),
        Decision::Admit(_)
    ));
    assert!(!a.complete());
    assert_eq!(a.missing_cars(), vec![1]);
    // The same participant again (its hello crossed our welcome): welcome again.
    assert_eq!(
        a.offer("cars-2-3", &encode(&hello(2, 2, "d"))),
        Decision::Repeat
    );
    assert!(matches!(
        a.offer("cars-1-1", &encode(&hello(1, 1, "d"))),
        Decision::Admit(_)
    ));
    assert!(a.complete());
    assert!(a.missing_cars().is_empty());
}

#[test]
fn admission_refuses_what_docs_protocol_lists() {
    let mut a = Admission::new(3, "d");
    // Another protocol version.
    let mut h = hello(1, 1, "d");
    h.protocol = 99;
    let (who, why) = refusal(a.offer("v", &encode(&h)));
    assert_eq!(who, "vehicle node v");
    assert_eq!(
        why,
        format!("protocol version 99; the track-bridge node speaks protocol {PROTOCOL_VERSION} only (coupling windows and affine responses, docs/protocol.md)")
    );
    // Bytes that are not a hello.
    let (_, why) = refusal(a.offer("v", &[3, 0, 0, 0, 1]));
    assert!(
        why.starts_with("malformed hello: Hello: cannot decode"),
        "{why}"
    );
    // Another scenario.
    let (who, why) = refusal(a.offer("v", &encode(&hello(1, 1, "other"))));
    assert_eq!(who, "vehicle test (node v, cars 1-1)");
    assert!(why.contains("scenario digest other differs"), "{why}");
    // Cars beyond the train, and none.
    let (_, why) = refusal(a.offer("v", &encode(&hello(3, 2, "d"))));
    assert_eq!(why, "cars outside the 3-car train");
    let (_, why) = refusal(a.offer("v", &encode(&hello(1, 0, "d"))));
    assert_eq!(why, "cars outside the 3-car train");
    // Wheelsets that do not make cars.
    let mut h = hello(1, 1, "d");
    h.wheelsets = 3;
    h.static_forces_n.truncate(3);
    h.initial_wheels.truncate(3);
    let (_, why) = refusal(a.offer("v", &encode(&h)));
    assert_eq!(why, "3 wheelsets for 1 cars (4 per car)");
    // Overlap with a participant already admitted.
    assert!(matches!(
        a.offer("a", &encode(&hello(1, 2, "d"))),
        Decision::Admit(_)
    ));
    let (who, why) = refusal(a.offer("b", &encode(&hello(2, 2, "d"))));
    assert_eq!(who, "vehicle test (node b, cars 2-3)");
    assert_eq!(
        why,
        "its cars overlap those of vehicle test (node a, cars 1-2) (each car must be owned once)"
    );
    // None of the refusals was admitted.
    assert_eq!(a.missing_cars(), vec![3]);
}

/// A short crossing: `cars` cars, 5 m either side of the bridge.
fn short(cars: usize, extra: &[&str]) -> Scenario {
    let mut o = vec![
        format!("train.cars={cars}"),
        "run.approach_m=5".to_string(),
        "run.settling_m=5".to_string(),
        "run.speed_kmh=360".to_string(),
        "track.irregularity=\"6\"".to_string(),
    ];
    o.extend(extra.iter().map(|s| s.to_string()));
    Scenario::load(None, &o).unwrap()
}

/// Serve cars `r` of `s` on `bus` in a thread of its own.
fn spawn_vehicle(
    bus: &MemoryBus,
    s: &Scenario,
    r: CarRange,
) -> std::thread::JoinHandle<Result<u64, ProtocolError>> {
    let t = bus.session();
    let s = s.clone();
    std::thread::spawn(move || {
        let mut v = railcosim_vehicle::build_cars(&s, r).unwrap();
        let id = VehicleIdentity::new(
            keys::vehicle_id(r.first, r.last),
            r.first as u32,
            s.digest(),
        );
        serve_vehicle(&t, "mem", &id, v.as_mut())
    })
}

/// The master's handshake for the train of `s` on `bus`; its liveliness
/// token (held by the caller as long as the master should seem alive).
fn admit(
    bus: &MemoryBus,
    s: &Scenario,
    startup: Duration,
    step_timeout: Duration,
) -> (
    Box<dyn crate::Token>,
    Result<Vec<crate::RemoteVehicle>, ProtocolError>,
) {
    let t = bus.session();
    let hellos = t.subscribe(&keys::vehicle_hello_all("mem")).unwrap();
    let token = t.token(&keys::alive("mem", "track-bridge")).unwrap();
    let mut admission = Admission::new(s.train.cars as u32, s.digest());
    let r = master::handshake(
        &t,
        "mem",
        &mut admission,
        hellos.as_ref(),
        startup,
        step_timeout,
    );
    (token, r)
}

/// What the master journals for the logger: (topic, bytes) in its order.
#[derive(Default)]
struct Journal(Vec<(String, Vec<u8>)>);

impl crate::Sink for Journal {
    fn push(&mut self, topic: &str, data: Vec<u8>) -> Result<(), String> {
        self.0.push((topic.to_string(), data));
        Ok(())
    }
}

/// The master's part: handshake, then the coupling loop over the remote vehicles.
fn master_run(bus: &MemoryBus, s: &Scenario) -> Result<railcosim_run::Summary, ProtocolError> {
    master_run_journaled(bus, s, None)
}

/// The same, each remote vehicle recorded into `journal` as the master node does.
fn master_run_journaled(
    bus: &MemoryBus,
    s: &Scenario,
    journal: Option<std::rc::Rc<std::cell::RefCell<Journal>>>,
) -> Result<railcosim_run::Summary, ProtocolError> {
    let end = bus.session().publisher(&keys::end("mem"))?;
    let (_token, vehicles) = admit(bus, s, Duration::from_secs(20), Duration::from_secs(20));
    let vehicles = vehicles?;
    let mut all: Vec<Box<dyn VehicleParticipant>> = Vec::new();
    for v in vehicles {
        match &journal {
            Some(j) => {
                let h = v.hello().clone();
                let id = VehicleIdentity::new(v.id(), h.first_car, h.scenario_digest);
                let sink: crate::SharedSink = j.clone();
                all.push(Box::new(
                    crate::Recorded::new(Box::new(v), &id, sink)
                        .map_err(|e| ProtocolError::Stopped(e.to_string()))?,
                ));
            }
            None => all.push(Box::new(v)),
        }
    }
    let vehicles = all;
    let outcome = railcosim_run::drive(s, vehicles, false, &mut |_, _| {}, &|| 0.0)
        .map_err(|e| ProtocolError::Stopped(e.to_string()))?;
    end.put(encode(&railcosim_msgs::to_monitor::End {
        protocol: PROTOCOL_VERSION,
        ok: true,
        steps: outcome.summary.steps,
        reason: String::new(),
        summary_json: String::new(),
    }))?;
    Ok(outcome.summary)
}

#[test]
fn a_split_train_over_the_transport_gives_the_in_process_bits() {
    // Per-step coupling and windows (one exchange per window for the linear
    // car, iterated windows for the Berg rubber car), with the last window shorter.
    for extra in [
        &[][..],
        &["train.suspension=3"][..],
        &["coupling.window_steps=9"][..],
        &["train.suspension=3", "coupling.window_steps=9"][..],
    ] {
        let s = short(3, extra);
        let bus = MemoryBus::new();
        // What the vehicles sent, to check the master's journal against.
        let ear = bus.session();
        let sent = ear.subscribe("railcosim/mem/vehicle_to_master/**").unwrap();
        let journal = std::rc::Rc::new(std::cell::RefCell::new(Journal::default()));
        let vs = [
            spawn_vehicle(&bus, &s, CarRange { first: 1, last: 1 }),
            spawn_vehicle(&bus, &s, CarRange { first: 2, last: 3 }),
        ];
        let remote = master_run_journaled(&bus, &s, Some(journal.clone())).unwrap();
        for v in vs {
            assert_eq!(v.join().unwrap().unwrap(), remote.steps);
        }
        let local = railcosim_run::run_in_process(&s, false, &mut |_, _| {}, &|| 0.0)
            .unwrap()
            .summary;
        assert!(remote.steps > 100);
        assert_eq!(remote.deterministic(), local.deterministic(), "{extra:?}");
        // The journal carries each vehicle's hello and every wheels and
        // committed message it used, byte for byte, in order (nothing is stale here).
        let mut sent_msgs = Vec::new();
        while let Some(m) = sent.try_recv().unwrap() {
            sent_msgs.push(m);
        }
        let journal = journal.borrow();
        for vid in ["cars-1-1", "cars-2-3"] {
            for kind in ["wheels", "committed", "hello"] {
                let end = format!("vehicle_to_master/{vid}/{kind}");
                let on_bus: Vec<&Vec<u8>> = sent_msgs
                    .iter()
                    .filter(|m| m.key.ends_with(&end))
                    .map(|m| &m.payload)
                    .collect();
                let journaled: Vec<&Vec<u8>> = journal
                    .0
                    .iter()
                    .filter(|(t, _)| *t == end)
                    .map(|(_, d)| d)
                    .collect();
                if kind == "hello" {
                    assert_eq!(journaled[..], on_bus[..1], "{vid}");
                } else {
                    // One answer per window at least (the first of each
                    // checkpointed segment may serve two).
                    let k = s.coupling.window_steps as u64;
                    let windows = remote.steps.div_ceil(k);
                    let span = (s.run.checkpoint_every as u64).div_ceil(k) * k;
                    let segments = remote.steps.div_ceil(span);
                    assert!(on_bus.len() as u64 >= windows - segments, "{vid} {kind}");
                    assert_eq!(journaled, on_bus, "{vid} {kind}");
                }
            }
        }
    }
}

#[test]
fn a_vehicle_with_another_scenario_is_refused_and_told_why() {
    let s = short(1, &[]);
    let other = short(1, &["track.seed=99"]);
    let bus = MemoryBus::new();
    let v = spawn_vehicle(&bus, &other, CarRange { first: 1, last: 1 });
    // The master refuses it, says why, and keeps waiting for the train's
    // cars until its start-up timeout, which names both.
    let (_token, r) = admit(&bus, &s, Duration::from_secs(1), Duration::from_secs(1));
    let e = r.err().unwrap().to_string();
    assert!(
        e.starts_with("timed out after 1 s waiting for vehicle nodes for cars 1 of the 1-car train (refused meanwhile: refused vehicle sks300, cars 1-1: scenario digest"),
        "{e}"
    );
    let e = v.join().unwrap().unwrap_err().to_string();
    assert!(
        e.starts_with("refused by the track-bridge node: scenario digest"),
        "{e}"
    );
}

#[test]
fn a_strangers_hello_does_not_end_the_run() {
    // Garbage, a wrong digest and an oversized hello arrive before the real
    // vehicle: each is refused, and the run goes on to the in-process bits.
    let s = short(1, &[]);
    let bus = MemoryBus::new();
    let stranger = bus.session();
    let master = {
        let bus = bus.clone();
        let s = s.clone();
        std::thread::spawn(move || master_run(&bus, &s))
    };
    // Once the master listens (its token is up), the stranger speaks first.
    let mut live = crate::Presence::new(&stranger, "mem").unwrap();
    live.wait_for("track-bridge", Duration::from_secs(20))
        .unwrap();
    let evil = stranger
        .publisher(&keys::vehicle_hello("mem", "evil"))
        .unwrap();
    evil.put(vec![0x5a; 50]).unwrap();
    evil.put(encode(&hello(1, 1, "0000000000000000"))).unwrap();
    evil.put(
        vec![2, 0, 0, 0]
            .into_iter()
            .chain(vec![0; 2 << 20])
            .collect(),
    )
    .unwrap();
    let v = spawn_vehicle(&bus, &s, CarRange { first: 1, last: 1 });
    let remote = master.join().unwrap().unwrap();
    v.join().unwrap().unwrap();
    let local = railcosim_run::run_in_process(&s, false, &mut |_, _| {}, &|| 0.0)
        .unwrap()
        .summary;
    assert_eq!(remote.deterministic(), local.deterministic());
}

#[test]
fn a_late_duplicate_advance_is_not_answered_and_changes_nothing() {
    use railcosim_msgs::master_to_vehicle::{Advance, Commit};
    use railcosim_msgs::vehicle_to_master::Wheels;
    let s = short(1, &[]);
    let bus = MemoryBus::new();
    let v = spawn_vehicle(&bus, &s, CarRange { first: 1, last: 1 });
    let t = bus.session();
    let wheels = t.subscribe(&keys::wheels("mem", "cars-1-1")).unwrap();
    let (_token, vs) = admit(&bus, &s, Duration::from_secs(20), Duration::from_secs(20));
    vs.unwrap();
    let adv = t.publisher(&keys::advance("mem", "cars-1-1")).unwrap();
    let commit = t.publisher(&keys::commit("mem", "cars-1-1")).unwrap();
    let answer = || {
        let m = wheels
            .recv_timeout(Duration::from_secs(20))
            .unwrap()
            .expect("an answer");
        m.payload
    };
    let advance = |step: u64, iteration: u32, f: f64| {
        encode(&Advance {
            header: StepHeader::new(step, iteration),
            steps: 1,
            contact_forces_n: vec![f; 4],
        })
    };
    let (f1, f2) = (1.2e5, 1.4e5);
    adv.put(advance(1, 1, f1)).unwrap();
    answer();
    adv.put(advance(1, 2, f2)).unwrap();
    let second = answer();
    // A late duplicate of iteration 1: refused, not answered; a repeat of
    // iteration 2: its answer again, the same bytes.
    adv.put(advance(1, 1, f1)).unwrap();
    adv.put(advance(1, 2, f2)).unwrap();
    assert_eq!(answer(), second);
    assert!(wheels
        .recv_timeout(Duration::from_millis(200))
        .unwrap()
        .is_none());
    commit
        .put(encode(&Commit {
            header: StepHeader::new(1, 0),
            steps: 1,
            contact_forces_n: None,
        }))
        .unwrap();
    // Step 2 starts from the commit of iteration 2's prediction.
    adv.put(advance(2, 1, f2)).unwrap();
    let got: Wheels = railcosim_msgs::decode(&answer()).unwrap();
    let mut reference = railcosim_vehicle::build(&s).unwrap();
    reference.advance(&[vec![f1; 4]]).unwrap();
    reference.advance(&[vec![f2; 4]]).unwrap();
    reference.begin_commit(None).unwrap();
    let want = reference.advance(&[vec![f2; 4]]).unwrap().remove(0);
    let bits = |x: f64| x.to_bits();
    for (g, w) in got.wheels.iter().zip(&want) {
        assert_eq!(bits(g.w_m), bits(w.w_m));
        assert_eq!(bits(g.v_ms), bits(w.v_ms));
    }
    end_run(&bus);
    let _ = v.join().unwrap();
}

#[test]
fn a_lost_vehicle_is_named_with_its_step() {
    // A vehicle that drops its token (dies) after its hello was welcomed.
    let s = short(1, &[]);
    let bus = MemoryBus::new();
    let t = bus.session();
    let s2 = s.clone();
    let v = std::thread::spawn(move || {
        let vehicle = railcosim_vehicle::build(&s2).unwrap();
        let id = VehicleIdentity::new("cars-1-1", 1, s2.digest());
        let welcome = t.subscribe(&keys::to_vehicle("mem", "cars-1-1")).unwrap();
        let token = t
            .token(&keys::alive("mem", &keys::vehicle_node("cars-1-1")))
            .unwrap();
        let hello = t
            .publisher(&keys::vehicle_hello("mem", "cars-1-1"))
            .unwrap();
        let bytes = encode(&wire::hello_of(&id, vehicle.as_ref()));
        // Hello until welcomed (the master may not listen yet), then wait
        // for the first advance, and die.
        loop {
            hello.put(bytes.clone()).unwrap();
            let m = welcome.recv_timeout(Duration::from_millis(100)).unwrap();
            if m.is_some_and(|m| m.suffix() == "welcome") {
                break;
            }
        }
        while welcome
            .recv_timeout(Duration::from_secs(20))
            .unwrap()
            .is_some_and(|m| m.suffix() != "advance")
        {}
        drop(token);
    });
    let e = master_run(&bus, &s).unwrap_err().to_string();
    v.join().unwrap();
    assert!(
        e.contains(
            "vehicle sks300, cars 1-1: lost (its liveliness token went away) at step 1, iteration 1"
        ),
        "{e}"
    );
}

#[test]
fn missing_cars_are_named_when_the_handshake_times_out() {
    let s = short(3, &[]);
    let bus = MemoryBus::new();
    let v = spawn_vehicle(&bus, &s, CarRange { first: 2, last: 2 });
    let (_token, r) = admit(&bus, &s, Duration::from_millis(600), Duration::from_secs(1));
    let e = r.err().unwrap().to_string();
    assert_eq!(
        e,
        "timed out after 0.6 s waiting for vehicle nodes for cars 1,3 of the 3-car train"
    );
    // The vehicle is still waiting; stop it by ending the run.
    end_run(&bus);
    let e = v.join().unwrap().unwrap_err().to_string();
    assert_eq!(e, "the run stopped: test over");
}

/// End the run on `bus` (what the master's End would tell the others).
fn end_run(bus: &MemoryBus) {
    let end = bus.session().publisher(&keys::end("mem")).unwrap();
    end.put(encode(&railcosim_msgs::to_monitor::End {
        protocol: PROTOCOL_VERSION,
        ok: false,
        steps: 0,
        reason: "test over".into(),
        summary_json: String::new(),
    }))
    .unwrap();
}

mod faults;
mod resume;

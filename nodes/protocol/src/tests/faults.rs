//! Faults on the transport: wrong, silent and late answers, and a token
//! seen late.

use super::*;
/// A vehicle that says hello until welcomed, then answers every advance
/// with `answer(advance)` (None: stays silent), until `advances` were seen;
/// then it stays (alive, silent) until the run's end.
fn fake_vehicle(
    bus: &MemoryBus,
    s: &Scenario,
    advances: usize,
    token_late: bool,
    answer: impl Fn(&railcosim_msgs::master_to_vehicle::Advance) -> Option<Vec<u8>> + Send + 'static,
) -> std::thread::JoinHandle<()> {
    use railcosim_msgs::master_to_vehicle::Advance;
    let t = bus.session();
    let s = s.clone();
    std::thread::spawn(move || {
        let vehicle = railcosim_vehicle::build(&s).unwrap();
        let id = VehicleIdentity::new("cars-1-1", 1, s.digest());
        let inbox = t.subscribe(&keys::to_vehicle("mem", "cars-1-1")).unwrap();
        let end = t.subscribe(&keys::end("mem")).unwrap();
        let token_key = keys::alive("mem", &keys::vehicle_node("cars-1-1"));
        let mut token = (!token_late).then(|| t.token(&token_key).unwrap());
        let hello = t
            .publisher(&keys::vehicle_hello("mem", "cars-1-1"))
            .unwrap();
        let wheels = t.publisher(&keys::wheels("mem", "cars-1-1")).unwrap();
        let bytes = encode(&wire::hello_of(&id, vehicle.as_ref()));
        loop {
            hello.put(bytes.clone()).unwrap();
            let m = inbox.recv_timeout(Duration::from_millis(100)).unwrap();
            if m.is_some_and(|m| m.suffix() == "welcome") {
                break;
            }
        }
        // A token the master's watcher sees only after the handshake (as
        // Zenoh may deliver a liveliness history late).
        token.get_or_insert_with(|| t.token(&token_key).unwrap());
        let mut seen = 0;
        while seen < advances {
            let Some(m) = inbox.recv_timeout(Duration::from_secs(20)).unwrap() else {
                return;
            };
            if m.suffix() != "advance" {
                continue;
            }
            seen += 1;
            let adv: Advance = railcosim_msgs::decode(&m.payload).unwrap();
            if let Some(a) = answer(&adv) {
                wheels.put(a).unwrap();
            }
        }
        let _ = end.recv_timeout(Duration::from_secs(20));
    })
}

/// A well-formed answer to `adv` with one wheel's position set to `x`.
fn answer_with_x(adv: &railcosim_msgs::master_to_vehicle::Advance, x: f64) -> Vec<u8> {
    use railcosim_msgs::vehicle_to_master::Wheels;
    let w = Wheel {
        x_m: x,
        w_m: 0.0,
        v_ms: 0.0,
        prescribed_force_n: None,
        assumed_force_n: 1.0,
    };
    // The wheel count of a one-car train; a NaN is written as the bytes of
    // one (encode checks nothing, decode refuses it).
    encode(&Wheels {
        header: adv.header,
        steps: adv.steps,
        wheels: vec![w; 4 * adv.steps as usize],
    })
}

#[test]
fn an_answer_to_its_own_request_with_a_nan_stops_the_run_at_once() {
    let s = short(1, &[]);
    let bus = MemoryBus::new();
    let v = fake_vehicle(&bus, &s, 1, false, |adv| Some(answer_with_x(adv, f64::NAN)));
    let e = master_run(&bus, &s).unwrap_err().to_string();
    end_run(&bus);
    v.join().unwrap();
    assert!(
        e.contains("vehicle sks300, cars 1-1: answered step 1, iteration 1 wrongly: Wheels: wheels[0].x_m is not finite (NaN)"),
        "{e}"
    );
}

/// Admit the one-car train's vehicle and ask it for step 1 (a vehicle
/// answering within `step_timeout`).
fn first_advance(
    bus: &MemoryBus,
    s: &Scenario,
    step_timeout: Duration,
) -> Result<Vec<railcosim_coupling::WheelState>, railcosim_coupling::ParticipantError> {
    let (_token, vs) = admit(bus, s, Duration::from_secs(20), step_timeout);
    let mut vs = vs.unwrap();
    let forces = vs[0].static_contact_forces();
    vs[0].advance(&[forces]).map(|mut w| w.remove(0))
}

#[test]
fn a_silent_vehicle_is_named_when_its_answer_does_not_come() {
    let s = short(1, &[]);
    let bus = MemoryBus::new();
    // Stale and stray answers are ignored while the wait goes on; then silence.
    let v = fake_vehicle(&bus, &s, 1, false, |adv| {
        let mut stale = adv.clone();
        stale.header.iteration += 7;
        let mut a = answer_with_x(&stale, 0.0);
        a.extend(answer_with_x(adv, 0.0)); // trailing bytes: refused, reported
        Some(a)
    });
    let e = first_advance(&bus, &s, Duration::from_millis(500))
        .unwrap_err()
        .to_string();
    end_run(&bus);
    v.join().unwrap();
    assert!(
        e.starts_with("vehicle sks300, cars 1-1: no answer to step 1, iteration 1 within 0.5 s (last refused message: Wheels: "),
        "{e}"
    );
    assert!(e.contains("bytes after the message"), "{e}");
}

#[test]
fn a_token_seen_late_is_not_a_lost_vehicle() {
    // The vehicle's liveliness token reaches the master's watcher after the
    // handshake: the first advance must wait for the answer, not report the
    // vehicle lost (the start-up race of a busy machine).
    let s = short(1, &[]);
    let bus = MemoryBus::new();
    let v = fake_vehicle(&bus, &s, 1, true, |adv| Some(answer_with_x(adv, 0.0)));
    let w = first_advance(&bus, &s, Duration::from_secs(20)).unwrap();
    assert_eq!(w.len(), 4);
    end_run(&bus);
    v.join().unwrap();
}

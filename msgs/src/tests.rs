use super::master_to_vehicle::*;
use super::vehicle_to_master::*;
use super::*;

fn wheels() -> Wheels {
    Wheels {
        header: StepHeader::new(7, 2),
        steps: 2,
        wheels: vec![
            Wheel {
                x_m: -12.5,
                w_m: 1e-4,
                v_ms: -2e-3,
                prescribed_force_n: None,
                assumed_force_n: 134_760.0,
            };
            8
        ],
    }
}

fn car() -> CarAcc {
    CarAcc {
        centre_ms2: 0.1,
        front_ms2: 0.2,
        rear_ms2: -0.1,
    }
}

#[test]
fn round_trip_and_fixed_layout() {
    let a = Advance {
        header: StepHeader::new(3, 1),
        steps: 1,
        contact_forces_n: vec![1.0, 2.0],
    };
    let b = encode(&a);
    // protocol u32, step u64, iteration u32, steps u32, length u64, two f64 (docs/protocol.md).
    assert_eq!(b.len(), 4 + 8 + 4 + 4 + 8 + 16);
    assert_eq!(&b[0..4], &PROTOCOL_VERSION.to_le_bytes());
    assert_eq!(&b[4..12], &3u64.to_le_bytes());
    assert_eq!(&b[12..16], &1u32.to_le_bytes());
    assert_eq!(&b[16..20], &1u32.to_le_bytes());
    assert_eq!(&b[20..28], &2u64.to_le_bytes());
    assert_eq!(&b[28..36], &1.0f64.to_le_bytes());
    assert_eq!(decode::<Advance>(&b).unwrap(), a);
    let w = wheels();
    let bytes = encode(&w);
    // Header, steps u32, then 8 wheels: 3 f64, Option tag u8 (+ f64 if Some), 1 f64.
    assert_eq!(bytes.len(), 16 + 4 + 8 + 8 * (3 * 8 + 1 + 8));
    assert_eq!(decode::<Wheels>(&bytes).unwrap(), w);
    // A commit: header, steps, Option tag (+ the forces).
    let c = Commit {
        header: StepHeader::new(3, 0),
        steps: 2,
        contact_forces_n: Some(vec![1.0; 4]),
    };
    assert_eq!(encode(&c).len(), 16 + 4 + 1 + 8 + 32);
    assert_eq!(decode::<Commit>(&encode(&c)).unwrap(), c);
    let done = Committed {
        header: c.header,
        steps: 2,
        cars: vec![car(); 2],
    };
    assert_eq!(decode::<Committed>(&encode(&done)).unwrap(), done);
    // A window's sequence must hold `steps` equal parts.
    let odd = Advance {
        steps: 3,
        ..a.clone()
    };
    let e = decode::<Advance>(&encode(&odd)).unwrap_err().to_string();
    assert!(e.contains("2 entries for 3 steps"), "{e}");
}

#[test]
fn truncated_oversized_and_trailing_payloads_are_refused() {
    let bytes = encode(&wheels());
    let e = decode::<Wheels>(&bytes[..bytes.len() - 3]).unwrap_err();
    assert!(
        matches!(e, WireError::Malformed { what: "Wheels", .. }),
        "{e}"
    );
    assert!(e.to_string().contains("truncated"), "{e}");
    let mut long = bytes.clone();
    long.push(0);
    assert!(matches!(
        decode::<Wheels>(&long),
        Err(WireError::Trailing { extra: 1, .. })
    ));
    let huge = vec![0u8; MAX_PAYLOAD_BYTES + 1];
    assert!(matches!(
        decode::<Wheels>(&huge),
        Err(WireError::Oversized { .. })
    ));
    // A length prefix that claims more than the limit is refused, not allocated.
    let mut lie = encode(&Advance {
        header: StepHeader::new(1, 1),
        steps: 1,
        contact_forces_n: vec![],
    });
    lie[20..28].copy_from_slice(&(u64::MAX / 2).to_le_bytes());
    assert!(decode::<Advance>(&lie).is_err());
}

#[test]
fn wrong_version_and_non_finite_numbers_are_refused() {
    let mut bytes = encode(&wheels());
    bytes[0..4].copy_from_slice(&99u32.to_le_bytes());
    let e = decode::<Wheels>(&bytes).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!("Wheels: protocol version 99, this node speaks {PROTOCOL_VERSION}")
    );
    let mut w = wheels();
    w.wheels[2].w_m = f64::NAN;
    let e = decode::<Wheels>(&encode(&w)).unwrap_err();
    assert_eq!(e.to_string(), "Wheels: wheels[2].w_m is not finite (NaN)");
    let a = Advance {
        header: StepHeader::new(1, 1),
        steps: 1,
        contact_forces_n: vec![1.0, f64::INFINITY],
    };
    assert!(decode::<Advance>(&encode(&a))
        .unwrap_err()
        .to_string()
        .contains("contact_forces_n[1] is not finite"));
    assert_eq!(
        expect_count("Wheels", "wheels", 3, 4)
            .unwrap_err()
            .to_string(),
        "Wheels: wheels has 3 entries, expected 4"
    );
}

#[test]
fn run_ids_and_keys() {
    assert!(keys::valid_run_id("run-42_a"));
    assert!(!keys::valid_run_id("a/b") && !keys::valid_run_id("") && !keys::valid_run_id("*"));
    assert_eq!(
        keys::advance("r1", "cars-1-5"),
        "railcosim/r1/master_to_vehicle/cars-1-5/advance"
    );
    assert_eq!(keys::vehicle_id(6, 10), "cars-6-10");
    assert!(keys::valid_run_id(&keys::vehicle_id(6, 10)));
    assert!(keys::alive("r1", "vehicle").starts_with(&keys::root("r1")));
}

#[test]
fn hello_names_its_cars_and_refuses_car_zero() {
    let w = Wheel {
        x_m: -20.0,
        w_m: 0.0,
        v_ms: 0.0,
        prescribed_force_n: None,
        assumed_force_n: 1e5,
    };
    let mut h = Hello {
        protocol: PROTOCOL_VERSION,
        scenario_digest: "0123456789abcdef".into(),
        model: "test".into(),
        first_car: 3,
        cars: 1,
        wheelsets: 4,
        static_forces_n: vec![1e5; 4],
        initial_wheels: vec![w; 4],
        response: Some(Response {
            exact: true,
            lags: 2,
            blocks: vec![ResponseBlock {
                first: 0,
                wheels: 4,
                compliance_m_per_n: vec![-1e-9; 32],
            }],
        }),
    };
    assert_eq!(decode::<Hello>(&encode(&h)).unwrap(), h);
    // A response that does not fit its wheelsets is refused, naming the field.
    let mut bad = h.clone();
    bad.response.as_mut().unwrap().blocks[0]
        .compliance_m_per_n
        .pop();
    let e = decode::<Hello>(&encode(&bad)).unwrap_err().to_string();
    assert!(
        e.contains("compliance_m_per_n has 31 entries, expected lags × wheels² = 32"),
        "{e}"
    );
    let mut bad = h.clone();
    bad.response.as_mut().unwrap().blocks[0].first = 1;
    let e = decode::<Hello>(&encode(&bad)).unwrap_err().to_string();
    assert!(
        e.contains("response.blocks[0] covers wheelsets 1..5"),
        "{e}"
    );
    let mut bad = h.clone();
    bad.response.as_mut().unwrap().lags = MAX_LAGS + 1;
    assert!(decode::<Hello>(&encode(&bad)).is_err());
    // Layout of docs/protocol.md: u32 version, String digest (u64 len + 16
    // bytes), String model (u64 + 4), then u32 first_car, u32 cars, u32 wheelsets.
    let b = encode(&h);
    let at = 4 + 8 + 16 + 8 + 4;
    assert_eq!(&b[at..at + 12], &[3, 0, 0, 0, 1, 0, 0, 0, 4, 0, 0, 0]);
    h.first_car = 0;
    let e = decode::<Hello>(&encode(&h)).unwrap_err();
    assert!(e.to_string().contains("first_car"), "{e}");
}

#[test]
fn peek_header_reads_the_first_sixteen_bytes() {
    let w = wheels();
    assert_eq!(peek_header(&encode(&w)), Some(w.header));
    assert_eq!(peek_header(&[1, 2, 3]), None);
}

/// The field names of a `name Type, …` layout, sorted.
fn layout_names(layout: &str) -> Vec<String> {
    let mut v: Vec<String> = layout
        .split(", ")
        .map(|f| f.split(' ').next().unwrap().to_string())
        .collect();
    v.sort();
    v
}

fn serde_names<T: serde::Serialize>(m: &T) -> Vec<String> {
    // serde_json sorts an object's keys.
    serde_json::to_value(m)
        .unwrap()
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect()
}

#[test]
fn each_layout_names_the_fields_of_its_type() {
    use super::to_monitor::{End, Step};
    let w = wheels();
    let h = StepHeader::new(1, 1);
    let step = Step {
        header: h,
        t_s: 0.0,
        cars: vec![car()],
        midspan_deflection_m: 0.0,
        midspan_acc_ms2: 0.0,
        contact_forces_n: vec![],
        coupling_residual: 0.0,
        front_x_m: 0.0,
        front_irregularity_m: 0.0,
    };
    let end = End {
        protocol: PROTOCOL_VERSION,
        ok: true,
        steps: 1,
        reason: String::new(),
        summary_json: String::new(),
    };
    let hello = Hello {
        protocol: PROTOCOL_VERSION,
        scenario_digest: String::new(),
        model: String::new(),
        first_car: 1,
        cars: 1,
        wheelsets: 4,
        static_forces_n: vec![],
        initial_wheels: vec![],
        response: None,
    };
    let adv = Advance {
        header: h,
        steps: 1,
        contact_forces_n: vec![],
    };
    let commit = Commit {
        header: h,
        steps: 1,
        contact_forces_n: None,
    };
    let committed = Committed {
        header: h,
        steps: 1,
        cars: vec![],
    };
    let batch = super::to_monitor::Steps {
        protocol: PROTOCOL_VERSION,
        steps: vec![],
    };
    let journal = super::master_to_logger::Journal {
        protocol: PROTOCOL_VERSION,
        seq: 1,
        records: vec![],
    };
    let checks = [
        (Wheels::LAYOUT, serde_names(&w)),
        (Step::LAYOUT, serde_names(&step)),
        (End::LAYOUT, serde_names(&end)),
        (Hello::LAYOUT, serde_names(&hello)),
        (Advance::LAYOUT, serde_names(&adv)),
        (Commit::LAYOUT, serde_names(&commit)),
        (Committed::LAYOUT, serde_names(&committed)),
        (super::to_monitor::Steps::LAYOUT, serde_names(&batch)),
        (Welcome::LAYOUT, serde_names(&Welcome::accept())),
    ];
    for (layout, names) in checks {
        assert_eq!(layout_names(layout), names, "{layout}");
    }
    let j = super::master_to_logger::Journal::LAYOUT;
    assert_eq!(
        layout_names(j.split_once(" {").unwrap().0),
        serde_names(&journal)
    );
    // The shared types too.
    for (ty, names) in [
        ("StepHeader", serde_names(&h)),
        ("Wheel", serde_names(&w.wheels[0])),
        ("CarAcc", serde_names(&car())),
        (
            "Response",
            serde_names(&Response {
                exact: true,
                lags: 1,
                blocks: vec![],
            }),
        ),
        (
            "ResponseBlock",
            serde_names(&ResponseBlock {
                first: 0,
                wheels: 1,
                compliance_m_per_n: vec![],
            }),
        ),
    ] {
        let inner = SHARED_LAYOUT
            .split("; ")
            .find(|t| t.starts_with(&format!("{ty} ")))
            .unwrap();
        let fields = inner.split_once("{ ").unwrap().1.trim_end_matches(" }");
        assert_eq!(layout_names(fields), names, "{ty}");
    }
}

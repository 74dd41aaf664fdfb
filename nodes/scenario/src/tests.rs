use super::*;

fn load(overrides: &[&str]) -> Result<Scenario, ScenarioError> {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml_str(DEFAULT_SCENARIO_TOML, &o)
}

fn refused(overrides: &[&str]) -> String {
    match load(overrides) {
        Ok(_) => panic!("{overrides:?} was accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn default_is_the_papers_case() {
    let s = Scenario::default_scenario();
    assert_eq!(s.train.cars, 10);
    assert_eq!(s.train.model, VehicleKind::Sks300);
    assert_eq!(s.train.suspension, Suspension::Linear);
    assert_eq!(s.track.model, TrackModel::Linear);
    assert_eq!(s.track.irregularity, TrackClass::Class5);
    assert_eq!(s.bridge.support, BridgeSupport::SimplySupported);
    assert_eq!(s.run.speed_kmh, 300.0);
    // docs/MODEL.md §2: static wheelset load ≈ 134.8 kN.
    assert!((s.static_axle_load_n() - 134.8e3).abs() < 0.1e3);
    // docs/MODEL.md §3: linearised Hertz ≈ 1.25e9 N/m per wheel, two wheels per wheelset.
    let k = s.linear_contact_stiffness_n_per_m() / 2.0;
    assert!((k / 1.25e9 - 1.0).abs() < 0.01, "{k}");
}

#[test]
fn negative_mass_is_refused_with_field_and_value() {
    let m = refused(&["train.car.body_mass_kg=-1"]);
    assert!(m.contains("train.car.body_mass_kg = -1"), "{m}");
    assert!(m.contains("allowed (0"), "{m}");
}

#[test]
fn non_finite_is_refused() {
    let m = refused(&["bridge.section.area_m2=nan"]);
    assert!(
        m.contains("bridge.section.area_m2 = NaN: must be a finite number"),
        "{m}"
    );
    let m = refused(&["run.speed_kmh=inf"]);
    assert!(m.contains("run.speed_kmh = inf"), "{m}");
}

#[test]
fn unknown_field_is_refused() {
    let text =
        DEFAULT_SCENARIO_TOML.replace("length_m = 30.0\n", "length_m = 30.0\nspan_count = 3\n");
    let e = Scenario::from_toml_str(&text, &[]).unwrap_err().to_string();
    assert!(e.contains("unknown field `span_count`"), "{e}");
    // An override of a field that does not exist is refused before parsing.
    let m = refused(&["bridge.span_count=3"]);
    assert!(
        m.contains("bridge.span_count") && m.contains("no field `span_count`"),
        "{m}"
    );
}

#[test]
fn track_class_that_does_not_exist_is_refused() {
    let m = refused(&["track.irregularity=7"]);
    assert!(m.contains("unknown variant `7`"), "{m}");
    assert!(m.contains("smooth") && m.contains("`6`"), "{m}");
}

#[test]
fn time_step_too_large_for_contact_is_refused() {
    let m = refused(&["run.dt_s=0.002"]);
    assert!(
        m.contains("run.dt_s = 0.002: too large for the wheel-rail contact dynamics"),
        "{m}"
    );
    // And the bound itself is the one stated: 10 steps per contact period.
    let s = Scenario::default_scenario();
    let dt_max = 1.0 / (10.0 * s.contact_frequency_hz());
    assert!(load(&[&format!("run.dt_s={}", dt_max * 0.999)]).is_ok());
    assert!(load(&[&format!("run.dt_s={}", dt_max * 1.001)]).is_err());
}

#[test]
fn several_issues_are_all_reported() {
    let m = refused(&["train.cars=0", "bridge.damping_ratio=2.0"]);
    assert!(m.contains("train.cars = 0"), "{m}");
    assert!(m.contains("bridge.damping_ratio = 2"), "{m}");
    // A suspension type is one of three by its type: refused as it is read.
    let m = refused(&["train.suspension=4"]);
    assert!(
        m.contains(
            "train.suspension = 4: allowed 1 (linear), 2 (rubber secondary), 3 (rubber primary)"
        ),
        "{m}"
    );
}

#[test]
fn overrides_set_fields_of_every_type() {
    let s = load(&[
        "run.speed_kmh=200",
        "track.model=nonlinear",
        "track.irregularity=smooth",
        "train.cars=3",
        "bridge.support=elastic",
        "bridge.support_ratio=0.5",
        "track.present=false",
    ])
    .unwrap();
    assert_eq!(s.run.speed_kmh, 200.0);
    assert_eq!(s.track.model, TrackModel::Nonlinear);
    assert_eq!(s.track.irregularity, TrackClass::Smooth);
    assert_eq!(s.train.cars, 3);
    assert_eq!(s.bridge.support, BridgeSupport::Elastic);
    assert!(!s.track.present);
    // A numeric track class given bare on the command line.
    assert_eq!(
        load(&["track.irregularity=4"]).unwrap().track.irregularity,
        TrackClass::Class4
    );
    assert!(matches!(
        load(&["nonsense"]),
        Err(ScenarioError::OverrideSyntax(_))
    ));
}

#[test]
fn digest_is_stable_and_sensitive() {
    let a = Scenario::default_scenario();
    assert_eq!(a.digest(), Scenario::default_scenario().digest());
    let b = load(&["run.speed_kmh=299.99"]).unwrap();
    assert_ne!(a.digest(), b.digest());
    // Canonical TOML round-trips to the same scenario.
    assert_eq!(
        Scenario::from_toml_str(&a.to_toml_string(), &[]).unwrap(),
        a
    );
}

#[test]
fn elastic_support_needs_a_ratio() {
    let m = refused(&["bridge.support=elastic"]);
    assert!(
        m.contains("bridge.support_ratio = 0: must be > 0 for an elastic support"),
        "{m}"
    );
}

/// Every numeric field of the default scenario set to values a careless or
/// hostile user gives (0, −1, 1e-12, 1e300, NaN, ∞, an integer beyond i64,
/// a word): each is taken or refused, and every refusal names the field.
#[test]
fn every_refusal_of_a_numeric_field_names_it() {
    fn leaves(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (k, v) in t {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(t) => leaves(t, &path, out),
                toml::Value::Integer(_) | toml::Value::Float(_) => out.push(path),
                _ => {}
            }
        }
    }
    let table: toml::Table = toml::from_str(crate::DEFAULT_SCENARIO_TOML).unwrap();
    let mut fields = Vec::new();
    leaves(&table, "", &mut fields);
    assert!(fields.len() > 30, "{fields:?}");
    let values = [
        "0",
        "-1",
        "1e-12",
        "1e300",
        "nan",
        "inf",
        "99999999999999999999999",
        "x",
    ];
    let mut unnamed = Vec::new();
    let mut refused = 0;
    for f in &fields {
        for v in values {
            if let Err(e) =
                Scenario::from_toml_str(crate::DEFAULT_SCENARIO_TOML, &[format!("{f}={v}")])
            {
                refused += 1;
                if !e.to_string().contains(f.as_str()) {
                    unnamed.push(format!("{f}={v}: {e}"));
                }
            }
        }
    }
    assert!(refused > fields.len(), "only {refused} refusals");
    assert!(
        unnamed.is_empty(),
        "{} refusals name another field or none:\n{}",
        unnamed.len(),
        unnamed.join("\n")
    );
}

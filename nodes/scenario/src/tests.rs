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

/// Values that pass every range check but ask for unbounded work are
/// refused before anything is built, naming the fields that drive the
/// estimate and the estimate; a user raises the limits explicitly.
#[test]
fn work_beyond_the_limits_is_refused_before_it_starts() {
    let d = crate::DEFAULT_SCENARIO_TOML;
    let refused = |set: &str, names: &[&str]| {
        let e = Scenario::from_toml_str(d, &[set.to_string()])
            .unwrap_err()
            .to_string();
        for n in names {
            assert!(e.contains(n), "{set}: {e}");
        }
    };
    // 3.78e12 steps; an irregularity grid of 3.4e10 samples (549 GB before);
    // 1e6 m of approach (17 GB before); 1e300 m (the generator spun forever).
    refused(
        "run.dt_s=1e-12",
        &["3.780e12 steps", "run.dt_s", "--max-steps"],
    );
    refused(
        "track.psd.sample_spacing_m=1e-7",
        &[
            "3.436e10 samples",
            "track.psd.sample_spacing_m",
            "--max-memory-gb",
        ],
    );
    refused("run.approach_m=1e6", &["run.approach_m", "--max-memory-gb"]);
    refused("run.approach_m=1e300", &["steps", "run.approach_m"]);
    // The default crossing's estimate: its steps exactly, its grid as the
    // generator makes it (2^20 samples of 2.5 mm cover ±1310 m ≥ the rail).
    let s = Scenario::default_scenario();
    let e = s.estimate();
    assert_eq!(e.steps, s.run_steps() as f64);
    assert_eq!(e.irregularity_samples, 1048576.0);
    // Raised limits take what the defaults refuse.
    let big = crate::Limits {
        max_steps: 1_000_000_000,
        max_memory_bytes: u64::MAX,
    };
    let s = Scenario::from_toml_str_within(d, &["run.dt_s=1e-8".into()], &big).unwrap();
    assert!(s.estimate().steps > crate::Limits::default().max_steps as f64);
}

/// Each budget refusal leads with the field to change (the one furthest
/// beyond the default scenario in the direction that grows the work), its
/// value, the estimate against its limit and the flag that raises it
/// (issue 34: `train.car_spacing_m=1e6` spoke of memory, not of the field).
#[test]
fn a_budget_refusal_names_the_field_that_drives_it() {
    let leads = |set: &[&str], line: &str| {
        let e = refused(set);
        let first = e.lines().nth(1).unwrap_or_default().trim_start();
        assert!(first.starts_with(line), "{set:?}: {e}");
    };
    // Memory: the train's length makes the rail and its irregularity grid.
    leads(
        &["train.cars=2", "train.car_spacing_m=1e6"],
        "- train.car_spacing_m = 1000000: the run would need about",
    );
    leads(
        &["track.psd.sample_spacing_m=1e-7"],
        "- track.psd.sample_spacing_m = 0.0000001: the run would need about",
    );
    leads(
        &["run.rail_margin_m=1e7"],
        "- run.rail_margin_m = 10000000: the run would need about",
    );
    leads(
        &["run.approach_m=1e6"],
        "- run.approach_m = 1000000: the run would need about",
    );
    // Steps: the distance, the step and the speed.
    leads(
        &["run.dt_s=1e-12"],
        "- run.dt_s = 0.000000000001: the run would take 3.780e12 steps",
    );
    leads(
        &["run.speed_kmh=1", "run.dt_s=1e-7"],
        "- run.dt_s = 0.0000001: the run would take",
    );
    leads(
        &["bridge.length_m=500", "run.settling_m=1e9"],
        "- run.settling_m = 1000000000: the run would take",
    );
    // Both name the limit's flag and what it is.
    let e = refused(&["train.cars=2", "train.car_spacing_m=1e6"]);
    assert!(e.contains("at most 4.0 GB allowed: change train.car_spacing_m (or --max-memory-gb raises the limit)"), "{e}");
    let e = refused(&["run.dt_s=1e-12"]);
    assert!(
        e.contains("at most 50000000 allowed: change run.dt_s (or --max-steps raises the limit)"),
        "{e}"
    );
}

/// A scenario file's refusals name the file: not TOML, a field of the wrong
/// type, a value out of range. An override's own mistake does not.
#[test]
fn a_scenario_files_refusals_name_the_file() {
    let dir = std::env::temp_dir().join(format!("railcosim-scenario-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_string_lossy().into_owned()
    };
    let not_toml = write("not.toml", "this is = = not toml");
    let e = Scenario::load(Some(&not_toml), &[])
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(&format!("{not_toml}: scenario is not valid TOML")),
        "{e}"
    );
    let bad = write(
        "bad.toml",
        &DEFAULT_SCENARIO_TOML.replace("speed_kmh = 300.0", "speed_kmh = -3.0"),
    );
    let e = Scenario::load(Some(&bad), &[]).unwrap_err().to_string();
    assert!(
        e.starts_with(&format!("{bad}: invalid scenario")) && e.contains("run.speed_kmh = -3"),
        "{e}"
    );
    let e = Scenario::load(Some(&bad), &["nonsense".into()])
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("bad override `nonsense`"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every cross-field check names the field it refuses, its value and the
/// field it is measured against (issue 34: a test per check).
#[test]
fn every_cross_field_refusal_names_both_fields() {
    let cases: [(&[&str], &str, &str); 7] = [
        (
            &["train.car.half_wheelbase_m=9"],
            "train.car.half_wheelbase_m = 9",
            "train.car.half_bogie_distance_m",
        ),
        (
            &["train.car_spacing_m=20"],
            "train.car_spacing_m = 20",
            "train.car.half_bogie_distance_m + train.car.half_wheelbase_m",
        ),
        (
            &["track.psd.min_wavelength_m=40"],
            "track.psd.min_wavelength_m = 40",
            "track.psd.max_wavelength_m",
        ),
        (
            &["track.psd.sample_spacing_m=0.01"],
            "track.psd.sample_spacing_m = 0.01",
            "track.psd.min_wavelength_m",
        ),
        (
            &["bridge.support=\"elastic\"", "bridge.support_ratio=0"],
            "bridge.support_ratio = 0",
            "bridge.support",
        ),
        (
            &["run.dt_s=0.01"],
            "run.dt_s = 0.01",
            "contact.hertz_constant_n_per_m1_5",
        ),
        (
            &[
                "integration.newmark_gamma=0.9",
                "integration.newmark_beta=0.25",
            ],
            "integration.newmark_beta = 0.25",
            "γ = 0.9",
        ),
    ];
    for (set, field, other) in cases {
        let e = refused(set);
        assert!(e.contains(field) && e.contains(other), "{set:?}: {e}");
    }
    let e = refused(&["bridge.rigid=true", "track.present=false"]);
    assert!(
        e.contains("track.present = false") && e.contains("rigid bridge"),
        "{e}"
    );
}

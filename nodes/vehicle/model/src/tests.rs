use super::rubber::*;
use super::*;
use railcosim_scenario::Scenario;
use std::f64::consts::PI;

fn scenario(overrides: &[&str]) -> Scenario {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::load(None, &o).unwrap()
}

#[test]
fn body_bounce_and_pitch_match_closed_form() {
    // Independent closed form: the body on two series suspensions (secondary
    // in series with the bogie's two primaries and two Hertz contacts, bogies
    // massless and rigid): bounce ω² = 2k/M_c, pitch ω² = 2k·L_c²/J_c.
    let s = scenario(&[]);
    let c = &s.train.car;
    let kh = s.linear_contact_stiffness_n_per_m();
    let k = 1.0
        / (1.0 / c.secondary_stiffness_n_per_m
            + 1.0 / (2.0 * c.primary_stiffness_n_per_m)
            + 1.0 / (2.0 * kh));
    let f_bounce = (2.0 * k / c.body_mass_kg).sqrt() / (2.0 * PI);
    let f_pitch =
        (2.0 * k * c.half_bogie_distance_m.powi(2) / c.body_pitch_inertia_kgm2).sqrt() / (2.0 * PI);
    // docs/MODEL.md §2 quotes ≈ 0.72 and ≈ 0.90 Hz.
    assert!((f_bounce - 0.72).abs() < 0.01, "{f_bounce}");
    assert!((f_pitch - 0.90).abs() < 0.01, "{f_pitch}");
    let modes = modes::vehicle_modes(&s);
    assert_eq!(modes.len(), 10);
    // The full 10-DOF model adds the bogie masses (3040 kg against 10 440 kg of
    // body per primary pair): they lower the body modes by about
    // ½·(m_b/M_share)·(k/k_p-side) ≈ 0.3%; 1% is the stated tolerance.
    let bounce = modes
        .iter()
        .find(|m| m.description.starts_with("car-body bounce"))
        .unwrap();
    let pitch = modes
        .iter()
        .find(|m| m.description.starts_with("car-body pitch"))
        .unwrap();
    assert!(
        (bounce.freq_hz / f_bounce - 1.0).abs() < 0.01,
        "{} vs {f_bounce}",
        bounce.freq_hz
    );
    assert!(
        (pitch.freq_hz / f_pitch - 1.0).abs() < 0.01,
        "{} vs {f_pitch}",
        pitch.freq_hz
    );
    assert!(bounce.freq_hz < pitch.freq_hz);
    // Damped pitch ≈ 0.87 Hz (docs/MODEL.md §2).
    let fd = pitch.damped_freq_hz.unwrap();
    assert!((fd - 0.87).abs() < 0.02, "{fd}");
    // Bogie and wheelset modes are far above the body modes (bogie pitch:
    // ω² = 2k_p·L_t²/J_b → 4.9 Hz).
    assert!(modes[2].freq_hz > 4.0);
}

#[test]
fn modes_are_mass_orthonormal() {
    let s = scenario(&[]);
    let (m, _, _) = sks300::Car::equivalent_linear(&s);
    let modes = modes::vehicle_modes(&s);
    for (i, a) in modes.iter().enumerate() {
        for (j, b) in modes.iter().enumerate() {
            let p: f64 = (0..10).map(|d| a.shape[d] * m[(d, d)] * b.shape[d]).sum();
            let e = if i == j { 1.0 } else { 0.0 };
            assert!((p - e).abs() < 1e-9, "({i},{j}) {p}");
        }
    }
}

fn berg() -> BergParams {
    BergParams {
        k_e: 1.0e5,
        f_fmax: 200.0,
        x2: 1.0e-3,
        k_v: 2.0e5,
        c_v: 400.0,
    }
}

#[test]
fn friction_from_rest_reaches_half_at_x2_and_saturates() {
    let p = berg();
    let (f, _) = p.friction_branch(p.x2, 0.0, 0.0, 1);
    assert!((f - p.f_fmax / 2.0).abs() < 1e-12 * p.f_fmax);
    let (f, _) = p.friction_branch(1.0, 0.0, 0.0, 1);
    assert!(f < p.f_fmax && f > 0.999 * p.f_fmax);
    let (f, _) = p.friction_branch(-1.0, 0.0, 0.0, -1);
    assert!(f > -p.f_fmax && f < -0.999 * p.f_fmax);
}

#[test]
fn friction_is_continuous_at_reversal_and_bounded() {
    let p = BergParams { c_v: 0.0, ..berg() };
    let mut mem = BergMemory::default();
    let mut x = 0.0;
    let mut last = 0.0;
    // Up to 3 mm, back to −2 mm, up to 0.5 mm, in 1 µm steps.
    for &(target, step) in &[(3e-3, 1e-6), (-2e-3, -1e-6), (0.5e-3, 1e-6)] {
        while (target - x) * step > 0.0 {
            x += step;
            let (f, _, m) = p.friction_step(x, &mem);
            assert!(f.abs() < p.f_fmax, "|F_f| reached F_fmax at x = {x}");
            // Continuity: a 1 µm step changes F_f by at most its initial
            // tangent F_fmax(1 ± α)/x₂ ≤ 2·F_fmax/x₂ times the step.
            assert!(
                (f - last).abs() <= 2.0 * p.f_fmax / p.x2 * 1e-6 * 1.0001,
                "jump at x = {x}: {last} -> {f}"
            );
            last = f;
            mem = m;
        }
    }
}

#[test]
fn friction_energy_per_cycle_matches_closed_form() {
    // Steady loop between ±A: the loading branch starts at (−A, −F_r) and ends
    // at (A, F_r); the unloading branch is its mirror, so E = 2∫F_load dx with
    // ∫₀^{2A} [F_fs + u/(a+u)(F_max − F_fs)] du
    //   = 2A·F_fs + (F_max − F_fs)(2A − a·ln((a + 2A)/a)),  a = x₂(1 − F_fs/F_max).
    let p = BergParams {
        k_e: 0.0,
        c_v: 0.0,
        ..berg()
    };
    for &amp in &[0.5e-3, 2e-3, 5e-3] {
        let mut fr = 0.0;
        for _ in 0..200 {
            let fs = -fr;
            let a = p.x2 * (1.0 - fs / p.f_fmax);
            fr = fs + 2.0 * amp / (a + 2.0 * amp) * (p.f_fmax - fs);
        }
        let fs = -fr;
        let a = p.x2 * (1.0 - fs / p.f_fmax);
        let integral =
            2.0 * amp * fs + (p.f_fmax - fs) * (2.0 * amp - a * ((a + 2.0 * amp) / a).ln());
        let e_exact = 2.0 * integral;
        // The loop from rest settles geometrically: 30 cycles are steady.
        let l = harmonic_loop(&p, amp, 1.0, 30, 4000);
        // Trapezoidal loop area at 4000 points per cycle: error ~1e-6 relative.
        assert!(
            (l.energy_j / e_exact - 1.0).abs() < 1e-4,
            "A = {amp}: {} vs {e_exact}",
            l.energy_j
        );
    }
}

#[test]
fn maxwell_equivalents_match_closed_form() {
    let p = BergParams {
        f_fmax: 0.0,
        k_e: 0.0,
        ..berg()
    };
    let tau = p.c_v / p.k_v;
    for &f in &[1.0, 5.0, 20.0] {
        let w: f64 = 2.0 * PI * f;
        let wt2 = (w * tau).powi(2);
        let l = harmonic_loop(&p, 1e-3, f, 6, 2000);
        let k = p.k_v * wt2 / (1.0 + wt2);
        let c = p.c_v / (1.0 + wt2);
        assert!(
            (l.k_eq - k).abs() < 1e-3 * p.k_v,
            "{f} Hz: k {} vs {k}",
            l.k_eq
        );
        assert!(
            (l.c_eq / c - 1.0).abs() < 1e-3,
            "{f} Hz: c {} vs {c}",
            l.c_eq
        );
    }
}

#[test]
fn calibrated_rubber_reproduces_type1_within_2_percent() {
    let s = scenario(&[]);
    let car = &s.train.car;
    for (shape, k, c) in [
        (
            &s.train.rubber_secondary,
            car.secondary_stiffness_n_per_m,
            car.secondary_damping_ns_per_m,
        ),
        (
            &s.train.rubber_primary,
            car.primary_stiffness_n_per_m,
            car.primary_damping_ns_per_m,
        ),
    ] {
        let cal = calibrate(shape, &s.train.rubber_calibration, k, c).unwrap();
        // Recompute the averages independently: every grid point simulated in
        // the time domain with the full element (friction + Maxwell ODE).
        let (amps, freqs) = calibration_grid(&s.train.rubber_calibration);
        let (mut ks, mut cs) = (0.0, 0.0);
        for &a in &amps {
            for &f in &freqs {
                let l = harmonic_loop(&cal.params, a, f, 10, 1000);
                ks += l.k_eq;
                cs += l.c_eq;
            }
        }
        let n = (amps.len() * freqs.len()) as f64;
        let (ks, cs) = (ks / n, cs / n);
        assert!((ks / k - 1.0).abs() < 0.02, "k: {ks} vs {k}");
        assert!((cs / c - 1.0).abs() < 0.02, "c: {cs} vs {c}");
        // Seed Fig. 5: the loop's major axis steepens with frequency.
        let k1 = harmonic_loop(&cal.params, 1e-3, 1.0, 3, 1000).k_eq;
        let k20 = harmonic_loop(&cal.params, 1e-3, 20.0, 3, 1000).k_eq;
        assert!(k20 > k1, "{k20} <= {k1}");
    }
}

#[test]
fn infeasible_rubber_shape_is_refused() {
    // No damping asked of a rubber whose friction always dissipates.
    let s = scenario(&[
        "train.car.secondary_damping_ns_per_m=0",
        "train.suspension=2",
    ]);
    let e = sks300::Car::new(&s).expect_err("refused");
    assert!(
        e.to_string()
            .contains("rubber calibration of the secondary suspension"),
        "{e}"
    );
}

/// Run a model for `n` steps under the static forces plus a pulse on wheel 0.
fn run_model<M: VehicleModel>(m: &M, n: usize) -> Vec<M::State> {
    let mut st = m.initial_state();
    let mut out = Vec::new();
    for i in 0..n {
        let mut f = m.static_contact_forces();
        if i < 20 {
            f[0] += 5e3;
        }
        st = m.advance(&st, &f).unwrap();
        out.push(st.clone());
    }
    out
}

#[test]
fn static_forces_keep_the_train_at_rest() {
    for susp in ["1", "2", "3"] {
        let s = scenario(&[&format!("train.suspension={susp}"), "train.cars=2"]);
        let t = Sks300Train::new(&s).unwrap();
        let mut st = t.initial_state();
        for _ in 0..100 {
            st = t.advance(&st, &t.static_contact_forces()).unwrap();
        }
        for c in &st.cars {
            assert!(c.kin.u.amax() == 0.0 && c.kin.a.amax() == 0.0);
        }
    }
}

/// One step: advance under `f`.
fn adv1(
    p: &mut dyn VehicleParticipant,
    f: &[f64],
) -> Result<Vec<WheelState>, railcosim_coupling::ParticipantError> {
    p.advance(&[f.to_vec()]).map(|mut w| w.remove(0))
}

/// Commit the last one-step prediction.
fn commit1(
    p: &mut dyn VehicleParticipant,
) -> Result<Vec<railcosim_coupling::CarAcceleration>, railcosim_coupling::ParticipantError> {
    p.begin_commit(None)?;
    p.finish_commit().map(|mut c| c.remove(0))
}

#[test]
fn advance_is_repeatable_and_commit_is_explicit() {
    let s = scenario(&["train.suspension=2", "train.cars=2"]);
    let mut p = Participant::new(Sks300Train::new(&s).unwrap(), "test");
    let mut f = p.static_contact_forces();
    f[1] += 1e4;
    let a = adv1(&mut p, &f).unwrap();
    let b = adv1(&mut p, &f).unwrap();
    assert_eq!(a, b, "the same request gives the same bits");
    // A different request from the same committed state differs.
    let mut g = f.clone();
    g[1] += 1.0;
    assert_ne!(adv1(&mut p, &g).unwrap(), a);
    adv1(&mut p, &f).unwrap();
    commit1(&mut p).unwrap();
    assert!(commit1(&mut p).is_err(), "commit twice without an advance");
    let wheels = p.committed_wheels();
    assert_eq!(wheels, a);
    // A commit under other forces commits the window advanced under them.
    let h = adv1(&mut p, &g).unwrap();
    adv1(&mut p, &f).unwrap();
    p.begin_commit(Some(&[g.clone()])).unwrap();
    p.finish_commit().unwrap();
    assert_eq!(p.committed_wheels(), h);
    // Wrong count and non-finite forces are refused with their cause.
    assert!(adv1(&mut p, &f[1..])
        .unwrap_err()
        .to_string()
        .contains("expected 8 contact forces, got 7"));
    let mut nan = f.clone();
    nan[3] = f64::NAN;
    assert!(adv1(&mut p, &nan)
        .unwrap_err()
        .to_string()
        .contains("wheelset 3 is not finite"));
}

#[test]
fn wheel_positions_follow_the_train_geometry() {
    let s = scenario(&["train.cars=2"]);
    let t = Sks300Train::new(&s).unwrap();
    let st = t.initial_state();
    let w = t.wheels(&st);
    assert_eq!(w.len(), 8);
    assert_eq!(w[0].x_m, -s.run.approach_m);
    // Wheelbase 2.5 m, bogie centres 17.5 m, car spacing 25 m.
    assert!((w[0].x_m - w[1].x_m - 2.5).abs() < 1e-12);
    assert!((w[0].x_m - w[2].x_m - 17.5).abs() < 1e-12);
    assert!((w[0].x_m - w[4].x_m - 25.0).abs() < 1e-12);
    let st = t.advance(&st, &t.static_contact_forces()).unwrap();
    let v = s.run.speed_ms();
    assert!((t.wheels(&st)[0].x_m - (-s.run.approach_m + v * s.run.dt_s)).abs() < 1e-12);
}

#[test]
fn rubber_suspension_responds_like_its_equivalent_linear() {
    // Same pulse on type 1 and type 2: the body responses agree in order of
    // magnitude (the rubber is calibrated to the same mean k, c) but differ.
    let lin = Sks300Train::new(&scenario(&["train.cars=1"])).unwrap();
    let rub = Sks300Train::new(&scenario(&["train.cars=1", "train.suspension=2"])).unwrap();
    let a = run_model(&lin, 2000);
    let b = run_model(&rub, 2000);
    let peak = |v: &Vec<TrainState>| {
        v.iter()
            .map(|s| s.cars[0].kin.a[0].abs())
            .fold(0.0, f64::max)
    };
    let (pa, pb) = (peak(&a), peak(&b));
    assert!(pa > 0.0 && pb > 0.0);
    assert!(pb / pa > 0.3 && pb / pa < 3.0, "{pa} {pb}");
    assert_ne!(pa, pb);
}

#[test]
fn sprung_mass_bounce_frequency() {
    let s = scenario(&["train.model=sprung-mass"]);
    let m = SprungMasses::new(&s).unwrap();
    let modes = modes::vehicle_modes(&s);
    let f = (m.stiffness_n_per_m / m.sprung_mass_kg).sqrt() / (2.0 * PI);
    // The contact spring (2.5e9 N/m) in series changes it by < 1e-4.
    assert!(
        (modes[0].freq_hz / f - 1.0).abs() < 1e-3,
        "{} vs {f}",
        modes[0].freq_hz
    );
    assert!(modes[0].description.contains("sprung-mass"));
}

#[test]
fn moving_force_prescribes_the_static_load() {
    let s = scenario(&["train.model=moving-force", "train.cars=1"]);
    let m = MovingForces::new(&s);
    let st = m.advance(&0, &m.static_contact_forces()).unwrap();
    let w = m.wheels(&st);
    assert!(w
        .iter()
        .all(|w| w.prescribed_force_n == Some(s.static_axle_load_n())));
}

#[test]
fn a_train_split_by_car_gives_the_same_bits_as_the_whole() {
    // Berg suspensions (type 3): the nonlinear path, where any shared state
    // between cars would show.
    let s = scenario(&["train.cars=4", "train.suspension=3"]);
    let mut whole = build(&s).unwrap();
    let ranges = [
        CarRange { first: 1, last: 1 },
        CarRange { first: 2, last: 4 },
    ];
    let mut parts: Vec<_> = ranges.iter().map(|r| build_cars(&s, *r).unwrap()).collect();
    assert_eq!(parts[1].wheel_count(), 12);
    assert_eq!(parts[1].car_count(), 3);
    let joined = |p: &[Box<dyn VehicleParticipant>]| -> Vec<WheelState> {
        p.iter().flat_map(|v| v.committed_wheels()).collect()
    };
    assert_eq!(joined(&parts), whole.committed_wheels());
    let f0 = s.static_axle_load_n();
    for step in 0..50 {
        // Forces that differ by wheel and step.
        let f: Vec<f64> = (0..16)
            .map(|j| f0 * (1.0 + 0.05 * ((step * 16 + j) as f64 * 0.37).sin()))
            .collect();
        let w = adv1(whole.as_mut(), &f).unwrap();
        let mut wp = adv1(parts[0].as_mut(), &f[..4]).unwrap();
        wp.extend(adv1(parts[1].as_mut(), &f[4..]).unwrap());
        assert_eq!(wp, w, "step {step}");
        let c = commit1(whole.as_mut()).unwrap();
        let mut cp = commit1(parts[0].as_mut()).unwrap();
        cp.extend(commit1(parts[1].as_mut()).unwrap());
        assert_eq!(cp, c);
    }
}

#[test]
fn car_ranges_parse_within_the_train() {
    assert_eq!(
        CarRange::parse("6-10", 10),
        Ok(CarRange { first: 6, last: 10 })
    );
    assert_eq!(CarRange::parse("3", 10), Ok(CarRange { first: 3, last: 3 }));
    assert_eq!(
        CarRange::parse("all", 4),
        Ok(CarRange { first: 1, last: 4 })
    );
    for bad in ["0-2", "5-3", "9-11", "x", "1-"] {
        let e = CarRange::parse(bad, 10).unwrap_err();
        assert!(e.contains(bad) && e.contains("<= 10"), "{e}");
    }
}

/// The affine response is what the linear models do: the change of every
/// wheelset displacement over a window under a change of the forces is the
/// sum over lags of the Markov parameters times the force changes
/// (superposition, exact for a linear step up to rounding: 1e-9 of the
/// displacement change, far above f64 rounding of ~1e-15 and far below any
/// error of the wrong sign or lag). Checked for the SKS300 car (blocks of
/// four wheelsets coupled by the bogies) and the sprung masses (one per
/// axle); also that the lag-0 diagonal is the wheelset's step compliance
/// -(K_eff⁻¹)_ww, computed independently from the car's matrices.
#[test]
fn the_markov_parameters_predict_the_linear_response() {
    let s = scenario(&["train.cars=2", "coupling.window_steps=6"]);
    for model in ["sks300", "sprung-mass"] {
        let mut s = s.clone();
        s.train.model = match model {
            "sks300" => railcosim_scenario::VehicleKind::Sks300,
            _ => railcosim_scenario::VehicleKind::SprungMass,
        };
        let mut v = build(&s).unwrap();
        let r = v.response().expect("a linear model offers its response");
        // Two windows of lags (the master's lookahead).
        assert!(r.exact && r.lags == 12);
        let n = v.wheel_count();
        let f0 = v.static_contact_forces();
        // A start that is not at rest: a few committed steps under other forces.
        for i in 0..3 {
            let f: Vec<f64> = (0..n)
                .map(|j| f0[j] * (1.0 + 0.03 * ((i * n + j) as f64).sin()))
                .collect();
            v.advance(&[f]).unwrap();
            v.begin_commit(None).unwrap();
            v.finish_commit().unwrap();
        }
        let base: Vec<Vec<f64>> = (0..6)
            .map(|i| f0.iter().map(|f| f * (1.0 + 0.01 * i as f64)).collect())
            .collect();
        let delta: Vec<Vec<f64>> = (0..6)
            .map(|i| {
                (0..n)
                    .map(|j| 500.0 * (((i + 2) * (j + 1)) as f64).cos())
                    .collect()
            })
            .collect();
        let moved: Vec<Vec<f64>> = base
            .iter()
            .zip(&delta)
            .map(|(b, d)| b.iter().zip(d).map(|(x, y)| x + y).collect())
            .collect();
        let w0 = v.advance(&base).unwrap();
        let w1 = v.advance(&moved).unwrap();
        for i in 0..6 {
            for b in &r.blocks {
                for row in 0..b.wheels {
                    let mut predicted = 0.0;
                    for l in 0..=i {
                        for c in 0..b.wheels {
                            predicted += r.at(b, l, row, c) * delta[i - l][b.first + c];
                        }
                    }
                    let j = b.first + row;
                    let actual = w1[i][j].w_m - w0[i][j].w_m;
                    assert!(
                        (actual - predicted).abs() <= 1e-9 * actual.abs().max(1e-12),
                        "{model}, step {i}, wheel {j}: {actual:e} vs {predicted:e}"
                    );
                }
            }
        }
        // Lag 0, diagonal: the step compliance of the wheelset DOF.
        let (m, k, c) = match model {
            "sks300" => sks300::Car::equivalent_linear(&s),
            _ => {
                let sm = SprungMasses::new(&s).unwrap();
                let (m, c, k) = sm.matrices();
                (m.clone(), k.clone(), c.clone())
            }
        };
        let dt = s.run.dt_s;
        let (beta, gamma) = (s.integration.newmark_beta, s.integration.newmark_gamma);
        let k_eff = &k + &m * (1.0 / (beta * dt * dt)) + &c * (gamma / (beta * dt));
        let inv = k_eff.try_inverse().unwrap();
        let dof = if model == "sks300" { 6 } else { 1 };
        let expect = -inv[(dof, dof)];
        let got = r.at(&r.blocks[0], 0, 0, 0);
        assert!(
            (got - expect).abs() <= 1e-9 * expect.abs(),
            "{model}: {got:e} vs {expect:e}"
        );
    }
}

#[test]
fn advancing_into_a_used_state_gives_advances_bits() {
    // The linear cars write into a state's storage; the rubber ones fall
    // back to `advance`. A used state (another step's, other cars' count)
    // must not leak into the answer.
    for suspension in ["1", "2"] {
        let s = scenario(&[&format!("train.suspension={suspension}"), "train.cars=3"]);
        let train = Sks300Train::new(&s).unwrap();
        let mut f = train.static_contact_forces();
        let mut st = train.initial_state();
        let mut used = Sks300Train::new(&scenario(&["train.cars=1"]))
            .unwrap()
            .initial_state();
        for step in 0..20 {
            let k = (step * 5) % f.len();
            f[k] += 3e3 * (step as f64).sin();
            let want = train.advance(&st, &f).unwrap();
            train.advance_into(&st, &f, &mut used).unwrap();
            assert_eq!(used, want, "suspension {suspension}, step {step}");
            st = want;
        }
    }
}

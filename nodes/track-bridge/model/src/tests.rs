use super::bridge::*;
use super::irregularity::*;
use super::rail::*;
use super::*;
use nalgebra::DMatrix;
use railcosim_scenario::{Scenario, TrackClass};
use std::f64::consts::PI;

fn scenario(overrides: &[&str]) -> Scenario {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::load(None, &o).unwrap()
}

#[test]
fn simply_supported_bridge_frequencies() {
    let s = scenario(&[]);
    let b = &s.bridge;
    let f_t = timoshenko_ss_omega(&b.section, b.length_m, 1) / (2.0 * PI);
    let f_e = euler_ss_omega(&b.section, b.length_m, 1) / (2.0 * PI);
    // docs/MODEL.md §4: 4.70 Hz Timoshenko, 4.88 Hz Euler-Bernoulli.
    assert!((f_t - 4.70).abs() < 0.005, "{f_t}");
    assert!((f_e - 4.88).abs() < 0.005, "{f_e}");
    // Euler-Bernoulli limit: shear stiffness ×1e6 and rotary inertia ×1e-4 (E×1e4, I×1e-4 keep EI).
    let mut sec = b.section.clone();
    sec.shear_modulus_pa *= 1e6;
    sec.youngs_modulus_pa *= 1e4;
    sec.second_moment_m4 *= 1e-4;
    for n in 1..=4 {
        let r = timoshenko_ss_omega(&sec, b.length_m, n) / euler_ss_omega(&sec, b.length_m, n);
        assert!((r - 1.0).abs() < 1e-4, "mode {n}: {r}");
    }
    // The listed modes of the scenario are these.
    let modes = bridge_modes(&s);
    assert_eq!(modes.len(), b.modes);
    assert!((modes[0].freq_hz - f_t).abs() < 1e-12);
    // E·I·π³/L³ of Table 1 is 282.4 MN/m; the seed prints 294.71 MN/m.
    assert!((euler_reference_stiffness(b) / 282.4e6 - 1.0).abs() < 1e-3);
    assert_eq!(
        support_stiffness(&scenario(&["bridge.support=elastic", "bridge.support_ratio=2"]).bridge),
        294.71e6 / 2.0
    );
}

#[test]
fn free_free_modes_in_the_euler_limit() {
    // Free-free Euler-Bernoulli: βL = 4.730041, 7.853205, 10.995608.
    let s = scenario(&[]);
    let mut sec = s.bridge.section.clone();
    sec.shear_modulus_pa *= 1e6;
    sec.youngs_modulus_pa *= 1e4;
    sec.second_moment_m4 *= 1e-4;
    let l = s.bridge.length_m;
    let modes = free_free_modes(&sec, l, 3);
    let ei = sec.youngs_modulus_pa * sec.second_moment_m4;
    let ra = sec.density_kg_m3 * sec.area_m2;
    for (i, bl) in [4.730041, 7.853205, 10.995608].iter().enumerate() {
        let w = (bl / l).powi(2) * (ei / ra).sqrt();
        // The residual rotary inertia and shear of the limit section shift mode n by ~1e-5·n².
        assert!(
            (modes[i].0 / w - 1.0).abs() < 1e-4,
            "mode {i}: {} vs {w}",
            modes[i].0
        );
    }
    // With the real shear and rotary inertia, Timoshenko free-free modes are lower.
    let t = free_free_modes(&s.bridge.section, l, 1);
    assert!(t[0].0 < modes[0].0);
}

#[test]
fn elastic_support_converges_to_both_limits() {
    let ss = scenario(&[]);
    let f_ss: Vec<f64> = bridge_modes(&ss).iter().map(|m| m.freq_hz).collect();
    // Stiff supports (γ_sup → 0): the first flexural modes tend to the simply
    // supported ones (the two rigid modes go to very high frequency and are
    // then truncated by the modal basis, so compare the lowest modes).
    let stiff = scenario(&[
        "bridge.support=elastic",
        "bridge.support_ratio=1e-5",
        "bridge.modes=14",
    ]);
    let f_st: Vec<f64> = bridge_modes(&stiff).iter().map(|m| m.freq_hz).collect();
    assert!(
        (f_st[0] / f_ss[0] - 1.0).abs() < 0.01,
        "{} vs {}",
        f_st[0],
        f_ss[0]
    );
    // Soft supports (γ_sup → ∞): two near-zero rigid modes, then the free-free ones.
    // γ_sup = 1000: K_E-S = 295 kN/m under a 942 t girder, rigid modes ≈ 0.1-0.2 Hz.
    let soft = scenario(&[
        "bridge.support=elastic",
        "bridge.support_ratio=1e3",
        "bridge.modes=4",
    ]);
    let f_so: Vec<f64> = bridge_modes(&soft).iter().map(|m| m.freq_hz).collect();
    assert_eq!(f_so.len(), 6);
    assert!(f_so[0] < 0.2 && f_so[1] < 0.4, "{f_so:?}");
    let ff = free_free_modes(&soft.bridge.section, soft.bridge.length_m, 4);
    for i in 0..4 {
        let f = ff[i].0 / (2.0 * PI);
        assert!(
            (f_so[i + 2] / f - 1.0).abs() < 1e-3,
            "mode {i}: {} vs {f}",
            f_so[i + 2]
        );
    }
    // Monotonic: softer supports lower the first mode.
    let mid = scenario(&["bridge.support=elastic", "bridge.support_ratio=0.5"]);
    let f_mid = bridge_modes(&mid)[0].freq_hz;
    assert!(f_mid < f_ss[0] && f_mid > f_so[1]);
}

/// Fryba: midspan of an undamped simply supported Euler beam under one moving
/// force P at speed v, from the modal series (n up to `terms`), maximised over
/// the passage and the free vibration after it. Returns max deflection / static.
fn fryba_daf(alpha: f64, terms: usize) -> f64 {
    // Nondimensional: L = 1, ω₁ = π², m = 1, EI = 1; static midspan = 1/48.
    let l = 1.0;
    let w1 = PI * PI;
    let v = alpha * 2.0 * (w1 / (2.0 * PI)) * l;
    let t_cross = l / v;
    let mut best: f64 = 0.0;
    let nt = 20000;
    let t_end = t_cross + 2.0 * (2.0 * PI / w1);
    for it in 0..=nt {
        let t = t_end * it as f64 / nt as f64;
        let mut w = 0.0;
        for n in 1..=terms {
            let nf = n as f64;
            let wn = nf * nf * w1;
            let om = nf * PI * v / l;
            let amp = 2.0 / (wn * wn - om * om);
            let q = |t: f64| amp * ((om * t).sin() - om / wn * (wn * t).sin());
            let qd = |t: f64| amp * (om * (om * t).cos() - om * (wn * t).cos());
            let qn = if t <= t_cross {
                q(t)
            } else {
                let dt = t - t_cross;
                q(t_cross) * (wn * dt).cos() + qd(t_cross) / wn * (wn * dt).sin()
            };
            w += qn * (nf * PI / 2.0).sin();
        }
        best = best.max(w);
    }
    best * 48.0
}

#[test]
fn moving_force_on_the_bridge_matches_fryba() {
    // docs/MODEL.md §8 (Fryba): 1.065 at α = 0.2, 1.705 at 0.5, 1.732 at 0.62.
    for (alpha, quoted) in [(0.2, 1.065), (0.5, 1.705), (0.62, 1.732)] {
        let series = fryba_daf(alpha, 40);
        assert!(
            (series / quoted - 1.0).abs() < 0.005,
            "series at α = {alpha}: {series}"
        );
        // The co-simulated crossing: no track, one constant force, Euler limit.
        let f1 = euler_ss_omega(&euler_bridge(), 30.0, 1) / (2.0 * PI);
        let v = alpha * 2.0 * f1 * 30.0;
        let mut s = scenario(&[
            "track.present=false",
            "bridge.modes=9",
            "train.model=moving-force",
            "run.dt_s=1e-4",
        ]);
        s.bridge.section = euler_bridge();
        s.run.speed_kmh = v * 3.6;
        let p = 100e3;
        let wheels = [WheelState {
            x_m: 0.0,
            w_m: 0.0,
            v_ms: 0.0,
            prescribed_force_n: Some(p),
            ..Default::default()
        }];
        let mut tb = TrackBridge::new(&s, &wheels, &[p]).unwrap();
        let t_end = 30.0 / v + 2.0 / f1;
        let steps = (t_end / 1e-4) as u64;
        let mut max_defl: f64 = 0.0;
        for n in 1..=steps {
            let w = [WheelState {
                x_m: v * n as f64 * 1e-4,
                ..wheels[0]
            }];
            tb.solve(&w).unwrap();
            max_defl = max_defl.max(tb.commit().unwrap().midspan_deflection_m);
        }
        let b = euler_bridge();
        let st = p * 30f64.powi(3) / (48.0 * b.youngs_modulus_pa * b.second_moment_m4);
        let daf = max_defl / st;
        // 1%: 9 modes leave out < 1e-4 of the static midspan deflection, and
        // Newmark at dt = T₁/2000 adds < 1e-5 phase error per period.
        assert!(
            (daf / series - 1.0).abs() < 0.01,
            "α = {alpha}: {daf} vs {series}"
        );
    }
}

fn euler_bridge() -> railcosim_scenario::Beam {
    let mut sec = scenario(&[]).bridge.section;
    sec.shear_modulus_pa *= 1e6;
    sec.youngs_modulus_pa *= 1e4;
    sec.second_moment_m4 *= 1e-4;
    sec
}

#[test]
fn rail_element_frequencies_match_timoshenko() {
    // A simply supported lumped rail, 12 m, 40 elements: FE vs exact Timoshenko.
    let s = scenario(&[]);
    let sec = BeamSection::of(&s.track.rail, 2.0);
    let (l, ne) = (12.0, 40);
    let el = Element::new(sec, l / ne as f64);
    let nd = 2 * (ne + 1);
    let mut k = DMatrix::<f64>::zeros(nd, nd);
    let mut m = DMatrix::<f64>::zeros(nd, nd);
    let (ke, me) = (el.stiffness(), el.mass());
    for e in 0..ne {
        for i in 0..4 {
            for j in 0..4 {
                k[(2 * e + i, 2 * e + j)] += ke[i][j];
                m[(2 * e + i, 2 * e + j)] += me[i][j];
            }
        }
    }
    // Pin both ends (w = 0).
    let keep: Vec<usize> = (0..nd).filter(|&d| d != 0 && d != 2 * ne).collect();
    let kk = DMatrix::from_fn(keep.len(), keep.len(), |i, j| k[(keep[i], keep[j])]);
    let mm = DMatrix::from_fn(keep.len(), keep.len(), |i, j| m[(keep[i], keep[j])]);
    let chol = mm.cholesky().unwrap();
    let linv = chol.l().try_inverse().unwrap();
    let a = &linv * kk * linv.transpose();
    let mut ev: Vec<f64> = a
        .symmetric_eigen()
        .eigenvalues
        .iter()
        .map(|x| x.sqrt())
        .collect();
    ev.sort_by(f64::total_cmp);
    // The exact formula per rail equals the lumped pair's (all terms scale by 2).
    let beam = s.track.rail.clone();
    for n in 1..=3 {
        let exact = timoshenko_ss_omega(&beam, l, n);
        // Cubic elements at 40 per span: < 0.1% on the first modes.
        assert!(
            (ev[n - 1] / exact - 1.0).abs() < 1e-3,
            "mode {n}: {} vs {exact}",
            ev[n - 1]
        );
    }
}

#[test]
fn static_rail_deflection_matches_beam_on_elastic_foundation() {
    // Linear track, far from the bridge. Smeared foundation: pad and ballast
    // in series per seat, two seats per sleeper, over the sleeper spacing.
    // Timoshenko beam on a Winkler foundation, point load P (Fourier):
    //   w(0) = (P/π) ∫₀^∞ (1 + aξ²) / (EIξ⁴ + k·a·ξ² + k) dξ,  a = EI/κGA,
    // which is Pβ/(2k) for a = 0 (Euler-Bernoulli).
    let s = scenario(&["track.irregularity=smooth", "train.cars=1"]);
    let sup = &s.track.support;
    let k_seat = 2.0 / (1.0 / sup.pad_stiffness_n_per_m + 1.0 / sup.ballast_stiffness_n_per_m);
    let kf = k_seat / sup.sleeper_spacing_m;
    let sec = BeamSection::of(&s.track.rail, 2.0);
    let p = s.static_axle_load_n();
    let w_of = |a: f64| {
        // ξ = tan θ maps [0, ∞) to [0, π/2); midpoint rule.
        let n = 200_000;
        let h = PI / 2.0 / n as f64;
        let mut sum = 0.0;
        for i in 0..n {
            let th = (i as f64 + 0.5) * h;
            let x = th.tan();
            let jac = 1.0 + x * x;
            sum += (1.0 + a * x * x) / (sec.ei * x.powi(4) + kf * a * x * x + kf) * jac * h;
        }
        p / PI * sum
    };
    let beta = (kf / (4.0 * sec.ei)).powf(0.25);
    assert!(
        (w_of(0.0) / (p * beta / (2.0 * kf)) - 1.0).abs() < 1e-6,
        "the quadrature itself"
    );
    let w_smeared = w_of(sec.ei / sec.kga);
    let deflection_at = |x: f64| {
        let wheels = [WheelState {
            x_m: x,
            w_m: 0.0,
            v_ms: 0.0,
            prescribed_force_n: Some(p),
            ..Default::default()
        }];
        let tb = TrackBridge::new(&s, &wheels, &[p]).unwrap();
        tb.surface_deflection(x).unwrap()
    };
    let over = deflection_at(-59.7); // a sleeper: (i + ½)·0.6 m
    let mid = deflection_at(-59.4); // mid-bay
                                    // Discrete supports (βs ≈ 0.86) make the rail stiffer over a sleeper and
                                    // softer between sleepers than the smeared foundation, by a few percent:
                                    // 5% bounds both, and the two must straddle the smeared value.
    assert!(
        (over / w_smeared - 1.0).abs() < 0.05,
        "over a sleeper {over} vs {w_smeared}"
    );
    assert!(
        (mid / w_smeared - 1.0).abs() < 0.05,
        "mid-bay {mid} vs {w_smeared}"
    );
    assert!(
        over < w_smeared && w_smeared < mid,
        "{over} < {w_smeared} < {mid}"
    );
    // Two elements per bay put a node under a mid-bay wheel, where the
    // interdependent-interpolation element is exact; four change it < 1%.
    let s4 = scenario(&[
        "track.irregularity=smooth",
        "train.cars=1",
        "track.elements_per_bay=4",
    ]);
    let wheels = [WheelState {
        x_m: -59.4,
        w_m: 0.0,
        v_ms: 0.0,
        prescribed_force_n: Some(p),
        ..Default::default()
    }];
    let mid4 = TrackBridge::new(&s4, &wheels, &[p])
        .unwrap()
        .surface_deflection(-59.4)
        .unwrap();
    assert!((mid4 / mid - 1.0).abs() < 0.01, "{mid4} vs {mid}");
}

#[test]
fn irregularity_rms_and_spectrum() {
    let s = scenario(&[]);
    let p = &s.track.psd;
    // docs/MODEL.md §3: class 4 ≈ 12.3 mm, 5 ≈ 7.7 mm, 6 ≈ 3.1 mm (factor 4, 0.03-30 m).
    for (class, quoted) in [
        (TrackClass::Class4, 12.3e-3),
        (TrackClass::Class5, 7.7e-3),
        (TrackClass::Class6, 3.1e-3),
    ] {
        let a = class.psd_a().unwrap();
        let e = expected_rms(a, p);
        assert!((e / quoted - 1.0).abs() < 0.02, "{class:?}: {e}");
        // Mean square over seeds of a 600 m record: the random phases make a
        // single record's variance scatter (~10%); 16 seeds bring it to ~3%.
        let mut ms = 0.0;
        for seed in 0..16 {
            let prof = Profile::generate(class, p, seed, 0.0, 600.0);
            ms += prof.rms().powi(2);
        }
        let rms = (ms / 16.0).sqrt();
        assert!(
            (rms / e - 1.0).abs() < 0.06,
            "{class:?}: sampled {rms} vs expected {e}"
        );
    }
    // Periodogram in bands against S(Ω): average over seeds.
    let class = TrackClass::Class5;
    let a = class.psd_a().unwrap();
    let n = 1 << 17;
    let dx = p.sample_spacing_m;
    let mut acc = vec![0.0; n / 2];
    for seed in 0..8 {
        let prof = Profile::generate(class, p, 100 + seed, 0.0, n as f64 * dx - 20.0 * dx);
        // Hann window against leakage from the strong long waves; mean w² = 3/8.
        let mut buf: Vec<rustfft::num_complex::Complex<f64>> = prof
            .values_m
            .iter()
            .take(n)
            .enumerate()
            .map(|(i, &v)| {
                let w = 0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos();
                rustfft::num_complex::Complex::new(v * w / (3.0f64 / 8.0).sqrt(), 0.0)
            })
            .collect();
        buf.resize(n, Default::default());
        rustfft::FftPlanner::new()
            .plan_fft_forward(n)
            .process(&mut buf);
        for k in 0..n / 2 {
            acc[k] += buf[k].norm_sqr() / 8.0;
        }
    }
    // Two-sided estimate: E|X_k|² = N²·a_k²/4 with a_k² = 4·S·ΔΩ → S ≈ |X_k|²/(N²ΔΩ).
    let d_om = 2.0 * PI / (n as f64 * dx);
    for (lo, hi) in [(0.3, 0.6), (1.0, 2.0), (5.0, 10.0), (30.0, 60.0)] {
        let (k0, k1) = ((lo / d_om) as usize, (hi / d_om) as usize);
        let est: f64 = (k0..k1)
            .map(|k| acc[k] / (n as f64 * n as f64 * d_om))
            .sum::<f64>()
            / (k1 - k0) as f64;
        let exact: f64 =
            (k0..k1).map(|k| psd(a, p, k as f64 * d_om)).sum::<f64>() / (k1 - k0) as f64;
        // Band averages of 8 windowed periodograms over many bins: 25%.
        assert!(
            (est / exact - 1.0).abs() < 0.25,
            "band {lo}-{hi} rad/m: {est} vs {exact}"
        );
    }
    assert_eq!(
        Profile::generate(TrackClass::Smooth, p, 1, 0.0, 100.0).at(50.0),
        0.0
    );
    // Seeded: same seed, same profile; other seed, other profile.
    let a1 = Profile::generate(class, p, 7, 0.0, 100.0);
    assert_eq!(a1, Profile::generate(class, p, 7, 0.0, 100.0));
    assert_ne!(
        a1.at(50.0),
        Profile::generate(class, p, 8, 0.0, 100.0).at(50.0)
    );
}

#[test]
fn track_solve_is_repeatable_and_refuses_bad_wheels() {
    let s = scenario(&["train.cars=1"]);
    let p = s.static_axle_load_n();
    let x0 = s.front_axle_start_m();
    let wheels: Vec<WheelState> = s
        .axle_offsets_m()
        .iter()
        .map(|o| WheelState {
            x_m: x0 - o,
            w_m: 0.0,
            v_ms: 0.0,
            prescribed_force_n: None,
            ..Default::default()
        })
        .collect();
    let mut tb = TrackBridge::new(&s, &wheels, &[p; 4]).unwrap();
    let mut next = wheels.clone();
    for w in next.iter_mut() {
        w.x_m += s.run.speed_ms() * s.run.dt_s;
    }
    let f1 = tb.solve(&next).unwrap();
    // A repeated request starts from the last answer: the same to the Newton tolerance.
    let f2 = tb.solve(&next).unwrap();
    for (a, b) in f1.iter().zip(&f2) {
        assert!((a - b).abs() < 1e-9 * a.abs(), "{a} vs {b}");
    }
    // The same sequence of requests on a fresh model gives the same bits.
    let mut twin = TrackBridge::new(&s, &wheels, &[p; 4]).unwrap();
    assert_eq!(twin.solve(&next).unwrap(), f1);
    assert_eq!(twin.solve(&next).unwrap(), f2);
    // At rest in equilibrium one step later the forces stay near static
    // (the wheels moved 1.7 cm along a class-5 profile).
    for f in &f1 {
        assert!((f / p - 1.0).abs() < 0.05, "{f}");
    }
    let mut bad = next.clone();
    bad[2].w_m = f64::NAN;
    assert!(tb
        .solve(&bad)
        .unwrap_err()
        .to_string()
        .contains("wheel 2: non-finite"));
    assert!(tb
        .solve(&next[1..])
        .unwrap_err()
        .to_string()
        .contains("expected 4 wheel states"));
    let mut off = next.clone();
    off[0].x_m = 1e4;
    assert!(tb
        .solve(&off)
        .unwrap_err()
        .to_string()
        .contains("off the modelled rail"));
}

/// A checkpoint taken at the end of a segment and restored into a model
/// built anew goes on with the same bits as the run that was not stopped,
/// on the nonlinear track too, whose passes keep a step's matrix for later
/// steps (contact_cubic.rs): the segment's first step takes it afresh in
/// both. Segments of 9 steps, restored at step 27 (where, counting four
/// steps a matrix from the first, a matrix taken at step 25 would serve).
#[test]
fn a_restored_nonlinear_track_goes_on_with_the_same_bits() {
    let s = scenario(&[
        "train.cars=1",
        "track.model=nonlinear",
        "run.checkpoint_every=9",
    ]);
    let p = s.static_axle_load_n();
    let x0 = s.front_axle_start_m();
    let start: Vec<WheelState> = s
        .axle_offsets_m()
        .iter()
        .map(|o| WheelState {
            x_m: x0 - o,
            compliance_m_per_n: -2e-11,
            assumed_force_n: p,
            ..Default::default()
        })
        .collect();
    let dx = s.run.speed_ms() * s.run.dt_s;
    // Step n's two requests (a coupling iteration moves a wheel a little).
    let requests = |n: u64| {
        let mut w = start.clone();
        for (j, x) in w.iter_mut().enumerate() {
            x.x_m += dx * n as f64;
            x.w_m = 1e-5 * (0.3 * n as f64 + j as f64).sin();
        }
        let mut second = w.clone();
        second[1].w_m += 1e-7;
        (w, second)
    };
    let step = |tb: &mut TrackBridge, n: u64| {
        let (a, b) = requests(n);
        tb.solve(&a).unwrap();
        tb.solve(&b).unwrap();
        tb.commit().unwrap();
    };
    let mut run = TrackBridge::new(&s, &start, &[p; 4]).unwrap();
    let mut snap = None;
    for n in 1..=45 {
        step(&mut run, n);
        if n == 27 {
            snap = Some(run.snapshot());
        }
    }
    let mut resumed = TrackBridge::new(&s, &start, &[p; 4]).unwrap();
    resumed.restore(snap.unwrap()).unwrap();
    for n in 28..=45 {
        step(&mut resumed, n);
    }
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let (a, b) = (&run.committed, &resumed.committed);
    assert_eq!(a.step, 45);
    assert_eq!(bits(&a.u), bits(&b.u), "displacements");
    assert_eq!(bits(&a.v), bits(&b.v), "velocities");
    assert_eq!(bits(&a.forces), bits(&b.forces), "contact forces");
}

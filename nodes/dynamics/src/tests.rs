//! Newmark against exact single-degree-of-freedom solutions.
use super::*;
use std::f64::consts::PI;

fn sdof(m: f64, c: f64, k: f64, dt: f64) -> LinearNewmark {
    LinearNewmark::new(
        DMatrix::from_element(1, 1, m),
        DMatrix::from_element(1, 1, c),
        DMatrix::from_element(1, 1, k),
        Newmark::default(),
        dt,
    )
    .unwrap()
}

/// Exact free response of a damped oscillator.
fn free_exact(omega: f64, zeta: f64, u0: f64, v0: f64, t: f64) -> f64 {
    let wd = omega * (1.0 - zeta * zeta).sqrt();
    (-zeta * omega * t).exp()
        * (u0 * (wd * t).cos() + (v0 + zeta * omega * u0) / wd * (wd * t).sin())
}

/// (error / initial amplitude, leading-order phase-error bound / initial amplitude)
fn max_free_error(steps_per_period: usize) -> (f64, f64) {
    let (m, omega, zeta) = (2.0, 2.0 * PI * 1.5, 0.05);
    let (k, c) = (m * omega * omega, 2.0 * zeta * m * omega);
    let period = 2.0 * PI / omega;
    let dt = period / steps_per_period as f64;
    let sys = sdof(m, c, k, dt);
    let (u0, v0) = (1e-3, 0.02);
    let mut s = Kinematics::zeros(1);
    s.u[0] = u0;
    s.v[0] = v0;
    s.a = sys.initial_acceleration(&s.u, &s.v, &DVector::zeros(1));
    let f = DVector::zeros(1);
    let wd = omega * (1.0 - zeta * zeta).sqrt();
    let amp0 = (u0 * u0 + ((v0 + zeta * omega * u0) / wd).powi(2)).sqrt();
    let mut err: f64 = 0.0;
    let mut bound: f64 = 0.0;
    for n in 1..=(5 * steps_per_period) {
        s = sys.step(&s, &f);
        let t = n as f64 * dt;
        err = err.max((s.u[0] - free_exact(omega, zeta, u0, v0, t)).abs());
        // Average acceleration has no amplitude error and a relative period
        // error of (ωΔt)²/12, so the phase lags by ωt·(ωΔt)²/12 at time t.
        let lag = omega * t * (omega * dt).powi(2) / 12.0;
        bound = bound.max(amp0 * (-zeta * omega * t).exp() * lag);
    }
    (err / amp0, bound / amp0)
}

#[test]
fn free_damped_vibration_matches_exact_solution() {
    // The error must stay within 1.2 times the leading-order phase-error
    // estimate (a wrong scheme, e.g. with numerical damping, exceeds it).
    let (e200, b200) = max_free_error(200);
    assert!(e200 < 1.2 * b200, "error {e200} vs estimate {b200}");
    assert!(e200 < 2e-3);
    // Second order: halving dt divides the error by ≈ 4.
    let (e400, _) = max_free_error(400);
    let ratio = e200 / e400;
    assert!((3.5..4.5).contains(&ratio), "convergence ratio {ratio}");
}

#[test]
fn forced_damped_vibration_matches_exact_solution() {
    let (m, omega, zeta) = (1000.0, 2.0 * PI * 2.0, 0.1);
    let (k, c) = (m * omega * omega, 2.0 * zeta * m * omega);
    let (f0, big_omega) = (500.0, 0.7 * omega);
    // Exact: particular X sin(Ωt − θ) plus the free response that cancels it at t = 0.
    let r = big_omega / omega;
    let x = f0 / k / ((1.0 - r * r).powi(2) + (2.0 * zeta * r).powi(2)).sqrt();
    let theta = (2.0 * zeta * r).atan2(1.0 - r * r);
    let up0 = x * (-theta).sin();
    let vp0 = x * big_omega * (-theta).cos();
    let exact = |t: f64| x * (big_omega * t - theta).sin() + free_exact(omega, zeta, -up0, -vp0, t);
    let period = 2.0 * PI / omega;
    let dt = period / 400.0;
    let sys = sdof(m, c, k, dt);
    let mut s = Kinematics::zeros(1);
    let mut err: f64 = 0.0;
    for n in 1..=2000 {
        let t = n as f64 * dt;
        s = sys.step(&s, &DVector::from_element(1, f0 * (big_omega * t).sin()));
        err = err.max((s.u[0] - exact(t)).abs());
    }
    // Same phase-error estimate as above over 5 periods at 400 steps: < 2e-3·X.
    assert!(err < 2e-3 * x, "error {err} vs amplitude {x}");
}

/// A Duffing oscillator m ü + k u + k3 u³ = 0 through the nonlinear path.
struct Duffing {
    m: DMatrix<f64>,
    k: f64,
    k3: f64,
}

impl NonlinearSystem for Duffing {
    type Memory = ();
    fn mass(&self) -> &DMatrix<f64> {
        &self.m
    }
    fn internal(&self, u: &DVector<f64>, _v: &DVector<f64>, _: &(), _dt: f64) -> Internal<()> {
        let x = u[0];
        Internal {
            force: DVector::from_element(1, self.k * x + self.k3 * x.powi(3)),
            stiffness: DMatrix::from_element(1, 1, self.k + 3.0 * self.k3 * x * x),
            damping: DMatrix::zeros(1, 1),
            memory: (),
        }
    }
}

#[test]
fn nonlinear_period_matches_quadrature() {
    let sys = Duffing {
        m: DMatrix::from_element(1, 1, 2.0),
        k: 800.0,
        k3: 4.0e8,
    };
    let amp = 2e-3; // k3·A² = 1600 = 2k: strongly nonlinear
                    // Exact period T = 4 ∫₀^A dx / sqrt(2(V(A) − V(x))/m); substitute x = A sin φ to
                    // remove the end singularity and integrate by the midpoint rule.
    let v = |x: f64| 0.5 * sys.k * x * x + 0.25 * sys.k3 * x.powi(4);
    let n = 20000;
    let mut t_exact = 0.0;
    for i in 0..n {
        let phi = (i as f64 + 0.5) / n as f64 * PI / 2.0;
        let x = amp * phi.sin();
        let dx = amp * phi.cos() * (PI / 2.0 / n as f64);
        t_exact += 4.0 * dx / (2.0 * (v(amp) - v(x)) / 2.0).sqrt();
    }
    let dt = t_exact / 1000.0;
    let mut s = Kinematics::zeros(1);
    s.u[0] = amp;
    s.a[0] = -(sys.k * amp + sys.k3 * amp.powi(3)) / 2.0;
    let f = DVector::zeros(1);
    let mut crossings = Vec::new();
    let mut prev = s.clone();
    for step in 1..=20000 {
        let (next, _, _) = step_nonlinear(
            &sys,
            Newmark::default(),
            dt,
            &s,
            &(),
            &f,
            NewtonSettings::default(),
        )
        .unwrap();
        if prev.v[0] < 0.0 && next.v[0] >= 0.0 {
            // Linear interpolation of the velocity zero: the turning point at −A.
            let frac = prev.v[0] / (prev.v[0] - next.v[0]);
            crossings.push((step as f64 - 1.0 + frac) * dt);
        }
        prev = next.clone();
        s = next;
    }
    assert!(crossings.len() >= 10);
    let t_num = (crossings[9] - crossings[0]) / 9.0;
    // Period error of average acceleration ~ (ωΔt)²/12 = (2π/1000)²/12 ≈ 3.3e-6,
    // plus the interpolation of the turning point: 1e-4 relative is safe.
    assert!((t_num / t_exact - 1.0).abs() < 1e-4, "{t_num} vs {t_exact}");
}

#[test]
fn nonlinear_path_reproduces_linear_step() {
    struct Lin(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);
    impl NonlinearSystem for Lin {
        type Memory = ();
        fn mass(&self) -> &DMatrix<f64> {
            &self.0
        }
        fn internal(&self, u: &DVector<f64>, v: &DVector<f64>, _: &(), _dt: f64) -> Internal<()> {
            Internal {
                force: &self.1 * v + &self.2 * u,
                stiffness: self.2.clone(),
                damping: self.1.clone(),
                memory: (),
            }
        }
    }
    let m = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 1.0]);
    let c = DMatrix::from_row_slice(2, 2, &[3.0, -1.0, -1.0, 1.0]);
    let k = DMatrix::from_row_slice(2, 2, &[3000.0, -1000.0, -1000.0, 1000.0]);
    let dt = 1e-3;
    let lin = LinearNewmark::new(m.clone(), c.clone(), k.clone(), Newmark::default(), dt).unwrap();
    let nl = Lin(m, c, k);
    let mut a = Kinematics::zeros(2);
    a.u[0] = 0.01;
    let mut b = a.clone();
    let f = DVector::from_vec(vec![1.0, -2.0]);
    for _ in 0..500 {
        a = lin.step(&a, &f);
        let (nb, _, its) = step_nonlinear(
            &nl,
            Newmark::default(),
            dt,
            &b,
            &(),
            &f,
            NewtonSettings::default(),
        )
        .unwrap();
        assert!(its <= 3, "a linear system converges at once, took {its}");
        b = nb;
    }
    // Only round-off separates the two paths (Newton's second increment is ~1e-18).
    assert!((&a.u - &b.u).amax() < 1e-10 * a.u.amax());
}

#[test]
fn banded_cholesky_matches_dense() {
    let (n, bw) = (40, 4);
    let mut a = BandedSpd::zeros(n, bw);
    // Deterministic pseudo-random SPD band: diagonally dominant.
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    for i in 0..n {
        for j in i.saturating_sub(bw)..i {
            a.add(i, j, rnd());
        }
        a.add(i, i, 5.0 + rnd());
    }
    let dense = a.to_dense();
    let b: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
    let expected = dense
        .clone()
        .cholesky()
        .unwrap()
        .solve(&DVector::from_vec(b.clone()));
    let mut y = vec![0.0; n];
    a.mul_add(expected.as_slice(), &mut y);
    assert!(y.iter().zip(&b).all(|(p, q)| (p - q).abs() < 1e-12));
    let f = a.clone().factor().unwrap();
    let mut x = b.clone();
    f.solve_in_place(&mut x);
    for i in 0..n {
        assert!(
            (x[i] - expected[i]).abs() < 1e-12,
            "{i}: {} vs {}",
            x[i],
            expected[i]
        );
    }

    // Bordered: two dense columns coupling rows 10..20.
    let m = 2;
    let mut bs = BorderedSpd::zeros(n, bw, m);
    bs.band = a.clone();
    for r in 10..20 {
        bs.border[(r, 0)] = 0.1 * rnd();
        bs.border[(r, 1)] = 0.1 * rnd();
    }
    bs.corner = DMatrix::from_row_slice(2, 2, &[4.0, 0.5, 0.5, 3.0]);
    bs.border_start = 10;
    let mut full = DMatrix::zeros(n + m, n + m);
    full.view_mut((0, 0), (n, n)).copy_from(&dense);
    full.view_mut((0, n), (n, m)).copy_from(&bs.border);
    full.view_mut((n, 0), (m, n))
        .copy_from(&bs.border.transpose());
    full.view_mut((n, n), (m, m)).copy_from(&bs.corner);
    let rhs: Vec<f64> = (0..n + m).map(|i| (0.3 * i as f64).cos()).collect();
    let expected = full
        .clone()
        .cholesky()
        .unwrap()
        .solve(&DVector::from_vec(rhs.clone()));
    let mut unfactored = bs.clone();
    let bs = bs.factor().unwrap();
    let mut top = rhs[..n].to_vec();
    let mut bottom = rhs[n..].to_vec();
    bs.solve_in_place(&mut top, &mut bottom);
    for i in 0..n {
        assert!((top[i] - expected[i]).abs() < 1e-12);
    }
    for j in 0..m {
        assert!((bottom[j] - expected[n + j]).abs() < 1e-12);
    }

    // Active rows lo..hi: the same as the dense solve of the principal
    // submatrix (those rows and the border), zero elsewhere; the window
    // before, across, after and around the border rows 10..20.
    unfactored.border_end = 20;
    for (lo, hi) in [(0, 12), (5, 30), (15, 35), (25, 40), (0, 40)] {
        let keep: Vec<usize> = (lo..hi).chain(n..n + m).collect();
        let sub = DMatrix::from_fn(keep.len(), keep.len(), |i, j| full[(keep[i], keep[j])]);
        let sub_rhs = DVector::from_iterator(keep.len(), keep.iter().map(|&i| rhs[i]));
        let want = sub.cholesky().unwrap().solve(&sub_rhs);
        let mut w = unfactored.clone();
        w.band.set_active(lo, hi);
        let w = w.factor().unwrap();
        let mut top = rhs[..n].to_vec();
        let mut bottom = rhs[n..].to_vec();
        w.solve_in_place(&mut top, &mut bottom);
        for (k, &i) in keep.iter().enumerate() {
            let got = if i < n { top[i] } else { bottom[i - n] };
            assert!(
                (got - want[k]).abs() < 1e-12,
                "window {lo}..{hi}, row {i}: {got} vs {}",
                want[k]
            );
        }
        assert!(top[..lo].iter().chain(&top[hi..]).all(|&x| x == 0.0));
        // The product on the active rows and the border rows is exact.
        let (mut yt, mut yb) = (vec![0.0; n], vec![0.0; m]);
        unfactored.mul_add_rows(&rhs[..n], &rhs[n..], &mut yt, &mut yb, lo..hi);
        let dense_y = &full * DVector::from_vec(rhs.clone());
        for i in lo..hi {
            assert!((yt[i] - dense_y[i]).abs() < 1e-12, "product row {i}");
        }
        for j in 0..m {
            assert!((yb[j] - dense_y[n + j]).abs() < 1e-12, "product border {j}");
        }
    }
}

#[test]
fn banded_refuses_indefinite() {
    let mut a = BandedSpd::zeros(3, 1);
    a.add(0, 0, 1.0);
    a.add(1, 0, 2.0);
    a.add(1, 1, 1.0);
    a.add(2, 2, 1.0);
    assert!(matches!(
        a.factor(),
        Err(DynamicsError::NotPositiveDefinite { index: 1, .. })
    ));
}

/// A diagonally dominant pseudo-random band of half-bandwidth 4 (as the
/// track's) with two border columns on the rows `border`.
pub(crate) fn track_like_band(
    n: usize,
    border: std::ops::Range<usize>,
    mut seed: u64,
) -> BorderedSpd {
    let (bw, m) = (4, 2);
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let mut a = BorderedSpd::zeros(n, bw, m);
    for i in 0..n {
        for j in i.saturating_sub(bw)..i {
            a.band.add(i, j, rnd());
        }
        a.band.add(i, i, 6.0 + rnd());
    }
    for r in border.clone() {
        a.border[(r, 0)] = 0.1 * rnd();
        a.border[(r, 1)] = 0.1 * rnd();
    }
    a.corner = DMatrix::from_row_slice(2, 2, &[4.0, 0.5, 0.5, 3.0]);
    a.border_start = border.start;
    a.border_end = border.end;
    a
}

#[test]
fn the_half_bandwidth_4_kernels_give_the_general_kernels_bits() {
    // A track-like band (half-bandwidth 4), every window shape the track
    // uses: all rows, a window at the start, in the middle, at the end.
    let (n, bw, m) = (60, 4, 2);
    let a = track_like_band(n, 20..35, 99);
    let x: Vec<f64> = (0..n).map(|i| (0.7 * i as f64).sin()).collect();
    let xb = [0.3, -0.2];
    for (lo, hi) in [(0, n), (0, 25), (10, 50), (30, n), (21, 27)] {
        let run = |generic: bool| {
            let mut w = a.clone();
            w.band.force_generic_kernels(generic);
            w.band.set_active(lo, hi);
            let (mut yt, mut yb) = (vec![0.0; n], vec![0.0; m]);
            w.mul_add_rows(&x, &xb, &mut yt, &mut yb, lo..hi);
            let f = w.factor().unwrap();
            let (mut top, mut bottom) = (x.clone(), xb.to_vec());
            f.solve_in_place(&mut top, &mut bottom);
            let l: Vec<u64> = (lo..hi)
                .flat_map(|i| {
                    let f = &f;
                    (i.saturating_sub(bw).max(lo)..=i).map(move |j| f.band_get(i, j).to_bits())
                })
                .collect();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            (bits(&yt[lo..hi]), l, bits(&top), bits(&bottom))
        };
        let (fixed, general) = (run(false), run(true));
        assert!(fixed.1.len() > 10);
        assert_eq!(fixed.0, general.0, "product, window {lo}..{hi}");
        assert_eq!(fixed.1, general.1, "factor, window {lo}..{hi}");
        assert_eq!(fixed.2, general.2, "solve (band), window {lo}..{hi}");
        assert_eq!(fixed.3, general.3, "solve (border), window {lo}..{hi}");
    }
}

#[test]
fn a_point_load_through_the_factor_equals_a_full_solve() {
    // A track-like bordered band; a point load (three rows, as a wheel's
    // weights on two nodes) inside a window that holds the border.
    let (n, m) = (300, 2);
    let a = track_like_band(n, 100..150, 7);
    for (generic, at) in [(false, 60), (true, 60), (false, 120), (true, 120)] {
        let mut w = a.clone();
        w.band.force_generic_kernels(generic);
        w.band.set_active(20, 280);
        let f = w.factor().unwrap();
        let entries = [(at, 0.7), (at + 1, -0.2), (at + 3, 1.1)];
        // The reference: a whole solve of the point load.
        let (mut top, mut bottom) = (vec![0.0; n], vec![0.0; m]);
        for &(i, v) in &entries {
            top[i] += v;
        }
        let mut fwd = top.clone();
        f.solve_in_place(&mut top, &mut bottom);
        f.forward_in_place(&mut fwd);
        let mut col = ForwardColumn::default();
        f.forward_sparse(&entries, &mut col);
        // Short, and the whole forward substitution where it is kept;
        // what it drops is below 1e-20 of its peak.
        let peak = fwd.iter().fold(0.0f64, |p, x| p.max(x.abs()));
        assert_eq!(col.start, at);
        assert!(col.values.len() < 100, "{} rows of 260", col.values.len());
        let mut t = vec![0.0; n];
        col.add_scaled_to(1.0, &mut t);
        for i in 0..n {
            assert!(
                (t[i] - fwd[i]).abs() <= 1e-20 * peak,
                "row {i}: {} vs {}",
                t[i],
                fwd[i]
            );
        }
        // The border's answer and a solve finished from the column.
        let mut z = vec![0.0; m];
        f.border_answer(&t, &mut z);
        let mut b = vec![0.0; m];
        f.solve_after_forward(&mut t, &mut b);
        let scale = top.iter().fold(0.0f64, |p, x| p.max(x.abs()));
        for i in 0..n {
            assert!((t[i] - top[i]).abs() <= 1e-14 * scale, "row {i}");
        }
        for j in 0..m {
            assert!((z[j] - bottom[j]).abs() <= 1e-14 * scale, "mode {j}");
            assert_eq!(z[j], b[j], "mode {j}");
        }
        // lᵀ A⁻¹ l = y·y + pᵀ S⁻¹ p.
        let mut p = vec![0.0; m];
        f.border_dots(&col, &mut p);
        let mut q = p.clone();
        f.schur_solve_in_place(&mut q);
        let g = col.dot(&col) + p.iter().zip(&q).map(|(a, b)| a * b).sum::<f64>();
        let want: f64 = entries.iter().map(|&(i, v)| v * top[i]).sum();
        assert!((g - want).abs() <= 1e-14 * want.abs(), "{g} vs {want}");
        if at >= 100 {
            assert!(
                p.iter().any(|x| x.abs() > 1e-6),
                "a load on the border rows reaches the modes"
            );
        }
    }
}

#[test]
fn sparse_rows_give_the_bands_product_on_the_rows_asked() {
    // A band with rows and entries of zeros (as the track's damping: a
    // few dampers), against the dense product row by row.
    let n = 40;
    let mut a = track_like_band(n, 0..0, 7).band;
    for i in (0..n).filter(|i| i % 5 != 0) {
        for j in i.saturating_sub(4)..=i {
            let v = a.get(i, j);
            a.add(i, j, -v);
        }
    }
    let s = SparseRows::of(&a);
    let dense = a.to_dense();
    let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
    for rows in [0..n, 7..23, 30..40, 12..12] {
        let mut y = vec![1.0; n];
        s.mul_add_rows(&x, &mut y, rows.clone());
        for i in 0..n {
            let want = if rows.contains(&i) {
                1.0 + (0..n).map(|j| dense[(i, j)] * x[j]).sum::<f64>()
            } else {
                1.0
            };
            // Sums of ≤ 9 terms of size ≤ 7: a few ulps.
            assert!(
                (y[i] - want).abs() <= 1e-14,
                "rows {rows:?}, row {i}: {} vs {want}",
                y[i]
            );
        }
    }
}

#[test]
fn a_solve_on_the_active_rows_ignores_and_keeps_the_rest() {
    // What lies outside the window (a recycled buffer's values) neither
    // changes the answer on it nor is overwritten: the same bits as a
    // solve of the zero-padded right-hand side, on the active rows.
    let n = 300;
    let mut a = track_like_band(n, 100..150, 11);
    a.band.set_active(40, 260);
    let f = a.factor().unwrap();
    let rhs: Vec<f64> = (0..n).map(|i| ((i * 37 % 11) as f64) - 5.0).collect();
    let (mut zero_padded, mut b0) = (rhs.clone(), vec![1.0, -2.0]);
    f.solve_in_place(&mut zero_padded, &mut b0);
    let mut stale = rhs.clone();
    for (i, x) in stale.iter_mut().enumerate() {
        if !(40..260).contains(&i) {
            *x = 1e300;
        }
    }
    let kept = stale.clone();
    let mut b1 = vec![1.0, -2.0];
    f.solve_active_in_place(&mut stale, &mut b1);
    assert_eq!(stale[40..260], zero_padded[40..260]);
    assert_eq!(b1, b0);
    assert_eq!(stale[..40], kept[..40]);
    assert_eq!(stale[260..], kept[260..]);
}

#[test]
fn a_moved_window_refactored_row_by_row_gives_a_fresh_factors_bits() {
    // A window moving along a track-like band with a border (the bridge):
    // small moves forward (the train's), a shrinking end, a move back and
    // one past the border's first row (Y formed again).
    let (n, bw) = (600, 4);
    let a = track_like_band(n, 200..260, 7);
    let x: Vec<f64> = (0..n).map(|i| (0.3 * i as f64).cos()).collect();
    let xb = [0.2, 0.7];
    let fresh = |rows: std::ops::Range<usize>| {
        let mut f = a.clone();
        f.copy_active_from(&a, rows);
        f.factor().unwrap()
    };
    let bits = |f: &BorderedCholesky, rows: std::ops::Range<usize>| {
        let (mut top, mut bottom) = (x.clone(), xb.to_vec());
        f.solve_in_place(&mut top, &mut bottom);
        let l: Vec<u64> = rows
            .clone()
            .flat_map(|i| (i.saturating_sub(bw).max(rows.start)..=i).map(move |j| (i, j)))
            .map(|(i, j)| f.band_get(i, j).to_bits())
            .collect();
        let v: Vec<u64> = top.iter().chain(&bottom).map(|x| x.to_bits()).collect();
        (l, v)
    };
    let mut f = fresh(0..300);
    let mut kept_rows = 0;
    for rows in [
        3..305,
        4..306,
        10..320,
        60..400,
        61..380,
        30..390,
        150..500,
        151..520,
        230..600,
    ] {
        let (g, kept) = f.refactor_moved(&a, rows.clone()).unwrap();
        assert!(
            kept.start >= rows.start && kept.end <= rows.end,
            "{kept:?} in {rows:?}"
        );
        kept_rows += kept.len();
        assert_eq!(
            bits(&g, rows.clone()),
            bits(&fresh(rows.clone()), rows.clone()),
            "{rows:?}"
        );
        assert_eq!(g.active(), rows);
        f = g;
    }
    // Most rows were kept, not factored again (the point of it).
    assert!(kept_rows > 1500, "{kept_rows} rows kept");
}

#[test]
fn the_band_by_diagonals_gives_the_bands_product_bits_on_the_rows_asked() {
    let n = 300;
    let a = track_like_band(n, 100..140, 5).band;
    let rows = BandRows::of(&a).expect("half-bandwidth 4");
    let x: Vec<f64> = (0..n)
        .map(|i| (0.21 * i as f64).sin() + 1e-3 * i as f64)
        .collect();
    let y0: Vec<f64> = (0..n).map(|i| (0.05 * i as f64).cos()).collect();
    for r in [0..n, 0..7, 3..9, 10..250, 296..n, 120..121, 0..0] {
        let (mut want, mut got) = (y0.clone(), y0.clone());
        a.mul_add_rows(&x, &mut want, r.clone());
        rows.mul_add_rows(&x, &mut got, r.clone());
        for j in r.clone() {
            assert_eq!(got[j].to_bits(), want[j].to_bits(), "row {j} of {r:?}");
        }
        for j in (0..n).filter(|j| !r.contains(j)) {
            assert_eq!(got[j].to_bits(), y0[j].to_bits(), "row {j} outside {r:?}");
        }
        // Onto zero: a zeroed buffer's bits, whatever the buffer held.
        let (mut zeroed, mut junk) = (vec![0.0; n], vec![f64::NAN; n]);
        a.mul_add_rows(&x, &mut zeroed, r.clone());
        rows.assign_rows(&x, &mut junk, r.clone());
        for j in r.clone() {
            assert_eq!(
                junk[j].to_bits(),
                zeroed[j].to_bits(),
                "row {j} of {r:?} onto zero"
            );
        }
    }
    assert!(BandRows::of(&BandedSpd::zeros(10, 3)).is_none());
}

#[test]
fn sparse_rows_sum_each_row_onto_zero_in_column_order_to_the_bit() {
    // A damping-like band: pads between a rail DOF and a sleeper DOF
    // (rows of two entries), ballast under the sleeper, one row of three.
    let n = 60;
    let mut a = BandedSpd::zeros(n, 4);
    for k in (0..n - 3).step_by(5) {
        let (w, s) = (k, k + 2);
        a.add(w, w, 1.3e4 + k as f64);
        a.add(s, w, -1.3e4 - k as f64);
        a.add(s, s, 2.9e4 + 0.5 * k as f64);
    }
    a.add(31, 30, 7.0);
    let sr = SparseRows::of(&a);
    let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.61).cos() * 1e-4).collect();
    for rows in [0..n, 5..41, 30..33] {
        let mut y: Vec<f64> = (0..n).map(|i| 0.01 * i as f64).collect();
        let mut want = y.clone();
        sr.mul_add_rows(&x, &mut y, rows.clone());
        for i in rows.clone() {
            let mut s = 0.0;
            for j in i.saturating_sub(4)..(i + 5).min(n) {
                let v = a.get(i, j);
                if v != 0.0 {
                    s += v * x[j];
                }
            }
            want[i] += s;
        }
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&y), bits(&want), "rows {rows:?}");
    }
}

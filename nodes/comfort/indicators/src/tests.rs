use super::*;
use std::f64::consts::PI;

fn sine(amp: f64, f: f64, fs: f64, seconds: f64) -> Vec<f64> {
    let n = (fs * seconds).round() as usize;
    (0..n)
        .map(|i| amp * (2.0 * PI * f * i as f64 / fs).sin())
        .collect()
}

#[test]
fn sperling_filter_values_of_model_md() {
    // docs/MODEL.md §6: H(1) = 0.4891, H(5) = 0.8128, peak 0.8138 at 5.17 Hz (4 digits quoted).
    assert!(
        (sperling_weight(1.0) - 0.4891).abs() < 5e-5,
        "{}",
        sperling_weight(1.0)
    );
    assert!(
        (sperling_weight(5.0) - 0.8128).abs() < 5e-5,
        "{}",
        sperling_weight(5.0)
    );
    let (mut fpk, mut hpk) = (0.0, 0.0);
    for i in 1..100_000 {
        let f = i as f64 * 1e-4;
        let h = sperling_weight(f);
        if h > hpk {
            (fpk, hpk) = (f, h);
        }
    }
    assert!((hpk - 0.8138).abs() < 5e-5, "{hpk}");
    assert!((fpk - 5.17).abs() < 0.005, "{fpk}");
    assert_eq!(sperling_weight(0.0), 0.0);
}

#[test]
fn one_hertz_sine_gives_the_quoted_index() {
    // docs/MODEL.md §6: 0.1 m/s² at 1 Hz → a_w = 0.03459 m/s², W_z = 1.611.
    // An integer number of periods makes the FFT exact (no leakage).
    let x = sine(0.1, 1.0, 500.0, 20.0);
    let aw = weighted_rms(&x, 500.0);
    let expected = 0.1 / 2f64.sqrt() * sperling_weight(1.0);
    assert!((aw - expected).abs() < 1e-12, "{aw} vs {expected}");
    assert!((aw - 0.03459).abs() < 5e-6);
    assert!(
        (sperling_index(aw) - 1.611).abs() < 5e-4,
        "{}",
        sperling_index(aw)
    );
}

#[test]
fn weighted_rms_of_two_tones_adds_in_power() {
    let fs = 400.0;
    let a = sine(0.2, 2.0, fs, 10.0);
    let b = sine(0.05, 8.0, fs, 10.0);
    let x: Vec<f64> = a.iter().zip(&b).map(|(p, q)| p + q).collect();
    let expected = ((0.2 * sperling_weight(2.0)).powi(2) / 2.0
        + (0.05 * sperling_weight(8.0)).powi(2) / 2.0)
        .sqrt();
    assert!((weighted_rms(&x, fs) / expected - 1.0).abs() < 1e-10);
}

#[test]
fn dominant_frequency_of_a_known_signal() {
    // The paper's 0.863 Hz, not a whole number of periods in 12.3 s, under a
    // weaker 7 Hz tone: the peak interpolates to within a small part of a bin.
    let fs = 1000.0;
    let a = sine(1.0, 0.863, fs, 12.3);
    let b = sine(0.3, 7.0, fs, 12.3);
    let x: Vec<f64> = a.iter().zip(&b).map(|(p, q)| p + q + 0.5).collect();
    let f = dominant_frequency(&x, fs, DOMINANT_RESOLUTION_HZ);
    assert!((f - 0.863).abs() < 0.005, "{f}");
    let f = dominant_frequency(&sine(1.0, 12.5, fs, 3.0), fs, DOMINANT_RESOLUTION_HZ);
    assert!((f - 12.5).abs() < 0.005, "{f}");
}

#[test]
fn monitor_summarises_each_car_and_point() {
    let dt = 1e-3;
    let mut m = Monitor::new(2, dt);
    let n = 5000;
    for i in 0..n {
        let t = i as f64 * dt;
        let c = 0.1 * (2.0 * PI * t).sin();
        let f = 0.3 * (2.0 * PI * 5.0 * t).sin();
        m.push(&[(c, f, -c), (0.0, 0.0, 0.0)]);
    }
    assert_eq!(m.samples(), n);
    let s = m.summarize();
    assert_eq!(s.len(), 2);
    assert!((s[0].centre.sperling_wz - 1.611).abs() < 1e-3);
    assert!((s[0].front.dominant_freq_hz - 5.0).abs() < 0.005);
    assert!((s[0].front.max_acc_ms2 - 0.3).abs() < 1e-3);
    assert_eq!(s[0].worst().sperling_wz, s[0].front.sperling_wz);
    assert_eq!(s[1].centre.sperling_wz, 0.0);
    assert!((m.running_max_acc() - 0.3).abs() < 1e-3);
    // The running indicators are the summary's worst W_z and |a|, per car.
    for (r, c) in m.running().iter().zip(&s) {
        assert_eq!(*r, (c.worst().sperling_wz, c.worst().max_acc_ms2));
    }
}

#[test]
fn comfort_scale_labels() {
    assert_eq!(comfort_label(1.5), "just noticeable");
    assert_eq!(comfort_label(2.2), "clearly noticeable");
    assert_eq!(
        comfort_label(3.6),
        "extremely irregular, unpleasant, annoying; prolonged exposure intolerable"
    );
}

mod standards {
    use crate::standards::*;

    /// ISO 8041's reference values of the weightings at their reference
    /// frequency, 100 rad/s (15.915 Hz), given to 4 significant figures
    /// (quoted by ZETLAB's filter documentation): our analogue product must
    /// give them within that rounding (5 in the 5th figure, 0.06 % for the
    /// smallest, Wd).
    #[test]
    fn the_weightings_give_iso_8041s_reference_values() {
        let f = 100.0 / (2.0 * std::f64::consts::PI);
        for (name, w, expected) in [("Wb", WB, 0.8126), ("Wc", WC, 0.5145), ("Wd", WD, 0.1261)] {
            let g = w.gain(f);
            assert!(
                (g - expected).abs() <= 0.5e-4 + 1e-12,
                "{name} at 100 rad/s: {g} vs {expected}"
            );
        }
    }

    /// ISO 2631-1:1997 Table 3, Wk (weighting factors × 1000 at the
    /// nominal one-third-octave frequencies, 3 significant figures): within
    /// one unit of the third figure (the table rounds; its 16 Hz entry, 768,
    /// is 0.7 below the exact 768.7).
    #[test]
    fn wk_gives_iso_2631_1s_table_3() {
        for (f, expected) in [
            (0.125, 48.6),
            (0.16, 79.0),
            (0.2, 121.0),
            (0.25, 182.0),
            (0.315, 263.0),
            (0.4, 352.0),
            (0.5, 418.0),
            (0.63, 459.0),
            (0.8, 477.0),
            (1.0, 482.0),
            (1.25, 484.0),
            (1.6, 494.0),
            (2.0, 531.0),
            (2.5, 631.0),
            (3.15, 804.0),
            (4.0, 967.0),
            (5.0, 1039.0),
            (6.3, 1054.0),
            (8.0, 1036.0),
            (10.0, 988.0),
            (12.5, 902.0),
            (16.0, 768.0),
            (20.0, 636.0),
            (25.0, 513.0),
            (31.5, 405.0),
            (40.0, 314.0),
            (50.0, 246.0),
            (63.0, 186.0),
            (80.0, 132.0),
            (100.0, 88.7),
        ] {
            let unit = if expected >= 1000.0 {
                10.0
            } else if expected >= 100.0 {
                1.0
            } else {
                0.1
            };
            let g = 1000.0 * WK.gain(f);
            assert!(
                (g - expected).abs() <= unit,
                "Wk at {f} Hz: {g} vs {expected}"
            );
        }
    }

    /// A sine of whole periods: the weighted r.m.s. is |H(f)| A / √2, the
    /// VDV is |H(f)| A (3T/8)^¼ (∫ sin⁴ over whole periods is 3T/8), the
    /// crest factor √2, and C_Cz over 5 s windows the r.m.s. The record is
    /// long (40 s at 400 Hz) so that the filter's start is a small part:
    /// within 0.5 %.
    #[test]
    fn a_sine_gives_the_closed_forms() {
        let (fs, t, a) = (400.0, 40.0, 0.3);
        for f in [0.8, 1.0, 4.0, 8.0, 20.0] {
            let n = (fs * t) as usize;
            let x: Vec<f64> = (0..n)
                .map(|i| a * (2.0 * std::f64::consts::PI * f * i as f64 / fs).sin())
                .collect();
            for w in [WB, WK] {
                let y = w.apply(&x, fs);
                let h = w.gain(f);
                let rel = |got: f64, want: f64| (got - want).abs() / want;
                assert!(rel(rms(&y), h * a / 2f64.sqrt()) < 5e-3, "rms at {f} Hz");
                assert!(
                    rel(vdv(&y, 1.0 / fs), h * a * (3.0 * t / 8.0).powf(0.25)) < 5e-3,
                    "vdv at {f} Hz"
                );
                let (cc, full) = continuous_comfort_max(&y, fs);
                assert!(
                    full && rel(cc, h * a / 2f64.sqrt()) < 2e-2,
                    "C_Cz at {f} Hz: {cc}"
                );
                // Past the switch-on transient (the 0.4 Hz high pass rings
                // for a few seconds), a steady sine: √2, its sampled peak
                // as much as a factor cos(π f / fs) below the true one.
                let steady = crest_factor(&y[n / 4..]);
                let low = 2f64.sqrt() * (std::f64::consts::PI * f / fs).cos();
                assert!(
                    steady >= low * (1.0 - 2e-3) && steady <= 2f64.sqrt() * (1.0 + 2e-3),
                    "crest at {f} Hz: {steady}"
                );
            }
        }
    }

    /// A 1 s burst in a 20 s record: C_Cz is the burst's energy over one 5 s
    /// window, the whole record's r.m.s. over 20 s; a record shorter than a
    /// window gives its r.m.s. and says so.
    #[test]
    fn continuous_comfort_takes_the_worst_5_s() {
        let fs = 100.0;
        let mut x = vec![0.0; 2000];
        for v in &mut x[1000..1100] {
            *v = 1.0;
        }
        let (cc, full) = continuous_comfort_max(&x, fs);
        assert!(
            full && (cc - (100.0f64 / 500.0).sqrt()).abs() < 1e-12,
            "{cc}"
        );
        assert!((rms(&x) - (100.0f64 / 2000.0).sqrt()).abs() < 1e-12);
        let (short, full) = continuous_comfort_max(&x[1000..1200], fs);
        assert!(!full && (short - 0.5f64.sqrt()).abs() < 1e-12);
    }

    /// EN 1990 Table A2.9's levels, at and beyond each bound.
    #[test]
    fn comfort_levels_follow_en_1990_table_a2_9() {
        for (a, l) in [
            (0.5, ComfortLevel::VeryGood),
            (1.0, ComfortLevel::VeryGood),
            (1.01, ComfortLevel::Good),
            (1.3, ComfortLevel::Good),
            (2.0, ComfortLevel::Acceptable),
            (2.01, ComfortLevel::Beyond),
        ] {
            assert_eq!(ComfortLevel::of(a), l, "{a} m/s²");
        }
        assert!(ComfortLevel::Beyond > ComfortLevel::Good);
        assert_eq!(
            serde_json::to_string(&ComfortLevel::VeryGood).unwrap(),
            "\"very good\""
        );
    }
}

mod deck {
    use crate::standards::*;

    #[test]
    fn the_cutoff_and_limits_are_en_1990s() {
        assert_eq!(en1990_deck_cutoff_hz(4.0, 36.0), 36.0);
        assert_eq!(en1990_deck_cutoff_hz(4.0, 20.0), 30.0);
        assert_eq!(en1990_deck_cutoff_hz(25.0, 20.0), 37.5);
        assert_eq!(en1990_deck_acc_limit_ms2(true), 3.5);
        assert_eq!(en1990_deck_acc_limit_ms2(false), 5.0);
    }

    /// Below the cut-off a sine passes (gain 1/(1 + r^8): 1 − 4e-4 at
    /// r = 0.375), above it is removed (r = 2: 1/257); a pulse's peak stays
    /// at its time (zero phase) and keeps its height when its content lies
    /// below the cut-off.
    #[test]
    fn the_deck_filter_passes_below_removes_above_and_shifts_nothing() {
        let (fs, fc) = (2500.0, 40.0);
        let n = 10_000;
        let sine = |f: f64| -> Vec<f64> {
            (0..n)
                .map(|i| (2.0 * std::f64::consts::PI * f * i as f64 / fs).sin())
                .collect()
        };
        let mid = |y: &[f64]| {
            y[n / 4..3 * n / 4]
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()))
        };
        let low = zero_phase_low_pass(&sine(15.0), fs, fc);
        let g = 1.0 / (1.0 + (15.0f64 / fc).powi(8));
        assert!((mid(&low) - g).abs() < 1e-3, "{}", mid(&low));
        let high = zero_phase_low_pass(&sine(80.0), fs, fc);
        assert!((mid(&high) - 1.0 / 257.0).abs() < 1e-3, "{}", mid(&high));
        // A Gaussian pulse of 50 ms (its spectrum falls to e^-2 by ~6 Hz).
        let pulse: Vec<f64> = (0..n)
            .map(|i| {
                let t = (i as f64 - 4321.0) / fs;
                (-(t / 0.05).powi(2)).exp()
            })
            .collect();
        let y = zero_phase_low_pass(&pulse, fs, fc);
        let at = y
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap()
            .0;
        assert_eq!(at, 4321);
        // The gain droops by r^8 below fc: 3e-6 of this pulse.
        assert!((y[at] - 1.0).abs() < 1e-5, "{}", y[at]);
    }
}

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

//! The paper's ten conclusions (seed, "Conclusions"), each checked against
//! our own runs: a verdict computed from the study tables, with the numbers
//! behind it. Nothing here is written in: with other results the verdicts
//! change (the unit tests feed synthetic tables both ways).

use crate::grid::Table;
use railcosim_scenario::Scenario;
use std::collections::BTreeMap;

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Check {
    pub id: String,
    pub claim: String,
    /// confirmed, partly, not confirmed, or not run.
    pub verdict: String,
    pub evidence: String,
}

type Curves = BTreeMap<String, Vec<(f64, f64)>>;

/// A study table's column `y` per curve (column 1) against x (column 2), sorted by x.
pub fn curves(t: &Table, y: &str) -> Curves {
    let Some(cy) = t.header.iter().position(|h| h == y) else {
        return Curves::new();
    };
    let mut m = Curves::new();
    for r in t.rows.values() {
        if let (Ok(x), Ok(v)) = (r[2].parse::<f64>(), r[cy].parse::<f64>()) {
            m.entry(r[1].clone()).or_default().push((x, v));
        }
    }
    for v in m.values_mut() {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    m
}

/// A least-squares line y = intercept + slope·x, and its R².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    pub slope: f64,
    pub intercept: f64,
    pub r2: f64,
}

/// The least-squares line through `p` (slope 0 through the mean when the
/// x do not vary; R² 0 with fewer than two points, 1 when y is constant).
pub fn line_fit(p: &[(f64, f64)]) -> LineFit {
    let n = p.len() as f64;
    let my = if p.is_empty() {
        0.0
    } else {
        p.iter().map(|q| q.1).sum::<f64>() / n
    };
    let flat = LineFit {
        slope: 0.0,
        intercept: my,
        r2: 0.0,
    };
    if p.len() < 2 {
        return flat;
    }
    let mx = p.iter().map(|q| q.0).sum::<f64>() / n;
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    let syy: f64 = p.iter().map(|q| (q.1 - my).powi(2)).sum();
    if sxx == 0.0 {
        return flat;
    }
    let slope = sxy / sxx;
    let r2 = if syy == 0.0 {
        1.0
    } else {
        sxy * sxy / (sxx * syy)
    };
    LineFit {
        slope,
        intercept: my - slope * mx,
        r2,
    }
}

/// Least-squares line: (slope, R²).
pub fn fit(p: &[(f64, f64)]) -> (f64, f64) {
    let f = line_fit(p);
    (f.slope, f.r2)
}

/// Largest (max − min)/mean of a curve's values, over the curves.
fn max_spread(w: &Curves) -> f64 {
    w.values()
        .map(|v| {
            let (lo, hi) = v
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
            let mean = v.iter().map(|p| p.1).sum::<f64>() / v.len().max(1) as f64;
            (hi - lo) / mean.abs().max(1e-12)
        })
        .fold(0.0, f64::max)
}

fn at(c: &[(f64, f64)], x: f64) -> Option<f64> {
    c.iter().find(|p| (p.0 - x).abs() < 1e-9).map(|p| p.1)
}

/// The largest relative difference of `other` from the points `of`, at the
/// x values both have.
fn largest_rel_difference<'a>(
    of: impl Iterator<Item = &'a (f64, f64)>,
    other: &[(f64, f64)],
) -> f64 {
    of.filter_map(|p| at(other, p.0).map(|q| rel(q, p.1)))
        .fold(0.0, f64::max)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

fn verdict(ok: bool, partly: bool) -> String {
    if ok {
        "confirmed".into()
    } else if partly {
        "partly".into()
    } else {
        "not confirmed".into()
    }
}

fn pending(id: &str, claim: &str) -> Check {
    Check {
        id: id.into(),
        claim: claim.into(),
        verdict: "not run".into(),
        evidence: "its study was not run".into(),
    }
}

/// The bogie-passing speed of the body's first mode: v/(2·L_c) = f (m/s → km/h).
pub fn bogie_passing_speed_kmh(s: &Scenario, f_hz: f64) -> f64 {
    2.0 * s.train.car.half_bogie_distance_m * f_hz * 3.6
}

pub fn evaluate(s: &Scenario, t: &BTreeMap<&'static str, Table>) -> Vec<Check> {
    let mut out = Vec::new();
    let speed = t.get("speed-type1");
    let acc = speed.map(|t| curves(t, "max_acc_ms2")).unwrap_or_default();
    let wz = speed.map(|t| curves(t, "sperling_wz")).unwrap_or_default();

    // 1. Roughness dominates (over bridge- and sleeper-passing).
    let mut c = pending("1", "ride comfort depends strongly on roughness; irregularity dominates bridge- and sleeper-passing");
    if let (Some(rough), Some(smooth)) = (wz.get("5/linear"), wz.get("smooth/linear")) {
        let v = rough.iter().map(|p| p.0).fold(0.0, f64::max);
        let (r, sm) = (at(rough, v).unwrap_or(0.0), at(smooth, v).unwrap_or(0.0));
        let passing = t
            .get("passing")
            .map(|p| curves(p, "sperling_wz"))
            .unwrap_or_default();
        let pmax = passing
            .values()
            .flat_map(|c| c.iter().map(|p| p.1))
            .fold(0.0, f64::max);
        let ok = r > sm * 1.2 && (passing.is_empty() || r > pmax);
        c.verdict = verdict(ok, r > sm);
        c.evidence = format!(
            "W_z at {v} km/h: class 5 {r:.3}, smooth {sm:.3}; largest W_z from bridge- or sleeper-passing alone (smooth): {}",
            if passing.is_empty() { "not run".into() } else { format!("{pmax:.3}") }
        );
    }
    out.push(c);

    // 2. Smooth track: linear vs nonlinear differ; indicators independent of speed at 150-400.
    let mut c = pending("2", "on smooth track linear and nonlinear track models differ significantly, and the indicators do not depend on speed in the moderate-high range");
    if let (Some(l), Some(n)) = (wz.get("smooth/linear"), wz.get("smooth/nonlinear")) {
        let d = largest_rel_difference(l.iter(), n);
        let hs: Vec<f64> = l.iter().filter(|p| p.0 >= 150.0).map(|p| p.1).collect();
        let spread = if hs.is_empty() {
            0.0
        } else {
            (hs.iter().cloned().fold(f64::MIN, f64::max)
                - hs.iter().cloned().fold(f64::MAX, f64::min))
                / hs.iter().cloned().fold(f64::MIN, f64::max).max(1e-12)
        };
        c.verdict = verdict(d > 0.1 && spread < 0.15, d > 0.1 || spread < 0.15);
        c.evidence = format!("largest relative W_z difference nonlinear vs linear (smooth) {:.1}%; spread of W_z over 150-400 km/h {:.1}%", 100.0 * d, 100.0 * spread);
    }
    out.push(c);

    // 3. Peak of max acceleration where bogie passing = first natural frequency.
    let mut c = pending("3", "max acceleration peaks at the speed where the bogie-passing frequency equals the train's first natural frequency");
    let modes = railcosim_vehicle::modes::vehicle_modes(s);
    let f1 = modes.first().map(|m| m.freq_hz).unwrap_or(0.0);
    let v_pred = bogie_passing_speed_kmh(s, f1);
    if let Some(curve) = acc.get("smooth/linear").or(acc.values().next()) {
        let interior = curve.len() >= 3;
        let (i, peak) = curve
            .iter()
            .enumerate()
            .max_by(|a, b| a.1 .1.total_cmp(&b.1 .1))
            .map(|(i, p)| (i, *p))
            .unwrap_or((0, (0.0, 0.0)));
        let is_interior = interior && i > 0 && i + 1 < curve.len();
        let step = curve
            .windows(2)
            .map(|w| w[1].0 - w[0].0)
            .fold(f64::MAX, f64::min);
        let near = (peak.0 - v_pred).abs() <= step.max(0.15 * v_pred);
        c.verdict = verdict(is_interior && near, is_interior);
        // The paper's frequency analysis at the peak: the dominant frequency
        // there, beside the bogie-passing frequency and our body modes.
        let curve_name = if acc.contains_key("smooth/linear") {
            "smooth/linear".to_string()
        } else {
            acc.keys().next().cloned().unwrap_or_default()
        };
        let fdom = speed
            .and_then(|tb| {
                let cf = tb.header.iter().position(|h| h == "dominant_freq_hz")?;
                tb.rows
                    .values()
                    .find(|r| r[1] == curve_name && r[2].parse::<f64>().ok() == Some(peak.0))
                    .and_then(|r| r[cf].parse::<f64>().ok())
            })
            .unwrap_or(f64::NAN);
        let passing = peak.0 / 3.6 / (2.0 * s.train.car.half_bogie_distance_m);
        let f2 = modes.get(1).map(|m| m.freq_hz).unwrap_or(f64::NAN);
        c.evidence = format!(
            "{curve_name}: peak {:.3} m/s² at {} km/h ({}), dominant frequency there {fdom:.3} Hz against a bogie-passing frequency v/(2·L_c) = {passing:.3} Hz; our body modes {f1:.3} Hz (bounce), {f2:.3} Hz (pitch) give bogie-passing resonance at {v_pred:.1} km/h (the paper: 0.863 Hz at 54 km/h)",
            peak.1,
            peak.0,
            if is_interior { "an interior maximum" } else { "at the end of the range: no interior peak" }
        );
    }
    out.push(c);

    // 4. Linear rise with speed at high speed, slopes independent of roughness.
    let mut c = pending("4", "the indicators rise about linearly with speed at high speed, with slopes nearly independent of roughness");
    let hs: Vec<(String, f64, f64)> = wz
        .iter()
        .filter(|(k, _)| k.ends_with("/linear") && !k.starts_with("smooth"))
        .map(|(k, v)| {
            let p: Vec<(f64, f64)> = v.iter().filter(|p| p.0 >= 200.0).cloned().collect();
            let (sl, r2) = fit(&p);
            (k.clone(), sl, r2)
        })
        .collect();
    if !hs.is_empty() {
        let r2min = hs.iter().map(|h| h.2).fold(1.0, f64::min);
        let (smin, smax) = (
            hs.iter().map(|h| h.1).fold(f64::MAX, f64::min),
            hs.iter().map(|h| h.1).fold(f64::MIN, f64::max),
        );
        let similar = smin > 0.0 && smax / smin < 1.5;
        c.verdict = verdict(r2min > 0.9 && similar && smin > 0.0, r2min > 0.9 || similar);
        c.evidence = hs
            .iter()
            .map(|(k, s, r)| format!("{k}: slope {:.2e} W_z per km/h, R² {r:.2}", s))
            .collect::<Vec<_>>()
            .join("; ");
    }
    out.push(c);

    // 5. Nonlinear vs equivalent linear track agree (rough track).
    let mut c = pending("5", "a nonlinear and an equivalent linear track give about the same comfort: the linear track is adequate");
    if let (Some(l), Some(n)) = (wz.get("5/linear"), wz.get("5/nonlinear")) {
        let d = largest_rel_difference(l.iter(), n);
        c.verdict = verdict(d < 0.05, d < 0.15);
        c.evidence = format!(
            "class 5: largest relative W_z difference nonlinear vs linear track {:.1}%",
            100.0 * d
        );
    }
    out.push(c);

    // 6. Rubber suspensions vs equivalent linear.
    let mut c = pending("6", "rubber suspensions are well represented by the averaged equivalent linear model at high speed");
    let mut ev = Vec::new();
    let mut worst: f64 = 0.0;
    for (id, ty) in [("type2", "2"), ("type3", "3")] {
        if let Some(tb) = t.get(id) {
            let w = curves(tb, "sperling_wz");
            if let (Some(l), Some(r)) = (w.get("1"), w.get(ty)) {
                let d = largest_rel_difference(l.iter().filter(|p| p.0 >= 250.0), r);
                worst = worst.max(d);
                ev.push(format!(
                    "type {ty} vs type 1 at ≥ 250 km/h: largest W_z difference {:.1}%",
                    100.0 * d
                ));
            }
        }
    }
    if !ev.is_empty() {
        c.verdict = verdict(worst < 0.1, worst < 0.25);
        c.evidence = ev.join("; ");
    }
    out.push(c);

    // 7. Optimum secondary damping near β_D = 1, rising with speed.
    let mut c = pending("7", "there is an optimum secondary damping near the SKS300's (β_D = 1), and it rises with speed");
    if let Some(w) = t
        .get("damping")
        .map(|tb| curves(tb, "sperling_wz"))
        .filter(|w| !w.is_empty())
    {
        let opt: Vec<(f64, f64, f64)> = w
            .iter()
            .filter_map(|(k, v)| {
                let sp: f64 = k.parse().ok()?;
                let m = v.iter().min_by(|a, b| a.1.total_cmp(&b.1))?;
                Some((sp, m.0, m.1))
            })
            .collect();
        let near = opt.iter().all(|o| (0.5..=2.0).contains(&o.1));
        let rising = opt.windows(2).all(|p| p[1].1 >= p[0].1);
        c.verdict = verdict(near && rising, near || rising);
        c.evidence = opt
            .iter()
            .map(|(sp, b, wz)| format!("{sp} km/h: W_z least ({wz:.3}) at β_D = {b}"))
            .collect::<Vec<_>>()
            .join("; ");
    }
    out.push(c);

    // 8. Monotonic in β_S, slope at high β_S independent of class.
    let mut c = pending("8", "the indicators rise monotonically with secondary stiffness; at high stiffness the slope does not depend on the track class");
    if let Some(w) = t
        .get("stiffness")
        .map(|tb| curves(tb, "sperling_wz"))
        .filter(|w| !w.is_empty())
    {
        let mono = w.values().all(|v| v.windows(2).all(|p| p[1].1 >= p[0].1));
        let slopes: Vec<f64> = w
            .values()
            .filter_map(|v| {
                let n = v.len();
                (n >= 2).then(|| (v[n - 1].1 - v[n - 2].1) / (v[n - 1].0 - v[n - 2].0))
            })
            .collect();
        let similar = slopes.len() < 2 || {
            let (a, b) = (
                slopes.iter().cloned().fold(f64::MAX, f64::min),
                slopes.iter().cloned().fold(f64::MIN, f64::max),
            );
            a > 0.0 && b / a < 1.5
        };
        c.verdict = verdict(mono && similar, mono || similar);
        c.evidence = format!(
            "monotonic: {mono}; slope of W_z over the last interval per class: {}",
            slopes
                .iter()
                .map(|s| format!("{s:.3}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    out.push(c);

    // 9. Saturation with ballast stiffness.
    let mut c = pending(
        "9",
        "the indicators reach a limit as the ballast stiffness increases",
    );
    if let Some(w) = t
        .get("ballast")
        .map(|tb| curves(tb, "sperling_wz"))
        .filter(|w| !w.is_empty())
    {
        let mut ev = Vec::new();
        let mut all = true;
        for (k, v) in &w {
            let n = v.len();
            if n < 3 {
                all = false;
                continue;
            }
            // Change per doubling, first vs last interval (ξ_B is geometric).
            let d = |i: usize| (v[i + 1].1 - v[i].1).abs() / (v[i + 1].0 / v[i].0).log2();
            let (first, last) = (d(0), d(n - 2));
            all &= last < 0.5 * first;
            ev.push(format!(
                "class {k}: |ΔW_z| per doubling {first:.3} at first, {last:.3} at last"
            ));
        }
        let spread = max_spread(&w);
        c.verdict = if all && !w.is_empty() {
            "confirmed".into()
        } else if spread < 0.02 {
            // No measurable dependence at all: the limit, if any, is reached
            // below the smallest stiffness studied.
            "partly".into()
        } else {
            "not confirmed".into()
        };
        c.evidence = format!(
            "{}; largest relative spread of W_z over the range {:.2}%",
            ev.join("; "),
            100.0 * spread
        );
    }
    out.push(c);

    // 10. Linear in γ_sup, rising as supports soften, slope independent of roughness.
    let mut c = pending("10", "the indicators grow linearly as the supports soften (with γ_sup), at a rate independent of roughness");
    if let Some(w) = t
        .get("support")
        .map(|tb| curves(tb, "sperling_wz"))
        .filter(|w| !w.is_empty())
    {
        let fits: Vec<(String, f64, f64)> = w
            .iter()
            .map(|(k, v)| {
                let (s, r) = fit(v);
                (k.clone(), s, r)
            })
            .collect();
        let linear = fits.iter().all(|f| f.2 > 0.9 && f.1 > 0.0);
        let (a, b) = (
            fits.iter().map(|f| f.1).fold(f64::MAX, f64::min),
            fits.iter().map(|f| f.1).fold(f64::MIN, f64::max),
        );
        let similar = fits.len() < 2 || (a > 0.0 && b / a < 1.5);
        let spread = max_spread(&w);
        c.verdict = verdict(linear && similar, linear || fits.iter().all(|f| f.1 > 0.0));
        if spread < 0.02 && !(linear && similar) {
            c.verdict = "not confirmed".into();
        }
        c.evidence = format!(
            "largest relative spread of W_z over the range {:.2}%; ",
            100.0 * spread
        ) + &fits
            .iter()
            .map(|(k, s, r)| format!("class {k}: slope {s:.3} W_z per unit γ_sup, R² {r:.2}"))
            .collect::<Vec<_>>()
            .join("; ");
    }
    out.push(c);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(rows: &[(&str, f64, f64)]) -> Table {
        let mut t = Table {
            header: ["index", "curve", "x", "max_acc_ms2", "sperling_wz"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            rows: Default::default(),
        };
        for (i, (c, x, y)) in rows.iter().enumerate() {
            t.rows.insert(
                i,
                vec![
                    i.to_string(),
                    c.to_string(),
                    x.to_string(),
                    y.to_string(),
                    y.to_string(),
                ],
            );
        }
        t
    }

    fn verdict_of(id: &str, name: &'static str, rows: &[(&str, f64, f64)]) -> String {
        let s = Scenario::load(None, &[]).unwrap();
        let mut m = BTreeMap::new();
        m.insert(name, table(rows));
        evaluate(&s, &m)
            .into_iter()
            .find(|c| c.id == id)
            .unwrap()
            .verdict
    }

    #[test]
    fn verdicts_follow_the_numbers() {
        let mono = [("5", 0.5, 1.0), ("5", 1.0, 1.5), ("5", 2.0, 2.0)];
        let not = [("5", 0.5, 1.0), ("5", 1.0, 0.5), ("5", 2.0, 2.0)];
        assert_eq!(verdict_of("8", "stiffness", &mono), "confirmed");
        assert_ne!(verdict_of("8", "stiffness", &not), "confirmed");
        let sat = [
            ("5", 0.25, 1.0),
            ("5", 0.5, 2.0),
            ("5", 1.0, 2.1),
            ("5", 2.0, 2.12),
        ];
        let lin = [
            ("5", 0.25, 1.0),
            ("5", 0.5, 2.0),
            ("5", 1.0, 3.0),
            ("5", 2.0, 4.0),
        ];
        assert_eq!(verdict_of("9", "ballast", &sat), "confirmed");
        assert_eq!(verdict_of("9", "ballast", &lin), "not confirmed");
        let line = [("5", 0.0, 1.0), ("5", 1.0, 1.5), ("5", 2.0, 2.0)];
        let flat = [("5", 0.0, 1.0), ("5", 1.0, 1.0), ("5", 2.0, 1.0)];
        assert_eq!(verdict_of("10", "support", &line), "confirmed");
        assert_ne!(verdict_of("10", "support", &flat), "confirmed");
        // Conclusion 3: a peak at the bogie-passing speed of our first mode.
        let s = Scenario::load(None, &[]).unwrap();
        let f1 = railcosim_vehicle::modes::vehicle_modes(&s)[0].freq_hz;
        let v = bogie_passing_speed_kmh(&s, f1).round();
        let peak = [
            ("smooth/linear", v - 20.0, 0.1),
            ("smooth/linear", v, 0.3),
            ("smooth/linear", v + 20.0, 0.2),
        ];
        let edge = [
            ("smooth/linear", v - 20.0, 0.3),
            ("smooth/linear", v, 0.2),
            ("smooth/linear", v + 20.0, 0.1),
        ];
        assert_eq!(verdict_of("3", "speed-type1", &peak), "confirmed");
        assert_ne!(verdict_of("3", "speed-type1", &edge), "confirmed");
        assert_eq!(verdict_of("7", "damping", &[]), "not run");
    }

    #[test]
    fn the_line_fit_is_exact_on_a_line() {
        let (s, r2) = fit(&[(0.0, 1.0), (1.0, 3.0), (2.0, 5.0)]);
        assert!((s - 2.0).abs() < 1e-12 && (r2 - 1.0).abs() < 1e-12);
    }
}

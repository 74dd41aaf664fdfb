//! Sweeps and studies, end to end on reduced grids (one car, short runs):
//! shards and resume give the same rows as one sweep, bad axes are refused,
//! the figures are made, and the conclusions' checks are computed from the
//! runs (recomputed here independently from the CSV).

mod common;
use common::{text, tmp, ONE_CAR};

use std::path::Path;
use std::process::Output;

const BIN: &str = env!("CARGO_BIN_EXE_railcosim");

fn railcosim(args: &[&str]) -> Output {
    common::cmd(BIN).args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let o = railcosim(args);
    assert!(o.status.success(), "{args:?}: {}", text(&o.stderr));
    text(&o.stdout)
}

/// Rows without the wall-clock column (the last).
fn rows(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            l.rsplit_once(',')
                .map(|(a, _)| a.to_string())
                .unwrap_or_default()
        })
        .collect()
}

#[test]
fn shards_and_resume_give_the_rows_of_one_sweep() {
    let d = tmp("sweep");
    let p = |n: &str| d.join(n).to_string_lossy().into_owned();
    let axes = [
        "--vary",
        "speed_kmh=250:350:50",
        "--vary",
        "track_class=smooth,6",
        "--quiet",
    ];
    let run = |extra: &[&str]| {
        let mut a = vec!["sweep"];
        a.extend(ONE_CAR);
        a.extend(axes);
        a.extend(extra);
        ok(&a)
    };
    run(&["--out", &p("all.csv")]);
    let all = rows(&d.join("all.csv"));
    assert_eq!(all.len(), 1 + 6);
    assert!(all[0].starts_with("index,speed_kmh,track_class,max_acc_ms2,sperling_wz"));
    // Shards, then merge.
    run(&["--out", &p("s1.csv"), "--shard", "1/2"]);
    run(&["--out", &p("s2.csv"), "--shard", "2/2"]);
    assert_eq!(rows(&d.join("s1.csv")).len(), 1 + 3);
    ok(&[
        "sweep",
        "merge",
        &p("s1.csv"),
        &p("s2.csv"),
        "--out",
        &p("m.csv"),
    ]);
    assert_eq!(rows(&d.join("m.csv")), all);
    // Resume: a file with shard 1's rows and a cut-off line runs only the rest.
    let mut partial = std::fs::read_to_string(d.join("s1.csv")).unwrap();
    partial.push_str("5,350,6,0.1"); // an interrupted write
    std::fs::write(d.join("r.csv"), partial).unwrap();
    let r = p("r.csv");
    let o = {
        let mut a = vec!["sweep"];
        a.extend(ONE_CAR);
        a.extend(axes);
        a.extend(["--out", &r]);
        railcosim(&a)
    };
    assert!(o.status.success());
    assert!(
        text(&o.stderr).contains("3 runs already in"),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(rows(&d.join("r.csv")), all);
    // Each row is the same run as `railcosim run` gives.
    let j = d.join("one.json");
    let mut a = vec![
        "run",
        "--in-process",
        "--no-log",
        "--quiet",
        "--summary-json",
    ];
    let js = j.to_string_lossy().into_owned();
    a.push(&js);
    a.extend(ONE_CAR);
    a.extend(["--speed-kmh", "300", "--track-class", "6"]);
    ok(&a);
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    let row3: Vec<&str> = all[1 + 3].split(',').collect();
    assert_eq!(row3[1..3], ["300", "6"]);
    assert_eq!(
        row3[4].parse::<f64>().unwrap(),
        s["sperling_wz"].as_f64().unwrap()
    );
}

#[test]
fn bad_sweeps_are_refused_with_the_cause() {
    for (args, needle) in [
        (
            vec!["sweep", "--vary", "speed_kmh=400:10:10", "--out", "x.csv"],
            "a <= b",
        ),
        (
            vec!["sweep", "--vary", "nosuch=1,2", "--out", "x.csv"],
            "no scenario field `nosuch`",
        ),
        (
            vec![
                "sweep",
                "--vary",
                "speed_kmh=100",
                "--out",
                "x.csv",
                "--shard",
                "3/2",
            ],
            "--shard `3/2`",
        ),
        (
            vec!["sweep", "--vary", "speed_kmh=-5,100", "--out", "x.csv"],
            "run.speed_kmh",
        ),
        (vec!["study", "fig99"], "expected one of"),
    ] {
        let o = railcosim(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o.stderr));
        let e = text(&o.stderr);
        assert!(e.contains(needle), "{args:?}: {e}");
        assert!(!e.contains("panicked"));
    }
}

/// The rows of a CSV file, read strictly (every row as many fields as the
/// header; quoted fields unquoted).
fn strict_rows(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::ReaderBuilder::new()
        .flexible(false)
        .from_path(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut rows = vec![r.headers().unwrap().iter().map(String::from).collect()];
    for rec in r.records() {
        let rec = rec.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        rows.push(rec.iter().map(String::from).collect());
    }
    rows
}

/// Every CSV file `study` wrote in `dir` (and its subfolders) reads strictly.
fn all_csv_strict(dir: &Path) -> usize {
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            n += all_csv_strict(&p);
        } else if p.extension().is_some_and(|x| x == "csv") {
            assert!(strict_rows(&p).len() > 1, "{}: no rows", p.display());
            n += 1;
        }
    }
    n
}

fn csv_xy(path: &Path) -> Vec<(f64, f64)> {
    strict_rows(path)
        .iter()
        .skip(1)
        .map(|c| (c[1].parse().unwrap(), c[2].parse().unwrap()))
        .collect()
}

fn conclusion(dir: &Path, id: &str) -> serde_json::Value {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("conclusions.json")).unwrap())
            .unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .find(|c| c["id"] == id)
        .cloned()
        .unwrap()
}

#[test]
fn figures_and_conclusion_checks_come_from_the_runs() {
    let d = tmp("study");
    let out = d.to_string_lossy().into_owned();
    // Fig. 2 against seed eq. 22 with docs/MODEL.md's constants, computed here.
    ok(&["study", "fig2", "--out", &out, "--quiet"]);
    let t = std::fs::read_to_string(d.join("fig2.csv")).unwrap();
    let (o1, o2) = (2.06e-2, 0.825); // docs/MODEL.md §3
    for l in t.lines().skip(1).step_by(50) {
        let c: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
        for (a, s) in [(2.39e-5, c[1]), (9.35e-6, c[2]), (1.5e-6, c[3])] {
            let w = c[0];
            let expect = a * o2 * o2 / ((w * w + o1 * o1) * (w * w + o2 * o2));
            assert!((s - expect).abs() <= 1e-12 * expect, "{l}");
        }
    }
    for f in ["fig2.png", "fig2.svg"] {
        assert!(std::fs::metadata(d.join(f)).unwrap().len() > 1000);
    }
    // Secondary stiffness (one car, class 5, 300 km/h): W_z rises
    // monotonically with β_S, and the check's slope is the CSV's.
    ok(&["study", "fig17", "--quick", "--out", &out, "--quiet"]);
    let wz = csv_xy(&d.join("fig17.csv"));
    assert_eq!(wz.len(), 4);
    assert!(wz.windows(2).all(|p| p[1].1 > p[0].1), "{wz:?}");
    let c8 = conclusion(&d, "8");
    assert_eq!(
        (&c8["holds"], &c8["samples"]),
        (&1.into(), &1.into()),
        "{c8}"
    );
    let n = wz.len();
    let slope = (wz[n - 1].1 - wz[n - 2].1) / (wz[n - 1].0 - wz[n - 2].0);
    assert!(
        c8["evidence"]
            .as_str()
            .unwrap()
            .contains(&format!("{slope:.3}")),
        "{c8}"
    );
    // Support flexibility: the bridge deflects more as the supports soften
    // (a rigid-body settlement adds to the bending), nearly linearly; the
    // check's least-squares slope of W_z is recomputed here.
    ok(&["study", "fig21", "--quick", "--out", &out, "--quiet"]);
    let t = strict_rows(&d.join("support.csv"));
    let col = t[0]
        .iter()
        .position(|h| h == "bridge_midspan_max_deflection_m")
        .unwrap();
    let defl: Vec<(f64, f64)> = t
        .iter()
        .skip(1)
        .map(|c| (c[2].parse().unwrap(), c[col].parse().unwrap()))
        .collect();
    assert!(defl.windows(2).all(|p| p[1].1 > p[0].1), "{defl:?}");
    let wz = csv_xy(&d.join("fig21.csv"));
    let m = wz.len() as f64;
    let (mx, my) = (
        wz.iter().map(|p| p.0).sum::<f64>() / m,
        wz.iter().map(|p| p.1).sum::<f64>() / m,
    );
    let sl = wz.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
        / wz.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
    let c10 = conclusion(&d, "10");
    assert!(
        c10["evidence"]
            .as_str()
            .unwrap()
            .contains(&format!("slope {sl:.3}")),
        "{c10}"
    );
    // The earlier study's check is still there: conclusions accumulate.
    assert_eq!(conclusion(&d, "8")["holds"], 1);
    assert_eq!(conclusion(&d, "7")["verdict"], "not run");
    // Every CSV the studies wrote reads strictly.
    assert!(all_csv_strict(&d) >= 5);
}

/// (curve label, x, y) of a figure's CSV (the label may hold commas: it is quoted).
fn csv_curves(path: &Path) -> Vec<(String, f64, f64)> {
    strict_rows(path)
        .iter()
        .skip(1)
        .map(|c| (c[0].clone(), c[1].parse().unwrap(), c[2].parse().unwrap()))
        .collect()
}

/// The first number after `after` in `text`.
fn number_after(text: &str, after: &str) -> f64 {
    let rest = &text[text
        .find(after)
        .unwrap_or_else(|| panic!("{after:?} in {text}"))
        + after.len()..];
    let end = rest
        .find(|ch: char| !(ch.is_ascii_digit() || ch == '.' || ch == '-' || ch == 'e'))
        .unwrap_or(rest.len());
    rest[..end].parse().unwrap()
}

#[test]
fn resonance_and_ballast_checks_come_from_the_runs() {
    let d = tmp("study-3-9");
    let out = d.to_string_lossy().into_owned();
    // Conclusion 3 (one car, 100/200/300 km/h): the check's peak is the
    // maximum of the smooth-track curve in fig7.csv, and its bogie-passing
    // resonance speed is 2·L_c·f₁ with f₁ the body bounce. Estimated here
    // from the SKS300 data (scenarios/default.toml) as the body on the
    // secondary and primary springs of its two bogies in series; the bogie
    // masses (2 × 3040 kg against 41 750 kg) move little in that mode, so
    // the estimate is within 2%.
    ok(&["study", "fig7", "--quick", "--out", &out, "--quiet"]);
    let smooth: Vec<(f64, f64)> = csv_curves(&d.join("fig7.csv"))
        .into_iter()
        .filter(|(c, ..)| {
            c.starts_with("smooth") && c.contains("linear") && !c.contains("nonlinear")
        })
        .map(|(_, x, y)| (x, y))
        .collect();
    assert_eq!(smooth.len(), 3, "{smooth:?}");
    let peak = smooth
        .iter()
        .copied()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    let c3 = conclusion(&d, "3");
    let ev = c3["evidence"].as_str().unwrap();
    assert!(
        ev.contains(&format!("peak {:.3} m/s² at {} km/h", peak.1, peak.0)),
        "{ev}"
    );
    let (k2, k1, body): (f64, f64, f64) = (5.30e5, 1.18e6, 41750.0);
    let per_bogie = 1.0 / (1.0 / k2 + 1.0 / (2.0 * k1));
    let f1 = (2.0 * per_bogie / body).sqrt() / (2.0 * std::f64::consts::PI);
    let v_estimate = 2.0 * 8.75 * f1 * 3.6;
    let v_check = number_after(ev, "give bogie-passing resonance at ");
    assert!(
        (v_check - v_estimate).abs() <= 0.02 * v_estimate,
        "check {v_check} km/h, estimate {v_estimate} km/h"
    );
    // The grid's only interior point (200 km/h) is far from that speed, so
    // the check cannot confirm a resonance peak here.
    assert_eq!(c3["holds"], 0, "{c3}");

    // Conclusion 9 (one car, class 5, ξ_B = 0.25, 1, 4, 8): the change of
    // W_z per doubling of ξ_B at the first and last interval, recomputed.
    ok(&["study", "fig19", "--quick", "--out", &out, "--quiet"]);
    let wz = csv_xy(&d.join("fig19.csv"));
    assert_eq!(wz.len(), 4);
    let per_doubling = |i: usize| (wz[i + 1].1 - wz[i].1).abs() / (wz[i + 1].0 / wz[i].0).log2();
    let (first, last) = (per_doubling(0), per_doubling(wz.len() - 2));
    let c9 = conclusion(&d, "9");
    let ev = c9["evidence"].as_str().unwrap();
    assert!(
        ev.contains(&format!("{first:.3} at first, {last:.3} at last")),
        "{ev}"
    );
    let (lo, hi) = wz
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    let saturated = last < 0.5 * first;
    assert_eq!(
        c9["holds"] == 1,
        saturated,
        "{c9}; spread {}",
        (hi - lo) / lo
    );
}

/// The type-7 quantile (numpy's default) of sorted values, written out here.
fn type7(sorted: &[f64], p: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * p;
    let (i, f) = (h.floor() as usize, h - h.floor());
    if i + 1 < sorted.len() {
        sorted[i] * (1.0 - f) + sorted[i + 1] * f
    } else {
        sorted[i]
    }
}

#[test]
fn bands_and_fractions_over_seeds_come_from_the_single_seed_runs() {
    // Conclusion 9 on the quick ballast grid (one car, class 5): it holds
    // in some seeds and not in others. The study over six seeds against
    // six single-seed studies, one per seed, read back here.
    let d = tmp("study-seeds");
    let many = d.join("many").to_string_lossy().into_owned();
    ok(&[
        "study", "fig19", "--quick", "--seeds", "6", "--out", &many, "--quiet",
    ]);
    let mut per_point: std::collections::BTreeMap<(String, u64), Vec<f64>> = Default::default();
    let mut holds = 0;
    let mut evidence = Vec::new();
    for seed in 1..=6 {
        let one = d.join(format!("seed{seed}")).to_string_lossy().into_owned();
        let s = seed.to_string();
        ok(&[
            "study", "fig19", "--quick", "--seed", &s, "--out", &one, "--quiet",
        ]);
        for (c, x, y) in csv_curves(&Path::new(&one).join("fig19.csv")) {
            per_point.entry((c, x.to_bits())).or_default().push(y);
        }
        let c9 = conclusion(Path::new(&one), "9");
        assert_eq!(c9["samples"], 1);
        holds += c9["holds"].as_u64().unwrap();
        evidence.push(c9["evidence"].clone());
    }
    // The band: median, 5 % and 95 % of the six values of each point.
    let rows = strict_rows(&Path::new(&many).join("fig19.csv"));
    assert_eq!(
        rows[0],
        [
            "curve",
            "xi_b",
            "sperling_wz",
            "sperling_wz_p05",
            "sperling_wz_p95",
            "samples"
        ]
    );
    assert_eq!(rows.len() - 1, per_point.len());
    for r in &rows[1..] {
        let x: f64 = r[1].parse().unwrap();
        let mut v = per_point[&(r[0].clone(), x.to_bits())].clone();
        v.sort_by(f64::total_cmp);
        assert_eq!(v.len(), 6);
        assert_eq!(r[5], "6");
        for (col, p) in [(2, 0.5), (3, 0.05), (4, 0.95)] {
            let got: f64 = r[col].parse().unwrap();
            let want = type7(&v, p);
            assert!(
                (got - want).abs() <= 1e-12 * want.abs(),
                "{r:?}: {got} vs {want}"
            );
        }
        assert!(
            r[3].parse::<f64>().unwrap() < r[4].parse::<f64>().unwrap(),
            "{r:?}"
        );
    }
    // The fraction: the seeds in which the single-seed study confirms it.
    let c9 = conclusion(Path::new(&many), "9");
    assert_eq!(c9["samples"], 6, "{c9}");
    assert_eq!(c9["holds"].as_u64().unwrap(), holds, "{c9}");
    assert!(0 < holds && holds < 6, "a mixed case: {c9}");
    let verdict = c9["verdict"].as_str().unwrap();
    assert!(
        verdict.starts_with(&format!("holds in {holds} of 6 samples")),
        "{verdict}"
    );
    let seeds: Vec<serde_json::Value> = c9["per_seed"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["evidence"].clone())
        .collect();
    assert_eq!(seeds, evidence);
    // Wilson's 95 % interval (z = 1.96) of holds/6, from its formula.
    let (n, z) = (6.0, 1.96);
    let p = holds as f64 / n;
    let centre = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let half = z / (1.0 + z * z / n) * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    let got: Vec<f64> = c9["interval_95"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(
        (got[0] - (centre - half)).abs() < 1e-12 && (got[1] - (centre + half)).abs() < 1e-12,
        "{got:?}"
    );
}

#[test]
fn a_smooth_curve_runs_once_for_all_seeds() {
    // Fig. 9 is on smooth track: the seeds of its points are one crossing,
    // so every seed's row is the first's, wall time included.
    let d = tmp("study-smooth-seeds");
    let out = d.to_string_lossy().into_owned();
    ok(&[
        "study", "fig9", "--quick", "--seeds", "3", "--out", &out, "--quiet",
    ]);
    let rows = strict_rows(&d.join("passing.csv"));
    let seed = rows[0].iter().position(|h| h == "seed").unwrap();
    let body: Vec<Vec<String>> = rows[1..]
        .iter()
        .map(|r| {
            let mut r = r.clone();
            assert!(["1", "2", "3"].contains(&r[seed].as_str()), "{r:?}");
            r.remove(seed);
            r.remove(0);
            r
        })
        .collect();
    assert_eq!(body.len(), 2 * 2 * 3);
    for chunk in body.chunks(3) {
        assert!(chunk.iter().all(|r| r == &chunk[0]), "{chunk:?}");
    }
    let c = conclusion(&d, "1");
    assert_eq!(c["verdict"], "not run");
}

#[test]
fn the_convergence_study_is_the_running_spread_of_its_seeds() {
    // Four seeds of the quick default point: row n of convergence-wz.csv
    // is the median and 5-95 % of the first n seeds' W_z in convergence.csv.
    let d = tmp("study-convergence");
    let out = d.to_string_lossy().into_owned();
    let said = ok(&[
        "study",
        "convergence",
        "--quick",
        "--seeds",
        "4",
        "--out",
        &out,
        "--quiet",
    ]);
    assert!(said.contains("4 seeds"), "{said}");
    let runs = strict_rows(&d.join("convergence.csv"));
    let col = runs[0].iter().position(|h| h == "sperling_wz").unwrap();
    let wz: Vec<f64> = runs[1..].iter().map(|r| r[col].parse().unwrap()).collect();
    assert_eq!(wz.len(), 4);
    let rows = strict_rows(&d.join("convergence-wz.csv"));
    assert_eq!(rows.len(), 1 + 4);
    for (n, r) in rows[1..].iter().enumerate().map(|(i, r)| (i + 1, r)) {
        assert_eq!(r[0], n.to_string());
        let mut v = wz[..n].to_vec();
        v.sort_by(f64::total_cmp);
        for (c, p) in [(1, 0.5), (2, 0.05), (3, 0.95)] {
            let got: f64 = r[c].parse().unwrap();
            assert!((got - type7(&v, p)).abs() <= 1e-12 * got.abs(), "{r:?}");
        }
        // One seed has no spread to bootstrap; more have a positive error.
        assert_eq!(r[5].is_empty(), n == 1, "{r:?}");
    }
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("convergence.json")).unwrap())
            .unwrap();
    assert_eq!(j["seeds"], 4);
    assert!(std::fs::metadata(d.join("convergence.png")).unwrap().len() > 1000);
}

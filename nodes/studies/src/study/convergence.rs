//! `railcosim study convergence`: the base scenario (the paper's default
//! point unless told otherwise) over N seeds, and how the median and the
//! 5-95 % band of W_z settle as seeds are added. It is how
//! [`crate::seeds::DEFAULT_SEEDS`] was chosen: the smallest n from which on
//! the band's half-width is known to ±20 % (its relative standard error,
//! estimated by bootstrap from all N samples).

use super::*;
use crate::seeds::{quantile, Spread};
use rand::{Rng, SeedableRng};

/// Bootstrap resamples per n: the relative standard error is then itself
/// known to about 1/√(2B) ≈ 1.6 % of its value.
const RESAMPLES: usize = 2000;
/// The precision asked of the band's half-width (issue 33).
const TARGET_REL_SE: f64 = 0.20;

/// (p95 − p05)/2 of unsorted values.
fn half_width(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    0.5 * (quantile(v, 0.95) - quantile(v, 0.05))
}

/// The relative standard error of the half-width of n samples drawn (with
/// replacement) from `all`: sd of the resampled half-widths over their mean.
/// The resampling is seeded: the same samples give the same answer.
pub(crate) fn half_width_rel_se(all: &[f64], n: usize) -> f64 {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(n as u64);
    let mut draw = vec![0.0; n];
    let hw: Vec<f64> = (0..RESAMPLES)
        .map(|_| {
            for d in draw.iter_mut() {
                *d = all[rng.random_range(0..all.len())];
            }
            half_width(&mut draw)
        })
        .collect();
    let mean = hw.iter().sum::<f64>() / hw.len() as f64;
    let var = hw.iter().map(|h| (h - mean).powi(2)).sum::<f64>() / (hw.len() - 1) as f64;
    var.sqrt() / mean.abs().max(1e-300)
}

/// The running spread of W_z over the first n seeds, each n's bootstrap
/// error, and the smallest n from which on that error stays within the target.
pub(crate) struct Running {
    /// (n, spread of the first n, relative standard error of the half-width at n).
    pub rows: Vec<(usize, Spread, f64)>,
    pub recommended: Option<usize>,
}

pub(crate) fn running(wz: &[f64]) -> Running {
    let rows: Vec<(usize, Spread, f64)> = (1..=wz.len())
        .map(|n| {
            let se = if n < 2 {
                f64::NAN
            } else {
                half_width_rel_se(wz, n)
            };
            (n, Spread::of(&wz[..n]), se)
        })
        .collect();
    // The first n after which every larger n meets the target too.
    let mut recommended = None;
    for (n, _, se) in rows.iter().rev() {
        if *se <= TARGET_REL_SE {
            recommended = Some(*n);
        } else {
            break;
        }
    }
    Running { rows, recommended }
}

/// Run (or resume) the seeds of the base scenario, write the CSV, JSON and figures.
pub(super) fn run(a: &StudyArgs, dir: &Path) -> Result<Vec<String>, StudyError> {
    let csv = dir.join("convergence.csv");
    let name = csv.to_string_lossy().into_owned();
    let spec = SweepSpec {
        scenario_file: a.scenario_file.clone(),
        overrides: a.overrides.clone(),
        vary: vec![seed_axis(a)?],
        jobs: a.jobs,
        shard: None,
        quiet: a.quiet,
        progress: None,
    };
    let done = crate::sweep::run(&spec, &name)?;
    if done.failed > 0 {
        return Err(StudyError::Failed(format!(
            "{} runs of {name} failed",
            done.failed
        )));
    }
    let text = std::fs::read_to_string(&csv).map_err(|e| io(&name, e))?;
    let t = Table::parse(&name, &text).map_err(|e| StudyError::Failed(e.to_string()))?;
    let cw = t
        .header
        .iter()
        .position(|h| h == WZ)
        .ok_or_else(|| StudyError::Failed(format!("{name}: no {WZ} column")))?;
    // In seed order (the grid's order).
    let wz: Vec<f64> = t
        .rows
        .values()
        .filter_map(|r| r[cw].parse::<f64>().ok())
        .collect();
    let r = running(&wz);
    let out = dir.join("convergence-wz.csv");
    write_csv(
        &out,
        &[
            "seeds",
            "sperling_wz_median",
            "sperling_wz_p05",
            "sperling_wz_p95",
            "half_width",
            "half_width_rel_se",
        ],
        r.rows.iter().map(|(n, s, se)| {
            vec![
                n.to_string(),
                format!("{:e}", s.median),
                format!("{:e}", s.p05),
                format!("{:e}", s.p95),
                format!("{:e}", 0.5 * (s.p95 - s.p05)),
                if se.is_nan() {
                    String::new()
                } else {
                    format!("{se:e}")
                },
            ]
        }),
    )?;
    let summary = serde_json::json!({
        "seeds": wz.len(),
        "first_seed": t.rows.values().next().and_then(|r| r.get(1).cloned()),
        "indicator": WZ,
        "target_half_width_rel_se": TARGET_REL_SE,
        "bootstrap_resamples": RESAMPLES,
        "recommended_seeds": r.recommended,
        "median": r.rows.last().map(|x| x.1.median),
        "p05": r.rows.last().map(|x| x.1.p05),
        "p95": r.rows.last().map(|x| x.1.p95),
    });
    std::fs::write(
        dir.join("convergence.json"),
        serde_json::to_string_pretty(&summary).map_err(|e| io("convergence.json", e))? + "\n",
    )
    .map_err(|e| io("convergence.json", e))?;
    let x = |n: usize| n as f64;
    plot::write(
        &dir.join("convergence"),
        &Chart {
            title: "W_z at the default point: running median and 5-95 % band over the seeds",
            x_label: "seeds (irregularity profiles)",
            y_label: "Sperling W_z",
            series: vec![
                Series::new(
                    "median",
                    r.rows.iter().map(|(n, s, _)| (x(*n), s.median)).collect(),
                )
                .styled(plot::Style::nth(2))
                .with_band(
                    r.rows
                        .iter()
                        .map(|(n, s, _)| (x(*n), s.p05, s.p95))
                        .collect(),
                ),
                Series::new(
                    "seed's own W_z",
                    wz.iter().enumerate().map(|(i, w)| (x(i + 1), *w)).collect(),
                )
                .styled(Style {
                    color: PALETTE[7],
                    dash: Dash::Dotted,
                }),
            ],
            ..Default::default()
        },
    )?;
    plot::write(
        &dir.join("convergence-error"),
        &Chart {
            title: "Relative standard error of the band's half-width (bootstrap)",
            x_label: "seeds (irregularity profiles)",
            y_label: "s.e. of (p95 − p05)/2, relative",
            series: vec![Series::new(
                "bootstrap",
                r.rows
                    .iter()
                    .filter(|row| !row.2.is_nan())
                    .map(|(n, _, se)| (x(*n), *se))
                    .collect(),
            )
            .styled(plot::Style::nth(2))],
            limits: vec![Limit {
                name: format!("±{:.0} %", 100.0 * TARGET_REL_SE),
                y: TARGET_REL_SE,
            }],
            ..Default::default()
        },
    )?;
    Ok(vec![
        "convergence".into(),
        "convergence-error".into(),
        match r.recommended {
            Some(n) => format!(
                "{} seeds; the band's half-width is known to ±{:.0} % from {n} seeds on",
                wz.len(),
                100.0 * TARGET_REL_SE
            ),
            None => format!(
                "{} seeds; not enough for the band's half-width to ±{:.0} %: run more",
                wz.len(),
                100.0 * TARGET_REL_SE
            ),
        },
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bootstrap_error_of_a_normal_half_width_is_the_asymptotic_one() {
        // Normal samples: the asymptotic s.e. of (q95 − q05)/2 relative to
        // it is √((2·p(1−p) − 2·p²)/(4 n)) / (φ(z)·z) with p = 0.05,
        // z = 1.645, φ(z) = 0.1031 (order statistics' covariance, e.g.
        // David & Nagaraja 2003, §10.3): 0.885/√n. 4 000 deterministic normal
        // quantiles stand for the distribution; at n = 100 the bootstrap
        // must agree to 15 % (its small-sample bias and the 2 000
        // resamples' 1.6 % scatter).
        let m = 4000;
        let all: Vec<f64> = (0..m)
            .map(|i| {
                let u = (i as f64 + 0.5) / m as f64;
                inv_normal(u)
            })
            .collect();
        let se = half_width_rel_se(&all, 100);
        let expect = 0.885 / 10.0;
        assert!((se - expect).abs() <= 0.15 * expect, "{se} vs {expect}");
    }

    /// Φ⁻¹(u) by bisection on Φ(x) = ½(1 + erf(x/√2)), erf by Abramowitz &
    /// Stegun 7.1.26 (|ε| < 1.5e-7).
    fn inv_normal(u: f64) -> f64 {
        let phi = |x: f64| {
            let z = x.abs() / std::f64::consts::SQRT_2;
            let t = 1.0 / (1.0 + 0.3275911 * z);
            let poly = t
                * (0.254829592
                    + t * (-0.284496736
                        + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))));
            let erf = 1.0 - poly * (-z * z).exp();
            if x >= 0.0 {
                0.5 * (1.0 + erf)
            } else {
                0.5 * (1.0 - erf)
            }
        };
        let (mut lo, mut hi) = (-10.0, 10.0);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if phi(mid) < u {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    #[test]
    fn the_recommendation_is_where_the_error_stays_below_the_target() {
        let wz: Vec<f64> = (0..40)
            .map(|i| 1.0 + 0.01 * ((i * 37) % 40) as f64)
            .collect();
        let r = running(&wz);
        let n = r.recommended.expect("40 samples reach ±20 %");
        assert!(r.rows[n - 1..].iter().all(|row| row.2 <= TARGET_REL_SE));
        assert!(r.rows[n - 2].2 > TARGET_REL_SE || n == 2);
    }
}

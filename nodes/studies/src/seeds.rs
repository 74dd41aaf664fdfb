//! Results over many irregularity profiles (issue 33): a study runs every
//! point of every curve for seeds s₀ … s₀+N−1 of the random phases
//! (MODEL.md §3), draws each curve as its median with a 5-95 % band, and
//! judges each of the paper's conclusions per seed, reporting the fraction
//! of seeds in which it holds with a Wilson interval. The seeds of one point
//! are independent samples of the same random process (the phases are drawn
//! afresh per seed), so a fraction is a binomial proportion.

use crate::conclusions::Check;
use crate::grid::Table;
use std::collections::BTreeMap;

/// The seed column of a study's table (the sweep axis `seed`, i.e. `track.seed`).
pub const SEED_COLUMN: &str = "seed";

/// Seeds of `study` when none are asked for: chosen so that the 5-95 %
/// band's half-width of W_z at the paper's default point is known to
/// ±20 % (one standard error), measured by bootstrap over 60 seeds
/// (`railcosim study convergence`, docs/validation.md "Bands over seeds").
pub const DEFAULT_SEEDS: usize = 20;

/// Seeds of `study convergence` when none are asked for: enough to see the
/// half-width's error fall through ±20 %.
pub const CONVERGENCE_SEEDS: usize = 60;

/// The quantile `p` (0 … 1) of sorted values, linearly interpolated between
/// order statistics (Hyndman & Fan 1996 type 7, numpy's and R's default):
/// h = (n−1)·p, x_⌊h⌋ + (h−⌊h⌋)(x_⌊h⌋+1 − x_⌊h⌋). NaN for no values.
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    let h = (n - 1) as f64 * p.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// A point's values over its seeds: median and the 5-95 % band.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    pub median: f64,
    pub p05: f64,
    pub p95: f64,
    /// Samples (seeds) behind it.
    pub n: usize,
}

impl Spread {
    /// The spread of `values` (their order does not matter; NaNs are left out).
    pub fn of(values: &[f64]) -> Spread {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
        v.sort_by(f64::total_cmp);
        Spread {
            median: quantile(&v, 0.5),
            p05: quantile(&v, 0.05),
            p95: quantile(&v, 0.95),
            n: v.len(),
        }
    }
}

/// A study table's column `y` per curve (column 1) and x (column 2), over
/// the seeds of each point, sorted by x.
pub fn spread_curves(t: &Table, y: &str) -> BTreeMap<String, Vec<(f64, Spread)>> {
    let Some(cy) = t.header.iter().position(|h| h == y) else {
        return BTreeMap::new();
    };
    // (curve, x's bits) → values: x as parsed, grouped exactly.
    let mut points: BTreeMap<(String, u64), Vec<f64>> = BTreeMap::new();
    for r in t.rows.values() {
        if let (Ok(x), Ok(v)) = (r[2].parse::<f64>(), r[cy].parse::<f64>()) {
            points
                .entry((r[1].clone(), x.to_bits()))
                .or_default()
                .push(v);
        }
    }
    let mut out: BTreeMap<String, Vec<(f64, Spread)>> = BTreeMap::new();
    for ((curve, x), v) in points {
        out.entry(curve)
            .or_default()
            .push((f64::from_bits(x), Spread::of(&v)));
    }
    for v in out.values_mut() {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    out
}

/// The seeds of a study table (its [`SEED_COLUMN`]), each with the table of
/// its rows alone, the seed column removed: what one single-seed study
/// would have written. A table without the column (a study written before
/// seeds were an axis) has no samples.
pub fn by_seed(t: &Table) -> BTreeMap<u64, Table> {
    let Some(cs) = t.header.iter().position(|h| h == SEED_COLUMN) else {
        return BTreeMap::new();
    };
    let mut header = t.header.clone();
    header.remove(cs);
    let mut out: BTreeMap<u64, Table> = BTreeMap::new();
    for (i, r) in &t.rows {
        let Ok(seed) = r[cs].parse::<u64>() else {
            continue;
        };
        let mut r = r.clone();
        r.remove(cs);
        out.entry(seed)
            .or_insert_with(|| Table {
                header: header.clone(),
                rows: Default::default(),
            })
            .rows
            .insert(*i, r);
    }
    out
}

/// The Wilson score interval of `k` successes in `n` trials at the normal
/// quantile `z` (1.96: 95 %): p̃ ± z/(1+z²/n)·√(p̂(1−p̂)/n + z²/4n²) about
/// p̃ = (p̂ + z²/2n)/(1+z²/n) (Wilson 1927). Unlike p̂ ± z·√(p̂(1−p̂)/n) it
/// stays inside [0, 1] and is not empty at k = 0 or k = n.
pub fn wilson(k: usize, n: usize, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let d = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / d;
    let half = z / d * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// One seed's verdict on a conclusion.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Sample {
    pub seed: u64,
    /// confirmed, partly or not confirmed.
    pub verdict: String,
    pub evidence: String,
}

/// A conclusion of the paper over the seeds: in how many it holds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Conclusion {
    pub id: String,
    pub claim: String,
    /// "holds in k of N samples" (with "partly in m" where some hold in
    /// part), or "not run".
    pub verdict: String,
    /// Seeds in which the conclusion was judged.
    pub samples: usize,
    /// … in which it holds (the check says "confirmed").
    pub holds: usize,
    /// … in which it holds in part.
    pub partly: usize,
    /// holds / samples.
    pub fraction: f64,
    /// The Wilson 95 % interval of that fraction.
    pub interval_95: [f64; 2],
    /// Every seed gave the same verdict on the same numbers (its evidence,
    /// which states the numbers the verdict rests on, is the same text): the
    /// check read only curves no profile enters (smooth track), so the
    /// samples are one, however many seeds ran.
    pub profile_independent: bool,
    /// The first seed's numbers (the others are in `per_seed`).
    pub evidence: String,
    pub per_seed: Vec<Sample>,
}

/// The conclusions over the seeds from each seed's checks (every seed's
/// list in the same order, as [`crate::conclusions::evaluate`] gives it).
pub fn over_seeds(per_seed: &[(u64, Vec<Check>)]) -> Vec<Conclusion> {
    let Some((_, first)) = per_seed.first() else {
        return Vec::new();
    };
    first
        .iter()
        .enumerate()
        .map(|(i, c0)| {
            let samples: Vec<Sample> = per_seed
                .iter()
                .filter_map(|(seed, checks)| checks.get(i).map(|c| (seed, c)))
                .filter(|(_, c)| c.verdict != "not run")
                .map(|(seed, c)| Sample {
                    seed: *seed,
                    verdict: c.verdict.clone(),
                    evidence: c.evidence.clone(),
                })
                .collect();
            let n = samples.len();
            let holds = samples.iter().filter(|s| s.verdict == "confirmed").count();
            let partly = samples.iter().filter(|s| s.verdict == "partly").count();
            let independent = n > 1 && samples.iter().all(|s| s.evidence == samples[0].evidence);
            // Identical samples are one sample: its interval is that of one.
            let (k, m) = if independent {
                (usize::from(holds > 0), 1)
            } else {
                (holds, n)
            };
            let (lo, hi) = wilson(k, m, 1.96);
            let verdict = if n == 0 {
                "not run".to_string()
            } else {
                let mut v = format!("holds in {holds} of {n} samples");
                if partly > 0 {
                    v += &format!(", partly in {partly}");
                }
                if independent {
                    v += " (all alike: independent of the profile)";
                }
                v
            };
            Conclusion {
                id: c0.id.clone(),
                claim: c0.claim.clone(),
                verdict,
                samples: n,
                holds,
                partly,
                fraction: if n == 0 { 0.0 } else { holds as f64 / n as f64 },
                interval_95: [lo, hi],
                profile_independent: independent,
                evidence: samples
                    .first()
                    .map(|s| s.evidence.clone())
                    .unwrap_or_else(|| c0.evidence.clone()),
                per_seed: samples,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        // numpy.percentile([1, 2, 3, 4], [5, 50, 95]) = 1.15, 2.5, 3.85.
        let v = [1.0, 2.0, 3.0, 4.0];
        assert!((quantile(&v, 0.05) - 1.15).abs() < 1e-12);
        assert!((quantile(&v, 0.5) - 2.5).abs() < 1e-12);
        assert!((quantile(&v, 0.95) - 3.85).abs() < 1e-12);
        let s = Spread::of(&[4.0, 1.0, 3.0, 2.0]);
        assert_eq!((s.median, s.n), (2.5, 4));
        let one = Spread::of(&[0.7]);
        assert_eq!((one.median, one.p05, one.p95), (0.7, 0.7, 0.7));
    }

    #[test]
    fn wilson_matches_its_closed_form() {
        // 97 of 100 at 95 %: Wilson (1927) gives 0.9154 … 0.9897.
        let (lo, hi) = wilson(97, 100, 1.96);
        assert!(
            (lo - 0.9154).abs() < 5e-4 && (hi - 0.9897).abs() < 5e-4,
            "{lo} {hi}"
        );
        // All or none: one bound at the edge, the other inside.
        let (lo, hi) = wilson(20, 20, 1.96);
        assert!(hi == 1.0 && (lo - 0.8389).abs() < 5e-4, "{lo}");
        assert_eq!(wilson(0, 20, 1.96).0, 0.0);
    }

    fn check(id: &str, verdict: &str, evidence: &str) -> Check {
        Check {
            id: id.into(),
            claim: "c".into(),
            verdict: verdict.into(),
            evidence: evidence.into(),
        }
    }

    #[test]
    fn a_conclusion_is_counted_over_the_seeds_that_judged_it() {
        let per_seed = vec![
            (
                1,
                vec![check("1", "confirmed", "a"), check("2", "partly", "x")],
            ),
            (
                2,
                vec![check("1", "not confirmed", "b"), check("2", "partly", "x")],
            ),
            (
                3,
                vec![check("1", "confirmed", "c"), check("2", "partly", "x")],
            ),
            (
                4,
                vec![check("1", "not run", ""), check("2", "partly", "x")],
            ),
        ];
        let c = over_seeds(&per_seed);
        assert_eq!((c[0].samples, c[0].holds, c[0].partly), (3, 2, 0));
        assert_eq!(c[0].verdict, "holds in 2 of 3 samples");
        assert!(!c[0].profile_independent);
        assert_eq!(c[0].interval_95, {
            let (a, b) = wilson(2, 3, 1.96);
            [a, b]
        });
        // The same numbers in every seed: one sample's interval.
        assert!(c[1].profile_independent);
        assert_eq!(c[1].partly, 4);
        assert_eq!(c[1].interval_95, {
            let (a, b) = wilson(0, 1, 1.96);
            [a, b]
        });
    }
}

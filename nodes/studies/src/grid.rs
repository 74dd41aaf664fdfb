//! Parameter sweeps, as pure data: `--vary` specs become axes, axes a grid
//! of points (each a list of scenario overrides), a grid is cut into shards,
//! and results are CSV rows that a resumed sweep or a merge reads back.
//! Running the points is [`crate::sweep`]'s job; nothing here touches physics.

use std::collections::BTreeMap;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SweepError {
    #[error("--vary `{0}`: expected NAME=LIST (LIST: a:b:step or v1,v2,…; NAME*=LIST scales the scenario's value)")]
    Syntax(String),
    #[error("--vary `{spec}`: {reason}")]
    Values { spec: String, reason: String },
    #[error("--vary `{spec}`: no scenario field `{field}`")]
    Field { spec: String, field: String },
    #[error("--shard `{0}`: expected I/N with 1 <= I <= N")]
    Shard(String),
    #[error("{file}: {reason}")]
    Csv { file: String, reason: String },
}

/// One value of an axis: its label (the CSV cell) and the overrides it sets.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisValue {
    pub label: String,
    pub overrides: Vec<String>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The name as given (the CSV column).
    pub name: String,
    pub values: Vec<AxisValue>,
}

/// Short names for the paper's parameters: (name, field, scaled).
/// A scaled axis multiplies the scenario's own value (the paper's ratios).
pub const ALIASES: &[(&str, &str, bool)] = &[
    ("speed_kmh", "run.speed_kmh", false),
    ("track_class", "track.irregularity", false),
    ("irregularity", "track.irregularity", false),
    ("track_model", "track.model", false),
    ("suspension", "train.suspension", false),
    ("cars", "train.cars", false),
    ("seed", "track.seed", false),
    // γ_sup = K_ref/K_E-S (docs/MODEL.md §4); 0 = simply supported.
    ("gamma_sup", "bridge.support_ratio", false),
    ("support_ratio", "bridge.support_ratio", false),
    // β_D, β_S: secondary damping and stiffness over the SKS300's (docs/MODEL.md §7).
    ("beta_d", "train.car.secondary_damping_ns_per_m", true),
    ("beta_s", "train.car.secondary_stiffness_n_per_m", true),
    // ξ_B: ballast stiffness over the seed's (linear track).
    ("xi_b", "track.support.ballast_stiffness_n_per_m", true),
];

fn lookup<'a>(t: &'a toml::Table, path: &str) -> Option<&'a toml::Value> {
    let mut cur = t;
    let keys: Vec<&str> = path.split('.').collect();
    for (i, k) in keys.iter().enumerate() {
        let v = cur.get(*k)?;
        if i + 1 == keys.len() {
            return Some(v);
        }
        cur = v.as_table()?;
    }
    None
}

/// A number as a short, exact-enough label (12 significant digits).
fn num_label(x: f64) -> String {
    let r: f64 = format!("{x:.11e}").parse().unwrap_or(x);
    format!("{r}")
}

fn parse_values(spec: &str, list: &str) -> Result<Vec<String>, SweepError> {
    let bad = |reason: String| SweepError::Values {
        spec: spec.to_string(),
        reason,
    };
    let parts: Vec<&str> = list.split(':').collect();
    if parts.len() == 3 {
        let p = |s: &str| {
            s.trim()
                .parse::<f64>()
                .map_err(|_| bad(format!("`{s}` is not a number")))
        };
        let (a, b, step) = (p(parts[0])?, p(parts[1])?, p(parts[2])?);
        if step.is_nan() || step <= 0.0 || b < a || !a.is_finite() || !b.is_finite() {
            return Err(bad("a range a:b:step needs a <= b and step > 0".into()));
        }
        let n = ((b - a) / step + 1e-9).floor() as usize;
        if n > 100_000 {
            return Err(bad(format!("{} values: too many", n + 1)));
        }
        return Ok((0..=n).map(|i| num_label(a + i as f64 * step)).collect());
    }
    let v: Vec<String> = list
        .split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect();
    if v.is_empty() {
        return Err(bad("no values".into()));
    }
    Ok(v)
}

/// Parse one `--vary` spec against the base scenario (as a TOML table).
pub fn parse_axis(spec: &str, base: &toml::Table) -> Result<Axis, SweepError> {
    let (lhs, list) = spec
        .split_once('=')
        .ok_or_else(|| SweepError::Syntax(spec.to_string()))?;
    let (name, mut scaled) = match lhs.trim().strip_suffix('*') {
        Some(n) => (n.trim(), true),
        None => (lhs.trim(), false),
    };
    if name.is_empty() {
        return Err(SweepError::Syntax(spec.to_string()));
    }
    let field = match ALIASES.iter().find(|(a, _, _)| *a == name) {
        Some((_, f, s)) => {
            scaled |= *s;
            f.to_string()
        }
        None => name.to_string(),
    };
    let current = lookup(base, &field).ok_or_else(|| SweepError::Field {
        spec: spec.to_string(),
        field: field.clone(),
    })?;
    let labels = parse_values(spec, list)?;
    let mut values = Vec::with_capacity(labels.len());
    for label in labels {
        let mut overrides = Vec::new();
        if scaled {
            let base_v = current
                .as_float()
                .or(current.as_integer().map(|i| i as f64));
            let base_v = base_v.ok_or_else(|| SweepError::Values {
                spec: spec.to_string(),
                reason: format!("`{field}` is not a number and cannot be scaled"),
            })?;
            let r: f64 = label.parse().map_err(|_| SweepError::Values {
                spec: spec.to_string(),
                reason: format!("ratio `{label}` is not a number"),
            })?;
            overrides.push(format!("{field}={:e}", base_v * r));
        } else {
            overrides.push(format!("{field}={label}"));
        }
        if field == "bridge.support_ratio" {
            let g: f64 = label.parse().unwrap_or(0.0);
            let kind = if g > 0.0 {
                "elastic"
            } else {
                "simply-supported"
            };
            overrides.insert(0, format!("bridge.support=\"{kind}\""));
        }
        values.push(AxisValue { label, overrides });
    }
    Ok(Axis {
        name: name.to_string(),
        values,
    })
}

/// One run of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// Position in the full grid (the first axis varies slowest).
    pub index: usize,
    pub labels: Vec<String>,
    pub overrides: Vec<String>,
}

/// Every combination of the axes' values.
pub fn grid(axes: &[Axis]) -> Vec<Point> {
    let mut out = vec![Point {
        index: 0,
        labels: Vec::new(),
        overrides: Vec::new(),
    }];
    for a in axes {
        let mut next = Vec::with_capacity(out.len() * a.values.len());
        for p in &out {
            for v in &a.values {
                let mut q = p.clone();
                q.labels.push(v.label.clone());
                q.overrides.extend(v.overrides.iter().cloned());
                next.push(q);
            }
        }
        out = next;
    }
    for (i, p) in out.iter_mut().enumerate() {
        p.index = i;
    }
    out
}

/// `I/N` (1-based): shard I of N takes the points whose index ≡ I−1 (mod N),
/// so every shard gets a mix of cheap and expensive points.
pub fn parse_shard(text: &str) -> Result<(usize, usize), SweepError> {
    let bad = || SweepError::Shard(text.to_string());
    let (i, n) = text.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if i == 0 || n == 0 || i > n {
        return Err(bad());
    }
    Ok((i, n))
}

pub fn shard(points: Vec<Point>, i: usize, n: usize) -> Vec<Point> {
    points
        .into_iter()
        .filter(|p| p.index % n == i - 1)
        .collect()
}

/// A sweep's CSV: header and rows keyed by grid index.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: BTreeMap<usize, Vec<String>>,
}

impl Table {
    /// Read a sweep's CSV (strictly: quoted fields as the csv crate reads
    /// them). A row with too few fields, cut off by an interruption, is
    /// dropped: it will be run again.
    pub fn parse(file: &str, text: &str) -> Result<Table, SweepError> {
        let err = |reason: String| SweepError::Csv {
            file: file.to_string(),
            reason,
        };
        if text.trim().is_empty() {
            return Ok(Table::default());
        }
        let mut r = csv::ReaderBuilder::new()
            .flexible(true)
            .from_reader(text.as_bytes());
        let header: Vec<String> = r
            .headers()
            .map_err(|e| err(e.to_string()))?
            .iter()
            .map(String::from)
            .collect();
        if header.first().map(|s| s.as_str()) != Some("index") {
            return Err(err("the first column is not `index`".into()));
        }
        let mut rows = BTreeMap::new();
        for (k, rec) in r.records().enumerate() {
            let cells: Vec<String> = match rec {
                Ok(rec) => rec.iter().map(String::from).collect(),
                Err(e) => return Err(err(format!("row {}: {e}", k + 2))),
            };
            if cells.len() != header.len() {
                continue;
            }
            let i: usize = cells[0]
                .parse()
                .map_err(|_| err(format!("row {}: index `{}`", k + 2, cells[0])))?;
            rows.insert(i, cells);
        }
        Ok(Table { header, rows })
    }

    /// The CSV text (fields quoted where they need it).
    pub fn to_csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        // Writing to memory cannot fail but for a row of another width,
        // which the table never holds.
        let _ = w.write_record(&self.header);
        for r in self.rows.values() {
            let _ = w.write_record(r);
        }
        String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
    }

    /// Join shards: the same header; a row present twice must agree in
    /// every column but `wall_time_s`.
    pub fn merge(&mut self, other: Table, file: &str) -> Result<(), SweepError> {
        if self.header.is_empty() {
            *self = other;
            return Ok(());
        }
        if other.header != self.header {
            return Err(SweepError::Csv {
                file: file.into(),
                reason: "its columns differ from the first file's (another sweep?)".into(),
            });
        }
        let wall = self.header.iter().position(|h| h == "wall_time_s");
        for (i, r) in other.rows {
            if let Some(mine) = self.rows.get(&i) {
                let same = mine
                    .iter()
                    .zip(&r)
                    .enumerate()
                    .all(|(c, (a, b))| Some(c) == wall || a == b);
                if !same {
                    return Err(SweepError::Csv {
                        file: file.into(),
                        reason: format!("run {i} differs from the same run in an earlier file"),
                    });
                }
            } else {
                self.rows.insert(i, r);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
#[path = "grid_tests.rs"]
mod tests;

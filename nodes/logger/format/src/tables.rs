//! The CSV files of a run's time histories, written through the `csv`
//! crate: `run --csv DIR` writes them from the run, `export --csv DIR` from
//! its log, with the same names and columns (docs/logs.md):
//! - `bridge.csv`: t_s, midspan_deflection_m, midspan_acc_ms2
//! - `cars.csv`: t_s, car{i}_{centre,front,rear}_acc_ms2
//! - `contacts.csv`: t_s, wheel{j}_force_n
//! - `irregularity.csv`: t_s, front_wheel_x_m, front_wheel_irregularity_m,
//!   coupling_iterations, coupling_residual
//! - `comfort.csv` (export only, from the log's comfort channel): t_s,
//!   running, car{i}_sperling_wz, car{i}_max_acc_ms2

use crate::{scenario_of, LogContents, LogError};
use railcosim_msgs::decode;
use railcosim_msgs::to_monitor::Step;
use railcosim_run::History;
use std::path::Path;

/// A float as every CSV of ours writes it: shortest round-trip, exponent form.
pub fn num(v: f64) -> String {
    format!("{v:e}")
}

/// Write `rows` under `header` to `path` (created, flushed, errors named).
pub fn write_csv<R: AsRef<[String]>>(
    path: &Path,
    header: &[String],
    rows: impl IntoIterator<Item = R>,
) -> Result<usize, LogError> {
    let err = |e: csv::Error| LogError::Csv {
        path: path.display().to_string(),
        reason: e.to_string(),
    };
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    w.write_record(header).map_err(err)?;
    let mut n = 0;
    for r in rows {
        w.write_record(r.as_ref()).map_err(err)?;
        n += 1;
    }
    w.flush().map_err(|e| err(e.into()))?;
    Ok(n)
}

/// The CSV files of `h` in `dir`; returns (file name, rows) of each.
pub fn write_history(dir: &Path, h: &History) -> Result<Vec<(String, usize)>, LogError> {
    std::fs::create_dir_all(dir).map_err(|source| LogError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let n = h.t_s.len();
    let mut out = Vec::new();
    let mut put = |name: &str, header: Vec<String>, rows: Vec<Vec<String>>| {
        let rows = write_csv(&dir.join(name), &header, rows)?;
        out.push((name.to_string(), rows));
        Ok::<_, LogError>(())
    };
    put(
        "bridge.csv",
        s(&["t_s", "midspan_deflection_m", "midspan_acc_ms2"]),
        (0..n)
            .map(|i| {
                vec![
                    num(h.t_s[i]),
                    num(h.midspan_deflection_m[i]),
                    num(h.midspan_acc_ms2[i]),
                ]
            })
            .collect(),
    )?;
    let cars = h.cars.first().map(|c| c.len()).unwrap_or(0);
    let mut head = s(&["t_s"]);
    for c in 1..=cars {
        for p in ["centre", "front", "rear"] {
            head.push(format!("car{c}_{p}_acc_ms2"));
        }
    }
    put(
        "cars.csv",
        head,
        (0..n)
            .map(|i| {
                let mut r = vec![num(h.t_s[i])];
                for &(a, b, c) in &h.cars[i] {
                    r.extend([num(a), num(b), num(c)]);
                }
                r
            })
            .collect(),
    )?;
    let wheels = h.contact_forces_n.first().map(|c| c.len()).unwrap_or(0);
    let mut head = s(&["t_s"]);
    head.extend((1..=wheels).map(|j| format!("wheel{j}_force_n")));
    put(
        "contacts.csv",
        head,
        (0..n)
            .map(|i| {
                let mut r = vec![num(h.t_s[i])];
                r.extend(h.contact_forces_n[i].iter().map(|v| num(*v)));
                r
            })
            .collect(),
    )?;
    put(
        "irregularity.csv",
        s(&[
            "t_s",
            "front_wheel_x_m",
            "front_wheel_irregularity_m",
            "coupling_iterations",
            "coupling_residual",
        ]),
        (0..n)
            .map(|i| {
                vec![
                    num(h.t_s[i]),
                    num(h.front_x_m[i]),
                    num(h.front_irregularity_m[i]),
                    h.iterations[i].to_string(),
                    num(h.residuals[i]),
                ]
            })
            .collect(),
    )?;
    Ok(out)
}

/// The time histories a run with `--csv` would have kept, from its log's
/// committed steps (every `output.history_every`-th, as the run keeps them).
pub fn history_of(c: &LogContents) -> Result<History, LogError> {
    let every = scenario_of(c)?.output.history_every.max(1) as u64;
    let mut h = History::default();
    for m in c.topic("to_monitor/step") {
        let s: Step = decode(&m.data)
            .map_err(|e| LogError::Content(format!("the log's step {}: {e}", m.step)))?;
        if !s.header.step.is_multiple_of(every) {
            continue;
        }
        h.t_s.push(s.t_s);
        h.midspan_deflection_m.push(s.midspan_deflection_m);
        h.midspan_acc_ms2.push(s.midspan_acc_ms2);
        h.cars.push(s.cars.iter().map(|c| c.triple()).collect());
        h.contact_forces_n.push(s.contact_forces_n);
        h.front_x_m.push(s.front_x_m);
        h.front_irregularity_m.push(s.front_irregularity_m);
        h.iterations.push(s.header.iteration as usize);
        h.residuals.push(s.coupling_residual);
    }
    Ok(h)
}

/// `run --csv`'s files from a log, and `comfort.csv` from its comfort channel.
pub fn export(c: &LogContents, dir: &Path) -> Result<Vec<(String, usize)>, LogError> {
    let mut out = write_history(dir, &history_of(c)?)?;
    let rows: Vec<serde_json::Value> = c
        .topic("plot/comfort")
        .filter_map(|m| serde_json::from_slice(&m.data).ok())
        .collect();
    let cars = rows
        .iter()
        .map(|r| r["sperling_wz"].as_array().map_or(0, |a| a.len()))
        .max()
        .unwrap_or(0);
    let mut head = vec!["t_s".to_string(), "running".to_string()];
    for i in 1..=cars {
        head.push(format!("car{i}_sperling_wz"));
        head.push(format!("car{i}_max_acc_ms2"));
    }
    let cell = |v: &serde_json::Value| v.as_f64().map(num).unwrap_or_default();
    let lines: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let mut l = vec![cell(&r["t_s"]), r["running"].to_string()];
            for i in 0..cars {
                l.push(cell(&r["sperling_wz"][i]));
                l.push(cell(&r["max_acc_ms2"][i]));
            }
            l
        })
        .collect();
    let n = write_csv(&dir.join("comfort.csv"), &head, lines)?;
    out.push(("comfort.csv".into(), n));
    Ok(out)
}

//! A sweep run: every combination of `--vary` axes, in process on all
//! cores, one CSV row per run written as it finishes (so an interrupted
//! sweep resumes where it stopped), one progress bar with an ETA over the
//! whole sweep. A shard runs one slice; [`merge`] joins slices.

use crate::grid::{self, Point, Table};
use crate::{io, StudyError};
use railcosim_run::Summary;
use railcosim_scenario::Scenario;
use std::collections::VecDeque;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

/// What to sweep: the base scenario (a file or the embedded default, with
/// overrides), the axes, and how to run.
#[derive(Debug, Clone, Default)]
pub struct SweepSpec {
    pub scenario_file: Option<String>,
    /// `FIELD=VALUE` overrides of the base scenario, in order.
    pub overrides: Vec<String>,
    /// `NAME=LIST` axes.
    pub vary: Vec<String>,
    /// Runs at once (default: the machine's cores).
    pub jobs: Option<usize>,
    /// `I/N`: run one slice of the grid.
    pub shard: Option<String>,
    /// No progress bar.
    pub quiet: bool,
    /// A bar shared with other sweeps (a study's one bar over all its
    /// sweeps and seeds), its length set by the caller: this sweep adds its
    /// steps to it instead of drawing its own.
    pub progress: Option<indicatif::ProgressBar>,
}

/// The indicators of a run, in CSV column order.
pub const COLUMNS: &[&str] = &[
    "max_acc_ms2",
    "sperling_wz",
    "dominant_freq_hz",
    "worst_car",
    "car1_max_acc_ms2",
    "car1_sperling_wz",
    "bridge_midspan_max_deflection_m",
    "bridge_midspan_max_acc_ms2",
    "contact_losses",
    "coupling_iterations_mean",
    "coupling_unconverged_steps",
    "bridge_deck_acc_en1990_ms2",
    "bridge_deck_acc_ok",
    "en12299_wb_rms_ms2",
    "en12299_cc_z_ms2",
    "iso2631_wk_rms_ms2",
    "iso2631_vdv_ms175",
    "en1990_comfort_level",
    "steps",
    "scenario_digest",
    "status",
    "wall_time_s",
];

fn cells(s: &Summary) -> Vec<String> {
    let car1 = s.cars.first();
    let worst1 = |f: &dyn Fn(&railcosim_comfort::Indicators) -> f64| {
        car1.map(|c| f(&c.centre).max(f(&c.front)).max(f(&c.rear)))
            .unwrap_or(0.0)
    };
    vec![
        format!("{:e}", s.max_acc_ms2),
        format!("{:e}", s.sperling_wz),
        format!("{:e}", s.dominant_freq_hz),
        s.worst_car.to_string(),
        format!("{:e}", worst1(&|i| i.max_acc_ms2)),
        format!("{:e}", worst1(&|i| i.sperling_wz)),
        format!("{:e}", s.bridge_midspan_max_deflection_m),
        format!("{:e}", s.bridge_midspan_max_acc_ms2),
        s.contact_losses.to_string(),
        format!("{:e}", s.coupling_iterations_mean),
        s.coupling_unconverged_steps.to_string(),
        format!("{:e}", s.bridge_deck_acc_en1990_ms2),
        s.bridge_deck_acc_ok.to_string(),
        format!("{:e}", s.standards.en12299_wb_rms_ms2),
        format!("{:e}", s.standards.en12299_cc_z_ms2),
        format!("{:e}", s.standards.iso2631_wk_rms_ms2),
        format!("{:e}", s.standards.iso2631_vdv_ms175),
        s.standards.en1990_comfort_level.label().to_string(),
        s.steps.to_string(),
        s.scenario_digest.clone(),
        "ok".into(),
        format!("{:.3}", s.wall_time_s),
    ]
}

/// A planned sweep: its header, its points (with their scenarios), validated.
pub struct Plan {
    pub header: Vec<String>,
    pub points: Vec<(Point, Scenario)>,
}

pub fn plan(a: &SweepSpec) -> Result<Plan, StudyError> {
    if a.vary.is_empty() {
        return Err(StudyError::Input(
            "sweep: give at least one --vary NAME=LIST".into(),
        ));
    }
    let base = Scenario::load(a.scenario_file.as_deref(), &a.overrides)
        .map_err(|e| StudyError::Input(e.to_string()))?;
    let table: toml::Table = toml::from_str(&base.to_toml_string())
        .map_err(|e| StudyError::Failed(format!("the base scenario: {e}")))?;
    let axes = a
        .vary
        .iter()
        .map(|v| grid::parse_axis(v, &table))
        .collect::<Result<Vec<_>, _>>()?;
    let mut points = grid::grid(&axes);
    if let Some(sh) = &a.shard {
        let (i, n) = grid::parse_shard(sh)?;
        points = grid::shard(points, i, n);
    }
    let mut header = vec!["index".to_string()];
    header.extend(axes.iter().map(|x| x.name.clone()));
    header.extend(COLUMNS.iter().map(|c| c.to_string()));
    // Every point's scenario is checked before anything runs.
    let mut out = Vec::with_capacity(points.len());
    for p in points {
        let mut o = a.overrides.clone();
        o.extend(p.overrides.iter().cloned());
        let s = Scenario::load(a.scenario_file.as_deref(), &o).map_err(|e| {
            StudyError::Input(format!(
                "sweep point {} ({}): {e}",
                p.index,
                p.labels.join(", ")
            ))
        })?;
        out.push((p, s));
    }
    Ok(Plan {
        header,
        points: out,
    })
}

/// Run `points` on `jobs` threads; `row(point, result)` sees each as it
/// ends. Returns the number of failed runs.
pub fn execute(
    points: Vec<(Point, Scenario)>,
    jobs: usize,
    quiet: bool,
    shared_bar: Option<&indicatif::ProgressBar>,
    mut row: impl FnMut(&Point, Result<Summary, String>) -> Result<(), StudyError>,
) -> Result<usize, StudyError> {
    let total: u64 = points.iter().map(|(_, s)| s.run_steps()).sum();
    let n = points.len();
    let queue = Arc::new(Mutex::new(points.into_iter().collect::<VecDeque<_>>()));
    let done_steps = Arc::new(AtomicU64::new(0));
    let (tx, rx) = mpsc::channel::<(Point, Result<Summary, String>)>();
    let jobs = jobs.max(1).min(n.max(1));
    let mut handles = Vec::new();
    for _ in 0..jobs {
        let (q, d, tx) = (queue.clone(), done_steps.clone(), tx.clone());
        handles.push(std::thread::spawn(move || {
            while let Some((p, s)) = q.lock().ok().and_then(|mut q| q.pop_front()) {
                let last = Arc::new(AtomicU64::new(0));
                let (d2, last2) = (d.clone(), last.clone());
                let plan = railcosim_launch::Plan {
                    on_progress: Some(railcosim_launch::OnProgress(Arc::new(move |step, _| {
                        if step % 256 == 0 {
                            let before = last2.swap(step, Ordering::Relaxed);
                            d2.fetch_add(step - before, Ordering::Relaxed);
                        }
                    }))),
                    ..railcosim_launch::Plan::in_process(s.clone())
                };
                let r = railcosim_launch::supervise(&plan);
                d.fetch_add(
                    s.run_steps().saturating_sub(last.load(Ordering::Relaxed)),
                    Ordering::Relaxed,
                );
                let r = r.map(|o| o.summary).map_err(|e| e.to_string());
                if tx.send((p, r)).is_err() {
                    break;
                }
            }
        }));
    }
    drop(tx);
    let own;
    let bar = match shared_bar {
        Some(b) => b,
        None => {
            own = crate::progress_bar(
                total,
                quiet,
                "{spinner} [{elapsed_precise}] {bar:40} {msg} ({eta} left)",
            );
            &own
        }
    };
    // A shared bar started elsewhere: this sweep's steps go on top of it.
    let start = if shared_bar.is_some() {
        bar.position()
    } else {
        0
    };
    let mut finished = 0usize;
    let mut failed = 0usize;
    bar.set_message(format!("0/{n} runs"));
    loop {
        match rx.recv_timeout(Duration::from_millis(250)) {
            Ok((p, r)) => {
                finished += 1;
                if r.is_err() {
                    failed += 1;
                }
                row(&p, r)?;
                bar.set_message(format!("{finished}/{n} runs"));
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        bar.set_position(start + done_steps.load(Ordering::Relaxed).min(total));
    }
    if shared_bar.is_none() {
        bar.finish_and_clear();
    }
    for h in handles {
        let _ = h.join();
    }
    Ok(failed)
}

/// What a finished sweep holds.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepOutcome {
    pub runs: usize,
    pub failed: usize,
    /// Runs already in the file when the sweep started (resumed).
    pub kept: usize,
}

/// Finished crossings by their whole scenario (its TOML text, see
/// [`memo_key`]: equality, not a hash): a crossing is deterministic, so a
/// point whose scenario is here takes the indicators found for it (the
/// [`COLUMNS`] cells, its wall time included) instead of running again. A
/// study shares one across its sweeps, whose curves meet (type 1 on class 5
/// is in fig7, fig10 and fig12; β_D = 1, β_S = 1, ξ_B = 1 and γ_sup = 0 are
/// points of it), and across its seeds where the seed is not used.
pub type Memo = std::collections::BTreeMap<String, Vec<String>>;

/// What a crossing depends on, as text: the whole scenario, but with the
/// seed of the random phases cleared where no profile is drawn (a smooth
/// track), so that the seeds of a smooth curve are one crossing.
pub fn memo_key(s: &Scenario) -> String {
    if s.track.irregularity.psd_a().is_some() {
        return s.to_toml_string();
    }
    let mut seedless = s.clone();
    seedless.track.seed = 0;
    seedless.to_toml_string()
}

/// Run (or resume) the sweep `a` into the CSV file `out`.
pub fn run(a: &SweepSpec, out: &str) -> Result<SweepOutcome, StudyError> {
    run_with_memo(a, out, &mut Memo::new())
}

/// [`run`], taking what it can from `memo` and adding every crossing it
/// holds when it ends to it. Points of one crossing (the same
/// [`memo_key`]) run once.
pub fn run_with_memo(
    a: &SweepSpec,
    out: &str,
    memo: &mut Memo,
) -> Result<SweepOutcome, StudyError> {
    run_plan_with_memo(a, plan(a)?, out, memo)
}

/// [`run_with_memo`] of a sweep already planned (`plan` = [`plan`]`(a)`).
pub fn run_plan_with_memo(
    a: &SweepSpec,
    plan: Plan,
    out: &str,
    memo: &mut Memo,
) -> Result<SweepOutcome, StudyError> {
    let scenarios: std::collections::BTreeMap<usize, String> = plan
        .points
        .iter()
        .map(|(p, s)| (p.index, memo_key(s)))
        .collect();
    // Resume: rows already in the file (of the same sweep) are not run again.
    let mut table = Table {
        header: plan.header.clone(),
        rows: Default::default(),
    };
    if let Ok(text) = std::fs::read_to_string(out) {
        let t = Table::parse(out, &text)?;
        if !t.header.is_empty() && t.header != plan.header {
            return Err(StudyError::Input(format!(
                "{out} holds another sweep (its columns differ); choose another --out"
            )));
        }
        table.rows = t.rows;
    }
    let naxes = plan.header.len() - 1 - COLUMNS.len();
    let status_col = plan
        .header
        .iter()
        .position(|h| h == "status")
        .expect("status");
    let row_of = |p: &Point, cells: &[String]| {
        let mut row = vec![p.index.to_string()];
        row.extend(p.labels.iter().cloned());
        row.extend(cells.iter().cloned());
        row
    };
    let mut todo = Vec::new();
    // Points waiting for a crossing another point of this sweep runs.
    let mut waiting: std::collections::BTreeMap<&str, Vec<Point>> = Default::default();
    let (mut kept, mut shared, mut kept_steps) = (0, 0, 0);
    for (p, s) in plan.points {
        let key = scenarios[&p.index].as_str();
        match table.rows.get(&p.index) {
            Some(r) if r[1..=naxes] == p.labels[..] && r[status_col] == "ok" => {
                kept += 1;
                kept_steps += s.run_steps();
            }
            Some(r) if r[1..=naxes] != p.labels[..] => {
                return Err(StudyError::Input(format!(
                "{out}: run {} has other values ({}) than this sweep's ({}); choose another --out",
                p.index,
                r[1..=naxes].join(","),
                p.labels.join(",")
            )))
            }
            _ => match memo.get(key) {
                Some(cells) => {
                    table.rows.insert(p.index, row_of(&p, cells));
                    shared += 1;
                    kept_steps += s.run_steps();
                }
                None => match waiting.get_mut(key) {
                    Some(w) => {
                        w.push(p);
                        kept_steps += s.run_steps();
                    }
                    None => {
                        waiting.insert(key, Vec::new());
                        todo.push((p, s));
                    }
                },
            },
        }
    }
    if let Some(bar) = &a.progress {
        bar.inc(kept_steps);
    }
    // Rewrite what is kept (drops cut-off and failed rows), then append.
    table.rows.retain(|_, r| r[status_col] == "ok");
    if let Some(d) = Path::new(out).parent() {
        if !d.as_os_str().is_empty() {
            std::fs::create_dir_all(d).map_err(|e| io(d.display(), e))?;
        }
    }
    std::fs::write(out, table.to_csv()).map_err(|e| io(out, e))?;
    if kept > 0 {
        eprintln!("sweep: {kept} runs already in {out}; {} to go", todo.len());
    }
    if shared > 0 {
        eprintln!(
            "sweep: {shared} runs of {out} are crossings an earlier sweep ran (the same scenario)"
        );
    }
    let file = std::fs::OpenOptions::new()
        .append(true)
        .open(out)
        .map_err(|e| io(out, e))?;
    let mut csv = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(file);
    let width = COLUMNS.len();
    let jobs = a.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let failed = execute(todo, jobs, a.quiet, a.progress.as_ref(), |p, r| {
        let cells = match r {
            Ok(s) => cells(&s),
            Err(e) => {
                eprintln!(
                    "sweep: run {} ({}) failed: {e}",
                    p.index,
                    p.labels.join(", ")
                );
                let mut c = vec![String::new(); width - 2];
                c.push("failed".into());
                c.push(String::new());
                c
            }
        };
        // This point's row and those of the points that wait for its
        // crossing; each reaches the file as its run ends: a stopped sweep
        // resumes.
        let same = waiting
            .get_mut(scenarios[&p.index].as_str())
            .map(std::mem::take)
            .unwrap_or_default();
        for q in std::iter::once(p).chain(same.iter()) {
            let row = row_of(q, &cells);
            csv.write_record(&row).map_err(|e| io(out, e))?;
            table.rows.insert(q.index, row);
        }
        csv.flush().map_err(|e| io(out, e))?;
        Ok(())
    })?;
    drop(csv);
    // The final file in grid order, the same whatever order the runs ended in.
    std::fs::write(out, table.to_csv()).map_err(|e| io(out, e))?;
    for (i, r) in &table.rows {
        if let Some(key) = scenarios.get(i).filter(|_| r[status_col] == "ok") {
            memo.entry(key.clone())
                .or_insert_with(|| r[1 + naxes..].to_vec());
        }
    }
    Ok(SweepOutcome {
        runs: table.rows.len(),
        failed,
        kept,
    })
}

/// Join the CSV files of a sharded sweep into `out`; returns the runs.
pub fn merge(files: &[String], out: &str) -> Result<usize, StudyError> {
    if files.is_empty() {
        return Err(StudyError::Input("sweep merge: no files".into()));
    }
    let mut t = Table::default();
    for f in files {
        let text =
            std::fs::read_to_string(f).map_err(|e| StudyError::Input(format!("{f}: {e}")))?;
        let part = Table::parse(f, &text)?;
        t.merge(part, f)?;
    }
    std::fs::write(out, t.to_csv()).map_err(|e| io(out, e))?;
    Ok(t.rows.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_crossing_another_sweep_ran_is_taken_from_the_memo_not_run_again() {
        let dir = std::env::temp_dir().join(format!("railcosim-memo-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let out = dir.join("part.csv").to_string_lossy().into_owned();
        let spec = SweepSpec {
            vary: vec!["speed_kmh=100,200".into()],
            quiet: true,
            ..Default::default()
        };
        // Both points known (their whole scenario), with marked cells: a
        // run would have written its own indicators instead.
        let mut memo = Memo::new();
        for (p, s) in plan(&spec).unwrap().points {
            let mut cells = vec![format!("{}e0", p.index + 7); COLUMNS.len()];
            cells[COLUMNS.iter().position(|c| *c == "status").unwrap()] = "ok".into();
            memo.insert(s.to_toml_string(), cells);
        }
        let done = run_with_memo(&spec, &out, &mut memo).unwrap();
        assert_eq!((done.runs, done.failed, done.kept), (2, 0, 0));
        let text = std::fs::read_to_string(&out).unwrap();
        let t = Table::parse(&out, &text).unwrap();
        assert_eq!(t.rows[&0][..3], ["0", "100", "7e0"]);
        assert_eq!(t.rows[&1][..3], ["1", "200", "8e0"]);
        // A scenario that differs in any field is another crossing.
        let other = SweepSpec {
            overrides: vec!["run.speed_kmh=150".into()],
            vary: vec!["track.seed=1,2".into()],
            ..spec.clone()
        };
        let points = plan(&other).unwrap().points;
        assert!(points
            .iter()
            .all(|(_, s)| !memo.contains_key(&s.to_toml_string())));
        let _ = std::fs::remove_dir_all(&dir);
    }
}

//! The paper's studies (`railcosim study NAME|all`): the seed's figures (Kargarnovin et al. 2005,
//! Figs 2-21), each as CSV + PNG + SVG with the paper's axes and limit
//! lines, and the checks of its conclusions computed from the runs
//! (DIR/conclusions.json). Parameter studies are sweeps written to
//! DIR/<study>.csv as they run, so a stopped study resumes where it was.

mod convergence;
mod figures;
use figures::{draw_sweep, fig2, fig3};

use crate::grid::{Table, ALIASES};
use crate::plot::{self, Band, Chart, Dash, Limit, Series, Style, PALETTE};
use crate::seeds::{Conclusion, SEED_COLUMN};
use crate::sweep::SweepSpec;
use crate::{io, write_csv, StudyError};
use plotters::style::RGBColor;
use railcosim_scenario::{Scenario, TrackClass};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Which study, from which base scenario, where to.
#[derive(Debug, Clone, Default)]
pub struct StudySpec {
    /// fig2, fig3, fig5, fig7 … fig21, dominant, or all.
    pub name: String,
    pub scenario_file: Option<String>,
    /// Overrides of the base scenario (with `quick`, the caller has made it
    /// one car on a short run).
    pub overrides: Vec<String>,
    /// Where the CSV, PNG, SVG and conclusions.json go.
    pub out: String,
    /// Speed resolution of the speed studies (km/h).
    pub speed_step_kmh: f64,
    /// Reduced grids (few points).
    pub quick: bool,
    /// Only these curves of the study (values of its curve axis).
    pub curves: Vec<String>,
    pub jobs: Option<usize>,
    pub quiet: bool,
    /// Irregularity profiles per point: seeds s₀ … s₀+N−1 with s₀ the base
    /// scenario's `track.seed` (0 is taken as 1).
    pub seeds: usize,
}

/// What a study made, and the paper's conclusions judged over its seeds.
#[derive(Debug, Clone)]
pub struct StudyOutcome {
    pub made: Vec<String>,
    pub checks: Vec<Conclusion>,
}

type StudyArgs = StudySpec;

/// A parameter study: the sweep, and the figures drawn from it.
struct Sweep {
    id: &'static str,
    figures: &'static [Figure],
    /// The curve axis (first) and the x axis (second) as --vary specs.
    curves: String,
    x: String,
    x_label: &'static str,
    /// Legend of a curve, `{}` = its value.
    legend: &'static str,
    /// Overrides common to the study.
    fixed: Vec<String>,
}

/// One figure of a sweep: a summary column against the sweep's x.
struct Figure {
    id: &'static str,
    /// The sweep column plotted (a summary name).
    y: &'static str,
    label: &'static str,
    title: &'static str,
    log_y: bool,
}

const fn fig(
    id: &'static str,
    y: &'static str,
    label: &'static str,
    title: &'static str,
) -> Figure {
    Figure {
        id,
        y,
        label,
        title,
        log_y: false,
    }
}

const ACC: &str = "max_acc_ms2";
const WZ: &str = "sperling_wz";
const WB: &str = "en12299_wb_rms_ms2";
const CC: &str = "en12299_cc_z_ms2";
const WK: &str = "iso2631_wk_rms_ms2";
const VDV: &str = "iso2631_vdv_ms175";
const DECK: &str = "bridge_deck_acc_en1990_ms2";
const ACC_LABEL: &str = "maximum car-body acceleration (m/s²)";

/// Fig. 7 on a log axis: the smooth track's curve sits near zero.
const FIG7: Figure = Figure {
    log_y: true,
    ..fig(
        "fig7",
        ACC,
        ACC_LABEL,
        "Fig. 7: maximum acceleration vs speed, suspension type 1",
    )
};

/// The speed curves of Figs 7-8 by the standards' indicators.
const SPEED_FIGURES: &[Figure] = &[
    FIG7,
    fig(
        "fig8",
        WZ,
        "Sperling W_z",
        "Fig. 8: comfort index vs speed, suspension type 1",
    ),
    fig(
        "fig7-wb",
        WB,
        "Wb-weighted r.m.s. acceleration (m/s²)",
        "EN 12299: Wb-weighted r.m.s. vs speed, suspension type 1",
    ),
    fig(
        "fig7-cc",
        CC,
        "C_Cz (m/s²)",
        "EN 12299: continuous comfort C_Cz vs speed, suspension type 1",
    ),
    fig(
        "fig7-wk",
        WK,
        "Wk-weighted r.m.s. acceleration (m/s²)",
        "ISO 2631-1: Wk-weighted r.m.s. vs speed, suspension type 1",
    ),
    fig(
        "fig7-vdv",
        VDV,
        "VDV (m/s^1.75)",
        "ISO 2631-1: vibration dose value vs speed, suspension type 1",
    ),
    fig(
        "fig7-deck",
        DECK,
        "deck acceleration, EN 1990 cut-off (m/s²)",
        "EN 1990 A2: bridge deck acceleration vs speed",
    ),
];

fn speeds(a: &StudyArgs) -> String {
    if a.quick {
        "speed_kmh=100,200,300".into()
    } else {
        let st = a.speed_step_kmh;
        format!("speed_kmh={st}:400:{st}")
    }
}

fn sweeps(a: &StudyArgs) -> Vec<Sweep> {
    let q = a.quick;
    let pick = |quick: &str, full: &str| {
        if q {
            quick.to_string()
        } else {
            full.to_string()
        }
    };
    vec![
        Sweep {
            id: "speed-type1",
            legend: "{} track",
            figures: SPEED_FIGURES,
            curves: pick(
                "track=smooth/linear,5/linear,5/nonlinear",
                "track=smooth/linear,4/linear,5/linear,6/linear,smooth/nonlinear,4/nonlinear,5/nonlinear,6/nonlinear",
            ),
            x: speeds(a),
            x_label: "train speed (km/h)",
            fixed: vec!["train.suspension=1".into()],
        },
        Sweep {
            id: "passing",
            legend: "{}",
            figures: const { &[fig("fig9", WZ, "Sperling W_z", "Fig. 9: bridge-passing (no track) vs sleeper-passing (rigid bridge), smooth")] },
            curves: "case=bridge-passing,sleeper-passing".into(),
            x: pick("speed_kmh=200,300", "speed_kmh=100,200,300"),
            x_label: "train speed (km/h)",
            fixed: vec!["track.irregularity=smooth".into()],
        },
        Sweep {
            id: "type2",
            legend: "suspension type {}",
            figures: const { &[
                fig("fig10", ACC, ACC_LABEL, "Fig. 10: rubber secondary suspension (type 2) vs equivalent linear (type 1)"),
                fig("fig11", WZ, "Sperling W_z", "Fig. 11: rubber secondary suspension (type 2) vs equivalent linear (type 1)"),
            ] },
            curves: pick("suspension=1,2", "suspension=1,2"),
            x: speeds(a),
            x_label: "train speed (km/h)",
            fixed: vec![],
        },
        Sweep {
            id: "type3",
            legend: "suspension type {}",
            figures: const { &[
                fig("fig12", ACC, ACC_LABEL, "Fig. 12: rubber primary suspension (type 3) vs equivalent linear (type 1)"),
                fig("fig13", WZ, "Sperling W_z", "Fig. 13: rubber primary suspension (type 3) vs equivalent linear (type 1)"),
            ] },
            curves: "suspension=1,3".into(),
            x: speeds(a),
            x_label: "train speed (km/h)",
            fixed: vec![],
        },
        Sweep {
            id: "damping",
            legend: "{} km/h",
            figures: const { &[
                fig("fig14", ACC, ACC_LABEL, "Fig. 14: secondary damping ratio β_D"),
                fig("fig15", WZ, "Sperling W_z", "Fig. 15: secondary damping ratio β_D"),
            ] },
            curves: pick("speed_kmh=200,300", "speed_kmh=100,200,300"),
            x: pick("beta_d=0.25,1,4", "beta_d=0.25,0.5,0.75,1,1.5,2,3,4"),
            x_label: "β_D = c₂/c₂(SKS300)",
            fixed: vec![],
        },
        Sweep {
            id: "stiffness",
            legend: "class {}",
            figures: const { &[
                fig("fig16", ACC, ACC_LABEL, "Fig. 16: secondary stiffness ratio β_S"),
                fig("fig17", WZ, "Sperling W_z", "Fig. 17: secondary stiffness ratio β_S"),
            ] },
            curves: pick("track_class=5", "track_class=4,5,6"),
            x: pick("beta_s=0.5,1,2,4", "beta_s=0.25,0.5,1,2,3,4,6,8"),
            x_label: "β_S = k₂/k₂(SKS300)",
            fixed: vec![],
        },
        Sweep {
            id: "ballast",
            legend: "class {}",
            figures: const { &[
                fig("fig18", ACC, ACC_LABEL, "Fig. 18: ballast stiffness ratio ξ_B (linear track)"),
                fig("fig19", WZ, "Sperling W_z", "Fig. 19: ballast stiffness ratio ξ_B (linear track)"),
            ] },
            curves: pick("track_class=5", "track_class=4,5,6"),
            x: pick("xi_b=0.25,1,4,8", "xi_b=0.125,0.25,0.5,1,2,4,8"),
            x_label: "ξ_B = K_B/K_B(seed)",
            fixed: vec!["track.model=linear".into()],
        },
        Sweep {
            id: "support",
            legend: "class {}",
            figures: const { &[
                fig("fig20", ACC, ACC_LABEL, "Fig. 20: support flexibility γ_sup"),
                fig("fig21", WZ, "Sperling W_z", "Fig. 21: support flexibility γ_sup"),
            ] },
            curves: pick("track_class=5", "track_class=4,5,6"),
            x: pick("gamma_sup=0,1,2", "gamma_sup=0,0.25,0.5,1,1.5,2,3,4"),
            x_label: "γ_sup = K_ref/K_E-S",
            fixed: vec![],
        },
    ]
}

/// The curve axis' special values: `track=CLASS/MODEL`, `case=…`.
fn expand_curves(spec: &str) -> Result<Vec<(String, Vec<String>)>, StudyError> {
    let (name, list) = spec
        .split_once('=')
        .ok_or_else(|| StudyError::Input(format!("curve spec {spec}")))?;
    let mut out = Vec::new();
    for v in list.split(',') {
        let o: Vec<String> = match name {
            "track" => {
                let (c, m) = v.split_once('/').unwrap_or((v, "linear"));
                vec![
                    format!("track.irregularity={c}"),
                    format!("track.model={m}"),
                ]
            }
            "case" => match v {
                "bridge-passing" => vec!["track.present=false".into()],
                "sleeper-passing" => vec!["bridge.rigid=true".into()],
                _ => return Err(StudyError::Input(format!("case {v}"))),
            },
            _ => {
                let f = ALIASES
                    .iter()
                    .find(|(a, _, _)| *a == name)
                    .map(|(_, f, _)| *f)
                    .unwrap_or(name);
                vec![format!("{f}={v}")]
            }
        };
        out.push((v.to_string(), o));
    }
    Ok(out)
}

/// Run (or resume) one sweep; returns its table.
/// Does study `a` (a figure, `dominant` or `all`) need this sweep?
fn wanted(a: &StudyArgs, sw: &Sweep) -> bool {
    a.name == "all"
        || sw.figures.iter().any(|f| f.id == a.name)
        || (a.name == "dominant" && sw.id == "speed-type1")
}

/// The seed axis of every sweep: `seed=s₀,…,s₀+N−1`.
fn seed_axis(a: &StudyArgs) -> Result<String, StudyError> {
    let s0 = Scenario::load(a.scenario_file.as_deref(), &a.overrides)
        .map_err(|e| StudyError::Input(e.to_string()))?
        .track
        .seed;
    let seeds: Vec<String> = (0..a.seeds.max(1) as u64)
        .map(|i| s0.checked_add(i).map(|s| s.to_string()))
        .collect::<Option<_>>()
        .ok_or_else(|| {
            StudyError::Input(format!("--seeds {} from seed {s0}: past 2^64", a.seeds))
        })?;
    Ok(format!("{SEED_COLUMN}={}", seeds.join(",")))
}

/// The sweeps of a study, one per curve: (curve label, its CSV, the sweep
/// over x and the seeds).
fn parts(
    a: &StudyArgs,
    sw: &Sweep,
    dir: &Path,
) -> Result<Vec<(String, String, SweepSpec)>, StudyError> {
    let seeds = seed_axis(a)?;
    let mut out = Vec::new();
    for (label, overrides) in expand_curves(&sw.curves)? {
        if !a.curves.is_empty() && !a.curves.contains(&label) {
            continue;
        }
        let mut o = a.overrides.clone();
        o.extend(sw.fixed.iter().cloned());
        o.extend(overrides);
        let part = dir.join(format!("{}.{}.csv", sw.id, label.replace('/', "-")));
        let run = SweepSpec {
            scenario_file: a.scenario_file.clone(),
            overrides: o,
            vary: vec![sw.x.clone(), seeds.clone()],
            jobs: a.jobs,
            shard: None,
            quiet: a.quiet,
            progress: None,
        };
        out.push((label, part.to_string_lossy().into_owned(), run));
    }
    Ok(out)
}

/// A curve's sweep, planned: (curve label, its CSV, the sweep, its plan).
type PlannedPart = (String, String, SweepSpec, crate::sweep::Plan);

fn run_sweep(
    parts: Vec<PlannedPart>,
    csv: &Path,
    memo: &mut crate::sweep::Memo,
    bar: &indicatif::ProgressBar,
) -> Result<Table, StudyError> {
    let mut all = Table::default();
    for (label, part_name, mut run, plan) in parts {
        let part = PathBuf::from(&part_name);
        run.progress = Some(bar.clone());
        let done = crate::sweep::run_plan_with_memo(&run, plan, &part_name, memo)?;
        if done.failed > 0 {
            return Err(StudyError::Failed(format!(
                "{} runs of {part_name} failed",
                done.failed
            )));
        }
        let text = std::fs::read_to_string(&part).map_err(|e| io(&part_name, e))?;
        let mut t =
            Table::parse(&part_name, &text).map_err(|e| StudyError::Failed(e.to_string()))?;
        // One table for the study: the curve label becomes the first column.
        t.header.insert(1, "curve".into());
        let mut rows = BTreeMap::new();
        let base = all.rows.len();
        for (i, mut r) in t.rows {
            r.insert(1, label.clone());
            r[0] = (base + i).to_string();
            rows.insert(base + i, r);
        }
        if all.header.is_empty() {
            all.header = t.header;
        }
        all.rows.extend(rows);
    }
    std::fs::write(csv, all.to_csv()).map_err(|e| io(csv.display(), e))?;
    Ok(all)
}

/// Run the study `a.name` (or all), write its figures and conclusions.json.
pub fn study(a: &StudySpec) -> Result<StudyOutcome, StudyError> {
    let dir = PathBuf::from(&a.out);
    std::fs::create_dir_all(&dir).map_err(|e| io(&a.out, e))?;
    let s = Scenario::load(a.scenario_file.as_deref(), &a.overrides)
        .map_err(|e| StudyError::Input(e.to_string()))?;
    let all = a.name == "all";
    let (_, deck_limit) = railcosim_run::deck_cutoff_and_limit(&s);
    let mut made: Vec<String> = Vec::new();
    let mut tables: BTreeMap<&'static str, Table> = BTreeMap::new();
    let known: Vec<&str> = ["fig2", "fig3", "fig5", "dominant", "convergence"]
        .into_iter()
        .chain(
            sweeps(a)
                .iter()
                .flat_map(|sw| sw.figures.iter().map(|f| f.id)),
        )
        .collect();
    if !all && !known.contains(&a.name.as_str()) {
        return Err(StudyError::Input(format!(
            "study `{}`: expected one of {} or all",
            a.name,
            known.join(", ")
        )));
    }
    if all || a.name == "fig2" {
        fig2(&s, &dir)?;
        made.push("fig2".into());
    }
    if all || a.name == "fig3" {
        fig3(&s, &dir)?;
        made.push("fig3".into());
    }
    if all || a.name == "fig5" {
        crate::rubber::write(&s, &dir.join("fig5"))?;
        made.push("fig5 (fig5/)".into());
    }
    if a.name == "convergence" {
        made.extend(convergence::run(a, &dir)?);
        return Ok(StudyOutcome {
            made,
            checks: Vec::new(),
        });
    }
    // Every sweep planned first: one progress bar over all of them and
    // all their seeds.
    let mut planned = Vec::new();
    let mut steps = 0;
    for sw in sweeps(a).into_iter().filter(|sw| wanted(a, sw)) {
        let mut p = Vec::new();
        for (label, part, spec) in parts(a, &sw, &dir)? {
            let plan = crate::sweep::plan(&spec)?;
            steps += plan.points.iter().map(|(_, s)| s.run_steps()).sum::<u64>();
            p.push((label, part, spec, plan));
        }
        planned.push((sw, p));
    }
    let bar = crate::progress_bar(
        steps,
        a.quiet,
        "{spinner} [{elapsed_precise}] {bar:40} {msg} ({eta} left)",
    );
    // Crossings that several sweeps (or seeds of a smooth curve) share run once.
    let mut memo = crate::sweep::Memo::new();
    for (sw, p) in planned {
        let t = run_sweep(p, &dir.join(format!("{}.csv", sw.id)), &mut memo, &bar)?;
        made.extend(draw_sweep(&sw, &t, &dir, deck_limit)?);
        tables.insert(sw.id, t);
    }
    bar.finish_and_clear();
    // Every study's table in DIR counts (studies run one at a time add up).
    for sw in sweeps(a) {
        if tables.contains_key(sw.id) {
            continue;
        }
        let p = dir.join(format!("{}.csv", sw.id));
        if let Ok(text) = std::fs::read_to_string(&p) {
            if let Ok(t) = Table::parse(&p.to_string_lossy(), &text) {
                tables.insert(sw.id, t);
            }
        }
    }
    let checks = judge(&s, &tables);
    let json = serde_json::to_string_pretty(&checks).map_err(|e| io("conclusions", e))?;
    std::fs::write(dir.join("conclusions.json"), json + "\n")
        .map_err(|e| io("conclusions.json", e))?;
    Ok(StudyOutcome { made, checks })
}

/// The conclusions judged in each seed that any table holds (a table
/// without that seed leaves its conclusions unjudged there), then counted.
fn judge(s: &Scenario, tables: &BTreeMap<&'static str, Table>) -> Vec<Conclusion> {
    let split: BTreeMap<&'static str, BTreeMap<u64, Table>> = tables
        .iter()
        .map(|(id, t)| (*id, crate::seeds::by_seed(t)))
        .collect();
    let mut seeds: Vec<u64> = split.values().flat_map(|m| m.keys().copied()).collect();
    seeds.sort_unstable();
    seeds.dedup();
    if seeds.is_empty() {
        // Nothing run: every conclusion "not run", once.
        seeds.push(s.track.seed);
    }
    let per_seed: Vec<(u64, Vec<crate::conclusions::Check>)> = seeds
        .into_iter()
        .map(|seed| {
            let of_seed: BTreeMap<&'static str, Table> = split
                .iter()
                .filter_map(|(id, m)| m.get(&seed).map(|t| (*id, t.clone())))
                .collect();
            (seed, crate::conclusions::evaluate(s, &of_seed))
        })
        .collect();
    crate::seeds::over_seeds(&per_seed)
}

/// What `study --slurm` submitted.
#[derive(Debug, Clone)]
pub struct StudySubmission {
    /// (curve CSV, array job, merge job) of every sweep.
    pub sweeps: Vec<(String, Option<String>, Option<String>)>,
    /// The job that draws the figures once every merge is done.
    pub draw_job: Option<String>,
    pub draw_script: PathBuf,
}

/// The study's sweeps as Slurm job arrays (each curve's sweep in up to
/// `o.tasks` shards), and a job after all of them that runs `draw` (this
/// study's own command line, run where the CSVs are complete: it only draws
/// the figures and checks the conclusions).
pub fn submit_slurm(
    a: &StudySpec,
    o: &crate::slurm::SlurmOptions,
    draw: &[String],
) -> Result<StudySubmission, StudyError> {
    let dir = PathBuf::from(&a.out);
    std::fs::create_dir_all(&dir).map_err(|e| io(&a.out, e))?;
    let mut submitted = Vec::new();
    for sw in sweeps(a).into_iter().filter(|sw| wanted(a, sw)) {
        for (_, part, spec) in parts(a, &sw, &dir)? {
            let points = crate::sweep::plan(&spec)?.points.len();
            let opts = crate::slurm::SlurmOptions {
                tasks: o.tasks.min(points).max(1),
                ..o.clone()
            };
            let p = crate::slurm::submit(&spec, &part, &opts)?;
            submitted.push((p.out, p.array_job, p.merge_job));
        }
    }
    if submitted.is_empty() {
        return Err(StudyError::Input(format!(
            "study `{}` runs no sweep: run it without --slurm",
            a.name
        )));
    }
    let d = std::path::absolute(&dir).map_err(|e| io(&a.out, e))?;
    let quote = |s: &str| format!("'{}'", s.replace('\'', r"'\''"));
    let script = format!(
        "#!/bin/sh\n\
         # railcosim study {name}: the figures and conclusions.json, once every sweep is merged.\n\
         #SBATCH --job-name=railcosim-study\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --output={log}\n\
         {cmd}\n",
        name = a.name,
        log = d.join("study.log").display(),
        cmd = draw.iter().map(|s| quote(s)).collect::<Vec<_>>().join(" "),
    );
    let draw_script = d.join("study-slurm.sh");
    std::fs::write(&draw_script, script).map_err(|e| io(draw_script.display(), e))?;
    let merges: Vec<&str> = submitted.iter().filter_map(|s| s.2.as_deref()).collect();
    let draw_job = if o.dry_run {
        None
    } else {
        Some(crate::slurm::sbatch_after(
            &o.sbatch_args,
            &merges,
            &draw_script,
        )?)
    };
    Ok(StudySubmission {
        sweeps: submitted,
        draw_job,
        draw_script,
    })
}

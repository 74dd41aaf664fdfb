//! The paper's studies (`railcosim study NAME|all`): the seed's figures (Kargarnovin et al. 2005,
//! Figs 2-21), each as CSV + PNG + SVG with the paper's axes and limit
//! lines, and the checks of its conclusions computed from the runs
//! (DIR/conclusions.json). Parameter studies are sweeps written to
//! DIR/<study>.csv as they run, so a stopped study resumes where it was.

use crate::conclusions::Check;
use crate::grid::{Table, ALIASES};
use crate::plot::{self, Chart, Limit, Series};
use crate::sweep::SweepSpec;
use crate::{io, write_csv, StudyError};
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
}

/// What a study made, and the checks of the paper's conclusions.
#[derive(Debug, Clone)]
pub struct StudyOutcome {
    pub made: Vec<String>,
    pub checks: Vec<Check>,
}

type StudyArgs = StudySpec;

/// A parameter study: the sweep, and the figures drawn from it.
struct Sweep {
    id: &'static str,
    /// (figure, y column, y label, title)
    figures: &'static [(&'static str, &'static str, &'static str, &'static str)],
    /// The curve axis (first) and the x axis (second) as --vary specs.
    curves: String,
    x: String,
    x_label: &'static str,
    /// Legend of a curve, `{}` = its value.
    legend: &'static str,
    /// Overrides common to the study.
    fixed: Vec<String>,
}

const ACC: &str = "max_acc_ms2";
const WZ: &str = "sperling_wz";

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
            figures: &[
                ("fig7", ACC, "maximum car-body acceleration (m/s²)", "Fig. 7: maximum acceleration vs speed, suspension type 1"),
                ("fig8", WZ, "Sperling W_z", "Fig. 8: comfort index vs speed, suspension type 1"),
            ],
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
            figures: &[("fig9", WZ, "Sperling W_z", "Fig. 9: bridge-passing (no track) vs sleeper-passing (rigid bridge), smooth")],
            curves: "case=bridge-passing,sleeper-passing".into(),
            x: pick("speed_kmh=200,300", "speed_kmh=100,200,300"),
            x_label: "train speed (km/h)",
            fixed: vec!["track.irregularity=smooth".into()],
        },
        Sweep {
            id: "type2",
            legend: "suspension type {}",
            figures: &[
                ("fig10", ACC, "maximum car-body acceleration (m/s²)", "Fig. 10: rubber secondary suspension (type 2) vs equivalent linear (type 1)"),
                ("fig11", WZ, "Sperling W_z", "Fig. 11: rubber secondary suspension (type 2) vs equivalent linear (type 1)"),
            ],
            curves: pick("suspension=1,2", "suspension=1,2"),
            x: speeds(a),
            x_label: "train speed (km/h)",
            fixed: vec![],
        },
        Sweep {
            id: "type3",
            legend: "suspension type {}",
            figures: &[
                ("fig12", ACC, "maximum car-body acceleration (m/s²)", "Fig. 12: rubber primary suspension (type 3) vs equivalent linear (type 1)"),
                ("fig13", WZ, "Sperling W_z", "Fig. 13: rubber primary suspension (type 3) vs equivalent linear (type 1)"),
            ],
            curves: "suspension=1,3".into(),
            x: speeds(a),
            x_label: "train speed (km/h)",
            fixed: vec![],
        },
        Sweep {
            id: "damping",
            legend: "{} km/h",
            figures: &[
                ("fig14", ACC, "maximum car-body acceleration (m/s²)", "Fig. 14: secondary damping ratio β_D"),
                ("fig15", WZ, "Sperling W_z", "Fig. 15: secondary damping ratio β_D"),
            ],
            curves: pick("speed_kmh=200,300", "speed_kmh=100,200,300"),
            x: pick("beta_d=0.25,1,4", "beta_d=0.25,0.5,0.75,1,1.5,2,3,4"),
            x_label: "β_D = c₂/c₂(SKS300)",
            fixed: vec![],
        },
        Sweep {
            id: "stiffness",
            legend: "class {}",
            figures: &[
                ("fig16", ACC, "maximum car-body acceleration (m/s²)", "Fig. 16: secondary stiffness ratio β_S"),
                ("fig17", WZ, "Sperling W_z", "Fig. 17: secondary stiffness ratio β_S"),
            ],
            curves: pick("track_class=5", "track_class=4,5,6"),
            x: pick("beta_s=0.5,1,2,4", "beta_s=0.25,0.5,1,2,3,4,6,8"),
            x_label: "β_S = k₂/k₂(SKS300)",
            fixed: vec![],
        },
        Sweep {
            id: "ballast",
            legend: "class {}",
            figures: &[
                ("fig18", ACC, "maximum car-body acceleration (m/s²)", "Fig. 18: ballast stiffness ratio ξ_B (linear track)"),
                ("fig19", WZ, "Sperling W_z", "Fig. 19: ballast stiffness ratio ξ_B (linear track)"),
            ],
            curves: pick("track_class=5", "track_class=4,5,6"),
            x: pick("xi_b=0.25,1,4,8", "xi_b=0.125,0.25,0.5,1,2,4,8"),
            x_label: "ξ_B = K_B/K_B(seed)",
            fixed: vec!["track.model=linear".into()],
        },
        Sweep {
            id: "support",
            legend: "class {}",
            figures: &[
                ("fig20", ACC, "maximum car-body acceleration (m/s²)", "Fig. 20: support flexibility γ_sup"),
                ("fig21", WZ, "Sperling W_z", "Fig. 21: support flexibility γ_sup"),
            ],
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
fn run_sweep(a: &StudyArgs, sw: &Sweep, dir: &Path) -> Result<Table, StudyError> {
    let csv = dir.join(format!("{}.csv", sw.id));
    let mut all = Table::default();
    for (label, overrides) in expand_curves(&sw.curves)? {
        if !a.curves.is_empty() && !a.curves.contains(&label) {
            continue;
        }
        let mut o = a.overrides.clone();
        o.extend(sw.fixed.iter().cloned());
        o.extend(overrides);
        let part = dir.join(format!("{}.{}.csv", sw.id, label.replace('/', "-")));
        let part_name = part.to_string_lossy().into_owned();
        let run = SweepSpec {
            scenario_file: a.scenario_file.clone(),
            overrides: o,
            vary: vec![sw.x.clone()],
            jobs: a.jobs,
            shard: None,
            quiet: a.quiet,
        };
        let done = crate::sweep::run(&run, &part_name)?;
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
    std::fs::write(&csv, all.to_csv()).map_err(|e| io(csv.display(), e))?;
    Ok(all)
}

fn limits_for(y: &str) -> Vec<Limit> {
    if y == ACC {
        vec![
            Limit {
                name: "0.05 g (SNCF)".into(),
                y: 0.05 * 9.81,
            },
            Limit {
                name: "1 m/s² (Eurocode)".into(),
                y: 1.0,
            },
        ]
    } else {
        // The Sperling scale of docs/model.md.
        [
            (1.0, "1 just noticeable"),
            (2.0, "2 clearly noticeable"),
            (2.5, "2.5 more pronounced"),
            (3.0, "3 strong, tolerable"),
            (3.5, "3.5 extremely irregular"),
            (4.0, "4 extremely unpleasant"),
        ]
        .iter()
        .map(|(v, n)| Limit {
            name: format!("W_z {n}"),
            y: *v,
        })
        .collect()
    }
}

fn draw_sweep(sw: &Sweep, t: &Table, dir: &Path) -> Result<Vec<String>, StudyError> {
    let mut made = Vec::new();
    for (fig, y, ylabel, title) in sw.figures {
        let c = crate::conclusions::curves(t, y);
        let chart = Chart {
            title,
            x_label: sw.x_label,
            y_label: ylabel,
            series: c
                .into_iter()
                .map(|(name, points)| {
                    // `5/linear` → `class 5, linear`; `smooth/linear` stays.
                    let mut n = name.replace('/', ", ");
                    if sw.id == "speed-type1" && n.starts_with(|c: char| c.is_ascii_digit()) {
                        n = format!("class {n}");
                    }
                    Series {
                        name: sw.legend.replace("{}", &n),
                        points,
                    }
                })
                .collect(),
            limits: limits_for(y),
        };
        plot::write(&dir.join(fig), &chart)?;
        // The figure's own CSV: curve, x, y (a legend with a comma is quoted).
        let x_name = t.header.get(2).cloned().unwrap_or_default();
        let rows = chart.series.iter().flat_map(|s| {
            s.points
                .iter()
                .map(|(x, v)| vec![s.name.clone(), x.to_string(), format!("{v:e}")])
        });
        write_csv(
            &dir.join(format!("{fig}.csv")),
            &["curve", &x_name, y],
            rows,
        )?;
        made.push(fig.to_string());
    }
    Ok(made)
}

/// Fig. 2: S(Ω) of the three classes (seed eq. 22), log-log.
fn fig2(s: &Scenario, dir: &Path) -> Result<(), StudyError> {
    let p = &s.track.psd;
    let (lo, hi) = (
        (2.0 * std::f64::consts::PI / p.max_wavelength_m).log10(),
        (2.0 * std::f64::consts::PI / p.min_wavelength_m).log10(),
    );
    let mut rows = Vec::new();
    let mut series: Vec<Series> = Vec::new();
    for c in [TrackClass::Class4, TrackClass::Class5, TrackClass::Class6] {
        series.push(Series {
            name: format!("class {}", c.label()),
            points: Vec::new(),
        });
    }
    for i in 0..=200 {
        let lw = lo + (hi - lo) * i as f64 / 200.0;
        let w = 10f64.powf(lw);
        let mut row = vec![format!("{w:e}")];
        for (k, c) in [TrackClass::Class4, TrackClass::Class5, TrackClass::Class6]
            .iter()
            .enumerate()
        {
            let v = railcosim_track_bridge::irregularity::psd(c.psd_a().expect("class"), p, w);
            row.push(format!("{v:e}"));
            series[k].points.push((lw, v.log10()));
        }
        rows.push(row);
    }
    write_csv(
        &dir.join("fig2.csv"),
        &[
            "omega_rad_per_m",
            "class4_m2_per_rad_per_m",
            "class5",
            "class6",
        ],
        rows,
    )?;
    plot::write(
        &dir.join("fig2"),
        &Chart {
            title: "Fig. 2: roughness spectrum S(Ω) of the track classes (seed eq. 22)",
            x_label: "log₁₀ Ω (rad/m)",
            y_label: "log₁₀ S (m²/(rad/m))",
            series,
            limits: vec![],
        },
    )
}

/// Fig. 3: a generated profile of each class over 100 m (the scenario's seed).
fn fig3(s: &Scenario, dir: &Path) -> Result<(), StudyError> {
    let p = &s.track.psd;
    let mut series = Vec::new();
    let mut rows = Vec::new();
    let profs: Vec<_> = [TrackClass::Class4, TrackClass::Class5, TrackClass::Class6]
        .iter()
        .map(|c| {
            railcosim_track_bridge::irregularity::Profile::generate(*c, p, s.track.seed, 0.0, 100.0)
        })
        .collect();
    for c in ["4", "5", "6"] {
        series.push(Series {
            name: format!("class {c}"),
            points: Vec::new(),
        });
    }
    for i in 0..=2000 {
        let x = i as f64 * 0.05;
        let mut row = vec![format!("{x}")];
        for (k, pr) in profs.iter().enumerate() {
            let v = pr.at(x) * 1e3;
            row.push(format!("{v:e}"));
            series[k].points.push((x, v));
        }
        rows.push(row);
    }
    write_csv(
        &dir.join("fig3.csv"),
        &["x_m", "class4_mm", "class5_mm", "class6_mm"],
        rows,
    )?;
    plot::write(
        &dir.join("fig3"),
        &Chart {
            title: "Fig. 3: generated vertical irregularity, classes 4, 5, 6",
            x_label: "x (m)",
            y_label: "irregularity (mm)",
            series,
            limits: vec![],
        },
    )
}

/// Run the study `a.name` (or all), write its figures and conclusions.json.
pub fn study(a: &StudySpec) -> Result<StudyOutcome, StudyError> {
    let dir = PathBuf::from(&a.out);
    std::fs::create_dir_all(&dir).map_err(|e| io(&a.out, e))?;
    let s = Scenario::load(a.scenario_file.as_deref(), &a.overrides)
        .map_err(|e| StudyError::Input(e.to_string()))?;
    let all = a.name == "all";
    let mut made: Vec<String> = Vec::new();
    let mut tables: BTreeMap<&'static str, Table> = BTreeMap::new();
    let known: Vec<&str> = ["fig2", "fig3", "fig5", "dominant"]
        .into_iter()
        .chain(
            sweeps(a)
                .iter()
                .flat_map(|sw| sw.figures.iter().map(|f| f.0)),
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
    for sw in sweeps(a) {
        let wanted = all
            || sw.figures.iter().any(|f| f.0 == a.name)
            || (a.name == "dominant" && sw.id == "speed-type1");
        if !wanted {
            continue;
        }
        let t = run_sweep(a, &sw, &dir)?;
        made.extend(draw_sweep(&sw, &t, &dir)?);
        tables.insert(sw.id, t);
    }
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
    let checks = crate::conclusions::evaluate(&s, &tables);
    let json = serde_json::to_string_pretty(&checks).map_err(|e| io("conclusions", e))?;
    std::fs::write(dir.join("conclusions.json"), json + "\n")
        .map_err(|e| io("conclusions.json", e))?;
    Ok(StudyOutcome { made, checks })
}

//! `railcosim assess`: EN 1991-2 §6.4.6's dynamic check of the scenario's
//! bridge over a speed sweep, written as a CSV row per train × speed × mass
//! bound, the envelope and φ'dyn figures, and `assessment.json` with the
//! verdict and every input that decided it. The physics is
//! railcosim-assess'; the co-simulated variants (`--model track|vehicles`)
//! run the scenario's train through the sweep machinery.

use crate::plot::{self, Chart, Dash, Limit, Mark, Series, Style};
use crate::{io, write_csv, StudyError};
use railcosim_assess::en1991::{BridgeType, Deck};
use railcosim_assess::moving::MovingLoadBridge;
use railcosim_assess::sweep::{self, MassBound, Row, Speeds};
use railcosim_assess::trains::{self, AxleTrain};
use railcosim_assess::{AssessError, Damping, Verdict};
use railcosim_scenario::Scenario;
use std::path::Path;

/// What to assess, as the command line gives it.
#[derive(Debug, Clone)]
pub struct AssessSpec {
    pub scenario_file: Option<String>,
    pub overrides: Vec<String>,
    /// `hslm-a`, `hslm-a1`…, `scenario`, train files; comma lists allowed.
    pub trains: Vec<String>,
    pub speeds: Option<String>,
    pub line_speed_kmh: Option<f64>,
    pub deck: String,
    pub bridge_type: String,
    /// A damping ratio overriding Table 6.6.
    pub damping: Option<f64>,
    /// `LOW:HIGH` factors on the deck's mass.
    pub mass_range: String,
    pub model: String,
    pub jobs: Option<usize>,
    pub quiet: bool,
    pub out: String,
}

/// Default mass bounds: ±10 % of the scenario's mass per length (our
/// choice; EN 1991-2 6.4.6.3.2 asks for the lower and upper bound of the
/// deck's mass, e.g. the ballast's density and depth, which a scenario
/// does not give).
pub const DEFAULT_MASS_RANGE: &str = "0.9:1.1";

/// The three ways to carry a train.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Model {
    /// The bare bridge's modes under moving constant loads (the standard's).
    MovingLoads,
    /// Moving forces on the scenario's track on the bridge (co-simulation).
    Track,
    /// The scenario's vehicles on its track on the bridge (co-simulation).
    Vehicles,
}

impl Model {
    fn parse(s: &str) -> Result<Model, StudyError> {
        match s {
            "moving-loads" => Ok(Model::MovingLoads),
            "track" => Ok(Model::Track),
            "vehicles" => Ok(Model::Vehicles),
            _ => Err(StudyError::Input(format!(
                "--model {s}: moving-loads, track or vehicles"
            ))),
        }
    }
}

/// What one train's curves say.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TrainResult {
    pub train: String,
    pub axles: usize,
    pub length_m: f64,
    pub regular_spacing_m: Option<f64>,
    pub peak_deck_acc_ms2: f64,
    pub at_speed_kmh: f64,
    pub mass: String,
    pub max_phi_dyn: f64,
    /// The DER estimate at the peak's speed and its ratio to the peak.
    pub der_at_peak_ms2: f64,
    pub der_over_peak: f64,
    /// v = f0·D/i (km/h) within the sweep, per mass bound: (bound, i, v).
    pub resonance_speeds_kmh: Vec<(String, usize, f64)>,
}

/// One mass bound's bridge as the sweep had it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BoundInfo {
    pub bound: MassBound,
    pub mass_per_length_kg_m: f64,
    pub f0_hz: f64,
    pub f3_hz: f64,
    pub cutoff_hz: f64,
    pub modes_kept: usize,
    pub modes_hz: Vec<f64>,
    pub dt_s: f64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct Outcome {
    pub verdict: Verdict,
    pub model: Model,
    pub damping: Damping,
    pub bridge_type: BridgeType,
    pub speeds: Speeds,
    pub bounds: Vec<BoundInfo>,
    pub trains: Vec<TrainResult>,
    pub runs: usize,
    pub scenario_digest: String,
    pub bridge_length_m: f64,
    /// The scenario's bridge as the sweep took it (nominal mass).
    pub bridge: railcosim_scenario::Bridge,
}

fn input(e: AssessError) -> StudyError {
    match e {
        AssessError::Input(m) => StudyError::Input(m),
        AssessError::Failed(m) => StudyError::Failed(m),
    }
}

/// Train files are read through here: bounded before they are read.
fn read_train_file(path: &str) -> Result<String, String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if meta.len() > trains::MAX_TRAIN_FILE_BYTES as u64 {
        return Err(format!(
            "{} bytes; a train file is at most {}",
            meta.len(),
            trains::MAX_TRAIN_FILE_BYTES
        ));
    }
    std::fs::read_to_string(path).map_err(|e| e.to_string())
}

fn parse_mass_range(text: &str) -> Result<(f64, f64), StudyError> {
    let bad = || StudyError::Input(format!("--mass-range {text}: give LOW:HIGH, e.g. 0.9:1.1"));
    let (a, b) = text.split_once(':').ok_or_else(bad)?;
    let a = a.trim().parse::<f64>().map_err(|_| bad())?;
    let b = b.trim().parse::<f64>().map_err(|_| bad())?;
    Ok((a, b))
}

/// Run the assessment and write its files into `spec.out`.
pub fn run(spec: &AssessSpec) -> Result<Outcome, StudyError> {
    let s = Scenario::load(spec.scenario_file.as_deref(), &spec.overrides)
        .map_err(|e| StudyError::Input(e.to_string()))?;
    let model = Model::parse(&spec.model)?;
    let deck = Deck::parse(&spec.deck).map_err(input)?;
    let bridge_type = BridgeType::parse(&spec.bridge_type).map_err(input)?;
    if s.bridge.rigid {
        return Err(StudyError::Input(
            "bridge.rigid = true: a rigid bridge has no deck acceleration to assess".into(),
        ));
    }
    let speeds = match (&spec.speeds, spec.line_speed_kmh) {
        (Some(t), _) => Speeds::parse(t),
        (None, Some(v)) => Speeds::for_line_speed(v),
        (None, None) => Speeds::for_line_speed(s.run.speed_kmh),
    }
    .map_err(input)?;
    let list = if spec.trains.is_empty() {
        vec!["hslm-a".to_string()]
    } else {
        spec.trains.clone()
    };
    let trains = trains::resolve(&list, &s, read_train_file).map_err(input)?;
    if model != Model::MovingLoads {
        if let Some(t) = trains.iter().find(|t| !t.has_vehicles) {
            return Err(StudyError::Input(format!(
                "--model {}: {} is an axle list; the co-simulation carries the scenario's \
                 train (--trains scenario). Axle lists take --model moving-loads",
                spec.model, t.name
            )));
        }
    }
    let (low, high) = parse_mass_range(&spec.mass_range)?;
    let bounds = railcosim_assess::mass_bounds(low, high).map_err(input)?;
    let damping = railcosim_assess::damping(
        &s.bridge,
        bridge_type,
        model == Model::MovingLoads,
        spec.damping,
    )
    .map_err(input)?;
    let bridges = railcosim_assess::bridges(&s.bridge, &bounds, damping.used).map_err(input)?;
    let jobs = spec.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if jobs == 0 || jobs > 1024 {
        return Err(StudyError::Input(format!("--jobs {jobs}: 1 to 1024")));
    }
    let out = Path::new(&spec.out);
    std::fs::create_dir_all(out).map_err(|e| io(out.display(), e))?;

    let bar = crate::progress_bar(
        1,
        spec.quiet,
        "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} crossings ({eta} left)",
    );
    let values = speeds.values_kmh();
    let mut rows = sweep::sweep(
        &trains,
        &bridges,
        &values,
        speeds.step_kmh,
        jobs,
        &|done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
    )
    .map_err(input)?;
    bar.finish_and_clear();
    if model != Model::MovingLoads {
        rows = cosimulated(spec, &s, model, &damping, &bounds, &values, &rows, jobs)?;
    }
    let verdict = railcosim_assess::verdict(&rows, deck)
        .ok_or_else(|| StudyError::Failed("the sweep gave no rows".into()))?;
    let bounds_info: Vec<BoundInfo> = bridges
        .iter()
        .map(|(m, b)| BoundInfo {
            bound: m.clone(),
            mass_per_length_kg_m: m.factor
                * s.bridge.section.density_kg_m3
                * s.bridge.section.area_m2,
            f0_hz: b.f0_hz(),
            f3_hz: b.f3_hz,
            cutoff_hz: b.cutoff_hz,
            modes_kept: b.freqs_hz.len(),
            modes_hz: b.freqs_hz.clone(),
            dt_s: b.dt_s,
        })
        .collect();
    let results: Vec<TrainResult> = trains
        .iter()
        .map(|t| train_result(t, &rows, &bridges, &speeds))
        .collect();
    let outcome = Outcome {
        verdict,
        model,
        damping,
        bridge_type,
        speeds,
        bounds: bounds_info,
        trains: results,
        runs: rows.len(),
        scenario_digest: s.digest(),
        bridge_length_m: s.bridge.length_m,
        bridge: s.bridge.clone(),
    };
    write_rows(&out.join("assessment.csv"), &rows, model, deck)?;
    figures(out, &trains, &rows, &bridges, &outcome)?;
    let json = serde_json::to_string_pretty(&outcome)
        .map_err(|e| StudyError::Failed(format!("assessment.json: {e}")))?;
    let path = out.join("assessment.json");
    std::fs::write(&path, json + "\n").map_err(|e| io(path.display(), e))?;
    Ok(outcome)
}

/// The speeds v = f0·D/i inside the sweep, for the first mass bound.
fn resonance_speeds(t: &AxleTrain, f0_hz: f64, speeds: &Speeds) -> Vec<(usize, f64)> {
    let Some(d) = t.regular_spacing_m else {
        return vec![];
    };
    (1..=20)
        .map(|i| (i, 3.6 * f0_hz * d / i as f64))
        .filter(|(_, v)| (speeds.from_kmh..=speeds.to_kmh).contains(v))
        .collect()
}

fn train_result(
    t: &AxleTrain,
    rows: &[Row],
    bridges: &[(MassBound, MovingLoadBridge)],
    speeds: &Speeds,
) -> TrainResult {
    let mine: Vec<&Row> = rows.iter().filter(|r| r.train == t.name).collect();
    let peak = mine
        .iter()
        .max_by(|a, b| a.peaks.acc_ms2.total_cmp(&b.peaks.acc_ms2))
        .copied();
    let max_phi = mine
        .iter()
        .map(|r| r.peaks.phi_dyn())
        .fold(f64::NEG_INFINITY, f64::max);
    let (acc, v, mass, der) = peak
        .map(|r| (r.peaks.acc_ms2, r.speed_kmh, r.mass.clone(), r.der_acc_ms2))
        .unwrap_or((0.0, 0.0, String::new(), 0.0));
    TrainResult {
        train: t.name.clone(),
        axles: t.axles.len(),
        length_m: t.length_m(),
        regular_spacing_m: t.regular_spacing_m,
        peak_deck_acc_ms2: acc,
        at_speed_kmh: v,
        mass,
        max_phi_dyn: max_phi,
        der_at_peak_ms2: der,
        der_over_peak: der / acc,
        resonance_speeds_kmh: bridges
            .iter()
            .flat_map(|(m, b)| {
                resonance_speeds(t, b.f0_hz(), speeds)
                    .into_iter()
                    .map(|(i, v)| (m.label.clone(), i, v))
            })
            .collect(),
    }
}

pub const CSV_HEADER: &[&str] = &[
    "train",
    "model",
    "mass_bound",
    "mass_factor",
    "f0_hz",
    "speed_kmh",
    "speed_ms",
    "peak_deck_acc_ms2",
    "peak_deflection_m",
    "static_deflection_m",
    "phi_dyn",
    "der_acc_ms2",
    "resonance_order",
    "resonance_ratio",
    "limit_ms2",
    "within_limit",
];

fn write_rows(path: &Path, rows: &[Row], model: Model, deck: Deck) -> Result<(), StudyError> {
    let model = match model {
        Model::MovingLoads => "moving-loads",
        Model::Track => "track",
        Model::Vehicles => "vehicles",
    };
    let limit = deck.limit_ms2();
    write_csv(
        path,
        CSV_HEADER,
        rows.iter().map(|r| {
            vec![
                r.train.clone(),
                model.to_string(),
                r.mass.clone(),
                format!("{}", r.mass_factor),
                format!("{:e}", r.f0_hz),
                format!("{}", r.speed_kmh),
                format!("{:e}", r.speed_kmh / 3.6),
                format!("{:e}", r.peaks.acc_ms2),
                format!("{:e}", r.peaks.deflection_m),
                format!("{:e}", r.peaks.static_deflection_m),
                format!("{:e}", r.peaks.phi_dyn()),
                format!("{:e}", r.der_acc_ms2),
                r.resonance_order.map(|i| i.to_string()).unwrap_or_default(),
                r.resonance_ratio
                    .map(|x| format!("{x:e}"))
                    .unwrap_or_default(),
                format!("{limit}"),
                (r.peaks.acc_ms2 <= limit).to_string(),
            ]
        }),
    )
}

/// Per train, the curve's worst mass bound at each speed.
fn envelope(rows: &[Row], train: &str, value: impl Fn(&Row) -> f64) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = Vec::new();
    let mut mine: Vec<&Row> = rows.iter().filter(|r| r.train == train).collect();
    mine.sort_by(|a, b| a.speed_kmh.total_cmp(&b.speed_kmh));
    for r in mine {
        match pts.last_mut() {
            Some(last) if last.0 == r.speed_kmh => last.1 = last.1.max(value(r)),
            _ => pts.push((r.speed_kmh, value(r))),
        }
    }
    pts
}

fn style(i: usize, dash: Dash) -> Style {
    Style {
        color: plot::PALETTE[(i + 1) % plot::PALETTE.len()],
        dash: if i + 1 >= plot::PALETTE.len() && dash == Dash::Solid {
            Dash::Dashed
        } else {
            dash
        },
    }
}

fn figures(
    out: &Path,
    trains: &[AxleTrain],
    rows: &[Row],
    bridges: &[(MassBound, MovingLoadBridge)],
    o: &Outcome,
) -> Result<(), StudyError> {
    let mut series = Vec::new();
    let mut marks = Vec::new();
    for (i, t) in trains.iter().enumerate() {
        series.push(
            Series::new(t.name.clone(), envelope(rows, &t.name, |r| r.peaks.acc_ms2))
                .styled(style(i, Dash::Solid)),
        );
        // Each mass bound's f0: a resonance lies between its ticks.
        for (_, b) in bridges {
            for (_, v) in resonance_speeds(t, b.f0_hz(), &o.speeds) {
                marks.push(Mark {
                    x: v,
                    color: style(i, Dash::Solid).color,
                });
            }
        }
    }
    for (i, t) in trains.iter().enumerate() {
        series.push(
            Series::new(
                format!("{} DER", t.name),
                envelope(rows, &t.name, |r| r.der_acc_ms2),
            )
            .styled(Style {
                dash: Dash::Dotted,
                ..style(i, Dash::Solid)
            }),
        );
    }
    let title = format!(
        "Peak deck acceleration, {} m span, ζ = {:.2} % ({}); ticks: v = f0·D/i",
        o.bridge_length_m,
        100.0 * o.damping.used,
        match o.model {
            Model::MovingLoads => "moving loads",
            Model::Track => "moving forces on the track",
            Model::Vehicles => "vehicles on the track",
        }
    );
    plot::write(
        &out.join("envelope"),
        &Chart {
            title: &title,
            x_label: "speed (km/h)",
            y_label: "peak deck acceleration (m/s²), worst mass bound",
            series,
            limits: vec![Limit {
                name: format!("EN 1990 limit {} m/s²", o.verdict.limit_ms2),
                y: o.verdict.limit_ms2,
            }],
            marks,
            ..Default::default()
        },
    )?;
    let series = trains
        .iter()
        .enumerate()
        .map(|(i, t)| {
            Series::new(
                t.name.clone(),
                envelope(rows, &t.name, |r| r.peaks.phi_dyn()),
            )
            .styled(style(i, Dash::Solid))
        })
        .collect();
    plot::write(
        &out.join("phi-dyn"),
        &Chart {
            title: "Dynamic enhancement of deflection φ'dyn = y_dyn/y_stat − 1",
            x_label: "speed (km/h)",
            y_label: "φ'dyn (-), worst mass bound",
            series,
            ..Default::default()
        },
    )
}

/// The scenario's train through the co-simulation at every speed and mass
/// bound: `rows` (its moving-load rows) give the static deflection and the
/// DER estimate, the runs the peaks.
#[allow(clippy::too_many_arguments)]
fn cosimulated(
    spec: &AssessSpec,
    s: &Scenario,
    model: Model,
    damping: &Damping,
    bounds: &[MassBound],
    speeds_kmh: &[f64],
    rows: &[Row],
    jobs: usize,
) -> Result<Vec<Row>, StudyError> {
    use railcosim_scenario::VehicleKind;
    let vehicle = match (model, s.train.model) {
        (Model::Track, _) => VehicleKind::MovingForce,
        (_, VehicleKind::MovingForce) => VehicleKind::Sks300,
        (_, m) => m,
    };
    let mut points = Vec::new();
    let mut keep = Vec::new();
    for m in bounds {
        for &v in speeds_kmh {
            let o = vec![
                format!("train.model=\"{vehicle}\""),
                format!("run.speed_kmh={v}"),
                format!("bridge.damping_ratio={}", damping.used),
                format!(
                    "bridge.section.density_kg_m3={}",
                    s.bridge.section.density_kg_m3 * m.factor
                ),
                "track.irregularity=\"smooth\"".to_string(),
            ];
            let mut all = spec.overrides.clone();
            all.extend(o);
            let sc = Scenario::load(spec.scenario_file.as_deref(), &all).map_err(|e| {
                StudyError::Input(format!("{} mass bound at {v} km/h: {e}", m.label))
            })?;
            let p = crate::grid::Point {
                index: points.len(),
                labels: vec![m.label.clone(), format!("{v}")],
                overrides: all,
            };
            let base = rows
                .iter()
                .find(|r| r.mass == m.label && r.speed_kmh == v)
                .cloned()
                .ok_or_else(|| StudyError::Failed(format!("no moving-load row at {v} km/h")))?;
            keep.push(base);
            points.push((p, sc));
        }
    }
    let mut out: Vec<Option<Row>> = vec![None; keep.len()];
    let mut failures = Vec::new();
    crate::sweep::execute(points, jobs, spec.quiet, None, |p, r| {
        let mut row = keep[p.index].clone();
        match r {
            Ok(sum) => {
                row.peaks.acc_ms2 = sum.bridge_deck_acc_en1990_ms2;
                row.peaks.deflection_m = sum.bridge_midspan_max_deflection_m;
                out[p.index] = Some(row);
            }
            Err(e) => failures.push(format!("{}: {e}", p.labels.join(" at "))),
        }
        Ok(())
    })?;
    if !failures.is_empty() {
        return Err(StudyError::Failed(format!(
            "{} crossing(s) failed: {}",
            failures.len(),
            failures.join("; ")
        )));
    }
    Ok(out.into_iter().flatten().collect())
}

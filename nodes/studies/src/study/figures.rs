//! The studies' figures: limit lines and bands per indicator, curve styles,
//! a sweep's figure, and the seed's two figures drawn from one run (Figs 2, 3).

use super::*;

/// What a figure's y axis is measured against: limits drawn as labelled
/// lines, bands shaded and named at the edge. `deck_limit_ms2` is EN 1990's
/// for the scenario's track form.
pub(super) fn references(y: &str, deck_limit_ms2: f64) -> (Vec<Limit>, Vec<Band>) {
    let limit = |name: &str, y: f64| Limit {
        name: name.into(),
        y,
    };
    let band = |name: &str, from: f64, to: f64, color: RGBColor| Band {
        name: name.into(),
        from,
        to,
        color,
    };
    let (good, fair, poor, bad) = (
        RGBColor(0, 158, 115),
        RGBColor(240, 228, 66),
        RGBColor(230, 159, 0),
        RGBColor(213, 94, 0),
    );
    match y {
        // The paper's two limits, and EN 1990 A2.4.4.3's levels of comfort
        // (Table A2.9, b_v) as bands.
        ACC => (
            vec![
                limit("0.05 g (SNCF)", 0.05 * 9.81),
                limit("1 m/s² (Eurocode)", 1.0),
            ],
            vec![
                band("EN 1990 very good", 0.0, 1.0, good),
                band("EN 1990 good", 1.0, 1.3, fair),
                band("EN 1990 acceptable", 1.3, 2.0, poor),
                band("beyond EN 1990", 2.0, f64::INFINITY, bad),
            ],
        ),
        // Sperling's scale (docs/model.md, the seed's Table 7): each level
        // names the band above it.
        WZ => {
            let levels = [
                (0.0, "below 1: not noticeable", RGBColor(0, 114, 178)),
                (1.0, "1 just noticeable", good),
                (2.0, "2 clearly noticeable", RGBColor(86, 180, 233)),
                (2.5, "2.5 more pronounced", fair),
                (3.0, "3 strong, tolerable", poor),
                (3.25, "3.25 very irregular", RGBColor(204, 121, 167)),
                (3.5, "3.5 extremely irregular", bad),
                (4.0, "4 extremely unpleasant", RGBColor(150, 40, 40)),
            ];
            let bands = levels
                .iter()
                .enumerate()
                .map(|(i, (from, name, color))| {
                    let to = levels.get(i + 1).map(|l| l.0).unwrap_or(f64::INFINITY);
                    band(name, *from, to, *color)
                })
                .collect();
            (vec![], bands)
        }
        // ISO 2631-1 Annex C: the lower edges of its (overlapping) comfort ranges.
        WK => (
            vec![
                limit("0.315 a little uncomfortable", 0.315),
                limit("0.5 fairly uncomfortable", 0.5),
                limit("0.8 uncomfortable", 0.8),
                limit("1.25 very uncomfortable", 1.25),
            ],
            vec![],
        ),
        DECK => (
            vec![limit(
                &format!("EN 1990 A2.4.4.2.1: {deck_limit_ms2} m/s²"),
                deck_limit_ms2,
            )],
            vec![],
        ),
        _ => (vec![], vec![]),
    }
}

/// A curve's look: colour by track class (or suspension, or speed), line
/// style by track model (or suspension), the same class in the same colour
/// in every figure.
pub(super) fn curve_style(study: &str, label: &str) -> Style {
    let class = |c: &str| match c {
        "smooth" => PALETTE[0],
        "4" => PALETTE[1],
        "5" => PALETTE[2],
        "6" => PALETTE[3],
        _ => PALETTE[7],
    };
    let (color, dash) = match study {
        "speed-type1" => {
            let (c, m) = label.split_once('/').unwrap_or((label, "linear"));
            let dash = if m == "nonlinear" {
                Dash::Dashed
            } else {
                Dash::Solid
            };
            (class(c), dash)
        }
        "type2" | "type3" => match label {
            "1" => (PALETTE[0], Dash::Solid),
            "2" => (PALETTE[1], Dash::Dashed),
            _ => (PALETTE[2], Dash::Dashed),
        },
        "damping" => match label {
            "100" => (PALETTE[6], Dash::Solid),
            "200" => (PALETTE[2], Dash::Solid),
            _ => (PALETTE[1], Dash::Solid),
        },
        "passing" => match label {
            "bridge-passing" => (PALETTE[2], Dash::Solid),
            _ => (PALETTE[1], Dash::Dashed),
        },
        _ => (class(label), Dash::Solid),
    };
    Style { color, dash }
}

/// A sweep's figures: each curve its median over the seeds, the 5-95 %
/// band shaded about it where there are several; the figure's CSV gives
/// median, band and samples per point.
pub(super) fn draw_sweep(
    sw: &Sweep,
    t: &Table,
    dir: &Path,
    deck_limit_ms2: f64,
) -> Result<Vec<String>, StudyError> {
    let mut made = Vec::new();
    for f in sw.figures {
        let c = crate::seeds::spread_curves(t, f.y);
        if c.is_empty() {
            // An older table without this column (a resumed study).
            continue;
        }
        let samples = c
            .values()
            .flat_map(|v| v.iter().map(|p| p.1.n))
            .max()
            .unwrap_or(0);
        let title = if samples > 1 {
            format!("{} (median, 5-95 % of {samples} seeds)", f.title)
        } else {
            f.title.to_string()
        };
        let (limits, bands) = references(f.y, deck_limit_ms2);
        let mut rows = Vec::new();
        let mut series = Vec::new();
        for (name, points) in c {
            let style = curve_style(sw.id, &name);
            // `5/linear` → `class 5, linear`; `smooth/linear` stays.
            let mut n = name.replace('/', ", ");
            if sw.id == "speed-type1" && n.starts_with(|c: char| c.is_ascii_digit()) {
                n = format!("class {n}");
            }
            let legend = sw.legend.replace("{}", &n);
            for (x, p) in &points {
                rows.push(vec![
                    legend.clone(),
                    x.to_string(),
                    format!("{:e}", p.median),
                    format!("{:e}", p.p05),
                    format!("{:e}", p.p95),
                    p.n.to_string(),
                ]);
            }
            let band = points.iter().map(|(x, p)| (*x, p.p05, p.p95)).collect();
            let median = points.iter().map(|(x, p)| (*x, p.median)).collect();
            series.push(Series::new(legend, median).styled(style).with_band(band));
        }
        let chart = Chart {
            title: &title,
            x_label: sw.x_label,
            y_label: f.label,
            series,
            limits,
            bands,
            log_y: f.log_y,
            marks: vec![],
        };
        plot::write(&dir.join(f.id), &chart)?;
        // The figure's own CSV (a legend with a comma is quoted).
        let x_name = t.header.get(2).cloned().unwrap_or_default();
        let (p05, p95) = (format!("{}_p05", f.y), format!("{}_p95", f.y));
        write_csv(
            &dir.join(format!("{}.csv", f.id)),
            &["curve", &x_name, f.y, &p05, &p95, "samples"],
            rows,
        )?;
        made.push(f.id.to_string());
    }
    Ok(made)
}

/// Fig. 2: S(Ω) of the three classes (seed eq. 22), log-log.
pub(super) fn fig2(s: &Scenario, dir: &Path) -> Result<(), StudyError> {
    let p = &s.track.psd;
    let (lo, hi) = (
        (2.0 * std::f64::consts::PI / p.max_wavelength_m).log10(),
        (2.0 * std::f64::consts::PI / p.min_wavelength_m).log10(),
    );
    let mut rows = Vec::new();
    let mut series: Vec<Series> = Vec::new();
    for c in [TrackClass::Class4, TrackClass::Class5, TrackClass::Class6] {
        series.push(Series::new(format!("class {}", c.label()), Vec::new()));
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
            ..Default::default()
        },
    )
}

/// Fig. 3: a generated profile of each class over 100 m (the scenario's seed).
pub(super) fn fig3(s: &Scenario, dir: &Path) -> Result<(), StudyError> {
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
        series.push(Series::new(format!("class {c}"), Vec::new()));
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
            ..Default::default()
        },
    )
}

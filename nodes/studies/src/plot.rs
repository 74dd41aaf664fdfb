//! Line charts as PNG and SVG (plotters), with an embedded font so that a
//! fresh machine needs no system fonts.

use crate::StudyError;

type Result<T> = std::result::Result<T, String>;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        // DejaVu Sans (Bitstream Vera licence, assets/DejaVuSans-LICENSE.txt).
        let bytes: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_err() {
            tracing::warn!("embedded font did not load; plots will have no text");
        }
    });
}

/// One named curve.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

/// A horizontal reference line (e.g. a comfort limit).
pub struct Limit {
    pub name: String,
    pub y: f64,
}

pub struct Chart<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub series: Vec<Series>,
    pub limits: Vec<Limit>,
}

fn bounds(c: &Chart) -> ((f64, f64), (f64, f64)) {
    let pts = c.series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    for l in &c.limits {
        y0 = y0.min(l.y);
        y1 = y1.max(l.y);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 - x0 <= 0.0 {
        x1 = x0 + 1.0;
    }
    let pad = 0.05 * (y1 - y0).max(1e-12);
    ((x0, x1), (y0 - pad, y1 + pad))
}

/// Where the legend hides least: of the corners and edge middles, the box
/// (sized by its entries, in units of the plot area) that the curves cross
/// least, sampled along each segment; a limit line through it counts less,
/// since the legend's background lets it show.
fn legend_position(c: &Chart, (x0, x1): (f64, f64), (y0, y1): (f64, f64)) -> SeriesLabelPosition {
    use SeriesLabelPosition as P;
    let entries = (c.series.len() + c.limits.len()) as f64;
    // Plot area ≈ 870 × 520 px; an entry ≈ 17 px high, the box ≈ 230 px wide.
    let (w, h) = (0.27, ((entries * 17.0 + 14.0) / 520.0).min(0.95));
    let unit = |x: f64, y: f64| ((x - x0) / (x1 - x0), (y - y0) / (y1 - y0));
    let mut pts = Vec::new();
    for s in &c.series {
        for seg in s.points.windows(2) {
            for k in 0..=16 {
                let t = k as f64 / 16.0;
                let (x, y) = (
                    seg[0].0 + t * (seg[1].0 - seg[0].0),
                    seg[0].1 + t * (seg[1].1 - seg[0].1),
                );
                pts.push(unit(x, y));
            }
        }
    }
    let limits: Vec<f64> = c.limits.iter().map(|l| unit(x0, l.y).1).collect();
    let spans = |a: f64, size: f64| match a {
        a if a < 0.0 => (0.0, size),
        a if a > 0.0 => (1.0 - size, 1.0),
        _ => (0.5 - size / 2.0, 0.5 + size / 2.0),
    };
    // (position, horizontal side, vertical side), in order of preference.
    let candidates = [
        (P::UpperLeft, -1.0, 1.0),
        (P::UpperRight, 1.0, 1.0),
        (P::LowerRight, 1.0, -1.0),
        (P::LowerLeft, -1.0, -1.0),
        (P::MiddleRight, 1.0, 0.0),
        (P::MiddleLeft, -1.0, 0.0),
        (P::UpperMiddle, 0.0, 1.0),
        (P::LowerMiddle, 0.0, -1.0),
    ];
    let mut best = (f64::MAX, P::MiddleRight);
    for (pos, sx, sy) in candidates {
        let ((u0, u1), (v0, v1)) = (spans(sx, w), spans(sy, h));
        let inside = pts
            .iter()
            .filter(|(u, v)| (u0..=u1).contains(u) && (v0..=v1).contains(v))
            .count() as f64;
        let crossed = limits.iter().filter(|v| (v0..=v1).contains(*v)).count() as f64;
        let score = inside + 4.0 * crossed;
        if score < best.0 {
            best = (score, pos);
        }
    }
    best.1
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, plotters::coord::Shift>, c: &Chart) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| format!("{e:?}"))?;
    let ((x0, x1), (y0, y1)) = bounds(c);
    let mut chart = ChartBuilder::on(&root)
        .caption(c.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| format!("{e:?}"))?;
    chart
        .configure_mesh()
        .x_desc(c.x_label)
        .y_desc(c.y_label)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| format!("{e:?}"))?;
    for (i, s) in c.series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(
                s.points.iter().copied(),
                color.stroke_width(2),
            ))
            .map_err(|e| format!("{e:?}"))?
            .label(s.name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    for l in &c.limits {
        let style = BLACK.mix(0.6).stroke_width(1);
        chart
            .draw_series(LineSeries::new(vec![(x0, l.y), (x1, l.y)], style))
            .map_err(|e| format!("{e:?}"))?
            .label(l.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
    }
    chart
        .configure_series_labels()
        .position(legend_position(c, (x0, x1), (y0, y1)))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(|e| format!("{e:?}"))?;
    root.present().map_err(|e| format!("{e:?}"))?;
    Ok(())
}

/// Write `stem.png` and `stem.svg`.
pub fn write(stem: &Path, c: &Chart) -> std::result::Result<(), StudyError> {
    register_font();
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    draw(BitMapBackend::new(&png, (1000, 650)).into_drawing_area(), c)
        .map_err(|e| StudyError::Failed(format!("drawing {}: {e}", png.display())))?;
    draw(SVGBackend::new(&svg, (1000, 650)).into_drawing_area(), c)
        .map_err(|e| StudyError::Failed(format!("drawing {}: {e}", svg.display())))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart(points: Vec<(f64, f64)>, limits: Vec<f64>) -> Chart<'static> {
        Chart {
            title: "",
            x_label: "",
            y_label: "",
            series: vec![Series {
                name: "a".into(),
                points,
            }],
            limits: limits
                .into_iter()
                .map(|y| Limit {
                    name: "l".into(),
                    y,
                })
                .collect(),
        }
    }

    fn position(c: &Chart) -> SeriesLabelPosition {
        let (x, y) = bounds(c);
        legend_position(c, x, y)
    }

    #[test]
    fn the_legend_goes_where_the_curves_are_not() {
        // A rising diagonal leaves the upper-left corner free.
        let c = chart(vec![(0.0, 0.0), (1.0, 1.0)], vec![]);
        assert!(matches!(position(&c), SeriesLabelPosition::UpperLeft));
        // A falling one: the upper-right corner.
        let c = chart(vec![(0.0, 1.0), (1.0, 0.0)], vec![]);
        assert!(matches!(position(&c), SeriesLabelPosition::UpperRight));
        // A curve along the top and a limit line along the bottom: the
        // free middle of the plot.
        let c = chart(vec![(0.0, 1.0), (1.0, 1.0)], vec![0.0]);
        assert!(matches!(position(&c), SeriesLabelPosition::MiddleRight));
    }
}

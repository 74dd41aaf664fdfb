//! Line charts as PNG and SVG (plotters), with an embedded font so that a
//! fresh machine needs no system fonts. One look should tell a curve's
//! class (its colour) and its model (its line style); reference levels are
//! labelled where they are drawn, bands (Sperling's scale) shaded and named
//! at the edge, and the legend sits beside the data, never on it.

use crate::StudyError;

type Result<T> = std::result::Result<T, String>;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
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

/// How a curve is drawn: a colour and a line style.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    pub color: RGBColor,
    pub dash: Dash,
}

/// Line styles, so that two models of one class differ at a glance (and a
/// curve under another stays visible).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dash {
    Solid,
    Dashed,
    Dotted,
}

/// Colours that stay apart for the colour-blind (Okabe & Ito 2008), black first.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 0, 0),
    RGBColor(213, 94, 0),
    RGBColor(0, 114, 178),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
];

impl Style {
    /// The `i`-th palette colour, solid.
    pub fn nth(i: usize) -> Style {
        Style {
            color: PALETTE[i % PALETTE.len()],
            dash: Dash::Solid,
        }
    }
}

/// One named curve.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    /// None: the palette colour of its position, solid.
    pub style: Option<Style>,
    /// A spread about the curve, (x, low, high), shaded in its colour (the
    /// 5-95 % band over seeds); empty: none.
    pub band: Vec<(f64, f64, f64)>,
}

impl Series {
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            style: None,
            band: Vec::new(),
        }
    }

    /// The curve with a shaded spread (x, low, high) about it.
    pub fn with_band(mut self, band: Vec<(f64, f64, f64)>) -> Series {
        self.band = band;
        self
    }

    pub fn styled(mut self, s: Style) -> Series {
        self.style = Some(s);
        self
    }
}

/// A horizontal reference line (e.g. a comfort limit), labelled on the plot.
pub struct Limit {
    pub name: String,
    pub y: f64,
}

/// A shaded horizontal band [from, to) with its name at the right edge.
pub struct Band {
    pub name: String,
    pub from: f64,
    pub to: f64,
    pub color: RGBColor,
}

/// A tick at the top of the plot at `x` (e.g. a predicted resonance speed),
/// in a curve's colour.
pub struct Mark {
    pub x: f64,
    pub color: RGBColor,
}

#[derive(Default)]
pub struct Chart<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub series: Vec<Series>,
    pub limits: Vec<Limit>,
    pub bands: Vec<Band>,
    /// A logarithmic y axis (for curves that span decades, one near zero);
    /// points with y ≤ 0 are left out.
    pub log_y: bool,
    /// Ticks along the top edge (inside the x range only).
    pub marks: Vec<Mark>,
}

/// The data's extent, with the limits (so that a limit is always in view)
/// but not the bands (a band only shades the part that is in view).
fn bounds(c: &Chart) -> ((f64, f64), (f64, f64)) {
    let pts = c.series.iter().flat_map(|s| {
        s.points
            .iter()
            .copied()
            .chain(s.band.iter().flat_map(|&(x, lo, hi)| [(x, lo), (x, hi)]))
    });
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in pts {
        if x.is_finite() && y.is_finite() && (!c.log_y || y > 0.0) {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    for l in &c.limits {
        if !c.log_y || l.y > 0.0 {
            y0 = y0.min(l.y);
            y1 = y1.max(l.y);
        }
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.1, 1.0);
    }
    if x1 - x0 <= 0.0 {
        x1 = x0 + 1.0;
    }
    if c.log_y {
        // Half a decade of room above and below.
        let (l0, l1) = (y0.log10(), y1.max(y0 * 10.0).log10());
        return ((x0, x1), (10f64.powf(l0 - 0.15), 10f64.powf(l1 + 0.15)));
    }
    let pad = 0.05 * (y1 - y0).max(1e-12);
    ((x0, x1), (y0 - pad, y1 + pad))
}

/// Width of the legend beside the plot (px), from its longest entry.
fn legend_width(c: &Chart) -> u32 {
    let chars = c
        .series
        .iter()
        .map(|s| s.name.chars().count())
        .max()
        .unwrap_or(0);
    if chars == 0 {
        0
    } else {
        (chars as u32 * 7 + 56).clamp(110, 320)
    }
}

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// Width of the column right of the plot that names the bands and limits (px).
fn label_width(c: &Chart) -> u32 {
    let chars = c
        .bands
        .iter()
        .map(|b| b.name.chars().count())
        .chain(c.limits.iter().map(|l| l.name.chars().count()))
        .max()
        .unwrap_or(0);
    if chars == 0 {
        16
    } else {
        (chars as u32 * 7 + 16).min(260)
    }
}

fn style_of(c: &Chart, i: usize) -> Style {
    c.series[i].style.unwrap_or_else(|| Style::nth(i + 1))
}

/// A curve's pen: with broken lines in the chart, solid ones are wide and
/// light so that a broken line on top of one stays visible.
fn stroke(c: &Chart, st: Style) -> ShapeStyle {
    let mixed = c
        .series
        .iter()
        .enumerate()
        .any(|(i, _)| style_of(c, i).dash != Dash::Solid);
    match (st.dash, mixed) {
        (Dash::Solid, true) => st.color.mix(0.45).stroke_width(4),
        _ => st.color.stroke_width(2),
    }
}

/// Text in a band's colour, dark enough to read on white.
fn darker(c: RGBColor) -> RGBColor {
    let d = |v: u8| (v as f64 * 0.6) as u8;
    RGBColor(d(c.0), d(c.1), d(c.2))
}

const WIDTH: u32 = 1200;
const HEIGHT: u32 = 650;

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, plotters::coord::Shift>, c: &Chart) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let (w, _) = root.dim_in_pixel();
    let lw = legend_width(c);
    let (plot_area, legend_area) = root.split_horizontally(w.saturating_sub(lw));
    let ((x0, x1), (y0, y1)) = bounds(c);
    let mut b = ChartBuilder::on(&plot_area);
    // A long title (a figure over seeds says so) in a smaller font, to fit.
    let chars = c.title.chars().count().max(1) as u32;
    b.caption(c.title, ("sans-serif", (22 * 72 / chars.max(72)).max(14)))
        .margin(12)
        .margin_right(label_width(c))
        .x_label_area_size(45)
        .y_label_area_size(70);
    // The legend's first entry level with the top of the plot.
    let top = if c.log_y {
        let chart = b
            .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
            .map_err(err)?;
        body(chart, c, (x0, x1), (y0, y1), &plot_area)?
    } else {
        let chart = b.build_cartesian_2d(x0..x1, y0..y1).map_err(err)?;
        body(chart, c, (x0, x1), (y0, y1), &plot_area)?
    };
    legend(&legend_area, c, top)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Mesh, bands, curves, limits and their labels; returns the plot's top (px).
fn body<DB, Y>(
    mut chart: ChartContext<'_, DB, Cartesian2d<RangedCoordf64, Y>>,
    c: &Chart,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    area: &DrawingArea<DB, plotters::coord::Shift>,
) -> Result<i32>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
    std::ops::Range<f64>: AsRangedCoord,
{
    chart
        .configure_mesh()
        .x_desc(c.x_label)
        .y_desc(c.y_label)
        .label_style(("sans-serif", 14))
        .light_line_style(BLACK.mix(0.04))
        .bold_line_style(BLACK.mix(0.15))
        .draw()
        .map_err(err)?;
    // Labels go in the column right of the plot, at their height; one that
    // would overlap the one below it moves up.
    let mut labels: Vec<(i32, String, RGBColor)> = Vec::new();
    let right = chart.backend_coord(&(x1, y0)).0 + 6;
    let mid = |a: f64, b: f64| {
        if c.log_y {
            (a * b).sqrt()
        } else {
            0.5 * (a + b)
        }
    };
    for band in &c.bands {
        let (lo, hi) = (band.from.max(y0), band.to.min(y1));
        if hi <= lo {
            continue;
        }
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x0, lo), (x1, hi)],
                band.color.mix(0.16).filled(),
            )))
            .map_err(err)?;
        let y = chart.backend_coord(&(x1, mid(lo, hi))).1;
        labels.push((y, band.name.clone(), darker(band.color)));
    }
    // The spreads under every curve, each in its curve's colour, light.
    for (i, s) in c.series.iter().enumerate() {
        let keep = |y: f64| y.is_finite() && (!c.log_y || y > 0.0);
        let band: Vec<&(f64, f64, f64)> = s
            .band
            .iter()
            .filter(|b| b.0.is_finite() && keep(b.1) && keep(b.2))
            .collect();
        if band.iter().all(|b| b.2 <= b.1) {
            continue;
        }
        let outline: Vec<(f64, f64)> = band
            .iter()
            .map(|b| (b.0, b.1))
            .chain(band.iter().rev().map(|b| (b.0, b.2)))
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(
                outline,
                style_of(c, i).color.mix(0.18).filled(),
            )))
            .map_err(err)?;
    }
    // Solid curves first, broken ones over them: where a model's curve
    // lies on another's, the dashes show on the wider, lighter line.
    let mut order: Vec<usize> = (0..c.series.len()).collect();
    order.sort_by_key(|&i| style_of(c, i).dash != Dash::Solid);
    for i in order {
        let s = &c.series[i];
        let st = style_of(c, i);
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite() && (!c.log_y || p.1 > 0.0))
            .collect();
        let line = stroke(c, st);
        match st.dash {
            Dash::Solid => chart.draw_series(LineSeries::new(pts, line)).map(|_| ()),
            Dash::Dashed => chart
                .draw_series(DashedLineSeries::new(pts, 10, 6, line))
                .map(|_| ()),
            Dash::Dotted => chart
                .draw_series(DashedLineSeries::new(pts, 3, 4, line))
                .map(|_| ()),
        }
        .map_err(err)?;
    }
    // 6 % of the axis high, linear or in decades.
    let low = if c.log_y {
        y1 / (y1 / y0).powf(0.06)
    } else {
        y1 - 0.06 * (y1 - y0)
    };
    for m in &c.marks {
        if m.x < x0 || m.x > x1 {
            continue;
        }
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(m.x, low), (m.x, y1)],
                m.color.stroke_width(3),
            )))
            .map_err(err)?;
    }
    let grey = RGBColor(60, 60, 60);
    for l in &c.limits {
        if (c.log_y && l.y <= 0.0) || l.y < y0 || l.y > y1 {
            continue;
        }
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x0, l.y), (x1, l.y)],
                4,
                3,
                grey.stroke_width(1),
            ))
            .map_err(err)?;
        let y = chart.backend_coord(&(x1, l.y)).1;
        labels.push((y, l.name.clone(), grey));
    }
    labels.sort_by_key(|l| std::cmp::Reverse(l.0));
    let mut floor = i32::MAX;
    for (y, name, color) in labels {
        let y = y.min(floor - 13);
        floor = y;
        area.draw(&Text::new(name, (right, y), left_centred(12, color)))
            .map_err(err)?;
    }
    Ok(chart.backend_coord(&(x0, y1)).1)
}

/// Text anchored at its left end, vertically centred on the point.
fn left_centred(size: u32, color: RGBColor) -> TextStyle<'static> {
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    ("sans-serif", size)
        .into_font()
        .color(&color)
        .pos(Pos::new(HPos::Left, VPos::Center))
}

/// The legend: one line per curve, in its colour and style.
fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    c: &Chart,
    top: i32,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    if c.series.is_empty() || legend_width(c) == 0 {
        return Ok(());
    }
    let font = left_centred(13, BLACK);
    for (i, s) in c.series.iter().enumerate() {
        let st = style_of(c, i);
        let y = top + 8 + 20 * i as i32;
        let line = stroke(c, st);
        let pieces: &[(i32, i32)] = match st.dash {
            Dash::Solid => &[(0, 30)],
            Dash::Dashed => &[(0, 10), (16, 26)],
            Dash::Dotted => &[(0, 3), (7, 10), (14, 17), (21, 24), (28, 31)],
        };
        for &(a, b) in pieces {
            area.draw(&PathElement::new(vec![(8 + a, y), (8 + b, y)], line))
                .map_err(err)?;
        }
        area.draw(&Text::new(s.name.clone(), (46, y), font.clone()))
            .map_err(err)?;
    }
    Ok(())
}

/// Write `stem.png` and `stem.svg`.
pub fn write(stem: &Path, c: &Chart) -> std::result::Result<(), StudyError> {
    register_font();
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    // Drawn into memory and encoded here with the png crate: plotters' own
    // encoder would bring the whole `image` crate into the build.
    let mut rgb = vec![0u8; WIDTH as usize * HEIGHT as usize * 3];
    draw(
        BitMapBackend::with_buffer(&mut rgb, (WIDTH, HEIGHT)).into_drawing_area(),
        c,
    )
    .map_err(|e| StudyError::Failed(format!("drawing {}: {e}", png.display())))?;
    write_png(&png, &rgb)
        .map_err(|e| StudyError::Failed(format!("writing {}: {e}", png.display())))?;
    draw(
        SVGBackend::new(&svg, (WIDTH, HEIGHT)).into_drawing_area(),
        c,
    )
    .map_err(|e| StudyError::Failed(format!("drawing {}: {e}", svg.display())))?;
    Ok(())
}

/// An RGB8 image of WIDTH × HEIGHT as a PNG file.
fn write_png(path: &Path, rgb: &[u8]) -> std::result::Result<(), String> {
    let file = std::fs::File::create(path).map_err(|e| e.to_string())?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), WIDTH, HEIGHT);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    // Shaded bands over the grid compress poorly with the defaults (a
    // figure over seeds was 430 kB); per-row filters and the best deflate
    // level make it about half.
    enc.set_compression(png::Compression::Best);
    enc.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut w = enc.write_header().map_err(|e| e.to_string())?;
    w.write_image_data(rgb).map_err(|e| e.to_string())?;
    w.finish().map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart(points: Vec<(f64, f64)>, limits: Vec<f64>, log_y: bool) -> Chart<'static> {
        Chart {
            series: vec![Series::new("a", points)],
            limits: limits
                .into_iter()
                .map(|y| Limit {
                    name: "l".into(),
                    y,
                })
                .collect(),
            log_y,
            ..Default::default()
        }
    }

    #[test]
    fn a_limit_is_always_in_view() {
        let (_, (y0, y1)) = bounds(&chart(vec![(0.0, 0.1), (1.0, 0.2)], vec![1.0], false));
        assert!(y0 < 0.1 && y1 > 1.0, "{y0} {y1}");
    }

    #[test]
    fn a_band_is_in_view() {
        let c = Chart {
            series: vec![Series::new("a", vec![(0.0, 1.0), (1.0, 1.0)])
                .with_band(vec![(0.0, 0.5, 1.5), (1.0, 0.8, 3.0)])],
            ..Default::default()
        };
        let (_, (y0, y1)) = bounds(&c);
        assert!(y0 < 0.5 && y1 > 3.0, "{y0} {y1}");
    }

    #[test]
    fn a_log_axis_spans_the_positive_points_only() {
        // The zero is left out; 1e-3 .. 2 with room either side.
        let c = chart(vec![(0.0, 0.0), (1.0, 1e-3), (2.0, 2.0)], vec![], true);
        let (_, (y0, y1)) = bounds(&c);
        assert!(y0 > 0.0 && y0 < 1e-3 && y0 > 1e-4, "{y0}");
        assert!(y1 > 2.0 && y1 < 20.0, "{y1}");
    }
}

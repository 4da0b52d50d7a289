//! Figures in the style of the paper's Figures 4 and 5: steps to finish against variant size
//! (discs, plates, stars), one line per policy, the optimum dashed in black.
//!
//! Every figure is written once, as SVG (it renders on the web and scales for a paper); lines
//! differ in colour, dash and marker, sit side by side where they coincide, and the legend
//! has a column of its own.

use std::ops::Range;
use std::path::Path;

use anyhow::{Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, DefaultFormatting, KeyPointHint, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

/// One point of a line: the mean over seeds and the range (min, max) it was averaged from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    pub x: usize,
    pub mean: f64,
    pub min: f64,
    pub max: f64,
}

impl Point {
    /// A point with no spread (one seed).
    pub fn single(x: usize, y: f64) -> Point {
        Point {
            x,
            mean: y,
            min: y,
            max: y,
        }
    }
}

/// One line of a figure: a policy's mean steps per variant size, with its min–max band.
pub struct Series {
    pub name: String,
    pub points: Vec<Point>,
    /// Draw the min–max band over seeds (for the few lines whose spread is the point: seven
    /// overlapping bands cannot be read).
    pub band: bool,
}

/// Figure size in pixels: the chart, and the legend in a column of its own to its right.
const SIZE: (u32, u32) = (1000, 560);
const LEGEND_WIDTH: u32 = 230;

/// Okabe–Ito (colour-blind safe) plus brown and grey, as 0xRRGGBB, cycled; black is kept for the optimum.
const COLOURS: [u32; 8] = [
    0x0072B2, 0xD55E00, 0x009E73, 0xCC79A7, 0xE69F00, 0x56B4E9, 0x8C564B, 0x7F7F7F,
];

/// Each line's dash pattern (dash, gap in pixels; 0: solid), cycled with the markers, so lines
/// stay apart in print and for colour-blind readers.
const DASHES: [(u32, u32); 4] = [(0, 0), (10, 4), (4, 4), (14, 4)];

/// Horizontal offset between neighbouring lines, in variant units: lines that coincide (at the
/// optimum, or at the step limit) sit side by side instead of hiding each other.
const DODGE: f64 = 0.07;

/// A log-scale y axis once the values span more than this ratio (Hanoi: 1 to 1023 steps).
const LOG_SPAN: f64 = 30.0;

/// Draw `series` (mean lines, min–max bands where asked) and the dashed optimum into
/// `<stem>.svg`. x: variant size (integer ticks); y: mean steps per episode up to `y_max`
/// (episodes that never finish count as the step limit, so y_max is typically the step limit),
/// on a log scale where the values span orders of magnitude. Returns whether the scale is log.
pub fn steps_figure(
    stem: &Path,
    title: &str,
    x_label: &str,
    series: &[Series],
    optimum: &[(usize, f64)],
    y_max: f64,
) -> Result<bool> {
    if !(y_max.is_finite() && y_max > 0.0) {
        bail!("figure {}: y_max {y_max} is not positive", stem.display());
    }
    let xs: Vec<usize> = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.x))
        .chain(optimum.iter().map(|p| p.0))
        .collect();
    let (Some(&lo), Some(&hi)) = (xs.iter().min(), xs.iter().max()) else {
        bail!("figure {}: no points to draw", stem.display());
    };
    let ys = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.min))
        .chain(optimum.iter().map(|p| p.1));
    let y_min = ys.filter(|&y| y > 0.0).fold(y_max, f64::min);
    let log = y_max / y_min > LOG_SPAN;
    let fig = (title, x_label, series, optimum, SizeAxis(lo, hi), y_max);
    let svg = stem.with_extension("svg");
    let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
    let result = if log {
        draw(root, &fig, ((y_min * 0.8)..(y_max * 1.25)).log_scale())
    } else {
        draw(root, &fig, 0.0..y_max * 1.03)
    };
    result.map_err(|e| anyhow!("writing figure {}: {e}", svg.display()))?;
    Ok(log)
}

/// `steps_figure`'s arguments, bundled for the drawing routine.
type Figure<'a> = (&'a str, &'a str, &'a [Series], &'a [(usize, f64)], SizeAxis, f64);

/// A line's style: colour, dash pattern and marker, by its index.
fn style(i: usize) -> (RGBColor, (u32, u32), usize) {
    let c = COLOURS[i % COLOURS.len()];
    (
        RGBColor((c >> 16) as u8, (c >> 8) as u8, c as u8),
        DASHES[(i / COLOURS.len() + i) % DASHES.len()],
        i % 4,
    )
}

/// Draws one chart on the y axis `y` (linear or log), the legend in a column to its right;
/// errors become strings (each backend has its own error type).
fn draw<DB: DrawingBackend, Y>(root: DrawingArea<DB, Shift>, fig: &Figure, y: Y) -> Result<(), String>
where
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let &(title, x_label, series, optimum, SizeAxis(lo, hi), y_max) = fig;
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let (plot, legend) = root.split_horizontally(SIZE.0 - LEGEND_WIDTH);
    let mut chart = ChartBuilder::on(&plot)
        .caption(title, ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(SizeAxis(lo, hi), y)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("steps per episode")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.*}", if y_max >= 10.0 { 0 } else { 2 }))
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 18))
        .light_line_style(TRANSPARENT)
        .draw()
        .map_err(err)?;

    // Unfinished episodes were scored at the step limit; clamp anything above y_max onto the top edge.
    let n = series.len() as f64;
    let at = |i: usize, x: usize, y: f64| (x as f64 + (i as f64 - (n - 1.0) / 2.0) * DODGE, y.min(y_max));
    for (i, s) in series.iter().enumerate() {
        let (rgb, dash, kind) = style(i);
        let colour = rgb.stroke_width(2);
        if s.band && s.points.iter().any(|p| p.max > p.min) {
            let band: Vec<(f64, f64)> = s
                .points
                .iter()
                .map(|p| at(i, p.x, p.max))
                .chain(s.points.iter().rev().map(|p| at(i, p.x, p.min)))
                .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(band, rgb.mix(0.18).filled())))
                .map_err(err)?;
        }
        let pts: Vec<(f64, f64)> = s.points.iter().map(|p| at(i, p.x, p.mean)).collect();
        if dash.0 == 0 {
            chart.draw_series(LineSeries::new(pts.clone(), colour)).map_err(err)?;
        } else {
            let line = DashedLineSeries::new(pts.clone(), dash.0, dash.1, colour);
            chart.draw_series(line).map_err(err)?;
        }
        draw_markers(&mut chart, kind, &pts, colour).map_err(err)?;
    }
    let opt: Vec<(f64, f64)> = optimum.iter().map(|&(x, y)| (x as f64, y.min(y_max))).collect();
    let dashed = DashedLineSeries::new(opt.clone(), 8, 5, BLACK.stroke_width(2));
    chart.draw_series(dashed).map_err(err)?;
    let crosses = opt.into_iter().map(|p| Cross::new(p, 4, BLACK.stroke_width(2)));
    chart.draw_series(crosses).map_err(err)?;
    draw_legend(&legend, series).map_err(err)?;
    root.present().map_err(err)
}

/// The legend, in its own column: each line's style and name, then the optimum.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    series: &[Series],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let font = ("sans-serif", 15).into_font();
    let row = |i: usize| 60 + 24 * i as i32;
    for (i, s) in series.iter().enumerate() {
        let (rgb, dash, kind) = style(i);
        let colour = rgb.stroke_width(2);
        let y = row(i);
        if dash.0 == 0 {
            area.draw(&PathElement::new([(8, y), (44, y)], colour))?;
        } else {
            area.draw(&DashedPathElement::new([(8, y), (44, y)], dash.0, dash.1, colour))?;
        }
        legend_marker(area, kind, (26, y), colour)?;
        area.draw(&Text::new(s.name.clone(), (52, y - 8), font.clone()))?;
    }
    let y = row(series.len());
    area.draw(&DashedPathElement::new([(8, y), (44, y)], 8, 5, BLACK.stroke_width(2)))?;
    area.draw(&Text::new("optimum", (52, y - 8), font))?;
    Ok(())
}

/// Marker `kind` (circle, triangle, square, diamond) at each of `pts`.
fn draw_markers<DB: DrawingBackend, X, Y>(
    chart: &mut ChartContext<DB, Cartesian2d<X, Y>>,
    kind: usize,
    pts: &[(f64, f64)],
    colour: ShapeStyle,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let fill = colour.filled();
    let at = |p: &(f64, f64)| EmptyElement::at(*p);
    match kind {
        0 => chart.draw_series(pts.iter().map(|p| at(p) + Circle::new((0, 0), 4, fill))),
        1 => chart.draw_series(pts.iter().map(|p| at(p) + TriangleMarker::new((0, 0), 5, fill))),
        2 => chart.draw_series(pts.iter().map(|p| at(p) + Rectangle::new([(-4, -4), (4, 4)], fill))),
        _ => chart.draw_series(
            pts.iter()
                .map(|p| at(p) + Polygon::new(vec![(0, -5), (5, 0), (0, 5), (-5, 0)], fill)),
        ),
    }
    .map(|_| ())
}

/// The legend marker `kind` at pixel `(x, y)` of `area`.
fn legend_marker<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    kind: usize,
    (x, y): (i32, i32),
    colour: ShapeStyle,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (fill, at) = (colour.filled(), EmptyElement::at((x, y)));
    match kind {
        0 => area.draw(&(at + Circle::new((0, 0), 4, fill))),
        1 => area.draw(&(at + TriangleMarker::new((0, 0), 5, fill))),
        2 => area.draw(&(at + Rectangle::new([(-4, -4), (4, 4)], fill))),
        _ => area.draw(&(at + Polygon::new(vec![(0, -5), (5, 0), (0, 5), (-5, 0)], fill))),
    }
}

/// The x axis: sizes are integers, so ticks sit at exactly every size from `.0` to `.1` (plotters'
/// automatic float ticks could land on 2.5), with half a unit of padding keeping end markers off the frame.
struct SizeAxis(usize, usize);

impl Ranged for SizeAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;
    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        RangedCoordf64::from(self.range()).map(v, limit)
    }
    fn key_points<H: KeyPointHint>(&self, _: H) -> Vec<f64> {
        (self.0..=self.1).map(|x| x as f64).collect()
    }
    fn range(&self) -> Range<f64> {
        self.0 as f64 - 0.5..self.1 as f64 + 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn render(stem: &Path) -> Result<()> {
        let series = [("PLANS", 1.2, true), ("DQN", 3.0, false), ("random", 9.0, true)].map(|(n, k, band)| Series {
            name: n.into(),
            band,
            points: (3..=8)
                .map(|d| {
                    let y = k * (1 << d) as f64;
                    Point {
                        x: d,
                        mean: y,
                        min: 0.8 * y,
                        max: 1.2 * y,
                    }
                })
                .collect(),
        });
        let optimum: Vec<_> = (3..=8).map(|d| (d, ((1 << d) - 1) as f64)).collect();
        let log = steps_figure(stem, "Towers of Hanoi", "number of discs", &series, &optimum, 3000.0)?;
        assert!(log, "7 to 2765 steps span more than 30×: a log axis");
        Ok(())
    }

    #[test]
    fn writes_one_svg_with_a_legend_and_bands_where_asked() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        render(&dir.join("hanoi")).unwrap();
        assert!(!dir.join("hanoi.png").exists(), "each figure once");
        let svg = std::fs::read_to_string(dir.join("hanoi.svg")).unwrap();
        for name in ["PLANS", "DQN", "random", "optimum"] {
            assert!(svg.contains(name), "svg lacks {name}");
        }
        assert!(svg.contains(&format!("width=\"{}\"", SIZE.0)), "the figure's size");
        // Two bands (PLANS, random), and the diamonds and triangles of the markers are polygons
        // too: count the translucent fills of the bands alone.
        assert_eq!(
            svg.matches("opacity=\"0.18\"").count(),
            2,
            "one band per series that asks"
        );
        // No series at all still draws the optimum.
        let optimum = [(2, 5.0), (4, 9.0)];
        let log = steps_figure(&dir.join("opt"), "t", "number of stars", &[], &optimum, 20.0).unwrap();
        assert!(!log, "5 to 20 steps: a linear axis");
        let svg = std::fs::read_to_string(dir.join("opt.svg")).unwrap();
        assert!(svg.contains("optimum"));
    }

    #[test]
    fn unwritable_path_is_an_error() {
        let err = render(Path::new("/nonexistent-dir/x")).unwrap_err().to_string();
        assert!(err.contains("/nonexistent-dir/x"), "{err}");
    }

    #[test]
    fn neighbouring_styles_differ_in_colour_dash_or_marker() {
        for i in 0..12 {
            assert_ne!(style(i), style(i + 1), "{i}");
        }
        assert_ne!(
            style(0),
            style(COLOURS.len()),
            "the second round of colours is dashed otherwise"
        );
    }
}

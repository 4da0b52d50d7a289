//! Figures in the style of the paper's Figures 4 and 5: steps to finish against variant size
//! (discs, plates, stars), one line per policy, the optimum dashed in black.
//!
//! Every figure is written as PNG (for quick viewing) and SVG (for the paper) by one drawing
//! routine, generic over the plotters backend, so the two files always show the same thing.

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
}

/// Figure size in pixels (both files).
const SIZE: (u32, u32) = (900, 560);

/// Okabe–Ito (colour-blind safe) plus brown and grey, as 0xRRGGBB, cycled; black is kept for the optimum.
const COLOURS: [u32; 8] = [
    0x0072B2, 0xD55E00, 0x009E73, 0xCC79A7, 0xE69F00, 0x56B4E9, 0x8C564B, 0x7F7F7F,
];

/// A log-scale y axis once the values span more than this ratio (Hanoi: 1 to 1023 steps).
const LOG_SPAN: f64 = 30.0;

/// Draw `series` (mean lines with min–max bands) and the dashed optimum into `<stem>.png` and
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
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let (png_result, svg_result) = if log {
        let y = (y_min * 0.8)..(y_max * 1.25);
        (
            draw(
                BitMapBackend::new(&png, SIZE).into_drawing_area(),
                &fig,
                y.clone().log_scale(),
            ),
            draw(SVGBackend::new(&svg, SIZE).into_drawing_area(), &fig, y.log_scale()),
        )
    } else {
        (
            draw(BitMapBackend::new(&png, SIZE).into_drawing_area(), &fig, 0.0..y_max),
            draw(SVGBackend::new(&svg, SIZE).into_drawing_area(), &fig, 0.0..y_max),
        )
    };
    png_result.map_err(|e| anyhow!("writing figure {}: {e}", png.display()))?;
    svg_result.map_err(|e| anyhow!("writing figure {}: {e}", svg.display()))?;
    Ok(log)
}

/// `steps_figure`'s arguments, bundled so the PNG and SVG passes get exactly the same input.
type Figure<'a> = (&'a str, &'a str, &'a [Series], &'a [(usize, f64)], SizeAxis, f64);

/// Draws one chart on the y axis `y` (linear or log); errors become strings because each
/// backend has its own error type.
fn draw<DB: DrawingBackend, Y>(root: DrawingArea<DB, Shift>, fig: &Figure, y: Y) -> Result<(), String>
where
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let &(title, x_label, series, optimum, SizeAxis(lo, hi), y_max) = fig;
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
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
    let at = |x: usize, y: f64| (x as f64, y.min(y_max));
    for (s, &c) in series.iter().zip(COLOURS.iter().cycle()) {
        let rgb = RGBColor((c >> 16) as u8, (c >> 8) as u8, c as u8);
        let colour = rgb.stroke_width(2);
        // The min–max band over seeds, under the mean line.
        if s.points.iter().any(|p| p.max > p.min) {
            let band: Vec<(f64, f64)> = s
                .points
                .iter()
                .map(|p| at(p.x, p.max))
                .chain(s.points.iter().rev().map(|p| at(p.x, p.min)))
                .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(band, rgb.mix(0.15).filled())))
                .map_err(err)?;
        }
        let pts: Vec<(f64, f64)> = s.points.iter().map(|p| at(p.x, p.mean)).collect();
        chart.draw_series(LineSeries::new(pts.clone(), colour)).map_err(err)?;
        let markers = pts.into_iter().map(|p| Circle::new(p, 4, colour.filled()));
        let key = move |p| {
            EmptyElement::at(p) + PathElement::new([(-2, 0), (20, 0)], colour) + Circle::new((9, 0), 4, colour.filled())
        };
        chart.draw_series(markers).map_err(err)?.label(&s.name).legend(key);
    }
    let opt: Vec<(f64, f64)> = optimum.iter().map(|&(x, y)| at(x, y)).collect();
    let dashed = DashedLineSeries::new(opt.clone(), 8, 5, BLACK.stroke_width(2));
    let key = |(x, y)| DashedPathElement::new([(x - 2, y), (x + 20, y)], 6, 3, BLACK.stroke_width(2));
    chart.draw_series(dashed).map_err(err)?.label("optimum").legend(key);
    let crosses = opt.into_iter().map(|p| Cross::new(p, 4, BLACK.stroke_width(2)));
    chart.draw_series(crosses).map_err(err)?;

    // Upper left is usually empty: steps grow with size, so lines rise to the right.
    let mut legend = chart.configure_series_labels();
    legend.position(SeriesLabelPosition::UpperLeft).border_style(BLACK);
    legend.label_font(("sans-serif", 15)).background_style(WHITE.mix(0.85));
    legend.draw().map_err(err)?;
    root.present().map_err(err)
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
        let series = [("PLANS", 1.2), ("DQN", 3.0), ("random", 9.0)].map(|(n, k)| Series {
            name: n.into(),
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
    fn writes_png_and_svg() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        render(&dir.join("hanoi")).unwrap();
        let png = std::fs::read(dir.join("hanoi.png")).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let be = |b: &[u8]| u32::from_be_bytes(b.try_into().unwrap());
        assert_eq!((be(&png[16..20]), be(&png[20..24])), SIZE);
        let svg = std::fs::read_to_string(dir.join("hanoi.svg")).unwrap();
        for name in ["PLANS", "DQN", "random", "optimum"] {
            assert!(svg.contains(name), "svg lacks {name}");
        }
        assert_eq!(svg.matches("<polygon").count(), 3, "one min–max band per series");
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
}

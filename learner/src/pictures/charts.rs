//! Line charts of success rates in the manner of the paper's Fig. 5: one line per method,
//! the paper's published numbers dashed, the exact optimum as a thick black line.

use super::{FONT, PALETTE, register_font};
use anyhow::anyhow;
use plotters::prelude::*;
use std::path::Path;

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Look {
    /// One of our measurements: solid, with dots, in palette colour `i`.
    Measured(usize),
    /// A number the paper published: dashed, in palette colour `i`.
    Published(usize),
    /// The exact optimum: thick black.
    Optimum,
}

/// One line of a chart; y in percent.
#[derive(Clone, Debug)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub look: Look,
}

/// Where the legend goes: where the lines are not.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Legend {
    UpperRight,
    LowerRight,
}

/// A chart of success (%) against a numeric x.
#[derive(Clone, Debug)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub series: Vec<Series>,
    pub legend: Legend,
}

/// Writes `chart` as a PNG of 900 × 560 pixels.
pub fn write_chart(chart: &Chart, path: &Path) -> anyhow::Result<()> {
    register_font();
    let fail = |e: &dyn std::fmt::Display| anyhow!("{}: cannot draw the chart: {e}", path.display());
    let xs = chart.series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
    let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
    anyhow::ensure!(lo.is_finite() && hi.is_finite(), "{}: a chart needs points", path.display());
    let pad = ((hi - lo) * 0.03).max(0.5);
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let mut plot = ChartBuilder::on(&root)
        .caption(&chart.title, (FONT, 20))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(56)
        .build_cartesian_2d(lo - pad..hi + pad, 0.0..102.0)
        .map_err(|e| fail(&e))?;
    // Whole-number ticks: x is a count of zones or a horizon.
    let x_ticks = if hi - lo <= 12.0 { (hi - lo) as usize + 1 } else { 12 };
    plot.configure_mesh()
        .x_labels(x_ticks)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .x_desc(&chart.x_label)
        .y_desc("success (%)")
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| fail(&e))?;
    for series in &chart.series {
        let points = series.points.clone();
        match series.look {
            Look::Measured(i) => {
                let colour = PALETTE[i % PALETTE.len()];
                plot.draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))
                    .map_err(|e| fail(&e))?
                    .label(&series.name)
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
                plot.draw_series(points.iter().map(|&p| Circle::new(p, 4, colour.filled()))).map_err(|e| fail(&e))?;
            }
            Look::Published(i) => {
                let colour = PALETTE[i % PALETTE.len()];
                plot.draw_series(DashedLineSeries::new(points.clone(), 8, 5, colour.stroke_width(2)))
                    .map_err(|e| fail(&e))?
                    .label(&series.name)
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 8, y)], colour.stroke_width(2)));
                plot.draw_series(points.iter().map(|&p| TriangleMarker::new(p, 5, colour))).map_err(|e| fail(&e))?;
            }
            Look::Optimum => {
                plot.draw_series(LineSeries::new(points, BLACK.stroke_width(3)))
                    .map_err(|e| fail(&e))?
                    .label(&series.name)
                    .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.stroke_width(3)));
            }
        }
    }
    plot.configure_series_labels()
        .position(match chart.legend {
            Legend::UpperRight => SeriesLabelPosition::UpperRight,
            Legend::LowerRight => SeriesLabelPosition::LowerRight,
        })
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .label_font((FONT, 14))
        .draw()
        .map_err(|e| fail(&e))?;
    root.present().map_err(|e| fail(&e))?;
    Ok(())
}

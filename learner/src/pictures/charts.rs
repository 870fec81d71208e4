//! Line charts in the manner of the paper's Fig. 5: one line per method, the paper's
//! published numbers dashed, the exact optimum as a thick black line; success against a
//! count, or (log–log) a cost against the number of states.

use super::{FONT, PALETTE, register_font};
use anyhow::anyhow;
use plotters::chart::MeshStyle;
use plotters::prelude::*;
use std::path::Path;

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Look {
    /// One of our measurements: solid, with dots, in palette colour `i`.
    Measured(usize),
    /// One of our measurements at unrelated points (several worlds): dots alone, in
    /// palette colour `i`.
    Scattered(usize),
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
    UpperLeft,
}

/// The axes of a chart.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Axes {
    /// Success (%) from 0 to 100 against a whole-number x (zones, a horizon, a map side).
    Percent,
    /// A positive quantity against a positive x, both on decade (log) scales: costs
    /// against the number of states.
    LogLog,
}

/// A chart of series against a numeric x.
#[derive(Clone, Debug)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    /// The y axis's name (for [`Axes::Percent`], "success (%)").
    pub y_label: String,
    pub axes: Axes,
    pub series: Vec<Series>,
    pub legend: Legend,
}

/// Writes `chart` as a PNG of 900 × 560 pixels.
pub fn write_chart(chart: &Chart, path: &Path) -> anyhow::Result<()> {
    register_font();
    let fail = |e: &dyn std::fmt::Display| anyhow!("{}: cannot draw the chart: {e}", path.display());
    let points = || chart.series.iter().flat_map(|s| s.points.iter().copied());
    let span = |values: &mut dyn Iterator<Item = f64>| {
        values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
    };
    let (lo, hi) = span(&mut points().map(|p| p.0));
    anyhow::ensure!(lo.is_finite() && hi.is_finite(), "{}: a chart needs points", path.display());
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let mut builder = ChartBuilder::on(&root);
    builder.caption(&chart.title, (FONT, 20)).margin(12).x_label_area_size(44).y_label_area_size(64);
    match chart.axes {
        Axes::Percent => {
            let pad = ((hi - lo) * 0.03).max(0.5);
            let mut plot = builder.build_cartesian_2d(lo - pad..hi + pad, 0.0..102.0).map_err(|e| fail(&e))?;
            // Whole-number ticks: x is a count of zones, a horizon or a side.
            let x_ticks = if hi - lo <= 12.0 { (hi - lo) as usize + 1 } else { 12 };
            let mut mesh = plot.configure_mesh();
            mesh.x_labels(x_ticks).x_label_formatter(&|x| format!("{x:.0}")).y_label_formatter(&|y| format!("{y:.0}"));
            style_mesh(&mut mesh, chart);
            mesh.draw().map_err(|e| fail(&e))?;
            draw_series(&mut plot, chart).map_err(|e| fail(&e))?;
        }
        Axes::LogLog => {
            anyhow::ensure!(
                points().all(|(x, y)| x > 0.0 && y > 0.0),
                "{}: a log–log chart needs positive points",
                path.display()
            );
            let (y_lo, y_hi) = span(&mut points().map(|p| p.1));
            // A decade of room around the points, so that every point sits inside.
            let decade = |v: f64, up: bool| 10f64.powf(if up { v.log10().ceil() } else { v.log10().floor() });
            let x_range = (decade(lo, false)..decade(hi * 1.0001, true)).log_scale();
            let y_range = (decade(y_lo, false)..decade(y_hi * 1.0001, true)).log_scale();
            let mut plot = builder.build_cartesian_2d(x_range, y_range).map_err(|e| fail(&e))?;
            let mut mesh = plot.configure_mesh();
            mesh.x_label_formatter(&|x| short_number(*x)).y_label_formatter(&|y| short_number(*y));
            style_mesh(&mut mesh, chart);
            mesh.draw().map_err(|e| fail(&e))?;
            draw_series(&mut plot, chart).map_err(|e| fail(&e))?;
        }
    }
    root.present().map_err(|e| fail(&e))?;
    Ok(())
}

/// What every chart's mesh shares: the axes' names, fonts and light grid lines.
fn style_mesh<'a, 'b, X, Y>(mesh: &mut MeshStyle<'a, 'b, X, Y, BitMapBackend<'a>>, chart: &'b Chart)
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    mesh.x_desc(&chart.x_label)
        .y_desc(&chart.y_label)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235));
}

/// 0.01, 2.5, 300, 40k, 1.2M: a tick label of a log axis.
fn short_number(v: f64) -> String {
    match v {
        v if v >= 1e6 => format!("{}M", v / 1e6),
        v if v >= 1e3 => format!("{}k", v / 1e3),
        v => format!("{v}"),
    }
}

/// Draws `chart`'s series and their legend on `plot`, whatever its axes.
fn draw_series<'a, X, Y>(
    plot: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    chart: &Chart,
) -> Result<(), DrawingAreaErrorKind<<BitMapBackend<'a> as DrawingBackend>::ErrorType>>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    for series in &chart.series {
        let points = series.points.clone();
        match series.look {
            Look::Measured(i) => {
                let colour = PALETTE[i % PALETTE.len()];
                plot.draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))?
                    .label(&series.name)
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
                plot.draw_series(points.iter().map(|&p| Circle::new(p, 4, colour.filled())))?;
            }
            Look::Scattered(i) => {
                let colour = PALETTE[i % PALETTE.len()];
                plot.draw_series(points.iter().map(|&p| Circle::new(p, 5, colour.filled())))?
                    .label(&series.name)
                    .legend(move |(x, y)| Circle::new((x + 10, y), 5, colour.filled()));
            }
            Look::Published(i) => {
                let colour = PALETTE[i % PALETTE.len()];
                plot.draw_series(DashedLineSeries::new(points.clone(), 8, 5, colour.stroke_width(2)))?
                    .label(&series.name)
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 8, y)], colour.stroke_width(2)));
                plot.draw_series(points.iter().map(|&p| TriangleMarker::new(p, 5, colour)))?;
            }
            Look::Optimum => {
                plot.draw_series(LineSeries::new(points, BLACK.stroke_width(3)))?
                    .label(&series.name)
                    .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.stroke_width(3)));
            }
        }
    }
    plot.configure_series_labels()
        .position(match chart.legend {
            Legend::UpperRight => SeriesLabelPosition::UpperRight,
            Legend::LowerRight => SeriesLabelPosition::LowerRight,
            Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
        })
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .label_font((FONT, 14))
        .draw()
}

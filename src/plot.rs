//! SVG plots shared by the stages (plotters, SVG backend, built-in font metrics):
//!
//! - [`band_plot`]: several series, each a line with a shaded min–max band (the learning
//!   curves of Figures 8c–10c: mean over trials, band over trials);
//! - [`line_plot`]: several series of lines with markers against a numeric x axis
//!   (Figure 11: walking distance or success rate against the slope angle);
//! - [`scatter_plot`]: 2-D points per group, each group with its bounding box (the CoP
//!   samples of Figures 8a–b);
//! - [`heat_map`]: values over a 2-D grid of labelled cells, a colour scale and the value
//!   written in each cell (Figure 12: success rate over frequency × magnitude).
//!
//! Every plot has a title, axis labels (write the unit in them: "CoP error (cm)") and a
//! legend (the colour scale for the heat map). Bad input (no data, mismatched lengths,
//! non-finite values) is a [`PlotError`], never a panic. Files are written atomically.

use std::path::Path;

use plotters::coord::ranged1d::SegmentValue;
use plotters::prelude::*;

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("plot {title:?}: {message}")]
    BadInput { title: String, message: String },
    #[error("plot {title:?}: drawing failed: {message}")]
    Draw { title: String, message: String },
    #[error(transparent)]
    Write(#[from] crate::artifact::ArtifactError),
}

/// Title and axis labels (with units) of a plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Axes {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Where the legend box goes (move it off the data). Default upper right.
    pub legend: LegendCorner,
}

/// A corner of the plotting area.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegendCorner {
    UpperRight,
    UpperLeft,
    LowerRight,
    LowerLeft,
}

impl Axes {
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Axes {
        Axes {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            legend: LegendCorner::UpperRight,
        }
    }

    /// The same axes with the legend in `corner`.
    pub fn with_legend(mut self, corner: LegendCorner) -> Axes {
        self.legend = corner;
        self
    }
}

/// A line with a min–max band around it (all vectors of the same length).
#[derive(Debug, Clone, PartialEq)]
pub struct BandSeries {
    pub name: String,
    pub x: Vec<f64>,
    /// The line (e.g. the mean over trials).
    pub y: Vec<f64>,
    /// Lower and upper edge of the band (e.g. min and max over trials).
    pub low: Vec<f64>,
    pub high: Vec<f64>,
}

/// A line through points, drawn with markers.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    pub name: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
}

/// A group of 2-D points, drawn as `style` says.
#[derive(Debug, Clone, PartialEq)]
pub struct PointGroup {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub style: PointStyle,
}

/// How a [`PointGroup`] is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointStyle {
    /// Dots.
    Dots,
    /// Dots framed by their bounding box.
    BoundedDots,
    /// A large cross at each point (a target).
    Cross,
    /// A closed outline through the points in order (no dots).
    Outline,
}

/// Values over a grid: `values[row * x_labels.len() + column]`, row 0 at the bottom. A NaN
/// value is a cell without data (drawn grey, labelled "–").
#[derive(Debug, Clone, PartialEq)]
pub struct HeatMap {
    pub x_labels: Vec<String>,
    pub y_labels: Vec<String>,
    pub values: Vec<f64>,
    /// Label of the colour scale, with its unit ("success rate (%)").
    pub value_label: String,
    /// Range of the colour scale; `None`: the data's range.
    pub range: Option<(f64, f64)>,
    /// Decimals of the value written in each cell.
    pub decimals: usize,
}

const SIZE: (u32, u32) = (900, 560);
const FONT: &str = "sans-serif";

/// Line colours: the Tableau 10 palette (distinct, colour-blind friendly enough).
fn colour(i: usize) -> RGBColor {
    const PALETTE: [(u8, u8, u8); 10] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    let (r, g, b) = PALETTE[i % PALETTE.len()];
    RGBColor(r, g, b)
}

/// Viridis, linearly interpolated between five stops; `t` in [0, 1].
fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let pos = t * (STOPS.len() - 1) as f64;
    let i = (pos.floor() as usize).min(STOPS.len() - 2);
    let f = pos - i as f64;
    let lerp = |a: f64, b: f64| (a + (b - a) * f).round() as u8;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    RGBColor(lerp(a.0, b.0), lerp(a.1, b.1), lerp(a.2, b.2))
}

fn bad(axes: &Axes, message: impl Into<String>) -> PlotError {
    PlotError::BadInput {
        title: axes.title.clone(),
        message: message.into(),
    }
}

/// Every series has data, its y and band as long as its x, and only finite values.
fn check_band_series(axes: &Axes, series: &[BandSeries]) -> Result<(), PlotError> {
    if series.is_empty() || series.iter().any(|s| s.x.is_empty()) {
        return Err(bad(axes, "no data to plot"));
    }
    for s in series {
        for (what, v) in [("y", &s.y), ("low", &s.low), ("high", &s.high)] {
            if v.len() != s.x.len() {
                return Err(bad(
                    axes,
                    format!(
                        "series {:?}: {what} has {} values, x has {}",
                        s.name,
                        v.len(),
                        s.x.len()
                    ),
                ));
            }
        }
        for (what, v) in [("x", &s.x), ("y", &s.y), ("low", &s.low), ("high", &s.high)] {
            check_finite(axes, &format!("series {:?} {what}", s.name), v)?;
        }
    }
    Ok(())
}

fn check_finite<'v>(
    axes: &Axes,
    what: &str,
    values: impl IntoIterator<Item = &'v f64>,
) -> Result<(), PlotError> {
    match values.into_iter().find(|v| !v.is_finite()) {
        Some(v) => Err(bad(
            axes,
            format!("{what} contains the non-finite value {v}"),
        )),
        None => Ok(()),
    }
}

/// `[lo, hi]` widened by 5% (or by 1 around a single value) so that nothing sits on the frame.
fn padded(lo: f64, hi: f64) -> (f64, f64) {
    let span = hi - lo;
    if span > 0.0 {
        (lo - 0.05 * span, hi + 0.05 * span)
    } else {
        let pad = if lo != 0.0 { 0.1 * lo.abs() } else { 1.0 };
        (lo - pad, hi + pad)
    }
}

fn extent<'v>(values: impl IntoIterator<Item = &'v f64>) -> (f64, f64) {
    values
        .into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        })
}

/// Renders into a string with `draw`, then writes the file atomically.
fn render(
    path: &Path,
    axes: &Axes,
    size: (u32, u32),
    draw: impl FnOnce(DrawingArea<SVGBackend, plotters::coord::Shift>) -> Result<(), String>,
) -> Result<(), PlotError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        let fail = |message: String| PlotError::Draw {
            title: axes.title.clone(),
            message,
        };
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        draw(root.clone()).map_err(fail)?;
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    crate::artifact::write_bytes_atomic(path, svg.as_bytes())?;
    Ok(())
}

fn e2s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Lines with min–max bands (learning curves).
pub fn band_plot(path: &Path, axes: &Axes, series: &[BandSeries]) -> Result<(), PlotError> {
    band_plot_with_faint(path, axes, series, &[])
}

/// Lines with min–max bands, plus thin faint lines each in the colour of the band series
/// it is paired with (by index): e.g. training episodes beside evaluations.
pub fn band_plot_with_faint(
    path: &Path,
    axes: &Axes,
    series: &[BandSeries],
    faint: &[(usize, Curve)],
) -> Result<(), PlotError> {
    for (_, c) in faint {
        if c.y.len() != c.x.len() {
            return Err(bad(
                axes,
                format!("faint line {:?}: y and x differ in length", c.name),
            ));
        }
        check_finite(
            axes,
            &format!("faint line {:?}", c.name),
            c.x.iter().chain(&c.y),
        )?;
    }
    check_band_series(axes, series)?;
    let x = padded_extent(series.iter().flat_map(|s| &s.x));
    let y = padded_extent(
        series
            .iter()
            .flat_map(|s| s.y.iter().chain(&s.low).chain(&s.high))
            .chain(faint.iter().flat_map(|(_, c)| &c.y)),
    );
    render(path, axes, SIZE, |root| {
        let mut chart = chart(&root, axes, x, y)?;
        // One legend entry for every faint line (each in its method's colour): with one
        // per method the legend would hide the curves.
        for (k, (i, c)) in faint.iter().enumerate() {
            let colour = colour(*i).mix(0.35);
            let drawn = chart
                .draw_series(LineSeries::new(
                    c.x.iter().zip(&c.y).map(|(&x, &y)| (x, y)),
                    colour.stroke_width(1),
                ))
                .map_err(e2s)?;
            if k == 0 {
                let grey = BLACK.mix(0.35);
                drawn
                    .label(format!("{} (faint; each method's in its colour)", c.name))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey));
            }
        }
        for (i, s) in series.iter().enumerate() {
            let c = colour(i);
            let band: Vec<(f64, f64)> =
                s.x.iter()
                    .zip(&s.high)
                    .map(|(&x, &y)| (x, y))
                    .chain(s.x.iter().zip(&s.low).rev().map(|(&x, &y)| (x, y)))
                    .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(band, c.mix(0.2).filled())))
                .map_err(e2s)?;
            chart
                .draw_series(LineSeries::new(
                    s.x.iter().zip(&s.y).map(|(&x, &y)| (x, y)),
                    c.stroke_width(2),
                ))
                .map_err(e2s)?
                .label(format!("{} (band: min–max)", s.name))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        legend(&mut chart, axes.legend)
    })
}

/// Published values with their interval, drawn beside measured curves (a paper's figure).
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    pub name: String,
    /// (x, y, low, high); low = high = y where the source gives no interval.
    pub points: Vec<[f64; 4]>,
}

/// Lines with markers, each with a shaded band (`band_label` names what the band is, e.g.
/// "95% interval"; `None`: no bands, only the lines), and reference points drawn as black
/// diamonds with error bars.
pub fn interval_plot(
    path: &Path,
    axes: &Axes,
    series: &[BandSeries],
    band_label: Option<&str>,
    references: &[Reference],
) -> Result<(), PlotError> {
    check_band_series(axes, series)?;
    for r in references {
        check_finite(
            axes,
            &format!("reference {:?}", r.name),
            r.points.iter().flatten(),
        )?;
    }
    let x = padded_extent(
        series.iter().flat_map(|s| &s.x).chain(
            references
                .iter()
                .flat_map(|r| r.points.iter().map(|p| &p[0])),
        ),
    );
    let y = padded_extent(
        series
            .iter()
            .flat_map(|s| s.y.iter().chain(&s.low).chain(&s.high))
            .chain(
                references
                    .iter()
                    .flat_map(|r| r.points.iter().flat_map(|p| &p[1..])),
            ),
    );
    render(path, axes, SIZE, |root| {
        let mut chart = chart(&root, axes, x, y)?;
        for (i, s) in series.iter().enumerate() {
            let c = colour(i);
            let band: Vec<(f64, f64)> =
                s.x.iter()
                    .zip(&s.high)
                    .map(|(&x, &y)| (x, y))
                    .chain(s.x.iter().zip(&s.low).rev().map(|(&x, &y)| (x, y)))
                    .collect();
            if band_label.is_some() {
                chart
                    .draw_series(std::iter::once(Polygon::new(band, c.mix(0.15).filled())))
                    .map_err(e2s)?;
            }
            let label = match band_label {
                Some(what) => format!("{} (band: {what})", s.name),
                None => s.name.clone(),
            };
            let points: Vec<(f64, f64)> = s.x.iter().zip(&s.y).map(|(&x, &y)| (x, y)).collect();
            chart
                .draw_series(LineSeries::new(points.iter().copied(), c.stroke_width(2)))
                .map_err(e2s)?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(e2s)?;
        }
        for r in references {
            chart
                .draw_series(r.points.iter().map(|p| {
                    PathElement::new(vec![(p[0], p[2]), (p[0], p[3])], BLACK.stroke_width(2))
                }))
                .map_err(e2s)?;
            // Caps of 10 pixels at both ends of each interval.
            chart
                .draw_series(r.points.iter().flat_map(|p| {
                    [p[2], p[3]].map(|y| {
                        EmptyElement::at((p[0], y))
                            + PathElement::new(vec![(-5, 0), (5, 0)], BLACK.stroke_width(2))
                    })
                }))
                .map_err(e2s)?;
            chart
                .draw_series(r.points.iter().map(|p| {
                    EmptyElement::at((p[0], p[1]))
                        + Polygon::new(vec![(0, -6), (6, 0), (0, 6), (-6, 0)], BLACK.filled())
                }))
                .map_err(e2s)?
                .label(r.name.clone())
                .legend(|(x, y)| {
                    Polygon::new(
                        vec![(x + 10, y - 6), (x + 16, y), (x + 10, y + 6), (x + 4, y)],
                        BLACK.filled(),
                    )
                });
        }
        legend(&mut chart, axes.legend)
    })
}

/// Lines with markers against a numeric x axis.
pub fn line_plot(path: &Path, axes: &Axes, series: &[Curve]) -> Result<(), PlotError> {
    if series.is_empty() || series.iter().any(|s| s.x.is_empty()) {
        return Err(bad(axes, "no data to plot"));
    }
    for s in series {
        if s.y.len() != s.x.len() {
            return Err(bad(
                axes,
                format!(
                    "series {:?}: y has {} values, x has {}",
                    s.name,
                    s.y.len(),
                    s.x.len()
                ),
            ));
        }
        check_finite(axes, &format!("series {:?} x", s.name), &s.x)?;
        check_finite(axes, &format!("series {:?} y", s.name), &s.y)?;
    }
    let x = padded_extent(series.iter().flat_map(|s| &s.x));
    let y = padded_extent(series.iter().flat_map(|s| &s.y));
    render(path, axes, SIZE, |root| {
        let mut chart = chart(&root, axes, x, y)?;
        for (i, s) in series.iter().enumerate() {
            let c = colour(i);
            let points: Vec<(f64, f64)> = s.x.iter().zip(&s.y).map(|(&x, &y)| (x, y)).collect();
            chart
                .draw_series(LineSeries::new(points.iter().copied(), c.stroke_width(2)))
                .map_err(e2s)?
                .label(s.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 4, c.filled())))
                .map_err(e2s)?;
        }
        legend(&mut chart, axes.legend)
    })
}

/// Lines on a logarithmic y axis, without markers (loss curves over many epochs). Values
/// at or below 0 sit on the axis' floor.
pub fn log_y_plot(path: &Path, axes: &Axes, series: &[Curve]) -> Result<(), PlotError> {
    if series.is_empty()
        || series
            .iter()
            .any(|s| s.x.is_empty() || s.y.len() != s.x.len())
    {
        return Err(bad(
            axes,
            "no data to plot, or x and y of different lengths",
        ));
    }
    for s in series {
        check_finite(axes, &format!("series {:?} x", s.name), &s.x)?;
        check_finite(axes, &format!("series {:?} y", s.name), &s.y)?;
    }
    let (lo, hi) = extent(series.iter().flat_map(|s| s.y.iter().filter(|v| **v > 0.0)));
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo * 0.8, hi * 1.25)
    } else if lo.is_finite() {
        (lo * 0.5, lo * 2.0)
    } else {
        (1e-8, 1.0)
    };
    let x = padded_extent(series.iter().flat_map(|s| &s.x));
    render(path, axes, SIZE, |root| {
        let mut chart = builder(&root, axes)
            .build_cartesian_2d(x, (lo..hi).log_scale())
            .map_err(e2s)?;
        let mut mesh = chart.configure_mesh();
        style_mesh(&mut mesh, axes);
        mesh.draw().map_err(e2s)?;
        for (i, s) in series.iter().enumerate() {
            let c = colour(i);
            let points = s.x.iter().zip(&s.y).map(|(&x, &y)| (x, y.max(lo)));
            chart
                .draw_series(LineSeries::new(points, c.stroke_width(2)))
                .map_err(e2s)?
                .label(s.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(axes.legend.position())
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 14))
            .draw()
            .map_err(e2s)
    })
}

/// Point groups with their bounding boxes.
pub fn scatter_plot(path: &Path, axes: &Axes, groups: &[PointGroup]) -> Result<(), PlotError> {
    if groups.is_empty() || groups.iter().all(|g| g.points.is_empty()) {
        return Err(bad(axes, "no points to plot"));
    }
    for g in groups {
        check_finite(
            axes,
            &format!("group {:?}", g.name),
            g.points.iter().flat_map(|(x, y)| [x, y]),
        )?;
    }
    let x = padded_extent(groups.iter().flat_map(|g| g.points.iter().map(|p| &p.0)));
    let y = padded_extent(groups.iter().flat_map(|g| g.points.iter().map(|p| &p.1)));
    render(path, axes, SIZE, |root| {
        let mut chart = chart(&root, axes, x, y)?;
        for (i, g) in groups.iter().enumerate() {
            let c = colour(i);
            match g.style {
                PointStyle::Dots | PointStyle::BoundedDots => {
                    chart
                        .draw_series(
                            g.points
                                .iter()
                                .map(|&p| Circle::new(p, 3, c.mix(0.7).filled())),
                        )
                        .map_err(e2s)?
                        .label(if g.style == PointStyle::BoundedDots {
                            format!("{} (box: bounds)", g.name)
                        } else {
                            g.name.clone()
                        })
                        .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
                }
                PointStyle::Cross => {
                    chart
                        .draw_series(
                            g.points
                                .iter()
                                .map(|&p| Cross::new(p, 8, c.stroke_width(3))),
                        )
                        .map_err(e2s)?
                        .label(g.name.clone())
                        .legend(move |(x, y)| Cross::new((x + 10, y), 5, c.stroke_width(2)));
                }
                PointStyle::Outline => {
                    let mut ring = g.points.clone();
                    if let Some(&p) = g.points.first() {
                        ring.push(p);
                    }
                    chart
                        .draw_series(std::iter::once(PathElement::new(ring, c.stroke_width(1))))
                        .map_err(e2s)?
                        .label(g.name.clone())
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(1))
                        });
                }
            }
            if g.style == PointStyle::BoundedDots && !g.points.is_empty() {
                let (x0, x1) = extent(g.points.iter().map(|p| &p.0));
                let (y0, y1) = extent(g.points.iter().map(|p| &p.1));
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0, y0), (x1, y1)],
                        c.stroke_width(2),
                    )))
                    .map_err(e2s)?;
            }
        }
        legend(&mut chart, axes.legend)
    })
}

/// A heat map with a colour scale and the value in every cell.
pub fn heat_map(path: &Path, axes: &Axes, map: &HeatMap) -> Result<(), PlotError> {
    let (nx, ny) = (map.x_labels.len(), map.y_labels.len());
    if nx == 0 || ny == 0 {
        return Err(bad(axes, "the grid has no cells"));
    }
    if map.values.len() != nx * ny {
        return Err(bad(
            axes,
            format!(
                "{} values for a grid of {nx} × {ny} cells",
                map.values.len()
            ),
        ));
    }
    if map.values.iter().any(|v| v.is_infinite()) {
        return Err(bad(axes, "values contain an infinity"));
    }
    let range = colour_range(axes, map)?;
    render(path, axes, (SIZE.0 + 130, SIZE.1), |root| {
        let (main, scale) = root.split_horizontally(SIZE.0);
        draw_cells(&main, axes, map, range)?;
        draw_colour_scale(&scale, &map.value_label, range)
    })
}

/// The values' range the colours span: the map's own, else the finite values' extent.
fn colour_range(axes: &Axes, map: &HeatMap) -> Result<(f64, f64), PlotError> {
    match map.range {
        Some((lo, hi)) if lo.is_finite() && hi.is_finite() && lo < hi => Ok((lo, hi)),
        Some((lo, hi)) => Err(bad(
            axes,
            format!("colour range [{lo}, {hi}] is empty or not finite"),
        )),
        None => {
            let (lo, hi) = extent(map.values.iter().filter(|v| v.is_finite()));
            Ok(if !lo.is_finite() {
                (0.0, 1.0)
            } else if lo == hi {
                padded(lo, hi)
            } else {
                (lo, hi)
            })
        }
    }
}

/// The labelled grid, each cell filled with its colour and its value written in it.
fn draw_cells(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    axes: &Axes,
    map: &HeatMap,
    (lo, hi): (f64, f64),
) -> Result<(), String> {
    let (nx, ny) = (map.x_labels.len(), map.y_labels.len());
    let t = |v: f64| (v - lo) / (hi - lo);
    let mut chart = builder(area, axes)
        // An integer range is inclusive as a discrete axis: 0..n-1 gives n segments.
        .build_cartesian_2d((0..nx - 1).into_segmented(), (0..ny - 1).into_segmented())
        .map_err(e2s)?;
    let label = |labels: &[String], v: &SegmentValue<usize>| match v {
        SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => {
            labels.get(*i).cloned().unwrap_or_default()
        }
        SegmentValue::Last => String::new(),
    };
    let x_fmt = |v: &SegmentValue<usize>| label(&map.x_labels, v);
    let y_fmt = |v: &SegmentValue<usize>| label(&map.y_labels, v);
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(nx)
        .y_labels(ny)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .x_desc(&axes.x_label)
        .y_desc(&axes.y_label)
        .axis_desc_style((FONT, 18))
        .label_style((FONT, 14))
        .draw()
        .map_err(e2s)?;
    let centred =
        TextStyle::from((FONT, 13).into_font()).pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Center,
        ));
    for row in 0..ny {
        for col in 0..nx {
            let v = map.values[row * nx + col];
            let fill = if v.is_nan() {
                RGBColor(200, 200, 200)
            } else {
                viridis(t(v))
            };
            let cell = [
                (SegmentValue::Exact(col), SegmentValue::Exact(row)),
                (SegmentValue::Exact(col + 1), SegmentValue::Exact(row + 1)),
            ];
            chart
                .draw_series(std::iter::once(Rectangle::new(cell, fill.filled())))
                .map_err(e2s)?;
            let text = if v.is_nan() {
                "–".to_string()
            } else {
                format!("{v:.*}", map.decimals)
            };
            // Dark text on the light end of the scale, light text on the dark end.
            let ink = if !v.is_nan() && t(v) < 0.6 {
                WHITE
            } else {
                BLACK
            };
            chart
                .draw_series(std::iter::once(Text::new(
                    text,
                    (SegmentValue::CenterOf(col), SegmentValue::CenterOf(row)),
                    centred.color(&ink),
                )))
                .map_err(e2s)?;
        }
    }
    Ok(())
}

/// The colour scale: a vertical gradient with its range and label.
fn draw_colour_scale(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    value_label: &str,
    (lo, hi): (f64, f64),
) -> Result<(), String> {
    let mut bar = ChartBuilder::on(area)
        .margin_top(60)
        .margin_bottom(62)
        .margin_right(20)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(e2s)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(value_label)
        .axis_desc_style((FONT, 14))
        .label_style((FONT, 12))
        .draw()
        .map_err(e2s)?;
    const STEPS: usize = 64;
    bar.draw_series((0..STEPS).map(|k| {
        let (a, b) = (k as f64 / STEPS as f64, (k + 1) as f64 / STEPS as f64);
        Rectangle::new(
            [(0.0, lo + a * (hi - lo)), (1.0, lo + b * (hi - lo))],
            viridis((a + b) / 2.0).filled(),
        )
    }))
    .map_err(e2s)?;
    Ok(())
}

fn padded_extent<'v>(values: impl IntoIterator<Item = &'v f64>) -> std::ops::Range<f64> {
    let (lo, hi) = extent(values);
    let (lo, hi) = padded(lo, hi);
    lo..hi
}

type Chart2d<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn chart<'a, 'b: 'a>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    axes: &Axes,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> Result<Chart2d<'a, 'b>, String> {
    let mut chart = builder(root, axes).build_cartesian_2d(x, y).map_err(e2s)?;
    let mut mesh = chart.configure_mesh();
    style_mesh(&mut mesh, axes);
    mesh.draw().map_err(e2s)?;
    Ok(chart)
}

/// The title and label areas every plot with axes has.
fn builder<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    axes: &Axes,
) -> ChartBuilder<'a, 'b, SVGBackend<'b>> {
    let mut builder = ChartBuilder::on(root);
    builder
        .caption(&axes.title, (FONT, 24))
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(70);
    builder
}

/// Axis descriptions, fonts and the light grid of every plot with axes.
fn style_mesh<X: Ranged, Y: Ranged>(
    mesh: &mut plotters::chart::MeshStyle<'_, '_, X, Y, SVGBackend<'_>>,
    axes: &Axes,
) {
    mesh.x_desc(&axes.x_label)
        .y_desc(&axes.y_label)
        .axis_desc_style((FONT, 18))
        .label_style((FONT, 14))
        .light_line_style(RGBColor(235, 235, 235));
}

impl LegendCorner {
    fn position(self) -> SeriesLabelPosition {
        match self {
            LegendCorner::UpperRight => SeriesLabelPosition::UpperRight,
            LegendCorner::UpperLeft => SeriesLabelPosition::UpperLeft,
            LegendCorner::LowerRight => SeriesLabelPosition::LowerRight,
            LegendCorner::LowerLeft => SeriesLabelPosition::LowerLeft,
        }
    }
}

fn legend<'a, 'b: 'a>(chart: &mut Chart2d<'a, 'b>, corner: LegendCorner) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(corner.position())
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 14))
        .draw()
        .map_err(e2s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Parses the SVG as XML (fails on malformed markup) and returns its text content.
    fn svg_text(path: &Path) -> String {
        let file = std::fs::File::open(path).unwrap();
        let mut root = None;
        let mut text = String::new();
        for event in xml::reader::EventReader::new(std::io::BufReader::new(file)) {
            match event.expect("well-formed XML") {
                xml::reader::XmlEvent::StartElement { name, .. } if root.is_none() => {
                    root = Some(name.local_name)
                }
                xml::reader::XmlEvent::Characters(t) => {
                    text.push_str(&t);
                    text.push('\n');
                }
                _ => {}
            }
        }
        assert_eq!(root.as_deref(), Some("svg"));
        text
    }

    fn has_all(text: &str, needles: &[&str]) {
        for n in needles {
            assert!(text.contains(n), "{n:?} missing from the SVG text:\n{text}");
        }
    }

    #[test]
    fn band_plot_writes_a_valid_svg_with_title_axes_and_legend() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("curves.svg");
        let x: Vec<f64> = (0..50).map(f64::from).collect();
        let scale = |name: &str| if name == "hrl" { 5.0 } else { 15.0 };
        let series = ["hrl", "model-based"].map(|name| BandSeries {
            name: name.into(),
            x: x.clone(),
            y: x.iter().map(|v| 3.0 * (-v / scale(name)).exp()).collect(),
            low: x.iter().map(|v| 2.0 * (-v / scale(name)).exp()).collect(),
            high: x.iter().map(|v| 4.0 * (-v / scale(name)).exp()).collect(),
        });
        let axes = Axes::new("Uphill learning curves", "episode", "CoP error (cm)");
        band_plot(&path, &axes, &series).unwrap();
        has_all(
            &svg_text(&path),
            &[
                "Uphill learning curves",
                "episode",
                "CoP error (cm)",
                "hrl",
                "model-based",
            ],
        );
        // The bands are filled polygons.
        assert!(std::fs::read_to_string(&path).unwrap().contains("<polygon"));
    }

    #[test]
    fn line_plot_writes_a_valid_svg_with_markers() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("distance.svg");
        let angles = vec![0.0, 4.0, 6.0, 10.0, 12.0, 15.0];
        let series = [
            Curve {
                name: "hrl".into(),
                x: angles.clone(),
                y: vec![2.0, 2.0, 1.9, 1.7, 1.2, 0.5],
            },
            Curve {
                name: "nominal".into(),
                x: angles,
                y: vec![2.0, 1.5, 0.9, 0.3, 0.1, 0.0],
            },
        ];
        let axes = Axes::new("Static uphill", "slope (°)", "walking distance (m)")
            .with_legend(LegendCorner::LowerLeft);
        line_plot(&path, &axes, &series).unwrap();
        has_all(
            &svg_text(&path),
            &[
                "Static uphill",
                "slope (°)",
                "walking distance (m)",
                "nominal",
            ],
        );
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(svg.matches("<circle").count() >= 12, "one marker per point");
    }

    #[test]
    fn scatter_plot_writes_points_and_bounding_boxes() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cop.svg");
        let groups = [
            PointGroup {
                name: "first episode".into(),
                points: (0..30)
                    .map(|i| (f64::from(i).sin(), f64::from(i).cos()))
                    .collect(),
                style: PointStyle::BoundedDots,
            },
            PointGroup {
                name: "desired CoP".into(),
                points: vec![(0.0, 0.0)],
                style: PointStyle::Cross,
            },
            PointGroup {
                name: "sensors".into(),
                points: vec![(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)],
                style: PointStyle::Outline,
            },
        ];
        let axes = Axes::new("Left foot CoP", "x (cm)", "y (cm)");
        scatter_plot(&path, &axes, &groups).unwrap();
        has_all(
            &svg_text(&path),
            &[
                "Left foot CoP",
                "x (cm)",
                "y (cm)",
                "first episode",
                "desired CoP",
            ],
        );
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(svg.matches("<circle").count() >= 30);
        has_all(&svg_text(&path), &["sensors"]);
        assert!(svg.contains("<rect"), "bounding box");
    }

    #[test]
    fn heat_map_writes_cells_labels_and_colour_scale() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("grid.svg");
        let map = HeatMap {
            x_labels: vec!["0.025".into(), "0.125".into(), "0.25".into()],
            y_labels: vec!["1".into(), "8".into()],
            values: vec![100.0, 87.5, 40.0, 95.0, f64::NAN, 12.25],
            value_label: "success rate (%)".into(),
            range: Some((0.0, 100.0)),
            decimals: 1,
        };
        let axes = Axes::new("Rotating platform", "frequency (Hz)", "magnitude (°)");
        heat_map(&path, &axes, &map).unwrap();
        has_all(
            &svg_text(&path),
            &[
                "Rotating platform",
                "frequency (Hz)",
                "magnitude (°)",
                "success rate (%)",
                "0.125",
                "8",
                "87.5",
                "12.2",
                "–",
            ],
        );
    }

    #[test]
    fn bad_plot_input_is_an_error_not_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.svg");
        let axes = Axes::new("t", "x", "y");
        assert!(band_plot(&path, &axes, &[]).is_err());
        let short = BandSeries {
            name: "a".into(),
            x: vec![0.0, 1.0],
            y: vec![0.0],
            low: vec![0.0, 1.0],
            high: vec![0.0, 1.0],
        };
        let err = band_plot(&path, &axes, &[short]).unwrap_err().to_string();
        assert!(err.contains("y has 1 values, x has 2"), "{err}");
        let nan = Curve {
            name: "a".into(),
            x: vec![0.0, 1.0],
            y: vec![0.0, f64::NAN],
        };
        assert!(line_plot(&path, &axes, &[nan])
            .unwrap_err()
            .to_string()
            .contains("NaN"));
        let empty = PointGroup {
            name: "a".into(),
            points: vec![],
            style: PointStyle::BoundedDots,
        };
        assert!(scatter_plot(&path, &axes, &[empty]).is_err());
        let map = HeatMap {
            x_labels: vec!["a".into()],
            y_labels: vec!["b".into()],
            values: vec![1.0, 2.0],
            value_label: "v".into(),
            range: None,
            decimals: 0,
        };
        assert!(heat_map(&path, &axes, &map)
            .unwrap_err()
            .to_string()
            .contains("2 values"));
        // A single cell with a constant value is fine.
        let one = HeatMap {
            values: vec![1.0],
            ..map
        };
        heat_map(&path, &axes, &one).unwrap();
        // A constant series still gets a non-empty axis range.
        let flat = Curve {
            name: "a".into(),
            x: vec![1.0],
            y: vec![5.0],
        };
        line_plot(&path, &axes, &[flat]).unwrap();
        assert!(!path.with_extension("tmp").exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}

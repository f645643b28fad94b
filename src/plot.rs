//! The PNG figures of `dme eval` and `dme train`, drawn with plotters: grouped bars with
//! 95 % confidence intervals (distance per map and method, the paper's Figure 2), lines
//! with error bars (distance against the number of robots, Figure 3), and a training run's
//! curves. The figures take plain numbers, so the commands share them without depending on
//! each other.
//!
//! Text is drawn with the DejaVu Sans font shipped in `assets/fonts/` (plotters' ab_glyph
//! backend has no system fonts), registered once under the family name `sans-serif`.

use anyhow::{Context, Result, anyhow};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;
use shared::config::PolicyKind;
use std::path::Path;
use std::sync::OnceLock;

/// DejaVu Sans (Bitstream Vera licence, see `assets/fonts/LICENSE`).
const FONT_BYTES: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
/// The family name the font is registered under (plotters' default family).
const FONT: &str = "sans-serif";

/// Size of the bar figure in pixels.
const DISTANCE_SIZE: (u32, u32) = (1600, 800);
/// Size of the line figure in pixels.
const SCALING_SIZE: (u32, u32) = (1200, 800);
/// Font size of the title, in pixels.
const TITLE_PX: u32 = 34;
/// Font size of the subtitle.
const SUBTITLE_PX: u32 = 24;
/// Font size of the axis descriptions.
const AXIS_DESC_PX: u32 = 26;
/// Font size of the tick labels.
const LABEL_PX: u32 = 22;
/// Font size of the legend.
const LEGEND_PX: u32 = 22;
/// Space above the title, in pixels.
const TOP_MARGIN_PX: u32 = 16;
/// Margin around the chart, in pixels.
const CHART_MARGIN_PX: u32 = 24;
/// Height of the x label area and width of the y label area, in pixels.
const X_LABEL_AREA_PX: u32 = 70;
const Y_LABEL_AREA_PX: u32 = 100;
/// Padding inside the legend box, in pixels.
const LEGEND_MARGIN_PX: u32 = 12;
/// Legend swatch of a bar: width and half height, in pixels.
const SWATCH_WIDTH_PX: i32 = 20;
const SWATCH_HALF_HEIGHT_PX: i32 = 8;
/// Legend swatch of a line: length, in pixels.
const LINE_SWATCH_PX: i32 = 24;
/// Stroke widths of lines and of whiskers, in pixels.
const LINE_WIDTH_PX: u32 = 3;
const WHISKER_WIDTH_PX: u32 = 2;
/// Width of an error bar's caps (and diameter of its marker) in the line figure.
const ERROR_BAR_CAP_PX: u32 = 12;
/// Colour of the subtitle.
const SUBTITLE_GREY: RGBColor = RGBColor(90, 90, 90);
/// Colour of the grid lines at the labelled ticks (the finer grid is not drawn).
const GRID_GREY: RGBColor = RGBColor(225, 225, 225);
/// Opacity of the legend's white background.
const LEGEND_OPACITY: f64 = 0.9;
/// Fraction of a map's slot the bars of its group fill.
const GROUP_WIDTH: f64 = 0.8;
/// Fraction of a bar's slot it fills (the rest is a gap to its neighbour).
const BAR_FILL: f64 = 0.88;
/// Half-width of a whisker's caps as a fraction of the bar width.
const CAP_FRACTION: f64 = 0.25;
/// Headroom above the highest error bar, for the legend.
const HEADROOM: f64 = 1.35;
/// Horizontal offset between the methods' points in the line figure (x units).
const SCALING_DODGE: f64 = 0.06;
/// How close to an integer an axis position must be to get a category label.
const INTEGER_TOLERANCE: f64 = 1e-6;

/// The chart type of both figures.
type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
/// A drawing area of a figure.
type Area<'b> = DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>;

/// Registers the font once; later calls return the first result.
fn register_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!("the bundled DejaVu Sans font could not be read"))
    }
}

/// The colour of a method, the same in every figure (Okabe-Ito palette, colour-blind safe).
pub fn policy_colour(policy: PolicyKind) -> RGBColor {
    match policy {
        PolicyKind::DmeDrl => RGBColor(0, 114, 178),
        PolicyKind::Maddpg => RGBColor(230, 159, 0),
        PolicyKind::Rf => RGBColor(153, 153, 153),
        PolicyKind::Nf => RGBColor(0, 158, 115),
        PolicyKind::Utility => RGBColor(204, 121, 167),
        PolicyKind::NfSector => RGBColor(213, 94, 0),
    }
}

/// One panel of a training curve: episodes on x from 0 to `x_max`, `y` with `y_decimals`
/// decimals on its labels, the shared fonts and grid.
fn curve_panel<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    x_max: f64,
    y: std::ops::Range<f64>,
    y_desc: &str,
    y_decimals: usize,
) -> Result<ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>> {
    let mut chart = drawing(
        ChartBuilder::on(area)
            .margin(CHART_MARGIN_PX)
            .x_label_area_size(X_LABEL_AREA_PX)
            .y_label_area_size(Y_LABEL_AREA_PX)
            .build_cartesian_2d(0.0..x_max, y),
    )?;
    drawing(
        chart
            .configure_mesh()
            .x_desc("training episode")
            .y_desc(y_desc)
            .axis_desc_style((FONT, AXIS_DESC_PX))
            .label_style((FONT, LABEL_PX))
            .bold_line_style(GRID_GREY)
            .light_line_style(TRANSPARENT)
            .y_label_formatter(&|v| format!("{v:.y_decimals$}"))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .draw(),
    )?;
    Ok(chart)
}

/// Maps a plotters drawing error into anyhow.
fn drawing<T, E: std::fmt::Display>(r: std::result::Result<T, E>) -> Result<T> {
    r.map_err(|e| anyhow!("drawing: {e}"))
}

/// A mean with the half-width of its 95 % confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The mean.
    pub mean: f64,
    /// Half-width of the 95 % confidence interval; `None` draws no whisker.
    pub ci95: Option<f64>,
}

impl Estimate {
    /// The interval `(mean - ci95, mean + ci95)`, or the mean twice without one.
    fn interval(&self) -> (f64, f64) {
        let half = self.ci95.unwrap_or(0.0);
        (self.mean - half, self.mean + half)
    }
}

/// One method's values: one per category (bars) or per x position (lines), `None` where
/// it has none.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// The method (it gives the colour and the legend entry).
    pub policy: PolicyKind,
    /// The values, by position.
    pub values: Vec<Option<Estimate>>,
}

/// The words of a figure.
#[derive(Debug, Clone, Copy)]
pub struct FigureText<'a> {
    /// The title.
    pub title: &'a str,
    /// A smaller second line under the title (what the error bars are).
    pub subtitle: &'a str,
    /// Description of the x axis.
    pub x_desc: &'a str,
    /// Description of the y axis.
    pub y_desc: &'a str,
}

/// Fills the figure white, draws title and subtitle, and returns the area left for the
/// chart.
fn frame<'b>(root: &Area<'b>, text: FigureText<'_>) -> Result<Area<'b>> {
    drawing(root.fill(&WHITE))?;
    let body = drawing(
        root.margin(TOP_MARGIN_PX, 0, 0, 0)
            .titled(text.title, (FONT, TITLE_PX)),
    )?;
    let subtitle_style = TextStyle::from((FONT, SUBTITLE_PX).into_font()).color(&SUBTITLE_GREY);
    drawing(body.titled(text.subtitle, subtitle_style))
}

/// The chart of a figure: white, margins and label areas as every figure has them.
fn chart<'a, 'b>(body: &'a Area<'b>, x: std::ops::Range<f64>, y_top: f64) -> Result<Chart<'a, 'b>> {
    drawing(
        ChartBuilder::on(body)
            .margin(CHART_MARGIN_PX)
            .x_label_area_size(X_LABEL_AREA_PX)
            .y_label_area_size(Y_LABEL_AREA_PX)
            .build_cartesian_2d(x, 0.0..y_top),
    )
}

/// The axes, tick labels and grid; `x_label` names the tick at each x position.
fn mesh(chart: &mut Chart<'_, '_>, axes: Axes<'_>) -> Result<()> {
    let label = |x: &f64| {
        let i = x.round();
        if (x - i).abs() < INTEGER_TOLERANCE {
            (axes.x_label)(i as i64)
        } else {
            String::new()
        }
    };
    let mut mesh = chart.configure_mesh();
    if !axes.x_grid {
        mesh.disable_x_mesh();
    }
    drawing(
        mesh.x_labels(axes.x_ticks)
            .x_label_formatter(&label)
            .y_label_formatter(&|y| format!("{y:.0}"))
            .x_desc(axes.x_desc)
            .y_desc(axes.y_desc)
            .axis_desc_style((FONT, AXIS_DESC_PX))
            .label_style((FONT, LABEL_PX))
            .bold_line_style(GRID_GREY)
            .light_line_style(TRANSPARENT)
            .draw(),
    )
}

/// How a figure's axes look.
struct Axes<'a> {
    /// Description of the x axis.
    x_desc: &'a str,
    /// Description of the y axis.
    y_desc: &'a str,
    /// How many ticks to ask plotters for along x.
    x_ticks: usize,
    /// Vertical grid lines.
    x_grid: bool,
    /// The label of the tick at integer position `i`.
    x_label: &'a dyn Fn(i64) -> String,
}

/// The legend box in the upper right corner.
fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>) -> Result<()> {
    legend_at(chart, SeriesLabelPosition::UpperRight)
}

/// The legend box of any chart, at `position`.
fn legend_at<'a, 'b: 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, CT>,
    position: SeriesLabelPosition,
) -> Result<()> {
    drawing(
        chart
            .configure_series_labels()
            .position(position)
            .background_style(WHITE.mix(LEGEND_OPACITY))
            .border_style(BLACK)
            .label_font((FONT, LEGEND_PX))
            .margin(LEGEND_MARGIN_PX)
            .draw(),
    )
}

/// The dashed horizontal line of nearest frontier's level `y` across a curve panel.
fn nf_line<'a, 'b: 'a>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    y: f64,
    x_max: f64,
) -> Result<()> {
    let nf_colour = policy_colour(PolicyKind::Nf);
    drawing(chart.draw_series(DashedLineSeries::new(
        vec![(0.0, y), (x_max, y)],
        12,
        8,
        nf_colour.stroke_width(LINE_WIDTH_PX),
    )))?
    .label("nf (same maps and starts)")
    .legend(move |(x, y)| {
        PathElement::new(
            vec![(x, y), (x + LINE_SWATCH_PX, y)],
            nf_colour.stroke_width(LINE_WIDTH_PX),
        )
    });
    Ok(())
}

/// The top of the y axis: the highest interval end plus headroom for the legend.
fn y_top<'s>(estimates: impl Iterator<Item = &'s Estimate>) -> f64 {
    estimates
        .map(|s| s.interval().1)
        .fold(0.0, f64::max)
        .max(1.0)
        * HEADROOM
}

/// Grouped bars (the paper's Figure 2): one group per category along x, labelled
/// `categories[i]`, one bar per series with its 95 % CI as a whisker.
pub fn bar_figure(
    series: &[Series],
    categories: &[String],
    text: FigureText<'_>,
    path: &Path,
) -> Result<()> {
    register_font()?;
    let n_categories = categories.len();
    let n_series = series.len().max(1);
    let root = BitMapBackend::new(path, DISTANCE_SIZE).into_drawing_area();
    let body = frame(&root, text)?;
    let mut chart = chart(
        &body,
        -0.5..(n_categories as f64 - 0.5),
        y_top(series.iter().flat_map(|s| s.values.iter().flatten())),
    )?;
    let x_label = |i: i64| {
        usize::try_from(i)
            .ok()
            .and_then(|i| categories.get(i).cloned())
            .unwrap_or_default()
    };
    mesh(
        &mut chart,
        Axes {
            x_desc: text.x_desc,
            y_desc: text.y_desc,
            x_ticks: n_categories + 1,
            x_grid: false,
            x_label: &x_label,
        },
    )?;
    let bar_width = GROUP_WIDTH / n_series as f64;
    let gap = bar_width * (1.0 - BAR_FILL) / 2.0;
    let cap = bar_width * CAP_FRACTION;
    let whisker = BLACK.stroke_width(WHISKER_WIDTH_PX);
    for (j, one) in series.iter().enumerate() {
        let colour = policy_colour(one.policy);
        let left = |i: usize| i as f64 - GROUP_WIDTH / 2.0 + j as f64 * bar_width;
        let bars = one.values.iter().enumerate().filter_map(|(i, value)| {
            value.map(|s| {
                Rectangle::new(
                    [(left(i) + gap, 0.0), (left(i) + bar_width - gap, s.mean)],
                    colour.filled(),
                )
            })
        });
        drawing(chart.draw_series(bars))?
            .label(one.policy.name())
            .legend(move |(x, y)| {
                Rectangle::new(
                    [
                        (x, y - SWATCH_HALF_HEIGHT_PX),
                        (x + SWATCH_WIDTH_PX, y + SWATCH_HALF_HEIGHT_PX),
                    ],
                    colour.filled(),
                )
            });
        let whiskers = one.values.iter().enumerate().filter_map(|(i, value)| {
            let s = (*value)?;
            s.ci95?;
            let (lo, hi) = s.interval();
            let lo = lo.max(0.0);
            let x = left(i) + bar_width / 2.0;
            Some([
                PathElement::new(vec![(x, lo), (x, hi)], whisker),
                PathElement::new(vec![(x - cap, lo), (x + cap, lo)], whisker),
                PathElement::new(vec![(x - cap, hi), (x + cap, hi)], whisker),
            ])
        });
        drawing(chart.draw_series(whiskers.flatten()))?;
    }
    legend(&mut chart)?;
    drawing(root.present()).with_context(|| format!("writing {}", path.display()))
}

/// Lines with error bars (the paper's Figure 3): one line per series over the integer x
/// positions `xs` (team sizes), with 95 % CIs.
pub fn line_figure(xs: &[u32], series: &[Series], text: FigureText<'_>, path: &Path) -> Result<()> {
    register_font()?;
    let x_max = xs.iter().copied().max().unwrap_or(1);
    let x_min = xs.iter().copied().min().unwrap_or(1);
    let root = BitMapBackend::new(path, SCALING_SIZE).into_drawing_area();
    let body = frame(&root, text)?;
    let mut chart = chart(
        &body,
        (f64::from(x_min) - 0.5)..(f64::from(x_max) + 0.5),
        y_top(series.iter().flat_map(|s| s.values.iter().flatten())),
    )?;
    let x_label = |i: i64| if i >= 1 { i.to_string() } else { String::new() };
    mesh(
        &mut chart,
        Axes {
            x_desc: text.x_desc,
            y_desc: text.y_desc,
            x_ticks: (x_max - x_min + 2) as usize,
            x_grid: true,
            x_label: &x_label,
        },
    )?;
    let n_series = series.len();
    for (j, one) in series.iter().enumerate() {
        let colour = policy_colour(one.policy);
        let dodge = (j as f64 - (n_series as f64 - 1.0) / 2.0) * SCALING_DODGE;
        let points: Vec<(f64, f64, (f64, f64))> = xs
            .iter()
            .zip(&one.values)
            .filter_map(|(&x, value)| value.map(|c| (f64::from(x) + dodge, c.mean, c.interval())))
            .collect();
        drawing(chart.draw_series(LineSeries::new(
            points.iter().map(|&(x, y, _)| (x, y)),
            colour.stroke_width(LINE_WIDTH_PX),
        )))?
        .label(one.policy.name())
        .legend(move |(x, y)| {
            PathElement::new(
                vec![(x, y), (x + LINE_SWATCH_PX, y)],
                colour.stroke_width(LINE_WIDTH_PX),
            )
        });
        drawing(chart.draw_series(points.iter().map(|&(x, y, (lo, hi))| {
            ErrorBar::new_vertical(
                x,
                lo.max(0.0),
                y,
                hi,
                colour.filled().stroke_width(WHISKER_WIDTH_PX),
                ERROR_BAR_CAP_PX,
            )
        })))?;
    }
    legend(&mut chart)?;
    drawing(root.present()).with_context(|| format!("writing {}", path.display()))
}

/// A training run's curves, for the figure shipped with a checkpoint.
#[derive(Debug, Clone)]
pub struct TrainingCurve {
    /// The policy trained.
    pub policy: PolicyKind,
    /// (episode, episodic return, mean over robots).
    pub returns: Vec<(f64, f64)>,
    /// (episode, geometric mean over the validation episodes of the team distance divided
    /// by nearest frontier's on the same episode).
    pub eval: Vec<(f64, f64)>,
    /// Nearest frontier on the same scale (1).
    pub nf_reference: Option<f64>,
}

/// Episodes in the moving average of the return curve.
const RETURN_WINDOW: usize = 50;
/// Size of the training figure in pixels.
const TRAINING_SIZE: (u32, u32) = (1400, 1000);

/// The training figure: the moving-average episodic return (top) and the held-out
/// evaluation distance against the nearest-frontier baseline (bottom).
pub fn training_figure(c: &TrainingCurve, title: &str, path: &Path) -> Result<()> {
    register_font()?;
    let root = BitMapBackend::new(path, TRAINING_SIZE).into_drawing_area();
    drawing(root.fill(&WHITE))?;
    let body = drawing(
        root.margin(TOP_MARGIN_PX, 0, 0, 0)
            .titled(title, (FONT, TITLE_PX)),
    )?;
    let panels = body.split_evenly((2, 1));
    let colour = policy_colour(c.policy);
    let x_max = c
        .returns
        .iter()
        .chain(&c.eval)
        .map(|p| p.0)
        .fold(1.0, f64::max);
    // Top: returns.
    let smoothed: Vec<(f64, f64)> = c
        .returns
        .iter()
        .enumerate()
        .map(|(i, &(e, _))| {
            let lo = i.saturating_sub(RETURN_WINDOW - 1);
            let w = &c.returns[lo..=i];
            (e, w.iter().map(|p| p.1).sum::<f64>() / w.len() as f64)
        })
        .collect();
    let (r_lo, r_hi) = c
        .returns
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.1), hi.max(p.1))
        });
    let (r_lo, r_hi) = if r_lo.is_finite() {
        (r_lo.min(0.0), r_hi * HEADROOM)
    } else {
        (0.0, 1.0)
    };
    let mut top = curve_panel(
        &panels[0],
        x_max,
        r_lo..r_hi,
        "episodic return (mean over robots)",
        1,
    )?;
    drawing(
        top.draw_series(
            c.returns
                .iter()
                .map(|&(x, y)| Circle::new((x, y), 1, colour.mix(0.25).filled())),
        ),
    )?
    .label("per episode")
    .legend(move |(x, y)| Circle::new((x + LINE_SWATCH_PX / 2, y), 3, colour.mix(0.4).filled()));
    drawing(top.draw_series(LineSeries::new(
        smoothed,
        colour.stroke_width(LINE_WIDTH_PX),
    )))?
    .label(format!("moving average over {RETURN_WINDOW} episodes"))
    .legend(move |(x, y)| {
        PathElement::new(
            vec![(x, y), (x + LINE_SWATCH_PX, y)],
            colour.stroke_width(LINE_WIDTH_PX),
        )
    });
    legend_at(&mut top, SeriesLabelPosition::LowerRight)?;
    // Bottom: validation distance relative to nearest frontier.
    let d_hi = c
        .eval
        .iter()
        .map(|p| p.1)
        .chain(c.nf_reference)
        .fold(1.0, f64::max)
        * HEADROOM;
    let mut bottom = curve_panel(
        &panels[1],
        x_max,
        0.0..d_hi,
        "validation distance / nf's (geometric mean)",
        0,
    )?;
    drawing(bottom.draw_series(
        LineSeries::new(c.eval.clone(), colour.stroke_width(LINE_WIDTH_PX)).point_size(5),
    ))?
    .label(c.policy.name())
    .legend(move |(x, y)| {
        PathElement::new(
            vec![(x, y), (x + LINE_SWATCH_PX, y)],
            colour.stroke_width(LINE_WIDTH_PX),
        )
    });
    if let Some(nf) = c.nf_reference {
        nf_line(&mut bottom, nf, x_max)?;
    }
    legend_at(&mut bottom, SeriesLabelPosition::LowerRight)?;
    drawing(root.present()).with_context(|| format!("writing {}", path.display()))
}

/// One training run's validation curve for [`runs_figure`].
#[derive(Debug, Clone, PartialEq)]
pub struct RunCurve {
    /// The legend entry.
    pub label: String,
    /// (episode, validation score: distance / nf's, geometric mean).
    pub points: Vec<(f64, f64)>,
}

/// Colours of the runs of [`runs_figure`], in turn (none is nearest frontier's green).
const RUN_COLOURS: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(148, 103, 189),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
    RGBColor(0, 0, 0),
];

/// The validation curves of several training runs in one panel (for seeds and
/// ablations), with nearest frontier at 1.
pub fn runs_figure(runs: &[RunCurve], title: &str, path: &Path) -> Result<()> {
    register_font()?;
    let root = BitMapBackend::new(path, DISTANCE_SIZE).into_drawing_area();
    drawing(root.fill(&WHITE))?;
    let body = drawing(
        root.margin(TOP_MARGIN_PX, 0, 0, 0)
            .titled(title, (FONT, TITLE_PX)),
    )?;
    let x_max = runs
        .iter()
        .flat_map(|r| r.points.iter().map(|p| p.0))
        .fold(1.0, f64::max);
    let (lo, hi) = runs
        .iter()
        .flat_map(|r| r.points.iter().map(|p| p.1))
        .fold((1.0f64, 1.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let pad = 0.1 * (hi - lo).max(0.1);
    let mut chart = curve_panel(
        &body,
        x_max,
        (lo - pad).max(0.0)..hi + pad,
        "validation distance / nf's (geometric mean)",
        2,
    )?;
    for (k, run) in runs.iter().enumerate() {
        let colour = RUN_COLOURS[k % RUN_COLOURS.len()];
        drawing(chart.draw_series(
            LineSeries::new(run.points.clone(), colour.stroke_width(LINE_WIDTH_PX)).point_size(5),
        ))?
        .label(run.label.clone())
        .legend(move |(x, y)| {
            PathElement::new(
                vec![(x, y), (x + LINE_SWATCH_PX, y)],
                colour.stroke_width(LINE_WIDTH_PX),
            )
        });
    }
    nf_line(&mut chart, 1.0, x_max)?;
    legend_at(&mut chart, SeriesLabelPosition::UpperRight)?;
    drawing(root.present()).with_context(|| format!("writing {}", path.display()))
}

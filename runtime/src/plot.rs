//! Learning-curve plots (PNG) with 1-standard-error bands.
//!
//! Text is rendered with fonts embedded in the binary (from
//! `epaint_default_fonts`) through plotters' `ab_glyph` backend, so no system
//! fonts or fontconfig are needed. Fonts are registered lazily by
//! [`learning_curves_png`]; [`register_fonts`] can be called to do it (and
//! surface errors) up front.
//!
//! The episode axis is linear, or logarithmic ([`EpisodeAxis::Log`], chosen by
//! [`EpisodeAxis::for_curves`] when a curve is longer than [`LOG_AXIS_FROM`] episodes) so that
//! curves of 5 and of 5,000 episodes fit on one figure; a short experiment's figure is drawn
//! exactly as before.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::results::ExperimentResults;
use crate::store::{WriteError, write_atomic};

/// Image size in pixels.
pub const PLOT_SIZE: (u32, u32) = (1000, 600);

/// Curves longer than this many episodes get a logarithmic episode axis.
pub const LOG_AXIS_FROM: usize = 100;

/// How episodes map to the x axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EpisodeAxis {
    /// x is the episode.
    Linear,
    /// x is `log10(episode)`, labelled 1, 2, 5, 10, 20, ...
    Log,
}

impl EpisodeAxis {
    /// Log when some curve is longer than [`LOG_AXIS_FROM`] episodes, else linear.
    pub fn for_curves<'a>(curves: impl IntoIterator<Item = &'a Curve>) -> Self {
        if curves.into_iter().any(|c| c.mean.len() > LOG_AXIS_FROM) {
            Self::Log
        } else {
            Self::Linear
        }
    }

    /// The x coordinate of the 1-based `episode`.
    fn x(self, episode: usize) -> f64 {
        match self {
            Self::Linear => episode as f64,
            Self::Log => (episode.max(1) as f64).log10(),
        }
    }
}

/// The episodes `1, 2, 5, 10, 20, 50, ...` up to `last`: the log axis' labels and grid.
fn log_ticks(last: usize) -> Vec<usize> {
    let mut ticks = Vec::new();
    let mut decade = 1usize;
    while decade <= last {
        for k in [1, 2, 5] {
            if k * decade <= last {
                ticks.push(k * decade);
            }
        }
        decade = decade.saturating_mul(10);
    }
    ticks
}

/// One learning curve: per-episode mean and standard error.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// Legend label.
    pub label: String,
    /// Mean discounted return of episode `i + 1`.
    pub mean: Vec<f64>,
    /// Standard error of episode `i + 1`.
    pub stderr: Vec<f64>,
}

impl Curve {
    /// A curve from its parts.
    pub fn new(label: impl Into<String>, mean: Vec<f64>, stderr: Vec<f64>) -> Self {
        Self {
            label: label.into(),
            mean,
            stderr,
        }
    }

    /// The curve of a results set, labelled with its agent name.
    pub fn from_results(results: &ExperimentResults) -> Self {
        Self::new(
            results.agent.clone(),
            results.mean.clone(),
            results.stderr.clone(),
        )
    }

    /// The same curve with another label.
    pub fn with_label(mut self, label: impl Into<String>) -> Self {
        self.label = label.into();
        self
    }
}

/// Errors producing a plot.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Nothing to plot.
    #[error("no curves to plot")]
    NoCurves,
    /// A curve has no points.
    #[error("curve {label:?} has no episodes")]
    EmptyCurve {
        /// The curve's label.
        label: String,
    },
    /// `mean` and `stderr` lengths differ.
    #[error("curve {label:?} has {mean} means but {stderr} standard errors")]
    LengthMismatch {
        /// The curve's label.
        label: String,
        /// Number of means.
        mean: usize,
        /// Number of standard errors.
        stderr: usize,
    },
    /// A mean or stderr is NaN/infinite, or a stderr is negative.
    #[error("curve {label:?}: invalid {what} {value} at episode {episode} (1-based)")]
    InvalidValue {
        /// The curve's label.
        label: String,
        /// `"mean"` or `"stderr"`.
        what: &'static str,
        /// 1-based episode.
        episode: usize,
        /// The offending value.
        value: f64,
    },
    /// The embedded fonts could not be registered.
    #[error("cannot register embedded font {0:?}")]
    Font(&'static str),
    /// Rendering or encoding failed.
    #[error("plot {}: drawing failed", path.display())]
    Draw {
        /// The destination file.
        path: PathBuf,
        /// The plotters error.
        #[source]
        source: DrawError,
    },
    /// Filesystem error.
    #[error("plot {}: {source}", path.display())]
    Io {
        /// The file involved (destination or its temporary sibling).
        path: PathBuf,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
}

/// Registers the embedded fonts with plotters (idempotent, thread-safe):
/// `"sans-serif"` is Ubuntu Light and `"monospace"` is Hack, both from
/// `epaint_default_fonts`. Called by [`learning_curves_png`]; calling it
/// yourself is only needed to draw other plotters charts with text.
pub fn register_fonts() -> Result<(), PlotError> {
    static DONE: OnceLock<Result<(), &'static str>> = OnceLock::new();
    DONE.get_or_init(|| {
        let fonts: [(&'static str, &'static [u8]); 3] = [
            ("sans-serif", epaint_default_fonts::UBUNTU_LIGHT),
            ("serif", epaint_default_fonts::UBUNTU_LIGHT),
            ("monospace", epaint_default_fonts::HACK_REGULAR),
        ];
        for (name, bytes) in fonts {
            register_font(name, FontStyle::Normal, bytes).map_err(|_| name)?;
        }
        Ok(())
    })
    .map_err(PlotError::Font)
}

/// Colours of successive curves (matplotlib's "tab10").
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// Colour of the upper-bound curve.
const BOUND_COLOR: RGBColor = RGBColor(40, 40, 40);

/// Draws learning curves to a 1000x600 PNG at `path`.
///
/// x is the 1-based episode, y the mean discounted return. Each curve is a
/// solid line with a translucent ±1 standard-error band in its own colour;
/// `upper_bound` (e.g. POMCP on the true model) is a dark dashed line with a
/// faint band. Curves may have different lengths. The file is written
/// atomically (rendered to a temporary sibling, fsynced, renamed), and
/// missing parent directories are created.
///
/// Errors on no curves, an empty curve, mismatched `mean`/`stderr` lengths,
/// or NaN/infinite values (or a negative stderr).
pub fn learning_curves_png(
    path: &Path,
    title: &str,
    curves: &[Curve],
    upper_bound: Option<&Curve>,
) -> Result<(), PlotError> {
    let axis = EpisodeAxis::for_curves(curves.iter().chain(upper_bound));
    learning_curves_png_on(path, title, curves, upper_bound, axis)
}

/// [`learning_curves_png`] with the episode axis given.
pub fn learning_curves_png_on(
    path: &Path,
    title: &str,
    curves: &[Curve],
    upper_bound: Option<&Curve>,
    axis: EpisodeAxis,
) -> Result<(), PlotError> {
    let all: Vec<&Curve> = curves.iter().chain(upper_bound).collect();
    if all.is_empty() {
        return Err(PlotError::NoCurves);
    }
    for c in &all {
        validate(c)?;
    }
    register_fonts()?;

    let mut draw_error = None;
    write_atomic(path, "png", |tmp| {
        if let Err(error) = render(tmp, title, curves, upper_bound, axis) {
            draw_error = Some(error);
            return Err(std::io::Error::other("drawing failed"));
        }
        File::open(tmp)?.sync_all()
    })
    .map_err(|WriteError { path: p, source }| match draw_error.take() {
        Some(source) => PlotError::Draw {
            path: path.to_path_buf(),
            source,
        },
        None => PlotError::Io { path: p, source },
    })
}

fn validate(c: &Curve) -> Result<(), PlotError> {
    if c.mean.len() != c.stderr.len() {
        return Err(PlotError::LengthMismatch {
            label: c.label.clone(),
            mean: c.mean.len(),
            stderr: c.stderr.len(),
        });
    }
    if c.mean.is_empty() {
        return Err(PlotError::EmptyCurve {
            label: c.label.clone(),
        });
    }
    let bad = |what, episode: usize, value| PlotError::InvalidValue {
        label: c.label.clone(),
        what,
        episode: episode + 1,
        value,
    };
    for (e, (&m, &s)) in c.mean.iter().zip(&c.stderr).enumerate() {
        if !m.is_finite() {
            return Err(bad("mean", e, m));
        }
        if !s.is_finite() || s < 0.0 {
            return Err(bad("stderr", e, s));
        }
    }
    Ok(())
}

/// Axis ranges: x covers all episodes, y covers every band, padded.
fn ranges(curves: &[&Curve], axis: EpisodeAxis) -> ((f64, f64), (f64, f64)) {
    let episodes = curves.iter().map(|c| c.mean.len()).max().unwrap_or(1);
    let x = match axis {
        EpisodeAxis::Linear if episodes <= 1 => (0.5, 1.5),
        EpisodeAxis::Linear => (1.0, episodes as f64),
        EpisodeAxis::Log => (-0.05, axis.x(episodes.max(2)) + 0.02),
    };
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for c in curves {
        for (m, s) in c.mean.iter().zip(&c.stderr) {
            lo = lo.min(m - s);
            hi = hi.max(m + s);
        }
    }
    let span = hi - lo;
    let pad = if span > 1e-9 * (1.0 + hi.abs().max(lo.abs())) {
        0.06 * span
    } else {
        // All values equal: centre them in a unit-ish window.
        0.5f64.max(0.1 * hi.abs())
    };
    (x, (lo - pad, hi + pad))
}

/// Renders to `path` (whose extension selects PNG).
fn render(
    path: &Path,
    title: &str,
    curves: &[Curve],
    upper_bound: Option<&Curve>,
    axis: EpisodeAxis,
) -> DrawResult {
    let all: Vec<&Curve> = curves.iter().chain(upper_bound).collect();
    let ((x0, x1), (y0, y1)) = ranges(&all, axis);
    let max_episodes = all.iter().map(|c| c.mean.len()).max().unwrap_or(1);

    let root = BitMapBackend::new(path, PLOT_SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 28))
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)?;

    let decimals = tick_decimals(y1 - y0, 8);
    let log_labels = log_ticks(max_episodes);
    let (x_labels, x_desc) = match axis {
        EpisodeAxis::Linear => (max_episodes.clamp(2, 11), "episode"),
        // Ticks every 0.05 decade; only those at 1, 2, 5 x 10^k get a label.
        EpisodeAxis::Log => (100, "episode (log scale)"),
    };
    if axis == EpisodeAxis::Log {
        let grid = RGBColor(225, 225, 225);
        for &e in &log_labels {
            let x = axis.x(e);
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x, y0), (x, y1)],
                grid.stroke_width(1),
            )))?;
        }
    }
    let log_label = |x: f64| -> String {
        log_labels
            .iter()
            .find(|&&e| (axis.x(e) - x).abs() < 0.004)
            .map_or_else(String::new, |e| e.to_string())
    };
    let mut mesh = chart.configure_mesh();
    if axis == EpisodeAxis::Log {
        mesh.disable_x_mesh();
    }
    mesh.x_desc(x_desc)
        .y_desc("discounted return")
        .axis_desc_style(("sans-serif", 20))
        .label_style(("sans-serif", 16))
        .x_labels(x_labels)
        .y_labels(8)
        .x_label_formatter(&|x| match axis {
            EpisodeAxis::Log => log_label(*x),
            EpisodeAxis::Linear if (x - x.round()).abs() < 1e-6 => {
                format!("{}", x.round() as i64)
            }
            EpisodeAxis::Linear => String::new(),
        })
        .y_label_formatter(&|y| format_tick(*y, decimals))
        .light_line_style(RGBColor(246, 246, 246))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;

    let points = |c: &Curve| -> Vec<(f64, f64)> {
        c.mean
            .iter()
            .enumerate()
            .map(|(i, &m)| (axis.x(i + 1), m))
            .collect()
    };

    // Bands first so that every line is drawn above every band.
    let bands = curves
        .iter()
        .enumerate()
        .map(|(i, c)| (c, PALETTE[i % PALETTE.len()].mix(0.22)))
        .chain(upper_bound.map(|c| (c, BOUND_COLOR.mix(0.08))));
    for (c, colour) in bands {
        draw_band(&mut chart, c, colour, axis)?;
    }

    for (i, c) in curves.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        let style = colour.stroke_width(2);
        chart
            .draw_series(LineSeries::new(points(c), style))?
            .label(c.label.clone())
            .legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + Rectangle::new([(0, -6), (21, 6)], colour.mix(0.22).filled())
                    + PathElement::new(vec![(0, 0), (21, 0)], style)
            });
        if c.mean.len() == 1 {
            draw_markers(&mut chart, c, colour, axis)?;
        }
    }

    if let Some(c) = upper_bound {
        let style = BOUND_COLOR.stroke_width(2);
        chart
            .draw_series(DashedLineSeries::new(points(c), 9, 6, style))?
            .label(c.label.clone())
            .legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (8, 0)], style)
                    + PathElement::new(vec![(13, 0), (21, 0)], style)
            });
        if c.mean.len() == 1 {
            draw_markers(&mut chart, c, BOUND_COLOR, axis)?;
        }
    }

    chart
        .configure_series_labels()
        .position(legend_position(&all, (x0, x1), (y0, y1), axis))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .label_font(("sans-serif", 18))
        .margin(12)
        .draw()?;

    root.present()?;
    Ok(())
}

type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// What plotters reports when drawing to a bitmap fails.
pub type DrawError = DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>;

type DrawResult = Result<(), DrawError>;

/// The ±1 standard-error band: a polygon, or a vertical bar for a single
/// episode.
fn draw_band(
    chart: &mut Chart<'_, '_>,
    c: &Curve,
    colour: RGBAColor,
    axis: EpisodeAxis,
) -> DrawResult {
    if c.mean.len() == 1 {
        let (m, s) = (c.mean[0], c.stderr[0]);
        let x = axis.x(1);
        chart.draw_series(std::iter::once(Rectangle::new(
            [(x - 0.03, m - s), (x + 0.03, m + s)],
            colour.filled(),
        )))?;
        return Ok(());
    }
    let upper = c.mean.iter().zip(&c.stderr).map(|(m, s)| m + s);
    let lower = c.mean.iter().zip(&c.stderr).map(|(m, s)| m - s);
    let mut poly: Vec<(f64, f64)> = upper.enumerate().map(|(i, y)| (axis.x(i + 1), y)).collect();
    let lower: Vec<(f64, f64)> = lower.enumerate().map(|(i, y)| (axis.x(i + 1), y)).collect();
    poly.extend(lower.into_iter().rev());
    chart.draw_series(std::iter::once(Polygon::new(poly, colour.filled())))?;
    Ok(())
}

/// Point markers (used when a curve has a single episode and its line
/// would be invisible).
fn draw_markers(
    chart: &mut Chart<'_, '_>,
    c: &Curve,
    colour: RGBColor,
    axis: EpisodeAxis,
) -> DrawResult {
    chart.draw_series(
        c.mean
            .iter()
            .enumerate()
            .map(|(i, &m)| Circle::new((axis.x(i + 1), m), 5, colour.filled())),
    )?;
    Ok(())
}

/// Decimals needed for y ticks when about `labels` ticks span `span`.
fn tick_decimals(span: f64, labels: usize) -> usize {
    let step = span / labels as f64;
    if !(step.is_finite() && step > 0.0) {
        return 2;
    }
    (-step.log10()).ceil().clamp(0.0, 6.0) as usize
}

/// Tick label with `decimals` decimals and no negative zero.
fn format_tick(y: f64, decimals: usize) -> String {
    let s = format!("{y:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

/// The legend corner whose region (35% of the width, 35% of the height)
/// holds the fewest band points, preferring lower right, then upper right.
fn legend_position(
    curves: &[&Curve],
    x: (f64, f64),
    y: (f64, f64),
    axis: EpisodeAxis,
) -> SeriesLabelPosition {
    let corners = [
        (SeriesLabelPosition::LowerRight, true, false),
        (SeriesLabelPosition::UpperRight, true, true),
        (SeriesLabelPosition::LowerLeft, false, false),
        (SeriesLabelPosition::UpperLeft, false, true),
    ];
    let (xw, yh) = (x.1 - x.0, y.1 - y.0);
    let occupancy = |right: bool, upper: bool| -> usize {
        let in_x = |px: f64| {
            let f = (px - x.0) / xw;
            if right { f >= 0.65 } else { f <= 0.35 }
        };
        let in_y = |py: f64| {
            let f = (py - y.0) / yh;
            if upper { f >= 0.65 } else { f <= 0.35 }
        };
        curves
            .iter()
            .flat_map(|c| c.mean.iter().zip(&c.stderr).enumerate())
            .filter(|(i, _)| in_x(axis.x(i + 1)))
            .map(|(_, (m, s))| {
                // Count the mean and both band edges.
                [m - s, *m, m + s].into_iter().filter(|&v| in_y(v)).count()
            })
            .sum()
    };
    let mut best = (usize::MAX, SeriesLabelPosition::LowerRight);
    for (pos, right, upper) in corners {
        let n = occupancy(right, upper);
        if n < best.0 {
            best = (n, pos);
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;

    const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];

    fn check_png(path: &Path) {
        let bytes = std::fs::read(path).unwrap();
        assert!(bytes.len() > 10_000, "PNG only {} bytes", bytes.len());
        assert_eq!(bytes[..8], PNG_SIGNATURE);
        // IHDR: width and height big-endian at offsets 16 and 20.
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        assert_eq!((w, h), PLOT_SIZE);
        // No temporary left behind.
        let n = std::fs::read_dir(path.parent().unwrap()).unwrap().count();
        assert_eq!(n, 1);
    }

    fn demo_curves(n: usize) -> (Vec<Curve>, Curve) {
        let f = |scale: f64, offset: f64| -> Vec<f64> {
            (0..n)
                .map(|i| offset + scale * (1.0 - (-(i as f64) / 12.0).exp()))
                .collect()
        };
        let bapomcp = Curve::new(
            "BA-POMCP",
            f(9.0, -4.0),
            (0..n).map(|i| 1.5 / (1.0 + i as f64 / 10.0)).collect(),
        );
        let prior = Curve::new("POMCP (prior)", f(2.0, -3.0), vec![0.8; n]);
        let bound = Curve::new("POMCP (true model)", vec![5.5; n], vec![0.3; n]);
        (vec![bapomcp, prior], bound)
    }

    #[test]
    fn two_curves_and_upper_bound() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("curves.png");
        let (curves, bound) = demo_curves(50);
        learning_curves_png(&path, "tiger: learning curves", &curves, Some(&bound)).unwrap();
        check_png(&path);
        if let Ok(keep) = std::env::var("ROBRL_KEEP_PLOT") {
            std::fs::copy(&path, keep).unwrap();
        }
    }

    #[test]
    fn long_curves_get_a_log_episode_axis_labelled_one_two_five() {
        let (short, bound) = demo_curves(10);
        assert_eq!(EpisodeAxis::for_curves(&short), EpisodeAxis::Linear);
        let long = Curve::new("drqn", vec![1.0; 3000], vec![0.1; 3000]);
        assert_eq!(
            EpisodeAxis::for_curves(short.iter().chain([&long])),
            EpisodeAxis::Log
        );
        assert_eq!(EpisodeAxis::Log.x(1), 0.0);
        assert!((EpisodeAxis::Log.x(1000) - 3.0).abs() < 1e-12);
        assert_eq!(EpisodeAxis::Linear.x(7), 7.0);
        assert_eq!(
            log_ticks(3000),
            vec![1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000]
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.png");
        let mut curves = short;
        curves.push(long);
        learning_curves_png(&path, "log axis", &curves, Some(&bound)).unwrap();
        check_png(&path);
        if let Ok(keep) = std::env::var("ROBRL_KEEP_PLOT_LOG") {
            std::fs::copy(&path, keep).unwrap();
        }
    }

    #[test]
    fn one_episode_and_constant_values() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("one.png");
        let (curves, bound) = demo_curves(1);
        learning_curves_png(&path, "one episode", &curves, Some(&bound)).unwrap();
        check_png(&path);
        if let Ok(keep) = std::env::var("ROBRL_KEEP_PLOT_ONE") {
            std::fs::copy(&path, keep).unwrap();
        }

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("flat.png");
        let flat = Curve::new("flat", vec![2.0; 10], vec![0.0; 10]);
        learning_curves_png(&path, "flat", std::slice::from_ref(&flat), None).unwrap();
        check_png(&path);

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mixed.png");
        let falling = Curve::new(
            "falling",
            (0..10).map(|i| 3.0 - 0.5 * i as f64).collect(),
            vec![0.2; 10],
        );
        learning_curves_png(&path, "flat and falling", &[flat, falling], None).unwrap();
        check_png(&path);
        if let Ok(keep) = std::env::var("ROBRL_KEEP_PLOT_FLAT") {
            std::fs::copy(&path, keep).unwrap();
        }
    }

    #[test]
    fn invalid_input_is_rejected_without_output() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.png");
        let nan = Curve::new("nan", vec![1.0, f64::NAN], vec![0.1, 0.1]);
        let e = learning_curves_png(&path, "t", &[nan], None).unwrap_err();
        assert!(
            matches!(
                e,
                PlotError::InvalidValue {
                    what: "mean",
                    episode: 2,
                    ..
                }
            ),
            "{e}"
        );
        let mismatch = Curve::new("m", vec![1.0, 2.0], vec![0.1]);
        let e = learning_curves_png(&path, "t", &[mismatch], None).unwrap_err();
        assert!(matches!(e, PlotError::LengthMismatch { .. }), "{e}");
        let empty = Curve::new("e", vec![], vec![]);
        let e = learning_curves_png(&path, "t", &[empty], None).unwrap_err();
        assert!(matches!(e, PlotError::EmptyCurve { .. }), "{e}");
        let e = learning_curves_png(&path, "t", &[], None).unwrap_err();
        assert!(matches!(e, PlotError::NoCurves), "{e}");
        let neg = Curve::new("neg", vec![1.0], vec![-0.1]);
        let bound = Curve::new("ok", vec![1.0], vec![0.0]);
        let e = learning_curves_png(&path, "t", &[bound], Some(&neg)).unwrap_err();
        assert!(
            matches!(e, PlotError::InvalidValue { what: "stderr", .. }),
            "{e}"
        );
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn fonts_register_idempotently() {
        register_fonts().unwrap();
        register_fonts().unwrap();
    }

    #[test]
    fn tick_format() {
        assert_eq!(format_tick(-0.001, 2), "0.00");
        assert_eq!(format_tick(-0.0, 0), "0");
        assert_eq!(format_tick(12.345, 1), "12.3");
        assert_eq!(format_tick(-150.2, 0), "-150");
        assert_eq!(tick_decimals(12.0, 8), 0);
        assert_eq!(tick_decimals(0.5, 8), 2);
        assert_eq!(tick_decimals(0.0, 8), 2);
    }
}

//! The plot of a recorded run (`robrl inspect FILE.mcap --plot out.png`): four panels, the
//! return of every finished episode, the planning time of every step, the belief's
//! concentration on every state feature over the steps (the largest share of particles that
//! agree on the feature's value: 1 where the belief is certain), and the share of particles
//! whose networks descend from each prior member over the steps (the [`MEMBER_LINES`] members
//! with the largest final share; a recording made before members were kept leaves it empty).
//!
//! Guarantees: the PNG is a pure function of the [`RecordedRun`]; text uses the fonts embedded
//! in the binary ([`crate::plot::register_fonts`]); a run with nothing to plot is an error, not
//! an empty picture.

use std::path::Path;

use plotters::prelude::*;

use crate::inspect::RecordedRun;
use crate::plot::{PlotError, register_fonts};

/// Size of the PNG in pixels.
pub const SIZE: (u32, u32) = (1200, 1750);

/// Prior members drawn in the last panel at most (those with the largest final share).
pub const MEMBER_LINES: usize = 8;

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Why a run could not be plotted.
#[derive(Debug, thiserror::Error)]
pub enum RunPlotError {
    /// The recording has no step to plot.
    #[error("the recording has no step to plot")]
    Empty,
    /// Drawing or writing failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-3);
    (lo - pad, hi + pad)
}

/// Draws `run` into the PNG at `path`.
pub fn plot_run(run: &RecordedRun, title: &str, path: &Path) -> Result<(), RunPlotError> {
    if run.actions.is_empty() && run.episodes.is_empty() && run.beliefs.is_empty() {
        return Err(RunPlotError::Empty);
    }
    register_fonts()?;
    draw(run, title, path).map_err(|source| {
        RunPlotError::Plot(PlotError::Draw {
            path: path.to_path_buf(),
            source,
        })
    })
}

/// One panel's chart.
type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A panel's chart: `x` by `y`, the mesh drawn with its axis descriptions.
fn panel<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    x_desc: &str,
    y_desc: &str,
) -> Result<Chart<'a, 'b>, crate::plot::DrawError> {
    let mut chart = ChartBuilder::on(area)
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .draw()?;
    Ok(chart)
}

/// A line of `points` in `colour`, named `label` in the legend.
fn labelled_line<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    points: Vec<(f64, f64)>,
    colour: RGBColor,
    label: String,
) -> Result<(), crate::plot::DrawError> {
    chart
        .draw_series(LineSeries::new(points, colour.stroke_width(2)))?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3)));
    Ok(())
}

/// The legend of a panel's labelled lines, at `position`.
fn legend<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    position: SeriesLabelPosition,
) -> Result<(), crate::plot::DrawError> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(position)
        .draw()?;
    Ok(())
}

fn draw(run: &RecordedRun, title: &str, path: &Path) -> Result<(), crate::plot::DrawError> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 28))?;
    let panels = root.split_evenly((4, 1));

    // Returns per episode.
    let returns: Vec<(f64, f64)> = run
        .episodes
        .iter()
        .map(|e| (f64::from(e.episode) + 1.0, e.ret))
        .collect();
    let (y0, y1) = range(returns.iter().map(|p| p.1));
    let x1 = returns.len().max(1) as f64 + 0.5;
    let mut chart = panel(&panels[0], 0.5..x1, y0..y1, "episode", "discounted return")?;
    chart.draw_series(LineSeries::new(returns.clone(), PALETTE[0].stroke_width(2)))?;
    chart.draw_series(
        returns
            .iter()
            .map(|&p| Circle::new(p, 5, PALETTE[0].filled())),
    )?;

    // Planning time per step (steps numbered over the whole run).
    let planning: Vec<(f64, f64)> = run
        .actions
        .values()
        .enumerate()
        .map(|(i, a)| (i as f64 + 1.0, a.planning_us as f64 / 1e3))
        .collect();
    let (_, p1) = range(planning.iter().map(|p| p.1));
    let n = planning.len().max(1) as f64;
    let mut chart = panel(
        &panels[1],
        0.0..n + 1.0,
        0.0..p1.max(1.0),
        "step of the run",
        "planning (ms)",
    )?;
    chart.draw_series(LineSeries::new(planning, PALETTE[1].stroke_width(2)))?;

    // Belief concentration per state feature.
    let features = run
        .beliefs
        .values()
        .map(|b| b.concentration.len())
        .max()
        .unwrap_or(0);
    let m = run.beliefs.len().max(1) as f64;
    let mut chart = panel(
        &panels[2],
        0.0..m + 1.0,
        0.0..1.05,
        "belief update of the run",
        "concentration (largest share)",
    )?;
    for f in 0..features {
        let colour = PALETTE[f % PALETTE.len()];
        let points: Vec<(f64, f64)> = run
            .beliefs
            .values()
            .enumerate()
            .filter_map(|(i, b)| b.concentration.get(f).map(|&c| (i as f64 + 1.0, c)))
            .collect();
        labelled_line(&mut chart, points, colour, format!("state feature {f}"))?;
    }
    if features > 0 {
        legend(&mut chart, SeriesLabelPosition::LowerRight)?;
    }

    // Particles per prior member: each member's share over the updates.
    let shares: Vec<std::collections::BTreeMap<u32, f64>> = run
        .beliefs
        .values()
        .map(|b| {
            let total = f64::from(b.particles.max(1));
            b.members
                .iter()
                .map(|&[m, n]| (m, f64::from(n) / total))
                .collect()
        })
        .collect();
    let mut members: Vec<(u32, f64)> = shares
        .iter()
        .flat_map(|s| s.keys().copied())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .map(|m| {
            let last = shares.last().and_then(|s| s.get(&m)).copied();
            (m, last.unwrap_or(0.0))
        })
        .collect();
    members.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    members.truncate(MEMBER_LINES);
    let mut chart = panel(
        &panels[3],
        0.0..m + 1.0,
        0.0..1.05,
        "belief update of the run",
        "share of particles per prior member",
    )?;
    for (i, &(member, _)) in members.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        let points: Vec<(f64, f64)> = shares
            .iter()
            .enumerate()
            .map(|(i, s)| (i as f64 + 1.0, s.get(&member).copied().unwrap_or(0.0)))
            .collect();
        let label = format!("prior member {}", run.member_label(member));
        labelled_line(&mut chart, points, colour, label)?;
    }
    if !members.is_empty() {
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    }
    root.present()?;
    Ok(())
}

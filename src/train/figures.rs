//! The figures of the on-line stage: learning curves over trials (Figures 8c–10c) and the
//! CoP samples of the first and last episode with their bounding boxes, the desired CoP and
//! the sensor rectangle of each foot (Figures 8a–b).

use std::path::Path;

use super::record::CopSample;
use super::table::Curve;
use super::{Method, TrainError};
use crate::plot;
use crate::task::target::desired_cop_m;
use crate::task::Foot;

/// A method's curves: greedy evaluations (the line and band) and training episodes (a
/// faint line).
#[derive(Debug, Clone)]
pub struct MethodCurves {
    pub method: Method,
    pub trials: usize,
    pub evaluation: Curve,
    pub training: Curve,
}

impl MethodCurves {
    pub fn has_data(&self) -> bool {
        !self.evaluation.episode.is_empty() || !self.training.episode.is_empty()
    }
}

/// One learning curve per method (errors in cm): the greedy evaluations' mean with a
/// min–max band over trials, and the training episodes' mean as a faint line of the same
/// colour. A run without evaluations draws the training curve with its band.
pub fn learning_curves(
    path: &Path,
    stage: &str,
    curves: &[MethodCurves],
) -> Result<(), TrainError> {
    let cm = |v: &[f64]| v.iter().map(|v| v * 100.0).collect::<Vec<_>>();
    let mut series = Vec::new();
    let mut faint = Vec::new();
    let last_x = curves
        .iter()
        .flat_map(|c| c.evaluation.episode.iter().chain(&c.training.episode))
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    for c in curves.iter().filter(|c| c.has_data()) {
        let colour = series.len();
        let (main, label) = if c.evaluation.episode.is_empty() {
            (&c.training, "training episodes")
        } else {
            (&c.evaluation, "greedy evaluation")
        };
        let mut band = plot::BandSeries {
            name: format!("{} ({} trials, {label})", c.method, c.trials),
            x: main.episode.clone(),
            y: cm(&main.mean),
            low: cm(&main.min),
            high: cm(&main.max),
        };
        // A method that learns nothing, evaluated over fewer episodes than the others,
        // holds its last level to the end of the figure.
        if !c.method.learns() && band.x.last().is_some_and(|&x| x < last_x) {
            band.x.push(last_x);
            for v in [&mut band.y, &mut band.low, &mut band.high] {
                let last = *v.last().expect("as long as x");
                v.push(last);
            }
        }
        series.push(band);
        if !c.evaluation.episode.is_empty() && !c.training.episode.is_empty() {
            faint.push((
                colour,
                plot::Curve {
                    name: format!("{} training episodes", c.method),
                    x: c.training.episode.iter().map(|e| e - 1.0).collect(),
                    y: cm(&c.training.mean),
                },
            ));
        }
    }
    let axes = plot::Axes::new(
        &format!("{stage}: physical single-support CoP error"),
        "training episodes done",
        "CoP error (cm)",
    );
    plot::band_plot_with_faint(path, &axes, &series, &faint)?;
    Ok(())
}

/// CoP samples (cm) of the first and last episode per foot, each group with its box, and
/// each foot's desired CoP (`desired_offset_m` from its sensor centre, `task::target`)
/// and sensor rectangle.
pub fn cop_first_last(
    path: &Path,
    title: &str,
    first: (usize, &[CopSample]),
    last: (usize, &[CopSample]),
    desired_offset_m: [f64; 2],
) -> Result<(), TrainError> {
    let mut groups = Vec::new();
    for foot in [Foot::Left, Foot::Right] {
        let foot_name = match foot {
            Foot::Left => "left",
            Foot::Right => "right",
        };
        for (episode, samples) in [first, last] {
            let points: Vec<(f64, f64)> = samples
                .iter()
                .filter(|s| s.foot == foot)
                .map(|s| (s.x_m * 100.0, s.y_m * 100.0))
                .collect();
            groups.push(plot::PointGroup {
                name: format!("{foot_name} foot, episode {}", episode + 1),
                points,
                style: plot::PointStyle::BoundedDots,
            });
        }
        let sensors = crate::sim::cop::fsr_positions(foot);
        // Front-left, front-right, rear-right, rear-left: the rectangle's outline.
        groups.push(plot::PointGroup {
            name: format!("{foot_name} foot sensors"),
            points: [0, 1, 3, 2]
                .iter()
                .map(|&i| (sensors[i][0] * 100.0, sensors[i][1] * 100.0))
                .collect(),
            style: plot::PointStyle::Outline,
        });
        let d = desired_cop_m(foot, desired_offset_m);
        groups.push(plot::PointGroup {
            name: format!("{foot_name} foot desired CoP"),
            points: vec![(d[0] * 100.0, d[1] * 100.0)],
            style: plot::PointStyle::Cross,
        });
    }
    let axes = plot::Axes::new(
        title,
        "CoP x in the support foot's ankle frame (cm)",
        "CoP y in the support foot's ankle frame (cm)",
    );
    plot::scatter_plot(path, &axes, &groups)?;
    Ok(())
}

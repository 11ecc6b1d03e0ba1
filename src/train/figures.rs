//! The figures of the on-line stage: learning curves over trials (Figures 8c–10c) and the
//! CoP samples of the first and last episode with their bounding boxes (Figures 8a–b).

use std::path::Path;

use super::record::CopSample;
use super::table::Curve;
use super::{Method, TrainError};
use crate::plot;
use crate::task::Foot;

/// One learning curve per method (errors in cm), mean with a min–max band over trials.
pub fn learning_curves(
    path: &Path,
    stage: &str,
    curves: &[(Method, usize, Curve)],
) -> Result<(), TrainError> {
    let series: Vec<plot::BandSeries> = curves
        .iter()
        .filter(|(_, _, c)| !c.episode.is_empty())
        .map(|(m, trials, c)| plot::BandSeries {
            name: format!("{m} ({trials} trials)"),
            x: c.episode.clone(),
            y: c.mean.iter().map(|v| v * 100.0).collect(),
            low: c.min.iter().map(|v| v * 100.0).collect(),
            high: c.max.iter().map(|v| v * 100.0).collect(),
        })
        .collect();
    let axes = plot::Axes::new(
        &format!("{stage}: mean single-support CoP error per episode"),
        "episode",
        "CoP error (cm)",
    );
    plot::band_plot(path, &axes, &series)?;
    Ok(())
}

/// CoP samples (cm) of the first and last episode per foot, each group with its box.
pub fn cop_first_last(
    path: &Path,
    title: &str,
    first: (usize, &[CopSample]),
    last: (usize, &[CopSample]),
) -> Result<(), TrainError> {
    let mut groups = Vec::new();
    for foot in [Foot::Left, Foot::Right] {
        for (episode, samples) in [first, last] {
            let points: Vec<(f64, f64)> = samples
                .iter()
                .filter(|s| s.foot == foot)
                .map(|s| (s.x_m * 100.0, s.y_m * 100.0))
                .collect();
            let foot_name = match foot {
                Foot::Left => "left",
                Foot::Right => "right",
            };
            groups.push(plot::PointGroup {
                name: format!("{foot_name} foot, episode {}", episode + 1),
                points,
                bounding_box: true,
            });
        }
    }
    let axes = plot::Axes::new(
        title,
        "CoP x in the support foot's frame (cm)",
        "CoP y in the support foot's frame (cm)",
    );
    plot::scatter_plot(path, &axes, &groups)?;
    Ok(())
}

//! The files of a grid in `<run dir>/robustness/` (all written atomically):
//!
//! - `<grid>.csv`: one row per (controller, cell): the cell (`angle_deg`, or
//!   `magnitude_deg` and `frequency_hz`), the platform spec, rounds, success rate, its 95%
//!   interval, max and mean credited distance (m), falls, rounds that reached the end, and
//!   the course length L (m) the success rate divides by;
//! - `<grid>_rounds.csv`: one row per round: seed, steps, how it ended, the signed
//!   distance the env measured (`walked_m`) and the credited distance (`distance_m`);
//! - slope grids (Figure 11): `<grid>_success_rate.svg` (with each controller's 95%
//!   interval as a band) and `<grid>_max_distance.svg` against the angle, one line per
//!   controller, the values the paper's text gives for its HRL beside them ([`paper`]);
//! - oscillation grids (Figure 12): `<grid>_<controller>_success_rate.svg`, a heat map of
//!   the success rate over magnitude (x) × frequency (y).
//!
//! Numbers are written in Rust's shortest round-trip form, so the CSVs reproduce the
//! results bit for bit.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::plot::{self, Axes, BandSeries, HeatMap, LegendCorner, Reference};

use super::grid::CellParams;
use super::paper::{self, PaperValue};
use super::runner::GridResult;
use super::RobustnessError;

fn cell_columns(params: &CellParams) -> String {
    match *params {
        CellParams::Slope { angle_deg } => format!("{angle_deg}"),
        CellParams::Oscillation {
            magnitude_deg,
            frequency_hz,
        } => format!("{magnitude_deg},{frequency_hz}"),
    }
}

fn cell_header(result: &GridResult) -> &'static str {
    if result.grid.kind.is_slope() {
        "angle_deg"
    } else {
        "magnitude_deg,frequency_hz"
    }
}

/// A grid's CSVs and plots in `dir` (the robustness directory), as an unsharded run and
/// `naohrl merge` both write them; returns their paths.
pub fn write_grid_outputs(
    dir: &Path,
    result: &GridResult,
    controller_names: &[String],
) -> Result<Vec<PathBuf>, RobustnessError> {
    let mut files = write_csvs(dir, result, controller_names)?;
    files.extend(write_plots(dir, result, controller_names)?);
    Ok(files)
}

/// Writes `<grid>.csv` and `<grid>_rounds.csv` into `dir`; returns their paths.
pub fn write_csvs(
    dir: &Path,
    result: &GridResult,
    controller_names: &[String],
) -> Result<Vec<PathBuf>, RobustnessError> {
    let name = result.grid.kind.name();
    let cells_path = dir.join(format!("{name}.csv"));
    crate::artifact::write_atomic(&cells_path, |w| {
        writeln!(
            w,
            "controller,{},platform,rounds,success_rate,ci_low,ci_high,max_distance_m,\
             mean_distance_m,falls,completed,course_length_m",
            cell_header(result)
        )?;
        for c in &result.cells {
            let s = &c.summary;
            writeln!(
                w,
                // The platform is quoted: `sine-both:7@0.25,5@0.1` has a comma.
                "{},{},\"{}\",{},{},{},{},{},{},{},{},{}",
                c.controller,
                cell_columns(&c.cell.params),
                c.cell.platform,
                s.rounds,
                s.success_rate,
                s.ci_low,
                s.ci_high,
                s.max_distance_m,
                s.mean_distance_m,
                s.falls,
                s.completed,
                result.course_length_m
            )?;
        }
        Ok(())
    })?;
    let rounds_path = dir.join(format!("{name}_rounds.csv"));
    crate::artifact::write_atomic(&rounds_path, |w| {
        writeln!(
            w,
            "controller,{},round,seed,steps,end,walked_m,distance_m",
            cell_header(result)
        )?;
        for r in &result.rounds {
            writeln!(
                w,
                "{},{},{}",
                controller_names[r.controller_index],
                cell_columns(&result.grid.cells[r.cell_index].params),
                r.csv_tail()
            )?;
        }
        Ok(())
    })?;
    Ok(vec![cells_path, rounds_path])
}

/// Writes the grid's plots into `dir`; returns their paths.
pub fn write_plots(
    dir: &Path,
    result: &GridResult,
    controller_names: &[String],
) -> Result<Vec<PathBuf>, RobustnessError> {
    let name = result.grid.kind.name();
    let mut paths = Vec::new();
    let per_controller = |ci: usize| {
        result
            .cells
            .iter()
            .filter(move |c| c.controller == controller_names[ci])
    };
    if result.grid.kind.is_slope() {
        let angle = |p: &CellParams| match *p {
            CellParams::Slope { angle_deg } => angle_deg,
            CellParams::Oscillation { magnitude_deg, .. } => magnitude_deg,
        };
        type Value<'v> = &'v dyn Fn(&super::stats::CellSummary) -> [f64; 3];
        let series = |value: Value<'_>| -> Vec<BandSeries> {
            (0..controller_names.len())
                .map(|ci| {
                    let v: Vec<[f64; 3]> = per_controller(ci).map(|c| value(&c.summary)).collect();
                    BandSeries {
                        name: controller_names[ci].clone(),
                        x: per_controller(ci).map(|c| angle(&c.cell.params)).collect(),
                        y: v.iter().map(|v| v[1]).collect(),
                        low: v.iter().map(|v| v[0]).collect(),
                        high: v.iter().map(|v| v[2]).collect(),
                    }
                })
                .collect()
        };
        let kind = result.grid.kind;
        let reference = |value: &dyn Fn(&CellParams) -> Option<PaperValue>| -> Vec<Reference> {
            let points: Vec<[f64; 4]> = result
                .grid
                .cells
                .iter()
                .filter_map(|c| {
                    value(&c.params).map(|v| [angle(&c.params), v.value, v.low, v.high])
                })
                .collect();
            if points.is_empty() {
                return Vec::new();
            }
            vec![Reference {
                name: "the paper's HRL (values its text gives)".into(),
                points,
            }]
        };
        let rounds = result.cells.first().map_or(0, |c| c.summary.rounds);
        let success = dir.join(format!("{name}_success_rate.svg"));
        plot::interval_plot(
            &success,
            &Axes::new(
                &format!("Success rate, {name} ({rounds} rounds per angle)"),
                &format!("{name} slope angle (°)"),
                "success rate (mean distance / course length)",
            )
            .with_legend(LegendCorner::LowerLeft),
            &series(&|s| [s.ci_low, s.success_rate, s.ci_high]),
            Some("95% interval"),
            &reference(&|c| paper::success_rate(kind, c)),
        )?;
        paths.push(success);
        let distance = dir.join(format!("{name}_max_distance.svg"));
        plot::interval_plot(
            &distance,
            &Axes::new(
                &format!("Maximal walking distance, {name} ({rounds} rounds per angle)"),
                &format!("{name} slope angle (°)"),
                "maximal walking distance (m)",
            )
            .with_legend(LegendCorner::LowerLeft),
            &series(&|s| [s.max_distance_m; 3]),
            None,
            &reference(&|c| paper::max_distance_m(kind, c)),
        )?;
        paths.push(distance);
    } else {
        let (mags, freqs) = (&result.grid.magnitudes_deg, &result.grid.frequencies_hz);
        for (ci, controller) in controller_names.iter().enumerate() {
            // Heat map rows are frequencies (row 0 at the bottom), columns magnitudes;
            // cells are magnitude-major.
            let mut values = vec![f64::NAN; mags.len() * freqs.len()];
            for c in per_controller(ci) {
                let (m, f) = (c.cell_index / freqs.len(), c.cell_index % freqs.len());
                values[f * mags.len() + m] = c.summary.success_rate;
            }
            let path = dir.join(format!("{name}_{controller}_success_rate.svg"));
            let title = match result.grid.kind {
                super::grid::GridKind::RotatingBoth => {
                    format!("Success rate of {controller}, pitch and roll rotating")
                }
                _ => format!("Success rate of {controller}, rotating platform (pitch)"),
            };
            plot::heat_map(
                &path,
                &Axes::new(&title, "magnitude (°)", "frequency (Hz)"),
                &HeatMap {
                    x_labels: mags.iter().map(|m| format!("{m}")).collect(),
                    y_labels: freqs.iter().map(|f| format!("{f}")).collect(),
                    values,
                    value_label: "success rate".into(),
                    range: Some((0.0, 1.0)),
                    decimals: 2,
                },
            )?;
            paths.push(path);
        }
    }
    Ok(paths)
}

//! The robustness grids (docs/design.md section 7): which platforms a controller is tried on.
//!
//! - `uphill`: static pitch +θ for each angle θ (degrees, ≥ 0), with the uphill controller;
//! - `downhill`: static pitch −θ for each angle θ (given as the slope's magnitude, ≥ 0),
//!   with the downhill controller;
//! - `rotating`: `sine-pitch:M@F` for each magnitude M × frequency F, with the rotating
//!   controller;
//! - `rotating-both`: the same magnitude × frequency grid on a platform that rotates about
//!   both axes at once (the paper's future work): pitch `M@F` and roll
//!   `(r_a·M)@(r_f·F)`, with `r_a`, `r_f` from the config (default 1 and 1: the roll
//!   repeats the pitch, so the platform tilts about the diagonal with an amplitude of
//!   √2·M; both axes are still checked against the allowed maximum separately, as
//!   [`PlatformSpec::max_abs_deg`] does).

use serde::{Deserialize, Serialize};

use crate::sim::platform_spec::PlatformSpec;
use crate::task::Stage;

use super::{RobustnessConfig, RobustnessError};

/// One of the four grids.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum GridKind {
    Uphill,
    Downhill,
    Rotating,
    RotatingBoth,
}

impl GridKind {
    pub const ALL: [GridKind; 4] = [
        GridKind::Uphill,
        GridKind::Downhill,
        GridKind::Rotating,
        GridKind::RotatingBoth,
    ];

    pub fn name(self) -> &'static str {
        match self {
            GridKind::Uphill => "uphill",
            GridKind::Downhill => "downhill",
            GridKind::Rotating => "rotating",
            GridKind::RotatingBoth => "rotating-both",
        }
    }

    /// The grid's fixed index in the seed path (independent of which grids are run, so
    /// a grid's results do not change when another grid is left out).
    pub fn seed_index(self) -> u64 {
        match self {
            GridKind::Uphill => 0,
            GridKind::Downhill => 1,
            GridKind::Rotating => 2,
            GridKind::RotatingBoth => 3,
        }
    }

    /// The training stage whose controller this grid evaluates.
    pub fn stage(self) -> Stage {
        match self {
            GridKind::Uphill => Stage::Uphill,
            GridKind::Downhill => Stage::Downhill,
            GridKind::Rotating | GridKind::RotatingBoth => Stage::Rotating,
        }
    }

    /// Static slope grids (Figure 11) rather than magnitude × frequency (Figure 12).
    pub fn is_slope(self) -> bool {
        matches!(self, GridKind::Uphill | GridKind::Downhill)
    }
}

impl std::fmt::Display for GridKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Where a cell sits in its grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(untagged)]
pub enum CellParams {
    /// A static slope: its magnitude (degrees, ≥ 0; the sign comes from the grid).
    Slope { angle_deg: f64 },
    /// An oscillating platform: magnitude (degrees) and frequency (Hz) of the pitch.
    Oscillation {
        magnitude_deg: f64,
        frequency_hz: f64,
    },
}

/// One cell: its parameters and the platform they give.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    pub params: CellParams,
    pub platform: PlatformSpec,
}

impl Cell {
    /// A short label for tables and logs ("12°", "8°@0.0417Hz").
    pub fn label(&self) -> String {
        match self.params {
            CellParams::Slope { angle_deg } => format!("{angle_deg}deg"),
            CellParams::Oscillation {
                magnitude_deg,
                frequency_hz,
            } => format!("{magnitude_deg}deg@{frequency_hz}Hz"),
        }
    }
}

/// A grid: its kind and its cells in order (slope: by the configured angles; oscillation:
/// magnitude-major, i.e. cell = magnitude_index · frequencies + frequency_index).
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    pub kind: GridKind,
    pub cells: Vec<Cell>,
    /// For oscillation grids: the axes of the heat map.
    pub magnitudes_deg: Vec<f64>,
    pub frequencies_hz: Vec<f64>,
}

fn check_list(key: &str, values: &[f64], what: &str) -> Result<(), RobustnessError> {
    if values.is_empty() {
        return Err(RobustnessError::Grid(format!(
            "{key} is empty: give at least one {what}"
        )));
    }
    if let Some(v) = values.iter().find(|v| !v.is_finite() || **v < 0.0) {
        return Err(RobustnessError::Grid(format!(
            "{key} contains {v}: every {what} must be a finite number >= 0"
        )));
    }
    Ok(())
}

fn check_angle(key: &str, angle_deg: f64, max_deg: f64) -> Result<(), RobustnessError> {
    if angle_deg > max_deg {
        return Err(RobustnessError::Grid(format!(
            "{key}: {angle_deg}° is beyond the allowed platform angle of {max_deg}° \
             (robustness.max_platform_angle_deg)"
        )));
    }
    Ok(())
}

impl Grid {
    /// Builds and checks the grid `kind` from the `[robustness]` values: an empty list, a
    /// negative or non-finite value, or an angle beyond the allowed maximum is an error.
    pub fn build(kind: GridKind, values: &RobustnessConfig) -> Result<Grid, RobustnessError> {
        let max = values.max_platform_angle_deg;
        if !(max.is_finite() && max > 0.0 && max < 90.0) {
            return Err(RobustnessError::Grid(format!(
                "robustness.max_platform_angle_deg = {max} must be in (0, 90)"
            )));
        }
        let slope = |key: &str, angles: &[f64], sign: f64| -> Result<Grid, RobustnessError> {
            check_list(key, angles, "angle (degrees)")?;
            let mut cells = Vec::with_capacity(angles.len());
            for &a in angles {
                check_angle(key, a, max)?;
                cells.push(Cell {
                    params: CellParams::Slope { angle_deg: a },
                    platform: PlatformSpec::static_pitch_deg(sign * a),
                });
            }
            Ok(Grid {
                kind,
                cells,
                magnitudes_deg: Vec::new(),
                frequencies_hz: Vec::new(),
            })
        };
        match kind {
            GridKind::Uphill => slope(
                "robustness.uphill_angles_deg",
                &values.uphill_angles_deg,
                1.0,
            ),
            GridKind::Downhill => slope(
                "robustness.downhill_angles_deg",
                &values.downhill_angles_deg,
                -1.0,
            ),
            GridKind::Rotating | GridKind::RotatingBoth => {
                check_list(
                    "robustness.magnitudes_deg",
                    &values.magnitudes_deg,
                    "magnitude (degrees)",
                )?;
                check_list(
                    "robustness.frequencies_hz",
                    &values.frequencies_hz,
                    "frequency (Hz)",
                )?;
                let (ra, rf) = (
                    values.both_roll_amplitude_ratio,
                    values.both_roll_frequency_ratio,
                );
                if kind == GridKind::RotatingBoth {
                    for (key, r) in [
                        ("robustness.both_roll_amplitude_ratio", ra),
                        ("robustness.both_roll_frequency_ratio", rf),
                    ] {
                        if !(r.is_finite() && r >= 0.0) {
                            return Err(RobustnessError::Grid(format!(
                                "{key} = {r} must be a finite number >= 0"
                            )));
                        }
                    }
                }
                let mut cells = Vec::new();
                for &m in &values.magnitudes_deg {
                    check_angle("robustness.magnitudes_deg", m, max)?;
                    if kind == GridKind::RotatingBoth {
                        check_angle(
                            "robustness.magnitudes_deg (roll on rotating-both)",
                            ra * m,
                            max,
                        )?;
                    }
                    for &f in &values.frequencies_hz {
                        let platform = match kind {
                            GridKind::Rotating => PlatformSpec::sine_pitch(m, f),
                            _ => PlatformSpec::sine_both((m, f), (ra * m, rf * f)),
                        };
                        cells.push(Cell {
                            params: CellParams::Oscillation {
                                magnitude_deg: m,
                                frequency_hz: f,
                            },
                            platform,
                        });
                    }
                }
                Ok(Grid {
                    kind,
                    cells,
                    magnitudes_deg: values.magnitudes_deg.clone(),
                    frequencies_hz: values.frequencies_hz.clone(),
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::platform_spec::AxisMotion;

    fn values() -> RobustnessConfig {
        RobustnessConfig {
            uphill_angles_deg: vec![0.0, 10.0],
            downhill_angles_deg: vec![4.0],
            magnitudes_deg: vec![1.0, 8.0],
            frequencies_hz: vec![0.025, 0.25, 0.5],
            both_roll_amplitude_ratio: 0.5,
            both_roll_frequency_ratio: 2.0,
            max_platform_angle_deg: 35.0,
            ..RobustnessConfig::default()
        }
    }

    #[test]
    fn cells_carry_the_signed_platforms_in_magnitude_major_order() {
        let v = values();
        let up = Grid::build(GridKind::Uphill, &v).unwrap();
        assert_eq!(up.cells[1].platform, PlatformSpec::static_pitch_deg(10.0));
        let down = Grid::build(GridKind::Downhill, &v).unwrap();
        assert_eq!(down.cells[0].platform, PlatformSpec::static_pitch_deg(-4.0));
        let rot = Grid::build(GridKind::Rotating, &v).unwrap();
        assert_eq!(rot.cells.len(), 6);
        // Cell 4 = magnitude 1 (8°), frequency 1 (0.25 Hz).
        assert_eq!(rot.cells[4].platform, PlatformSpec::sine_pitch(8.0, 0.25));
        let both = Grid::build(GridKind::RotatingBoth, &v).unwrap();
        assert_eq!(
            both.cells[5].platform.roll,
            AxisMotion::Sine {
                amplitude_deg: 4.0,
                frequency_hz: 1.0
            }
        );
        assert_eq!(both.cells[5].platform.to_string(), "sine-both:8@0.5,4@1");
    }

    #[test]
    fn empty_negative_and_too_steep_grids_are_errors_naming_the_key() {
        type Change = Box<dyn Fn(&mut RobustnessConfig)>;
        let cases: Vec<(GridKind, Change, &str)> = vec![
            (
                GridKind::Uphill,
                Box::new(|v| v.uphill_angles_deg.clear()),
                "uphill_angles_deg is empty",
            ),
            (
                GridKind::Rotating,
                Box::new(|v| v.frequencies_hz.clear()),
                "frequencies_hz is empty",
            ),
            (
                GridKind::Rotating,
                Box::new(|v| v.frequencies_hz[1] = -0.1),
                "frequencies_hz contains -0.1",
            ),
            (
                GridKind::Downhill,
                Box::new(|v| v.downhill_angles_deg[0] = f64::NAN),
                "NaN",
            ),
            (
                GridKind::Uphill,
                Box::new(|v| v.uphill_angles_deg[1] = 40.0),
                "beyond the allowed",
            ),
            (
                GridKind::Rotating,
                Box::new(|v| v.magnitudes_deg[0] = 36.0),
                "beyond the allowed",
            ),
            (
                GridKind::RotatingBoth,
                Box::new(|v| v.both_roll_amplitude_ratio = 5.0),
                "roll on rotating-both",
            ),
            (
                GridKind::Uphill,
                Box::new(|v| v.max_platform_angle_deg = 95.0),
                "(0, 90)",
            ),
        ];
        for (kind, change, expected) in cases {
            let mut v = values();
            change(&mut v);
            let err = Grid::build(kind, &v).unwrap_err().to_string();
            assert!(err.contains(expected), "{kind}: {err:?} lacks {expected:?}");
        }
    }
}

//! What the paper's text says of its HRL controller on the grids (Xi & Chen 2020, section
//! IV, the paragraphs on Figures 11 and 12; the figures themselves are not in the text, so
//! only the values the text states are here), drawn beside ours and checked in the report.
//!
//! - Uphill (Figure 11a): success rate 1 below 10°; at 28° 0.04 (interval +0.021/−0.03) and
//!   a maximal walking distance of 0.13 m (+0.06/−0.11).
//! - Downhill (Figure 11c): success rate and distance "begin to drop from 12 degrees" (1
//!   below 12°); at 33° 0.041 (+0.023/−0.037) and 0.33 m (+0.11/−0.29).
//! - Rotating (Figure 12a, b): 1 for magnitudes below 8° at frequencies below 0.0417 Hz;
//!   0 at 0.25 Hz for 14°, 15° and 18°.
//!
//! The paper's platform length is not given, so its distances are in its own metres; its
//! success rates are fractions of its platform, like ours of the course length.

use super::grid::{CellParams, GridKind};

/// A value the paper's text gives for one cell: (low, value, high), low = high = value
/// where it gives no interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperValue {
    pub low: f64,
    pub value: f64,
    pub high: f64,
}

impl PaperValue {
    const fn exact(value: f64) -> PaperValue {
        PaperValue {
            low: value,
            value,
            high: value,
        }
    }
}

/// The slope angles (degrees) of the paper's grids below which it states a success rate
/// of 1: uphill "smaller than 10 degrees", downhill dropping "from 12 degrees".
fn full_success_below_deg(kind: GridKind) -> Option<f64> {
    match kind {
        GridKind::Uphill => Some(10.0),
        GridKind::Downhill => Some(12.0),
        _ => None,
    }
}

/// The paper's success rate at a cell of `kind`, where its text gives one.
pub fn success_rate(kind: GridKind, cell: &CellParams) -> Option<PaperValue> {
    match (kind, *cell) {
        (GridKind::Uphill | GridKind::Downhill, CellParams::Slope { angle_deg }) => {
            if angle_deg < full_success_below_deg(kind)? {
                return Some(PaperValue::exact(1.0));
            }
            match (kind, angle_deg) {
                (GridKind::Uphill, 28.0) => Some(PaperValue {
                    low: 0.04 - 0.03,
                    value: 0.04,
                    high: 0.04 + 0.021,
                }),
                (GridKind::Downhill, 33.0) => Some(PaperValue {
                    low: 0.041 - 0.037,
                    value: 0.041,
                    high: 0.041 + 0.023,
                }),
                _ => None,
            }
        }
        (
            GridKind::Rotating,
            CellParams::Oscillation {
                magnitude_deg,
                frequency_hz,
            },
        ) => {
            if magnitude_deg < 8.0 && frequency_hz < 0.0417 {
                Some(PaperValue::exact(1.0))
            } else if frequency_hz == 0.25 && [14.0, 15.0, 18.0].contains(&magnitude_deg) {
                Some(PaperValue::exact(0.0))
            } else {
                None
            }
        }
        _ => None,
    }
}

/// The paper's maximal walking distance (m) at a slope cell, where its text gives one.
pub fn max_distance_m(kind: GridKind, cell: &CellParams) -> Option<PaperValue> {
    match (kind, *cell) {
        (GridKind::Uphill, CellParams::Slope { angle_deg: 28.0 }) => Some(PaperValue {
            low: 0.13 - 0.11,
            value: 0.13,
            high: 0.13 + 0.06,
        }),
        (GridKind::Downhill, CellParams::Slope { angle_deg: 33.0 }) => Some(PaperValue {
            low: 0.33 - 0.29,
            value: 0.33,
            high: 0.33 + 0.11,
        }),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slope(angle_deg: f64) -> CellParams {
        CellParams::Slope { angle_deg }
    }

    #[test]
    fn the_papers_statements_are_found_at_their_cells_only() {
        let up = |a| success_rate(GridKind::Uphill, &slope(a)).map(|v| v.value);
        assert_eq!([up(0.0), up(6.0), up(10.0)], [Some(1.0), Some(1.0), None]);
        let at28 = success_rate(GridKind::Uphill, &slope(28.0)).unwrap();
        assert!((at28.low - 0.01).abs() < 1e-12 && (at28.high - 0.061).abs() < 1e-12);
        let down = |a| success_rate(GridKind::Downhill, &slope(a)).map(|v| v.value);
        assert_eq!(
            [down(10.0), down(12.0), down(33.0)],
            [Some(1.0), None, Some(0.041)]
        );
        let rot = |m, f| {
            success_rate(
                GridKind::Rotating,
                &CellParams::Oscillation {
                    magnitude_deg: m,
                    frequency_hz: f,
                },
            )
            .map(|v| v.value)
        };
        assert_eq!(rot(6.0, 0.031), Some(1.0));
        assert_eq!(rot(8.0, 0.031), None);
        assert_eq!(rot(6.0, 0.0417), None);
        assert_eq!(rot(15.0, 0.25), Some(0.0));
        assert_eq!(
            max_distance_m(GridKind::Downhill, &slope(33.0)).map(|v| v.value),
            Some(0.33)
        );
        assert_eq!(max_distance_m(GridKind::Uphill, &slope(20.0)), None);
    }
}

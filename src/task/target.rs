//! What the task aims the CoP at and which control steps it judges: the one desired CoP
//! (reward, metric, model-based cost, action table and every figure use it), and the
//! physical single-support test.
//!
//! - Desired CoP: the centre of the support foot's four sensors plus
//!   `task.desired_cop_offset_m` (default 0), in the support foot's ankle frame, the frame of
//!   the state's CoP. The offset's y is mirrored on the right foot, so a positive y points
//!   outward on both feet and the target stays left–right symmetric.
//! - Physical single support: the gait clock says single support *and* the swing foot
//!   carries less than `task.single_support_max_swing_load` of the summed FSR load. On the
//!   clock alone about a fifth of the single-support samples have the swing foot already
//!   loaded (it lands early), and there the CoP sits between the feet by design.

use crate::sim::cop::sensor_centre_m;
use crate::task::{Foot, SupportPhase};

/// The desired CoP of `foot` (m, its ankle frame) for an offset from the sensor centre.
pub fn desired_cop_m(foot: Foot, offset_m: [f64; 2]) -> [f64; 2] {
    let centre = sensor_centre_m(foot);
    let y_sign = match foot {
        Foot::Left => 1.0,
        Foot::Right => -1.0,
    };
    [centre[0] + offset_m[0], centre[1] + y_sign * offset_m[1]]
}

/// The swing foot's share of the summed FSR load (0 when nothing is loaded: a robot in
/// the air has no support at all, which [`is_physical_single_support`] rejects separately).
/// `fsr` is left then right, as the environment reports it.
pub fn swing_load_fraction(support: Foot, fsr: &[[f64; 4]; 2]) -> f64 {
    let (support_n, swing_n) = loads_n(support, fsr);
    let total = support_n + swing_n;
    if total > 0.0 {
        swing_n / total
    } else {
        0.0
    }
}

fn loads_n(support: Foot, fsr: &[[f64; 4]; 2]) -> (f64, f64) {
    let left: f64 = fsr[0].iter().sum();
    let right: f64 = fsr[1].iter().sum();
    match support {
        Foot::Left => (left, right),
        Foot::Right => (right, left),
    }
}

/// Whether a control step counts as single support for the metric and the reward.
pub fn is_physical_single_support(
    phase: SupportPhase,
    support: Foot,
    fsr: &[[f64; 4]; 2],
    max_swing_load: f64,
) -> bool {
    let (support_n, _) = loads_n(support, fsr);
    phase == SupportPhase::Single
        && support_n > 0.0
        && swing_load_fraction(support, fsr) < max_swing_load
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_desired_point_is_the_sensor_centre_plus_a_mirrored_offset() {
        for foot in [Foot::Left, Foot::Right] {
            assert_eq!(desired_cop_m(foot, [0.0; 2]), sensor_centre_m(foot));
        }
        let l = desired_cop_m(Foot::Left, [0.01, 0.002]);
        let r = desired_cop_m(Foot::Right, [0.01, 0.002]);
        assert!((l[0] - 0.03015).abs() < 1e-12 && (l[1] - 0.0064).abs() < 1e-12);
        assert!((r[0] - 0.03015).abs() < 1e-12 && (r[1] + 0.0064).abs() < 1e-12);
    }

    /// Synthetic FSR readings over a gait-clock sequence: the physical count is 0 when both
    /// feet carry the same load and equals the clock's when the swing foot carries nothing.
    #[test]
    fn physical_single_support_follows_the_swing_foot_load() {
        let phases = [
            SupportPhase::Double,
            SupportPhase::Single,
            SupportPhase::Single,
            SupportPhase::Double,
            SupportPhase::Single,
        ];
        let feet = [Foot::Left, Foot::Left, Foot::Left, Foot::Right, Foot::Right];
        let count = |fsr_of: &dyn Fn(Foot) -> [[f64; 4]; 2]| {
            phases
                .iter()
                .zip(&feet)
                .filter(|(&p, &f)| is_physical_single_support(p, f, &fsr_of(f), 0.02))
                .count()
        };
        let clock = phases
            .iter()
            .filter(|&&p| p == SupportPhase::Single)
            .count();
        let equal = |_: Foot| [[6.0, 7.0, 6.0, 7.0], [7.0, 6.0, 7.0, 6.0]];
        assert_eq!(count(&equal), 0);
        let swing_free = |f: Foot| match f {
            Foot::Left => [[12.0, 14.0, 13.0, 13.0], [0.0; 4]],
            Foot::Right => [[0.0; 4], [12.0, 14.0, 13.0, 13.0]],
        };
        assert_eq!(count(&swing_free), clock);
        // The threshold is a share of the summed load: 1 N of 52 N passes at 2%, 2 N not.
        let light = [[13.0; 4], [0.25; 4]];
        assert!(is_physical_single_support(
            SupportPhase::Single,
            Foot::Left,
            &light,
            0.02
        ));
        let heavier = [[13.0; 4], [0.5; 4]];
        assert!(!is_physical_single_support(
            SupportPhase::Single,
            Foot::Left,
            &heavier,
            0.02
        ));
        // Nothing loaded (in the air) is no support.
        assert!(!is_physical_single_support(
            SupportPhase::Single,
            Foot::Left,
            &[[0.0; 4]; 2],
            0.02
        ));
        assert_eq!(swing_load_fraction(Foot::Left, &[[0.0; 4]; 2]), 0.0);
    }
}

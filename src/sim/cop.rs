//! Foot pressure sensors and the centre of pressure, equations (1)–(4) of the paper.
//!
//! Each foot has four FSRs at the NAO positions (ankle frame, on the sole plane). A
//! contact force at a point of the sole is split over the four sensors bilinearly on the
//! sensor rectangle (clamped to it), so the readings add up to the normal force and their
//! CoP is the contact point's when it lies inside the rectangle.
//!
//! The ankle frame's origin is the ankle, not the sensor centre: the centre of a foot's
//! four sensors is about (0.020, ±0.0044) m in it. What the task aims the CoP at is the
//! task's business (`task::target`), built on [`sensor_centre_m`].

use crate::sim::joints::Foot;

/// FSR positions (x, y) in the ankle frame (m): front-left, front-right, rear-left,
/// rear-right (the NAO's published sensor positions).
pub const FSR_LEFT: [[f64; 2]; 4] = [
    [0.07025, 0.0299],
    [0.07025, -0.0231],
    [-0.03025, 0.0299],
    [-0.02965, -0.0191],
];
pub const FSR_RIGHT: [[f64; 2]; 4] = [
    [0.07025, 0.0231],
    [0.07025, -0.0299],
    [-0.03025, 0.0191],
    [-0.02965, -0.0299],
];

pub fn fsr_positions(foot: Foot) -> &'static [[f64; 2]; 4] {
    match foot {
        Foot::Left => &FSR_LEFT,
        Foot::Right => &FSR_RIGHT,
    }
}

/// The centre of a foot's four sensors (m, ankle frame): the mean of their positions.
pub fn sensor_centre_m(foot: Foot) -> [f64; 2] {
    let p = fsr_positions(foot);
    let mean = |k: usize| p.iter().map(|s| s[k]).sum::<f64>() / 4.0;
    [mean(0), mean(1)]
}

/// Adds a normal force `force_n` acting at `point` (ankle frame, m) to the four readings:
/// bilinear weights on the rectangle spanned by the sensors, clamped to it.
pub fn split_force(foot: Foot, point: [f64; 2], force_n: f64, readings: &mut [f64; 4]) {
    let p = fsr_positions(foot);
    let x_front = 0.5 * (p[0][0] + p[1][0]);
    let x_rear = 0.5 * (p[2][0] + p[3][0]);
    let y_left = 0.5 * (p[0][1] + p[2][1]);
    let y_right = 0.5 * (p[1][1] + p[3][1]);
    let u = ((point[0] - x_rear) / (x_front - x_rear)).clamp(0.0, 1.0);
    let v = ((point[1] - y_right) / (y_left - y_right)).clamp(0.0, 1.0);
    readings[0] += force_n * u * v;
    readings[1] += force_n * u * (1.0 - v);
    readings[2] += force_n * (1.0 - u) * v;
    readings[3] += force_n * (1.0 - u) * (1.0 - v);
}

/// Equations (1)–(2): the CoP of one foot from its four readings, in its ankle frame.
/// `None` when the foot carries no load.
pub fn foot_cop(foot: Foot, readings: &[f64; 4]) -> Option<[f64; 2]> {
    let total: f64 = readings.iter().sum();
    if total <= 1e-9 {
        return None;
    }
    let p = fsr_positions(foot);
    let x = (0..4).map(|i| p[i][0] * readings[i]).sum::<f64>() / total;
    let y = (0..4).map(|i| p[i][1] * readings[i]).sum::<f64>() / total;
    Some([x, y])
}

/// Equations (3)–(4) written for a reference foot `a` and the other foot `b`:
/// `cop = cop_a·Fa/(Fa+Fb) + (cop_b + d)·Fb/(Fa+Fb)` with `d = (dx, dy)` the offset of foot
/// b's frame in foot a's frame. With a = left this is the paper's form.
pub fn combined_cop(
    cop_a: [f64; 2],
    force_a: f64,
    cop_b: [f64; 2],
    force_b: f64,
    offset_b_in_a: [f64; 2],
) -> [f64; 2] {
    let total = force_a + force_b;
    let wa = force_a / total;
    let wb = force_b / total;
    [
        cop_a[0] * wa + (cop_b[0] + offset_b_in_a[0]) * wb,
        cop_a[1] * wa + (cop_b[1] + offset_b_in_a[1]) * wb,
    ]
}

/// The measured CoP in the support foot's frame from both feet's readings; `None` when
/// neither foot is loaded. A foot without load drops out, so in single support this is
/// equations (1)–(2) of the support foot.
pub fn measured_cop(
    support: Foot,
    support_readings: &[f64; 4],
    other_readings: &[f64; 4],
    other_offset_m: [f64; 2],
) -> Option<[f64; 2]> {
    let other = match support {
        Foot::Left => Foot::Right,
        Foot::Right => Foot::Left,
    };
    let fa: f64 = support_readings.iter().sum();
    let fb: f64 = other_readings.iter().sum();
    match (
        foot_cop(support, support_readings),
        foot_cop(other, other_readings),
    ) {
        (Some(a), Some(b)) => Some(combined_cop(a, fa, b, fb, other_offset_m)),
        (Some(a), None) => Some(a),
        (None, Some(b)) => Some([b[0] + other_offset_m[0], b[1] + other_offset_m[1]]),
        (None, None) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_foot_cop_matches_hand_computed_values() {
        // Left foot, readings 1, 2, 3, 4 N: x = (0.07025·3 − 0.03025·3 − 0.02965·4)/10.
        let r = [1.0, 2.0, 3.0, 4.0];
        let [x, y] = foot_cop(Foot::Left, &r).unwrap();
        let x_hand = (0.07025 * 1.0 + 0.07025 * 2.0 - 0.03025 * 3.0 - 0.02965 * 4.0) / 10.0;
        let y_hand = (0.0299 * 1.0 - 0.0231 * 2.0 + 0.0299 * 3.0 - 0.0191 * 4.0) / 10.0;
        assert!((x - x_hand).abs() < 1e-15 && (y - y_hand).abs() < 1e-15);
        assert!((x - 0.000_14).abs() < 1e-9, "{x}");
        assert!(foot_cop(Foot::Left, &[0.0; 4]).is_none());
    }

    #[test]
    fn double_support_cop_matches_equations_3_and_4() {
        // Left CoP (0.02, 0.004) with 30 N; right CoP (0.01, -0.004) with 10 N, the right
        // foot 0.05 m ahead and 0.1 m to the right: x = 0.02·0.75 + 0.06·0.25 = 0.03,
        // y = 0.004·0.75 + (−0.104)·0.25 = −0.023.
        let [x, y] = combined_cop([0.02, 0.004], 30.0, [0.01, -0.004], 10.0, [0.05, -0.1]);
        assert!((x - 0.03).abs() < 1e-15, "{x}");
        assert!((y + 0.023).abs() < 1e-15, "{y}");
    }

    #[test]
    fn split_force_preserves_the_force_and_its_point() {
        let mut r = [0.0; 4];
        split_force(Foot::Right, [0.03, -0.01], 20.0, &mut r);
        assert!((r.iter().sum::<f64>() - 20.0).abs() < 1e-12);
        let [x, y] = foot_cop(Foot::Right, &r).unwrap();
        // Inside the rectangle the CoP is the point, up to the non-rectangular sensor
        // layout (rear x differs by 0.6 mm, right-foot y by 4 mm between front and rear).
        assert!(
            (x - 0.03).abs() < 1e-3 && (y + 0.01).abs() < 3e-3,
            "{x} {y}"
        );
        let mut r = [0.0; 4];
        split_force(Foot::Left, [0.5, 0.5], 5.0, &mut r);
        assert!((r[0] - 5.0).abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn sensor_centre_is_the_mean_of_the_four_sensors_not_the_ankle() {
        let [x, y] = sensor_centre_m(Foot::Left);
        assert!((x - 0.020_15).abs() < 1e-12 && (y - 0.0044).abs() < 1e-12);
        let [_, y] = sensor_centre_m(Foot::Right);
        assert!((y + 0.0044).abs() < 1e-12);
    }
}

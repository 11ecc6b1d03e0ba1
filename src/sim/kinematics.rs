//! Analytic leg kinematics of the NAO model: hip offsets, segment lengths, the inverse
//! kinematics that places a sole parallel to the torso, and the forward kinematics that
//! checks it. Torso frame: x forward, y left, z up, origin at the torso link origin.

/// Hip joints (roll and pitch axes meet here) below the torso origin (m).
pub const HIP_Z_M: f64 = -0.085;
/// Lateral hip offset of each leg (m): left at +y, right at -y.
pub const HIP_Y_M: f64 = 0.050;
/// Hip pitch to knee (m).
pub const THIGH_M: f64 = 0.100;
/// Knee to ankle pitch (m).
pub const TIBIA_M: f64 = 0.1029;
/// Ankle axes to the sole plane (m).
pub const SOLE_HEIGHT_M: f64 = 0.04511;

/// Joint angles of one leg (rad): hip roll, hip pitch, knee pitch, ankle pitch, ankle roll.
pub type LegAngles = [f64; 5];

#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("the leg cannot reach a sole {distance_m:.4} m from the hip (longest {max_m:.4} m)")]
pub struct Unreachable {
    pub distance_m: f64,
    pub max_m: f64,
}

/// Joint angles that put the sole point (the ankle's projection on the sole plane) at
/// `sole` (relative to the hip joint, torso frame), sole parallel to the torso.
///
/// Hip roll tilts the leg plane toward the foot; the knee comes from the law of cosines;
/// ankle pitch and roll cancel the hip's so the sole stays parallel to the torso.
pub fn leg_ik(sole: [f64; 3]) -> Result<LegAngles, Unreachable> {
    let [hip_roll, hip_pitch, knee] = reach_ankle([sole[0], sole[1], sole[2] + SOLE_HEIGHT_M])?;
    let ankle_pitch = -(hip_pitch + knee);
    let ankle_roll = -hip_roll;
    Ok([hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll])
}

/// Joint angles that put the sole point at `sole` (relative to the hip joint, torso
/// frame) with the sole's normal along `normal` (a unit vector in the torso frame; (0, 0,
/// 1) is [`leg_ik`]'s sole parallel to the torso).
///
/// The ankle sits `SOLE_HEIGHT_M` from the sole point along the normal; hip roll, hip
/// pitch and knee reach it as in [`leg_ik`]. The foot's rotation is Rx(hip roll) ·
/// Ry(total pitch) · Rx(ankle roll): with the hip roll fixed by the ankle's position, the
/// ankle pitch and roll turn the foot's z axis onto `normal` exactly (five joints cannot
/// also hold the foot's yaw: it turns by about total pitch × sin(hip roll)).
pub fn leg_ik_with_normal(sole: [f64; 3], normal: [f64; 3]) -> Result<LegAngles, Unreachable> {
    let h = SOLE_HEIGHT_M;
    let ankle = [
        sole[0] + h * normal[0],
        sole[1] + h * normal[1],
        sole[2] + h * normal[2],
    ];
    let [hip_roll, hip_pitch, knee] = reach_ankle(ankle)?;
    // The normal in the leg plane's frame (after hip roll): Rx(-hip roll) · normal, which
    // Ry(total pitch) · Rx(ankle roll) must turn e_z onto: (cos r sin p, -sin r, cos r cos p).
    let (s, c) = hip_roll.sin_cos();
    let n = [
        normal[0],
        c * normal[1] + s * normal[2],
        -s * normal[1] + c * normal[2],
    ];
    let ankle_roll = (-n[1]).clamp(-1.0, 1.0).asin();
    let total_pitch = n[0].atan2(n[2]);
    let ankle_pitch = total_pitch - (hip_pitch + knee);
    Ok([hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll])
}

/// Hip roll, hip pitch and knee that put the ankle at `ankle` (relative to the hip joint,
/// torso frame).
fn reach_ankle(ankle: [f64; 3]) -> Result<[f64; 3], Unreachable> {
    let hip_roll = ankle[1].atan2(-ankle[2]);
    // Distance below the hip inside the rolled leg plane.
    let down = (ankle[1] * ankle[1] + ankle[2] * ankle[2]).sqrt();
    let reach = (ankle[0] * ankle[0] + down * down).sqrt();
    let max_m = THIGH_M + TIBIA_M;
    if reach > max_m || reach < (THIGH_M - TIBIA_M).abs() {
        return Err(Unreachable {
            distance_m: reach,
            max_m,
        });
    }
    let (a, b) = (THIGH_M, TIBIA_M);
    let cos_inner = ((a * a + b * b - reach * reach) / (2.0 * a * b)).clamp(-1.0, 1.0);
    let knee = std::f64::consts::PI - cos_inner.acos();
    // Angle at the hip between the thigh and the hip-ankle line.
    let cos_hip = ((a * a + reach * reach - b * b) / (2.0 * a * reach)).clamp(-1.0, 1.0);
    let beta = cos_hip.acos();
    let alpha = ankle[0].atan2(down);
    Ok([hip_roll, -(alpha + beta), knee])
}

/// Sole point relative to the hip joint (torso frame) for the given angles, and the sole's
/// rotation as (roll, pitch) residuals: the forward kinematics `leg_ik` inverts.
pub fn leg_fk(q: &LegAngles) -> ([f64; 3], [f64; 2]) {
    let [roll, pitch, knee, ankle_pitch, ankle_roll] = *q;
    // In the leg plane (after hip roll): x forward, w downward.
    let x = -THIGH_M * pitch.sin() - TIBIA_M * (pitch + knee).sin();
    let w = THIGH_M * pitch.cos() + TIBIA_M * (pitch + knee).cos();
    // Rolled about x: the downward vector (0, 0, -w) becomes (0, w sin r, -w cos r).
    let ankle = [x, w * roll.sin(), -w * roll.cos()];
    let total_pitch = pitch + knee + ankle_pitch;
    let total_roll = roll + ankle_roll;
    // Sole point: SOLE_HEIGHT below the ankle along the foot's own -z, with the foot
    // rotation R = Rx(roll) Ry(total_pitch) Rx(ankle_roll).
    let mid = mat_mul(&rot_x(roll), &rot_y(total_pitch));
    let foot = mat_mul(&mid, &rot_x(ankle_roll));
    let h = SOLE_HEIGHT_M;
    let sole = [
        ankle[0] - foot[0][2] * h,
        ankle[1] - foot[1][2] * h,
        ankle[2] - foot[2][2] * h,
    ];
    (sole, [total_roll, total_pitch])
}

fn rot_x(a: f64) -> [[f64; 3]; 3] {
    let (s, c) = a.sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}

fn rot_y(a: f64) -> [[f64; 3]; 3] {
    let (s, c) = a.sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}

fn mat_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ik_then_fk_returns_the_target_with_a_level_sole() {
        for target in [
            [0.0, 0.0, -0.225],
            [0.03, -0.04, -0.21],
            [-0.04, 0.05, -0.2],
            [0.05, 0.0, -0.19],
        ] {
            let q = leg_ik(target).unwrap();
            let (sole, [roll, pitch]) = leg_fk(&q);
            for k in 0..3 {
                assert!(
                    (sole[k] - target[k]).abs() < 1e-12,
                    "{target:?} -> {sole:?}"
                );
            }
            assert!(roll.abs() < 1e-12 && pitch.abs() < 1e-12);
        }
    }

    #[test]
    fn straight_leg_is_all_zero_and_bent_knee_is_positive() {
        let q = leg_ik([0.0, 0.0, -(THIGH_M + TIBIA_M + SOLE_HEIGHT_M)]).unwrap();
        assert!(q.iter().all(|a| a.abs() < 1e-6), "{q:?}");
        let q = leg_ik([0.0, 0.0, -0.2]).unwrap();
        assert!(q[2] > 0.3 && q[1] < 0.0 && q[3] < 0.0, "{q:?}");
    }

    /// The foot's z axis (torso frame) for the given angles: Rx(roll) Ry(pitch) Rx(ankle roll) e_z.
    fn foot_normal(q: &LegAngles) -> [f64; 3] {
        let [roll, pitch, knee, ankle_pitch, ankle_roll] = *q;
        let r = mat_mul(
            &mat_mul(&rot_x(roll), &rot_y(pitch + knee + ankle_pitch)),
            &rot_x(ankle_roll),
        );
        [r[0][2], r[1][2], r[2][2]]
    }

    #[test]
    fn ik_with_a_normal_puts_the_sole_there_and_turns_the_foot_onto_the_normal() {
        // Along e_z it is leg_ik.
        for target in [
            [0.0, 0.0, -0.225],
            [0.03, -0.04, -0.21],
            [-0.04, 0.05, -0.2],
        ] {
            let a = leg_ik(target).unwrap();
            let b = leg_ik_with_normal(target, [0.0, 0.0, 1.0]).unwrap();
            for k in 0..5 {
                assert!((a[k] - b[k]).abs() < 1e-12, "{a:?} {b:?}");
            }
        }
        for (target, pitch, roll) in [
            ([0.0, 0.0, -0.2], 0.49, 0.0),
            ([0.03, -0.04, -0.19], -0.58, 0.0),
            ([-0.02, 0.05, -0.2], 0.3, 0.1),
        ] {
            // The normal tilted by pitch about y, then roll about x.
            let n0 = [f64::sin(pitch), 0.0, f64::cos(pitch)];
            let n = [n0[0], -f64::sin(roll) * n0[2], f64::cos(roll) * n0[2]];
            let q = leg_ik_with_normal(target, n).unwrap();
            let got = foot_normal(&q);
            for k in 0..3 {
                assert!((got[k] - n[k]).abs() < 1e-12, "{n:?} -> {got:?}");
            }
            let (sole, _) = leg_fk(&q);
            for k in 0..3 {
                assert!(
                    (sole[k] - target[k]).abs() < 1e-12,
                    "{target:?} -> {sole:?}"
                );
            }
        }
    }

    #[test]
    fn out_of_reach_is_an_error() {
        assert!(leg_ik([0.0, 0.0, -0.3]).is_err());
    }
}

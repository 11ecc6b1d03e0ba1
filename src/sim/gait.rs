//! The nominal gait: a slow periodic walk along +x in the platform's frame, as in the
//! paper's Figure 2: double support while the weight shifts, single support while the
//! other foot lifts, swings past the support foot and lands, double support again.
//!
//! The hips sway sideways as a half sine per step toward the support foot (amplitude
//! `sway_m`, peak in mid single support); a sine is the smoothest shift. The amplitude
//! (0.055 m, a bit more than the 0.05 m from the hips' middle to each ankle, because the
//! swing leg's mass stays on the other side) was chosen with `naohrl rollout`: it gave the
//! lowest single-support CoP error on `flat` of 0.04–0.06 m. The hips move forward at
//! constant speed, over the support foot's middle at mid single support (within
//! ±L(1-d)/2 of it over the whole single support; L step length, d double-support
//! fraction), so the walk is statically stable in the sagittal plane. The torso stays
//! parallel to the platform. Joint targets come from the analytic leg inverse kinematics.
//!
//! Frame: origin at the ankles' midpoint in the starting stance, x forward along the
//! platform, z along its normal. Step 0 only shifts the weight onto the left foot (the
//! sway ramps up from rest). Step n >= 1: support foot (left for even n) at (n-1)L, the
//! swing foot goes from max(n-2, 0)L to nL. Double support is the first and last d/2 of
//! each step.

use crate::sim::config::GaitConfig;
use crate::sim::joints::{Foot, SupportPhase};
use crate::sim::kinematics::{leg_ik, leg_ik_with_normal, HIP_Y_M};
use crate::sim::SimError;

/// The largest angle the upper body turns by to follow a slope (rad, 35°): the ankles'
/// dorsiflexion limit (-1.19 rad) is near at 30° uphill with the knees bent as in the
/// flat gait.
pub const SLOPE_FOLLOW_MAX_RAD: f64 = 35.0 * std::f64::consts::PI / 180.0;

/// The gait's output at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitSample {
    /// Joint targets (rad), `JOINT_NAMES` order.
    pub q: [f64; 10],
    pub phase: SupportPhase,
    /// Support foot: the standing foot in single support, the foot that landed last in
    /// double support (the left one before the first landing).
    pub support: Foot,
    /// Index of the current step (0 before and during the first step).
    pub step_index: usize,
}

/// The nominal gait generator.
#[derive(Debug, Clone)]
pub struct NominalGait {
    cfg: GaitConfig,
    /// The follow angle's range (rad, [downhill, uphill]): the steepest whole degrees up to
    /// ±[`SLOPE_FOLLOW_MAX_RAD`] at which the whole cycle is in the legs' reach.
    follow_range_rad: [f64; 2],
}

fn smooth(u: f64) -> f64 {
    0.5 * (1.0 - (std::f64::consts::PI * u.clamp(0.0, 1.0)).cos())
}

impl NominalGait {
    /// Checks that the whole cycle is reachable by the legs.
    pub fn new(cfg: &GaitConfig) -> Result<NominalGait, SimError> {
        let mut gait = NominalGait {
            cfg: cfg.clone(),
            follow_range_rad: [0.0; 2],
        };
        let t0 = cfg.start_delay_s;
        let n = 40;
        for i in 0..=(3 * n) {
            let t = t0 + cfg.step_period_s * i as f64 / n as f64;
            gait.sample(t)?;
        }
        gait.sample(0.0)?;
        if cfg.slope_follow_per_rad > 0.0 {
            let max_deg = SLOPE_FOLLOW_MAX_RAD.to_degrees().round() as usize;
            for (side, sign) in [(0, -1.0), (1, 1.0)] {
                for deg in 1..=max_deg {
                    let theta = sign * (deg as f64).to_radians();
                    gait.follow_range_rad[side] = theta;
                    let reachable = (0..=(3 * n)).all(|i| {
                        let t = t0 + cfg.step_period_s * i as f64 / n as f64;
                        gait.sample_on_slope(t, theta / cfg.slope_follow_per_rad)
                            .is_ok()
                    });
                    if !reachable {
                        gait.follow_range_rad[side] = sign * ((deg - 1) as f64).to_radians();
                        break;
                    }
                }
            }
        }
        Ok(gait)
    }

    pub fn config(&self) -> &GaitConfig {
        &self.cfg
    }

    /// Positions at time `t_s`: (hip centre, left sole, right sole) in the gait frame,
    /// phase, support foot and step index.
    pub fn positions(&self, t_s: f64) -> ([f64; 3], [f64; 3], [f64; 3], SupportPhase, Foot, usize) {
        let c = &self.cfg;
        let l = c.step_length_m;
        let d = c.double_support_fraction;
        let mut left = [0.0, HIP_Y_M, 0.0];
        let mut right = [0.0, -HIP_Y_M, 0.0];
        let tau = t_s - c.start_delay_s;
        if tau < 0.0 {
            return (
                [c.hip_forward_m, 0.0, c.hip_height_m],
                left,
                right,
                SupportPhase::Double,
                Foot::Left,
                0,
            );
        }
        let n = (tau / c.step_period_s).floor() as usize;
        let s = tau / c.step_period_s - n as f64;
        let support_of = |k: usize| if k % 2 == 0 { Foot::Left } else { Foot::Right };
        let support = support_of(n);
        let side = if support == Foot::Left { 1.0 } else { -1.0 };
        // Sway: a half sine per step toward the support foot, its amplitude ramped up over
        // step 0 (a weight-shift step without swing) so the walk starts from rest.
        let envelope = if n == 0 { smooth(s) } else { 1.0 };
        let hip_y = side * c.sway_m * envelope * (std::f64::consts::PI * s).sin();
        let nf = n as f64;
        let hip_x = c.hip_forward_m + l * (nf - 1.5 + s).max(0.0);
        let single = s >= 0.5 * d && s < 1.0 - 0.5 * d;
        let phase = if single && n > 0 {
            SupportPhase::Single
        } else {
            SupportPhase::Double
        };
        // The foot that landed last: after this step's landing it is the next support.
        let label = if s >= 1.0 - 0.5 * d && n > 0 {
            support_of(n + 1)
        } else {
            support
        };
        if n > 0 {
            let support_x = (nf - 1.0) * l;
            let swing_start = (nf - 2.0).max(0.0) * l;
            let swing_end = nf * l;
            let u = ((s - 0.5 * d) / (1.0 - d)).clamp(0.0, 1.0);
            let swing_x = swing_start + (swing_end - swing_start) * smooth(u);
            let swing_z = c.foot_lift_m * 0.5 * (1.0 - (std::f64::consts::TAU * u).cos());
            let (sup, swing) = match support {
                Foot::Left => (&mut left, &mut right),
                Foot::Right => (&mut right, &mut left),
            };
            sup[0] = support_x;
            swing[0] = swing_x;
            swing[2] = swing_z;
        }
        ([hip_x, hip_y, c.hip_height_m], left, right, phase, label, n)
    }

    /// Where the gait is in its two-step cycle at `t_s`, in [0, 1): 0 at the start of a
    /// left-support step, 0.5 at the start of a right-support one; 0 before the walk.
    pub fn cycle_phase(&self, t_s: f64) -> f64 {
        let tau = t_s - self.cfg.start_delay_s;
        if tau < 0.0 {
            return 0.0;
        }
        let cycles = tau / (2.0 * self.cfg.step_period_s);
        cycles - cycles.floor()
    }

    /// Joint targets and phase at time `t_s` since the episode start (the paper's gait:
    /// the torso parallel to the platform).
    pub fn sample(&self, t_s: f64) -> Result<GaitSample, SimError> {
        self.sample_on_slope(t_s, 0.0)
    }

    /// The follow angle's range (rad, [downhill, uphill]): the steepest whole degrees, up to
    /// ±[`SLOPE_FOLLOW_MAX_RAD`], at which the legs reach the whole cycle ([0, 0] when the
    /// gait does not follow).
    pub fn follow_range_rad(&self) -> [f64; 2] {
        self.follow_range_rad
    }

    /// The angle the upper body turns by on a platform pitched `pitch_rad`
    /// (`gait.slope_follow_per_rad` × the pitch, clamped to [`NominalGait::follow_range_rad`]).
    pub fn follow_angle_rad(&self, pitch_rad: f64) -> f64 {
        let k = self.cfg.slope_follow_per_rad;
        if k == 0.0 || pitch_rad == 0.0 {
            return 0.0;
        }
        let [lo, hi] = self.follow_range_rad;
        (k * pitch_rad).clamp(lo, hi)
    }

    /// Hip centre (platform frame) and the torso's pitch from the platform's normal (rad,
    /// positive forward) at `t_s` on a platform pitched `pitch_rad`: the upper body turned
    /// by [`NominalGait::follow_angle_rad`] about the hips' ground point, so that at gain 1
    /// the torso is upright and the hips are `hip_height_m`·cos θ straight above (along
    /// gravity) the point the flat gait puts them over (`gait.slope_shift_fraction` scales
    /// the move along the platform).
    pub fn hip_on_slope(&self, t_s: f64, pitch_rad: f64) -> ([f64; 3], f64) {
        let (hip, ..) = self.positions(t_s);
        self.turn_hip(hip, pitch_rad)
    }

    /// [`NominalGait::hip_on_slope`] from the flat gait's hip centre `hip`.
    fn turn_hip(&self, hip: [f64; 3], pitch_rad: f64) -> ([f64; 3], f64) {
        let theta = self.follow_angle_rad(pitch_rad);
        if theta == 0.0 {
            return (hip, 0.0);
        }
        let (s, c) = theta.sin_cos();
        // Along gravity the hips sit `hip_height_m`·(1 − λ(1 − cos θ)) above their ground
        // point (λ = `gait.slope_lower_fraction`): on a slope the trailing foot is lower
        // (uphill) than on flat ground, and with the full height it leaves the legs' reach
        // from about 20° uphill on (the longest leg over the cycle at 28° is then 0.218 m,
        // at most 0.203 m; with cos θ, 0.196 m), but the lower the hips, the more the knees
        // bend and the further the ankles must dorsiflex (their limit is -1.19 rad).
        let height = hip[2] * (1.0 - self.cfg.slope_lower_fraction * (1.0 - c));
        let shift = self.cfg.slope_shift_fraction * height * s;
        ([hip[0] + shift, hip[1], height * c], theta)
    }

    /// Joint targets and phase at time `t_s` on a platform pitched `pitch_rad` (positive
    /// uphill; the sensed pitch). With `gait.slope_follow_per_rad` = 0 (the default) it is
    /// [`NominalGait::sample`] whatever the pitch. Otherwise the feet step as on flat
    /// ground, along the platform, soles flat on it, while the torso turns by the follow
    /// angle θ from the platform's normal toward gravity's vertical and the hips move
    /// along the platform ([`NominalGait::hip_on_slope`]): the legs see the soles rotated by
    /// −θ in the torso frame, and the ankles keep the soles on the platform.
    pub fn sample_on_slope(&self, t_s: f64, pitch_rad: f64) -> Result<GaitSample, SimError> {
        let (flat_hip, left, right, phase, support, step_index) = self.positions(t_s);
        let (hip, theta) = self.turn_hip(flat_hip, pitch_rad);
        // Platform frame -> torso frame: Ry(-θ); the platform's normal there: Ry(-θ) e_z.
        let (s, c) = theta.sin_cos();
        let leg = |sole: [f64; 3], side: f64| {
            if theta == 0.0 {
                leg_ik([
                    sole[0] - hip[0],
                    sole[1] - (hip[1] + side * HIP_Y_M),
                    sole[2] - hip[2],
                ])
            } else {
                let d = [sole[0] - hip[0], sole[1] - hip[1], sole[2] - hip[2]];
                leg_ik_with_normal(
                    [
                        c * d[0] - s * d[2],
                        d[1] - side * HIP_Y_M,
                        s * d[0] + c * d[2],
                    ],
                    [-s, 0.0, c],
                )
            }
            .map_err(|e| SimError::Gait(e.to_string()))
        };
        let ql = leg(left, 1.0)?;
        let qr = leg(right, -1.0)?;
        let mut q = [0.0; 10];
        q[..5].copy_from_slice(&ql);
        q[5..].copy_from_slice(&qr);
        Ok(GaitSample {
            q,
            phase,
            support,
            step_index,
        })
    }

    /// Mean forward speed of the hips once walking (m/s).
    pub fn speed_m_s(&self) -> f64 {
        self.cfg.step_length_m / self.cfg.step_period_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feet_alternate_and_advance_one_step_length_per_step() {
        let cfg = GaitConfig::default();
        let gait = NominalGait::new(&cfg).unwrap();
        let l = cfg.step_length_m;
        let t_end = |n: f64| cfg.start_delay_s + n * cfg.step_period_s - 1e-9;
        let (_, left, right, _, _, _) = gait.positions(t_end(1.0));
        assert!(left[0] == 0.0 && right[0] == 0.0);
        let (_, left, right, _, _, _) = gait.positions(t_end(2.0));
        assert!(
            (left[0] - l).abs() < 1e-6 && right[0] == 0.0,
            "{left:?} {right:?}"
        );
        let (_, left, right, _, _, _) = gait.positions(t_end(5.0));
        // After step 4 (support left at 3L, the right foot swung from 2L to 4L).
        assert!((left[0] - 3.0 * l).abs() < 1e-6, "{left:?}");
        assert!((right[0] - 4.0 * l).abs() < 1e-6, "{right:?}");
        // Mid single support of step 2: left supports at L, the right foot is at its
        // highest, the hips are over the left foot, swayed fully toward it.
        let mid = cfg.start_delay_s + 2.5 * cfg.step_period_s;
        let (hip, left, right, phase, support, _) = gait.positions(mid);
        assert_eq!((phase, support), (SupportPhase::Single, Foot::Left));
        assert!((right[2] - cfg.foot_lift_m).abs() < 1e-9 && left[2] == 0.0);
        assert!((hip[0] - cfg.hip_forward_m - left[0]).abs() < 1e-9);
        assert!((hip[1] - cfg.sway_m).abs() < 1e-9);
        // Just after the right foot lands, it is the support foot (landed last).
        let late =
            cfg.start_delay_s + (3.0 - 0.25 * cfg.double_support_fraction) * cfg.step_period_s;
        let (_, _, _, phase, support, _) = gait.positions(late);
        assert_eq!((phase, support), (SupportPhase::Double, Foot::Right));
    }

    #[test]
    fn the_cycle_phase_names_the_support_foot_of_single_support() {
        let cfg = GaitConfig::default();
        let gait = NominalGait::new(&cfg).unwrap();
        assert_eq!(gait.cycle_phase(0.0), 0.0);
        for i in 0..400 {
            let t = cfg.start_delay_s + 0.01 + 0.02 * i as f64;
            let phase = gait.cycle_phase(t);
            assert!((0.0..1.0).contains(&phase), "{phase}");
            let s = gait.sample(t).unwrap();
            if s.phase == SupportPhase::Single {
                let expected = if phase < 0.5 { Foot::Left } else { Foot::Right };
                assert_eq!(s.support, expected, "t = {t}, phase {phase}");
            }
        }
        // Two steps make one cycle.
        let t = cfg.start_delay_s + 0.3;
        let later = gait.cycle_phase(t + 2.0 * cfg.step_period_s);
        assert!((gait.cycle_phase(t) - later).abs() < 1e-9);
    }

    #[test]
    fn following_a_slope_turns_the_torso_upright_and_puts_the_hips_over_the_support_foot() {
        use crate::sim::kinematics::leg_fk;
        let flat = GaitConfig::default();
        let follow = GaitConfig {
            slope_follow_per_rad: 1.0,
            ..GaitConfig::default()
        };
        let (off, on) = (
            NominalGait::new(&flat).unwrap(),
            NominalGait::new(&follow).unwrap(),
        );
        let [lo, hi] = on.follow_range_rad();
        assert!(
            lo < -30f64.to_radians() && hi > 15f64.to_radians(),
            "{lo} {hi}"
        );
        let mid = flat.start_delay_s + 2.5 * flat.step_period_s;
        for t in [0.0, 0.7, mid, 3.1] {
            // Off, or at zero pitch: the paper's gait, whatever the pitch.
            assert_eq!(off.sample_on_slope(t, 0.3).unwrap(), off.sample(t).unwrap());
            assert_eq!(on.sample_on_slope(t, 0.0).unwrap(), off.sample(t).unwrap());
        }
        for pitch in [15f64.to_radians(), -15f64.to_radians(), -30f64.to_radians()] {
            let (hip, theta) = on.hip_on_slope(mid, pitch);
            assert_eq!(theta, pitch);
            let (_, left, _, phase, support, _) = on.positions(mid);
            assert_eq!((phase, support), (SupportPhase::Single, Foot::Left));
            // World (gravity) frame: the platform turned by Ry(-pitch). The hips sit
            // straight above the flat gait's hip point on the platform, over the support
            // foot's ankle plus hip_forward_m.
            let world = |p: [f64; 3]| {
                let (s, c) = pitch.sin_cos();
                [c * p[0] - s * p[2], p[1], s * p[0] + c * p[2]]
            };
            let ground = world([left[0] + follow.hip_forward_m, 0.0, 0.0]);
            let w = world(hip);
            assert!((w[0] - ground[0]).abs() < 1e-12, "{w:?} {ground:?}");
            assert!((w[2] - ground[2] - follow.hip_height_m).abs() < 1e-12);
            // Without following, the hips are behind the foot uphill and ahead downhill.
            let (flat_hip, _) = off.hip_on_slope(mid, pitch);
            assert!((world(flat_hip)[0] - ground[0]) * pitch.signum() < -0.05);
            // The legs: the support sole, seen from the torso (upright), lies at the
            // support foot's place, flat on the platform (its normal turned by -pitch).
            let q = on.sample_on_slope(mid, pitch).unwrap().q;
            let (sole, _) = leg_fk(&q[..5].try_into().unwrap());
            let d = [left[0] - hip[0], left[1] - hip[1], left[2] - hip[2]];
            let (s, c) = pitch.sin_cos();
            let expected = [c * d[0] - s * d[2], d[1] - HIP_Y_M, s * d[0] + c * d[2]];
            for k in 0..3 {
                assert!(
                    (sole[k] - expected[k]).abs() < 1e-9,
                    "{sole:?} {expected:?}"
                );
            }
            let pitch_of_sole = q[1] + q[2] + q[3];
            assert!(q[0].abs() > 0.01, "the sway rolls the hip: {q:?}");
            // (Within the hip roll's share: the IK turns the foot's normal exactly onto
            // the platform's, `leg_ik_with_normal`, so the joint sum differs a little.)
            assert!(
                (pitch_of_sole + pitch).abs() < 0.05,
                "sole pitch {pitch_of_sole} vs {pitch}"
            );
        }
        // Beyond the legs' reach the follow angle stops at the range.
        let (_, theta) = on.hip_on_slope(mid, 0.6);
        assert_eq!(theta, hi);
    }

    #[test]
    fn standing_pose_is_symmetric() {
        let gait = NominalGait::new(&GaitConfig::default()).unwrap();
        let q = gait.sample(0.0).unwrap().q;
        for k in 0..5 {
            let mirrored = if k == 0 || k == 4 {
                -q[5 + k]
            } else {
                q[5 + k]
            };
            assert!((q[k] - mirrored).abs() < 1e-12, "{q:?}");
        }
    }
}

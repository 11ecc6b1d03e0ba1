//! What a held residual does to the CoP error, measured paired (`naohrl bench
//! held-effect`): from the same reset seed, the `feedback` baseline alone and the baseline
//! plus one constant residual held for a window; the difference of the window's mean
//! physical single-support CoP error is the residual's own effect, free of the gait's
//! episode-to-episode variation (common random numbers: the runs are identical up to the
//! window's start). Unpaired random data hides an effect of this size (docs/results.md,
//! "The action's effect is there; random data hides it").

use super::residual::FeedbackResidual;
use super::ControlError;
use crate::env::Env;
use crate::task::StepInfo;

/// Symmetric joint pairs (both legs) a candidate residual moves (`JOINT_NAMES` indices).
pub const JOINT_PAIRS: [(&str, [usize; 2]); 5] = [
    ("hip roll", [0, 5]),
    ("hip pitch", [1, 6]),
    ("knee pitch", [2, 7]),
    ("ankle pitch", [3, 8]),
    ("ankle roll", [4, 9]),
];

/// Where and how long each residual is held.
#[derive(Debug, Clone, PartialEq)]
pub struct EffectSettings {
    pub magnitude_rad: f64,
    pub hold_steps: usize,
    /// Control steps after reset at which a window starts.
    pub starts: Vec<usize>,
    pub seeds: Vec<u64>,
}

/// One candidate's paired effect over all (seed, start) windows.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct HeldEffect {
    pub name: String,
    pub residual_rad: Vec<f64>,
    /// Mean over windows of (error with the residual − error without), m.
    pub mean_change_m: f64,
    pub sd_change_m: f64,
    /// Windows in which the robot fell with the residual (left out of the mean).
    pub falls: usize,
    pub windows: usize,
}

/// Every candidate: no residual, then ± `magnitude_rad` on each of [`JOINT_PAIRS`].
pub fn candidates(magnitude_rad: f64, action_dim: usize) -> Vec<(String, Vec<f64>)> {
    let mut out = vec![("none".to_string(), vec![0.0; action_dim])];
    for (name, joints) in JOINT_PAIRS {
        for sign in [-1.0, 1.0] {
            let mut a = vec![0.0; action_dim];
            for j in joints {
                a[j] = sign * magnitude_rad;
            }
            out.push((format!("{name} {}", if sign > 0.0 { "+" } else { "-" }), a));
        }
    }
    out
}

/// The mean physical single-support CoP error over the window (NaN without a counted
/// step) and whether the robot fell by its end.
fn window_error<E: Env<Info = StepInfo>>(
    env: &mut E,
    baseline: &FeedbackResidual,
    seed: u64,
    start: usize,
    hold_steps: usize,
    residual: &[f64],
) -> Result<(f64, bool), ControlError> {
    let mut base = baseline.clone();
    base.begin_episode();
    let mut observation = env.reset(seed);
    let mut info = env.last_info();
    let zero = vec![0.0; residual.len()];
    let (mut sum, mut counted) = (0.0, 0usize);
    for k in 0..start + hold_steps {
        let r = if k >= start { residual } else { &zero };
        let action = base.compose(&observation, &info, r)?;
        let step = env.step(&action)?;
        if k >= start && step.info.physical_single_support {
            sum += step.info.cop_error_m;
            counted += 1;
        }
        if step.info.fell {
            return Ok((f64::NAN, true));
        }
        if step.terminated || step.truncated {
            break;
        }
        observation = step.observation;
        info = step.info;
    }
    let mean = if counted > 0 {
        sum / counted as f64
    } else {
        f64::NAN
    };
    Ok((mean, false))
}

/// The mean window error without a residual, and with the best candidate chosen per window
/// (an oracle table of held residuals: a bound on what choosing among them can gain).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct WindowErrors {
    pub baseline_m: f64,
    pub best_per_window_m: f64,
}

/// The paired effect of every candidate, and the windows' errors.
pub fn held_effects<E: Env<Info = StepInfo>>(
    env: &mut E,
    baseline: &FeedbackResidual,
    settings: &EffectSettings,
) -> Result<(Vec<HeldEffect>, WindowErrors), ControlError> {
    let cands = candidates(settings.magnitude_rad, env.action_dim());
    let mut changes: Vec<Vec<f64>> = vec![Vec::new(); cands.len()];
    let mut falls = vec![0usize; cands.len()];
    let mut base_errors = Vec::new();
    let mut best_errors = Vec::new();
    for &seed in &settings.seeds {
        for &start in &settings.starts {
            let (e0, fell0) =
                window_error(env, baseline, seed, start, settings.hold_steps, &cands[0].1)?;
            if fell0 || !e0.is_finite() {
                continue;
            }
            base_errors.push(e0);
            let mut best = e0;
            // "none" runs again on purpose: its change must come out exactly 0, the check
            // that the pairing holds (the runs are identical up to the window).
            for (c, (_, residual)) in cands.iter().enumerate() {
                let (e, fell) =
                    window_error(env, baseline, seed, start, settings.hold_steps, residual)?;
                if fell {
                    falls[c] += 1;
                } else if e.is_finite() {
                    changes[c].push(e - e0);
                    best = best.min(e);
                }
            }
            best_errors.push(best);
        }
    }
    let effects = cands
        .into_iter()
        .zip(changes)
        .zip(falls)
        .map(|(((name, residual_rad), v), falls)| {
            let n = v.len().max(1) as f64;
            let mean = v.iter().sum::<f64>() / n;
            let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
            HeldEffect {
                name,
                residual_rad,
                mean_change_m: mean,
                sd_change_m: sd,
                falls,
                windows: v.len(),
            }
        })
        .collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let errors = WindowErrors {
        baseline_m: mean(&base_errors),
        best_per_window_m: mean(&best_errors),
    };
    Ok((effects, errors))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::feedback::FeedbackGains;
    use crate::control::residual::ResidualSpec;
    use crate::sim::config::{GaitConfig, SimConfig};
    use crate::sim::PlatformSpec;
    use crate::task::config::TaskConfig;
    use crate::task::{BalanceEnv, ACTION_BOUND_RAD};

    #[test]
    fn no_residual_changes_nothing_and_a_leaning_ankle_raises_the_uphill_error() {
        let task = TaskConfig::default();
        let mut env = BalanceEnv::new(
            &SimConfig::default(),
            &GaitConfig::default(),
            &task,
            PlatformSpec::static_pitch_deg(7.0),
        )
        .unwrap();
        let spec = ResidualSpec {
            gains: FeedbackGains {
                pitch_rad_per_m_step: 0.32,
                roll_rad_per_m_step: -0.04,
                pitch_per_tilt: 0.0,
            },
            max_offset_rad: ACTION_BOUND_RAD,
        };
        let baseline = FeedbackResidual::new(spec, &task);
        let settings = EffectSettings {
            magnitude_rad: 0.04,
            hold_steps: 50,
            starts: vec![100],
            seeds: vec![1, 2],
        };
        let (effects, errors) = held_effects(&mut env, &baseline, &settings).unwrap();
        let base = errors.baseline_m;
        // The best per window includes no residual: never above the baseline.
        assert!(errors.best_per_window_m <= base);
        assert_eq!(effects.len(), 1 + 2 * JOINT_PAIRS.len());
        assert!(base > 0.0 && base < 0.05, "baseline error {base}");
        // Paired runs are identical without a residual: exactly no change.
        assert_eq!((effects[0].mean_change_m, effects[0].windows), (0.0, 2));
        // Ankle pitch + (toes down) leans the robot back on the slope.
        let ankle_up = effects.iter().find(|e| e.name == "ankle pitch +").unwrap();
        assert!(ankle_up.mean_change_m > 1e-3, "{ankle_up:?}");
        assert_eq!(ankle_up.residual_rad[3], 0.04);
        assert_eq!(ankle_up.residual_rad[8], 0.04);
    }
}

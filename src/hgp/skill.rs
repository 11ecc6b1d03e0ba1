//! How much of the next CoP change a GP can predict from a given set of inputs: the
//! question behind layer 1's CoP outputs (`naohrl bench cop-skill`). The paper's state has
//! no velocities, and under held actions layer 1's CoP error equals that of predicting no
//! change (docs/results.md, "What the prior is made from"); this measures which inputs
//! would change that, before any model or training run is built on them.
//!
//! Consecutive transitions of one episode give (s_{t-1}, s_t, a_t, s_{t+1}). An exact GP
//! (hyperparameters by [`fit_hyperparameters`], from two starts, the likelier kept) is
//! fitted on `points` of them, drawn at random, with inputs normalised by the training rows (`Normalisation`)
//! and the target, the change of one CoP coordinate, scaled by its training RMS; it
//! predicts `points` others.

use faer::Mat;
use rand::seq::SliceRandom;

use super::model::COP_DIMS;
use super::HgpError;
use crate::dataset::Transitions;
use crate::gp::model::Normalisation;
use crate::gp::{fit_hyperparameters, FitOptions};
use crate::seeding::rng_for;

/// The inputs of one skill fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkillInputs {
    /// (s_t, a_t): layer 1's inputs.
    StateAction,
    /// (s_t, s_t - s_{t-1}, a_t): with the last step's change, a velocity.
    StateVelocityAction,
    /// (s_t, s_t - s_{t-1}): what the gait alone explains.
    StateVelocity,
    /// s_t alone.
    State,
}

impl SkillInputs {
    pub const ALL: [SkillInputs; 4] = [
        SkillInputs::StateAction,
        SkillInputs::StateVelocityAction,
        SkillInputs::StateVelocity,
        SkillInputs::State,
    ];

    pub fn name(self) -> &'static str {
        match self {
            SkillInputs::StateAction => "s, a",
            SkillInputs::StateVelocityAction => "s, s - s_prev, a",
            SkillInputs::StateVelocity => "s, s - s_prev",
            SkillInputs::State => "s",
        }
    }

    fn velocity(self) -> bool {
        matches!(
            self,
            SkillInputs::StateVelocityAction | SkillInputs::StateVelocity
        )
    }

    fn action(self) -> bool {
        matches!(
            self,
            SkillInputs::StateAction | SkillInputs::StateVelocityAction
        )
    }
}

/// The held-out error of one CoP coordinate's change.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CopSkill {
    pub inputs: &'static str,
    /// 0: CoP x, 1: CoP y.
    pub coordinate: usize,
    pub rmse_m: f64,
    /// Predicting no change (the RMS of the held-out changes).
    pub rmse_no_change_m: f64,
    /// Log marginal likelihood of the training fit (scaled targets).
    pub lml: f64,
}

/// Transitions t with a predecessor t - 1 in the same episode and `horizon_steps - 1`
/// successors there with the same action (held), shuffled by `seed`.
fn consecutive(t: &Transitions, horizon_steps: usize, seed: u64) -> Vec<usize> {
    let follows = |i: usize| t.episode[i - 1] == t.episode[i] && t.step[i - 1] + 1 == t.step[i];
    let held = |i: usize| {
        (i + 1..i + horizon_steps).all(|j| j < t.len() && follows(j) && t.action(j) == t.action(i))
    };
    let mut idx: Vec<usize> = (1..t.len()).filter(|&i| follows(i) && held(i)).collect();
    idx.shuffle(&mut rng_for(seed, &[crate::seeding::stream::BENCH, 0x534b]));
    idx
}

/// The skill of `inputs` on both CoP coordinates' change over the next `horizon_steps`
/// control steps (1: the next step's, layer 1's target) with the action held throughout,
/// `points` training and `points` held-out transitions.
pub fn cop_change_skill(
    t: &Transitions,
    inputs: SkillInputs,
    horizon_steps: usize,
    points: usize,
    seed: u64,
) -> Result<[CopSkill; 2], HgpError> {
    let horizon_steps = horizon_steps.max(1);
    let idx = consecutive(t, horizon_steps, seed);
    if points < 2 || idx.len() < 2 * points {
        return Err(HgpError::Data(format!(
            "{} consecutive transitions with the action held {horizon_steps} steps: the skill fit needs 2 × {points} (and points >= 2)",
            idx.len()
        )));
    }
    let (train, test) = (&idx[..points], &idx[points..2 * points]);
    let features = |i: usize| -> Vec<f64> {
        let mut f = t.state(i).to_vec();
        if inputs.velocity() {
            f.extend(t.state(i).iter().zip(t.state(i - 1)).map(|(a, b)| a - b));
        }
        if inputs.action() {
            f.extend(t.action(i));
        }
        f
    };
    let rows = |set: &[usize]| {
        let f: Vec<Vec<f64>> = set.iter().map(|&i| features(i)).collect();
        Mat::from_fn(f.len(), f[0].len(), |r, j| f[r][j])
    };
    let (raw_train, raw_test) = (rows(train), rows(test));
    let n = points as f64;
    let norm = Normalisation::of_columns(raw_train.as_ref());
    let (x_train, x_test) = (
        norm.apply(raw_train.as_ref()),
        norm.apply(raw_test.as_ref()),
    );
    let fit_one = |coordinate: usize| -> Result<CopSkill, HgpError> {
        let c = COP_DIMS[coordinate];
        let change = |i: usize| t.next_state(i + horizon_steps - 1)[c] - t.state(i)[c];
        let y: Vec<f64> = train.iter().map(|&i| change(i)).collect();
        let scale = (y.iter().map(|v| v * v).sum::<f64>() / n).sqrt().max(1e-12);
        let y_scaled: Vec<f64> = y.iter().map(|v| v / scale).collect();
        // Two starts, the likelier fit kept: one fit alone can stop in the noise-only
        // optimum (no skill at all).
        let options = FitOptions {
            max_iters: 60,
            generic_start: true,
            ..Default::default()
        };
        let (gp, report) = fit_hyperparameters(x_train.as_ref(), &y_scaled, None, &options)?;
        let predicted = gp.predict_mean(x_test.as_ref());
        let rms = |e: Vec<f64>| (e.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
        Ok(CopSkill {
            inputs: inputs.name(),
            coordinate,
            rmse_m: rms(test
                .iter()
                .zip(&predicted)
                .map(|(&i, p)| p * scale - change(i))
                .collect()),
            rmse_no_change_m: rms(test.iter().map(|&i| change(i)).collect()),
            lml: report.lml,
        })
    };
    Ok([fit_one(0)?, fit_one(1)?])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    /// Episodes in which CoP x moves with a persistent velocity (its change follows the
    /// last one) and CoP y by white noise; the action does nothing.
    fn moving_cop() -> Transitions {
        let mut t = Transitions {
            state_dim: 3,
            action_dim: 1,
            ..Default::default()
        };
        let mut rng = rng_for(3, &[1]);
        for episode in 0..12u32 {
            let mut s = [0.0, 0.0, 0.1];
            let mut velocity = 0.0;
            for step in 0..60u32 {
                velocity = 0.9 * velocity + 0.004 * (rng.random::<f64>() - 0.5);
                let next = [
                    s[0] + velocity,
                    s[1] + 0.004 * (rng.random::<f64>() - 0.5),
                    s[2],
                ];
                let a = rng.random::<f64>() - 0.5;
                t.push_step(episode, step, &s, &[a], &next, 0.0, step == 59);
                s = next;
            }
        }
        t
    }

    #[test]
    fn the_last_change_predicts_a_persistent_velocity_and_nothing_predicts_noise() {
        let t = moving_cop();
        let [x_vel, y_vel] = cop_change_skill(&t, SkillInputs::StateVelocity, 1, 200, 1).unwrap();
        let [x_state, _] = cop_change_skill(&t, SkillInputs::State, 1, 200, 1).unwrap();
        assert!(
            x_vel.rmse_m < 0.6 * x_vel.rmse_no_change_m,
            "velocity input: {x_vel:?}"
        );
        assert!(
            x_state.rmse_m > 0.8 * x_state.rmse_no_change_m,
            "state alone: {x_state:?}"
        );
        assert!(
            y_vel.rmse_m > 0.9 * y_vel.rmse_no_change_m,
            "noise: {y_vel:?}"
        );
        // Too few transitions for the split: an error, not a panic.
        assert!(cop_change_skill(&t, SkillInputs::State, 1, 1000, 1).is_err());
    }

    /// Episodes in which a held action drifts CoP x by 0.001·a a step, under white noise
    /// twice that size: one step hides the action, ten held steps show it.
    fn held_drift() -> Transitions {
        let mut t = Transitions {
            state_dim: 2,
            action_dim: 1,
            ..Default::default()
        };
        let mut rng = rng_for(4, &[1]);
        for episode in 0..80u32 {
            let mut s = [0.0, 0.0];
            let mut a = 0.0;
            for step in 0..60u32 {
                if step % 10 == 0 {
                    a = 2.0 * rng.random::<f64>() - 1.0;
                }
                let next = [s[0] + 0.001 * a + 0.004 * (rng.random::<f64>() - 0.5), 0.0];
                t.push_step(episode, step, &s, &[a], &next, 0.0, step == 59);
                s = next;
            }
        }
        t
    }

    #[test]
    fn a_held_action_shows_over_its_hold_and_not_in_one_step() {
        let t = held_drift();
        let [one, _] = cop_change_skill(&t, SkillInputs::StateAction, 1, 200, 1).unwrap();
        let [ten, _] = cop_change_skill(&t, SkillInputs::StateAction, 10, 200, 1).unwrap();
        assert!(one.rmse_m > 0.8 * one.rmse_no_change_m, "one step: {one:?}");
        assert!(
            ten.rmse_m < 0.7 * ten.rmse_no_change_m,
            "ten steps: {ten:?}"
        );
        // Only a hold's first step has ten held steps ahead: 5 per episode (the first
        // step has no predecessor), 400 in all, so 2 × 201 is too many.
        assert_eq!(consecutive(&t, 10, 1).len(), 400);
        assert!(cop_change_skill(&t, SkillInputs::StateAction, 10, 201, 1).is_err());
    }
}

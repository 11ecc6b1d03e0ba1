"""Stable-Baselines3's TD3 on the uphill stage, measured with naohrl.evaluate beside the
nominal gait and the feedback baseline.

The learner acts as the project's learners do in configs/default.toml: a residual on the
feedback baseline (`residual_on_feedback=True`), its action bounded to ±0.02 rad
(`ddpg.action_bound_rad`: a wrong critic cannot tip the robot over) and 10 s training
episodes (`train.max_steps_per_episode = 500`). Evaluation is greedy, on seeds no training
episode used, over 10 s episodes (as the project's evaluations) and over whole walks; it
reports the project's metric: the mean CoP error over physical single-support steps (m)
and the falls.

    pip install ./python stable-baselines3
    python python/examples/sb3_td3.py --timesteps 20000 --threads 1

Needs: stable-baselines3 (and so PyTorch; the CPU build is enough).
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import naohrl

# ddpg.action_bound_rad and train.max_steps_per_episode of configs/default.toml.
RESIDUAL_BOUND_RAD = 0.02
TRAIN_EPISODE_STEPS = 500
# Evaluation seeds apart from the training ones (those come from --seed's generator).
EVAL_SEED_BASE = 1_000_000


class ScaledResidual(gym.ActionWrapper):
    """The agent's [-1, 1] action as a residual of at most `bound_rad` per joint."""

    def __init__(self, env: gym.Env, bound_rad: float):
        super().__init__(env)
        self.bound_rad = bound_rad
        shape = env.action_space.shape
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape, dtype=np.float32)

    def action(self, action):
        return self.bound_rad * np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=20_000, help="training control steps")
    p.add_argument("--eval-episodes", type=int, default=5, help="evaluation seeds")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="PyTorch and evaluation threads")
    p.add_argument("--save", default=None, help="save the trained model here (.zip)")
    args = p.parse_args()

    import torch
    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    torch.set_num_threads(args.threads)
    env = naohrl.make("uphill", residual_on_feedback=True)
    train_env = gym.wrappers.TimeLimit(
        ScaledResidual(env, RESIDUAL_BOUND_RAD), max_episode_steps=TRAIN_EPISODE_STEPS
    )
    n = train_env.action_space.shape[0]
    model = TD3(
        "MlpPolicy",
        train_env,
        learning_rate=1e-3,
        buffer_size=args.timesteps,
        learning_starts=min(1000, args.timesteps // 2),
        batch_size=128,
        action_noise=NormalActionNoise(np.zeros(n), 0.2 * np.ones(n)),
        policy_kwargs={"net_arch": [64, 64]},  # ddpg.actor_hidden / critic_hidden
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    start_s = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    train_s = time.perf_counter() - start_s
    if args.save:
        model.save(args.save)

    def td3(obs):
        action, _ = model.predict(obs.astype(np.float32), deterministic=True)
        return RESIDUAL_BOUND_RAD * np.clip(action.astype(np.float64), -1.0, 1.0)

    seeds = [EVAL_SEED_BASE + i for i in range(args.eval_episodes)]
    # The project's evaluations are as long as its training episodes; whole walks (~33 s,
    # to the platform's end) show whether a policy learnt on 10 s holds for longer.
    lengths = {"10 s": TRAIN_EPISODE_STEPS, "whole": None}
    start_s = time.perf_counter()
    results = {}
    for length, max_steps in lengths.items():
        common = {"max_steps": max_steps}
        results[length] = {
            "nominal": naohrl.evaluate("nominal", "uphill", seeds, threads=args.threads, **common),
            "feedback": naohrl.evaluate(
                "feedback:uphill", "uphill", seeds, threads=args.threads, **common
            ),
            "sb3-td3": naohrl.evaluate(td3, "uphill", seeds, residual_on_feedback=True, **common),
        }
    eval_s = time.perf_counter() - start_s

    print(
        f"TD3, {args.timesteps} steps (seed {args.seed}): trained in {train_s:.0f} s, "
        f"evaluated on {len(seeds)} seeds in {eval_s:.0f} s"
    )
    print(
        f"{'episodes':<8} {'controller':<10} {'mean SS CoP error (m)':>22} {'falls':>6} "
        f"{'distance (m)':>13}"
    )
    for length, rows in results.items():
        for name, e in rows.items():
            err = "n/a" if e.mean_ss_cop_error_m is None else f"{e.mean_ss_cop_error_m:.4f}"
            print(f"{length:<8} {name:<10} {err:>22} {e.falls:>6} {e.mean_distance_m:>13.2f}")
    print(
        json.dumps(
            {
                "timesteps": args.timesteps,
                "seed": args.seed,
                "train_s": train_s,
                "eval_seeds": seeds,
                "results": {
                    length: {
                        k: {"mean_ss_cop_error_m": e.mean_ss_cop_error_m, "falls": e.falls}
                        for k, e in rows.items()
                    }
                    for length, rows in results.items()
                },
            }
        )
    )


if __name__ == "__main__":
    main()

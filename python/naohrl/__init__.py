"""naohrl from Python: the NAO balance task as a Gymnasium environment (the Rust
`BalanceEnv`, vectorised in Rust threads), trained actors as numpy callables, and the
project's metric for any policy.

    import naohrl
    env = naohrl.make("uphill")                  # a gymnasium.Env
    obs, info = env.reset(seed=3)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    naohrl.evaluate(lambda obs: [0.0] * 10, "uphill", seeds=[1, 2])   # the nominal gait

`config` is a config file (None: the embedded `configs/default.toml`) and `sets` its
`--set key.path=value` strings, exactly as on the command line.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

import gymnasium as gym

from ._actor import Actor
from ._env import BalanceEnv, BalanceVecEnv
from ._evaluate import Evaluation, evaluate

__all__ = ["make", "make_vec", "Actor", "evaluate", "Evaluation", "BalanceEnv", "BalanceVecEnv"]


def make(
    stage: str = "uphill",
    config: Any = None,
    sets: Sequence[str] = (),
    residual_on_feedback: Any = False,
    observation_extras: Optional[Sequence[str]] = None,
) -> BalanceEnv:
    """A `gymnasium.Env` on the balance task.

    `stage`: uphill, downhill, rotating (the platforms of `[stages]`) or a platform spec
    (`flat`, `pitch:7`, `sine-pitch:7@0.25`, ...). `residual_on_feedback`: True adds the
    stage's feedback baseline (`[feedback.gains.<stage>]`) to every action, as
    `train.residual_on_feedback` does; a dict gives the baseline (e.g. an
    `Actor.residual_on_feedback`). `observation_extras`: the inputs after the state (None:
    the config's `train.observation_extras`).
    """
    return BalanceEnv(stage, config, sets, residual_on_feedback, observation_extras)


def make_vec(
    num_envs: int,
    stage: str = "uphill",
    config: Any = None,
    sets: Sequence[str] = (),
    residual_on_feedback: Any = False,
    observation_extras: Optional[Sequence[str]] = None,
    threads: Optional[int] = None,
) -> BalanceVecEnv:
    """A `gymnasium.vector.VectorEnv` of `num_envs` balance environments stepped in Rust
    threads (`threads`, default one per core, at most `num_envs`), the GIL released."""
    return BalanceVecEnv(
        num_envs, stage, config, sets, residual_on_feedback, observation_extras, threads
    )


gym.register(id="naohrl/Balance-v0", entry_point="naohrl:BalanceEnv")

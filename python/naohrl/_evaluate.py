"""The project's metric for any policy: `control::run_episode` (the loop `rollout`,
`train` and `eval-robustness` share) on given seeds, and `rollout`'s summary of it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np

from . import _native
from ._actor import Actor
from ._env import (
    F64,
    _check_seed,
    _config_arg,
    _extras_arg,
    _residual_args,
    _sets_arg,
)


@dataclass
class Evaluation:
    """What `evaluate` measured.

    `mean_ss_cop_error_m`: the mean over episodes of each episode's mean CoP error over its
    physical single-support steps (m; None if no episode had one), as `naohrl rollout`'s
    summary; `falls`: episodes that ended in a fall; `episodes`: one dict per seed, in
    order (seed, steps, fell, end, distance_m, time_s, velocity_m_s, total_reward,
    mean_ss_cop_error_m, ss_steps, mean_clock_ss_cop_error_m, clock_ss_steps).
    """

    mean_ss_cop_error_m: Optional[float]
    falls: int
    mean_distance_m: float
    mean_velocity_m_s: float
    episodes: list = field(repr=False)


def _wrap(policy: Callable, action_dim: int) -> Callable[[bytes], bytes]:
    def act(observation: bytes) -> bytes:
        a = np.asarray(policy(np.frombuffer(observation, dtype=F64).copy()), dtype=F64)
        if a.shape != (action_dim,):
            raise ValueError(
                f"the policy's action has shape {a.shape}, the environment expects ({action_dim},)"
            )
        return np.ascontiguousarray(a).tobytes()

    return act


def evaluate(
    policy: Union[Callable, Actor, str],
    stage: str = "uphill",
    seeds: Sequence[int] = (0,),
    *,
    config: Any = None,
    sets: Sequence[str] = (),
    residual_on_feedback: Any = None,
    observation_extras: Optional[Sequence[str]] = None,
    max_steps: Optional[int] = None,
    threads: Optional[int] = None,
) -> Evaluation:
    """Runs one greedy episode per seed and measures it as the Rust side does.

    `policy`: a callable from an observation (what `naohrl.make` with the same arguments
    gives: the state, then `observation_extras`) to an action (with
    `residual_on_feedback`, the residual); a `naohrl.Actor` (run on the inputs and the
    baseline its file records, as `rollout --controller policy:FILE`); or a `rollout
    --controller` spec: "nominal", "feedback:NAME", "policy:FILE", "hgp:DIR".
    `max_steps`: cut each episode after this many control steps (None: at its own end, as
    `rollout`). Actors and specs run their episodes on `threads` (default: every core);
    a callable runs them one after another. Results never depend on `threads`.
    """
    seeds = [_check_seed(s) for s in seeds]
    if not seeds:
        raise ValueError("evaluate needs at least one seed")
    if max_steps is not None and (isinstance(max_steps, bool) or int(max_steps) < 1):
        raise ValueError(f"max_steps must be at least 1, not {max_steps!r}")
    if threads is not None and int(threads) < 1:
        raise ValueError(f"threads must be at least 1, not {threads!r}")
    common = (stage, seeds, _config_arg(config), _sets_arg(sets))
    if isinstance(policy, (Actor, str)):
        if residual_on_feedback is not None or observation_extras is not None:
            raise ValueError(
                "residual_on_feedback and observation_extras are for a callable: an Actor "
                "or a controller spec brings its own"
            )
        if isinstance(policy, Actor):
            rows, summary = _native.evaluate_actor(policy._native, *common, max_steps, threads)
        else:
            rows, summary = _native.evaluate_spec(policy, *common, max_steps, threads)
    elif callable(policy):
        from_config, spec = _residual_args(residual_on_feedback)
        rows, summary = _native.evaluate_callable(
            _wrap(policy, _native.ACTION_DIM),
            *common,
            from_config,
            spec,
            _extras_arg(observation_extras),
            max_steps,
        )
    else:
        raise TypeError(
            "policy must be a callable, a naohrl.Actor or a controller spec string, "
            f"not {type(policy).__name__}"
        )
    return Evaluation(
        mean_ss_cop_error_m=summary["mean_ss_cop_error_m"],
        falls=summary["falls"],
        mean_distance_m=summary["mean_distance_m"],
        mean_velocity_m_s=summary["mean_velocity_m_s"],
        episodes=list(rows),
    )

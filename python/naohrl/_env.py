"""The balance task as Gymnasium environments: one (`BalanceEnv`) and n stepped together
in Rust threads (`BalanceVecEnv`). The physics, the gait, the sensors, the reward and the
episode's end are the Rust `BalanceEnv`'s; these classes only convert to numpy and keep
Gymnasium's seeding and autoreset conventions."""

from __future__ import annotations

from typing import Any, Optional, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _native

F64 = np.dtype("<f8")
# Seeds drawn for unseeded resets stay below 2**63 (any u64 is a valid seed).
_SEED_LIMIT = 2**63


def _residual_args(residual_on_feedback: Any) -> tuple[bool, Optional[tuple]]:
    """(from the config, a given baseline) for the native side."""
    if residual_on_feedback is None or residual_on_feedback is False:
        return False, None
    if residual_on_feedback is True:
        return True, None
    if isinstance(residual_on_feedback, dict):
        try:
            spec = (
                float(residual_on_feedback["pitch_rad_per_m_step"]),
                float(residual_on_feedback["roll_rad_per_m_step"]),
                float(residual_on_feedback["max_offset_rad"]),
            )
        except KeyError as e:
            raise ValueError(f"residual_on_feedback: the baseline has no {e.args[0]!r}") from None
        return False, spec
    raise TypeError(
        "residual_on_feedback must be False, True (the stage's [feedback.gains]) or a "
        "baseline dict such as Actor.residual_on_feedback, "
        f"not {type(residual_on_feedback).__name__}"
    )


def _config_arg(config: Any) -> Optional[str]:
    return None if config is None else str(config)


def _sets_arg(sets: Any) -> list[str]:
    if isinstance(sets, str):
        return [sets]
    return [str(s) for s in sets]


def _extras_arg(extras: Any) -> Optional[list[str]]:
    if extras is None:
        return None
    if isinstance(extras, str):
        return [extras]
    return [str(e) for e in extras]


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"a seed must be an int, not {type(seed).__name__}")
    seed = int(seed)
    if not 0 <= seed < 2**64:
        raise ValueError(f"seed {seed} is outside [0, 2**64)")
    return seed


def _action_bytes(action: Any, shape: tuple[int, ...]) -> bytes:
    """A float64 action of exactly `shape`, as bytes; anything else is a ValueError."""
    try:
        a = np.asarray(action, dtype=F64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"action is not an array of numbers: {e}") from None
    if a.shape != shape:
        raise ValueError(f"action has shape {a.shape}, the environment expects {shape}")
    return np.ascontiguousarray(a).tobytes()


def _vector(b: bytes) -> np.ndarray:
    # A writable copy: users may change what they are given.
    return np.frombuffer(b, dtype=F64).copy()


def _info(info: dict) -> dict:
    info["measured_cop_m"] = _vector(info["measured_cop_m"])
    info["desired_cop_m"] = _vector(info["desired_cop_m"])
    return info


class _Described:
    """Shape, names and set-up, from the native side's description."""

    def _describe(self, d: dict) -> None:
        self.observation_names: list[str] = list(d["observation_names"])
        self.action_names: list[str] = list(d["action_names"])
        self.stage: str = d["stage"]
        self.platform: str = d["platform"]
        self.control_dt_s: float = d["control_dt_s"]
        self.observation_extras: list[str] = list(d["observation_extras"])
        r = d["residual_on_feedback"]
        self.residual_on_feedback: Optional[dict] = (
            None
            if r is None
            else {
                "pitch_rad_per_m_step": r[0],
                "roll_rad_per_m_step": r[1],
                "max_offset_rad": r[2],
            }
        )
        self._single_observation_space = gym.spaces.Box(
            -np.inf, np.inf, (d["observation_dim"],), dtype=np.float64
        )
        bound = d["action_bound_rad"]
        self._single_action_space = gym.spaces.Box(
            -bound, bound, (d["action_dim"],), dtype=np.float64
        )


class BalanceEnv(gym.Env, _Described):
    """NAO walking its nominal gait on the platform, corrected by the action.

    Observation: the 12-d state (measured CoP x, y in the support foot's ankle frame (m),
    the ten encoder angles (rad)), then the configured `train.observation_extras` (or those
    given). Action: ten joint-target offsets (rad), clipped to ±0.1; with
    `residual_on_feedback`, a residual the feedback baseline's action is added to.
    `terminated` on a fall; `truncated` at the platform's end or `task.max_episode_s`.
    `reset(seed=s)` starts the episode the Rust side seeds with s; `reset()` draws the seed
    from `np_random`.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        stage: str = "uphill",
        config: Any = None,
        sets: Sequence[str] = (),
        residual_on_feedback: Any = False,
        observation_extras: Optional[Sequence[str]] = None,
    ):
        from_config, spec = _residual_args(residual_on_feedback)
        self._native = _native.NativeEnv(
            stage,
            _config_arg(config),
            _sets_arg(sets),
            from_config,
            spec,
            _extras_arg(observation_extras),
        )
        self._describe(self._native.describe())
        self.observation_space = self._single_observation_space
        self.action_space = self._single_action_space
        self.seed_used: Optional[int] = None

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, _SEED_LIMIT))
        seed = _check_seed(seed)
        self.seed_used = seed
        obs, info = self._native.reset(seed)
        return _vector(obs), _info(info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self._native.step(
            _action_bytes(action, self.action_space.shape)
        )
        return _vector(obs), reward, terminated, truncated, _info(info)


class BalanceVecEnv(VectorEnv, _Described):
    """`num_envs` balance environments stepped together in Rust threads, the GIL released.

    Gymnasium's next-step autoreset: the step after an environment's episode ends resets
    it (reward 0, neither terminated nor truncated) with a seed drawn from `np_random`.
    `reset(seed=s)` resets environment i with s + i (Gymnasium's convention) and seeds
    `np_random` with s; a list of ints gives each environment its own and seeds `np_random`
    with all of them (a None in it: that one is drawn). Results do not depend on `threads`.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int,
        stage: str = "uphill",
        config: Any = None,
        sets: Sequence[str] = (),
        residual_on_feedback: Any = False,
        observation_extras: Optional[Sequence[str]] = None,
        threads: Optional[int] = None,
    ):
        if (
            isinstance(num_envs, bool)
            or not isinstance(num_envs, (int, np.integer))
            or num_envs < 1
        ):
            raise ValueError(f"num_envs must be a positive int, not {num_envs!r}")
        from_config, spec = _residual_args(residual_on_feedback)
        self._native = _native.NativeVecEnv(
            int(num_envs),
            threads,
            stage,
            _config_arg(config),
            _sets_arg(sets),
            from_config,
            spec,
            _extras_arg(observation_extras),
        )
        d = self._native.describe()
        self._describe(d)
        self.threads: int = d["threads"]
        self._info_f64_keys: list[str] = list(d["info_f64_keys"])
        self._info_bool_keys: list[str] = list(d["info_bool_keys"])
        self.num_envs = n = int(num_envs)
        self.single_observation_space = self._single_observation_space
        self.single_action_space = self._single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        # A native batch is one record of these fields (`batch_fields` in src/env.rs).
        self._batch = np.dtype([(k, t, tuple(shape)) for k, t, shape in d["batch_fields"]])
        self._info_keys = self._info_f64_keys + self._info_bool_keys
        self._info_keys += ["measured_cop_m", "desired_cop_m", "support_foot"]
        # Whether the last step ended an episode, and which (the next step resets them).
        self._ended = False
        self._autoreset = np.zeros(n, dtype=np.bool_)
        # Gymnasium's vector infos: every key with its mask of the environments that have
        # it. Every environment has every key, so all share one read-only mask.
        everyone = np.ones(n, dtype=np.bool_)
        everyone.flags.writeable = False
        self._masks = {"_" + k: everyone for k in self._info_keys}
        self.seeds_used: list[Optional[int]] = [None] * n

    def _draw(self) -> int:
        return int(self.np_random.integers(0, _SEED_LIMIT))

    def reset(self, *, seed: Any = None, options: Optional[dict] = None):
        if seed is None or isinstance(seed, (int, np.integer)):
            super().reset(seed=None if seed is None else int(seed))
        if seed is None:
            seeds = [self._draw() for _ in range(self.num_envs)]
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} environments")
            if all(s is not None for s in seeds):
                # Later autoresets draw from a generator these seeds fix.
                self.np_random = np.random.default_rng([_check_seed(s) for s in seeds])
            seeds = [self._draw() if s is None else s for s in seeds]
        seeds = [_check_seed(s) for s in seeds]
        self.seeds_used = list(seeds)
        batch, _ = self._native.reset(seeds)
        self._ended = False
        self._autoreset[:] = False
        obs, _, _, _, info = self._unpack(batch)
        return obs, info

    def step(self, actions):
        actions = _action_bytes(actions, self.action_space.shape)
        reset_seeds = None
        if self._ended:
            reset_seeds = [self._draw() if r else None for r in self._autoreset]
        batch, self._ended = self._native.step(actions, reset_seeds)
        if reset_seeds is not None:
            for i, s in enumerate(reset_seeds):
                if s is not None:
                    self.seeds_used[i] = s
        obs, rewards, terminated, truncated, info = self._unpack(batch)
        if self._ended:
            self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, info

    def _unpack(self, batch: bytearray) -> tuple:
        """(observations, rewards, terminated, truncated, info): writable views of the
        native batch, which nothing else holds."""
        r = np.ndarray((), self._batch, batch)
        info: dict[str, Any] = {k: r[k] for k in self._info_keys}
        info.update(self._masks)
        return r["observation"], r["reward"], r["terminated"], r["truncated"], info

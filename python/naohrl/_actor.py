"""A trained actor (`pretrain`'s or `train`'s `*.safetensors`) as a callable on numpy
observations, with what its file records: the extras it reads after the state and the
feedback baseline it was trained on as a residual."""

from __future__ import annotations

import os
from typing import Optional, Union

import numpy as np

from . import _native
from ._env import F64


class Actor:
    """`Actor.load(path)`; `actor(obs)` is the network's action for one observation
    (shape (obs_dim,)) or a batch (shape (n, obs_dim)).

    On a residual actor (`residual_on_feedback` is its baseline, not None) the network's
    action is the residual: run it in `naohrl.make(stage, residual_on_feedback=
    actor.residual_on_feedback, observation_extras=actor.observation_extras)`, whose
    environment adds the baseline, or give the actor itself to `naohrl.evaluate`.
    """

    def __init__(self, native: "_native.NativeActor"):
        self._native = native
        d = native.describe()
        self.path: str = str(d["path"])
        self.observation_dim: int = d["observation_dim"]
        self.observation_names: list[str] = list(d["observation_names"])
        self.action_dim: int = d["action_dim"]
        self.action_bound_rad: float = d["action_bound_rad"]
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

    @classmethod
    def load(cls, path: Union[str, os.PathLike]) -> "Actor":
        return cls(_native.NativeActor.load(os.fspath(path)))

    def __call__(self, observation) -> np.ndarray:
        x = np.asarray(observation, dtype=F64)
        if x.ndim not in (1, 2) or x.shape[-1] != self.observation_dim:
            raise ValueError(
                f"observation has shape {x.shape}, the actor expects "
                f"({self.observation_dim},) or (n, {self.observation_dim})"
            )
        rows = 1 if x.ndim == 1 else x.shape[0]
        if rows == 0:
            return np.zeros((0, self.action_dim))
        out = np.frombuffer(
            self._native.act(np.ascontiguousarray(x).tobytes(), rows), dtype=F64
        ).copy()
        return out if x.ndim == 1 else out.reshape(rows, self.action_dim)

    def __repr__(self) -> str:
        base = "" if self.residual_on_feedback is None else ", residual on feedback"
        return f"Actor({self.path!r}, {self.observation_dim} inputs{base})"

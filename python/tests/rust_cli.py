"""Runs the naohrl binary for the figures Python must reproduce (tests and bench.py)."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Optional, Sequence

REPO = Path(__file__).resolve().parents[2]
QUICK = REPO / "configs" / "quick.toml"
# Short episodes keep the equality checks cheap (149 control steps each).
SHORT = ("task.max_episode_s=3",)


def find_binary() -> Optional[Path]:
    given = os.environ.get("NAOHRL_BIN")
    path = Path(given) if given else REPO / "target" / "release" / "naohrl"
    return path if path.is_file() else None


def run(binary: Path, run_dir: Path, args: Sequence[str]) -> list[dict]:
    """The JSON lines of `naohrl --json ARGS` (the last one its summary)."""
    out = subprocess.run(
        [str(binary), "--json", "--threads", "1", "--run-dir", str(run_dir), *args],
        capture_output=True,
        text=True,
    )
    if out.returncode != 0:
        raise RuntimeError(f"naohrl {' '.join(args)} failed ({out.returncode}): {out.stderr}")
    return [json.loads(line) for line in out.stdout.splitlines() if line.strip()]


def rollout(
    binary: Path,
    run_dir: Path,
    controller: str,
    platform: str,
    episodes: int,
    config: Optional[Path] = None,
    sets: Sequence[str] = SHORT,
) -> tuple[list[dict], dict]:
    """`naohrl rollout`'s episodes (each with its seed) and summary."""
    args = ["rollout", "--controller", controller, "--platform", platform]
    args += ["--episodes", str(episodes)]
    if config is not None:
        args += ["--config", str(config)]
    for s in sets:
        args += ["--set", s]
    lines = run(binary, run_dir, args)
    return lines[:-1], lines[-1]


def train_actor(binary: Path, run_dir: Path) -> Path:
    """A residual DDPG actor with an extra input, from `naohrl train` on configs/quick.toml."""
    run(
        binary,
        run_dir,
        [
            "train",
            "--config",
            str(QUICK),
            "--stage",
            "uphill",
            "--method",
            "ddpg",
            "--set",
            "train.trials=1",
            "--set",
            "train.residual_on_feedback=true",
            "--set",
            'train.observation_extras=["cop-error-sum"]',
        ],
    )
    return run_dir / "train" / "uphill" / "ddpg" / "policy.safetensors"


def bench_sim(binary: Path, run_dir: Path) -> dict:
    """`naohrl bench sim`'s control steps per second (wall) by platform."""
    lines = run(binary, run_dir, ["bench", "sim"])
    return {r["platform"]: r["control_steps_per_s"] for r in lines[-1]["results"]}

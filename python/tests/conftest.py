"""Fixtures: the naohrl binary the Rust-equality tests compare with, and a trained actor."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import rust_cli  # noqa: E402


@pytest.fixture(scope="session")
def naohrl_bin() -> Path:
    """`$NAOHRL_BIN`, else the checkout's `target/release/naohrl`. Missing: the test is
    skipped, unless `$NAOHRL_BIN` was set (as `.ci/run` sets it), then it fails."""
    path = rust_cli.find_binary()
    if path is None:
        if os.environ.get("NAOHRL_BIN"):
            pytest.fail(f"NAOHRL_BIN={os.environ['NAOHRL_BIN']} does not exist")
        pytest.skip("no naohrl binary: run `cargo build --release` or set NAOHRL_BIN")
    return path


@pytest.fixture(scope="session")
def residual_actor(naohrl_bin, tmp_path_factory) -> Path:
    """A DDPG actor trained as a residual on the feedback baseline with the `cop-error-sum`
    extra (configs/quick.toml, one trial of 3 short episodes: well under a second)."""
    return rust_cli.train_actor(naohrl_bin, tmp_path_factory.mktemp("run"))

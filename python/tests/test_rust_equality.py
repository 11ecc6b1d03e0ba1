"""The numbers Python gives are the Rust side's: `naohrl.evaluate` and a Gymnasium loop
against `naohrl rollout` on the same seeds (short episodes)."""

from __future__ import annotations

import numpy as np
import pytest

import naohrl
import rust_cli

TOL = 1e-12


def assert_same(evaluation, episodes, summary):
    assert [e["seed"] for e in evaluation.episodes] == [e["seed"] for e in episodes]
    for got, want in zip(evaluation.episodes, episodes):
        assert abs(got["mean_ss_cop_error_m"] - want["mean_ss_cop_error_m"]) <= TOL
        assert (got["fell"], got["steps"], got["end"]) == (want["fell"], want["steps"], want["end"])
    assert abs(evaluation.mean_ss_cop_error_m - summary["mean_ss_cop_error_m"]) <= TOL
    assert evaluation.falls == summary["falls"]


def gym_loop(env, seeds, policy):
    """Each episode's mean CoP error over physical single support, from `info`."""
    errors = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        total, counted = 0.0, 0
        while True:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            if info["physical_single_support"]:
                total += info["cop_error_m"]
                counted += 1
            if terminated or truncated:
                break
        errors.append(total / counted)
    return errors


@pytest.mark.parametrize(
    "controller, callable_kwargs",
    [("nominal", {}), ("feedback:uphill", {"residual_on_feedback": True})],
)
def test_the_nominal_gait_and_the_feedback_baseline_give_rollouts_figures(
    naohrl_bin, tmp_path, controller, callable_kwargs
):
    episodes, summary = rust_cli.rollout(naohrl_bin, tmp_path, controller, "pitch:7", 3)
    seeds = [e["seed"] for e in episodes]
    sets = rust_cli.SHORT
    assert_same(naohrl.evaluate(controller, "uphill", seeds, sets=sets), episodes, summary)
    # Any Python callable: the zero action, alone or as the residual on the baseline.
    zero = lambda obs: np.zeros(10)  # noqa: E731
    assert_same(
        naohrl.evaluate(zero, "uphill", seeds, sets=sets, **callable_kwargs), episodes, summary
    )
    # A Gymnasium loop measures the same from `info`.
    env = naohrl.make("uphill", sets=sets, **callable_kwargs)
    for got, want in zip(gym_loop(env, seeds, zero), episodes):
        assert abs(got - want["mean_ss_cop_error_m"]) <= TOL


def test_a_trained_actor_gives_rollouts_figure_through_evaluate_and_a_gym_loop(
    naohrl_bin, tmp_path, residual_actor
):
    actor = naohrl.Actor.load(residual_actor)
    assert actor.observation_extras == ["cop-error-sum"] and actor.observation_dim == 14
    assert actor.residual_on_feedback is not None
    episodes, summary = rust_cli.rollout(
        naohrl_bin, tmp_path, f"policy:{residual_actor}", "pitch:7", 3, config=rust_cli.QUICK
    )
    seeds = [e["seed"] for e in episodes]
    kwargs = {"config": rust_cli.QUICK, "sets": rust_cli.SHORT}
    for threads in (1, 2):
        assert_same(
            naohrl.evaluate(actor, "uphill", seeds, threads=threads, **kwargs), episodes, summary
        )
    assert_same(
        naohrl.evaluate(f"policy:{residual_actor}", "uphill", seeds, **kwargs), episodes, summary
    )
    on_its_inputs = {
        "residual_on_feedback": actor.residual_on_feedback,
        "observation_extras": actor.observation_extras,
    }
    assert_same(
        naohrl.evaluate(lambda obs: actor(obs), "uphill", seeds, **kwargs, **on_its_inputs),
        episodes,
        summary,
    )
    env = naohrl.make("uphill", **kwargs, **on_its_inputs)
    for got, want in zip(gym_loop(env, seeds, actor), episodes):
        assert abs(got - want["mean_ss_cop_error_m"]) <= TOL


def test_an_actor_acts_on_one_observation_or_a_batch_and_refuses_bad_ones(residual_actor):
    actor = naohrl.Actor.load(residual_actor)
    x = np.random.default_rng(0).normal(0.0, 0.1, size=(5, actor.observation_dim))
    batch = actor(x)
    assert batch.shape == (5, 10)
    assert np.abs(batch).max() <= actor.action_bound_rad
    for i in range(5):
        assert np.array_equal(actor(x[i]), batch[i])
    assert not np.array_equal(batch[0], batch[1])
    with pytest.raises(ValueError, match=r"shape \(12,\).*\(14,\)"):
        actor(np.zeros(12))
    bad = np.zeros(14)
    bad[2] = np.nan
    with pytest.raises(ValueError, match="observation component 2 is NaN"):
        actor(bad)


def test_missing_or_foreign_files_and_bad_policies_are_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing controller artifact"):
        naohrl.Actor.load(tmp_path / "none.safetensors")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match="junk.safetensors"):
        naohrl.Actor.load(junk)
    with pytest.raises(ValueError, match="malformed controller spec"):
        naohrl.evaluate("random", "uphill", [1])
    with pytest.raises(ValueError, match=r"action has shape \(3,\)"):
        naohrl.evaluate(lambda obs: np.zeros(3), "uphill", [1], sets=rust_cli.SHORT)

    def raises(obs):
        raise KeyError("from the policy")

    with pytest.raises(KeyError, match="from the policy"):
        naohrl.evaluate(raises, "uphill", [1], sets=rust_cli.SHORT)
    nan = np.full(10, np.nan)
    with pytest.raises(ValueError, match="component 0 is NaN"):
        naohrl.evaluate(lambda obs: nan, "uphill", [1], sets=rust_cli.SHORT)

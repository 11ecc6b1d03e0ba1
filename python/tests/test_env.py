"""naohrl.make: Gymnasium's checker, seeding, the episode's end and bad input."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import naohrl

SHORT = ("task.max_episode_s=3",)
# The state's CoP and the cop-error-sum extra have no bound the task guarantees.
UNBOUNDED = ("minimum value is -infinity", "maximum value is infinity")


def rollout(env, seed, actions):
    """Observations, rewards and infos of an episode driven by `actions(step)`."""
    obs, info = env.reset(seed=seed)
    trace = [(obs, 0.0, info["cop_error_m"])]
    for k in range(10_000):
        obs, reward, terminated, truncated, info = env.step(actions(k))
        trace.append((obs, reward, info["cop_error_m"]))
        if terminated or truncated:
            return trace, terminated, truncated, info
    raise AssertionError("the episode did not end")


@pytest.mark.parametrize("residual", [False, True])
def test_gymnasiums_checker_passes_with_no_warning_but_the_unbounded_observations(residual):
    env = gym.make("naohrl/Balance-v0", stage="uphill", residual_on_feedback=residual)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    other = [str(w.message) for w in caught if not any(u in str(w.message) for u in UNBOUNDED)]
    assert other == []
    # The paper's 12-d state, then the config's extras, each named.
    names = env.unwrapped.observation_names
    assert env.unwrapped.observation_space.shape == (len(names),)
    assert len(names) >= 12
    assert env.unwrapped.action_space.low.tolist() == [-0.1] * 10
    state_only = naohrl.make("uphill", observation_extras=[])
    assert state_only.observation_space.shape == (12,)
    assert state_only.observation_names == names[:12]


def test_the_same_seed_gives_the_same_trajectory_and_another_seed_another():
    env = naohrl.make("uphill", sets=SHORT)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.02, 0.02, size=(200, 10))
    a, *_ = rollout(env, 7, lambda k: actions[k])
    b, *_ = rollout(naohrl.make("uphill", sets=SHORT), 7, lambda k: actions[k])
    c, *_ = rollout(env, 8, lambda k: actions[k])
    assert len(a) == len(b) > 100
    for (oa, ra, ea), (ob, rb, eb) in zip(a, b):
        assert np.array_equal(oa, ob) and ra == rb and ea == eb
    assert not np.array_equal(a[0][0], c[0][0])


def test_an_unseeded_reset_draws_its_seed_from_the_seeded_generator():
    env = naohrl.make("uphill")
    env.reset(seed=5)
    first, _ = env.reset()
    drawn = env.seed_used
    env.reset(seed=5)
    again, _ = env.reset()
    assert env.seed_used == drawn and np.array_equal(first, again)
    direct, _ = env.reset(seed=drawn)
    assert np.array_equal(direct, first)


def test_a_fall_terminates_and_the_time_limit_truncates_as_the_rust_side_ends_them():
    env = naohrl.make("uphill", sets=SHORT)
    lean = np.zeros(10)
    lean[[3, 8]] = 0.1  # both ankles pitched up, both hips down: the robot tips over
    lean[[1, 6]] = -0.1
    trace, terminated, truncated, info = rollout(env, 1, lambda k: lean)
    assert terminated and not truncated
    assert info["fell"] and info["end"] == "fall" and trace[-1][1] < 0
    with pytest.raises(RuntimeError, match="call reset first"):
        env.step(np.zeros(10))
    trace, terminated, truncated, info = rollout(env, 1, lambda k: np.zeros(10))
    assert truncated and not terminated and info["end"] == "time-limit"
    assert not info["fell"] and abs(info["time_s"] - 3.0) < 1e-9
    assert len(trace) - 1 == 149  # one control period stands before the first step


@pytest.mark.parametrize(
    "action, message",
    [
        (np.zeros(9), r"shape \(9,\).*\(10,\)"),
        (np.zeros((2, 5)), r"shape \(2, 5\)"),
        ([0.0] * 3 + [float("nan")] + [0.0] * 6, "component 3 is NaN"),
        ([float("inf")] + [0.0] * 9, "component 0 is inf"),
        (["a"] * 10, "not an array of numbers"),
    ],
)
def test_a_bad_action_is_a_value_error_naming_it_and_the_env_stays_usable(action, message):
    env = naohrl.make("uphill", residual_on_feedback=True)
    first, _ = env.reset(seed=2)
    good = env.step(np.zeros(10))[0]
    with pytest.raises(ValueError, match=message):
        env.step(action)
    # The refused action changed nothing: the episode goes on as if it was never sent...
    reference = naohrl.make("uphill", residual_on_feedback=True)
    reference.reset(seed=2)
    reference.step(np.zeros(10))
    assert np.array_equal(env.step(np.zeros(10))[0], reference.step(np.zeros(10))[0])
    # ...and a reset starts the same episode as before.
    again, _ = env.reset(seed=2)
    assert np.array_equal(again, first)
    assert np.array_equal(env.step(np.zeros(10))[0], good)


def test_step_before_reset_is_refused():
    with pytest.raises(RuntimeError, match="reset"):
        naohrl.make("flat").step(np.zeros(10))


def test_info_carries_the_cop_error_single_support_support_foot_and_falls():
    env = naohrl.make("uphill")
    _, info = env.reset(seed=3)
    feet, counted = set(), 0
    for _ in range(150):
        _, _, _, _, info = env.step(np.zeros(10))
        error = np.linalg.norm(info["measured_cop_m"] - info["desired_cop_m"])
        assert abs(info["cop_error_m"] - error) < 1e-12
        feet.add(info["support_foot"])
        counted += info["physical_single_support"]
        assert not info["fell"]
        # Physical single support is gait-clock single support with the swing foot unloaded.
        assert not info["physical_single_support"] or info["gait_single_support"]
    assert feet == {"left", "right"} and 10 < counted < 150


def test_extras_follow_the_state_and_a_residual_env_adds_the_baseline():
    gains = "feedback.gains.uphill={pitch_rad_per_m_step = 0.21, roll_rad_per_m_step = -0.04}"
    env = naohrl.make(
        "uphill", sets=(gains,), observation_extras=["cop-error-sum"], residual_on_feedback=True
    )
    assert env.observation_space.shape == (14,)
    assert env.observation_names[-2:] == ["cop_error_sum_x_m", "cop_error_sum_y_m"]
    assert env.residual_on_feedback["pitch_rad_per_m_step"] == 0.21  # the config's gains
    plain = naohrl.make("uphill", observation_extras=["cop-error-sum"])
    obs, _ = env.reset(seed=4)
    other, _ = plain.reset(seed=4)
    assert np.array_equal(obs, other)
    for _ in range(100):
        obs = env.step(np.zeros(10))[0]
        other = plain.step(np.zeros(10))[0]
    assert obs[-2] != 0.0  # the sum grows over the single-support steps
    assert not np.array_equal(obs, other)  # the baseline acted where the gait alone did not


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        ({"stage": "sideways"}, ValueError, "neither uphill, downhill, rotating nor a platform"),
        ({"sets": ["task.no_such_key=1"]}, ValueError, "no_such_key"),
        ({"sets": ["task.max_episode_s=-1"]}, ValueError, "max_episode_s"),
        ({"config": "/nonexistent.toml"}, FileNotFoundError, "nonexistent"),
        ({"observation_extras": ["phase"]}, ValueError, "unknown observation extra"),
        ({"stage": "flat", "residual_on_feedback": True}, ValueError, 'no gains named "flat"'),
        ({"residual_on_feedback": "yes"}, TypeError, "residual_on_feedback"),
    ],
)
def test_bad_arguments_are_one_clear_error(kwargs, error, message):
    with pytest.raises(error, match=message):
        naohrl.make(**kwargs)

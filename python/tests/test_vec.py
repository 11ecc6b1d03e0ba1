"""naohrl.make_vec: the same environments as naohrl.make, whatever the thread count."""

from __future__ import annotations

import numpy as np
import pytest

import naohrl

SHORT = ("task.max_episode_s=1",)  # 49 control steps: autoresets come quickly


def actions(n, steps, seed=0):
    return np.random.default_rng(seed).uniform(-0.02, 0.02, size=(steps, n, 10))


def test_each_environment_is_the_single_env_of_its_seed():
    vec = naohrl.make_vec(3, "uphill", sets=SHORT, residual_on_feedback=True)
    singles = [naohrl.make("uphill", sets=SHORT, residual_on_feedback=True) for _ in range(3)]
    obs, info = vec.reset(seed=10)
    for i, env in enumerate(singles):
        o, inf = env.reset(seed=10 + i)  # Gymnasium's convention: seed + i
        assert np.array_equal(obs[i], o)
        assert info["cop_error_m"][i] == inf["cop_error_m"] and info["_cop_error_m"][i]
    acts = actions(3, 30)
    for a in acts:
        obs, reward, terminated, truncated, info = vec.step(a)
        for i, env in enumerate(singles):
            o, r, te, tr, inf = env.step(a[i])
            assert np.array_equal(obs[i], o) and reward[i] == r
            assert (terminated[i], truncated[i]) == (te, tr)
            assert info["support_foot"][i] == inf["support_foot"]
            assert info["physical_single_support"][i] == inf["physical_single_support"]
            assert np.array_equal(info["measured_cop_m"][i], inf["measured_cop_m"])


def test_results_do_not_depend_on_the_thread_count():
    runs = []
    for threads in (1, 2, 4):
        vec = naohrl.make_vec(4, "rotating", sets=SHORT, threads=threads)
        assert vec.threads == threads
        obs, _ = vec.reset(seed=3)
        trace = [obs]
        for a in actions(4, 120, seed=1):  # past the first autoresets
            obs, reward, terminated, truncated, _ = vec.step(a)
            trace += [obs, reward, terminated, truncated]
        runs.append(trace)
    for other in runs[1:]:
        assert all(np.array_equal(x, y) for x, y in zip(runs[0], other))


def test_an_ended_episode_is_reset_at_the_next_step_with_a_seed_from_np_random():
    vec = naohrl.make_vec(2, "uphill", sets=SHORT)
    vec.reset(seed=[5, 6])
    zero = np.zeros((2, 10))
    for steps in range(1, 100):
        _, _, terminated, truncated, _ = vec.step(zero)
        if truncated.any():
            break
    assert truncated.all() and not terminated.any() and steps == 49
    obs, reward, terminated, truncated, _ = vec.step(zero)
    assert (reward == 0).all() and not (terminated | truncated).any()
    for i in range(2):
        single, _ = naohrl.make("uphill", sets=SHORT).reset(seed=vec.seeds_used[i])
        assert np.array_equal(obs[i], single)
    assert vec.seeds_used[0] != 5
    # The drawn seeds come from the generator reset(seed=...) seeded.
    again = naohrl.make_vec(2, "uphill", sets=SHORT)
    again.reset(seed=[5, 6])
    for _ in range(50):
        again.step(zero)
    assert again.seeds_used == vec.seeds_used


def test_a_bad_action_names_its_environment_and_moves_none():
    vec = naohrl.make_vec(2, "flat")
    vec.reset(seed=1)
    bad = np.zeros((2, 10))
    bad[1, 4] = np.nan
    with pytest.raises(ValueError, match="environment 1: action component 4 is NaN"):
        vec.step(bad)
    with pytest.raises(ValueError, match=r"shape \(2, 9\)"):
        vec.step(np.zeros((2, 9)))
    stepped, *_ = vec.step(np.zeros((2, 10)))
    fresh = naohrl.make_vec(2, "flat")
    fresh.reset(seed=1)
    assert np.array_equal(stepped, fresh.step(np.zeros((2, 10)))[0])


def test_spaces_are_batched():
    vec = naohrl.make_vec(2, "uphill", observation_extras=["gait-phase"])
    assert vec.single_observation_space.shape == (14,)
    assert vec.observation_space.shape == (2, 14) and vec.action_space.shape == (2, 10)
    obs, _ = vec.reset(seed=0)
    assert obs in vec.observation_space
    with pytest.raises(ValueError, match="num_envs"):
        naohrl.make_vec(0)
    with pytest.raises(ValueError, match="threads"):
        naohrl.make_vec(2, threads=0)


def test_info_has_every_key_with_its_mask_and_results_are_the_callers():
    vec = naohrl.make_vec(3, "flat", observation_extras=["gait-phase"])
    batch, ended = vec._native.reset([1, 2, 3])
    assert len(batch) == vec._batch.itemsize and not ended  # the layout both sides agree on
    obs, info = vec.reset(seed=1)
    first = obs.copy()
    obs[:] = 0.0  # writable, and the next step does not depend on it
    step = vec.step(np.zeros((3, 10)))
    assert not np.array_equal(step[0], first) and (obs == 0.0).all()
    _, reward, terminated, truncated, info = step
    assert reward.shape == terminated.shape == truncated.shape == (3,)
    assert terminated.dtype == np.bool_ and reward.dtype == np.float64
    for key in ("cop_error_m", "fell", "support_foot", "measured_cop_m"):
        assert len(info[key]) == 3 and info["_" + key].all()
    assert info["measured_cop_m"].shape == (3, 2) and info["fell"].dtype == np.bool_
    assert set(info["support_foot"]) <= {"left", "right"}

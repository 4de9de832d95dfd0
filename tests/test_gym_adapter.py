import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import jaxheat  # noqa: F401  (registers the env id)
from jaxheat.gym import HeaterVectorEnv
from jaxheat.reference import ReferenceHeaterEnv


def test_registered_env_passes_the_gymnasium_checker():
    env = gym.make("jaxheat/ImmersionHeater-v0")
    check_env(env.unwrapped, skip_render_check=True)


def test_reference_env_passes_the_gymnasium_checker():
    check_env(ReferenceHeaterEnv(), skip_render_check=True)


def test_make_accepts_param_and_task_overrides():
    env = gym.make("jaxheat/ImmersionHeater-v0", mass_kg=80.0, t0_c=15.0, target_c=55.0, deadline_steps=12)
    obs, _ = env.reset(seed=3)
    np.testing.assert_allclose(obs, [15.0, 55.0, 20.0, 12.0])
    assert float(env.unwrapped.params.mass_kg) == 80.0
    steps = 0
    terminated = False
    while not terminated:
        obs, reward, terminated, truncated, info = env.step(1)
        steps += 1
    assert steps == 12 and obs[3] == 0.0 and info["heat_wh"] == pytest.approx(190.0)


def test_make_rejects_unknown_and_bad_overrides():
    with pytest.raises(TypeError, match="unknown keyword"):
        gym.make("jaxheat/ImmersionHeater-v0", masss=3)
    with pytest.raises(ValueError, match="eta"):
        gym.make("jaxheat/ImmersionHeater-v0", eta=1.5)
    with pytest.raises(ValueError, match="deadline_steps"):
        gym.make("jaxheat/ImmersionHeater-v0", deadline_steps=0)


@pytest.mark.parametrize("bad", [2, -1, 0.5])
def test_actions_outside_zero_one_are_rejected(bad):
    env = gym.make("jaxheat/ImmersionHeater-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be 0"):
        env.step(bad)


def test_same_seed_gives_same_episode():
    env = gym.make("jaxheat/ImmersionHeater-v0").unwrapped
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    c, _ = env.reset(seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_vector_env_steps_all_tanks_and_autoresets_in_the_same_step():
    env = HeaterVectorEnv(num_envs=3, deadline_steps=4)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3, 4) and env.observation_space.contains(obs)
    for t in range(4):
        obs, reward, terminated, truncated, info = env.step(np.array([1, 0, 1]))
    assert terminated.all() and "final_obs" in info
    assert np.all(info["final_obs"][:, 3] == 0) and np.all(obs[:, 3] == 4)
    np.testing.assert_allclose(info["heat_wh"], [190.0, 0.0, 190.0])
    with pytest.raises(ValueError, match="action must be 0"):
        env.step(np.array([1, 2, 0]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.array([1, 0]))

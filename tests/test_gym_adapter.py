import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import jaxheat  # noqa: F401  (registers the env id)
from jaxheat.apps.gym import HeaterVectorEnv
from jaxheat.episode.reference import ReferenceHeaterEnv


def test_registered_env_passes_the_gymnasium_checker():
    env = gym.make("jaxheat/ImmersionHeater-v0")
    check_env(env.unwrapped, skip_render_check=True)
    for mode in ("ansi", "rgb_array"):  # with its render modes checked too
        check_env(gym.make("jaxheat/ImmersionHeater-v0", render_mode=mode).unwrapped)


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
    assert all(o[3] == 0 for o in info["final_obs"]) and np.all(obs[:, 3] == 4)
    np.testing.assert_allclose(info["final_info"]["heat_wh"], [190.0, 0.0, 190.0])
    with pytest.raises(ValueError, match="action must be 0"):
        env.step(np.array([1, 2, 0]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.array([1, 0]))


def test_unseeded_resets_draw_fresh_entropy_and_seeded_ones_repeat():
    tanks = gym.make_vec("jaxheat/ImmersionHeater-v0", num_envs=3, vectorization_mode="sync")
    obs, _ = tanks.reset()
    assert len({float(t) for t in obs[:, 0]}) == 3  # three different sub-envs, not three copies of key 0
    firsts = {float(gym.make("jaxheat/ImmersionHeater-v0").reset()[0][0]) for _ in range(3)}
    assert len(firsts) == 3  # a new env without a seed is not the same every time
    a, _ = tanks.reset(seed=5)
    b, _ = tanks.reset(seed=5)
    np.testing.assert_array_equal(a, b)
    vec = HeaterVectorEnv(num_envs=4)
    assert not np.array_equal(vec.reset()[0], HeaterVectorEnv(num_envs=4).reset()[0])
    np.testing.assert_array_equal(vec.reset(seed=3)[0], HeaterVectorEnv(num_envs=4).reset(seed=3)[0])


def test_reset_options_fix_task_fields_and_unknown_ones_are_refused():
    env = gym.make("jaxheat/ImmersionHeater-v0")
    obs, _ = env.reset(seed=0, options={"t0_c": 15.0, "target_c": 70.0, "deadline_steps": 5})
    np.testing.assert_allclose(obs, [15.0, 70.0, 20.0, 5.0])
    obs, _ = env.reset(seed=0)  # options hold for that reset only
    assert obs[0] != 15.0
    with pytest.raises(ValueError, match="unknown reset option.*mass_kg"):
        env.reset(options={"mass_kg": 80.0})
    with pytest.raises(ValueError, match="Task.deadline_steps"):
        env.reset(options={"deadline_steps": 0})
    vec = HeaterVectorEnv(num_envs=3)
    obs, _ = vec.reset(seed=0, options={"t0_c": np.array([10.0, 20.0, 30.0]), "deadline_steps": 2})
    np.testing.assert_allclose(obs[:, 0], [10.0, 20.0, 30.0])
    assert np.all(obs[:, 3] == 2)
    with pytest.raises(ValueError, match="shape"):
        vec.reset(options={"t0_c": np.zeros(2)})


def test_vector_env_info_follows_gymnasiums_same_step_layout():
    env = HeaterVectorEnv(num_envs=3, deadline_steps=1)
    env.reset(seed=0, options={"deadline_steps": np.array([1, 2, 2])})
    obs, reward, terminated, truncated, info = env.step(np.array([1, 1, 0]))
    np.testing.assert_array_equal(terminated, [True, False, False])
    np.testing.assert_array_equal(info["_final_obs"], terminated)
    np.testing.assert_array_equal(info["_final_info"], terminated)
    np.testing.assert_array_equal(info["final_info"]["_heat_wh"], terminated)
    assert info["final_info"]["heat_wh"][0] == 190.0 and info["final_obs"][0][3] == 0 and info["final_obs"][1] is None
    np.testing.assert_array_equal(info["_heat_wh"], ~terminated)  # the new episode's reset has no step info
    np.testing.assert_allclose(info["heat_wh"][1:], [190.0, 0.0])


def test_render_modes_give_the_trajectory_table_and_figure():
    env = gym.make("jaxheat/ImmersionHeater-v0", render_mode="ansi", t0_c=20.0, target_c=40.0, deadline_steps=3)
    env.reset(seed=0)
    env.step(1)
    text = env.render()
    assert "temp_c" in text and "target 40.0 degC at step 3" in text and len(text.strip().splitlines()) == 4
    image_env = gym.make("jaxheat/ImmersionHeater-v0", render_mode="rgb_array")
    image_env.reset(seed=0)
    image_env.step(1)
    frame = image_env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0
    plain = gym.make("jaxheat/ImmersionHeater-v0")
    plain.reset(seed=0)
    assert plain.render() is None
    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        gym.make("jaxheat/ImmersionHeater-v0", render_mode="video")
    with pytest.raises(ValueError, match="HeaterVectorEnv has no render modes"):
        HeaterVectorEnv(num_envs=2, render_mode="ansi")


ASYNC = """
import gymnasium as gym, numpy as np, jaxheat, sys
if __name__ == "__main__":
    envs = gym.make_vec("jaxheat/ImmersionHeater-v0", num_envs=2, vectorization_mode="async",
                        vector_kwargs=dict(context=sys.argv[1]) if sys.argv[1] != "default" else {})
    obs, _ = envs.reset(seed=0)
    print("stepped", envs.step(np.ones(2, int))[1].tolist(), flush=True)
    envs.close()
"""


@pytest.mark.slow  # test budget: 8 s of spawned processes; the sync vector env is in the fast tier
def test_async_vector_env_works_with_spawn_and_fork_is_refused_clearly(tmp_path):
    import subprocess
    import sys

    script = tmp_path / "run_async.py"
    script.write_text(ASYNC)
    spawned = subprocess.run([sys.executable, str(script), "spawn"], capture_output=True, text=True, timeout=240)
    assert spawned.returncode == 0 and "stepped" in spawned.stdout, spawned.stderr
    forked = subprocess.run([sys.executable, str(script), "fork"], capture_output=True, text=True, timeout=240)
    assert forked.returncode != 0 and "vector_kwargs={'context': 'spawn'}" in forked.stderr


def test_a_one_element_action_array_is_refused_for_the_single_env():
    import gymnasium as gym
    import numpy as np
    import pytest

    env = gym.make("jaxheat/ImmersionHeater-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be one int.*shape \(1,\)"):
        env.step(np.array([1]))

import jax
import jax.numpy as jnp
import numpy as np

import jaxheat
from jaxheat import HeaterParams, Task, TaskDistribution


def run_actions(params, task, actions):
    state, _ = jaxheat.reset(jax.random.key(0), params, task)

    def body(state, a):
        state, obs, reward, terminated, info = jaxheat.step(params, state, a)
        return state, (reward, terminated, info["heat_wh"])

    return jax.lax.scan(body, state, jnp.asarray(actions))


def test_seventeen_late_on_steps_reach_sixty_at_the_deadline():
    actions = np.r_[np.zeros(43, int), np.ones(17, int)]
    state, (rewards, terminated, heat) = run_actions(HeaterParams(), Task(20.0, 60.0, 60), actions)
    assert abs(float(state.temp_c) - 60.01) < 0.01
    assert float(heat.sum()) == 17 * 190.0
    assert terminated[-1] and not terminated[:-1].any()
    np.testing.assert_allclose(float(rewards.sum()), -17 * 0.0127224 - 0.03 * abs(60 - float(state.temp_c)), rtol=1e-5)


def test_stepping_past_the_deadline_changes_nothing():
    state, (rewards, terminated, heat) = run_actions(HeaterParams(), Task(20.0, 60.0, 5), np.ones(12, int))
    assert int(state.time_step) == 5
    assert np.all(rewards[5:] == 0) and np.all(heat[5:] == 0) and np.all(terminated[4:])


def test_observation_is_temp_target_ambient_and_steps_left():
    params = HeaterParams(ambient_c=15.0)
    state, obs = jaxheat.reset(jax.random.key(0), params, Task(12.0, 55.0, 40))
    np.testing.assert_allclose(obs, [12.0, 55.0, 15.0, 40.0])
    _, obs, *_ = jaxheat.step(params, state, 1)
    assert obs[3] == 39.0 and obs.dtype == jnp.float32


def test_reset_samples_tasks_inside_the_distribution():
    dist = TaskDistribution()
    states, obs = jax.vmap(lambda k: jaxheat.reset(k, HeaterParams(), distribution=dist))(
        jax.random.split(jax.random.key(3), 2000)
    )
    assert 10 <= float(obs[:, 0].min()) and float(obs[:, 0].max()) <= 30
    assert 40 <= float(obs[:, 1].min()) and float(obs[:, 1].max()) <= 80
    assert int(states.deadline_steps.min()) == 30 and int(states.deadline_steps.max()) == 90


def test_vmap_over_tank_mass_matches_one_at_a_time():
    masses = jnp.array([30.0, 50.0, 120.0])
    params = HeaterParams(mass_kg=masses)
    task = Task(20.0, 60.0, 10)
    batched = jax.vmap(
        lambda p: run_actions(p, task, np.ones(10, int))[0].temp_c, in_axes=(jaxheat.batch_axes(params),)
    )(params)
    for i, m in enumerate(masses):
        single = run_actions(HeaterParams(mass_kg=m), task, np.ones(10, int))[0].temp_c
        np.testing.assert_allclose(batched[i], single, rtol=1e-6)
    assert batched[0] > batched[1] > batched[2]


def test_step_is_jittable_and_vmappable_over_a_thousand_tanks():
    params = HeaterParams()
    keys = jax.random.split(jax.random.key(0), 1000)
    states, obs = jax.vmap(lambda k: jaxheat.reset(k, params))(keys)
    step = jax.jit(jax.vmap(jaxheat.step, in_axes=(None, 0, 0)))
    states, obs, reward, terminated, info = step(params, states, jnp.ones(1000, jnp.int32))
    assert obs.shape == (1000, 4) and reward.shape == (1000,) and info["elec_wh"][0] == 200.0


def test_rollout_matches_a_hand_written_scan_and_checks_its_counts():
    import pytest

    params = HeaterParams()
    state, _ = jaxheat.reset(jax.random.key(0), params, Task(jnp.array([20.0, 30.0]), 60.0, jnp.array([5, 3])))
    final, rewards = jaxheat.rollout(
        params, state, lambda s, k: jnp.ones_like(s.time_step), 6, record=lambda step: step.reward
    )
    manual = state
    for _ in range(6):
        manual, _, reward, _, _ = jaxheat.step(params, manual, jnp.ones(2, jnp.int32))
    np.testing.assert_allclose(final.temp_c, manual.temp_c, rtol=1e-6)  # jitted vs op by op: FMA may differ by an ulp
    assert rewards.shape == (6, 2) and np.all(rewards[5:] == 0) and np.all(rewards[3:, 1] == 0)
    for bad, kind in ((2.5, TypeError), (-1, ValueError)):
        with pytest.raises(kind, match="num_steps"):
            jaxheat.rollout(params, state, lambda s, k: s.time_step, bad)
    with pytest.raises(ValueError, match="unroll"):
        jaxheat.rollout(params, state, lambda s, k: s.time_step, 3, unroll=0)


def test_an_action_of_another_batch_shape_is_refused_naming_both_shapes():
    import jax
    import numpy as np
    import pytest

    import jaxheat

    params = jaxheat.HeaterParams()
    state, _ = jaxheat.reset(jax.random.key(0), params, jaxheat.Task())
    with pytest.raises(ValueError, match=r"of the state's batch shape \(\) .*got shape \(1,\)"):
        jaxheat.step(params, state, np.array([1]))
    assert float(jaxheat.step(params, state, 1)[2]) == float(jaxheat.step(params, state, np.int32(1))[2])

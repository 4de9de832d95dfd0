"""The step wrappers, tested directly: tallies add up, auto-reset restarts exactly the episodes
that ended (in the same step, with the final state kept), and per-episode params step each
episode with its own tank."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxheat.core.params import HeaterParams
from jaxheat.core.tasks import Task
from jaxheat.episode.env import init_state, observe, step
from jaxheat.episode.wrappers import (
    EpisodeParamsState,
    auto_reset,
    episode_params_step,
    start_auto_reset,
    tally,
    tally_step,
)

PARAMS = HeaterParams()


def _tasks(deadlines):
    n = len(deadlines)
    return Task(t0_c=jnp.full(n, 20.0), target_c=jnp.full(n, 60.0), deadline_steps=jnp.asarray(deadlines, jnp.int32))


def test_tally_adds_each_steps_reward_and_on_step_and_stops_at_the_deadline():
    state = tally(init_state(_tasks([3, 5])))
    wrapped, rewards = tally_step(step), []
    for t in range(6):
        state, _, reward, _, _ = wrapped(PARAMS, state, jnp.array([1, t % 2]))
        rewards.append(np.asarray(reward))
    np.testing.assert_allclose(np.asarray(state.episode_return), np.sum(rewards, axis=0), rtol=1e-6)
    assert list(np.asarray(state.on_steps)) == [3, 2]  # episode 0 ends after 3 steps; episode 1 is on at t = 1, 3
    assert list(np.asarray(state.env_state.time_step)) == [3, 5]


def test_tally_without_on_steps_keeps_only_the_return():
    state = tally(init_state(_tasks([4])))
    state, *_ = tally_step(step, count_on_steps=False)(PARAMS, state, jnp.array([1]))
    assert int(state.on_steps[0]) == 0 and float(state.episode_return[0]) < 0


def test_auto_reset_restarts_exactly_the_ended_episodes_in_the_same_step():
    def reset(key, params):
        state = init_state(
            Task(
                t0_c=jax.random.uniform(key, (2,), minval=30.0, maxval=40.0),
                target_c=jnp.full(2, 60.0),
                deadline_steps=jnp.array([1, 3], jnp.int32),
            )
        )
        return state, observe(params, state)

    wrapped = auto_reset(reset, step)
    state, obs = start_auto_reset(reset, jax.random.key(0), PARAMS)
    first = np.asarray(state.env_state.temp_c)
    state, next_obs, _, terminated, info = wrapped(PARAMS, state, jnp.array([1, 1]))
    assert list(np.asarray(terminated)) == [True, False]
    # the ended episode's last state is kept; its slot already holds a new episode
    assert int(info["final_state"].time_step[0]) == 1 and int(state.env_state.time_step[0]) == 0
    assert float(state.env_state.temp_c[0]) != float(info["final_state"].temp_c[0])
    np.testing.assert_array_equal(np.asarray(next_obs[0]), np.asarray(observe(PARAMS, state.env_state)[0]))
    # the episode that goes on is untouched
    assert int(state.env_state.time_step[1]) == 1 and float(state.env_state.temp_c[1]) > first[1]
    np.testing.assert_array_equal(np.asarray(info["final_obs"][1]), np.asarray(next_obs[1]))


def test_per_episode_params_step_each_episode_with_its_own_tank():
    tanks = jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x, jnp.float32), (2,)), PARAMS)
    tanks = tanks.replace(mass_kg=jnp.array([50.0, 100.0]))
    state = EpisodeParamsState(init_state(_tasks([5, 5])), tanks)
    state, *_ = episode_params_step(step)(None, state, jnp.array([1, 1]))
    rise = np.asarray(state.env_state.temp_c) - 20.0
    np.testing.assert_allclose(rise[0] / rise[1], 2.0, rtol=1e-3)  # half the mass, twice the rise

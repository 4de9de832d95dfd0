"""The one rollout loop: blocks of independent episodes, and a rule carried from the step before, give the same results bit for bit."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxheat
from jaxheat.controllers import BangBang, CheapestSteps, JustInTime, Optimal
from jaxheat.episode.loop import Step, block_size_for, pipelined, rollout
from jaxheat.episode.wrappers import tally, tally_step
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.scenarios import daily
from jaxheat.scenarios.daily import held_out_tasks, scenario_params


def _same(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def _bang_bang(state, key):
    s = state.env_state
    return jnp.where(s.temp_c < s.target_c - 1.0, 1, jnp.where(s.temp_c < s.target_c, s.last_action, 0))


def test_a_blocked_rollout_keeps_every_total_and_record_of_the_unblocked_one():
    n = 37  # blocks of 16 pad the last one
    t0 = jnp.linspace(10.0, 30.0, n)
    params = jaxheat.HeaterParams(mass_kg=jnp.linspace(30.0, 90.0, n))  # per-episode tanks are blocked too
    state = tally(jaxheat.init_state(jaxheat.Task(t0, 60.0, 40), params))
    keys = jax.random.split(jax.random.key(3), n)

    def noisy(state, key):  # a stochastic policy reads its episode's key
        return jnp.where(jax.vmap(jax.random.uniform)(key) < 0.2, 1, _bang_bang(state, key))

    def record(step):
        return step.next_state.env_state.temp_c, step.action

    run = lambda b: rollout(params, state, noisy, 40, keys, step_fn=tally_step(), record=record, block_size=b)  # noqa: E731
    whole, blocked = run(None), run(16)
    assert blocked[1][0].shape == (40, n)
    _same(whole, blocked)


# test budget: bit for bit in blocks for BangBang and CheapestSteps in the fast tier; the optimum, which plans
# each block, in make test-all
@pytest.mark.parametrize(
    "controller",
    [BangBang(), CheapestSteps(), pytest.param(Optimal(), marks=pytest.mark.slow)],
    ids=lambda c: type(c).__name__,
)
def test_evaluate_in_blocks_gives_the_results_of_one_pass(controller):
    n = 24
    rng = np.random.default_rng(0)
    price = rng.uniform(0.1, 0.4, (n, 40)).astype(np.float32)  # the optimum plans each episode in its block
    tasks = jaxheat.Task(
        t0_c=rng.uniform(10, 30, n).astype(np.float32),
        target_c=60.0,
        deadline_steps=rng.integers(20, 41, n).astype(np.int32),
        price=price,
    )
    params = jaxheat.HeaterParams(w_energy=0.0, w_cost=1.0)
    whole = evaluate(controller, params, tasks, trajectory=True, with_optimum=False, block_size=None)
    blocked = evaluate(controller, params, tasks, trajectory=True, with_optimum=False, block_size=16)
    _same(whole.metrics, blocked.metrics)
    _same(whole.trajectory, blocked.trajectory)


def test_a_day_with_draws_runs_in_blocks_as_in_one_pass():
    params = scenario_params()
    tasks = held_out_tasks(40)
    specs = dict(episode=daily.EPISODE, observation=daily.OBSERVATION)
    whole = evaluate(JustInTime(), params, tasks, with_optimum=False, block_size=None, **specs)
    blocked = evaluate(JustInTime(), params, tasks, with_optimum=False, block_size=16, **specs)
    _same(whole.metrics, blocked.metrics)


def test_the_default_block_tiles_large_batches_in_whole_vectors_and_leaves_small_ones_alone():
    assert block_size_for(16_384) is None
    for n in (32_768, 65_536, 100_003, 1_048_576):
        block = block_size_for(n)
        blocks = -(-n // block)
        assert block % 16 == 0 and 4_096 <= block <= 8_192 + 16 and blocks * block - n < 16 * blocks


def test_a_bad_block_size_is_refused_with_the_allowed_values():
    state = tally(jaxheat.init_state(jaxheat.Task(jnp.full(4, 20.0), 60.0, 5)))
    with pytest.raises(ValueError, match="block_size must be an integer >= 1"):
        rollout(jaxheat.HeaterParams(), state, _bang_bang, 5, step_fn=tally_step(), block_size=0)
    with pytest.raises(ValueError, match="block_size must be 'auto', None or an integer"):
        evaluate(BangBang(), jaxheat.HeaterParams(), jaxheat.Task(20.0, 60.0, 5), block_size="big")


def _step_by_step(params, state, policy, num_steps, keys, record):
    """The rollout as it was before it carried the actions: the policy asked at each step."""
    step = tally_step()

    def body(state, t):
        actions = policy(state, jax.vmap(jax.random.fold_in, in_axes=(0, None))(keys, t))
        new_state, _, reward, terminated, info = step(params, state, actions)
        return new_state, record(Step(state, actions, new_state, reward, terminated, info, None))

    return jax.lax.scan(body, state, jnp.arange(num_steps))


@pytest.mark.parametrize("jitted", [False, True], ids=["eager", "jit"])
def test_a_rule_is_carried_from_the_step_before_with_every_result_bit_for_bit(jitted):
    n, steps = 37, 30
    rng = np.random.default_rng(5)
    params = jaxheat.HeaterParams(mass_kg=jnp.asarray(rng.uniform(30.0, 90.0, n), jnp.float32))
    state = tally(jaxheat.init_state(jaxheat.Task(jnp.asarray(rng.uniform(10.0, 58.0, n)), 60.0, steps), params))
    keys = jax.random.split(jax.random.key(7), n)

    def noisy(state, key):
        return jnp.where(jax.vmap(jax.random.uniform)(key) < 0.3, 1, _bang_bang(state, key))

    def record(step):
        return step.next_state.env_state.temp_c, step.action, step.reward

    assert pipelined(noisy, state, keys)
    run = lambda s: rollout(params, s, noisy, steps, keys, step_fn=tally_step(), record=record)  # noqa: E731
    carried = jax.jit(run)(state) if jitted else run(state)
    _same(carried, jax.jit(lambda s: _step_by_step(params, s, noisy, steps, keys, record))(state))
    stopped = rollout(params, state, noisy, steps, keys, step_fn=tally_step(), stop=lambda s: jnp.array(False))[0]
    _same(stopped, carried[0])


def test_a_policy_with_a_loop_a_matrix_product_or_a_host_callback_is_asked_at_each_step():
    state = jnp.zeros(4)
    assert pipelined(lambda s, k: (s > 1.0).astype(jnp.int32), state, None)
    assert not pipelined(lambda s, k: (jnp.ones((4, 4)) @ s > 1.0).astype(jnp.int32), state, None)
    assert not pipelined(lambda s, k: jax.lax.fori_loop(0, 3, lambda i, x: x + 1.0, s) > 1.0, state, None)
    assert not pipelined(lambda s, k: jax.lax.cond(s[0] > 0, lambda: s, lambda: -s) > 0, state, None)
    host = lambda s: jax.pure_callback(lambda x: x, jax.ShapeDtypeStruct(s.shape, s.dtype), s)  # noqa: E731
    assert not pipelined(lambda s, k: host(s) > 1.0, state, None)  # asked exactly once a step

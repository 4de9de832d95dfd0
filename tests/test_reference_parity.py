"""The JAX core, the Gymnasium adapter and the NumPy reference agree step by step.

Tolerance: the JAX core runs in float32, the reference in float64. Temperatures are
O(100) degC, where float32 spacing is ~8e-6, and each step's rounding error is damped
by (1 - loss factor), so over 90 steps the drift stays well under 1e-4 degC; we allow
2e-4 degC on temperatures and 1e-5 (absolute) on rewards.
"""

import jax
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxheat
from jaxheat import HeaterParams, Task
from jaxheat.apps.gym import HeaterEnv
from jaxheat.core.params import MAX_LOSS_FACTOR
from jaxheat.episode.reference import ReferenceHeaterEnv
from tests.budget import examples

physics = st.fixed_dictionaries(
    dict(
        mass_kg=st.floats(20.0, 300.0),
        h_w_per_m2_k=st.floats(0.0, 80.0),
        area_m2=st.floats(0.5, 3.0),
        dt_s=st.floats(30.0, 300.0),
        eta=st.floats(0.5, 1.0),
        power_on_w=st.floats(1000.0, 9000.0),
        ambient_c=st.floats(0.0, 30.0),
    )
)
tasks = st.tuples(st.floats(5.0, 40.0), st.floats(35.0, 85.0), st.integers(1, 90))


@given(physics, tasks, st.integers(0, 2**31 - 1))
def test_core_adapter_and_reference_agree_on_every_step(phys, task, seed):
    t0, target, deadline = task
    params = HeaterParams(**phys)
    if float(params.loss_factor) > MAX_LOSS_FACTOR:  # a tank the explicit step refuses
        return
    actions = np.random.default_rng(seed).integers(0, 2, deadline)
    ref = ReferenceHeaterEnv(t0_c=t0, target_c=target, deadline_steps=deadline, **phys)
    adapter = HeaterEnv(**phys, t0_c=t0, target_c=target, deadline_steps=deadline)
    ref_obs, _ = ref.reset(seed=0)
    ad_obs, _ = adapter.reset(seed=0)
    state, core_obs = jaxheat.reset(jax.random.key(0), params, Task(t0, target, deadline))
    np.testing.assert_allclose(core_obs, ref_obs, atol=1e-4)
    step = jax.jit(jaxheat.step)
    for a in actions:
        r_obs, r_rew, r_term, _, r_info = ref.step(int(a))
        a_obs, a_rew, a_term, _, a_info = adapter.step(int(a))
        state, c_obs, c_rew, c_term, c_info = step(params, state, int(a))
        for obs in (a_obs, np.asarray(c_obs)):
            np.testing.assert_allclose(obs[0], ref.temp, atol=2e-4)
            np.testing.assert_allclose(obs[1:], r_obs[1:], atol=1e-4)
        np.testing.assert_allclose([a_rew, float(c_rew)], r_rew, atol=1e-5)
        assert r_term == a_term == bool(c_term)
        np.testing.assert_allclose(float(c_info["heat_wh"]), r_info["heat_wh"], rtol=1e-5)
    assert r_term


def test_paper_fixed_point_in_the_reference():
    env = ReferenceHeaterEnv(t0_c=20.0, target_c=60.0, deadline_steps=60)
    env.reset(seed=0)
    for t in range(60):
        _, _, terminated, _, info = env.step(int(t >= 43))
    assert terminated and abs(env.temp - 60.01) < 0.01 and info["on_target"]


@settings(max_examples=examples(20), deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_per_episode_tanks_agree_with_the_reference_given_each_tank(seed):
    """gym.make(..., tanks="wide") draws a tank per reset; the reference env, given that tank
    at reset, steps identically; so do the JAX core's per-episode params in one batch."""
    env = HeaterEnv(tanks="wide")
    ref = ReferenceHeaterEnv()
    rng = np.random.default_rng(seed)
    episodes = []
    for episode in range(3):
        obs, info = env.reset(seed=seed + episode)
        tank = info["params"]
        ref_obs, _ = ref.reset(options={"tank": tank})
        ref.temp, ref.target, ref.deadline = float(obs[0]), float(obs[1]), int(obs[3])
        np.testing.assert_allclose(
            obs[6], float(jaxheat.HeaterParams(**tank).step_energy_cost / tank["beta_per_c"]), rtol=1e-5
        )
        actions = rng.integers(0, 2, int(obs[3]))
        temps = []
        for a in actions:
            r_obs, r_rew, r_term, _, _ = ref.step(int(a))
            e_obs, e_rew, e_term, _, _ = env.step(int(a))
            np.testing.assert_allclose(e_obs[0], ref.temp, atol=2e-4)
            np.testing.assert_allclose(e_obs[2], tank["ambient_c"], atol=1e-5)
            np.testing.assert_allclose(e_rew, r_rew, atol=1e-5)
            assert e_term == r_term
            temps.append(ref.temp)
        episodes.append((tank, float(obs[0]), float(obs[1]), actions, temps))
    # The same three tanks as one batch of per-episode params in the functional core.
    n, longest = len(episodes), max(len(e[3]) for e in episodes)
    params = HeaterParams(**{k: np.array([e[0][k] for e in episodes], np.float32) for k in episodes[0][0]})
    state, _ = jaxheat.reset(
        jax.random.key(0),
        params,
        Task(
            np.array([e[1] for e in episodes]),
            np.array([e[2] for e in episodes]),
            np.array([len(e[3]) for e in episodes]),
        ),
    )
    for t in range(longest):
        actions = np.array([e[3][t] if t < len(e[3]) else 0 for e in episodes])
        state, _, _, _, _ = jaxheat.step(params, state, actions)
        for i, e in enumerate(episodes):
            if t < len(e[3]):
                np.testing.assert_allclose(float(state.temp_c[i]), e[4][t], atol=2e-4)
    assert n == 3


@settings(max_examples=examples(12), deadline=None)
@given(physics, tasks, st.integers(0, 2**31 - 1))
def test_a_per_step_ambient_agrees_with_the_reference(phys, task, seed):
    """``Task.ambient_c`` (a condition): each step loses heat to that step's air, and the
    observation shows it, in the JAX env as in the reference."""
    t0, target, deadline = task
    params = HeaterParams(**phys)
    if float(params.loss_factor) > MAX_LOSS_FACTOR:
        return
    rng = np.random.default_rng(seed)
    actions, ambient = rng.integers(0, 2, deadline), rng.uniform(-30.0, 50.0, deadline).astype(np.float32)
    ref = ReferenceHeaterEnv(
        t0_c=t0, target_c=target, deadline_steps=deadline, conditions={"ambient_c": ambient}, **phys
    )
    r_obs, _ = ref.reset(seed=0)
    state, c_obs = jaxheat.reset(jax.random.key(0), params, Task(t0, target, deadline, ambient_c=ambient))
    step = jax.jit(jaxheat.step)
    for a in actions:
        np.testing.assert_allclose(np.asarray(c_obs), r_obs, atol=2e-4)
        r_obs, r_rew, _, _, _ = ref.step(int(a))
        state, c_obs, c_rew, _, _ = step(params, state, int(a))
        np.testing.assert_allclose(float(c_rew), r_rew, atol=1e-5)
    np.testing.assert_allclose(float(state.temp_c), ref.temp, atol=2e-4)

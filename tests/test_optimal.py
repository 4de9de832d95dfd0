import itertools

import jax
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import jaxheat
from jaxheat import HeaterParams, Task, TaskDistribution
from jaxheat.controllers import BangBang, Constant, Optimal
from jaxheat.evaluation.evaluator import evaluate, optimal_return


def brute_force_best_return(params: HeaterParams, t0, target, deadline):
    """Best return over all 2^D action sequences, in float64."""
    k, q, c = float(params.loss_factor), float(params.heat_rise_c), float(params.step_energy_cost)
    ambient, beta = float(params.ambient_c), float(params.beta_per_c)
    best = -np.inf
    for bits in itertools.product((0, 1), repeat=deadline):
        temp = t0
        for a in bits:
            temp = temp + q * a - k * (temp - ambient)
        best = max(best, -c * sum(bits) - beta * abs(target - temp))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_dp_matches_brute_force_on_small_deadlines(seed):
    rng = np.random.default_rng(seed)
    deadline = int(rng.integers(1, 15))
    params = HeaterParams(mass_kg=float(rng.uniform(30, 120)), ambient_c=float(rng.uniform(5, 25)))
    t0 = float(rng.uniform(10, 30))
    target = float(rng.uniform(t0 - 5, t0 + float(params.heat_rise_c) * deadline + 3))
    expected = brute_force_best_return(params, t0, target, deadline)
    got = float(optimal_return(params, Task(t0, target, deadline)))
    assert got == pytest.approx(expected, abs=2e-5)


def test_grid_value_agrees_with_the_feasible_sequence_return():
    params = HeaterParams()
    tasks = TaskDistribution().sample(jax.random.key(1), (2000,))
    feasible = optimal_return(params, tasks)
    opt = Optimal().prepare(params, 90)
    grid = jax.vmap(lambda t0, tg, d: opt.value(params, t0, tg, d))(tasks.t0_c, tasks.target_c, tasks.deadline_steps)
    np.testing.assert_allclose(np.asarray(grid), feasible, atol=1e-4)


def test_optimum_uses_seventeen_on_steps_for_every_deadline_30_to_90():
    deadlines = np.arange(30, 91)
    ev = evaluate(Optimal(), HeaterParams(), Task(20.0, 60.0, deadlines))
    assert np.all(ev["on_steps"] == 17)
    assert np.all(ev["heat_wh"] == 3230.0)
    assert np.all(ev["on_target"])


def test_bang_bang_reproduces_the_paper_numbers():
    ev = evaluate(BangBang(), HeaterParams(), Task(20.0, 60.0, np.array([30, 90])))
    np.testing.assert_array_equal(ev["on_steps"], [23, 55])
    np.testing.assert_array_equal(ev["heat_wh"], [4370.0, 10450.0])
    np.testing.assert_array_equal(ev["elec_wh"], [4600.0, 11000.0])


params_strategy = st.builds(
    HeaterParams,
    mass_kg=st.floats(30.0, 200.0),
    h_w_per_m2_k=st.floats(5.0, 80.0),
    ambient_c=st.floats(5.0, 25.0),
    power_on_w=st.floats(2000.0, 9000.0),
    eta=st.floats(0.6, 1.0),
)


@pytest.mark.slow  # test budget: the optimum's exactness is the brute-force tests' (fast); this property on random tanks runs in make test-all
@given(params_strategy, st.integers(0, 1000))
def test_no_controller_beats_the_optimum(params, seed):
    tasks = TaskDistribution(deadline_steps=(1, 40)).sample(jax.random.key(seed), (64,))
    rng = np.random.default_rng(seed)
    random_seq = jaxheat.controllers.ActionSequence(actions=rng.integers(0, 2, 40))
    for controller in (BangBang(), Constant(1), Constant(0), random_seq):
        ev = evaluate(controller, params, tasks)
        assert np.all(ev["regret"] >= -1e-4), (type(controller).__name__, ev["regret"].min())


def test_batched_params_prepare_one_table_per_distinct_params():
    masses = np.array([40.0, 50.0, 60.0, 50.0])
    ev = evaluate(Optimal(), HeaterParams(mass_kg=masses), Task(20.0, 60.0, 60))
    for m, ret in zip(masses, ev["episode_return"]):
        single = float(optimal_return(HeaterParams(mass_kg=m), Task(20.0, 60.0, 60)))
        assert ret == pytest.approx(single, abs=1e-6)
    assert ev["on_steps"][0] < ev["on_steps"][1] < ev["on_steps"][2]


def test_unprepared_optimum_has_a_clear_error():
    state, _ = jaxheat.reset(jax.random.key(0), HeaterParams(), Task())
    with pytest.raises(ValueError, match="prepare"):
        Optimal().act(HeaterParams(), state, jax.random.key(0))

"""The exact optimum with time-varying costs (price and carbon signals)."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxheat import HeaterParams, Task
from jaxheat.controllers import ActionSequence, BangBang, LatestStart, Optimal
from jaxheat.evaluation.evaluator import evaluate
from tests.budget import examples


def brute_force(params: HeaterParams, t0, target, deadline, price, carbon):
    """Best return over all 2^D action sequences (float64), straight from DESIGN.md section 4."""
    k, q = float(params.loss_factor), float(params.heat_rise_c)
    energy, kwh = float(params.w_energy * params.step_energy_cost), float(params.step_kwh)
    ambient, beta = float(params.ambient_c), float(params.beta_per_c)
    w_cost, w_carbon = float(params.w_cost), float(params.w_carbon)
    best = -np.inf
    for bits in itertools.product((0, 1), repeat=deadline):
        temp, ret = t0, 0.0
        for t, a in enumerate(bits):
            temp = temp + q * a - k * (temp - ambient)
            ret -= a * (energy + (w_cost * price[t] + w_carbon * carbon[t]) * kwh)
        best = max(best, ret - beta * abs(target - temp))
    return best


@pytest.mark.slow  # test budget: priced brute force stays in the fast tier in test_draws.py and the 14-step case below
@settings(max_examples=examples(25), deadline=None)
@given(st.integers(1, 12), st.integers(0, 2**31 - 1))
def test_optimum_equals_brute_force_on_random_prices_and_carbon(deadline, seed):
    rng = np.random.default_rng(seed)
    params = HeaterParams(
        mass_kg=float(rng.uniform(30, 200)),
        h_w_per_m2_k=float(rng.uniform(0.5, 60)),
        power_on_w=float(rng.uniform(1000, 6000)),
        ambient_c=float(rng.uniform(5, 25)),
        w_energy=float(rng.choice([0.0, 1.0])),
        w_cost=float(rng.uniform(0, 2)),
        w_carbon=float(rng.choice([0.0, 1e-4])),
    )
    t0 = float(rng.uniform(10, 30))
    target = float(rng.uniform(t0 - 5, t0 + float(params.heat_rise_c) * deadline + 3))
    price = rng.normal(0.2, 0.4, deadline + int(rng.integers(0, 3))).astype(np.float32)  # negative prices too
    carbon = rng.uniform(0, 800, price.shape).astype(np.float32)
    got = evaluate(Optimal(), params, Task(t0, target, deadline, price=price, carbon=carbon), with_optimum=False)
    assert float(got["episode_return"]) == pytest.approx(
        brute_force(params, t0, target, deadline, price, carbon), abs=2e-5
    )


def test_optimum_with_fourteen_steps_matches_brute_force():
    rng = np.random.default_rng(14)
    params = HeaterParams(mass_kg=80.0, w_cost=1.0)
    price = rng.uniform(-0.1, 0.6, 14).astype(np.float32)
    got = evaluate(Optimal(), params, Task(15.0, 55.0, 14, price=price), with_optimum=False)
    assert float(got["episode_return"]) == pytest.approx(
        brute_force(params, 15.0, 55.0, 14, price, 0 * price), abs=2e-5
    )


def test_a_batch_of_tasks_with_their_own_signals_and_deadlines_is_planned_per_task():
    rng = np.random.default_rng(3)
    params = HeaterParams(w_cost=1.0)
    deadlines = np.array([4, 9, 12, 7])
    price = rng.uniform(0, 0.5, (4, 12)).astype(np.float32)
    tasks = Task(
        t0_c=np.array([20.0, 25, 15, 30]), target_c=np.array([35.0, 50, 45, 40]), deadline_steps=deadlines, price=price
    )
    ev = evaluate(Optimal(), params, tasks, with_optimum=False)
    for i in range(4):
        d = int(deadlines[i])
        expected = brute_force(params, float(tasks.t0_c[i]), float(tasks.target_c[i]), d, price[i], 0 * price[i])
        assert float(ev["episode_return"][i]) == pytest.approx(expected, abs=2e-5)


@pytest.mark.slow  # test budget: test_optimal.py's unpriced version is in the fast tier
def test_no_controller_beats_the_optimum_on_priced_tasks():
    rng = np.random.default_rng(5)
    params = HeaterParams(
        mass_kg=150.0, h_w_per_m2_k=2 / 1.5, power_on_w=3000.0, w_energy=0.0, w_cost=1.0, beta_per_c=0.1
    )
    n, d = 64, 240
    price = rng.uniform(0.1, 0.5, (n, d)).astype(np.float32)
    tasks = Task(
        t0_c=rng.uniform(15, 30, n), target_c=rng.uniform(45, 60, n), deadline_steps=np.full(n, d), price=price
    )
    opt = evaluate(Optimal(), params, tasks, with_optimum=False)
    for controller in (BangBang(), LatestStart(), ActionSequence(actions=rng.integers(0, 2, d))):
        ev = evaluate(controller, params, tasks, optimum=opt)
        assert np.all(ev["regret"] >= -1e-5), (type(controller).__name__, ev["regret"].min())


def test_a_flat_price_costs_its_price_per_kwh_and_plans_as_the_paper_does():
    params = HeaterParams(w_cost=0.5)
    paper = evaluate(Optimal(), HeaterParams(), Task(20.0, 60.0, 60), with_optimum=False)
    flat = evaluate(Optimal(), params, Task(20.0, 60.0, 60, price=0.3), with_optimum=False)
    assert int(flat["on_steps"]) == int(paper["on_steps"]) == 17
    assert float(flat["cost"]) == pytest.approx(17 * 0.2 * 0.3, rel=1e-6)  # 0.2 kWh per on-step
    assert float(flat["episode_return"]) == pytest.approx(
        float(paper["episode_return"]) - 0.5 * 17 * 0.2 * 0.3, abs=1e-5
    )


def test_plan_with_believed_params_plans_priced_tasks_with_its_own_tank():
    from jaxheat.controllers import PlanWith

    rng = np.random.default_rng(8)
    true, believed = HeaterParams(w_cost=1.0), HeaterParams(w_cost=1.0, mass_kg=55.0)
    price = rng.uniform(0, 0.5, (3, 10)).astype(np.float32)
    tasks = Task(t0_c=np.array([20.0, 25, 30]), target_c=np.array([40.0, 45, 50]), deadline_steps=10, price=price)
    exact = evaluate(PlanWith(Optimal(), true), true, tasks)
    np.testing.assert_allclose(exact["regret"], 0.0, atol=1e-6)  # believing the truth is the optimum
    off = evaluate(PlanWith(Optimal(), believed), true, tasks)
    assert np.all(off["regret"] >= -1e-6)

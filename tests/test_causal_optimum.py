"""The causal optimum (controllers.CausalOptimum): the optimum's DP in expectation over a draw model of the past."""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxheat import controllers
from jaxheat.controllers import causal, expected_step, temperature_dp
from jaxheat.controllers.temperature_dp import end_value, plan_steps, temperature_grid, temperature_plan
from jaxheat.episode.env import reset
from jaxheat.evaluation import evaluator
from jaxheat.scenarios import daily
from jaxheat.world.draw_model import MAX_STATE_BYTES, WEEK_BINS, SlotDrawModel, generator_days
from jaxheat.world.draws import vdi_week

DAY = 720
evaluate = partial(evaluator.evaluate, episode=daily.EPISODE, observation=daily.WEEKS_OBSERVATION)


def _days(days: int, n: int = 1):
    draws = np.stack([np.tile(vdi_week(region=1 + i, season="W"), 2)[: days * DAY] for i in range(n)])
    return daily.scenario_params(), daily.day_tasks(draws)


def _state(params, tasks):
    task = jax.tree.map(lambda x: None if x is None else x[0], tasks)
    state, _ = reset(jax.random.key(0), params, task, episode=daily.EPISODE)
    return state


def test_one_sure_outcome_on_the_true_draws_is_the_optimum():
    """With each step's true draw as its one outcome of probability 1, one plan over the whole
    day on the optimum's grid and end value, the followed plan is the optimum's, step for step."""
    params, tasks = _days(1)
    state = _state(params, tasks)
    grid_size, margin = 256, 0.05
    cost, draw, active = plan_steps(params, state, DAY)
    grid = temperature_grid(params, state, grid_size, daily.EPISODE)
    v_end = end_value(params, state, grid.temps, DAY, daily.EPISODE)
    outcomes, probs = draw[:, None], jnp.ones((DAY, 1))
    v_after = temperature_dp.expected_values(params, grid, cost, outcomes, probs, active, v_end, margin, daily.EPISODE)
    _, actions = temperature_dp.follow(
        params, grid, v_after, state.temp_c, cost, outcomes, probs, active, draw, margin, daily.EPISODE
    )
    optimum = temperature_plan(params, state, DAY, grid_size, margin, daily.EPISODE)
    np.testing.assert_array_equal(np.asarray(actions), np.asarray(optimum))
    assert 0 < int(np.sum(optimum)) < DAY  # it heats, and not always: the check is not of a trivial plan


def test_backing_up_only_the_first_step_of_each_half_hour_gives_the_same_values():
    """A half hour's draw at its first step: the cheap backup (the other steps with their one sure
    outcome) equals the full one over K outcomes."""
    params, tasks = _days(1)
    state = _state(params, tasks)
    model = SlotDrawModel()
    prior = model.prior_from_days(generator_days())
    grid = temperature_grid(params, state, 64, daily.EPISODE)
    steps = 4 * 15
    outcomes, probs = causal.step_distributions(model, model.init(jnp), 14, 4, 15, prior, spread=False)
    cost = jnp.linspace(0.005, 0.01, steps)
    active = jnp.ones(steps, bool)
    v_end = end_value(params, state, grid.temps, steps, daily.EPISODE)
    full = temperature_dp.expected_values(params, grid, cost, outcomes, probs, active, v_end, 0.05, daily.EPISODE, 4)
    cheap = temperature_dp.expected_values(
        params, grid, cost, outcomes, probs, active, v_end, 0.05, daily.EPISODE, 4, 15
    )
    np.testing.assert_allclose(np.asarray(cheap), np.asarray(full), rtol=1e-6, atol=1e-6)
    assert float(jnp.max(outcomes)) > 5.0  # the half hours do hold draws


def test_numpy_plans_the_values_jax_plans():
    """The home service's NumPy loop of the backward step gives the JAX scan's values."""
    params, tasks = _days(1)
    state = _state(params, tasks)
    model = SlotDrawModel()
    prior = model.prior_from_days(generator_days())
    grid = temperature_grid(params, state, 128, daily.EPISODE)
    steps = 6 * 15
    outcomes, probs = causal.step_distributions(model, model.init(jnp), 12, 6, 15, prior, spread=False)
    cost = jnp.full(steps, 0.0064)
    active = jnp.arange(steps) < steps - 7
    v_end = end_value(params, state, grid.temps, steps, daily.EPISODE)
    in_jax = temperature_dp.expected_values(params, grid, cost, outcomes, probs, active, v_end, 0.05, daily.EPISODE, 4)
    on = lambda x: np.asarray(x)  # noqa: E731
    in_numpy = expected_step.values_loop(
        params,
        float(grid.lo),
        float(grid.spacing),
        on(grid.temps),
        on(cost),
        on(outcomes),
        on(probs),
        on(active),
        on(grid.temps) < params.max_temp_c,
        on(v_end),
        0.05,
        pieces=4,
    )
    np.testing.assert_allclose(in_numpy, np.asarray(in_jax), rtol=2e-5, atol=2e-5)


def test_the_causal_optimum_never_acts_on_the_draws_to_come():
    """Changing the draws after step t changes no action before t; it does learn from the past."""
    params, tasks = _days(3)
    cut = DAY + 400
    changed = tasks.draw_l.copy()
    changed[:, cut:] = np.where(np.arange(changed.shape[1] - cut) % 9 == 0, 12.0, 0.0)
    both = tasks.replace(
        draw_l=np.concatenate([tasks.draw_l, changed]),
        **{name: np.concatenate([getattr(tasks, name)] * 2) for name in ("t0_c", "target_c", "deadline_steps")},
    )
    ev = evaluate(controllers.CausalOptimum(grid_size=64), params, both, trajectory=True, with_optimum=False)
    actions = np.asarray(ev.trajectory["action"])
    np.testing.assert_array_equal(actions[0, :cut], actions[1, :cut])
    assert not np.array_equal(actions[0, cut + 1 :], actions[1, cut + 1 :])  # it does see the draws, later


def test_the_causal_optimum_saves_against_its_comfort_matched_thermostat():
    """The weeks scenario's quality check, small: on 6 held-out households for two weeks, it
    serves fewer litres below 45 degC than the 60 degC thermostat and spends less net heat than
    the thermostat that serves no more."""
    from jaxheat.apps.reproduce.weeks_scenario import causal_optimum, score_weeks

    params, tasks = daily.scenario_params(), daily.held_out_households(6)
    named = {"thermostat": controllers.Thermostat(60.0, 5.0), "causal": causal_optimum()}
    rows, _ = score_weeks(named, params, tasks, with_optimum=False)
    row = {r["controller"]: r for r in rows}
    assert row["causal"]["cold_l_day"] < row["thermostat"]["cold_l_day"]
    assert row["causal"]["saving_vs_matched_pct"] > 1.0
    assert row["causal"]["knows"] == "history"


@pytest.mark.parametrize(
    "field, value",
    [
        ("grid_size", 8),
        ("horizon_steps", 0),
        ("replan_steps", 2000),
        ("comfort_margin_c", -1.0),
        ("comfort_scale", 0.0),
        ("model", "weekly"),
    ],
)
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"CausalOptimum.{field}"):
        controllers.CausalOptimum(**{field: value})


def test_a_plan_must_be_whole_half_hours_and_continuing():
    params, _ = _days(1)
    with pytest.raises(ValueError, match="whole half hours"):
        controllers.CausalOptimum(replan_steps=700).prepare(
            params, DAY, episode=daily.EPISODE, observation=daily.WEEKS_OBSERVATION
        )
    with pytest.raises(ValueError, match="continuing"):
        controllers.CausalOptimum().prepare(params, DAY, observation=daily.WEEKS_OBSERVATION)


@pytest.mark.parametrize(
    "field, value", [("weeks", 7), ("weeks", 0), ("decay", 0.0), ("outcomes", 0), ("neighbours", 30), ("top_l", 0.1)]
)
def test_bad_draw_models_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"SlotDrawModel.{field}"):
        SlotDrawModel(**{field: value})


def test_a_homes_draw_model_state_fits_in_8_kb():
    for weeks in range(1, 7):
        model = SlotDrawModel(weeks=weeks)
        state = model.init(np)
        assert sum(np.asarray(x).nbytes for x in state.values()) <= model.state_bytes() <= MAX_STATE_BYTES


@settings(max_examples=30, deadline=None)
@given(
    litres=st.lists(st.floats(0.0, 80.0, width=32), min_size=WEEK_BINS, max_size=3 * WEEK_BINS),
    slot_ahead=st.integers(0, 400),
    decay=st.floats(0.3, 1.0),
    neighbours=st.integers(0, 3),
)
def test_the_draw_model_is_a_distribution_of_the_past_alone(litres, slot_ahead, decay, neighbours):
    """Probabilities are >= 0 and sum to 1; the outcomes lie within what was seen and the prior;
    NumPy and JAX agree; and a half hour's distribution reads only the half hours already seen."""
    model = SlotDrawModel(decay=decay, neighbours=neighbours, outcomes=8)
    prior = model.prior_from_days(generator_days())
    state = model.init(np)
    for b, x in enumerate(litres):
        state = model.update(state, b, x, np)
    slot = len(litres) + slot_ahead
    outcomes, probs = model.distribution(state, slot, prior, np)
    assert np.all(probs >= 0) and abs(float(probs.sum()) - 1.0) < 1e-5
    top = max(max(litres), float(prior[0].max()))
    assert np.all(outcomes >= 0) and np.all(outcomes <= top + 1e-3)
    in_jax = model.distribution(jax.tree.map(jnp.asarray, state), slot, prior, jnp)
    np.testing.assert_allclose(np.asarray(in_jax[0]), outcomes, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(np.asarray(in_jax[1]), probs, rtol=1e-5, atol=1e-6)
    later = model.update(state, len(litres), 1234.0, np)  # a half hour not yet seen at `seen - 1` ...
    before = model.distribution(state, len(litres), prior, np)  # ... does not enter its own distribution
    np.testing.assert_array_equal(model.distribution(later, len(litres), prior, np)[1], before[1])


def test_a_home_that_starts_later_has_seen_nothing_before_its_start():
    """A model started at half hour 400 takes the half hours before it for unknown, not for 0 L."""
    model = SlotDrawModel()
    prior = model.prior_from_days(generator_days())
    late = model.init(np, 400)
    late = model.update(late, 400, 30.0, np)
    outcomes, probs = model.distribution(late, 448, prior, np)  # a day after its first half hour
    prior_only = model.distribution(model.init(np), 448, prior, np)
    assert not np.allclose(probs, prior_only[1])  # it saw half hour 400 ...
    samples, weights = model.samples(late, 448, np)
    assert float(weights.sum()) == pytest.approx(float(model.decay ** (1 / 7) * model.day_type_weight))  # ... only


def test_the_shipped_generator_days_are_the_generators():
    from jaxheat.world.draw_model import derive_generator_days

    np.testing.assert_array_equal(generator_days(), derive_generator_days())

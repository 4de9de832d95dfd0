"""The chance-node MCTS (controllers.ChanceMcts): Stochastic MuZero on the true plant, draws from the past."""

from __future__ import annotations

from functools import partial

import jax
import numpy as np
import pytest

from jaxheat import controllers
from jaxheat.controllers.chance_mcts import NOT_PREPARED
from jaxheat.episode.env import init_state
from jaxheat.evaluation import evaluator
from jaxheat.plants.base import one_node_params, plant_for
from jaxheat.scenarios import daily
from jaxheat.world.draws import vdi_week

DAY = 720
evaluate = partial(evaluator.evaluate, episode=daily.EPISODE, observation=daily.WEEKS_OBSERVATION)


def _days(days: int, n: int = 1):
    return daily.day_tasks(np.stack([np.tile(vdi_week(region=1 + i, season="W"), 2)[: days * DAY] for i in range(n)]))


def test_the_chance_mcts_never_acts_on_the_draws_to_come():
    """On the stratified tank: changing the draws after step t changes no action before t, and
    the draws it has seen change its later plans (the model learns from the past)."""
    tasks = _days(2)
    cut = 500
    changed = tasks.draw_l.copy()
    changed[:, cut:] = np.where(np.arange(changed.shape[1] - cut) % 7 == 0, 15.0, 0.0)
    planner = controllers.ChanceMcts(num_simulations=4, planner=controllers.CausalOptimum(grid_size=32))
    params = daily.stratified_params()
    # one episode each, with the same key: mctx gives each row of a batch its own key (and
    # the most visited action's ties are broken at random)
    actions = [
        np.asarray(
            evaluate(planner, params, t, jax.random.key(3), trajectory=True, with_optimum=False).trajectory["action"]
        )
        for t in (tasks, tasks.replace(draw_l=changed))
    ]
    np.testing.assert_array_equal(actions[0][:, :cut], actions[1][:, :cut])
    assert not np.array_equal(actions[0][:, cut + 1 :], actions[1][:, cut + 1 :])


def test_the_chance_mcts_runs_the_heat_pump_by_its_own_actions():
    """On the heat pump it acts 0 or 1 from the sensor's plant, and serves the day's draws."""
    params = daily.heat_pump_params()
    planner = controllers.ChanceMcts(num_simulations=4, planner=controllers.CausalOptimum(grid_size=32))
    ev = evaluate(planner, params, _days(1), jax.random.key(0), trajectory=True, with_optimum=False)
    actions = np.asarray(ev.trajectory["action"])
    assert set(np.unique(actions)) <= set(range(plant_for(params).num_actions))
    assert actions.sum() > 0
    assert np.isfinite(np.asarray(ev["episode_return"])).all()


@pytest.mark.parametrize("simulations", [0, -1, 2.5, True, 10**6])
def test_a_bad_budget_is_named(simulations):
    with pytest.raises(ValueError, match="ChanceMcts.num_simulations"):
        controllers.ChanceMcts(num_simulations=simulations)


def test_bad_leaf_params_and_planner_are_named():
    with pytest.raises(ValueError, match="ChanceMcts.leaf_params must be a one-node"):
        controllers.ChanceMcts(leaf_params=daily.stratified_params())
    with pytest.raises(ValueError, match="ChanceMcts.planner"):
        controllers.ChanceMcts(planner=controllers.Optimal())


def test_the_chance_mcts_searches_only_after_its_tables_are_made():
    params = daily.stratified_params()
    planner = controllers.ChanceMcts().prepare(params, DAY, episode=daily.EPISODE, observation=daily.WEEKS_OBSERVATION)
    state = init_state(_days(1), params, observation=daily.WEEKS_OBSERVATION)
    with pytest.raises(ValueError, match="prepare_episodes"):
        planner.act_batch(params, state, jax.random.split(jax.random.key(0), 1))
    assert "prepare_episodes" in NOT_PREPARED
    assert type(one_node_params(params)).__name__ == "HeaterParams"

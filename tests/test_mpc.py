"""The MPC baseline (controllers.ForecastMPC): the optimum's DP on a forecaster's draws, replanned."""

from __future__ import annotations

from functools import partial

import jax
import numpy as np
import pytest

from jaxheat import controllers, scenarios
from jaxheat.controllers import ForecastMPC, Optimal
from jaxheat.episode.information import FORECAST
from jaxheat.evaluation import evaluator
from jaxheat.scenarios import daily, home
from jaxheat.world.draws import vdi_week

DAY = 720
evaluate = partial(evaluator.evaluate, episode=home.EPISODE, observation=home.OBSERVATION)  # the home scenario's


def _home_days(days: int, n: int = 2, seed: int = 0):
    """``n`` home tanks on real VDI weeks cut to ``days`` days, each on a held-out fortnight of prices."""
    draws = np.stack([np.tile(vdi_week(region=1 + i, season="W"), 2)[: days * DAY] for i in range(n)])
    bank = home.price_bank(held_out=True)
    rows = np.arange(n) % len(bank)
    tasks = daily.day_tasks(draws).replace(
        price=bank.price[rows, : days * DAY + home.PRICE_FORECAST_STEPS],
        carbon=bank.carbon[rows, : days * DAY + home.PRICE_FORECAST_STEPS],
    )
    params = scenarios.make("home").params()
    return scenarios.tank_set("home").sample(jax.random.key(seed), n, params), tasks


def test_planning_the_whole_day_on_a_forecast_of_no_draws_is_the_optimum():
    """With nothing drawn and a forecaster that predicts nothing (prior 0), one plan over the
    whole day is the optimum's own DP: the same actions, step for step."""
    tanks, tasks = _home_days(1)
    tasks = tasks.replace(draw_l=np.zeros_like(tasks.draw_l))
    grid = 256
    mpc = ForecastMPC(horizon_steps=DAY, replan_steps=DAY, grid_size=grid, prior_l=(0.0,) * 48)
    ev_mpc = evaluate(mpc, tanks, tasks, trajectory=True, with_optimum=False)
    ev_opt = evaluate(Optimal(draw_grid_size=grid), tanks, tasks, trajectory=True, with_optimum=False)
    np.testing.assert_array_equal(ev_mpc.trajectory["action"], ev_opt.trajectory["action"])
    assert ev_mpc.metrics["on_steps"].min() > 0  # it does heat: the check is not of two idle tanks


def test_the_mpc_never_acts_on_the_draws_to_come():
    """Changing the draws after step t changes no action before t; it does read the past."""
    tanks, tasks = _home_days(2, n=1)
    cut = DAY + 300
    changed = tasks.draw_l.copy()
    changed[:, cut:] = np.random.default_rng(0).uniform(0, 20, (1, changed.shape[1] - cut)) * (
        np.arange(changed.shape[1] - cut) % 7 == 0
    )
    both = tasks.replace(
        draw_l=np.concatenate([tasks.draw_l, changed]),
        **{
            name: np.concatenate([getattr(tasks, name)] * 2)
            for name in ("t0_c", "target_c", "deadline_steps", "price", "carbon")
        },
    )
    tank = jax.tree.map(lambda x: np.concatenate([x, x]) if np.ndim(x) else x, tanks)
    mpc = ForecastMPC()  # the margin test's compiled rollout (the same shapes), on the median forecaster
    assert mpc.knows(home.OBSERVATION) is FORECAST
    actions = np.asarray(evaluate(mpc, tank, both, trajectory=True, with_optimum=False).trajectory["action"])
    assert np.array_equal(actions[0, : cut + 1], actions[1, : cut + 1])  # the draw at cut is seen after its step
    assert not np.array_equal(actions[0], actions[1])


def test_the_comfort_margin_trades_cost_for_cold_litres():
    """On two real days: planning just above t_min on the forecast costs less than the 60 C
    thermostat; the home scenario's margin serves fewer cold litres than that, and no more than the
    thermostat."""
    tanks, tasks = _home_days(2)
    thermostat = evaluate(controllers.Thermostat(60.0, 5.0), tanks, tasks, with_optimum=False).metrics
    tight = evaluate(ForecastMPC(comfort_margin_c=0.05), tanks, tasks, with_optimum=False).metrics
    margin = evaluate(ForecastMPC(comfort_margin_c=home.MPC_MARGIN_C), tanks, tasks, with_optimum=False).metrics
    assert tight["cost"].sum() < thermostat["cost"].sum()
    assert margin["cold_l"].sum() < tight["cold_l"].sum() and margin["cold_l"].sum() <= thermostat["cold_l"].sum()


@pytest.mark.parametrize(
    "fields, match",
    [
        (dict(replan_steps=0), "replan_steps must be an integer >= 1"),
        (dict(grid_size=8), "grid_size must be >= 16"),
        (dict(comfort_margin_c=-1.0), "comfort_margin_c must be in \\[0, 100\\) degC"),
        (dict(replan_steps=400, horizon_steps=360), "must be at most horizon_steps"),
        (dict(prior_l=(1.0,) * 47), "prior_l must be 48 litres"),
    ],
)
def test_bad_mpc_settings_are_refused_by_name(fields, match):
    with pytest.raises(ValueError, match=match):
        ForecastMPC(**fields)


def test_the_mpc_refuses_what_it_cannot_plan():
    tanks, tasks = _home_days(1, n=1)
    with pytest.raises(ValueError, match="whole half hours of ObservationSpec.draw_bin_steps = 15"):
        evaluate(ForecastMPC(replan_steps=20), tanks, tasks, with_optimum=False)
    with pytest.raises(ValueError, match="plans continuing days"):
        evaluator.evaluate(
            ForecastMPC(),
            scenarios.make("paper").params(),
            scenarios.make("paper").held_out_tasks(2),
            with_optimum=False,
        )
    with pytest.raises(ValueError, match="run it through jaxheat.evaluation.evaluator"):
        ForecastMPC().act(tanks, None, None)


def test_the_command_line_evaluates_the_mpc(capsys):
    from jaxheat.apps.cli import main

    assert (
        main(
            [
                "evaluate",
                "--scenario",
                "daily",
                "--controller",
                "mpc",
                "--comfort-margin",
                "10",
                "--n-tasks",
                "2",
                "--no-progress",
                "--no-optimum",
            ]
        )
        == 0
    )
    assert "cold_l" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="replan_steps \\(20\\)"):
        main(
            [
                "evaluate",
                "--scenario",
                "daily",
                "--controller",
                "mpc",
                "--replan-steps",
                "20",
                "--n-tasks",
                "2",
                "--no-progress",
                "--no-optimum",
            ]
        )

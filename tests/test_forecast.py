"""Draw forecasters from the history alone: what each predicts, causality, and their error measure."""

from functools import partial

import numpy as np
import pytest

from jaxheat import scenarios
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.scenarios import daily
from jaxheat.world.draws import DrawGenerator, vdi_week
from jaxheat.world.forecast import (
    BINS_PER_DAY,
    HistoricalMean,
    HistoricalQuantile,
    Persistence,
    bin_litres,
    forecast_errors,
    forecast_run,
    generator_prior,
)

FORECASTERS = [Persistence(), HistoricalMean(0.25), HistoricalQuantile(0.75)]


def _week(days=14):
    return bin_litres(np.tile(vdi_week(region=4, season="W"), days // 7), 15).reshape(days, BINS_PER_DAY)


def test_the_prior_is_the_generators_mean_day():
    prior = generator_prior()
    assert prior.shape == (48,) and prior.sum() == pytest.approx(126.0, rel=1e-5)  # 16 + 48 + 48 + 14 L
    assert prior[14:18].sum() > prior[2:6].sum()  # the morning peak
    assert generator_prior(DrawGenerator(scale=2.0)).sum() == pytest.approx(252.0, rel=1e-5)


def test_each_forecaster_predicts_what_it_says():
    week = _week(21)
    prior = generator_prior()
    ahead, day_ahead = forecast_run(Persistence(), week, 0, prior)
    np.testing.assert_allclose(day_ahead[0], prior)  # nothing seen yet
    np.testing.assert_allclose(day_ahead[5], week[4], rtol=1e-6)  # yesterday
    np.testing.assert_allclose(ahead[5 * 48 + 10, 0], week[4, 10], rtol=1e-6)
    _, mean = forecast_run(HistoricalMean(1.0), week, 0, prior)
    np.testing.assert_allclose(mean[14], week[7], rtol=1e-6)  # forgetting 1: a week ago
    _, mean = forecast_run(HistoricalMean(0.25), week, 0, prior)
    expected = 0.75 * (0.75 * prior + 0.25 * week[0]) + 0.25 * week[7]
    np.testing.assert_allclose(mean[14], expected, rtol=1e-5)
    _, quantile = forecast_run(HistoricalQuantile(0.75), week, 0, prior)
    assert np.all(quantile >= 0)


@pytest.mark.parametrize("forecaster", FORECASTERS, ids=lambda f: type(f).__name__)
def test_a_forecast_never_reads_the_draws_after_it_is_made(forecaster):
    week = _week(21)
    changed = week.copy()
    changed[9, 20:] *= 3.0  # day 9 from 10:00 on, and every day after
    changed[10:] += 5.0
    t = 9 * 48 + 20
    a, _ = forecast_run(forecaster, week, 0)
    b, _ = forecast_run(forecaster, changed, 0)
    np.testing.assert_array_equal(a[: t + 1], b[: t + 1])  # made before (or at the start of) the change
    assert not np.array_equal(a[t + 1 :], b[t + 1 :])  # and it does read them once they are the past


def test_the_errors_of_a_perfect_forecast_are_zero_and_the_day_ahead_hits():
    week = _week(14)
    ahead, day_ahead = forecast_run(HistoricalMean(1.0), week, 0)  # a week ago: the same week again
    errors = forecast_errors(week, ahead, day_ahead, skip_days=7)
    assert errors == {
        "mae_l": pytest.approx(0.0, abs=1e-5),
        "mae_next_l": pytest.approx(0.0, abs=1e-5),
        "big_hit_rate": 1.0,
    }
    prior_errors = forecast_errors(week, np.zeros_like(ahead), np.zeros_like(day_ahead), skip_days=7)
    assert prior_errors["mae_next_l"] == pytest.approx(week[7:].mean(), rel=1e-5)


def test_bad_forecaster_settings_are_refused():
    with pytest.raises(ValueError, match="forgetting must be in \\(0, 1\\]"):
        HistoricalMean(0.0)
    with pytest.raises(ValueError, match="quantile must be in \\(0, 1\\)"):
        HistoricalQuantile(1.0)
    with pytest.raises(ValueError, match="not whole bins of 15 steps"):
        bin_litres(np.zeros(100), 15)


def _daily_policy(information: str):
    import jax

    from jaxheat.controllers.ppo import PPOPolicy
    from jaxheat.episode.information import information as mode
    from jaxheat.policy.networks import init_network, make_network
    from train.config import PPOConfig

    config = PPOConfig(scenario="weeks", information=information, hidden=(16,))
    scenario = scenarios.make("weeks")
    params, observation = scenario.params(), scenario.observation.replace(information=mode(information))
    network = init_network(make_network(config, params, observation, scenario.episode), jax.random.key(3))
    return PPOPolicy.from_config(network, config, params, observation, scenario.episode), params


# test budget: "forecast" reads the forecaster, whose own causality and equality with the env's forecast are fast
@pytest.mark.parametrize("information", ["history", pytest.param("forecast", marks=pytest.mark.slow)])
def test_a_policy_on_the_past_alone_never_acts_on_the_draws_to_come(information):
    """Changing the draws after step t changes no action before t (an untrained network
    reads every input, so a leak would show)."""
    policy, params = _daily_policy(information)
    assert policy.knows(None).name == information
    days = vdi_week(region=4, season="W")[:720]
    cut = 400
    changed = days.copy()
    changed[cut:] = np.random.default_rng(0).uniform(0, 20, days.size - cut) * (np.arange(days.size - cut) % 7 == 0)
    tasks = daily.day_tasks(np.stack([days, changed]))
    specs = dict(episode=daily.EPISODE, observation=daily.WEEKS_OBSERVATION)
    ev = evaluate(policy, params, tasks, trajectory=True, with_optimum=False, **specs)
    actions = np.asarray(ev.trajectory["action"])
    assert np.array_equal(actions[0, : cut + 1], actions[1, : cut + 1])  # the draw at cut is seen after its step
    assert not np.array_equal(actions[0], actions[1])  # and the policy does read the draws it has seen
    oracle, oracle_params = _daily_policy("oracle")
    ev = evaluate(oracle, oracle_params, tasks, trajectory=True, with_optimum=False, **specs)
    assert not np.array_equal(ev.trajectory["action"][0, :cut], ev.trajectory["action"][1, :cut])  # it looks ahead


def test_the_forecast_information_is_the_forecasters_own_run():
    """Under "forecast" the observation's draws ahead at each half hour's start are what
    forecast_run predicts from the same history (the env keeps the forecaster's state)."""
    import jax

    import jaxheat
    from jaxheat.episode.information import FORECAST
    from jaxheat.episode.past import HISTORY_FORECASTER

    params = daily.scenario_params(dt_s=600.0)  # 10-minute steps: 3 to the half hour
    specs = dict(episode=daily.EPISODE, observation=daily.OBSERVATION.replace(draw_bin_steps=3, information=FORECAST))
    draws = np.tile(vdi_week(region=2, season="U"), 2).reshape(-1, 5).sum(1)
    state, obs = jaxheat.reset(jax.random.key(0), params, daily.day_tasks(draws[None]), **specs)
    step = jax.jit(partial(jaxheat.step, **specs))
    ahead, _ = forecast_run(HISTORY_FORECASTER, bin_litres(draws, 3).reshape(14, 48), 0, generator_prior(), 12)
    checked = 0
    for t in range(9 * 144):
        if t % 3 == 0 and (t // 3) % 7 == 0:
            np.testing.assert_allclose(np.asarray(obs)[0, 7:], ahead[t // 3], rtol=1e-5, atol=1e-5)
            checked += 1
        state, obs, *_ = step(params, state, 0)
    assert (
        checked > 50 and np.abs(ahead[7 * 48 : 8 * 48, 0] - generator_prior()).max() > 1.0
    )  # it learned: not the prior

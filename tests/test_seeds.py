"""Results over seeds (jaxheat.evaluation.seeds): the mean, a 95% percentile-bootstrap interval and the worst seed."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxheat.evaluation.seeds import summarize_seeds


@settings(max_examples=50, deadline=None)
@given(values=st.lists(st.floats(-100.0, 100.0), min_size=2, max_size=12), higher=st.booleans())
def test_the_interval_holds_the_mean_within_the_seeds_and_the_worst_is_a_seed(values, higher):
    s = summarize_seeds(values, higher_is_better=higher, resamples=2000)
    x = np.asarray(values)
    assert s.n == len(values) and s.mean == pytest.approx(x.mean())
    assert x.min() - 1e-9 <= s.low <= s.mean + 1e-9 <= s.high + 2e-9 <= x.max() + 3e-9
    assert s.worst == (x.min() if higher else x.max())
    assert summarize_seeds(values, higher, resamples=2000) == s  # the generator's seed is fixed


def test_five_seeds_give_the_interval_of_their_mean():
    s = summarize_seeds([1.0, 2.0, 3.0, 4.0, 10.0])
    assert (s.mean, s.worst) == (4.0, 1.0)
    assert 1.6 < s.low < 2.6 and 6.4 < s.high < 7.4  # the bootstrap means of five seeds
    assert "95% CI" in s.text() and "over 5 seeds" in s.text()


def test_one_seed_says_it_has_no_interval_and_bad_values_are_refused():
    s = summarize_seeds([2.5])
    assert (s.low, s.high, s.worst) == (2.5, 2.5, 2.5) and "one seed" in s.text()
    with pytest.raises(ValueError, match="one finite value per seed"):
        summarize_seeds([])
    with pytest.raises(ValueError, match="one finite value per seed"):
        summarize_seeds([1.0, float("nan")])
    with pytest.raises(ValueError, match="resamples"):
        summarize_seeds([1.0, 2.0], resamples=0)


def test_the_tariff_target_holds_the_worst_seed_to_2pct_and_below_cheapest_steps():
    """The tariff report's target reads the worst seed's regret, not the mean's."""
    from jaxheat.apps.reproduce.tariff_scenario import PPO, seed_target

    def rows(regrets, cheapest):
        named = {PPO: regrets[0], **{f"ppo seed {i}": r for i, r in enumerate(regrets[1:], 1)}}
        held = [
            dict(tariff="de-2018-held-out", objective="cost", controller=name, regret_pct=r)
            for name, r in {**named, "cheapest-steps": cheapest}.items()
        ]
        return held + [dict(tariff="two_rate_night", objective="cost", controller=PPO, regret_pct=9.0)], list(named)

    met = seed_target(*rows([1.5, 1.6, 1.7, 1.8, 1.9], 1.97))
    assert met["met"] and met["worst_pct"] == 1.9 and met["seeds"] == 5 and met["ci95_pct"][0] >= 1.5
    assert not seed_target(*rows([1.5, 1.6, 1.7, 1.8, 2.05], 2.5))["met"]  # the worst seed over 2%
    assert not seed_target(*rows([1.0, 1.1, 1.2, 1.3, 1.9], 1.8))["met"]  # the worst above cheapest-steps


def test_the_daily_target_is_the_mean_seed_and_no_seed_colder_than_the_thermostat():
    """The daily report's target reads the mean seed's saving, and every seed's cold litres."""
    from jaxheat.apps.reproduce.daily_scenario import targets

    def rows(savings, colds, thermostat_cold=8.0):
        seeds = {"ppo": 0, **{f"ppo seed {i}": i for i in range(1, len(savings))}}
        held = [
            dict(
                days="vdi-4655-real",
                controller=name,
                net_saving_vs_thermostat_pct=savings[i],
                cold_l=colds[i],
                regret_pct=5.0,
            )
            for name, i in seeds.items()
        ]
        held += [
            dict(
                days="vdi-4655-real",
                controller="thermostat",
                net_saving_vs_thermostat_pct=0.0,
                cold_l=thermostat_cold,
                regret_pct=200.0,
            ),
            dict(
                days="vdi-4655-real",
                controller="optimum",
                net_saving_vs_thermostat_pct=12.0,
                cold_l=0.0,
                regret_pct=0.0,
            ),
            dict(days="generated", controller="ppo", net_saving_vs_thermostat_pct=50.0, cold_l=99.0, regret_pct=1.0),
        ]
        return held, list(seeds)

    met = targets(*rows([9.0, 10.0, 11.0, 10.5, 10.0], [1.0, 2.0, 3.0, 0.0, 7.9]))
    assert met["met"] and met["seeds"] == 5 and met["worst_saving_pct"] == 9.0 and met["cold_l"] == 7.9
    assert met["ci95_pct"][0] <= met["saving_pct"] <= met["ci95_pct"][1] and met["ceiling_pct"] == 12.0
    assert not targets(*rows([9.0, 10.0, 11.0, 10.5, 10.0], [1.0, 2.0, 3.0, 0.0, 8.1]))["met"]  # one seed colder
    assert not targets(*rows([9.0, 9.5, 11.0, 10.5, 9.0], [1.0, 2.0, 3.0, 0.0, 1.0]))["met"]  # the mean below 10%
    one = targets(*rows([10.0], [0.0]))
    assert one["met"] and one["seeds"] == 1 and "one seed" in one["text"]


def test_a_report_without_a_run_of_seeds_scores_the_one_policy_under_its_first_name():
    from jaxheat.apps.reproduce import seed_policies

    ppo = object()
    assert seed_policies(None, None, ppo, None) == {"ppo": ppo}
    assert seed_policies(None, None, ppo, None, first="policy") == {"policy": ppo}

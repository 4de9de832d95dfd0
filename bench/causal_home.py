"""The home scenario's causal optimum: its comfort weight, chosen on training pairs.

CausalOptimum plans with w_comfort and w_cold_l times ``comfort_scale``. This scores the
scales on training (tank, household, fortnight) pairs (training households, training
fortnights of 2018 prices, tanks drawn with a training key: never the held-out ones), and
the same pairs on the two-rate night tariff, and prints each one's mean return (the
scenario's reward, EUR), cost, cold litres and its cost saving against its comfort-matched
thermostat beside the 60 degC thermostat's. The home report uses the scale that is cheapest,
the mean cost over both tariffs, among those that serve no more cold litres than the 60 degC
thermostat on either (jaxheat.scenarios.home.CAUSAL_COMFORT_SCALE): a home's question is what
it pays at the comfort it has now.

    python bench/causal_home.py [--pairs 32] [--scales 1,3,10]
"""

import argparse
import time

import jax
import numpy as np

from jaxheat import controllers, scenarios
from jaxheat.apps.reproduce.weeks_scenario import score_weeks
from jaxheat.scenarios import daily, home
from jaxheat.world.signals import two_rate_night

THERMOSTAT = "thermostat 60 C"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=32)
    parser.add_argument("--scales", default="1,3,10,30,100")
    args = parser.parse_args()
    scenario = scenarios.make("home")
    params = scenario.params()
    tasks = home.training_distribution().sample(jax.random.key(1), (args.pairs,))
    tanks = scenarios.tank_set("home").sample(jax.random.key(2), args.pairs, params)
    steps = daily.WEEKS * daily.WEEK_STEPS
    price = np.broadcast_to(two_rate_night(steps, start_hour=0), (args.pairs, steps)).astype(np.float32)
    tariffs = {"day-ahead": tasks, home.TWO_RATE: tasks.replace(price=price, carbon=np.zeros_like(price))}
    rows = {THERMOSTAT: controllers.Thermostat(60.0, 5.0)}
    rows |= {
        f"causal x{s}": controllers.CausalOptimum(model=daily.CAUSAL_MODEL, comfort_scale=float(s))
        for s in args.scales.split(",")
    }
    print(f"{args.pairs} training pairs, the home scenario's reward (EUR, comfort at its weights)")
    print(f"{'tariff':10s} {'controller':18s} {'return':>8s} {'EUR/day':>8s} {'cold L/day':>10s} {'vs matched':>10s}")
    costs, comfortable = {}, {}
    for tariff, pairs in tariffs.items():
        start = time.time()
        table, results = score_weeks(
            rows, tanks, pairs, with_optimum=False, measure="cost", episode=home.EPISODE, observation=home.OBSERVATION
        )
        for row in table:
            m = results[row["controller"]]
            print(
                f"{tariff:10s} {row['controller']:18s} {np.mean(m['episode_return']):8.2f} "
                f"{row['cost_eur_day']:8.3f} {row['cold_l_day']:10.2f} {row['saving_vs_matched_pct']:9.2f}%",
                flush=True,
            )
        bar = next(r["cold_l_day"] for r in table if r["controller"] == THERMOSTAT)
        for row in table:
            costs.setdefault(row["controller"], []).append(row["cost_eur_day"])
            comfortable[row["controller"]] = comfortable.get(row["controller"], True) and row["cold_l_day"] <= bar
        print(f"  ({time.time() - start:.0f} s)")
    allowed = [name for name in costs if name != THERMOSTAT and comfortable[name]]
    if allowed:
        best = min(allowed, key=lambda name: np.mean(costs[name]))
        print(
            f"cheapest at no more cold litres than the 60 degC thermostat on both tariffs: {best} "
            f"({np.mean(costs[best]):.3f} EUR/day, the mean over the tariffs)"
        )
    else:
        print("no scale serves as few cold litres as the 60 degC thermostat on both tariffs")


if __name__ == "__main__":
    main()

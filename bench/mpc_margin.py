"""The home scenario's MPC baseline: its comfort margin, chosen on training pairs.

ForecastMPC plans on a forecaster's point forecast of the draws, so it rides t_min_c as
closely as the forecast allows, and an unforecast draw is then served cold. Its one
tuning knob is the comfort margin it plans above t_min_c. This scores the margins on
training (tank, household, fortnight) pairs (training households, training fortnights,
tanks drawn with a training key: never the held-out ones) and prints each one's mean
return, cost and cold litres. The home report uses the best (jaxheat.scenarios.home.MPC_MARGIN_C).

    python bench/mpc_margin.py [--pairs 32]
"""

import argparse
import time

import jax
import numpy as np

from jaxheat import controllers, scenarios
from jaxheat.episode.past import HISTORY_FORECASTER
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.scenarios import home
from jaxheat.world.forecast import HistoricalMean

DAYS = 14


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=32)
    parser.add_argument("--margins", default="8,12,16,20,24,28,32")
    parser.add_argument("--forecasters", default="median")
    args = parser.parse_args()
    scenario = scenarios.make("home")
    params, home_specs = scenario.params(), scenario.specs
    tasks = home.training_distribution().sample(jax.random.key(1), (args.pairs,))
    tanks = scenarios.tank_set("home").sample(jax.random.key(2), args.pairs, params)
    rows = {"thermostat 60 C": controllers.Thermostat(60.0, 5.0)}
    forecasters = {"median": HISTORY_FORECASTER, "mean": HistoricalMean(0.25)}
    rows |= {
        f"mpc {f} +{m} K": controllers.ForecastMPC(comfort_margin_c=float(m), forecaster=forecasters[f])
        for f in args.forecasters.split(",")
        for m in args.margins.split(",")
    }
    print(f"{args.pairs} training pairs, the home scenario's reward (EUR, comfort at its weights)")
    print(f"{'controller':18s} {'return':>8s} {'EUR/day':>8s} {'cold L/day':>10s} {'s':>5s}")
    for name, controller in rows.items():
        start = time.time()
        m = evaluate(controller, tanks, tasks, jax.random.key(0), with_optimum=False, **home_specs).metrics
        print(
            f"{name:18s} {np.mean(m['episode_return']):8.2f} {np.mean(m['cost']) / DAYS:8.3f} "
            f"{np.mean(m['cold_l']) / DAYS:10.2f} {time.time() - start:5.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main()

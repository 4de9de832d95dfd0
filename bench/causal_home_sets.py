"""The home report's controllers that need no training, the causal optimum among them, on its sets.

    python bench/causal_home_sets.py [--pairs 150]

The rows of ``jaxheat reproduce --scenario home`` without its PPO: on the held-out pairs on
2018 day-ahead prices and on the two-rate night tariff, each controller's cost against its
comfort-matched thermostat, and the price of information (the oracle optimum's saving less
the causal optimum's).
"""

from __future__ import annotations

import argparse
import time

from jaxheat import scenarios
from jaxheat.apps.reproduce import home_scenario as report
from jaxheat.apps.reproduce.weeks_scenario import information_lines, score_weeks
from jaxheat.scenarios import home
from train import PPOConfig
from train.loop import held_out_tanks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pairs", type=int, default=None, help="held-out pairs (default all 150)")
    args = parser.parse_args()
    params = scenarios.make("home").params()
    config = PPOConfig(scenario="home")
    rows = []
    for name, tasks in report.evaluation_sets(args.pairs).items():
        t = time.time()
        tanks = held_out_tanks(config, params, int(tasks.t0_c.shape[0]))
        set_rows, _ = score_weeks(
            report.heuristics(),
            tanks,
            tasks,
            measure="cost",
            baseline=report.MPC,
            episode=home.EPISODE,
            observation=home.OBSERVATION,
        )
        print(f"{name} ({time.time() - t:.0f} s):")
        for r in set_rows:
            print(
                f"  {r['controller']:24s} {r['knows']:9s} {r['cost_eur_day']:6.3f} EUR/day  cold {r['cold_l_day']:5.2f} "
                f"L/day  matched {str(r['matched_setpoint_c']):>14s}  saving vs matched {r['saving_vs_matched_pct']:6.2f}%"
                f"  vs 60 C {r['saving_vs_thermostat_pct']}%  regret vs causal {r.get('regret_vs_causal_pct', '')}%",
                flush=True,
            )
        rows += [{"set": name, **r} for r in set_rows]
    for line in information_lines(rows, [], set_key="set"):
        print(line)


if __name__ == "__main__":
    main()

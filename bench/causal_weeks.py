"""The weeks report's controllers that need no training, with the causal optimum, on its sets.

    python bench/causal_weeks.py [--households 150]

The rows of ``jaxheat reproduce --scenario weeks`` without its PPO stages: on the held-out
households and the VDI weeks (two weeks each: the 60 degC thermostat, just-in-time on the
forecaster, the causal optimum and the oracle optimum) and on the same households for four
weeks, scored on weeks 3-4 (the causal ones). Prints each set's rows and the price of
information (the oracle optimum's saving against its comfort-matched thermostat less the
causal optimum's).
"""

from __future__ import annotations

import argparse
import time

from jaxheat.apps.reproduce import weeks_scenario as weeks
from jaxheat.scenarios import daily


def show(days: str, rows: list[dict], seconds: float) -> None:
    print(f"{days} ({seconds:.0f} s):")
    for r in rows:
        print(
            f"  {r['controller']:26s} {r['knows']:9s} net {r['net_heat_kwh_day']:6.3f} kWh/day  cold "
            f"{r['cold_l_day']:6.2f} L/day  matched {str(r['matched_setpoint_c']):>5s}  saving vs matched "
            f"{r['saving_vs_matched_pct']:6.2f}%  vs 60 C {r['saving_vs_thermostat_pct']}%"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--households", type=int, default=None, help="held-out households (default all 150)")
    args = parser.parse_args()
    params = daily.scenario_params()
    named = weeks.heuristics()
    rows = []
    for days, tasks in weeks.evaluation_sets(args.households).items():
        t = time.time()
        set_rows, _ = weeks.score_weeks(named, params, tasks)
        show(days, set_rows, time.time() - t)
        rows += [{"days": days, **r} for r in set_rows]
    t = time.time()
    long_tasks = daily.held_out_households(args.households, daily.LONG_WEEKS)
    set_rows, _ = weeks.later_weeks({k: c for k, c in named.items() if weeks._causal(c)}, params, long_tasks)
    show(weeks.LONG_SET, set_rows, time.time() - t)
    rows += [{"days": weeks.LONG_SET, **r} for r in set_rows]
    for line in weeks.information_lines(rows, []):
        print(line)


if __name__ == "__main__":
    main()

"""One policy for any home: identified tank, day-ahead prices, the past draws (issue 23).

    python bench/home.py [--runs-dir runs] [--tanks 200]

First measures what the home tanks are told: identify's relative errors of the loss factor
and the heat rise on ``--tanks`` home tanks (jaxheat.scenarios.home.identification_errors: a draw-free
day of thermostat log each, the ambient measured), against the standard deviation the
scenario draws (jaxheat.scenarios.home.IDENTIFICATION_ERROR). Then runs ``jaxheat reproduce --scenario
home`` (jaxheat.apps.reproduce.home_scenario): PPO trained once on generated households, home
tanks and 2018 training fortnights (or reused from ``--runs-dir``), then every controller on
150 held-out (tank, household, fortnight) pairs and on the same households at the two-rate
tariff, against its comfort-matched thermostat, with the target: PPO's cost at least 10% below
it and no more litres below 45 degC than the 60 degC thermostat. Prints the report's README.
"""

import argparse
import sys
import time

from common import report

from jaxheat.scenarios import home


def run() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs-dir", default="runs")
    parser.add_argument("--out", default="results/home")
    parser.add_argument("--tanks", type=int, default=200)
    args = parser.parse_args()
    start = time.time()
    errors = home.identification_errors(args.tanks)
    print(
        f"identify on {args.tanks} home tanks (a draw-free day each, ambient measured), relative error: loss factor "
        f"mean {100 * errors[:, 0].mean():+.2f}%, sd {100 * errors[:, 0].std():.2f}%; heat rise mean "
        f"{100 * errors[:, 1].mean():+.2f}%, sd {100 * errors[:, 1].std():.2f}%; the scenario draws sd "
        f"{100 * home.IDENTIFICATION_ERROR:.1f}% ({time.time() - start:.0f} s)"
    )
    return report("home", args.runs_dir, args.out)


if __name__ == "__main__":
    sys.exit(run())

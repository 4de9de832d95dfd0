"""Choose the causal optimum's draw model and comfort weight on *training* households.

    python bench/causal_settings.py [--households 16] [SETTING ...]

Each SETTING is ``name=value,...`` over ``controllers.CausalOptimum`` fields and
``SlotDrawModel`` fields (``comfort_scale=3.0,decay=0.7``). Every one runs 4 weeks of the
first training households of the weeks scenario, scored on weeks 3-4 (the 4-week run less
its first 2 weeks, exact for a causal controller) against the comfort-matched thermostat.
The chosen values are ``jaxheat.scenarios.daily.CAUSAL_MODEL`` and ``CAUSAL_COMFORT_SCALE``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

from jaxheat import controllers
from jaxheat.apps.reproduce.weeks_scenario import later_weeks
from jaxheat.scenarios import daily
from jaxheat.world.draw_model import SlotDrawModel

DEFAULT = (
    "comfort_scale=1.0",
    "comfort_scale=3.0",
    "comfort_scale=10.0",
    "comfort_scale=3.0,day_type_weight=0.3,decay=0.7",
)


def parse(setting: str) -> controllers.CausalOptimum:
    model_fields = {f.name for f in dataclasses.fields(SlotDrawModel)}
    values = {k: float(v) if "." in v else int(v) for k, v in (item.split("=") for item in setting.split(",") if item)}
    model = SlotDrawModel(**{k: v for k, v in values.items() if k in model_fields})
    return controllers.CausalOptimum(model=model, **{k: v for k, v in values.items() if k not in model_fields})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--households", type=int, default=16)
    parser.add_argument("settings", nargs="*", default=DEFAULT)
    args = parser.parse_args()
    params = daily.scenario_params()
    tasks = daily.day_tasks(daily._household_weeks(daily.LONG_WEEKS)[: args.households])
    named = {setting: parse(setting) for setting in args.settings}
    t = time.time()
    rows, _ = later_weeks(named, params, tasks, skip_weeks=2)
    print(f"{args.households} training households, weeks 3-4 ({time.time() - t:.0f} s):")
    for row in rows:
        print(
            f"  {row['controller']:50s} saving vs matched {row['saving_vs_matched_pct']:6.2f}%  "
            f"{row['cold_l_day']:6.2f} L/day below 45 C  matched at {row['matched_setpoint_c']}"
        )


if __name__ == "__main__":
    main()

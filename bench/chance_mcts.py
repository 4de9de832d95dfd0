"""The chance-node MCTS on the plants without a closed form, under the past draws only.

    python bench/chance_mcts.py [--households 16] [--weeks 2] [--simulations 16]

On ``--households`` held-out households of the weeks scenario (its draws, its history
observation, each run ``--weeks`` weeks from a Monday midnight) on the daily scenario's
12-node stratified tank and on its heat pump (``daily-stratified``, ``daily-heat-pump``),
this scores

* the 60 degC thermostat;
* the causal optimum planned on the identified one-node tank (identified from the plant's
  thermostat log, as the plant report does) through ``PlanWith``: its plan follows the
  model's temperature, so on the plant it runs open loop;
* :class:`jaxheat.controllers.ChanceMcts`: mctx's Stochastic MuZero search on the true plant,
  the draws as chance from the same draw model, its leaves valued by the same one-node DP;
* the causal optimum on the identified one-node tank itself (the world its plan believes
  in): the saving it expects, against which the plant's rows show what the mismatch costs.

Each is held against its own comfort-matched thermostat on the same plant and households
(``saving_vs_matched_pct``: net heat on the stratified tank, metered electricity on the heat
pump). Prints a table per plant and the seconds each controller took.
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from jaxheat import controllers
from jaxheat.apps.reproduce.plant_scenario import one_node_model
from jaxheat.evaluation.comfort import thermostat_frontier
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.scenarios import daily

PLANTS = {
    "daily-stratified": (daily.stratified_params, "net_heat_wh"),
    "daily-heat-pump": (daily.heat_pump_params, "elec_wh"),
}


def rows_for(name: str, households: int, weeks: int, simulations: int) -> list[dict]:
    make_params, measure = PLANTS[name]
    params = make_params()
    tasks = daily.held_out_households(households, weeks)
    specs = dict(episode=daily.EPISODE, observation=daily.WEEKS_OBSERVATION)
    identified, _ = one_node_model(params, daily.EPISODE)
    named = {
        "thermostat 60 C": controllers.Thermostat(60.0, 5.0),
        "causal optimum (one-node, open loop)": controllers.PlanWith(controllers.CausalOptimum(), identified),
        f"chance MCTS ({simulations} simulations)": controllers.ChanceMcts(
            num_simulations=simulations, leaf_params=identified
        ),
    }
    worlds = {label: (params, controller) for label, controller in named.items()}
    worlds["causal optimum on the one-node tank itself"] = (identified, controllers.CausalOptimum())
    frontiers = {
        id(p): thermostat_frontier(p, tasks, key=jax.random.key(0), episode=daily.EPISODE) for p in (params, identified)
    }
    days = 7 * weeks
    rows = []
    for label, (world, controller) in worlds.items():
        t = time.time()
        ev = evaluate(controller, world, tasks, jax.random.key(0), with_optimum=False, **specs)
        seconds = time.time() - t
        used = float(np.mean(ev[measure]))
        cold = float(np.mean(ev["cold_l"]))
        match = frontiers[id(world)].match(cold)
        matched = float(np.mean(match.evaluation[measure]))
        rows.append(
            dict(
                plant=name,
                controller=label,
                kwh_day=round(used / 1000 / days, 3),
                cold_l_day=round(cold / days, 2),
                matched_setpoint_c=match.setpoint_c if match.matched else None,
                saving_vs_matched_pct=round(100 * (1 - used / matched), 2),
                seconds=round(seconds, 1),
            )
        )
        print_row(rows[-1], measure)
    return rows


def print_row(r: dict, measure: str) -> None:
    what = "net heat" if measure == "net_heat_wh" else "metered"
    print(
        f"  {r['plant']:17s} {r['controller']:44s} {what} {r['kwh_day']:6.3f} kWh/day  cold {r['cold_l_day']:5.2f} "
        f"L/day  matched {str(r['matched_setpoint_c']):>5s}  saving vs matched {r['saving_vs_matched_pct']:6.2f}%  "
        f"({r['seconds']:.0f} s)",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--households", type=int, default=16)
    parser.add_argument("--weeks", type=int, default=2)
    parser.add_argument("--simulations", type=int, default=16)
    parser.add_argument("--plants", nargs="*", default=list(PLANTS), choices=list(PLANTS))
    args = parser.parse_args()
    print(
        f"{args.households} held-out households x {args.weeks} weeks, history information "
        f"(python bench/chance_mcts.py --households {args.households} --weeks {args.weeks} "
        f"--simulations {args.simulations})"
    )
    for name in args.plants:
        t = time.time()
        rows_for(name, args.households, args.weeks, args.simulations)
        print(f"  {name}: {time.time() - t:.0f} s in all")


if __name__ == "__main__":
    main()

"""``jaxheat reproduce --scenario home``: one policy for any home, knowing what a home knows.

The scenario is :mod:`jaxheat.scenarios.home`: a home tank per (household, fortnight) pair, its
constants told as ``jaxheat identify`` finds them, 2018 day-ahead prices 12 hours ahead,
two weeks of a household with only the past draws in the observation, and the reward in
EUR. PPO (features ``home``) is trained once; every controller then runs through the one
evaluator on held-out pairs it never trained on, each on a held-out home tank:

* ``households``: 150 held-out households, each on a held-out fortnight of 2018 prices;
* ``two-rate``: the same households on the two-rate night tariff (a tariff it never saw).

Each row says what the controller knew of the draws (``knows``). The saving is of the cost
(EUR), against the comfort-matched thermostat (:mod:`jaxheat.evaluation.comfort`: the lowest 0.5 degC
setpoint that serves no more litres below 45 degC), with the 60 degC thermostat beside it;
the regret is against the optimum that knew the draws (the oracle), and against the MPC
baseline (:class:`jaxheat.controllers.ForecastMPC`): the same optimum planning 12 hours on
the forecaster's draws, replanned hourly, with the comfort margin chosen on training pairs
(:data:`jaxheat.scenarios.home.MPC_MARGIN_C`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from jaxheat import controllers, scenarios
from jaxheat.apps.reproduce.report import stage
from jaxheat.apps.reproduce.weeks_scenario import (
    CAUSAL,
    DISTILLED,
    LEARNERS,
    OPTIMUM,
    PPO_ROWS,
    LearnerTargets,
    information_lines,
    learner_policies,
    score_weeks,
    target_text,
    targets,
    write_seed_table,
)
from jaxheat.controllers.base import knowledge_text
from jaxheat.core.io import atomic_write_text, write_table
from jaxheat.episode.information import FORECAST
from jaxheat.scenarios import daily, home
from train.loop import held_out_tanks

TARGET_PCT = 10.0  # the cost below the comfort-matched thermostat's, on held-out pairs
COLUMNS = (
    "set",
    "controller",
    "knows",
    "tasks",
    "cost_eur_day",
    "net_heat_kwh_day",
    "heat_kwh_day",
    "cold_l_day",
    "matched_setpoint_c",
    "saving_vs_matched_pct",
    "saving_vs_thermostat_pct",
    "regret_pct",
    "regret_vs_baseline_pct",
    "regret_vs_causal_pct",
)  # the baseline: the MPC
MPC = "mpc (forecast, hourly)"


def evaluation_sets(n: int | None = None) -> dict:
    """The held-out pairs on 2018 prices (``households``, 150 unless ``n``) and on the two-rate tariff."""
    tasks = home.held_out_tasks(n)
    return {"households": tasks, home.TWO_RATE: home.two_rate_tasks(int(np.size(tasks.t0_c)))}


def heuristics() -> dict:
    """The 60 degC thermostat, just-in-time and the MPC on the forecaster's draws, the causal
    optimum (the past draws, :data:`jaxheat.scenarios.home.CAUSAL_COMFORT_SCALE`) and the
    optimum (known draws)."""
    return {
        "thermostat": controllers.Thermostat(60.0, 5.0),
        "just-in-time (forecast)": controllers.Informed(controllers.JustInTime(), FORECAST),
        MPC: controllers.ForecastMPC(comfort_margin_c=home.MPC_MARGIN_C),
        CAUSAL: controllers.CausalOptimum(**home.SCENARIO.causal),
        OPTIMUM: controllers.Optimal(),
    }


# Issue 38: each learner's mean saving within 2 points of the causal optimum's on day-ahead
# prices and within 3 on the two-rate tariff; the worst seed within one point more (the weeks' rule).
CAUSAL_GAPS = {"households": (2.0, 3.0), home.TWO_RATE: (3.0, 4.0)}


def set_targets() -> dict:
    """Each set's :class:`LearnerTargets`: the mean seed >= 10% below its comfort-matched
    thermostat's cost (no floor on the worst), and the gaps to the causal optimum (:data:`CAUSAL_GAPS`)."""
    return {
        name: LearnerTargets(mean_pct=TARGET_PCT, worst_pct=None, gap_mean_points=mean, gap_worst_points=worst)
        for name, (mean, worst) in CAUSAL_GAPS.items()
    }


def run_home(args, ppo, ppo_note: str, built: dict | None = None) -> int:
    """The scenario's stages after PPO: the learners, both held-out sets, the table and a README."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.time()
    config = built["--ppo-steps"]
    params = scenarios.make(config.scenario).params()
    t = stage(2, 6, "the learners: every PPO seed, and the PPO network distilled from the causal optimum")
    policies, seeds_of, notes = learner_policies(args, built, ppo)
    print(f"      done ({time.time() - t:.1f} s)")
    named = {**heuristics(), **policies}
    rows = []
    sets = evaluation_sets(args.held_out)
    for number, (name, tasks) in enumerate(sets.items(), start=3):
        n = int(np.size(tasks.t0_c))
        t = stage(
            number,
            6,
            f"{name}: {n} held-out (tank, household, fortnight) pairs, every controller and its comfort match",
        )
        tanks = held_out_tanks(config, params, n)
        set_rows, _ = score_weeks(
            named,
            tanks,
            tasks,
            args.seed,
            measure="cost",
            baseline=MPC,
            episode=home.EPISODE,
            observation=home.OBSERVATION,
        )
        rows += [{"set": name, **r} for r in set_rows]
        print(f"      done ({time.time() - t:.1f} s)")
    stage(5, 6, "the targets")
    goals = set_targets()
    goal = {learner: targets(rows, names, set_key="set", goals=goals) for learner, names in seeds_of.items()}
    for learner, per_set in goal.items():
        for name, g in per_set.items():
            print(f"      {name}: {learner} below its comfort-matched thermostat's cost, {target_text(g)}")
    for line in information_lines(rows, seeds_of[LEARNERS[0]], set_key="set"):
        print(f"      {line}")
    stage(6, 6, f"table and README -> {out}")
    write_table(out / "table.csv", rows, COLUMNS)
    write_table(out / "table.md", rows, COLUMNS)
    atomic_write_text(out / "targets.json", json.dumps(goal, indent=2) + "\n")
    write_seed_table(out / "ppo_seeds.csv", rows, [name for names in seeds_of.values() for name in names], "set")
    write_readme(out, rows, goal, [ppo_note] + notes, time.time() - start, seeds_of[LEARNERS[0]])
    print(f"wrote {out}/ in {time.time() - start:.1f} s")
    return 0


def write_readme(out: Path, rows: list[dict], goal: dict, notes: list[str], wall_s: float, seeds=()) -> None:
    lines = [
        "# Home: one policy for any home tank, tariff and household",
        "",
        f"Made by `jaxheat reproduce --scenario home` in {wall_s:.0f} s after training ({'; '.join(notes)}).",
        "",
        "Held-out pairs of a household's two weeks and a home tank (80-300 L, 1-4 W/K, 1.5-4.5 kW, its constants "
        f"told with identify's error of {100 * home.IDENTIFICATION_ERROR:.1f}%), tempered draws, from 55 °C on a "
        "Monday midnight; `households`: on held-out fortnights of 2018 day-ahead prices, `two-rate`: on the "
        "two-rate night tariff. `knows`: what the controller knew of the draws (prices are known a day ahead). "
        "The saving is of the cost, against the comfort-matched thermostat (the lowest 0.5 °C setpoint serving "
        "no more litres below 45 °C), matched per controller and set; the 60 °C thermostat beside it. The regret "
        "is against the optimum that knew the draws, and against the MPC: the same optimum planning 12 h on the "
        "forecaster's draws, replanned hourly, acting between replans on the plan's values from the sensor, "
        f"planning {home.MPC_MARGIN_C:g} K above 45 °C (the margin chosen on training pairs, "
        "`python bench/mpc_margin.py`). Each regret is a share of that reference's mean |return| (negative: "
        "better than it).",
        "",
        f"The causal optimum plans on a draw model of the home's own past ({daily.CAUSAL_MODEL}), with the comfort "
        f"weights times {home.CAUSAL_COMFORT_SCALE:g} (chosen on training pairs: `python bench/causal_home.py`), "
        f"prices known to the end of each plan's day. `{PPO_ROWS} seed i`: PPO on the `home` features; "
        f"`{DISTILLED} seed i`: the same network distilled from the causal optimum by DAgger (`train.distill`), "
        "trained on drawn home tanks.",
        "",
        *[f"- {line}" for line in information_lines(rows, list(seeds), set_key="set")],
        "",
        "| set | controller | knows | EUR/day | net kWh/day | L/day below 45 °C | matched at °C | saving vs "
        "matched | saving vs 60 °C | regret | regret vs MPC | regret vs causal |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['set']} | {r['controller']} | {knowledge_text(r['knows'])} | "
            f"{r['cost_eur_day']:.3f} | {r['net_heat_kwh_day']:.3f} | {r['cold_l_day']:.2f} | "
            f"{r['matched_setpoint_c']} | {r['saving_vs_matched_pct']:.1f}% | {r['saving_vs_thermostat_pct']}% | "
            f"{r['regret_pct']:.1f}% | {r['regret_vs_baseline_pct']:.1f}% | "
            f"{r.get('regret_vs_causal_pct', float('nan')):.1f}% |"
        )
    gaps = "; ".join(f"{name}: {mean:g} and {worst:g} points" for name, (mean, worst) in CAUSAL_GAPS.items())
    lines += [
        "",
        f"Targets of each learner, over its seeds (per seed: `ppo_seeds.csv`): the mean at least {TARGET_PCT:g}% "
        "below the comfort-matched thermostat's cost; the mean and the worst seed within so many points of the "
        f"causal optimum's saving ({gaps}); both with no seed serving more litres below 45 °C than the 60 °C "
        "thermostat.",
        "",
    ]
    for learner, sets in goal.items():
        lines += [f"- {name}, {learner}: {target_text(g)}" for name, g in sets.items()]
    atomic_write_text(out / "README.md", "\n".join(lines) + "\n")

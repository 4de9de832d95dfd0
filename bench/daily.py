"""A day in a real home: the cost of draws in the step, the optimum with known draws, and the targets.

    python bench/daily.py [--days 1000] [--skip-ppo]

1. Step throughput: 4,096 home tanks stepped for a day under the thermostat, as a deadline
   task (no draws) and as a continuing day with real draws, in one run (the ratio is what
   draws, comfort and legionella add to a step).
2. The optimum with known draws (the temperature-grid DP): ``--days`` real VDI 4655 days
   (cycled), timed in one evaluate call after a warm-up; its grid against one 4x finer on
   32 of them.
3. The targets (jaxheat.scenarios.daily): PPO trained with the scenario's recipe, 5 seeds
   together (through train.loop.Trainer; each seed's last network), then every controller on
   the 150 held-out real days: PPO's net energy against the thermostat (>= 10% less; the mean
   over seeds, its 95% interval and the worst seed), with no seed serving more litres below
   45 degC, and its regret against the optimum, whose own saving is the ceiling.
"""

import argparse
import time

import jax
import numpy as np
from common import train_seeds_timed

import jaxheat
from jaxheat import controllers
from jaxheat.apps.reproduce.daily_scenario import TARGET_SAVING_PCT, baselines, rows_of, targets
from jaxheat.apps.reproduce.tariff_scenario import score
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.scenarios import daily
from train import PPOConfig

SEEDS = 5  # a learned result is a distribution


def step_throughput(n: int = 4096) -> None:
    params = daily.scenario_params()
    real = daily.held_out_tasks(n)
    plain = jaxheat.Task(real.t0_c, real.target_c, real.deadline_steps)
    thermostat = controllers.Thermostat()
    timings = {}
    for name, p, tasks, episode in (
        ("deadline task, no draws", jaxheat.home_tank(), plain, jaxheat.DEADLINE),
        ("continuing day, real draws", params, real, daily.EPISODE),
    ):
        evaluate(thermostat, p, tasks, with_optimum=False, episode=episode)  # compile
        start = time.time()
        evaluate(thermostat, p, tasks, with_optimum=False, episode=episode)
        timings[name] = time.time() - start
    print(f"## Step throughput: {n:,} home tanks for a day ({daily.DAY_STEPS} steps) under the thermostat\n")
    for name, wall in timings.items():
        print(f"- {name}: {wall:.2f} s, {n * daily.DAY_STEPS / wall / 1e6:.1f} M steps/s")
    a, b = timings.values()
    print(f"- ratio: a day with draws takes {b / a:.2f}x the deadline task's time\n")


def optimum_speed(days: int) -> None:
    params = daily.scenario_params()
    tasks = daily.held_out_tasks(days)
    day = dict(episode=daily.EPISODE)
    evaluate(controllers.Optimal(), params, jax.tree.map(lambda x: x[:16], tasks), with_optimum=False, **day)
    start = time.time()
    ev = evaluate(controllers.Optimal(), params, tasks, with_optimum=False, **day)
    wall = time.time() - start
    print(f"## The optimum with known draws: {days:,} real days of {daily.DAY_STEPS} steps\n")
    print(
        f"- wall time: {wall:.1f} s ({1e3 * wall / days:.1f} ms per day), grid of "
        f"{controllers.Optimal().draw_grid_size:,} temperatures"
    )
    sub = jax.tree.map(lambda x: x[:32], tasks)
    base = ev["episode_return"][:32]
    fine = evaluate(controllers.Optimal(draw_grid_size=4 * 4096), params, sub, with_optimum=False, **day)[
        "episode_return"
    ]
    gain = (fine - base) / np.abs(fine)
    print(
        f"- accuracy on 32 of them: a grid 4x finer finds plans better by at most {100 * gain.max():.3f}% of |R*| "
        f"(mean {100 * gain.mean():.4f}%; negative: the default grid's plan is better)\n"
    )


def scenario(skip_ppo: bool) -> None:
    params = daily.scenario_params()
    named = {**baselines(), "just-in-time": controllers.JustInTime(), "optimum": controllers.Optimal()}
    seeds = []
    if not skip_ppo:
        config = PPOConfig(scenario="daily", num_seeds=SEEDS)  # its recipe (jaxheat.scenarios), 5 seeds
        policies, seconds = train_seeds_timed(config, params)
        seeds = [f"ppo seed {i}" for i in range(SEEDS)]
        named.update(zip(seeds, policies))
        print(
            f"## Daily scenario: PPO trained {config.env_steps:,} steps on generated draw days, {SEEDS} seeds "
            f"together in {seconds:.0f} s\n"
        )
    specs = dict(episode=daily.EPISODE, observation=daily.OBSERVATION)
    rows = rows_of(score(named, params, daily.held_out_tasks(), 0, **specs), "vdi-4655-real")
    print(
        "| controller | net heat kWh/day | heat kWh/day | litres below 45 °C | degree-litres | served hot | "
        "regret / mean abs(R*) | net saving vs thermostat |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['controller']} | {r['net_heat_kwh']:.3f} | {r['heat_kwh']:.3f} | {r['cold_l']:.2f} | "
            f"{r['deficit_cl']:.2f} | {r['served_hot_pct']:.2f}% | {r['regret_pct']:.1f}% | "
            f"{r['net_saving_vs_thermostat_pct']:.1f}% |"
        )
    if seeds:
        goal = targets(rows, seeds)
        print(
            f"\nPPO target (net energy >= {TARGET_SAVING_PCT:g}% below the thermostat, the mean over seeds, no seed "
            f"serving more litres below 45 °C, on the 150 held-out real days): {'met' if goal['met'] else 'NOT met'} "
            f"({goal['text']}; {goal['cold_l']:.2f} L at worst against {goal['thermostat_cold_l']:.2f} L); the "
            f"optimum's ceiling {goal['ceiling_pct']:.1f}%."
        )


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--days", type=int, default=1000)
    parser.add_argument("--skip-ppo", action="store_true")
    args = parser.parse_args()
    step_throughput()
    optimum_speed(args.days)
    scenario(args.skip_ppo)


if __name__ == "__main__":
    main()

"""Cost and carbon: the exact optimum on priced days, and every controller on real price nights.

    python bench/tariff.py [--tasks 1000] [--runs-dir runs/bench] [--skip-report]

1. The optimum with time-varying costs: 1,000 tasks of a day (D = 720 steps of 120 s) on
   the home tank, each with its own real 24-hour window of 2018 prices (every day of the
   year from 07:00, cycled), timed in one evaluate call after a warm-up of the same shape,
   with the process's peak memory and the evaluator's memory plan.
2. Its accuracy: the default grid against one 8x finer on 32 of those tasks (the gain of
   the finer grid's plan, as a share of |R*|).
3. The tariff scenario (jaxheat.scenarios.tariff): `jaxheat reproduce --scenario tariff`, its
   PPO recipe (5 seeds of 4M steps, trained together, in ``--runs-dir``, or reused from it),
   then every controller on the 73 held-out nights against the optimum, with the savings
   against bang-bang and latest-start in cost and carbon; its table, its seeds and its README.
"""

import argparse
import csv
import resource
import time
from pathlib import Path

import jax
import numpy as np
from common import report

import jaxheat
from jaxheat import controllers
from jaxheat.evaluation.evaluator import evaluate, memory_plan
from jaxheat.scenarios import tariff
from jaxheat.world.signals import load_de_2018, windows

DAY = 720


def day_tasks(n: int):
    data = load_de_2018()
    starts = 7 + 24 * (np.arange(n) % 364)  # every day from 07:00, cycled
    rng = np.random.default_rng(0)
    return jaxheat.Task(
        t0_c=rng.uniform(25, 45, n).astype(np.float32),
        target_c=rng.uniform(55, 60, n).astype(np.float32),
        deadline_steps=np.full(n, DAY, np.int32),
        price=windows(data.price, starts, DAY) + tariff.RETAIL_ADDER_EUR_PER_KWH,
        carbon=windows(data.carbon, starts, DAY),
    )


def optimum_speed(n: int) -> None:
    params = tariff.scenario_params()
    tasks = day_tasks(n)
    plan = memory_plan(controllers.Optimal(), n, DAY, with_optimum=False, signals=True)
    evaluate(controllers.Optimal(), params, jax.tree.map(lambda x: x[: plan.chunk_size], tasks), with_optimum=False)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    start = time.time()
    ev = evaluate(controllers.Optimal(), params, tasks, with_optimum=False)
    wall = time.time() - start
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    print(f"## The optimum with time-varying costs: {n:,} tasks of D = {DAY} steps (a day), each with its own prices\n")
    print(
        f"- wall time: {wall:.1f} s ({1e3 * wall / n:.1f} ms per task); target < 60 s: "
        f"{'met' if wall < 60 else 'NOT met'}"
    )
    print(
        f"- peak memory of the process: {rss:.2f} GB (before this call: {rss_before:.2f} GB); the evaluator's plan: "
        f"{plan.peak_bytes / 1e9:.2f} GB, chunks of {plan.chunk_size:,} episodes, "
        f"{controllers.Optimal().signal_batch} tasks planned at once"
    )
    print(
        f"- mean optimal return {ev['episode_return'].mean():.4f}, on target {ev['on_target'].mean():.3f}, "
        f"mean cost {ev['cost'].mean():.3f} EUR\n"
    )
    sub = jax.tree.map(lambda x: x[:32], tasks)
    base = evaluate(controllers.Optimal(), params, sub, with_optimum=False)["episode_return"]
    fine = evaluate(controllers.Optimal(signal_grid_size=8 * 8192, signal_batch=2), params, sub, with_optimum=False)[
        "episode_return"
    ]
    gain = (fine - base) / np.abs(fine)
    print(
        f"- accuracy on 32 of them: a grid 8x finer (65,536 points) finds plans better by at most "
        f"{100 * gain.max():.4f}% of |R*| (mean {100 * gain.mean():.5f}%; negative: the default grid's plan is better)\n"
    )


def scenario(runs_dir: str) -> int:
    out = Path("results/bench-tariff")
    code = report("tariff", runs_dir, str(out))
    if code:
        return code
    rows = list(csv.DictReader((out / "table.csv").open()))
    print("\nThe held-out nights (`table.csv`), cost objective:\n")
    print(
        "| controller | regret / mean abs(R*) | cost EUR | carbon g | saving vs bang-bang (cost, carbon) | "
        "saving vs latest-start (cost, carbon) | on target |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        if (r["tariff"], r["objective"]) != ("de-2018-held-out", "cost"):
            continue
        print(
            f"| {r['controller']} | {float(r['regret_pct']):.2f}% | {float(r['cost_eur']):.4f} | "
            f"{float(r['carbon_g']):.0f} | {r['cost_saving_vs_bang_bang_pct']}%, {r['carbon_saving_vs_bang_bang_pct']}% "
            f"| {r['cost_saving_vs_latest_start_pct']}%, {r['carbon_saving_vs_latest_start_pct']}% | {r['on_target']} |"
        )
    print(f"\n`targets.json`: {(out / 'targets.json').read_text()}")
    return 0


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", type=int, default=1000)
    parser.add_argument("--runs-dir", default="runs/bench", help="where the report's PPO is trained (and reused)")
    parser.add_argument("--skip-report", action="store_true", help="sections 1-2 only")
    args = parser.parse_args()
    optimum_speed(args.tasks)
    return 0 if args.skip_report else scenario(args.runs_dir)


if __name__ == "__main__":
    raise SystemExit(main())

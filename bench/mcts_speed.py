"""MCTS speed and quality: mctx planner vs the plain-Python UCB1 reference, side by side.

Replanning every step for T0 = 20, target 60, D = 60 (optimum: 17 on-steps), batch of 15.

    python bench/mcts_speed.py [--budgets 16,64,256,1024]
"""

import argparse
import time

import jax
import mctx
import numpy as np

import jaxheat
from jaxheat.controllers import mcts
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
from jaxheat.controllers.ucb_mcts import UcbMcts
from jaxheat.evaluation.evaluator import evaluate


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--budgets", default="16,64,256,1024")
    parser.add_argument("--batch", type=int, default=15)
    parser.add_argument("--leaves", default="zero,rollout,random")
    parser.add_argument(
        "--compare-backup",
        default="256,1024",
        help="budgets at which to time mctx's own vmapped backup against jaxheat's batched one",
    )
    parser.add_argument(
        "--no-study",
        dest="study",
        action="store_false",
        help="skip the quality study on the paper's points and random tasks",
    )
    args = parser.parse_args()
    params = jaxheat.HeaterParams()
    tasks = jaxheat.Task(20.0, 60.0, np.full(args.batch, 60))
    print(f"batch {args.batch}, D = 60 (60 decisions per episode)")
    print("| planner | leaf | simulations | ms per decision (batch) | simulations/s | on-steps | regret |")
    print("|---|---|---:|---:|---:|---:|---:|")
    ucb_sims = 2000
    start = time.perf_counter()
    ev = evaluate(UcbMcts(num_simulations=ucb_sims), params, jaxheat.Task(20.0, 60.0, 60))
    s = time.perf_counter() - start
    print(
        f"| UCB1, plain Python | random | {ucb_sims} | {s / 60 * 1000:.1f} (batch 1) | {ucb_sims * 60 / s:.3g} | "
        f"{int(ev['on_steps'])} | {float(ev['regret']):.4f} |"
    )
    states = jaxheat.init_state(jaxheat.Task(np.full(args.batch, 20.0, np.float32), 60.0, 60))
    for sims in (int(b) for b in args.compare_backup.split(",") if b):
        planner = MctsPlanner.create(MctsConfig(num_simulations=sims, leaf="zero")).prepare(params, 60)
        root, recurrent_fn, key = planner.problem(params, states, jax.random.key(1))
        searches = {  # one search (a single decision for the batch), mctx's own against ours, same inputs
            "mctx.gumbel_muzero_policy (vmapped backup)": jax.jit(
                lambda k: mctx.gumbel_muzero_policy(params, k, root, recurrent_fn, sims, gumbel_scale=0.0).action
            ),
            "jaxheat gumbel_policy (batched backup)": jax.jit(
                lambda k: mcts.gumbel_policy(params, k, root, recurrent_fn, sims, gumbel_scale=0.0).action
            ),
        }
        times = {}
        for name, search in searches.items():
            jax.block_until_ready(search(key))  # compile
            start = time.perf_counter()
            for _ in range(5):
                jax.block_until_ready(search(key))
            times[name] = (time.perf_counter() - start) / 5
            print(f"| {name} | zero | {sims} | {times[name] * 1000:.1f} | {sims * args.batch / times[name]:.3g} | | |")
        mine, theirs = (
            times["jaxheat gumbel_policy (batched backup)"],
            times["mctx.gumbel_muzero_policy (vmapped backup)"],
        )
        print(f"| (batched backup speed-up at {sims}) | | | {theirs / mine:.2f}x | | | |")
    for leaf in args.leaves.split(","):
        for sims in (int(b) for b in args.budgets.split(",")):
            planner = MctsPlanner.create(MctsConfig(num_simulations=sims, leaf=leaf))
            evaluate(planner, params, tasks, with_optimum=False)  # compile
            start = time.perf_counter()
            ev = evaluate(planner, params, tasks, jax.random.key(1))
            s = time.perf_counter() - start
            print(
                f"| mctx gumbel | {leaf} | {sims} | {s / 60 * 1000:.1f} | {sims * 60 * args.batch / s:.3g} | "
                f"{int(np.median(ev['on_steps']))} | {float(ev['regret'].mean()):.4f} |",
                flush=True,
            )
            if sims == 1024 and leaf == "rollout" and args.batch == 15:
                rate = sims * 60 * args.batch / s
                print(
                    f"| issue 4 target: >= 2.5e5 simulations/s at 1,024 and batch 15: {rate:.3g} "
                    f"({'met' if rate >= 2.5e5 else 'not met'}) | | | | | | |"
                )
    for sims in (256, 1024):
        search_memory(params, args.batch, sims)
    if args.study:
        study(params, (16, 64, 256), ("rollout", "random", "zero"))


def study(params, budgets, leaves):
    """Gap to the optimum on the paper's 15 sweep points and on 50 random tasks."""
    from jaxheat.evaluation.sweeps import paper_points

    points, _ = paper_points()
    random_tasks = jaxheat.TaskDistribution().sample(jax.random.key(7), (50,))
    print("\nstudy: the paper's 15 sweep points and 50 random training-distribution tasks")
    print(
        "| leaf | simulations | 15 points: mean regret | on-steps minus optimum | on target | "
        "random: mean regret | on target | ms per decision (batch 15) |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for leaf in leaves:
        for sims in budgets:
            planner = MctsPlanner.create(MctsConfig(num_simulations=sims, leaf=leaf))
            evaluate(planner, params, points)  # compile
            start = time.perf_counter()
            ev = evaluate(planner, params, points, jax.random.key(2))
            per_decision = (time.perf_counter() - start) / int(np.max(points.deadline_steps)) * 1000
            extra = ev["on_steps"] - np.round(ev["optimal_heat_wh"] / float(params.step_heat_wh)).astype(int)
            rand = evaluate(planner, params, random_tasks, jax.random.key(3))
            print(
                f"| {leaf} | {sims} | {ev['regret'].mean():.4f} | {int(extra.min()):+d}..{int(extra.max()):+d} | {int(ev['on_target'].sum())}/15 | "
                f"{rand['regret'].mean():.4f} | {int(rand['on_target'].sum())}/50 | {per_decision:.1f} |",
                flush=True,
            )


def search_memory(params, batch: int, sims: int) -> None:
    """XLA's own account of one search call's buffers (arguments, outputs, temporaries)."""
    planner = MctsPlanner.create(MctsConfig(num_simulations=sims, leaf="rollout")).prepare(params, 60)
    states = jaxheat.init_state(jaxheat.Task(np.full(batch, 20.0, np.float32), 60.0, 60))
    compiled = jax.jit(lambda s, k: planner.search(params, s, k)).lower(states, jax.random.key(0)).compile()
    mem = compiled.memory_analysis()
    total = mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes
    print(
        f"\nsearch memory, batch {batch}, {sims} simulations, rollout leaf: {total / 2**20:.2f} MiB "
        f"(temporaries {mem.temp_size_in_bytes / 2**20:.2f} MiB, outputs incl. the tree {mem.output_size_in_bytes / 2**20:.2f} MiB)"
    )


if __name__ == "__main__":
    main()

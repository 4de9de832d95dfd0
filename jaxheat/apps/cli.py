"""The ``jaxheat`` command line: simulate, evaluate, train, export, reproduce."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import numpy as np

from jaxheat import __version__
from jaxheat.apps import registry
from jaxheat.apps.reproduce import add_reproduce_parser
from jaxheat.evaluate import evaluate
from jaxheat.io import write_table
from jaxheat.params import Task, TaskDistribution, params_from_overrides, validate_task
from train.cli import add_export_parser, add_train_parser

CONTROLLERS = tuple(registry.CONTROLLERS)


def parse_params(items: list[str] | None):
    """``--param NAME=VALUE`` items -> validated HeaterParams; bad ones exit with ``error:``."""
    try:
        return params_from_overrides(items or [])
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None


def build_controller(args):
    """The controller the command line names, from the registry; bad options exit with their error."""
    options = {dest: getattr(args, dest, None) for dest in registry.OPTIONS}
    options["seed"] = args.seed
    try:
        return registry.build(args.controller, options)
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None


def _add_controller_args(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--controller", choices=CONTROLLERS, default=default,
                   help="; ".join(registry.describe(name) for name in CONTROLLERS))
    for option in registry.OPTIONS.values():
        p.add_argument(option.flag, type=option.type, default=option.default, choices=option.choices, help=option.help)
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="override a HeaterParams field (repeatable)")
    p.add_argument("--seed", type=int, default=0, help="random seed")


def cmd_simulate(args) -> int:
    params = parse_params(args.param)
    task = Task(args.t0, args.target, args.deadline)
    try:
        validate_task(task)
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None
    controller = build_controller(args)
    ev = evaluate(controller, params, task, jax.random.key(args.seed), trajectory=True)
    traj, m = ev.trajectory, ev.metrics
    print(f"{'step':>4} {'steps_left':>10} {'temp_c':>8} {'action':>6} {'reward':>9}")
    for t in range(int(args.deadline)):
        print(f"{t:>4} {args.deadline - t:>10} {traj['temp_c'][t]:>8.3f} {int(traj['action'][t]):>6} {traj['reward'][t]:>9.5f}")
    print(f"{args.deadline:>4} {0:>10} {traj['temp_c'][args.deadline]:>8.3f}")
    print()
    print(f"controller      {args.controller}")
    print(f"on_steps        {int(m['on_steps'])}")
    print(f"heat_wh         {float(m['heat_wh']):.1f}   (delivered, eta*P*dt)")
    print(f"elec_wh         {float(m['elec_wh']):.1f}   (metered)")
    print(f"final_temp_c    {float(m['final_temp_c']):.3f}  (target {args.target})")
    print(f"return          {float(m['episode_return']):.5f}")
    print(f"on_target       {bool(m['on_target'])}")
    if "regret" in m:
        print(f"regret          {float(m['regret']):.5f}   (optimum: {float(m['optimal_heat_wh']):.0f} Wh)")
    return 0


def cmd_evaluate(args) -> int:
    if args.n_tasks < 1:
        raise SystemExit(f"error: --n-tasks must be >= 1, got {args.n_tasks}")
    if args.out and Path(args.out).suffix not in (".csv", ".json"):
        raise SystemExit(f"error: --out must end in .csv or .json, got {args.out}")
    params = parse_params(args.param)
    tasks = TaskDistribution().sample(jax.random.key(args.seed), (args.n_tasks,))
    controller = build_controller(args)
    ev = evaluate(controller, params, tasks, jax.random.key(args.seed + 1))
    summary = ev.summary()
    print(f"controller {args.controller} on {args.n_tasks} tasks (seed {args.seed}) drawn from T0 10-30 C, target 40-80 C, D 30-90")
    print(f"{'metric':<16} {'mean':>10} {'median':>10} {'p95':>10}")
    for name in ("heat_wh", "elec_wh", "on_steps", "episode_return", "regret", "excess_heat_wh"):
        print(f"{name:<16} {summary[name + '_mean']:>10.4g} {summary[name + '_median']:>10.4g} {summary[name + '_p95']:>10.4g}")
    print(f"on_target rate   {summary['on_target_rate']:.3f}")
    if args.out:
        if Path(args.out).suffix == ".json":
            write_table(Path(args.out), [summary])
        else:
            n = args.n_tasks
            rows = [dict(t0_c=float(tasks.t0_c[i]), target_c=float(tasks.target_c[i]),
                         deadline_steps=int(tasks.deadline_steps[i]),
                         **{k: np.asarray(v).reshape(n)[i].item() for k, v in ev.metrics.items()}) for i in range(n)]
            write_table(Path(args.out), rows)
        print(f"wrote {args.out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="jaxheat", description=__doc__)
    parser.add_argument("--version", action="version", version=f"jaxheat {__version__}")
    sub = parser.add_subparsers(dest="command")

    p = sub.add_parser("simulate", help="run one episode and print its trajectory and totals")
    _add_controller_args(p, "bang-bang")
    p.add_argument("--t0", type=float, default=20.0, help="start temperature, degC")
    p.add_argument("--target", type=float, default=60.0, help="target temperature, degC")
    p.add_argument("--deadline", type=int, default=60, help="deadline, steps of dt_s")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("evaluate", help="evaluate a controller on random tasks, with the gap to the optimum")
    _add_controller_args(p, "bang-bang")
    p.add_argument("--n-tasks", type=int, default=1000)
    p.add_argument("--out", help="write per-task metrics (.csv) or the summary (.json)")
    p.set_defaults(func=cmd_evaluate)

    add_train_parser(sub)
    add_export_parser(sub)
    add_reproduce_parser(sub)

    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())

"""The ``jaxheat`` command line: simulate, evaluate, train, export, reproduce."""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import sys
from pathlib import Path

import numpy as np

CONTROLLERS = ("bang-bang", "optimal", "always-on", "always-off", "actions", "mcts", "ucb-mcts", "ppo")


def parse_params(items: list[str] | None):
    """``["mass_kg=80", "ambient_c=15"]`` -> validated HeaterParams."""
    from jaxheat.params import HeaterParams, validate_params

    fields = {f.name for f in dataclasses.fields(HeaterParams)}
    values = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or name not in fields:
            raise SystemExit(f"error: --param expects NAME=VALUE with NAME one of {sorted(fields)}, got {item!r}")
        try:
            values[name] = float(value)
        except ValueError:
            raise SystemExit(f"error: --param {name} needs a number, got {value!r}") from None
    params = HeaterParams(**values)
    try:
        validate_params(params)
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None
    return params


def build_controller(args):
    """A controller object from the command-line choice; bad options exit with their error."""
    try:
        return _build_controller(args)
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None


def _build_controller(args):
    from jaxheat import controllers

    name = args.controller
    if name == "bang-bang":
        return controllers.BangBang(band_c=getattr(args, "band", None))
    if name == "optimal":
        return controllers.Optimal()
    if name in ("always-on", "always-off"):
        return controllers.Constant(int(name == "always-on"))
    if name == "actions":
        if not getattr(args, "actions", None):
            raise SystemExit("error: --controller actions needs --actions, e.g. --actions 000111")
        try:
            return controllers.ActionSequence.from_string(args.actions)
        except ValueError as err:
            raise SystemExit(f"error: {err}") from None
    if name == "mcts":
        from jaxheat.controllers.mcts import MctsConfig, MctsPlanner

        value_fn = None
        if args.leaf == "value":
            value_fn = _load_policy(args).critic()
        config = MctsConfig(num_simulations=args.simulations, policy=args.mcts_policy, leaf=args.leaf,
                            num_rollouts=args.rollouts, max_depth=args.max_depth)
        return MctsPlanner.create(config, value_fn=value_fn)
    if name == "ucb-mcts":
        from jaxheat.controllers.ucb_mcts import UcbMcts

        return UcbMcts(num_simulations=args.simulations, seed=args.seed)
    if name == "ppo":
        return _load_policy(args)
    raise SystemExit(f"error: unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")


def _load_policy(args):
    if not getattr(args, "checkpoint", None):
        raise SystemExit("error: this controller needs --checkpoint (a run folder from `jaxheat train` or a checkpoint file)")
    from train.checkpoint import CheckpointError, load_policy

    try:
        return load_policy(args.checkpoint)
    except CheckpointError as err:
        raise SystemExit(f"error: {err}") from None


def run_controller(controller, params, tasks, seed: int, trajectory: bool = False):
    """Evaluate any controller (JAX ones batched, the Python UCB1 one episode by episode)."""
    import jax

    from jaxheat.evaluate import evaluate

    if hasattr(controller, "evaluate"):  # the plain-Python reference planner
        return controller.evaluate(params, tasks, trajectory=trajectory)
    return evaluate(controller, params, tasks, jax.random.key(seed), trajectory=trajectory)


def _add_controller_args(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--controller", choices=CONTROLLERS, default=default)
    p.add_argument("--actions", help="for --controller actions: a 0/1 string, one per step")
    p.add_argument("--band", type=float, default=None, help="bang-bang dead band in degC (default: params.band_c)")
    p.add_argument("--checkpoint", help="PPO run folder or checkpoint file (ppo, mcts --leaf value)")
    p.add_argument("--simulations", type=int, default=256, help="MCTS simulations per decision")
    p.add_argument("--mcts-policy", choices=("gumbel", "muzero"), default="gumbel")
    p.add_argument("--leaf", choices=("random", "rollout", "value", "zero"), default="rollout",
                   help="MCTS leaf evaluator")
    p.add_argument("--rollouts", type=int, default=4, help="random rollouts per leaf (--leaf random)")
    p.add_argument("--max-depth", type=int, default=None, help="MCTS max search depth")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="override a HeaterParams field (repeatable)")
    p.add_argument("--seed", type=int, default=0)


def cmd_simulate(args) -> int:
    from jaxheat.params import Task, validate_task

    params = parse_params(args.param)
    task = Task(args.t0, args.target, args.deadline)
    try:
        validate_task(task)
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None
    controller = build_controller(args)
    ev = run_controller(controller, params, task, args.seed, trajectory=True)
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


def write_table(path: Path, rows: list[dict]) -> None:
    """Atomically write rows as CSV or JSON (by suffix)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    if path.suffix == ".json":
        tmp.write_text(json.dumps(rows, indent=1))
    elif path.suffix == ".csv":
        with tmp.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    else:
        raise SystemExit(f"error: --out must end in .csv or .json, got {path}")
    os.replace(tmp, path)


def cmd_evaluate(args) -> int:
    import jax

    from jaxheat.params import TaskDistribution

    if args.n_tasks < 1:
        raise SystemExit(f"error: --n-tasks must be >= 1, got {args.n_tasks}")
    if args.out and Path(args.out).suffix not in (".csv", ".json"):
        raise SystemExit(f"error: --out must end in .csv or .json, got {args.out}")
    params = parse_params(args.param)
    tasks = TaskDistribution().sample(jax.random.key(args.seed), (args.n_tasks,))
    controller = build_controller(args)
    ev = run_controller(controller, params, tasks, args.seed + 1)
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
    from jaxheat import __version__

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

    from train.cli import add_train_parser, add_export_parser
    add_train_parser(sub)
    add_export_parser(sub)

    from jaxheat.reproduce import add_reproduce_parser
    add_reproduce_parser(sub)

    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())

"""``jaxheat reproduce``: the paper's table and figures in one command (``make demo``).

The pipeline: train (or load) PPO, run every controller through the one evaluator on the
paper's 15 sweep points and its trajectory, then write the table, the figures and the
report (``tables``, ``figures``, ``report``).
"""

from __future__ import annotations

import time
from pathlib import Path

import jax

from jaxheat import controllers
from jaxheat.apps.reproduce.figures import figures, heatmaps
from jaxheat.apps.reproduce.report import write_summary
from jaxheat.apps.reproduce.tables import table_rows, write_tables
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
from jaxheat.controllers.ucb_mcts import UcbMcts
from jaxheat.evaluate import evaluate
from jaxheat.params import HeaterParams
from jaxheat.sweeps import TRAJECTORY, paper_points
from train.checkpoint import CheckpointError, load_policy, read
from train.config import PPOConfig
from train.loop import train_run


def add_reproduce_parser(sub, formatter_class=None) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper's table and figures into results/",
                       description="Reproduce the paper's table and figures: train (or reuse) PPO, run every "
                                   "controller through the one evaluator, write the table, figures and a report.",
                       **({"formatter_class": formatter_class} if formatter_class else {}))
    p.add_argument("--out", default="results", help="output folder")
    p.add_argument("--checkpoint", help="use this trained PPO run instead of training one")
    p.add_argument("--runs-dir", default="runs", help="where the PPO run is trained (and reused)")
    p.add_argument("--ppo-steps", type=int, default=None, help="PPO env steps (default: the PPOConfig default)")
    p.add_argument("--ucb-simulations", type=int, default=1000,
                   help="simulations per decision of the paper's UCB1 MCTS (the paper used 25000)")
    p.add_argument("--mcts-simulations", type=int, default=256, help="simulations per decision of the mctx planner")
    p.add_argument("--no-ucb", action="store_true", help="skip the (slow, plain-Python) UCB1 planner")
    p.add_argument("--seed", type=int, default=0, help="seed of the PPO run and of the planners")
    p.set_defaults(func=cmd_reproduce)


def _stage(i: int, n: int, text: str) -> float:
    print(f"[{i}/{n}] {text}", flush=True)
    return time.time()


def check_options(args) -> dict:
    """Every option checked before the first stage starts: the configs and planners it
    builds, the checkpoint it loads and the folder it writes. ``ValueError`` names the flag."""
    built = {}
    for flag, build in (
        ("--ppo-steps", lambda: PPOConfig(seed=args.seed, **({} if args.ppo_steps is None
                                                             else {"total_timesteps": args.ppo_steps}))),
        ("--mcts-simulations", lambda: MctsConfig(num_simulations=args.mcts_simulations, leaf="rollout")),
        ("--ucb-simulations", lambda: None if args.no_ucb else UcbMcts(num_simulations=args.ucb_simulations,
                                                                          seed=args.seed)),
        ("--checkpoint", lambda: load_policy(args.checkpoint) if args.checkpoint else None),
    ):
        try:
            built[flag] = build()
        except ValueError as err:
            raise ValueError(f"{flag}: {err}") from None
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; give a folder")
    return built


def train_or_load_ppo(args, config: PPOConfig, policy=None):
    """Reuse a finished run (or the loaded --checkpoint ``policy``); otherwise train ``config``."""
    if policy is not None:
        return policy, f"loaded {args.checkpoint}"
    run_dir = Path(args.runs_dir) / f"reproduce-ppo-seed{args.seed}"
    try:
        meta, _ = read(run_dir)
        if meta.get("finished") and meta["config"] == config.to_dict():
            return load_policy(run_dir), f"reused finished run {run_dir}"
        resume = not meta.get("finished") and meta["config"] == config.to_dict()
        if not resume:
            raise SystemExit(f"error: {run_dir} holds a run of another config; remove it or pass --checkpoint")
    except CheckpointError:
        resume = False
    train_run(config, run_dir, resume=resume, progress=True)
    return load_policy(run_dir), f"trained {config.num_updates * config.batch_size:,} steps into {run_dir}"


def run_controllers(named: dict, params, tasks, seed: int):
    """Every controller through the one evaluator: on ``tasks`` and on the paper's trajectory."""
    results, trajectories, timings = {}, {}, {}
    for name, controller in named.items():
        start = time.time()
        results[name] = evaluate(controller, params, tasks, jax.random.key(seed))
        trajectories[name] = evaluate(controller, params, TRAJECTORY, jax.random.key(seed), trajectory=True)
        timings[name] = time.time() - start
    return results, trajectories, timings


def cmd_reproduce(args) -> int:
    built = check_options(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = HeaterParams()
    tasks, labels = paper_points()
    n_stages = 5
    start = time.time()

    t = _stage(1, n_stages, "PPO policy (pure-JAX trainer)")
    ppo, ppo_note = train_or_load_ppo(args, built["--ppo-steps"], built["--checkpoint"])
    print(f"      {ppo_note} ({time.time() - t:.1f} s)")

    fast = {
        "bang-bang": controllers.BangBang(),
        "optimum": controllers.Optimal(),
        "latest-start": controllers.LatestStart(),
        "ppo": ppo,
        "mcts-mctx": MctsPlanner.create(built["--mcts-simulations"]),
    }
    t = _stage(2, n_stages, f"JAX controllers on the 15 sweep points and the trajectory: {', '.join(fast)}")
    results, trajectories, timings = run_controllers(fast, params, tasks, args.seed)
    print(f"      done ({time.time() - t:.1f} s)")

    if not args.no_ucb:
        t = _stage(3, n_stages, f"paper's UCB1 MCTS, {args.ucb_simulations} simulations per decision (plain Python)")
        ucb = {"mcts-ucb1": built["--ucb-simulations"]}
        for part, into in zip(run_controllers(ucb, params, tasks, args.seed), (results, trajectories, timings)):
            into.update(part)
        print(f"      done ({time.time() - t:.1f} s)")
    else:
        _stage(3, n_stages, "UCB1 MCTS skipped (--no-ucb)")

    t = _stage(4, n_stages, f"table -> {out / 'table.md'}, {out / 'table.csv'}")
    rows = table_rows(results, labels, tasks)
    write_tables(out, rows)
    t = _stage(5, n_stages, f"figures -> {out}/*.png")
    written = figures(out, results, trajectories, labels)
    written += heatmaps(out, {"bang-bang": fast["bang-bang"], "ppo": ppo, "latest-start": fast["latest-start"]})
    print(f"      {len(written)} figures: {', '.join(written)}")
    write_summary(out, rows, results, ppo_note, args, timings, time.time() - start, written)
    print(f"wrote {out}/ in {time.time() - start:.1f} s")
    return 0

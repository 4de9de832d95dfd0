"""``jaxheat reproduce``: the paper's table and figures in one command (``make demo``).

The pipeline: train (or load) PPO, run every controller through the one evaluator on the
paper's 15 sweep points and its trajectory, then write the table, the figures and the
report (``tables``, ``figures``, ``report``).
"""

from __future__ import annotations

import time
from pathlib import Path

import jax

from jaxheat import controllers, daily, tariff
from jaxheat.apps.reproduce import daily_scenario
from jaxheat.apps.reproduce.tariff_scenario import PPO_STEPS, run_tariff
from jaxheat.apps.reproduce.figures import figures, heatmaps
from jaxheat.apps.reproduce.report import stage, write_summary
from jaxheat.apps.reproduce.tables import table_rows, write_tables
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
from jaxheat.controllers.ucb_mcts import UcbMcts
from jaxheat.evaluate import evaluate
from jaxheat.params import HeaterParams
from jaxheat.sweeps import TRAJECTORY, paper_points
from train.checkpoint import CheckpointError, config_of, load_policy, read
from train.config import PPOConfig
from train.loop import train_run


def add_reproduce_parser(sub, formatter_class=None) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper's table and figures into results/",
                       description="Reproduce the paper's table and figures: train (or reuse) PPO, run every "
                                   "controller through the one evaluator, write the table, figures and a report.",
                       **({"formatter_class": formatter_class} if formatter_class else {}))
    p.add_argument("--scenario", choices=("paper", "tariff", "daily"), default="paper",
                   help="paper: the paper's table and figures; tariff: cost and carbon overnight on real 2018 prices "
                        "(jaxheat.tariff); daily: a day in a real home, with hot-water draws (jaxheat.daily)")
    p.add_argument("--out", default=None, help="output folder (default: results, results/tariff or results/daily)")
    p.add_argument("--mcts-nights", type=int, default=24,
                   help="tariff: held-out nights the mctx planner is scored on (it replans 360 steps a night)")
    p.add_argument("--mcts-days", type=int, default=4,
                   help="daily: real days the mctx planner is scored on (it replans 720 steps a day)")
    p.add_argument("--checkpoint", help="use this trained PPO run instead of training one")
    p.add_argument("--runs-dir", default="runs", help="where the PPO run is trained (and reused)")
    p.add_argument("--ppo-steps", type=int, default=None, help="PPO env steps (default: the PPOConfig default)")
    p.add_argument("--ucb-simulations", type=int, default=1000,
                   help="simulations per decision of the paper's UCB1 MCTS (the paper used 25000)")
    p.add_argument("--mcts-simulations", type=int, default=None,
                   help="simulations per decision of the mctx planner (default: 256; tariff: 32; daily: 4)")
    p.add_argument("--no-ucb", action="store_true", help="skip the (slow, plain-Python) UCB1 planner")
    p.add_argument("--seed", type=int, default=0, help="seed of the PPO run and of the planners")
    p.set_defaults(func=cmd_reproduce)


def check_options(args) -> dict:
    """Every option checked before the first stage starts: the configs and planners it
    builds, the checkpoint it loads and the folder it writes. ``ValueError`` names the flag."""
    tariff_run, daily_run = args.scenario == "tariff", args.scenario == "daily"
    if args.out is None:
        args.out = {"tariff": "results/tariff", "daily": "results/daily"}.get(args.scenario, "results")
    if args.mcts_simulations is None:
        args.mcts_simulations = 32 if tariff_run else 4 if daily_run else 256
    if tariff_run and (int(args.mcts_nights) != args.mcts_nights or not 1 <= args.mcts_nights <= 73):
        raise ValueError(f"--mcts-nights must be an integer in [1, 73] (the held-out nights), got {args.mcts_nights}")
    if daily_run and (int(args.mcts_days) != args.mcts_days or not 1 <= args.mcts_days <= 150):
        raise ValueError(f"--mcts-days must be an integer in [1, 150] (the real days), got {args.mcts_days}")
    steps = {} if args.ppo_steps is None else {"total_timesteps": args.ppo_steps}
    # The scenarios' periodic evaluations score their held-out set once each (73 nights, 150 days),
    # not 1,000 tasks cycling over it, every 10 chunks: the same information in a fraction of the time.
    scored = {"eval_every_chunks": 10}
    if tariff_run:
        steps = {"total_timesteps": PPO_STEPS, "eval_tasks": 73, **scored, **steps, "scenario": "tariff"}
    if daily_run:
        steps = {"total_timesteps": daily_scenario.PPO_STEPS, "eval_tasks": 150, **scored, **steps, "scenario": "daily"}
    built = {}
    for flag, build in (
        ("--ppo-steps", lambda: PPOConfig(seed=args.seed, **steps)),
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


def train_or_load_ppo(args, config: PPOConfig, policy=None, params: HeaterParams = HeaterParams()):
    """Reuse a finished run (or the loaded --checkpoint ``policy``); otherwise train ``config``."""
    if policy is not None:
        return policy, f"loaded {args.checkpoint}"
    scenario = "" if config.scenario == "paper" else f"{config.scenario}-"
    run_dir = Path(args.runs_dir) / f"reproduce-{scenario}ppo-seed{args.seed}"
    try:
        meta, _ = read(run_dir)
        same = config_of(meta, run_dir) == config  # fields added since the run was saved take their defaults
        if meta.get("finished") and same:
            return load_policy(run_dir), f"reused finished run {run_dir}"
        resume = not meta.get("finished") and same
        if not resume:
            raise SystemExit(f"error: {run_dir} holds a run of another config; remove it or pass --checkpoint")
    except CheckpointError:
        resume = False
    train_run(config, run_dir, resume=resume, progress=True, params=params)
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
    if args.scenario in ("tariff", "daily"):
        return cmd_reproduce_scenario(args, built)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = HeaterParams()
    tasks, labels = paper_points()
    n_stages = 5
    start = time.time()

    t = stage(1, n_stages, "PPO policy (pure-JAX trainer)")
    ppo, ppo_note = train_or_load_ppo(args, built["--ppo-steps"], built["--checkpoint"])
    print(f"      {ppo_note} ({time.time() - t:.1f} s)")

    fast = {
        "bang-bang": controllers.BangBang(),
        "optimum": controllers.Optimal(),
        "latest-start": controllers.LatestStart(),
        "ppo": ppo,
        "mcts-mctx": MctsPlanner.create(built["--mcts-simulations"]),
    }
    t = stage(2, n_stages, f"JAX controllers on the 15 sweep points and the trajectory: {', '.join(fast)}")
    results, trajectories, timings = run_controllers(fast, params, tasks, args.seed)
    print(f"      done ({time.time() - t:.1f} s)")

    if not args.no_ucb:
        t = stage(3, n_stages, f"paper's UCB1 MCTS, {args.ucb_simulations} simulations per decision (plain Python)")
        ucb = {"mcts-ucb1": built["--ucb-simulations"]}
        for part, into in zip(run_controllers(ucb, params, tasks, args.seed), (results, trajectories, timings)):
            into.update(part)
        print(f"      done ({time.time() - t:.1f} s)")
    else:
        stage(3, n_stages, "UCB1 MCTS skipped (--no-ucb)")

    t = stage(4, n_stages, f"table -> {out / 'table.md'}, {out / 'table.csv'}")
    rows = table_rows(results, labels, tasks)
    write_tables(out, rows)
    t = stage(5, n_stages, f"figures -> {out}/*.png")
    written = figures(out, results, trajectories, labels)
    written += heatmaps(out, {"bang-bang": fast["bang-bang"], "ppo": ppo, "latest-start": fast["latest-start"]})
    print(f"      {len(written)} figures: {', '.join(written)}")
    write_summary(out, rows, results, ppo_note, args, timings, time.time() - start, written)
    print(f"wrote {out}/ in {time.time() - start:.1f} s")
    return 0


def cmd_reproduce_scenario(args, built) -> int:
    """``--scenario tariff`` (PPO on random real price nights, then :func:`run_tariff`) or
    ``daily`` (PPO on generated draw days, then :func:`daily_scenario.run_daily`)."""
    scenario = args.scenario
    what = "random 2018 training nights" if scenario == "tariff" else "generated draw days"
    t = stage(1, 5, f"PPO policy on {what} (pure-JAX trainer, scenario {scenario})")
    policy = built["--checkpoint"]
    if policy is not None and policy.features != scenario:
        raise SystemExit(f"error: --checkpoint {args.checkpoint} was not trained with --scenario {scenario} "
                         f"(its features are {policy.features!r})")
    params = tariff.scenario_params() if scenario == "tariff" else daily.scenario_params()
    ppo, ppo_note = train_or_load_ppo(args, built["--ppo-steps"], policy, params)
    print(f"      {ppo_note} ({time.time() - t:.1f} s)")
    return (run_tariff if scenario == "tariff" else daily_scenario.run_daily)(args, ppo, ppo_note)

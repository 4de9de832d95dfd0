"""``jaxheat reproduce``: the paper's table and figures in one command (``make demo``).

The pipeline: train (or load) PPO, run every controller through the one evaluator on the
paper's 15 sweep points and its trajectory, then write the table, the figures and the
report (``tables``, ``figures``, ``report``).
"""

from __future__ import annotations

import argparse
import importlib
import os
import time
from pathlib import Path
from typing import Callable

import jax

from jaxheat import controllers, scenarios
from jaxheat.apps.registry import count, error_line
from jaxheat.apps.reproduce.figures import figures, heatmaps
from jaxheat.apps.reproduce.report import stage, write_summary
from jaxheat.apps.reproduce.tables import table_rows, write_tables
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
from jaxheat.controllers.ucb_mcts import UcbMcts
from jaxheat.core.io import check_output_folder
from jaxheat.core.params import HeaterParams
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.evaluation.sweeps import TRAJECTORY, paper_points
from train.checkpoint import CheckpointError, config_of, load_policy, read
from train.config import BASE_DEFAULTS, PPOConfig
from train.loop import train_run


def add_reproduce_parser(sub, formatter_class=None) -> None:
    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's table and figures into results/",
        description="Reproduce the paper's table and figures: train (or reuse) PPO, run every "
        "controller through the one evaluator, write the table, figures and a report.",
        **({"formatter_class": formatter_class} if formatter_class else {}),
    )
    p.add_argument(
        "--scenario",
        default="paper",
        metavar="NAME",
        help="a registered scenario (`jaxheat scenarios` lists them) or package.module:NAME: "
        + "; ".join(f"{name}: {scenarios.summary(name)}" for name in scenarios.names()),
    )
    p.add_argument(
        "--demo",
        action="store_true",
        help="run every scenario `make demo` runs (the registry marks them), each with its demo recipe",
    )
    p.add_argument(
        "--all", action="store_true", help="run every registered scenario's full recipe, and print how long each took"
    )
    p.add_argument(
        "--fleet",
        action="store_true",
        help="the fleet report only (jaxheat fleet's baseline, event response, coordinator, price-aware "
        "homes and shadow price, with a shed, into results/fleet); --demo and --all include it "
        "(10,000 homes in the demo, 100,000 in --all)",
    )
    p.add_argument(
        "--out", default=None, help="output folder (default: the scenario's, e.g. results or results/tariff)"
    )
    p.add_argument(
        "--mcts-nights",
        type=count,
        default=24,
        help="tariff: held-out nights the mctx planner is scored on (it replans 360 steps a night)",
    )
    p.add_argument(
        "--mcts-days",
        type=count,
        default=4,
        help="daily: real days the mctx planner is scored on (it replans 720 steps a day)",
    )
    p.add_argument(
        "--held-out",
        type=count,
        default=None,
        metavar="N",
        help="weeks and home: score N held-out households per set (default: all 150)",
    )
    p.add_argument(
        "--distill-iterations",
        type=count,
        default=None,
        metavar="N",
        help="weeks and home: DAgger iterations of the learner distilled from the causal optimum, with as many "
        "seeds as PPO (train.distill; default: its DistillSpec's 12; 0: no distilled learner)",
    )
    p.add_argument("--checkpoint", help="use this trained PPO run instead of training one")
    p.add_argument("--runs-dir", default="runs", help="where the PPO run is trained (and reused)")
    p.add_argument("--ppo-steps", type=count, default=None, help="PPO env steps (default: the scenario's recipe)")
    p.add_argument(
        "--num-seeds",
        type=count,
        default=None,
        metavar="N",
        help="PPO seeds trained together (vmapped) and reported as a distribution (default: the scenario's "
        "recipe, e.g. 5 for tariff and weeks)",
    )
    p.add_argument(
        "--ppo-eval-tasks",
        type=count,
        default=None,
        metavar="N",
        help="held-out tasks of the PPO run's periodic evaluation (default: the scenario's recipe)",
    )
    p.add_argument(
        "--ucb-simulations",
        type=count,
        default=1000,
        help="simulations per decision of the paper's UCB1 MCTS (the paper used 25000)",
    )
    p.add_argument(
        "--mcts-simulations",
        type=count,
        default=None,
        help="simulations per decision of the mctx planner (default: the scenario's, e.g. 256)",
    )
    p.add_argument(
        "--jobs",
        type=count,
        default=None,
        metavar="N",
        help="--demo and --all: run N reports at once, each in its own process, its output printed when it ends "
        "(default: 2 for --demo, or the CPUs if fewer; 1 for --all)",
    )
    p.add_argument("--no-ucb", action="store_true", help="skip the (slow, plain-Python) UCB1 planner")
    p.add_argument("--seed", type=count, default=0, help="seed of the PPO run and of the planners")
    p.set_defaults(func=cmd_reproduce)


def check_options(args) -> dict:
    """Every option checked before the first stage starts: the configs and planners it
    builds, the checkpoint it loads and the folder it writes. ``ValueError`` names the flag."""
    scenario = scenarios.make(args.scenario)
    spec = scenario.reproduce
    if spec is None:
        raise ValueError(f"--scenario {args.scenario} has no report (its Scenario.reproduce is None)")
    if args.out is None:
        args.out = spec.out_dir
    if args.mcts_simulations is None:
        args.mcts_simulations = spec.mcts_simulations
    if spec.check is not None:
        spec.check(args)
    steps = {} if args.ppo_steps is None else {"total_timesteps": args.ppo_steps}
    if args.ppo_eval_tasks is not None:
        if args.ppo_eval_tasks < 1:
            raise ValueError(
                f"--ppo-eval-tasks must be a whole number >= 1 (held-out tasks), got {args.ppo_eval_tasks}"
            )
        steps["eval_tasks"] = args.ppo_eval_tasks
    if getattr(args, "num_seeds", None) is not None:
        if args.num_seeds < 1:
            raise ValueError(f"--num-seeds must be a whole number >= 1, got {args.num_seeds}")
        steps["num_seeds"] = args.num_seeds
    if getattr(args, "distill_iterations", None) is not None and args.distill_iterations < 0:
        raise ValueError(f"--distill-iterations must be a whole number >= 0, got {args.distill_iterations}")
    steps = {**spec.ppo, **steps, "scenario": args.scenario}
    built = {}
    for flag, build in (
        ("--ppo-steps", lambda: PPOConfig(seed=args.seed, **steps)),
        ("--mcts-simulations", lambda: MctsConfig(num_simulations=args.mcts_simulations, leaf="rollout")),
        (
            "--ucb-simulations",
            lambda: None if args.no_ucb else UcbMcts(num_simulations=args.ucb_simulations, seed=args.seed),
        ),
        ("--checkpoint", lambda: load_policy(args.checkpoint) if args.checkpoint else None),
    ):
        try:
            built[flag] = build()
        except ValueError as err:
            raise ValueError(f"{flag}: {err}") from None
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; give a folder")
    check_output_folder(out)  # before the work: a folder that cannot be written is found now
    return built


def run_dir_of(args, config: PPOConfig, tag: str = "") -> Path:
    """The run folder of a reproduction's PPO (``tag`` names a second run of the same report)."""
    scenario = "" if config.scenario == BASE_DEFAULTS["scenario"] else f"{config.scenario}-"
    return Path(args.runs_dir) / f"reproduce-{scenario}ppo{'-' + tag if tag else ''}-seed{args.seed}"


def load_seeds(args, config: PPOConfig, params: HeaterParams, tag: str = "") -> list:
    """Every seed's policy of the finished run of ``config`` (trained first if it is not)."""
    train_or_load_ppo(args, config, None, params, tag=tag)
    return [load_policy(run_dir_of(args, config, tag), i) for i in range(config.num_seeds)]


def seed_policies(args, built: dict | None, ppo, params: HeaterParams, first: str = "ppo") -> dict:
    """Every seed of a reproduction's PPO run by row name: ``first`` for its first seed, then
    ``"ppo seed N"`` (N the seed number); ``{first: ppo}`` alone for a loaded ``--checkpoint``
    or a one-seed run."""
    config = None if built is None else built["--ppo-steps"]
    if config is None or built.get("--checkpoint") is not None or config.num_seeds == 1:
        return {first: ppo}
    seeds = load_seeds(args, config, params)
    return {first if i == 0 else f"ppo seed {config.seed + i}": policy for i, policy in enumerate(seeds)}


def distill_or_load(args, config: PPOConfig, params: HeaterParams, spec=None, teacher=None):
    """Every seed's policy distilled from the scenario's causal optimum (:mod:`train.distill`):
    a finished run of the same config, settings and teacher is reused; otherwise distilled."""
    from train.distill import DistillSpec, distill_run, distilled_config, scenario_teacher

    spec = DistillSpec() if spec is None else spec
    teacher = scenario_teacher(config.scenario) if teacher is None else teacher
    config = distilled_config(config, teacher, spec)
    run_dir = run_dir_of(args, config, "distilled")
    try:
        meta, _ = read(run_dir)
    except CheckpointError:
        distill_run(config, run_dir, teacher, spec, params)
        note = f"distilled {config.num_seeds} seed{'s' if config.num_seeds > 1 else ''} into {run_dir}"
    else:
        saved = meta.get("distilled") or {}
        try:
            saved_spec = DistillSpec(**saved.get("spec", {}))  # its JSON's lists read back as the spec's tuples
        except (TypeError, ValueError):  # not a distilled run, or one of other settings' fields
            saved_spec = None
        same = (
            meta.get("finished")
            and config_of(meta, run_dir) == config
            and saved_spec == spec
            and saved.get("teacher") == repr(teacher)
        )
        if not same:
            raise SystemExit(f"error: {run_dir} holds another distillation; remove it to distil again")
        note = f"reused the distilled run {run_dir}"
    return [load_policy(run_dir, i) for i in range(config.num_seeds)], note


def train_or_load_ppo(args, config: PPOConfig, policy=None, params: HeaterParams = HeaterParams(), tag: str = ""):
    """Reuse a finished run (or the loaded --checkpoint ``policy``) whose resolved config is
    this one; otherwise train ``config``."""
    if policy is not None:
        return policy, f"loaded {args.checkpoint}"
    run_dir = run_dir_of(args, config, tag)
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
    return load_policy(run_dir), (
        f"trained {config.num_updates * config.batch_size:,} steps into {run_dir}" + short_run_note(config)
    )


def short_run_note(config: PPOConfig) -> str:
    """What a report says of a run shorter than its scenario's recipe (``make demo``'s), else ""."""
    recipe = PPOConfig(scenario=config.scenario, tanks=config.tanks)
    if config.num_updates >= recipe.num_updates:
        return ""
    return (
        f"; a short run, not the recipe's {recipe.num_updates * recipe.batch_size:,} steps, so its numbers are "
        f"not the recipe's (jaxheat reproduce --scenario {config.scenario}, make demo-all)"
    )


def run_controllers(named: dict, params, tasks, seed: int):
    """Every controller through the one evaluator: on ``tasks`` and on the paper's trajectory."""
    results, trajectories, timings = {}, {}, {}
    for name, controller in named.items():
        start = time.time()
        results[name] = evaluate(controller, params, tasks, jax.random.key(seed))
        trajectories[name] = evaluate(controller, params, TRAJECTORY, jax.random.key(seed), trajectory=True)
        timings[name] = time.time() - start
    return results, trajectories, timings


def reproduce_fleet(args, demo: bool = False) -> int:
    """The fleet report (:mod:`jaxheat.apps.fleet_cli`) into ``results/fleet`` (or ``--out``)."""
    from jaxheat.apps.fleet_cli import REPRODUCE, REPRODUCE_DEMO, fleet_report

    out = Path(getattr(args, "out", None) or "results/fleet")
    out.parent.mkdir(parents=True, exist_ok=True)
    return fleet_report(REPRODUCE_DEMO if demo else REPRODUCE, out)


def cmd_reproduce(args) -> int:
    """One scenario's report, or with ``--demo`` / ``--all`` every one the registry names and
    the fleet report; ``--fleet``: the fleet report alone."""
    if args.jobs is not None and not (args.demo or args.all):
        raise ValueError("--jobs runs the reports of --demo or --all at once; one report runs in one process")
    if args.fleet:
        if args.demo or args.all:
            raise ValueError("--fleet runs the fleet report alone; --demo and --all include it")
        return reproduce_fleet(args)
    if args.demo or args.all:
        return reproduce_many(args)
    built = check_options(args)
    scenario = scenarios.make(args.scenario)
    spec = scenario.reproduce
    seeds = 1 if built["--checkpoint"] is not None else built["--ppo-steps"].num_seeds  # a loaded run is one policy
    t = stage(
        1,
        spec.stages,
        f"PPO policy on {spec.trains_on} ({f'{seeds} seeds, ' if seeds > 1 else ''}pure-JAX trainer, "
        f"scenario {scenario.name})",
    )
    policy = built["--checkpoint"]
    if policy is not None:
        try:
            scenario.check_features(policy.features)
        except ValueError as err:
            raise SystemExit(
                f"error: --checkpoint {args.checkpoint} was not trained with --scenario {scenario.name}: its {err}"
            ) from None
    ppo, ppo_note = train_or_load_ppo(args, built["--ppo-steps"], policy, scenario.params())
    print(f"      {ppo_note} ({time.time() - t:.1f} s)")
    return report(spec.report)(args, ppo, ppo_note, built)


# The built-in reports, by the name a scenario's ReproduceSpec gives: "module:function" here
# (the reports load when one runs) or the function itself.
_REPORTS: dict[str, str | Callable[..., int]] = {}


def register_report(name: str, run: str | Callable[..., int], *, replace: bool = False) -> None:
    """Register a report as ``name`` for ``ReproduceSpec(report=name)``: ``run(args, ppo, note,
    built) -> exit code``, or ``"module:function"`` to load it from when it runs."""
    if name in _REPORTS and not replace:
        raise ValueError(f"report {name!r} is registered already (pass replace=True to replace it)")
    _REPORTS[name] = run


def report(found: str | Callable[..., int]) -> Callable[..., int]:
    """The report function a ReproduceSpec names (or the function it holds)."""
    if callable(found):
        return found
    if found not in _REPORTS:
        raise ValueError(f"no report is registered as {found!r}; registered: {', '.join(_REPORTS)}")
    run = _REPORTS[found]
    if isinstance(run, str):
        module_name, _, function = run.partition(":")
        run = getattr(importlib.import_module(module_name), function)
    return run


def reproduce_many(args) -> int:
    """``--demo``: the scenarios marked for ``make demo``; ``--all``: every registered one, each
    into its own folder, then how long each took. With ``--jobs N`` (the demo's default: 2, or
    the CPUs if fewer) N reports run at once, each in a process of its own, and each report's
    output is printed whole when it ends, in the order they were listed (much of a demo report
    is compiling, which one process does on one core)."""
    if args.demo and args.all:
        raise ValueError("--demo and --all: choose one")
    if (
        args.out is not None
        or args.checkpoint is not None
        or args.ppo_steps is not None
        or args.ppo_eval_tasks is not None
        or getattr(args, "num_seeds", None) is not None
        or getattr(args, "distill_iterations", None) is not None
    ):
        raise ValueError(
            "--demo and --all run each scenario's own recipe into its own folder: leave out --out, "
            "--checkpoint, --ppo-steps, --num-seeds, --ppo-eval-tasks and --distill-iterations"
        )
    jobs = args.jobs if args.jobs is not None else (min(2, os.cpu_count() or 1) if args.demo else 1)
    if jobs < 1:
        raise ValueError(f"--jobs must be a whole number >= 1, got {jobs}")
    runs = {}
    for name in scenarios.demo_names() if args.demo else scenarios.names():
        spec = scenarios.make(name).reproduce
        if spec is None:
            continue
        one = argparse.Namespace(**{**vars(args), "scenario": name, "demo": False, "all": False, "jobs": None})
        if args.demo and spec.demo_args:  # a smaller recipe: its runs apart, so the full one never meets them
            for key, value in spec.demo_args.items():
                setattr(one, key, value)
            one.runs_dir = str(Path(args.runs_dir) / "demo")
        runs[name] = one
    runs[FLEET] = argparse.Namespace(**{**vars(args), "fleet_demo": bool(args.demo)})
    start = time.time()
    timings = _run_in_processes(runs, jobs) if jobs > 1 else _run_here(runs)
    if isinstance(timings, int):
        return timings
    total = sum(timings.values())
    print(
        "took "
        + ", ".join(f"{name} {seconds:.0f} s" for name, seconds in timings.items())
        + f"; {total:.0f} s in all"
        + (f", {time.time() - start:.0f} s of wall time on {jobs} processes" if jobs > 1 else "")
    )
    left_out = [name for name in scenarios.names() if name not in runs] if args.demo else []
    if left_out:
        print(
            f"not in the demo: {', '.join(left_out)}; run one with jaxheat reproduce --scenario NAME, "
            "or every full recipe with make demo-all"
        )
    return 0


FLEET = "fleet"  # the name of the fleet report among --demo's and --all's runs


def _header(name: str) -> str:
    """The line that opens a report's output under ``--demo`` and ``--all``."""
    return f"== {name} ==" if name == FLEET else f"== scenario {name} =="


def _run_one(name: str, args) -> int:
    """One report of ``--demo`` or ``--all`` (``name``: a scenario's, or :data:`FLEET`)."""
    if name == FLEET:
        return reproduce_fleet(args, demo=args.fleet_demo)
    return cmd_reproduce(args)


def _run_here(runs: dict) -> dict | int:
    """Each report in turn in this process: its seconds by name, or the first failing exit code."""
    timings = {}
    for name, one in runs.items():
        start = time.time()
        print(_header(name))
        code = _run_one(name, one)
        timings[name] = time.time() - start
        if code:
            return code
    return timings


def _run_logged(name: str, args, log_path: str) -> tuple[int, float]:
    """:func:`_run_one` in a worker process, everything it prints (Python's and the native
    libraries') into ``log_path``: ``(exit code, seconds)``. An error is logged, not raised."""
    import sys
    import traceback

    start = time.time()
    with open(log_path, "w", buffering=1) as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        sys.stdout = sys.stderr = log
        try:
            code = _run_one(name, args)
        except SystemExit as err:
            code = err.code if isinstance(err.code, int) else 1
            if not isinstance(err.code, int):
                print(err.code)
        except Exception as err:  # the line jaxheat's main prints, or a bug's traceback; the others go on
            line = error_line(err)
            if line:
                print(line)
            else:
                traceback.print_exc()
            code = 1
        log.flush()
    return int(code or 0), time.time() - start


def _run_in_processes(runs: dict, jobs: int) -> dict | int:
    """The reports ``jobs`` at a time, each in a fresh (spawned) process; each one's log is
    printed whole, in order, when it has ended. Every report runs to its end; the first failing
    one's exit code is returned after all have."""
    import multiprocessing
    import tempfile
    from concurrent.futures import ProcessPoolExecutor

    timings, failed = {}, 0
    print(f"{len(runs)} reports, {jobs} at a time: {', '.join(runs)} (each one's output when it ends)", flush=True)
    with tempfile.TemporaryDirectory(prefix="jaxheat-reproduce-") as logs:
        context = multiprocessing.get_context("spawn")  # no forked JAX runtime
        with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
            futures = {
                name: pool.submit(_run_logged, name, one, str(Path(logs) / f"{name}.log")) for name, one in runs.items()
            }
            for name, future in futures.items():
                try:
                    code, seconds = future.result()
                except Exception as err:  # the process itself died (killed, out of memory): its log so far
                    code, seconds = 1, 0.0
                    print(f"error: the {name} report's process ended without a result: {err!r}")
                print(_header(name))
                log = Path(logs) / f"{name}.log"
                print(log.read_text(errors="replace") if log.exists() else "", end="", flush=True)
                timings[name] = seconds
                if code and not failed:
                    print(f"error: the {name} report failed (exit code {code}); the others run to their end")
                    failed = code
    return failed or timings


def run_paper(args, ppo, ppo_note: str, built: dict) -> int:
    """The paper scenario's report: every controller on the paper's 15 sweep points and its
    trajectory, the table, the figures and the README."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = HeaterParams()
    tasks, labels = paper_points()
    n_stages = 5
    start = time.time()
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


register_report("paper", run_paper)
register_report("tariff", "jaxheat.apps.reproduce.tariff_scenario:run_tariff")
register_report("tariff-plant", "jaxheat.apps.reproduce.plant_scenario:run_tariff_plant")
register_report("daily", "jaxheat.apps.reproduce.daily_scenario:run_daily")
register_report("daily-plant", "jaxheat.apps.reproduce.plant_scenario:run_daily_plant")
register_report("weeks", "jaxheat.apps.reproduce.weeks_scenario:run_weeks")
register_report("home", "jaxheat.apps.reproduce.home_scenario:run_home")

"""The ``jaxheat`` command line: simulate, evaluate, identify, fleet, train, export, reproduce."""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import jax
import numpy as np

from jaxheat import scenarios
from jaxheat.apps import registry
from jaxheat.apps.fleet_cli import add_fleet_parser
from jaxheat.apps.registry import count, error_line
from jaxheat.apps.reproduce import add_reproduce_parser
from jaxheat.controllers.base import ActionSequence, as_controller, knowledge_name, knowledge_text
from jaxheat.core.io import (
    atomic_write_text,
    check_output_path,
    totals_text,
    trajectory_text,
    write_table,
)
from jaxheat.core.params import PARAM_FIELDS, load_params, validate_params
from jaxheat.core.tasks import Task, validate_task
from jaxheat.core.version import __version__
from jaxheat.episode.env import check_specs
from jaxheat.episode.information import information, information_names
from jaxheat.evaluation.evaluator import evaluate, memory_plan, regret_share
from jaxheat.plants.identify import identify, read_trace
from train.cli import HelpFormatter, add_export_parser, add_train_parser

CONTROLLERS = tuple(registry.CONTROLLERS)
TANK_COLUMNS = ("mass_kg", "h_w_per_m2_k", "power_on_w", "ambient_c", "eta")  # per-task tanks in evaluate --out


def parse_params(args):
    """``--param-file`` then ``--param NAME=VALUE`` items -> validated HeaterParams; bad ones exit with ``error:``."""
    try:
        return load_params(getattr(args, "param_file", None), args.param)
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None


def build_controller(args, tank=None):
    """The controller the command line names, from the registry; bad options exit with their
    error. ``tank``: the one tank evaluated (HeaterParams), for an exported any-tank policy."""
    options = {dest: getattr(args, dest, None) for dest in registry.OPTIONS}
    options.update(
        seed=args.seed,
        allow_outside_domain=args.allow_outside_domain,
        one_tank=None if tank is None else {name: float(getattr(tank, name)) for name in PARAM_FIELDS},
    )
    try:
        return registry.build(args.controller, options)
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None


def _add_controller_args(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default=default,
        help="; ".join(registry.describe(name) for name in CONTROLLERS),
    )
    for option in registry.OPTIONS.values():
        p.add_argument(option.flag, type=option.type, default=option.default, choices=option.choices, help=option.help)
    p.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help=f"override a HeaterParams field (repeatable): {', '.join(PARAM_FIELDS)}",
    )
    p.add_argument(
        "--param-file",
        metavar="JSON",
        help="HeaterParams fields from a JSON file, e.g. the tank.json of `jaxheat identify` (--param overrides it)",
    )
    p.add_argument("--seed", type=count, default=0, help="random seed")
    p.add_argument(
        "--no-optimum",
        action="store_true",
        help="skip the exact optimum (no regret column); for deadlines too long for its table "
        "(on a plant it cannot solve, a stratified tank or a heat pump, it is skipped anyway)",
    )
    p.add_argument(
        "--allow-outside-domain",
        action="store_true",
        help="run a trained policy on a tank or reward outside what it was trained on (refused "
        "otherwise, with the reason); the output says so",
    )


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    """``--scenario`` and ``--tanks``, their choices and help from the registry."""
    p.add_argument(
        "--scenario",
        default="paper",
        metavar="NAME",
        help="a registered scenario (`jaxheat scenarios` lists them) or package.module:NAME (which imports "
        "that module, running its code, and takes its NAME, a Scenario): "
        + "; ".join(f"{name}: {scenarios.summary(name)}" for name in scenarios.names())
        + " (--param overrides its params)",
    )
    p.add_argument(
        "--tanks",
        choices=scenarios.tank_set_names(),
        default=None,
        help="default: the scenario's first tank set; "
        + "; ".join(f"{name}: {scenarios.tank_set(name).help}" for name in scenarios.tank_set_names()),
    )


def cmd_scenarios(args) -> int:
    """``jaxheat scenarios``: the registered scenarios, their tank sets and recipes, and the
    task specs their ``evaluate --tasks`` takes (each said once)."""
    names = scenarios.names()
    width = max(len(name) for name in names)
    specs: dict[str, None] = {}  # each spec's sentence, in the order first met (a spec may mean two things)
    for name in names:
        try:
            scenario = scenarios.make(name)
        except (ValueError, TypeError) as err:
            print(f"{name:<{width}} cannot be loaded: {err}")
            continue
        demo = " (make demo)" if name in scenarios.demo_names() else ""
        print(f"{name:<{width}} {scenario.summary}{demo}")
        print(
            f"{'':<{width}} tanks {', '.join(scenario.tank_sets)}; features {scenario.features}; shaping "
            f"{scenario.shaping}; horizon {scenario.horizon_steps} steps"
            + (f"; gym id {scenario.gym_id}" if scenario.gym_id else "")
        )
        if scenario.named_tasks_help:
            specs.update(dict.fromkeys(scenario.named_tasks_help))
            own = ", ".join(text.split(" (")[0] for text in scenario.named_tasks_help)
            print(f"{'':<{width}} evaluate --tasks {own}")
    if specs:
        print("\ntask specs (jaxheat evaluate --scenario NAME --tasks SPEC):")
        for text in specs:
            print(f"  {text}")
    return 0


def trajectory_rows(ev, deadline: int) -> list[dict]:
    """One row per step of a single-episode trajectory, and the final temperature."""
    traj = ev.trajectory
    rows = [
        dict(
            step=t,
            steps_left=deadline - t,
            temp_c=float(traj["temp_c"][t]),
            action=int(traj["action"][t]),
            reward=float(traj["reward"][t]),
        )
        for t in range(deadline)
    ]
    rows.append(dict(step=deadline, steps_left=0, temp_c=float(traj["temp_c"][deadline]), action=None, reward=None))
    return rows


def _evaluate_noting_domain(controller, params, tasks, key, args, **kwargs):
    """``evaluate`` with the command's --no-optimum and --allow-outside-domain; a run outside
    the domain is said on stderr (its output file says it too: ``outside_domain``)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # said once below, not as Python warnings
        ev = evaluate(
            controller,
            params,
            tasks,
            key,
            with_optimum=False if args.no_optimum else None,
            allow_outside_domain=args.allow_outside_domain,
            **kwargs,
        )
    for warning in caught:
        if str(warning.message).startswith("no regret"):  # the plant has no exact optimum
            print(f"note: {warning.message}", file=sys.stderr)
    if ev.outside_domain is not None:
        print(f"warning: the controller runs outside its training domain: {ev.outside_domain}", file=sys.stderr)
    return ev


def cmd_simulate(args) -> int:
    params = parse_params(args)
    task = Task(args.t0, args.target, args.deadline)
    try:
        validate_task(task)
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None
    if args.out and Path(args.out).suffix not in (".csv", ".json"):
        raise SystemExit(f"error: --out must end in .csv or .json, got {args.out}")
    if args.out:
        check_output_path(args.out)
    controller = build_controller(args)
    if isinstance(controller, ActionSequence) and len(args.actions) != args.deadline:
        extra = len(args.actions) - args.deadline
        what = f"the last {extra} are ignored" if extra > 0 else f"the heater is off for the last {-extra} steps"
        print(
            f"warning: --actions has {len(args.actions)} actions but --deadline is {args.deadline}; {what}",
            file=sys.stderr,
        )
    ev = _evaluate_noting_domain(controller, params, task, jax.random.key(args.seed), args, trajectory=True)
    m = ev.metrics
    rows = trajectory_rows(ev, int(args.deadline))
    print(trajectory_text(rows))
    print(f"controller      {args.controller}")
    print(f"on_steps        {int(m['on_steps'])}")
    print(f"heat_wh         {float(m['heat_wh']):.1f}   (delivered, eta*P*dt)")
    print(f"elec_wh         {float(m['elec_wh']):.1f}   (metered)")
    print(f"final_temp_c    {float(m['final_temp_c']):.3f}  (target {args.target})")
    print(f"return          {float(m['episode_return']):.5f}")
    print(f"on_target       {bool(m['on_target'])}")
    if "regret" in m:
        print(f"regret          {float(m['regret']):.5f}   (optimum: {float(m['optimal_heat_wh']):.0f} Wh)")
    if args.out:  # the deadline row has no action or reward: empty cells
        note = {} if ev.outside_domain is None else {"outside_domain": ev.outside_domain}
        write_table(Path(args.out), [{k: "" if v is None else v for k, v in row.items()} | note for row in rows])
        print(f"wrote {args.out}")
    return 0


def cmd_evaluate(args) -> int:
    if getattr(args, "draws", None) is not None:
        if args.tasks is not None:
            raise SystemExit("error: --draws FILE is --tasks minutes:FILE; give one of them")
        args.tasks = f"minutes:{args.draws}"
    if args.tasks is not None and getattr(args, "n_tasks_given", False):
        raise SystemExit("error: --tasks names the tasks; give it or --n-tasks, not both")
    if args.n_tasks < 1:
        raise SystemExit(f"error: --n-tasks must be >= 1, got {args.n_tasks}")
    if args.out and Path(args.out).suffix not in (".csv", ".json"):
        raise SystemExit(f"error: --out must end in .csv or .json, got {args.out}")
    if args.out:
        check_output_path(args.out)
    scenario = scenarios.make(args.scenario)
    args.tanks = scenario.tank_sets[0] if args.tanks is None else args.tanks
    tank_set = scenarios.tank_set(args.tanks)
    try:
        scenario.check_tanks(args.tanks)
        params = load_params(args.param_file, args.param, base=scenario.params())
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None
    try:
        named = None if args.tasks is None else scenario.tasks_named(args.tasks)
    except ValueError as err:
        raise SystemExit(f"error: --tasks: {err}") from None
    if named is not None:
        args.n_tasks = int(np.size(named.t0_c))
    episode, observation = scenario.episode, scenario.observation
    if getattr(args, "information", None) is not None:
        try:
            observation = observation.replace(information=information(args.information))
            check_specs(params, episode, observation)
        except ValueError as err:
            raise SystemExit(f"error: --information {args.information}: {err}") from None
    controller = build_controller(args, tank=None if tank_set.per_episode else params)
    trained_on = as_controller(controller).trained_features()  # a policy reads what it was trained on
    if trained_on is not None:
        try:
            scenario.check_features(trained_on)
        except ValueError as err:
            raise SystemExit(f"error: this PPO policy cannot run on scenario {scenario.name!r}: its {err}") from None
    knows = knowledge_name(as_controller(controller).knows(observation))
    if getattr(args, "information", None) is not None and trained_on is not None and knows != args.information:
        raise SystemExit(
            f"error: --information {args.information}: this PPO policy was trained on information "
            f"{knows!r} (features {trained_on!r}) and reads only that; train one with "
            f"jaxheat train --information {args.information}"
        )
    # Refuse work that cannot fit before drawing a single task (the estimate names what is too big).
    horizon = scenario.horizon_steps if named is None else int(np.max(named.deadline_steps))
    memory_plan(
        controller,
        args.n_tasks,
        horizon,
        with_optimum=not args.no_optimum,
        signals=scenario.signals,
        episode=episode,
    )
    tasks = scenario.tasks_for_evaluation(args.n_tasks, args.seed) if named is None else named
    per_task_tanks = tank_set.per_episode
    if per_task_tanks:  # a tank per task, with the given params' dt and reward weights
        params = tank_set.sample(jax.random.fold_in(jax.random.key(args.seed), 1), args.n_tasks, params)
    ev = _evaluate_noting_domain(
        controller,
        params,
        tasks,
        jax.random.key(args.seed + 1),
        args,
        progress=None if not args.no_progress else False,
        episode=episode,
        observation=observation,
    )
    summary = ev.summary()
    described = (
        scenario.tasks_help.format(n=args.n_tasks, seed=args.seed)
        if named is None
        else f"--tasks {args.tasks} of scenario {scenario.name!r}: {args.n_tasks} task(s) of {horizon} steps"
    )
    print(f"controller {args.controller} on {described}{tank_set.evaluate_note}")
    if named is not None and args.n_tasks == 1:
        print(
            totals_text(
                *(float(np.sum(ev.metrics.get(name, 0.0))) for name in ("elec_wh", "heat_wh", "draw_l", "cold_l"))
            )
        )
    if episode.continuing:
        print(f"what it knew of the draws: {knowledge_text(knows)}")
    print(f"{'metric':<16} {'mean':>10} {'median':>10} {'p95':>10}")
    for name in (
        "heat_wh",
        "elec_wh",
        "on_steps",
        "episode_return",
        "regret",
        "excess_heat_wh",
    ) + scenario.summary_metrics:
        if name + "_mean" not in summary:
            continue
        print(
            f"{name:<16} {summary[name + '_mean']:>10.4g} {summary[name + '_median']:>10.4g} {summary[name + '_p95']:>10.4g}"
        )
    if scenario.regret_as_share and "regret_mean" in summary:
        share = regret_share(summary["regret_mean"], ev["optimal_return"])
        print(
            "regret / mean |optimal return|: "
            + ("n/a (the optimum's mean return is 0)" if share is None else f"{100 * share:.2f}%")
        )
    if episode.continuing:
        print(f"legionella_ok    {summary['legionella_ok_rate']:.3f}")
    else:
        print(f"on_target rate   {summary['on_target_rate']:.3f}")
    if args.out:
        if Path(args.out).suffix == ".json":
            write_table(Path(args.out), [summary])
        else:
            n = args.n_tasks
            rows = [
                dict(
                    t0_c=float(tasks.t0_c[i]),
                    target_c=float(tasks.target_c[i]),
                    deadline_steps=int(tasks.deadline_steps[i]),
                    **({name: float(getattr(params, name)[i]) for name in TANK_COLUMNS} if per_task_tanks else {}),
                    **{k: np.asarray(v).reshape(n)[i].item() for k, v in ev.metrics.items()},
                    **({} if ev.outside_domain is None else {"outside_domain": ev.outside_domain}),
                )
                for i in range(n)
            ]
            write_table(Path(args.out), rows)
        print(f"wrote {args.out}")
    return 0


def cmd_identify(args) -> int:
    check_output_path(args.out)
    base = parse_params(args)
    try:
        base = validate_params(base.replace(power_on_w=args.power_w, eta=args.eta))
    except ValueError as err:
        raise ValueError(f"--power-w / --eta: {err}") from None
    started = time.time()
    trace = read_trace(args.trace, args.dt_s, temp_unit=args.temp_unit, time_unit=args.time_unit)
    rows = trace["temp_c"].size
    if rows >= 100_000 and not args.no_progress:
        print(f"read {rows:,} samples from {args.trace} in {time.time() - started:.1f} s; fitting")
    relay = trace["relay"]
    if args.invert_relay:
        relay = 1.0 - relay
    ambient = args.ambient_c if args.ambient_c is not None else trace["ambient_c"]
    fit = identify(
        trace["temp_c"],
        relay,
        dt_s=trace["dt_s"],
        ambient_c=ambient,
        check_fit=not args.no_fit_check,
        progress=rows >= 100_000 and not args.no_progress,
    )
    params = fit.params(base)
    print(
        f"identified from {args.trace}: {fit.samples} valid samples ({trace['missing']} missing) in {fit.segments} "
        f"stretch(es), dt {fit.dt_s:g} s, residual std {fit.residual_std_c:.3f} C, {time.time() - started:.1f} s"
    )
    print(f"loss_factor     {fit.loss_factor:.6g} +- {fit.loss_factor_se:.2g}   (hA*dt/(m*cp) per step)")
    print(f"heat_rise_c     {fit.heat_rise_c:.6g} +- {fit.heat_rise_c_se:.2g}   (C per on-step)")
    print(
        f"ambient_c       {fit.ambient_c:.4g}" + ("   (given)" if fit.ambient_given else f" +- {fit.ambient_c_se:.2g}")
    )
    print(
        f"HeaterParams with the rated power {args.power_w:g} W and eta {args.eta:g}: mass_kg {float(params.mass_kg):.4g} "
        f"(effective), h_w_per_m2_k {float(params.h_w_per_m2_k):.4g} (area {float(params.area_m2):g} m2), "
        f"time constant {float(params.dt_s) / fit.loss_factor / 3600:.1f} h"
    )
    out = {
        "params": {name: float(getattr(params, name)) for name in PARAM_FIELDS},
        "fit": fit.summary(),
        "trace": str(args.trace),
    }
    atomic_write_text(Path(args.out), json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out} (use it with --param-file in simulate, evaluate and train)")
    return 0


# The example log's tank: a 150 L, 3 kW home tank losing 2 W/K in an 18 degC room.
EXAMPLE_TANK = dict(mass_kg=150.0, h_w_per_m2_k=2.0 / 1.5, power_on_w=3000.0, ambient_c=18.0, eta=0.95)


def cmd_example_log(args) -> int:
    """Write a log to try `jaxheat identify` on: a thermostat (on below 55, off above 60 degC)
    on EXAMPLE_TANK, read by a sensor with 0.3 degC noise in 0.5 degC steps, 5% rows lost."""
    from jaxheat.episode.reference import thermostat_log

    check_output_path(args.out)
    steps = int(round(args.days * 86400.0 / 120.0))
    if not 1 <= args.days <= 366:
        raise ValueError(f"--days must be in [1, 366], got {args.days:g}")
    log = thermostat_log(dict(EXAMPLE_TANK), steps=steps, t0_c=15.0, seed=args.seed)
    lines = ["time_s,temp_c,relay"]
    for k, (temp, relay) in enumerate(zip(log["temp_c"], log["relay"])):
        lines.append(f"{k * 120},{'' if np.isnan(temp) else f'{temp:.1f}'},{'' if np.isnan(relay) else int(relay)}")
    atomic_write_text(Path(args.out), "\n".join(lines) + "\n")
    print(
        f"wrote {args.out}: {steps} rows of 120 s ({args.days:g} day(s)) of a thermostat on a 150 L, 3 kW tank losing "
        f"2 W/K in an 18 C room; try: jaxheat identify {args.out} --power-w 3000 --ambient-c 18"
    )
    return 0


class _Given(argparse.Action):
    """Stores the value and notes that it was given (``<dest>_given``), unlike its default."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        setattr(namespace, f"{self.dest}_given", True)


def build_parser() -> argparse.ArgumentParser:
    """The ``jaxheat`` parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="jaxheat", description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument("--version", action="version", version=f"jaxheat {__version__}")
    sub = parser.add_subparsers(dest="command")

    p = sub.add_parser(
        "simulate",
        help="run one episode and print its trajectory and totals",
        description="Run one episode and print its trajectory and totals.",
        formatter_class=HelpFormatter,
    )
    _add_controller_args(p, "bang-bang")
    p.add_argument("--t0", type=float, default=20.0, help="start temperature, degC")
    p.add_argument("--target", type=float, default=60.0, help="target temperature, degC")
    p.add_argument("--deadline", type=count, default=60, help="deadline, steps of dt_s (at most 100000)")
    p.add_argument("--out", help="write the trajectory (.csv or .json): step, steps_left, temp_c, action, reward")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser(
        "evaluate",
        help="evaluate a controller on random tasks, with the gap to the optimum",
        description="Evaluate a controller on random tasks (T0 10-30 degC, target 40-80 degC, "
        "D 30-90 steps) with the gap to the exact optimum.",
        formatter_class=HelpFormatter,
    )
    _add_controller_args(p, "bang-bang")
    p.add_argument("--n-tasks", type=count, default=1000, action=_Given, help="number of random tasks")
    add_scenario_args(p)
    p.add_argument(
        "--tasks",
        metavar="SPEC",
        default=None,
        help="tasks the scenario names, instead of --n-tasks random ones (`jaxheat scenarios` lists "
        "them), e.g. --scenario daily --tasks week:4:W (a real VDI 4655 week) or draws:FILE.csv",
    )
    p.add_argument(
        "--draws",
        metavar="FILE.csv",
        default=None,
        help="a household's draws as litres per minute (a 'litres' column, one row per minute, the "
        "OCHRE validation's format), summed into the scenario's steps and run as one continuing "
        "task: --tasks minutes:FILE.csv (daily scenarios)",
    )
    p.add_argument(
        "--information",
        choices=information_names(),
        default=None,
        help="what the heuristics know of the draws (daily scenarios): oracle (the task's own draws ahead, "
        "a bound), history or forecast (a forecaster's draws from the past alone); a PPO policy reads "
        "what it was trained on (default: the scenario's)",
    )
    p.add_argument("--out", help="write per-task metrics (.csv) or the summary (.json)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (shown on a terminal otherwise)")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser(
        "identify",
        help="fit a tank's loss factor, heat rise and ambient from a logged trace",
        description="Fit loss_factor, heat_rise_c and (unless given) ambient_c from a CSV trace of "
        "temperature samples and relay states at a fixed dt (jaxheat.plants.identify), and write "
        "HeaterParams for --param-file.",
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "trace",
        help="CSV with a header: temp_c, relay (0/1), optional ambient_c and time_s (seconds "
        "or ISO 8601 timestamps); separated by , ; or a tab; empty or nan cells are "
        "missing samples",
    )
    p.add_argument("--dt-s", type=float, default=None, help="sample interval, s (default: from time_s, else 120)")
    p.add_argument(
        "--temp-unit",
        choices=("C", "F", "K"),
        default=None,
        help="unit of temp_c and ambient_c in the file (default C; temperatures outside water's range "
        "are refused with the unit they look like)",
    )
    p.add_argument(
        "--time-unit",
        choices=("s", "min", "ms"),
        default=None,
        help="unit of a numeric time column (default s; a step under 5 s or over 6 h is refused "
        "with the unit it looks like)",
    )
    p.add_argument("--invert-relay", action="store_true", help="the relay column logs 1 for off and 0 for on")
    p.add_argument(
        "--no-fit-check",
        action="store_true",
        help="accept a fit whose residual is far above the sensor noise (a log with draws in it)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress on large traces")
    p.add_argument(
        "--ambient-c",
        type=float,
        default=None,
        help="known ambient temperature, degC (default: the ambient_c column, else fitted)",
    )
    p.add_argument("--power-w", type=float, default=6000.0, help="the heater's rated power, W (its label)")
    p.add_argument("--eta", type=float, default=0.95, help="share of the power that heats the water")
    p.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="other HeaterParams fields of the written params (reward weights, band)",
    )
    p.add_argument("--out", default="tank.json", help="JSON of the fitted HeaterParams and the fit")
    p.set_defaults(func=cmd_identify)

    p = sub.add_parser(
        "example-log",
        help="write a log to try identify on: a thermostat on a 150 L, 3 kW tank",
        description="Write a CSV log (time_s, temp_c, relay every 120 s) of a thermostat (55-60 degC) on a "
        "150 L, 3 kW tank losing 2 W/K in an 18 degC room, read by a noisy sensor (0.3 degC, in 0.5 degC "
        "steps, 5%% of rows lost): what `jaxheat identify` reads.",
        formatter_class=HelpFormatter,
    )
    p.add_argument("out", nargs="?", default="trace.csv", help="the CSV to write")
    p.add_argument("--days", type=float, default=3.0, help="days of logging (1-366)")
    p.add_argument("--seed", type=int, default=0, help="the sensor's noise and lost rows")
    p.set_defaults(func=cmd_example_log)

    sub.add_parser(
        "control",
        help="run a controller in a home: an MQTT service seen by Home Assistant, with a "
        "safety guard (jaxheat control --help; NumPy and paho-mqtt only)",
        add_help=False,
    )

    p = sub.add_parser(
        "scenarios",
        help="list the registered scenarios (jaxheat.scenarios)",
        description="List the registered scenarios: built-in, from entry points in the group "
        "jaxheat.scenarios, or registered at run time.",
        formatter_class=HelpFormatter,
    )
    p.set_defaults(func=cmd_scenarios)

    add_fleet_parser(sub, HelpFormatter)
    add_train_parser(sub)
    add_export_parser(sub)
    add_reproduce_parser(sub, HelpFormatter)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["control"]:
        from jaxheat.apps.home.cli import main as control_main

        return control_main(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:  # Ctrl-C: one line; what was written atomically is whole, the rest is not written
        print("interrupted", file=sys.stderr)
        return 130
    except (OSError, ValueError, MemoryError) as err:  # one line a user can act on (error_line)
        raise SystemExit(error_line(err)) from None


if __name__ == "__main__":
    sys.exit(main())

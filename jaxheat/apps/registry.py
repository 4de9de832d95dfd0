"""The one controller registry: name -> constructor and the options it reads.

The command line builds its ``--controller`` choices and option flags from here, and the
option defaults come from the controllers' own configs (``MctsConfig``), so the two cannot
drift apart.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable

from jaxheat import controllers
from jaxheat.controllers.mcts import LEAVES, POLICIES, MctsConfig, MctsPlanner
from jaxheat.controllers.ucb_mcts import UcbMcts
from jaxheat.core.io import os_error_text
from jaxheat.core.memory import MEMORY_ENV
from train.checkpoint import load_policy

_MCTS = {f.name: f.default for f in dataclasses.fields(MctsConfig)}
_MPC = {f.name: f.default for f in dataclasses.fields(controllers.ForecastMPC)}


@dataclass(frozen=True)
class Option:
    """A controller option: its flag, type, default and help (argparse's vocabulary)."""

    flag: str
    type: Any
    default: Any
    help: str
    choices: tuple | None = None

    @property
    def dest(self) -> str:
        return self.flag.lstrip("-").replace("-", "_")


def error_line(err: BaseException) -> str | None:
    """The one line the command line prints for an error a user can act on (a path, an input
    outside its range, memory), or None for a bug, whose traceback says more."""
    if isinstance(err, OSError):  # unreadable or unwritable paths, a full disk: naming the path
        return f"error: {os_error_text(err)}"
    if isinstance(err, ValueError):  # checks of the library's inputs, which name the field and its range
        return f"error: {err}"
    if isinstance(err, MemoryError):
        return (
            f"error: out of memory: the work did not fit in what this process may use "
            f"(ulimit -v, the container's limit, the machine's memory); use fewer tasks, or set "
            f"${MEMORY_ENV} lower so the evaluation runs in smaller chunks"
        )
    return None


def count(text: str) -> int:
    """A whole number from the command line, in any notation: ``1000``, ``1e6``, ``2.0``
    (as --total-timesteps takes it); argparse names the flag when it is not one."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number (1000 or 1e6), got {text!r}") from None
    if not math.isfinite(value) or value != int(value):
        raise argparse.ArgumentTypeError(f"must be a whole number (1000 or 1e6), got {text!r}")
    return int(value)


OPTIONS = {
    option.dest: option
    for option in (
        Option("--actions", str, None, "for --controller actions: a 0/1 string, one action per step"),
        Option("--band", float, None, "bang-bang dead band in degC (default: the params' band_c)"),
        Option("--checkpoint", str, None, "PPO run folder or checkpoint file (ppo, and mcts --leaf value)"),
        Option("--policy", str, None, "for --controller exported: a policy.npz of `jaxheat export`"),
        Option("--seed-index", count, 0, "which seed of a multi-seed PPO run"),
        Option("--simulations", count, _MCTS["num_simulations"], "MCTS simulations per decision (mcts, ucb-mcts)"),
        Option("--mcts-policy", str, _MCTS["policy"], "mctx search policy", POLICIES),
        Option("--leaf", str, _MCTS["leaf"], "MCTS leaf evaluator", LEAVES),
        Option("--rollouts", count, _MCTS["num_rollouts"], "random rollouts per leaf (--leaf random)"),
        Option("--max-depth", count, _MCTS["max_depth"], "MCTS maximum search depth (default: no limit)"),
        Option(
            "--comfort-margin",
            float,
            _MPC["comfort_margin_c"],
            "for --controller mpc: degC it plans above t_min_c (the home report uses jaxheat.scenarios.home.MPC_MARGIN_C, "
            "32, chosen on training pairs)",
        ),
        Option(
            "--comfort-scale",
            float,
            1.0,
            "for --controller causal-optimum and chance-mcts: it plans with w_comfort and w_cold_l times this (the weeks "
            "report uses jaxheat.scenarios.daily.CAUSAL_COMFORT_SCALE, 10, chosen on training households; the home report "
            "jaxheat.scenarios.home.CAUSAL_COMFORT_SCALE, 3, chosen on training pairs)",
        ),
        Option("--horizon-steps", count, _MPC["horizon_steps"], "for --controller mpc: steps each plan looks ahead"),
        Option("--replan-steps", count, _MPC["replan_steps"], "for --controller mpc: steps between its plans"),
    )
}


@dataclass(frozen=True)
class Entry:
    build: Callable[[dict], Any]  # option values (by dest) -> controller; ValueError on bad options
    options: tuple[str, ...]
    help: str


def _ppo(options: dict):
    if not options.get("checkpoint"):
        raise ValueError("this controller needs --checkpoint (a run folder from `jaxheat train` or a checkpoint file)")
    return load_policy(options["checkpoint"], options.get("seed_index", 0))


def _exported(options: dict):
    """An exported policy on NumPy, as ``jaxheat control`` runs it (through HostPolicy). One
    that serves any tank reads the evaluated params as its tank (``options["one_tank"]``)."""
    from jaxheat.policy.deploy import NumpyPolicy

    if not options.get("policy"):
        raise ValueError("--controller exported needs --policy, a policy.npz written by `jaxheat export`")
    policy = NumpyPolicy.load(options["policy"], allow_outside_domain=bool(options.get("allow_outside_domain")))
    tank = options.get("one_tank") if policy.feature_set.episode_tank else None
    if policy.feature_set.episode_tank and tank is None:
        raise ValueError(
            f"{options['policy']} serves any tank; on NumPy it reads one tank, so it cannot score a tank "
            f"per task (--tanks wide): evaluate it on one tank (without --tanks, or with --param-file "
            f"tank.json), or score the tank set with --controller ppo --checkpoint"
        )
    return controllers.HostPolicy.from_numpy(policy, tank=tank)


def _actions(options: dict):
    if not options.get("actions"):
        raise ValueError("--controller actions needs --actions, e.g. --actions 000111")
    return controllers.ActionSequence.from_string(options["actions"])


def _mcts(options: dict):
    config = MctsConfig(
        num_simulations=options["simulations"],
        policy=options["mcts_policy"],
        leaf=options["leaf"],
        num_rollouts=options["rollouts"],
        max_depth=options["max_depth"],
    )
    critic = _ppo(options).critic() if config.leaf == "value" else None
    return MctsPlanner.create(config, value_fn=critic)


CONTROLLERS: dict[str, Entry] = {
    "bang-bang": Entry(lambda o: controllers.BangBang(band_c=o.get("band")), ("band",), "the paper's baseline"),
    "optimal": Entry(lambda o: controllers.Optimal(), (), "the exact optimum (DP)"),
    "latest-start": Entry(lambda o: controllers.LatestStart(), (), "heat as late as full power allows"),
    "cheapest-steps": Entry(
        lambda o: controllers.CheapestSteps(),
        (),
        "heat in the cheapest steps left that can still deliver the heat (price-aware)",
    ),
    "thermostat": Entry(lambda o: controllers.Thermostat(), (), "on below 55 degC, off at 60 degC (what homes run)"),
    "just-in-time": Entry(lambda o: controllers.JustInTime(), (), "heat while the draws ahead need a hotter tank"),
    "mpc": Entry(
        lambda o: controllers.ForecastMPC(
            comfort_margin_c=o["comfort_margin"], horizon_steps=o["horizon_steps"], replan_steps=o["replan_steps"]
        ),
        ("comfort_margin", "horizon_steps", "replan_steps"),
        "the optimum planning on the forecaster's draws, replanned (continuing days with draws)",
    ),
    "causal-optimum": Entry(
        lambda o: controllers.CausalOptimum(comfort_scale=o["comfort_scale"]),
        ("comfort_scale",),
        "the optimum in expectation over a draw model learnt from the home's own past (continuing days with draws)",
    ),
    "chance-mcts": Entry(
        lambda o: controllers.ChanceMcts(
            num_simulations=o["simulations"],
            planner=controllers.CausalOptimum(grid_size=128, comfort_scale=o["comfort_scale"]),
        ),
        ("simulations", "comfort_scale"),
        "mctx's Stochastic MuZero search on the true plant, the draws as chance from a draw model of the past, "
        "leaves valued by the causal optimum's one-node DP (any plant; bench/chance_mcts.py runs 16 simulations)",
    ),
    "always-on": Entry(lambda o: controllers.Constant(1), (), "heater always on"),
    "always-off": Entry(lambda o: controllers.Constant(0), (), "heater always off"),
    "actions": Entry(_actions, ("actions",), "a fixed open-loop action string"),
    "mcts": Entry(
        _mcts,
        ("simulations", "mcts_policy", "leaf", "rollouts", "max_depth", "checkpoint", "seed_index"),
        "mctx planner over the exact simulator",
    ),
    "ucb-mcts": Entry(
        lambda o: UcbMcts(num_simulations=o["simulations"], seed=o.get("seed", 0)),
        ("simulations",),
        "the paper's plain-Python UCB1 MCTS",
    ),
    "ppo": Entry(_ppo, ("checkpoint", "seed_index"), "a trained PPO policy"),
    "exported": Entry(_exported, ("policy",), "an exported policy.npz run on NumPy, as `jaxheat control` runs it"),
}


def describe(name: str) -> str:
    """One line of help for a controller: what it is and the options it reads."""
    entry = CONTROLLERS[name]
    flags = ", ".join(OPTIONS[dest].flag for dest in entry.options)
    return f"{name}: {entry.help}" + (f" ({flags})" if flags else "")


def build(name: str, options: dict):
    """The controller ``name`` with these option values (by dest); ``ValueError`` names what is wrong."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name].build(options)

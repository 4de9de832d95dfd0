"""The home service's controllers (``[controller] kind``), NumPy only, as parts.

A :class:`HomeController` says what it needs from the config (:data:`NEEDS`: an exported
``policy_file``, the identified ``tank_file``, day-ahead ``prices_file``, a ``schedule``
of ready-by times) and proposes the relay for a valid reading. The config checks the needs
(:func:`jaxheat.apps.home.config.parse_config`), the guard of
:class:`jaxheat.apps.home.control.Controller` overrides the proposal where safety asks.

``propose(ctx, state, ask)`` gets the :class:`jaxheat.apps.home.control.Controller` as
``ctx`` (its tank ``constants``, ``ambient_c``, ``prices_ahead``, ``policy`` and ``tank``),
the :class:`jaxheat.apps.home.control.ControlState` (a thermostat keeps its hysteresis
there) and an :class:`Ask`; it returns 1 (on) or 0 (off), and may raise (the guard then
falls back). Add one with :func:`register_home_controller`.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from jaxheat.controllers.rules import thermostat_on
from jaxheat.plants.physics import heat_needed_c, latest_start_on
from jaxheat.policy.features import cheaper_shortfall

# What a controller may need, as the config's key that gives it.
NEEDS = {
    "policy_file": "[controller] policy (the policy.npz of `jaxheat export`)",
    "tank_file": "[controller] tank (the tank.json of `jaxheat identify`)",
    "prices_file": "prices_file (a CSV of time HH:MM and price)",
    "schedule": '[[schedule]] (ready-by times and targets: ready_by = "07:00", target_c = 60)',
}
THERMOSTAT_DEADBAND_C = 5.0  # the thermostat: on below the target less this, off at the target


@dataclasses.dataclass(frozen=True)
class Ask:
    """What a controller is asked about: a valid reading and the schedule's next deadline."""

    temp_c: float
    target_c: float
    steps_left: int  # to the next ready-by time (>= 1)
    now_s: float  # Unix time of the step's start
    observation: np.ndarray | None = None  # a simulated tank's whole observation (replay), else None


@dataclasses.dataclass(frozen=True)
class HomeController:
    name: str
    needs: frozenset[str]  # keys of NEEDS
    propose: Callable  # (ctx, state, ask) -> 0 or 1
    help: str
    # Optional: prepare(ctx) -> its part (ctx.part), made once with the Controller; observe(ctx,
    # state, now_s, litres) each step before it is asked, whatever the mode (a learner of the
    # draws); check_state(ctx, state) when a saved state is loaded (ValueError on a bad one).
    prepare: Callable | None = None
    observe: Callable | None = None
    check_state: Callable | None = None


HOME_CONTROLLERS: dict[str, HomeController] = {}


def register_home_controller(controller: HomeController) -> HomeController:
    """Add a controller under its name (``[controller] kind``); its needs must be in :data:`NEEDS`."""
    unknown = sorted(set(controller.needs) - set(NEEDS))
    if unknown:
        raise ValueError(f"home controller {controller.name!r} needs {unknown}, which are not in {sorted(NEEDS)}")
    HOME_CONTROLLERS[controller.name] = controller
    return controller


def lacking(controller: HomeController, **given: bool) -> list[str]:
    """The config keys (:data:`NEEDS`' words, in its order) that ``controller`` needs and
    ``given`` (a NEEDS key -> whether the config has it) lacks."""
    return [NEEDS[need] for need in NEEDS if need in controller.needs and not given[need]]


def home_controller_names() -> tuple[str, ...]:
    return tuple(HOME_CONTROLLERS)


def home_controller(name: str) -> HomeController:
    """The registered controller of that name (a ValueError lists the names)."""
    if name not in HOME_CONTROLLERS:
        raise ValueError(f"[controller] kind must be one of {list(HOME_CONTROLLERS)}, got {name!r}")
    return HOME_CONTROLLERS[name]


def thermostat(ctx, state, ask: Ask) -> int:
    """:func:`jaxheat.controllers.rules.thermostat_on` from ``target - 5 K`` to the target."""
    state.thermostat_on = bool(
        thermostat_on(ask.temp_c, ask.target_c - THERMOSTAT_DEADBAND_C, ask.target_c, state.thermostat_on)
    )
    return int(state.thermostat_on)


def latest_start(ctx, state, ask: Ask) -> int:
    """:func:`jaxheat.plants.physics.latest_start_on` on the identified tank's constants."""
    loss, rise = ctx.constants
    return int(latest_start_on(ask.temp_c, ask.target_c, ctx.ambient_c, float(ask.steps_left), loss, rise, np))


def cheapest_steps(ctx, state, ask: Ask) -> int:
    """Meet the target, heating in the cheapest steps before the deadline: on when the
    cheaper later steps (:func:`jaxheat.policy.features.cheaper_shortfall`, at the day-ahead
    prices) cannot deliver the heat still needed, less half of this step's."""
    loss, rise = ctx.constants
    steps = ask.steps_left
    j = np.arange(steps)
    price = ctx.prices_ahead(ask.now_s, steps)
    heat = rise * (1.0 - loss) ** (steps - 1.0 - j)  # at the deadline
    needed = heat_needed_c(ask.temp_c, ask.target_c, ctx.ambient_c, float(steps), loss)
    shortfall, _ = cheaper_shortfall(needed, price, heat, j > 0, price[0], heat[0], np)
    return int(shortfall > 0)


def exported_policy(ctx, state, ask: Ask) -> int:
    """An exported policy (:class:`jaxheat.policy.deploy.NumpyPolicy`) on ``[T, target, Ta,
    steps left]``, or on the simulated tank's whole observation in replay."""
    obs = (
        np.array([ask.temp_c, ask.target_c, ctx.ambient_c, float(ask.steps_left)], np.float32)
        if ask.observation is None
        else np.asarray(ask.observation, np.float32)
    )
    policy = ctx.policy
    return int(policy.act(obs, tank=ctx.tank) if policy.feature_set.episode_tank else policy.act(obs))


def causal_planner(ctx):
    """:class:`jaxheat.apps.home.planner.HomePlanner` on the identified tank."""
    from jaxheat.apps.home.planner import HomePlanner

    return HomePlanner(ctx.tank, ctx.config.dt_s, comfort_scale=ctx.config.comfort_scale)


def causal_observe(ctx, state, now_s: float, litres: float) -> None:
    state.draw_model = ctx.part.observe(state.draw_model, now_s, litres)


def causal_check(ctx, state) -> None:
    if state.draw_model is not None:
        ctx.part.load(state.draw_model)


def causal_optimum(ctx, state, ask: Ask) -> int:
    """:meth:`jaxheat.apps.home.planner.HomePlanner.act`: the causal optimum at the reading."""
    return ctx.part.act(state.draw_model, ask.now_s, ask.temp_c, ctx.prices_ahead)


register_home_controller(
    HomeController(
        "policy",
        frozenset({"policy_file", "schedule"}),
        exported_policy,
        "an exported policy (jaxheat export) on [T, target, Ta, steps left]",
    )
)
THERMOSTAT = register_home_controller(
    HomeController(
        "thermostat", frozenset(), thermostat, "on below the target less 5 K, off at the target (hysteresis)"
    )
)
register_home_controller(
    HomeController(
        "latest-start",
        frozenset({"tank_file", "schedule"}),
        latest_start,
        "off until the latest start that still reaches the target by the ready-by time",
    )
)
register_home_controller(
    HomeController(
        "cheapest-steps",
        frozenset({"tank_file", "schedule", "prices_file"}),
        cheapest_steps,
        "the target by the ready-by time, heating in the cheapest steps at the day-ahead prices",
    )
)
register_home_controller(
    HomeController(
        "causal-optimum",
        frozenset({"tank_file", "prices_file"}),
        causal_optimum,
        "the optimum in expectation over a draw model it learns from the litres topic, replanned daily",
        prepare=causal_planner,
        observe=causal_observe,
        check_state=causal_check,
    )
)

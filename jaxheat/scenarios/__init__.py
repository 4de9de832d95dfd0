"""Scenarios as registered parts: ``register(name, ...)`` and ``make(name)``.

A scenario (:class:`jaxheat.scenarios.base.Scenario`) gives its params, its training task
distribution and the tank sets it trains on, its held-out tasks, its observation (feature
set) and reward (the weights in its params), its PPO recipe and its report. The command
line (``train``, ``evaluate``, ``reproduce``, ``scenarios``), the Gymnasium ids and
``make demo`` read this registry; nothing outside this package knows a scenario by name.

Entries are lazy: a name maps to ``"module:attribute"`` and the module loads on
``make``, so ``import jaxheat`` (and the NumPy-only ``jaxheat.policy.deploy``) loads no JAX.
Besides the built-in ones (``paper``, ``tariff``, ``daily``) a user's scenario reaches
the command line

* from a package's entry point in the group ``jaxheat.scenarios``
  (``my_scenario = "my_package.module:SCENARIO"``), or
* as ``--scenario my_package.module:SCENARIO``, or
* by ``jaxheat.scenarios.register("mine", scenario)`` in a running program.

Tank sets (``paper``: the one tank of the params; ``wide``: a tank per episode from
``jaxheat.TankDistribution()``) are registered here the same way (:func:`tank_set`).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

ENTRY_POINT_GROUP = "jaxheat.scenarios"


@dataclass(frozen=True)
class Registration:
    """A registry entry: the scenario (or ``"module:attribute"`` to load it from), a one-line
    summary shown without loading it, and whether ``make demo`` runs it."""

    target: Any
    summary: str = ""
    demo: bool = False
    gym_id: str | None = None


_SCENARIOS: dict[str, Registration] = {}
_TANK_SETS: dict[str, Registration] = {}
_LOADED: dict[str, Any] = {}
_entry_points_read = False


def register(
    name: str, scenario, *, summary: str = "", demo: bool = False, gym_id: str | None = None, replace: bool = False
) -> None:
    """Register ``scenario`` (a :class:`Scenario`, or ``"module:attribute"`` for a lazy entry)
    under ``name``; ``demo``: ``make demo`` runs it; ``gym_id``: ``import jaxheat`` registers it
    with Gymnasium under that id. ``ValueError`` if the name is taken (unless ``replace``)."""
    if not isinstance(name, str) or not name or ":" in name:
        raise ValueError(f"a scenario name is a non-empty string without ':', got {name!r}")
    if name in _SCENARIOS and not replace:
        raise ValueError(f"scenario {name!r} is registered already (pass replace=True to replace it)")
    if not isinstance(scenario, str):
        _check_scenario(scenario, name)
        summary = summary or scenario.summary
        gym_id = gym_id or scenario.gym_id
    _SCENARIOS[name] = Registration(scenario, summary, demo, gym_id)
    _LOADED.pop(name, None)


def unregister(name: str) -> None:
    """Remove a scenario (e.g. one a test registered)."""
    _SCENARIOS.pop(name, None)
    _LOADED.pop(name, None)


def _read_entry_points() -> None:
    global _entry_points_read
    if _entry_points_read:
        return
    _entry_points_read = True
    from importlib.metadata import entry_points

    for point in entry_points(group=ENTRY_POINT_GROUP):
        if point.name not in _SCENARIOS:
            _SCENARIOS[point.name] = Registration(point.value, f"from the entry point {point.value}")


def names() -> tuple[str, ...]:
    """The registered scenario names (built-in, entry points, registered at run time)."""
    _read_entry_points()
    return tuple(_SCENARIOS)


def demo_names() -> tuple[str, ...]:
    """The scenarios ``make demo`` runs, in order."""
    return tuple(name for name in names() if _SCENARIOS[name].demo)


def gym_ids() -> dict[str, str]:
    """``{gym id: scenario name}`` of the registered scenarios that have one (none is loaded)."""
    return {entry.gym_id: name for name, entry in _SCENARIOS.items() if entry.gym_id}


def summary(name: str) -> str:
    _read_entry_points()
    return _SCENARIOS[name].summary if name in _SCENARIOS else ""


def _load(target: str, what: str):
    module_name, sep, attribute = target.partition(":")
    if not sep or not module_name or not attribute:
        raise ValueError(f"{what} must be a registered name or 'package.module:NAME', got {target!r}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"{what} {target!r}: cannot import {module_name} ({err})") from None
    try:
        return getattr(module, attribute)
    except AttributeError:
        raise ValueError(f"{what} {target!r}: {module_name} has no {attribute!r}") from None


def _check_scenario(scenario, name: str):
    from jaxheat.scenarios.base import Scenario

    if not isinstance(scenario, Scenario):
        raise ValueError(
            f"scenario {name!r} is a {type(scenario).__name__}, not a jaxheat.scenarios.Scenario "
            f"('package.module:NAME' imports that module, running its code, and takes its NAME)"
        )
    return scenario


def make(name: str):
    """The scenario registered as ``name``, or loaded from ``"package.module:NAME"``;
    ``ValueError`` lists the registered names."""
    if isinstance(name, str) and name in _LOADED:
        return _LOADED[name]
    _read_entry_points()
    if not isinstance(name, str):
        raise ValueError(f"scenario must be a name, got {name!r}")
    if name in _SCENARIOS:
        target = _SCENARIOS[name].target
        scenario = _check_scenario(_load(target, f"scenario {name!r}") if isinstance(target, str) else target, name)
    elif ":" in name:
        scenario = _check_scenario(_load(name, "scenario"), name)
    else:
        raise ValueError(f"scenario must be one of {', '.join(names())} (or 'package.module:NAME'), got {name!r}")
    _LOADED[name] = scenario
    return scenario


def with_features(features: str) -> tuple[str, ...]:
    """The registered scenarios whose PPO features are ``features`` (each is loaded)."""
    found = []
    for name in names():
        try:
            if make(name).features == features:
                found.append(name)
        except (ValueError, TypeError):
            continue
    return tuple(found)


def register_tank_set(name: str, tank_set, *, summary: str = "", replace: bool = False) -> None:
    """Register a :class:`jaxheat.scenarios.base.TankSet` (or ``"module:attribute"``) as ``name``."""
    if name in _TANK_SETS and not replace:
        raise ValueError(f"tank set {name!r} is registered already (pass replace=True to replace it)")
    _TANK_SETS[name] = Registration(tank_set, summary or ("" if isinstance(tank_set, str) else tank_set.help))
    _LOADED.pop("tanks:" + name, None)


def tank_set_names() -> tuple[str, ...]:
    return tuple(_TANK_SETS)


def tank_set(name: str):
    """The tank set registered as ``name``; ``ValueError`` lists the names."""
    key = "tanks:" + str(name)
    if key in _LOADED:
        return _LOADED[key]
    if name not in _TANK_SETS:
        raise ValueError(f"tanks must be one of {', '.join(_TANK_SETS)}, got {name!r}")
    target = _TANK_SETS[name].target
    found = _load(target, f"tank set {name!r}") if isinstance(target, str) else target
    _LOADED[key] = found
    return found


def __getattr__(name: str):  # Scenario and TankSet without loading JAX at import
    if name in ("Scenario", "TankSet", "ReproduceSpec"):
        from jaxheat.scenarios import base

        return getattr(base, name)
    raise AttributeError(f"module 'jaxheat.scenarios' has no attribute {name!r}")


register(
    "paper",
    "jaxheat.scenarios.paper:SCENARIO",
    demo=True,
    summary="the paper's tasks: heat the paper's tank from T0 10-30 C to a target of 40-80 C by a deadline of "
    "30-90 steps",
)
register(
    "tariff",
    "jaxheat.scenarios.tariff:SCENARIO",
    demo=True,
    gym_id="jaxheat/TariffHeater-v0",
    summary="the home tank overnight (19:00 to 07:00) on real 2018 day-ahead prices, with the prices to 07:00 "
    "in the observation; reward in EUR (jaxheat.scenarios.tariff)",
)
register(
    "daily",
    "jaxheat.scenarios.daily:SCENARIO",
    demo=True,
    gym_id="jaxheat/DailyHeater-v0",
    summary="the home tank run all day on hot-water draw days, with the time of day and 6 hours of draws "
    "ahead in the observation; comfort below 45 C (jaxheat.scenarios.daily)",
)
register(
    "weeks",
    "jaxheat.scenarios.daily:WEEKS_SCENARIO",
    summary="the home tank for two weeks of a household in a row, with only the past draws in the observation "
    "(the last 24 h and a week ago); tempered draws (jaxheat.scenarios.daily)",
)
# Not in make demo: a demo-sized home run (one PPO seed of 164k steps of its 4M) learns nothing a
# newcomer should read, and it was the demo's longest report (docs/results.md).
register(
    "home",
    "jaxheat.scenarios.home:SCENARIO",
    summary="a home tank per episode (constants as identified), 2018 day-ahead prices 12 h ahead, two weeks of "
    "a household with only the past draws in the observation; reward in EUR (jaxheat.scenarios.home)",
)
register(
    "daily-stratified",
    "jaxheat.scenarios.daily:STRATIFIED",
    summary="the daily scenario on a 12-node stratified home tank (jaxheat.plants.stratified)",
)
register(
    "daily-heat-pump",
    "jaxheat.scenarios.daily:HEAT_PUMP",
    summary="the daily scenario on a heat pump water heater (jaxheat.plants.heatpump)",
)
register(
    "daily-heat-pump-modes",
    "jaxheat.scenarios.daily:HEAT_PUMP_MODES",
    summary="the daily heat pump with three actions (off, compressor, element), rewarded on metered electricity "
    "(jaxheat.plants.heatpump.HeatPumpModeParams)",
)
register(
    "tariff-stratified",
    "jaxheat.scenarios.tariff:STRATIFIED",
    summary="the tariff scenario on a 12-node stratified home tank (jaxheat.plants.stratified)",
)
register(
    "tariff-heat-pump",
    "jaxheat.scenarios.tariff:HEAT_PUMP",
    summary="the tariff scenario on a heat pump water heater (jaxheat.plants.heatpump)",
)
register_tank_set("paper", "jaxheat.scenarios.tanks:ONE_TANK", summary="every episode on the one tank of the params")
register_tank_set(
    "wide",
    "jaxheat.scenarios.tanks:WIDE",
    summary="a tank per episode from jaxheat.TankDistribution() (mass 30-300 kg, hA 0.5-150 W/K, 1-6 kW, "
    "ambient 0-30 C)",
)
register_tank_set(
    "home",
    "jaxheat.scenarios.home:HOME_TANK_SET",
    summary="a home tank per episode (80-300 L, h*A 1-4 W/K, 1.5-4.5 kW, indoors at 15-25 C), its constants "
    "told with identify's error (jaxheat.scenarios.home)",
)

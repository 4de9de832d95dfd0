"""The fleet controllers by name (the command line's ``--controller``), and the shadow price's dual ascent."""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from jaxheat.fleet.controllers import (
    Coordinated,
    EventResponse,
    FleetController,
    PriceAware,
    ShadowPrice,
    Thermostats,
)
from jaxheat.fleet.homes import Fleet
from jaxheat.fleet.run import run_fleet
from jaxheat.fleet.signals import NO_LIMIT_UNITS, FleetSignals


def shadow_prices(
    fleet: Fleet,
    homes_controller,
    signals: FleetSignals,
    days: int,
    *,
    iterations: int = 12,
    step_size: float = 0.5,
    progress: bool | None = False,
) -> tuple[FleetSignals, list[float]]:
    """Dual ascent on the feeder limit: the price broadcast to the homes rises where their
    load (uncoordinated, so a run in blocks) is over the limit and falls, to 0 at least,
    where it is under: ``lambda_t <- max(0, lambda_t + a_i * (load_t - limit_t) / limit_t)``
    with the diminishing step ``a_i = step_size / (1 + i)``. Returns the signals with the
    prices of the iterate with the fewest steps over the limit and, per iteration, those
    steps. Measured (``bench/fleet.py``): for :class:`PriceAware` homes, which answer the
    order of prices only, it does not converge: the homes herd from the priced steps into
    the next cheapest ones together, and the steps over the limit rise over iterations. The
    per-step projection of :class:`ShadowPrice` holds the limit regardless."""
    base_price = np.zeros(signals.num_steps, np.float32) if signals.price is None else np.asarray(signals.price)
    limit = np.asarray(signals.limit_units, np.float64)
    has_limit = limit < NO_LIMIT_UNITS
    shadow = np.zeros(signals.num_steps)
    over, best = [], (np.inf, shadow.copy())
    for i in range(int(iterations)):
        trial = signals.replace(price=(base_price + shadow).astype(np.float32))
        load = run_fleet(fleet, homes_controller, trial, days, progress=progress).load_units.astype(np.float64)
        excess = np.where(
            has_limit[: load.size], (load - limit[: load.size]) / np.maximum(limit[: load.size], 1.0), 0.0
        )
        over.append(float(np.sum(excess > 0)))
        if over[-1] < best[0]:
            best = (over[-1], shadow.copy())
        shadow[: load.size] = np.maximum(0.0, shadow[: load.size] + step_size / (1.0 + i) * excess)
    return signals.replace(price=(base_price + best[1]).astype(np.float32)), over


@dataclasses.dataclass(frozen=True)
class Registration:
    """A fleet controller by name: ``build(fleet, signals, days, progress) -> (controller, signals)``
    (a controller that sets prices returns the signals it runs on) and a line of help."""

    build: Callable[..., tuple[FleetController, FleetSignals]]
    help: str


_CONTROLLERS: dict[str, Registration] = {}


def register_fleet_controller(name: str, build: Callable, help: str, *, replace: bool = False) -> None:
    """Register ``build(fleet, signals, days, progress) -> (controller, signals)`` as ``name``
    (``jaxheat fleet --controllers``)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"a fleet controller's name is a non-empty string, got {name!r}")
    if name in _CONTROLLERS and not replace:
        raise ValueError(f"fleet controller {name!r} is registered already (pass replace=True to replace it)")
    _CONTROLLERS[name] = Registration(build, help)


def fleet_controller_names() -> tuple[str, ...]:
    return tuple(_CONTROLLERS)


def fleet_controller_help(name: str) -> str:
    return _CONTROLLERS[name].help


def build_controller(name: str, fleet: Fleet, signals: FleetSignals, days: int, progress: bool | None = False):
    """``(controller, signals)`` of a registered fleet controller (the shadow price's signals
    carry the prices its dual ascent found); ``ValueError`` lists the names."""
    if name not in _CONTROLLERS:
        raise ValueError(f"unknown fleet controller {name!r}; choose from {', '.join(_CONTROLLERS)}")
    return _CONTROLLERS[name].build(fleet, signals, days, progress)


def _shadow_price(fleet, signals, days, progress):
    homes = PriceAware.for_fleet(fleet)
    priced, _ = shadow_prices(fleet, homes, signals, days, progress=progress)
    return ShadowPrice(homes), priced


BASELINE = "thermostat"  # what every report measures against
register_fleet_controller(
    BASELINE,
    lambda fleet, signals, days, progress: (Thermostats(), signals),
    "every home's own 60 degC thermostat (the baseline)",
)
register_fleet_controller(
    "event",
    lambda fleet, signals, days, progress: (EventResponse(), signals),
    "CTA-2045-style event response per home (EventResponse)",
)
register_fleet_controller(
    "coordinated",
    lambda fleet, signals, days, progress: (Coordinated(), signals),
    "event response held under the limit, emptiest tanks first (Coordinated)",
)
register_fleet_controller(
    "price-aware",
    lambda fleet, signals, days, progress: (PriceAware.for_fleet(fleet), signals),
    "cheapest-steps for continuing days on the broadcast price, from the mean day (PriceAware)",
)
register_fleet_controller(
    "shadow-price",
    _shadow_price,
    "price-aware homes on a shadow price from dual ascent on the limit, held under it (shadow_prices, ShadowPrice)",
)

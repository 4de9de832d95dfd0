"""What a fleet is told, step by step: the feeder limit, demand-response events, a price and a target load."""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxheat.fleet.homes import UNIT_W, Fleet, Homes

EVENT_KINDS = ("shed", "load_up", "advanced_load_up")  # event codes 1, 2, 3 (0: no event)


@dataclasses.dataclass(frozen=True)
class Event:
    """A demand-response event: ``kind`` (:data:`EVENT_KINDS`) from ``start_h`` hours after
    the run's first midnight for ``duration_h`` hours, to ``group`` (None: every home)."""

    kind: str
    start_h: float
    duration_h: float
    group: int | None = None

    def __post_init__(self):
        if self.kind not in EVENT_KINDS:
            raise ValueError(f"Event.kind must be one of {EVENT_KINDS}, got {self.kind!r}")
        if not (np.isfinite(self.start_h) and self.start_h >= 0):
            raise ValueError(f"Event.start_h must be >= 0 hours, got {self.start_h!r}")
        if not (np.isfinite(self.duration_h) and self.duration_h > 0):
            raise ValueError(f"Event.duration_h must be > 0 hours, got {self.duration_h!r}")


@struct.dataclass
class FleetSignals:
    """Per step: the feeder limit in UNIT_W units (int32 [S]; a huge number: none), the
    event code per group (int32 [S, groups]; 0 none, else 1 + the index in EVENT_KINDS) and
    the price broadcast to every home (float32 [S] per kWh: a tariff, or a coordinator's
    shadow price; 0 by default)."""

    limit_units: Any
    event: Any
    price: Any = None
    target_units: Any = None  # int32 [S] a target load shape in UNIT_W units (NO_LIMIT_UNITS: none), or None

    @property
    def num_steps(self) -> int:
        return int(np.shape(self.limit_units)[0])


NO_LIMIT_UNITS = 2**31 - 1


def parse_event(text: str, group: int | None = None) -> Event:
    """``KIND@START_H:DURATION_H`` (``shed@17:2``), optionally ``...:GROUP``."""
    try:
        kind, _, times = text.partition("@")
        parts = times.split(":")
        start, duration = float(parts[0]), float(parts[1])
        grp = int(parts[2]) if len(parts) > 2 else group
        if len(parts) > 3:
            raise ValueError
    except (ValueError, IndexError):
        raise ValueError(
            f"an event is KIND@START_H:DURATION_H[:GROUP] (kind one of {EVENT_KINDS}), e.g. shed@17:2, got {text!r}"
        ) from None
    return Event(kind, start, duration, grp)


def fleet_signals(
    fleet: Fleet, days: int, *, limit_w=None, events: Sequence[Event] = (), price=None, target_w=None
) -> FleetSignals:
    """The fleet's signals over ``days`` days: ``limit_w`` (W: None for none, a number, or one
    per step, ``inf`` where there is none), ``events`` (later events override earlier ones
    where they overlap), ``price`` (per kWh, a number or one per step; default 0) and
    ``target_w`` (a load shape to follow, W per step, ``inf`` where there is none; see
    :class:`Tracking`)."""
    dt = float(np.asarray(fleet.params.dt_s))
    steps = int(days) * fleet.steps_per_day
    limit = _units_per_step("limit_w", limit_w, steps)
    target = None if target_w is None else _units_per_step("target_w", target_w, steps).astype(np.int32)
    event = np.zeros((steps, fleet.num_groups), np.int32)
    for e in events:
        if e.group is not None and not 0 <= e.group < fleet.num_groups:
            raise ValueError(
                f"Event.group must be in [0, {fleet.num_groups}) for a fleet of {fleet.num_groups} "
                f"groups (or None: all), got {e.group}"
            )
        first = int(round(e.start_h * 3600.0 / dt))
        last = min(steps, first + max(1, int(round(e.duration_h * 3600.0 / dt))))
        cols = slice(None) if e.group is None else slice(e.group, e.group + 1)
        event[first:last, cols] = 1 + EVENT_KINDS.index(e.kind)
    price = np.broadcast_to(np.asarray(0.0 if price is None else price, np.float64), (steps,))
    if not np.all(np.isfinite(price)):
        raise ValueError("price must be finite at every step")
    return FleetSignals(
        limit_units=limit.astype(np.int32), event=event, price=price.astype(np.float32), target_units=target
    )


def _units_per_step(name: str, watts, steps: int) -> np.ndarray:
    """W (a number or one per step; None or inf: none) as whole UNIT_W units per step (int64)."""
    if watts is None:
        return np.full(steps, NO_LIMIT_UNITS, np.int64)
    try:
        watts = np.broadcast_to(np.asarray(watts, np.float64), (steps,))
    except ValueError:
        raise ValueError(
            f"{name} must be a number of W or one per step of the {steps}, got shape {np.shape(watts)}"
        ) from None
    if np.any(np.isnan(watts)) or np.any(watts < 0):
        raise ValueError(
            f"{name} must be a number of W >= 0 (inf: none), or one per step of the {steps}, got "
            f"{watts[np.isnan(watts) | (watts < 0)][:3]}"
        )
    return np.where(np.isinf(watts), NO_LIMIT_UNITS, np.minimum(np.floor(watts / UNIT_W), NO_LIMIT_UNITS)).astype(
        np.int64
    )


@struct.dataclass
class Now:
    """What a fleet controller reads of the signals at a step."""

    limit_units: Any  # int32 scalar
    event: Any  # int32 per home: the event code of its group
    time_step: Any  # int32 scalar
    price: Any = None  # float32 [S] the whole price signal (a controller looks ahead from time_step)
    target_units: Any = None  # int32 scalar, the target load now (NO_LIMIT_UNITS: none)


def signals_now(signals: FleetSignals, homes: Homes, time_step) -> Now:
    t = jnp.clip(time_step, 0, signals.num_steps - 1)
    price = jnp.zeros(signals.num_steps, jnp.float32) if signals.price is None else jnp.asarray(signals.price)
    target = jnp.int32(NO_LIMIT_UNITS) if signals.target_units is None else jnp.asarray(signals.target_units)[t]
    return Now(
        limit_units=jnp.asarray(signals.limit_units)[t],
        event=jnp.asarray(signals.event)[t][homes.group],
        time_step=time_step,
        price=price,
        target_units=target,
    )

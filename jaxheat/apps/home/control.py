"""The home service's decision core, NumPy only: a controller behind a safety guard.

Every step of ``dt_s`` it takes the latest tank reading and decides the relay:

1. **The reading** is valid when it is finite, inside (-10, 100) degC and no more than
   ``max_rise_c`` above nor ``max_fall_c`` below the last valid reading or the reading just
   before it (a step of the sensor's level that the next reading confirms is accepted, so
   one bad reading never latches the fallback); a reading older than ``stale_steps * dt``
   counts as none.
2. **The controller** proposes on or off: an exported policy (``NumpyPolicy`` on the
   observation ``[T, target, Ta, steps to the next ready-by time]``), latest-start on the
   identified tank's constants (:func:`jaxheat.plants.physics.latest_start_on`), cheapest-steps at
   the day-ahead prices (:func:`jaxheat.policy.features.cheaper_shortfall`) or the thermostat.
   Home Assistant's mode picks it: ``eco`` the configured controller, ``performance`` the
   thermostat at the target, ``off`` off.
3. **The guard**, in this order: when the controller raised, the fallback thermostat on
   the reading (on below ``fallback_low_c``, off above ``fallback_high_c``); with no valid
   reading the relay is on, so the heater's own thermostat (in series with the relay, as
   in every immersion heater) regulates the tank; at or above ``max_temp_c`` (the last
   valid reading) the relay is off, whatever proposed it; then the minimum on and off
   times hold the relay as it is.

:class:`ControlState` is everything a restart needs (JSON); :meth:`Controller.step` is
pure given it, so the service, the open-loop replay and the closed-loop replay share it.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import io
import json
import math
from pathlib import Path

import numpy as np

from jaxheat.apps.home.config import ServiceConfig
from jaxheat.plants.physics import heat_needed_c, latest_start_on
from jaxheat.policy.features import cheaper_shortfall, tank_constants

PLAUSIBLE_C = (-10.0, 100.0)  # a water temperature a sensor can report
# What the service reads of a tank: its constants (jaxheat.policy.features.tank_constants), ambient and power.
TANK_FIELDS = (
    "mass_kg",
    "cp_j_per_kg_k",
    "h_w_per_m2_k",
    "area_m2",
    "dt_s",
    "eta",
    "power_on_w",
    "ambient_c",
    "alpha_per_j",
    "beta_per_c",
)
DEFAULT_AMBIENT_C = 20.0


@dataclasses.dataclass
class ControlState:
    """What the controller carries from step to step (and over a restart)."""

    relay: int = 0
    switched_at_s: float | None = None  # when the relay last changed
    last_temp_c: float | None = None  # the last valid reading
    last_valid_at_s: float | None = None
    last_reading_c: float | None = None  # the reading before this one, valid or not (when finite)
    thermostat_on: bool = False  # the hysteresis of the (fallback) thermostat
    mode: str = "eco"  # Home Assistant's mode: eco, performance, off
    target_override_c: float | None = None  # a target set from Home Assistant
    day: str = ""  # the local date today's totals are for
    energy_today_wh: float = 0.0
    cost_today: float = 0.0
    steps: int = 0

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=1)

    @classmethod
    def from_json(cls, text: str) -> "ControlState":
        data = json.loads(text)
        fields = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in fields})


@dataclasses.dataclass(frozen=True)
class Decision:
    relay: int  # 1: on, 0: off
    proposed: int | None  # what the controller asked for (None: it was not asked, or it failed)
    reason: str  # "controller", "hard maximum", "fallback: stale sensor", "min on time", ...
    temp_c: float | None  # the valid reading it used (None: none)
    target_c: float
    steps_left: int
    fallback: bool  # the thermostat fallback decided


def read_prices(path: str | None) -> dict[int, float] | None:
    """Day-ahead prices: a CSV with ``time`` (``HH:MM``) and ``price`` columns; the price of a
    step is that of the last row at or before its time of day."""
    if path is None:
        return None
    try:
        rows = list(csv.DictReader(io.StringIO(Path(path).read_text())))
    except OSError as err:
        raise ValueError(f"cannot read prices {path}: {err.strerror or err}") from None
    prices = {}
    for number, row in enumerate(rows, start=2):
        try:
            hours, minutes = str(row["time"]).split(":")
            prices[int(hours) * 3600 + int(minutes) * 60] = float(row["price"])
        except (KeyError, ValueError):
            raise ValueError(f"prices {path} row {number}: needs time (HH:MM) and price, got {row}") from None
    if not prices:
        raise ValueError(f"prices {path} has no rows")
    return prices


def read_tank(path: str | None) -> dict | None:
    """The ``params`` of a ``jaxheat identify`` tank.json (or a flat JSON of HeaterParams fields)."""
    if path is None:
        return None
    try:
        data = json.loads(Path(path).read_text())
    except OSError as err:
        raise ValueError(f"cannot read tank {path}: {err.strerror or err}") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"tank {path} is not JSON ({err})") from None
    data = data.get("params", data) if isinstance(data, dict) else data
    if not isinstance(data, dict) or not all(isinstance(v, (int, float)) for v in data.values()):
        raise ValueError(f"tank {path} must hold HeaterParams fields (the tank.json of `jaxheat identify`)")
    return {name: float(value) for name, value in data.items()}


class Controller:
    """The configured controller behind the safety guard (see the module docstring)."""

    def __init__(self, config: ServiceConfig, policy=None, tank: dict | None = None):
        self.config = config
        self.policy = policy
        self.tank = tank
        self.constants = None
        if tank is not None:
            missing = [name for name in TANK_FIELDS if name not in tank]
            if missing:
                raise ValueError(
                    f"the tank ({config.tank}) lacks {missing}: use the tank.json that `jaxheat identify` "
                    f"writes, which holds every HeaterParams field"
                )
            if abs(self.tank["dt_s"] - config.dt_s) > 1e-9:
                raise ValueError(
                    f"the tank's dt_s ({self.tank['dt_s']:g} s) is not the service's [controller] dt_s "
                    f"({config.dt_s:g} s): identify the tank at the service's step"
                )
            loss, rise, _ = tank_constants(self.tank)
            self.constants = (float(loss), float(rise))
        if config.controller == "policy" and policy is None:
            raise ValueError("the policy controller needs a policy")
        if config.controller in ("latest-start", "cheapest-steps") and self.constants is None:
            raise ValueError(f"{config.controller} needs the tank's constants ([controller] tank)")
        self.prices = read_prices(config.prices_file)
        if config.controller == "cheapest-steps" and self.prices is None:
            raise ValueError("cheapest-steps needs the day-ahead prices (prices_file)")

    def price_at(self, at_s: float) -> float | None:
        """The day-ahead file's price at a moment: the last row at or before its local time of day."""
        return None if self.prices is None else float(self.prices_ahead(at_s, 1)[0])

    def prices_ahead(self, now_s: float, num_steps: int) -> np.ndarray:
        """The day-ahead prices of the next ``num_steps`` steps from ``now_s`` (the time of day
        moves on by ``dt_s`` a step; a change of clock within them is not followed)."""
        times = np.array(sorted(self.prices), np.float64)
        values = np.array([self.prices[t] for t in sorted(self.prices)], np.float64)
        local = datetime.datetime.fromtimestamp(now_s).astimezone()
        start = local.hour * 3600 + local.minute * 60 + local.second + local.microsecond * 1e-6
        seconds = np.mod(start + np.arange(num_steps) * self.config.dt_s, 86400.0)
        return values[np.searchsorted(times, seconds, side="right") - 1]  # before the first row: the last (wraps)

    @property
    def ambient_c(self) -> float:
        return DEFAULT_AMBIENT_C if self.tank is None else float(self.tank["ambient_c"])

    @property
    def power_w(self) -> float:
        return 0.0 if self.tank is None else float(self.tank["power_on_w"])

    # -- schedule --------------------------------------------------------------------
    def deadline(self, now_s: float, state: ControlState) -> tuple[float, int]:
        """``(target_c, steps_left)`` to the next ready-by time after ``now_s`` (local time)."""
        schedule = self.config.schedule
        if not schedule:
            target = self.config.safety.fallback_high_c
            return (state.target_override_c or target), 1
        local = datetime.datetime.fromtimestamp(now_s).astimezone()
        midnight = local.replace(hour=0, minute=0, second=0, microsecond=0).timestamp()
        best = None
        for entry in schedule:
            for day in (0, 1):
                at = midnight + day * 86400 + entry.seconds
                if at > now_s and (best is None or at < best[0]):
                    best = (at, entry.target_c)
        at, target = best
        steps = max(1, math.ceil((at - now_s) / self.config.dt_s - 1e-9))
        return (state.target_override_c or target), steps

    # -- one step --------------------------------------------------------------------
    def reading_problem(self, state: ControlState, temp_c, at_s: float | None, now_s: float) -> str | None:
        safety = self.config.safety
        if temp_c is None or at_s is None:
            return "no reading"
        if now_s - at_s > safety.stale_steps * self.config.dt_s:
            return f"stale sensor (no reading for {now_s - at_s:.0f} s)"
        if not (isinstance(temp_c, (int, float)) and math.isfinite(temp_c)):
            return f"implausible reading {temp_c!r}"
        if not PLAUSIBLE_C[0] < temp_c < PLAUSIBLE_C[1]:
            return f"implausible reading {temp_c:g} C"
        before, state.last_reading_c = state.last_reading_c, float(temp_c)
        if state.last_temp_c is not None and not any(
            -safety.max_fall_c <= temp_c - ref <= safety.max_rise_c
            for ref in (state.last_temp_c, before)
            if ref is not None
        ):
            return (
                f"implausible jump {state.last_temp_c:g} -> {temp_c:g} C (more than [safety] max_rise_c "
                f"{safety.max_rise_c:g} up or max_fall_c {safety.max_fall_c:g} down in a step)"
            )
        return None

    def propose(
        self, temp_c: float, target_c: float, steps_left: int, state: ControlState, now_s: float = 0.0, observation=None
    ) -> int:
        """The configured controller's action for a valid reading (may raise). ``observation``:
        a policy's whole observation where it reads more than ``[T, target, Ta, steps left]``
        (a simulated tank's, in replay: the daily policy's draw forecast)."""
        kind = self.config.controller if state.mode == "eco" else "thermostat"
        if kind == "thermostat":
            return int(self._thermostat(temp_c, target_c - 5.0, target_c, state))
        if kind == "latest-start":
            loss, rise = self.constants
            return int(latest_start_on(temp_c, target_c, self.ambient_c, float(steps_left), loss, rise, np))
        if kind == "cheapest-steps":
            return int(self._cheapest_steps(temp_c, target_c, steps_left, now_s))
        obs = (
            np.array([temp_c, target_c, self.ambient_c, float(steps_left)], np.float32)
            if observation is None
            else np.asarray(observation, np.float32)
        )
        return int(
            self.policy.act(obs, tank=self.tank) if self.policy.feature_set.episode_tank else self.policy.act(obs)
        )

    def _cheapest_steps(self, temp_c: float, target_c: float, steps_left: int, now_s: float) -> bool:
        """Meet the target, heating in the cheapest steps before the deadline: on when the
        cheaper later steps (:func:`jaxheat.policy.features.cheaper_shortfall`, at the day-ahead
        prices) cannot deliver the heat still needed, less half of this step's."""
        loss, rise = self.constants
        j = np.arange(steps_left)
        price = self.prices_ahead(now_s, steps_left)
        heat = rise * (1.0 - loss) ** (steps_left - 1.0 - j)  # at the deadline
        needed = heat_needed_c(temp_c, target_c, self.ambient_c, float(steps_left), loss)
        shortfall, _ = cheaper_shortfall(needed, price, heat, j > 0, price[0], heat[0], np)
        return bool(shortfall > 0)

    def _thermostat(self, temp_c: float, low_c: float, high_c: float, state: ControlState) -> bool:
        if temp_c < low_c:
            state.thermostat_on = True
        elif temp_c >= high_c:
            state.thermostat_on = False
        return state.thermostat_on

    def step(self, state: ControlState, now_s: float, temp_c, at_s: float | None, observation=None) -> Decision:
        """Decide the relay for the step starting at ``now_s`` from the latest reading
        (``temp_c`` received at ``at_s``; ``observation`` see :meth:`propose`); updates ``state``."""
        safety = self.config.safety
        target, steps_left = self.deadline(now_s, state)
        problem = self.reading_problem(state, temp_c, at_s, now_s)
        temp = None if problem else float(temp_c)
        if temp is not None:
            state.last_temp_c, state.last_valid_at_s = temp, at_s
        proposed, fallback = None, False
        if state.mode == "off":
            want, reason = 0, "mode off"
        elif temp is None:  # nothing to control on: the relay on, so the heater's own thermostat regulates
            fallback = True
            want, reason = 1, f"fallback: {problem}; the heater's own thermostat regulates"
        else:
            try:
                proposed = self.propose(temp, target, steps_left, state, now_s, observation)
                want, reason = proposed, "controller"
            except Exception as err:  # a policy that fails must not stop the heating
                fallback = True
                want = int(self._thermostat(temp, safety.fallback_low_c, safety.fallback_high_c, state))
                reason = f"fallback: the controller raised {type(err).__name__}: {err}"
        hot = temp if temp is not None else state.last_temp_c
        if hot is not None and hot >= safety.max_temp_c:
            want, reason = 0, f"hard maximum ({hot:g} >= {safety.max_temp_c:g} C)"
        elif want != state.relay and state.switched_at_s is not None:
            held = now_s - state.switched_at_s
            least = safety.min_on_s if state.relay else safety.min_off_s
            if held < least:
                want, reason = state.relay, f"min {'on' if state.relay else 'off'} time ({held:.0f} of {least:.0f} s)"
        if want != state.relay:
            state.relay, state.switched_at_s = want, now_s
        elif state.switched_at_s is None:
            state.switched_at_s = now_s
        state.steps += 1
        return Decision(
            relay=state.relay,
            proposed=proposed,
            reason=reason,
            temp_c=temp,
            target_c=target,
            steps_left=steps_left,
            fallback=fallback,
        )

    def account(self, state: ControlState, now_s: float, relay: int, price: float | None) -> None:
        """Add a step of ``relay`` to today's energy and cost (a new local day starts at 0)."""
        day = datetime.datetime.fromtimestamp(now_s).astimezone().date().isoformat()
        if day != state.day:
            state.day, state.energy_today_wh, state.cost_today = day, 0.0, 0.0
        wh = relay * self.power_w * self.config.dt_s / 3600.0
        state.energy_today_wh += wh
        if price is not None and math.isfinite(price):
            state.cost_today += wh / 1000.0 * price

    def next_heating_s(self, state: ControlState, now_s: float) -> float | None:
        """When the controller plans to heat next, on the identified tank's model with no draws
        (None: it cannot say, or not before the next ready-by time)."""
        if self.constants is None or state.last_temp_c is None or state.mode != "eco":
            return None
        loss, rise = self.constants
        target, steps_left = self.deadline(now_s, state)
        temp, ambient = state.last_temp_c, self.ambient_c
        shadow = dataclasses.replace(state)
        for k in range(steps_left):
            try:
                on = self.propose(temp, target, steps_left - k, shadow, now_s + k * self.config.dt_s)
            except Exception:
                return None
            if on:
                return now_s + k * self.config.dt_s
            temp = ambient + (1.0 - loss) * (temp - ambient)
        return None


def closed_loop(
    controller: Controller, env, start_s: float, steps: int, *, observed: bool = False
) -> tuple[list[Decision], ControlState, dict]:
    """The controller and its guard against a simulated tank, without MQTT: ``env`` is a
    :class:`jaxheat.episode.reference.ReferenceHeaterEnv` with a fixed task (it is reset here); its
    temperature is read as the sensor at the start of each step, and with ``observed`` its
    whole observation goes to the policy (a draw forecast, in replay). Returns the
    decisions, the state and the totals ``elec_wh``, ``heat_wh``, ``draw_l``, ``cold_l``
    and ``deficit_cl``: what the service does through the broker, step for step."""
    obs, _ = env.reset(seed=0)
    state, decisions = ControlState(), []
    totals = dict.fromkeys(("elec_wh", "heat_wh", "draw_l", "cold_l", "deficit_cl"), 0.0)
    for k in range(steps):
        now = start_s + k * controller.config.dt_s
        decision = controller.step(state, now, float(env.temp), now, obs if observed else None)
        controller.account(state, now, decision.relay, None)
        decisions.append(decision)
        obs, _, terminated, truncated, info = env.step(decision.relay)
        for name in totals:
            totals[name] += float(info.get(name, 0.0))
        if terminated or truncated:
            break
    return decisions, state, totals

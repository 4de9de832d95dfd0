"""The home service's decision core, NumPy only: a controller behind a safety guard.

Every step of ``dt_s`` it takes the latest tank reading and decides the relay:

1. **The reading** is valid when it is finite, inside (-10, 100) degC and no more than
   ``max_rise_c`` above nor ``max_fall_c`` below the last valid reading or the reading just
   before it (a step of the sensor's level that the next reading confirms is accepted, so
   one bad reading never latches the fallback); a reading older than ``stale_steps * dt``,
   or one the broker kept (retained), counts as none.
2. **The controller** (:mod:`jaxheat.apps.home.controllers`, ``[controller] kind``) proposes
   on or off for a valid reading: an exported policy, latest-start, cheapest-steps or the
   thermostat. Home Assistant's mode picks it: ``eco`` the configured controller,
   ``performance`` the thermostat at the target, ``off`` off. When the controller raises,
   the fallback thermostat on the reading decides (on below ``fallback_low_c``, off at
   ``fallback_high_c``); with no valid reading, the fallback asks for heat.
3. **The guard**, :func:`safe_relay`, has the last word (its rules are stated there): the
   newest reading at or above ``max_temp_c`` turns the relay off, whether valid or not;
   without a valid reading the relay is on only while the last valid one is recent and
   cool; before the first valid reading after a start it is off; the minimum on and off
   times never hold it on against these.

:class:`ControlState` is everything a restart needs (JSON); :meth:`Controller.step` is
pure given it, so the service, the open-loop replay and the closed-loop replay share it.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import datetime
import io
import json
import math
from pathlib import Path

import numpy as np

from jaxheat.apps.home.config import MODES, Safety, ServiceConfig
from jaxheat.apps.home.controllers import THERMOSTAT, Ask, home_controller, lacking
from jaxheat.controllers.rules import thermostat_on
from jaxheat.policy.features import tank_constants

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
    # the newest reading received, valid or not (safe_relay's rule 1): any number but NaN, +-inf included
    newest_c: float | None = dataclasses.field(default=None, metadata={"infinite": True})
    draw_model: dict | None = None  # what a controller that learns the draws keeps of them (causal-optimum)
    # Not saved: a valid reading came since this process started (safe_relay's rule 3).
    valid_since_start: bool = dataclasses.field(default=False, metadata={"saved": False})

    def to_json(self) -> str:
        saved = {f.name for f in dataclasses.fields(self) if f.metadata.get("saved", True)}
        return json.dumps({k: v for k, v in dataclasses.asdict(self).items() if k in saved}, indent=1)

    @classmethod
    def from_json(cls, text: str, source: str = "state") -> "ControlState":
        """The state saved by :meth:`to_json`; a ValueError names ``source`` and what is wrong
        (unknown keys are ignored: a newer version's state loads)."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise ValueError(
                f"{source} is not JSON ({err}); it is written whole at every step, so this one was edited or "
                f"damaged: move it away to start afresh"
            ) from None
        if not isinstance(data, dict):
            raise ValueError(f"{source} must hold a JSON object of the service's state, got {type(data).__name__}")
        state, kinds = (
            cls(),
            {
                "relay": int,
                "steps": int,
                "thermostat_on": bool,
                "mode": str,
                "day": str,
                "draw_model": dict,
            },
        )
        for f in dataclasses.fields(cls):
            if f.name not in data or not f.metadata.get("saved", True):
                continue
            value, kind = data[f.name], kinds.get(f.name, float)
            optional = f.default is None
            if value is None and optional:
                continue
            if kind is float:
                finite = math.isfinite if not f.metadata.get("infinite") else lambda x: not math.isnan(x)
                ok = isinstance(value, (int, float)) and not isinstance(value, bool) and finite(value)
            elif kind is int:
                ok = isinstance(value, int) and not isinstance(value, bool)
            else:
                ok = isinstance(value, kind)
            if not ok:
                raise ValueError(f"{source}: {f.name} must be {_kind_words(kind, optional)}, got {value!r}")
            setattr(state, f.name, float(value) if kind is float else value)
        if state.relay not in (0, 1):
            raise ValueError(f"{source}: relay must be 0 or 1, got {state.relay!r}")
        if state.mode not in MODES:
            raise ValueError(f"{source}: mode must be one of {list(MODES)}, got {state.mode!r}")
        return state


def _kind_words(kind, optional: bool) -> str:
    words = {
        int: "a whole number",
        bool: "true or false",
        str: "a string",
        float: "a finite number",
        dict: "a JSON object",
    }[kind]
    return f"{words} or null" if optional else words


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


def safe_relay(
    safety: Safety,
    want: int,
    relay: int,
    held_s: float | None,
    *,
    newest_c: float | None,
    valid_c: float | None,
    last_valid_c: float | None,
    last_valid_age_s: float | None,
    valid_since_start: bool,
) -> tuple[int, str | None]:
    """The relay for this step after the safety rules, and the rule that changed ``want``
    (None: it stands). ``relay`` is the relay now, switched ``held_s`` ago (None: never);
    ``newest_c`` the newest reading received, valid or not; ``valid_c`` this step's valid
    reading (None: none); ``last_valid_c`` the last valid one, ``last_valid_age_s`` ago.

    1. the newest reading, valid or not, at or above ``max_temp_c`` turns the relay off
       (so does a last valid reading at or above it);
    2. without a valid reading the relay may be on only while the last valid one is at most
       ``fallback_max_age_s`` old, below the fallback band (``fallback_low_c``) and below
       ``max_temp_c - fallback_margin_c``; otherwise it is off;
    3. before the first valid reading since the process started, the relay is off;
    4. (the service) a reading the broker kept (retained) is stale: it is no valid reading;
    5. the minimum on and off times (``min_on_s``, ``min_off_s``) hold the relay as it is,
       but never hold it on against rules 1-3.
    """
    forbid = None
    if newest_c is not None and newest_c >= safety.max_temp_c:
        forbid = f"hard maximum ({newest_c:g} >= {safety.max_temp_c:g} C)"
    elif last_valid_c is not None and last_valid_c >= safety.max_temp_c:
        forbid = f"hard maximum (last valid {last_valid_c:g} >= {safety.max_temp_c:g} C)"
    elif valid_c is None:
        if not valid_since_start or last_valid_c is None:
            forbid = "off: no valid reading since the start"
        elif last_valid_age_s > safety.fallback_max_age_s:
            forbid = (
                f"off: the last valid reading is {last_valid_age_s:.0f} s old (more than [safety] "
                f"fallback_max_age_s {safety.fallback_max_age_s:g})"
            )
        elif last_valid_c >= safety.max_temp_c - safety.fallback_margin_c:
            forbid = (
                f"off: the last valid reading {last_valid_c:g} C is within [safety] fallback_margin_c "
                f"{safety.fallback_margin_c:g} K of max_temp_c {safety.max_temp_c:g}"
            )
        elif last_valid_c >= safety.fallback_low_c:
            forbid = (
                f"off: the last valid reading {last_valid_c:g} C is not below fallback_low_c {safety.fallback_low_c:g}"
            )
    reason = None
    if forbid is not None and want:
        want, reason = 0, forbid
    if want != relay and held_s is not None:
        least = safety.min_on_s if relay else safety.min_off_s
        if held_s < least and not (relay and forbid is not None):
            want, reason = relay, f"min {'on' if relay else 'off'} time ({held_s:.0f} of {least:.0f} s)"
    return want, reason


class Controller:
    """The configured controller behind the safety guard (see the module docstring)."""

    def __init__(self, config: ServiceConfig, policy=None, tank: dict | None = None):
        self.config = config
        self.kind = home_controller(config.controller)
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
        self.prices = read_prices(config.prices_file)
        missing = lacking(
            self.kind,
            policy_file=policy is not None,
            tank_file=self.constants is not None,
            prices_file=self.prices is not None,
            schedule=bool(config.schedule),
        )
        if missing:
            raise ValueError(f"the {config.controller} controller needs {', '.join(missing)}")
        self.part = self.kind.prepare(self) if self.kind.prepare else None  # what the controller keeps (a planner)

    def check_state(self, state: ControlState, source: str = "state") -> None:
        """A loaded state the controller can run on; ``ValueError`` names ``source`` and what is wrong."""
        if self.kind.check_state is not None:
            try:
                self.kind.check_state(self, state)
            except ValueError as err:
                raise ValueError(f"{source}: {err}") from None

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
        """Why this step's reading is not valid (None: it is); see the module docstring."""
        safety = self.config.safety
        if temp_c is None:
            return "no reading"
        if at_s is None:
            return "stale sensor (a retained reading: the broker kept it, it may be old)"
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
        """The controller's action for a valid reading (may raise): the configured one in
        ``eco`` mode, the thermostat otherwise. ``observation``: a policy's whole observation
        where it reads more than ``[T, target, Ta, steps left]`` (a simulated tank's, in
        replay: the daily policy's draw forecast)."""
        kind = self.kind if state.mode == "eco" else THERMOSTAT
        return int(kind.propose(self, state, Ask(temp_c, target_c, steps_left, now_s, observation)))

    def step(
        self, state: ControlState, now_s: float, temp_c, at_s: float | None, observation=None, litres: float = 0.0
    ) -> Decision:
        """Decide the relay for the step starting at ``now_s`` from the latest reading
        (``temp_c`` received at ``at_s``, None for a retained one; ``observation`` see
        :meth:`propose`; ``litres`` drawn since the last step, from the flow sensor); updates ``state``."""
        safety = self.config.safety
        if self.kind.observe is not None:
            self.kind.observe(self, state, now_s, litres)
        target, steps_left = self.deadline(now_s, state)
        problem = self.reading_problem(state, temp_c, at_s, now_s)
        temp = None if problem else float(temp_c)
        if temp is not None:
            state.last_temp_c, state.last_valid_at_s, state.valid_since_start = temp, at_s, True
        if isinstance(temp_c, (int, float)) and not math.isnan(temp_c):
            state.newest_c = float(temp_c)
        proposed, fallback = None, False
        if state.mode == "off":
            want, reason = 0, "mode off"
        elif temp is None:  # nothing to control on: the fallback asks for heat, safe_relay's rule 2 decides
            fallback = True
            want, reason = 1, f"fallback: {problem}"
        else:
            try:
                proposed = self.propose(temp, target, steps_left, state, now_s, observation)
                want, reason = proposed, "controller"
            except Exception as err:  # a policy that fails must not stop the heating
                fallback = True
                state.thermostat_on = bool(
                    thermostat_on(temp, safety.fallback_low_c, safety.fallback_high_c, state.thermostat_on)
                )
                want = int(state.thermostat_on)
                reason = f"fallback: the controller raised {type(err).__name__}: {err}"
        relay, rule = safe_relay(
            safety,
            want,
            state.relay,
            None if state.switched_at_s is None else now_s - state.switched_at_s,
            newest_c=state.newest_c,
            valid_c=temp,
            last_valid_c=state.last_temp_c,
            last_valid_age_s=None if state.last_valid_at_s is None else now_s - state.last_valid_at_s,
            valid_since_start=state.valid_since_start,
        )
        if rule is not None:
            reason = f"{reason}; {rule}" if fallback and rule.startswith("off:") else rule
        if relay != state.relay:
            state.relay, state.switched_at_s = relay, now_s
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
        loss, _ = self.constants
        target, steps_left = self.deadline(now_s, state)
        temp, ambient = state.last_temp_c, self.ambient_c
        shadow = dataclasses.replace(state)
        # Asked of a copy with a copy of what it keeps: a question about a later step must not
        # leave a planner's plan made from a hypothetical reading for the real ones.
        asked = copy.copy(self)
        asked.part = copy.copy(self.part)
        for k in range(steps_left):
            try:
                on = asked.propose(temp, target, steps_left - k, shadow, now_s + k * self.config.dt_s)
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
    litres = 0.0  # drawn in the step before: what a flow sensor reports
    for k in range(steps):
        now = start_s + k * controller.config.dt_s
        decision = controller.step(state, now, float(env.temp), now, obs if observed else None, litres)
        controller.account(state, now, decision.relay, None)
        decisions.append(decision)
        obs, _, terminated, truncated, info = env.step(decision.relay)
        for name in totals:
            totals[name] += float(info.get(name, 0.0))
        litres = float(info.get("draw_l", 0.0))
        if terminated or truncated:
            break
    return decisions, state, totals

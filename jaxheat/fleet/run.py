"""Fleets: many homes' tanks behind one feeder, stepped together, day after day.

    fleet = make_fleet(100_000, seed=0)                        # homes, tanks and draws
    signals = fleet_signals(fleet, days=1, limit_w=150e6,     # a feeder limit (W) ...
                            events=[Event("shed", 17.0, 2.0)])  # ... and CTA-2045-style events
    run = run_fleet(fleet, Coordinated(), signals, days=1)
    run.load_w        # [S] the fleet's load at every step, W
    run.summary()     # peak, energy, cold litres per home and day, ...

**Homes.** Home ``i`` (its global index, so a fleet split over processes is the same
fleet) draws its tank from a home-tank distribution with a counter-based hash of
``(seed, i)``: volume 80-300 L, h*A 1-4 W/K, element 1.5-4.5 kW in 100 W steps, starting
at 55-60 degC (inside the thermostat's deadband, so they do not all start heating at once), continuing days of ``dt_s`` (default 120 s). Its draws come from a bank of
days (default: the 150 VDI 4655 days), one row per (home, day) by the same hash, shifted
by up to ``shift_minutes`` (+-30 min) and scaled by ``volume_scale`` (0.7-1.3) per home:
no ``N x steps`` array is ever built, so a million homes' draws cost one gather per step.
Days follow each other with the tank's state carried (one continuing task).

**Load.** The fleet's load at a step is the sum of the homes' element powers where the
element is on, in integer units of :data:`UNIT_W` (10 W; every element is a whole number
of them). Integer sums are the same in any order, so blocks, processes and the
coordinator's decisions all see the same total, bit for bit.

**Signals** (:class:`FleetSignals`): a feeder limit per step and events per group of
homes, each ``Event(kind, start_h, duration_h, group)`` with ``kind`` one of
:data:`EVENT_KINDS`. The homes' response to them is the controllers' (below).

**Controllers** act on the whole fleet at once, ``act(params, state, now) -> actions``:

* :class:`Thermostats`: every home's own thermostat (setpoint 60 degC, 5 K deadband),
  deaf to events: the baseline.
* :class:`EventResponse`: a CTA-2045 device's response, per home (offsets below).
* :class:`Coordinated`: the homes' requests (from ``inner``, an EventResponse by
  default) projected at every step onto the feeder limit by a priority rule: the
  emptiest tanks (lowest state of charge) first. The limit holds at every step.

Event responses (:class:`EventResponse`). CTA-2045 names the commands; what a device does
on them is the maker's. We take: *shed*: the element is locked out while the tank is at
or above ``t_min_c`` (45 degC), and heats it back to ``t_min_c + 2 K`` below that (our
comfort floor); *load up* ("basic load add"): the setpoint stays and the deadband closes
to 1 K, so the tank tops off (as EnergyPlus issue 11397, NREL, describes the command);
*advanced load up* ("advanced load add", for tanks with a tempering valve): the setpoint
rises by 10 K (capped 1 K below the cut-out), deadband 1 K.

Independent controllers run in cache-sized blocks of homes (:mod:`jaxheat.episode.loop`);
coupled ones (a coordinator) see the whole fleet at every step and cannot be blocked.
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxheat.episode.env import init_state
from jaxheat.episode.loop import VECTOR_EPISODES, block_size_for, map_blocks, rollout, split_per_episode
from jaxheat.core.params import HeaterParams, Task, validate_params
from jaxheat.core.pytrees import type_signature
from jaxheat.episode.wrappers import TallyState, tally, tally_step

UNIT_W = 10  # the fleet's load is summed in integer units of this many watts
DAY_S = 86400.0
EVENT_KINDS = ("shed", "load_up", "advanced_load_up")  # event codes 1, 2, 3 (0: no event)
TEMP_EDGES_C = np.arange(0.0, 100.5, 0.5)  # the per-step histogram of tank temperatures: 200 bins of 0.5 K
BANDS = (5, 25, 50, 75, 95)  # the percentiles of tank temperature a run reports per step
AREA_M2 = 1.5  # every home tank's loss area; h is set so that h*A is the home's loss in W/K
HOME_RANGES = dict(volume_l=(80.0, 300.0), loss_w_per_k=(1.0, 4.0), power_w=(1500.0, 4500.0), t0_c=(55.0, 60.0))


# ----------------------------------------------------------------------------------
# A counter-based hash: the same numbers for home i wherever and in whatever batch it runs.
# ----------------------------------------------------------------------------------

def _mix(x, xp):
    """A 32-bit integer finaliser (lowbias32), in NumPy or jax.numpy uint32 arithmetic."""
    x = x ^ (x >> xp.uint32(16))
    x = x * xp.uint32(0x7FEB352D)
    x = x ^ (x >> xp.uint32(15))
    x = x * xp.uint32(0x846CA68B)
    return x ^ (x >> xp.uint32(16))


def home_hash(seed: int, home, stream, xp=np):
    """uint32 hash of ``(seed, home, stream)`` (arrays broadcast)."""
    home = xp.asarray(home).astype(xp.uint32)
    stream = xp.asarray(stream).astype(xp.uint32)
    h = _mix(home * xp.uint32(0x9E3779B1) + xp.uint32(seed & 0xFFFFFFFF), xp)
    return _mix(h ^ (stream * xp.uint32(0x85EBCA77) + xp.uint32(0x27D4EB2F)), xp)


def home_uniform(seed: int, home, stream: int) -> np.ndarray:
    """Uniform [0, 1) per home from :func:`home_hash` (float64, NumPy)."""
    return home_hash(seed, home, stream).astype(np.float64) / 2.0**32


# ----------------------------------------------------------------------------------
# Homes
# ----------------------------------------------------------------------------------

@struct.dataclass
class Homes:
    """What each home brings besides its tank (arrays of the fleet's homes, ``(N,)``)."""

    home_id: Any  # int32 global index of the home (the hash's counter)
    group: Any  # int32 event group
    shift_steps: Any  # int32 the home's draws come this many steps late (negative: early)
    volume_scale: Any  # float32 its draws' volumes are the bank's times this
    power_units: Any  # int32 the element's power in UNIT_W units
    weight: Any  # int32 1 for a home, 0 for padding (counted nowhere)


@struct.dataclass
class Fleet:
    """N homes: their tanks (``params``, per-home leaves), starting temperatures, their
    :class:`Homes` data, and the bank of days their draws come from."""

    params: HeaterParams
    t0_c: Any  # float32 [N]
    homes: Homes
    bank: Any  # float32 [days in the bank, steps per day] litres per step
    seed: int = struct.field(pytree_node=False, default=0)
    num_groups: int = struct.field(pytree_node=False, default=1)

    @property
    def num_homes(self) -> int:
        return int(np.shape(self.t0_c)[0])

    @property
    def steps_per_day(self) -> int:
        return int(np.shape(self.bank)[1])

    def slice(self, start: int, stop: int) -> "Fleet":
        """Homes ``start:stop`` (one process's share of a fleet)."""
        cut = lambda x: x[start:stop] if np.ndim(x) else x  # noqa: E731
        return self.replace(params=jax.tree.map(cut, self.params), t0_c=self.t0_c[start:stop],
                            homes=jax.tree.map(cut, self.homes))


def default_bank(dt_s: float = 120.0) -> np.ndarray:
    """The 150 VDI 4655 days (4 persons; :func:`jaxheat.world.draws.load_vdi_4655`) as litres per
    step of ``dt_s``: a step of 120 s split evenly into shorter steps, or summed into longer."""
    from jaxheat.world.draws import load_vdi_4655

    return resample_bank(load_vdi_4655()[0], 120.0, dt_s)


def resample_bank(bank, bank_dt_s: float, dt_s: float) -> np.ndarray:
    """Days of litres per ``bank_dt_s`` step as litres per ``dt_s`` step (one divides the other)."""
    bank = np.asarray(bank, np.float64)
    if bank.ndim != 2 or not np.all(np.isfinite(bank)) or np.any(bank < 0):
        raise ValueError(f"a bank of days must be a finite [days, steps] array of litres >= 0, got shape {bank.shape}")
    ratio = bank_dt_s / dt_s
    if ratio >= 1 and abs(ratio - round(ratio)) < 1e-9:
        out = np.repeat(bank / round(ratio), round(ratio), axis=1)
    elif ratio < 1 and abs(1 / ratio - round(1 / ratio)) < 1e-9 and bank.shape[1] % round(1 / ratio) == 0:
        out = bank.reshape(bank.shape[0], -1, round(1 / ratio)).sum(-1)
    else:
        raise ValueError(f"dt_s must divide the bank's step of {bank_dt_s:g} s or be a whole multiple of it "
                         f"(that divides its day), got {dt_s:g}")
    if abs(out.shape[1] * dt_s - DAY_S) > 1e-6:
        raise ValueError(f"a bank's row must be one day: {out.shape[1]} steps of {dt_s:g} s is not 86400 s")
    return out.astype(np.float32)


def _check(name: str, ok: bool, allowed: str, got) -> None:
    if not ok:
        raise ValueError(f"make_fleet: {name} must be {allowed}, got {got!r}")


def _check_plant(base) -> None:
    """The fleet sums each home's element power where it is on: a plant whose metered power is
    the element's, and that heats only when told to (the lumped tank; a stratified tank with
    its one element)."""
    from jaxheat.plants.stratified import StratifiedParams

    if base is None or type(base) is HeaterParams:
        return
    if type(base) is StratifiedParams and base.upper_element_height is None:
        return
    raise ValueError(f"make_fleet: base must be a HeaterParams (the lumped tank) or a StratifiedParams with one "
                     f"element (upper_element_height None), got {type(base).__name__}"
                     + ("" if type(base) is not StratifiedParams else " with an upper element") +
                     ": its own thermostat heats whatever the fleet's controller says, so a feeder limit could not "
                     "hold (heat pumps and two-element tanks in fleets are not built yet)")


def make_fleet(num_homes: int, *, seed: int = 0, first_home: int = 0, groups: int = 1, dt_s: float = 120.0,
               bank=None, shift_minutes: float = 30.0, volume_scale: tuple[float, float] = (0.7, 1.3),
               base: HeaterParams | None = None) -> Fleet:
    """Homes ``first_home .. first_home + num_homes - 1`` of the fleet ``seed`` (see the module
    docstring for their distribution). ``base``: the fields every tank shares (mains, comfort
    minimum, cut-out; default the paper's with ``continuing=True``; a one-element
    :class:`jaxheat.plants.stratified.StratifiedParams` makes every home a stratified tank). ``bank``: days of litres
    per step of ``dt_s`` ([days, 86400 / dt_s]; default :func:`default_bank`)."""
    _check("num_homes", isinstance(num_homes, (int, np.integer)) and not isinstance(num_homes, bool)
           and num_homes >= 1, "an integer >= 1", num_homes)
    _check("first_home", isinstance(first_home, (int, np.integer)) and 0 <= first_home and
           first_home + num_homes <= 2**31 - 1, "an integer >= 0 (with num_homes, below 2**31)", first_home)
    _check("groups", isinstance(groups, (int, np.integer)) and 1 <= groups <= 1024, "an integer in [1, 1024]", groups)
    _check("seed", isinstance(seed, (int, np.integer)) and 0 <= seed < 2**32, "an integer in [0, 2**32)", seed)
    _check("shift_minutes", np.isfinite(shift_minutes) and 0 <= shift_minutes <= 720, "in [0, 720] minutes",
           shift_minutes)
    lo, hi = (float(v) for v in volume_scale)
    _check("volume_scale", np.isfinite(lo) and np.isfinite(hi) and 0 <= lo <= hi <= 10, "(low, high) with "
           "0 <= low <= high <= 10", volume_scale)
    _check("dt_s", np.isfinite(dt_s) and 0 < dt_s <= 3600, "in (0, 3600] s", dt_s)
    bank = default_bank(dt_s) if bank is None else resample_bank(bank, dt_s, dt_s)
    ids = np.arange(first_home, first_home + num_homes, dtype=np.int64)
    u = [home_uniform(seed, ids, k) for k in range(7)]
    (v_lo, v_hi), (l_lo, l_hi), (p_lo, p_hi), (t_lo, t_hi) = (HOME_RANGES[k] for k in
                                                              ("volume_l", "loss_w_per_k", "power_w", "t0_c"))
    volume = v_lo + (v_hi - v_lo) * u[0]
    loss = l_lo + (l_hi - l_lo) * u[1]
    power = p_lo + 100.0 * np.floor((p_hi - p_lo) / 100.0 * u[2] + 0.5)
    t0 = t_lo + (t_hi - t_lo) * u[3]
    shift = np.round((2.0 * u[4] - 1.0) * shift_minutes * 60.0 / dt_s)
    _check_plant(base)
    base = HeaterParams(continuing=True) if base is None else base.replace(continuing=True)
    params = base.replace(mass_kg=volume.astype(np.float32), h_w_per_m2_k=(loss / AREA_M2).astype(np.float32),
                          area_m2=np.float32(AREA_M2), power_on_w=power.astype(np.float32), dt_s=np.float32(dt_s))
    validate_params(params)
    homes = Homes(home_id=ids.astype(np.int32), group=np.floor(groups * u[6]).astype(np.int32),
                  shift_steps=shift.astype(np.int32), volume_scale=(lo + (hi - lo) * u[5]).astype(np.float32),
                  power_units=(power / UNIT_W).astype(np.int32), weight=np.ones(num_homes, np.int32))
    return Fleet(params=params, t0_c=t0.astype(np.float32), homes=homes, bank=bank, seed=int(seed),
                 num_groups=int(groups))


def draws_at(bank, seed: int, homes: Homes, time_step):
    """Litres each home draws in step ``time_step`` (per home, int32): row ``hash(seed, home,
    day)`` of the bank at the step's place in the (shifted) day, times the home's scale."""
    bank = jnp.asarray(bank)
    days, steps = bank.shape
    local = time_step - homes.shift_steps
    day = jnp.floor_divide(local, steps)
    row = (home_hash(seed, homes.home_id, day + 4096, xp=jnp) % jnp.uint32(days)).astype(jnp.int32)
    return bank[row, local - day * steps] * homes.volume_scale


# ----------------------------------------------------------------------------------
# Signals
# ----------------------------------------------------------------------------------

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
        raise ValueError(f"an event is KIND@START_H:DURATION_H[:GROUP] (kind one of {EVENT_KINDS}), "
                         f"e.g. shed@17:2, got {text!r}") from None
    return Event(kind, start, duration, grp)


def fleet_signals(fleet: Fleet, days: int, *, limit_w=None, events: Sequence[Event] = (), price=None,
                  target_w=None) -> FleetSignals:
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
            raise ValueError(f"Event.group must be in [0, {fleet.num_groups}) for a fleet of {fleet.num_groups} "
                             f"groups (or None: all), got {e.group}")
        first = int(round(e.start_h * 3600.0 / dt))
        last = min(steps, first + max(1, int(round(e.duration_h * 3600.0 / dt))))
        cols = slice(None) if e.group is None else slice(e.group, e.group + 1)
        event[first:last, cols] = 1 + EVENT_KINDS.index(e.kind)
    price = np.broadcast_to(np.asarray(0.0 if price is None else price, np.float64), (steps,))
    if not np.all(np.isfinite(price)):
        raise ValueError("price must be finite at every step")
    return FleetSignals(limit_units=limit.astype(np.int32), event=event, price=price.astype(np.float32),
                        target_units=target)


def _units_per_step(name: str, watts, steps: int) -> np.ndarray:
    """W (a number or one per step; None or inf: none) as whole UNIT_W units per step (int64)."""
    if watts is None:
        return np.full(steps, NO_LIMIT_UNITS, np.int64)
    try:
        watts = np.broadcast_to(np.asarray(watts, np.float64), (steps,))
    except ValueError:
        raise ValueError(f"{name} must be a number of W or one per step of the {steps}, got shape "
                         f"{np.shape(watts)}") from None
    if np.any(np.isnan(watts)) or np.any(watts < 0):
        raise ValueError(f"{name} must be a number of W >= 0 (inf: none), or one per step of the {steps}, got "
                         f"{watts[np.isnan(watts) | (watts < 0)][:3]}")
    return np.where(np.isinf(watts), NO_LIMIT_UNITS, np.minimum(np.floor(watts / UNIT_W), NO_LIMIT_UNITS)).astype(np.int64)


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
    target = (jnp.int32(NO_LIMIT_UNITS) if signals.target_units is None else jnp.asarray(signals.target_units)[t])
    return Now(limit_units=jnp.asarray(signals.limit_units)[t], event=jnp.asarray(signals.event)[t][homes.group],
               time_step=time_step, price=price, target_units=target)


# ----------------------------------------------------------------------------------
# The fleet's state and step
# ----------------------------------------------------------------------------------

@struct.dataclass
class FleetState:
    """The homes' tanks with their running totals (:class:`TallyState`) and their data."""

    tally: TallyState
    homes: Homes

    @property
    def env_state(self):
        return self.tally.env_state


def init_fleet_state(fleet: Fleet, num_steps: int) -> FleetState:
    """Every home at its ``t0_c`` at the first midnight, as one continuing task of ``num_steps``."""
    n = fleet.num_homes
    task = Task(t0_c=jnp.asarray(fleet.t0_c), target_c=jnp.asarray(fleet.params.t_min_c, jnp.float32),
                deadline_steps=jnp.full(n, num_steps, jnp.int32), draw_l=jnp.zeros((n, 1), jnp.float32))
    return FleetState(tally=tally(init_state(task, fleet.params)), homes=fleet.homes)


def fleet_step(bank, seed: int) -> Callable:
    """The step of :func:`jaxheat.episode.wrappers.tally_step` with each home's draw of the step from the bank."""
    inner = tally_step()

    def step(params, state: FleetState, actions):
        env = state.tally.env_state
        draw = draws_at(bank, seed, state.homes, env.time_step)
        tallied = state.tally.replace(env_state=env.replace(draw_l=draw[:, None]))
        new, obs, reward, terminated, info = inner(params, tallied, actions)
        return state.replace(tally=new), obs, reward, terminated, info

    return step


def heating_units(state: FleetState, info) -> jax.Array:
    """Each home's load in the step, in UNIT_W units (int32): its element where it was on."""
    return jnp.where(info["elec_wh"] > 0, state.homes.power_units * state.homes.weight, 0)


def temp_histogram(temp_c, weight) -> jax.Array:
    """Counts of homes per :data:`TEMP_EDGES_C` bin (int32 [200]; below and above go to the ends)."""
    bins = len(TEMP_EDGES_C) - 1
    index = jnp.clip(jnp.floor((temp_c - TEMP_EDGES_C[0]) / 0.5), 0, bins - 1).astype(jnp.int32)
    return jax.ops.segment_sum(weight, index, num_segments=bins)


# ----------------------------------------------------------------------------------
# Controllers
# ----------------------------------------------------------------------------------

def _thermostat(temp, setpoint, deadband, last):
    """On below ``setpoint - deadband``, off at ``setpoint``, the relay's state between."""
    return jnp.where(temp < setpoint - deadband, 1, jnp.where(temp < setpoint, last, 0)).astype(jnp.int32)


@struct.dataclass
class Thermostats:
    """Every home's own thermostat, deaf to the fleet's signals: the baseline."""

    setpoint_c: float = struct.field(pytree_node=False, default=60.0)
    deadband_c: float = struct.field(pytree_node=False, default=5.0)
    coupled = False

    def setpoints(self, params, now: Now):
        """(setpoint, deadband) per home at this step: its own, whatever the signals."""
        return jnp.full(jnp.shape(now.event), self.setpoint_c), jnp.full(jnp.shape(now.event), self.deadband_c)

    def act(self, params, state: FleetState, now: Now):
        env = state.env_state
        return _thermostat(env.temp_c, self.setpoint_c, self.deadband_c, env.last_action)


@struct.dataclass
class EventResponse:
    """Each home's CTA-2045-style response to its group's event (see the module docstring):
    shed locks the element out down to the comfort floor, load up closes the deadband,
    advanced load up raises the setpoint by ``advanced_rise_c``."""

    setpoint_c: float = struct.field(pytree_node=False, default=60.0)
    deadband_c: float = struct.field(pytree_node=False, default=5.0)
    shed_floor_band_c: float = struct.field(pytree_node=False, default=2.0)
    load_up_deadband_c: float = struct.field(pytree_node=False, default=1.0)
    advanced_rise_c: float = struct.field(pytree_node=False, default=10.0)
    coupled = False

    def setpoints(self, params, now: Now):
        """(setpoint, deadband) per home at this step."""
        code = now.event
        floor = params.t_min_c + self.shed_floor_band_c
        advanced = jnp.minimum(self.setpoint_c + self.advanced_rise_c, params.max_temp_c - 1.0)
        setpoint = jnp.select([code == 1, code == 3], [floor, advanced], self.setpoint_c)
        deadband = jnp.select([code == 1, code >= 2], [self.shed_floor_band_c, self.load_up_deadband_c],
                              self.deadband_c)
        return setpoint, deadband

    def act(self, params, state: FleetState, now: Now):
        env = state.env_state
        setpoint, deadband = self.setpoints(params, now)
        return _thermostat(env.temp_c, setpoint, deadband, env.last_action)


PRIORITY_BINS = 1024  # the coordinator ranks homes by state of charge in this many bins


def state_of_charge(params, temp_c, setpoint_c):
    """Share of the heat above the mains that the tank holds, of what it holds at its setpoint."""
    return (temp_c - params.mains_c) / jnp.maximum(setpoint_c - params.mains_c, 1.0)


def priority_bins(params, temp_c, setpoint_c):
    """The coordinator's rank of each home: its :func:`state_of_charge` in PRIORITY_BINS bins over [0, 1.25]."""
    soc = state_of_charge(params, temp_c, setpoint_c)
    return jnp.clip(jnp.floor(soc * (PRIORITY_BINS / 1.25)), 0, PRIORITY_BINS - 1).astype(jnp.int32)


def project_onto_limit(requests, units, priority_bin, limit_units, axis_name: str | None = None):
    """The requests granted under the limit, emptiest first: every request in a priority bin
    whose cumulative load (over bins in order) fits, and in the first bin that does not fit,
    the homes in index order while their running load fits. Integer arithmetic: exact, and
    with ``axis_name`` the same across processes (homes ordered by process, then index)."""
    load = jnp.where(requests != 0, units, 0)
    hist = jax.ops.segment_sum(load, priority_bin, num_segments=PRIORITY_BINS)
    if axis_name is not None:
        hist = jax.lax.psum(hist, axis_name)
    cumulative = jnp.cumsum(hist)
    fits = cumulative <= limit_units
    edge = jnp.argmin(fits)  # the first bin that does not fit (0 when all fit: then unused)
    room = limit_units - jnp.where(edge > 0, cumulative[jnp.maximum(edge - 1, 0)], 0)
    in_edge = (priority_bin == edge) & (requests != 0)
    edge_load = jnp.where(in_edge, units, 0)
    running = jnp.cumsum(edge_load)
    if axis_name is not None:  # the loads in the edge bin of the processes before this one
        totals = jax.lax.all_gather(running[-1], axis_name)
        running = running + jnp.sum(jnp.where(jnp.arange(totals.shape[0]) < jax.lax.axis_index(axis_name), totals, 0))
    granted_bin = fits[priority_bin]
    granted_edge = in_edge & (running <= room)
    return jnp.where((requests != 0) & (granted_bin | granted_edge), requests, 0).astype(jnp.int32)


@struct.dataclass
class Coordinated:
    """The homes' own requests (``inner``) held under the feeder limit at every step, the
    emptiest tanks first (:func:`project_onto_limit` by :func:`state_of_charge` against
    the home's setpoint of the step)."""

    inner: Any = struct.field(pytree_node=False, default_factory=EventResponse)
    axis_name: str | None = struct.field(pytree_node=False, default=None)
    coupled = True

    def act(self, params, state: FleetState, now: Now):
        return self.granted(params, state, now, now.limit_units)[0]

    def granted(self, params, state: FleetState, now: Now, cap_units):
        """``(actions, priority bins, units)``: the requests granted under ``cap_units``."""
        setpoint = self.inner.setpoints(params, now)[0]
        priority = priority_bins(params, state.env_state.temp_c, setpoint)
        units = state.homes.power_units * state.homes.weight
        requests = self.inner.act(params, state, now)
        return project_onto_limit(requests, units, priority, cap_units, self.axis_name), priority, units


@struct.dataclass
class PriceAware:
    """Cheapest-steps for continuing days: each home heats in the cheapest steps of the next
    ``horizon_steps`` that cover what it expects to need there, from its own mean day.

    At step t a home with tank temperature T expects to need, over the horizon,
    ``D = V * cp * (T - T_mains) + UA * (T - Ta) * H * dt`` (J), with V the litres of its
    prior forecast: the bank's mean day at the home's clock, times its volume scale (no
    oracle: the day's own draws are never read). It holds ``S = m * cp * (T - floor_c)``
    above its comfort floor, so it needs ``k = ceil((D - S) / (eta * P * dt))`` on-steps.
    It heats now when the price now is at most the k-th smallest price of the horizon (ties
    go to the earliest step: on a flat price it heats as soon as it expects a shortfall),
    always below ``floor_c``, never at or above ``ceiling_c``. Only the order of the prices
    in the horizon matters, not their size."""

    mean_day_l: Any  # float32 [steps per day] litres per step of the homes' prior day
    floor_c: float = struct.field(pytree_node=False, default=50.0)
    ceiling_c: float = struct.field(pytree_node=False, default=70.0)
    horizon_steps: int = struct.field(pytree_node=False, default=180)
    coupled = False

    @classmethod
    def for_fleet(cls, fleet: "Fleet", **options) -> "PriceAware":
        """With the fleet's bank's mean day as every home's prior forecast."""
        return cls(mean_day_l=np.asarray(fleet.bank, np.float32).mean(0), **options)

    def setpoints(self, params, now: Now):
        return jnp.full(jnp.shape(now.event), self.floor_c), None

    def act(self, params, state: FleetState, now: Now):
        env, homes = state.env_state, state.homes
        per_day, h = self.mean_day_l.shape[0], self.horizon_steps
        cumulative = jnp.concatenate([jnp.zeros(1), jnp.cumsum(jnp.tile(self.mean_day_l, 1 + -(-h // per_day) + 1))])
        clock = jnp.mod(now.time_step - homes.shift_steps, per_day)
        litres = (cumulative[clock + h] - cumulative[clock]) * homes.volume_scale
        temp, dt = env.temp_c, params.dt_s
        need_j = litres * params.cp_j_per_kg_k * (temp - params.mains_c) + \
            params.h_w_per_m2_k * params.area_m2 * (temp - params.ambient_c) * h * dt
        stored_j = params.mass_kg * params.cp_j_per_kg_k * (temp - self.floor_c)
        steps = jnp.clip(jnp.ceil((need_j - stored_j) / (params.eta * params.power_on_w * dt)), 0, h).astype(jnp.int32)
        window = jax.lax.dynamic_slice(jnp.concatenate([now.price, jnp.full(h, now.price[-1])]),
                                       (jnp.clip(now.time_step, 0, now.price.shape[0]),), (h,))
        kth = jnp.sort(window)[jnp.maximum(steps - 1, 0)]
        cheap = (steps > 0) & (window[0] <= kth)
        return ((cheap | (temp < self.floor_c)) & (temp < self.ceiling_c)).astype(jnp.int32)


# Homes answering a broadcast shadow price (a PriceAware ``inner``, on ``signals.price`` as
# :func:`shadow_prices` sets it), held under the limit at every step: the coordinator's own
# projection, so the same class.
ShadowPrice = Coordinated


@struct.dataclass
class Tracking:
    """Follow a target load shape (``signals.target_units``) under the limit: the homes' own
    requests (``inner``) are granted up to ``min(limit, target)``, emptiest first; where they
    fall short of the target, homes that did not ask and sit below ``ceiling_c`` are switched
    on too, emptiest first, up to it (a load-up by the coordinator). Where there is no
    target, it is :class:`Coordinated`."""

    inner: Any = struct.field(pytree_node=False, default_factory=EventResponse)
    ceiling_c: float = struct.field(pytree_node=False, default=70.0)
    axis_name: str | None = struct.field(pytree_node=False, default=None)
    coupled = True

    def act(self, params, state: FleetState, now: Now):
        cap = jnp.minimum(now.limit_units, now.target_units)
        granted, priority, units = Coordinated(self.inner, self.axis_name).granted(params, state, now, cap)
        load = jnp.sum(jnp.where(granted != 0, units, 0))
        if self.axis_name is not None:
            load = jax.lax.psum(load, self.axis_name)
        room = jnp.where(now.target_units < NO_LIMIT_UNITS, cap - load, 0)
        spare = ((granted == 0) & (state.env_state.temp_c < self.ceiling_c)).astype(jnp.int32)
        extra = project_onto_limit(spare, units, priority, jnp.maximum(room, 0), self.axis_name)
        return jnp.maximum(granted, extra)


def shadow_prices(fleet: Fleet, homes_controller, signals: FleetSignals, days: int, *, iterations: int = 12,
                  step_size: float = 0.5, progress: bool | None = False) -> tuple[FleetSignals, list[float]]:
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
        excess = np.where(has_limit[:load.size], (load - limit[:load.size]) / np.maximum(limit[:load.size], 1.0), 0.0)
        over.append(float(np.sum(excess > 0)))
        if over[-1] < best[0]:
            best = (over[-1], shadow.copy())
        shadow[:load.size] = np.maximum(0.0, shadow[:load.size] + step_size / (1.0 + i) * excess)
    return signals.replace(price=(base_price + best[1]).astype(np.float32)), over


CONTROLLERS = {"thermostat": "every home's own 60 degC thermostat (the baseline)",
               "event": "CTA-2045-style event response per home (EventResponse)",
               "coordinated": "event response held under the limit, emptiest tanks first (Coordinated)",
               "price-aware": "cheapest-steps for continuing days on the broadcast price, from the mean day (PriceAware)",
               "shadow-price": "price-aware homes on a shadow price from dual ascent on the limit, held under it "
                               "(shadow_prices, ShadowPrice)"}


def build_controller(name: str, fleet: Fleet, signals: FleetSignals, days: int, progress: bool | None = False):
    """``(controller, signals)`` for a name of :data:`CONTROLLERS` (the shadow price's
    signals carry the prices its dual ascent found)."""
    if name == "thermostat":
        return Thermostats(), signals
    if name == "event":
        return EventResponse(), signals
    if name == "coordinated":
        return Coordinated(), signals
    if name == "price-aware":
        return PriceAware.for_fleet(fleet), signals
    if name == "shadow-price":
        homes = PriceAware.for_fleet(fleet)
        priced, _ = shadow_prices(fleet, homes, signals, days, progress=progress)
        return ShadowPrice(homes), priced
    raise ValueError(f"unknown fleet controller {name!r}; choose from {', '.join(CONTROLLERS)}")


# ----------------------------------------------------------------------------------
# A bound: the cold litres no coordinator can avoid
# ----------------------------------------------------------------------------------

def cold_litres_bound(fleet: Fleet, days: int) -> np.ndarray:
    """Per home, litres served below ``t_min_c`` over ``days`` that no controller of any fleet,
    under any limit, can avoid: those of the element on at every step with the cut-out
    removed (a relaxation), on the home's own draws.

    Why it is a bound (one-node tank): the step is ``T' = g(T + u*q - k*(T - Ta))`` with
    ``g(x) = x - (V/m)*(x - T_mains)``, ``0 <= k < 1`` and ``V <= m`` (the draws check), so
    ``T'`` rises with ``T`` and with ``u``. By induction the always-on trajectory ``M`` has
    ``M_t >= T_t`` at every step for every sequence of actions of the relaxed tank, and every
    policy of the real one (where the cut-out forces ``u = 0``) is one of those. A draw is
    cold when the tank is below ``t_min_c`` before its step, so the always-on tank's cold
    steps are a subset of any policy's, with the same litres. It is the Lagrangian dual at
    zero price on the feeder limit: it drops the coupling, so it bounds what the limit
    costs from below by 0, and what the homes' tanks and draws cost by their unavoidable part.
    """
    from jaxheat.plants.base import plant_for

    if type(fleet.params) is not HeaterParams:
        raise ValueError(f"cold_litres_bound holds for the one-node tank (HeaterParams), not {type(fleet.params).__name__}")
    largest = float(np.max(fleet.bank)) * float(np.max(fleet.homes.volume_scale))
    if largest > float(np.min(fleet.params.mass_kg)):
        raise ValueError(f"cold_litres_bound needs every step's draw within its tank (V <= m): a draw of {largest:.1f} L "
                         f"meets a tank of {float(np.min(fleet.params.mass_kg)):.0f} L")
    model = plant_for(fleet.params)
    params, homes, bank = fleet.params, fleet.homes, jnp.asarray(fleet.bank)

    @jax.jit
    def run(t0):
        def body(carry, t):
            plant, cold = carry
            draw = draws_at(bank, fleet.seed, homes, jnp.full(t0.shape, t, jnp.int32))
            plant, out = model.step(params, plant, jnp.ones(t0.shape, jnp.int32), draw)
            return (plant, cold + jnp.where(out.served_c < params.t_min_c, draw, 0.0)), None

        (_, cold), _ = jax.lax.scan(body, (model.init(params, t0), jnp.zeros_like(t0)),
                                    jnp.arange(int(days) * fleet.steps_per_day))
        return cold

    return np.asarray(run(jnp.asarray(fleet.t0_c)))


# ----------------------------------------------------------------------------------
# Running a fleet
# ----------------------------------------------------------------------------------

@dataclasses.dataclass
class FleetRun:
    """What a run gives: per step the fleet's load and the homes' temperature histogram,
    per home the totals (NumPy), and the run's description."""

    load_units: np.ndarray  # int64 [S]
    temp_hist: np.ndarray  # int64 [S, 200] homes per 0.5 K bin of tank temperature after the step
    limit_units: np.ndarray  # int64 [S]
    per_home: dict[str, np.ndarray]  # cold_l, draw_l, elec_wh, heat_wh per home
    dt_s: float
    num_homes: int
    days: int

    @property
    def load_w(self) -> np.ndarray:
        return self.load_units.astype(np.float64) * UNIT_W

    @property
    def limit_w(self) -> np.ndarray:
        return np.where(self.limit_units >= NO_LIMIT_UNITS, np.inf, self.limit_units.astype(np.float64) * UNIT_W)

    def bands_c(self, percentiles: Sequence[float] = BANDS) -> np.ndarray:
        """Tank temperature percentiles per step from the histograms, [S, len(percentiles)]
        (each the upper edge of the bin where the share is reached)."""
        share = np.cumsum(self.temp_hist, axis=1) / np.maximum(self.temp_hist.sum(1, keepdims=True), 1)
        edges = TEMP_EDGES_C[1:]
        return np.stack([edges[np.argmax(share >= p / 100.0, axis=1)] for p in percentiles], axis=1)

    def window(self, start_h: float, hours: float) -> slice:
        first = int(round(start_h * 3600.0 / self.dt_s))
        return slice(first, first + int(round(hours * 3600.0 / self.dt_s)))

    def evening_peak_w(self, start_h: float = 16.0, hours: float = 6.0) -> float:
        """The largest load in the evening window of any day (16:00-22:00 by default)."""
        per_day = int(round(DAY_S / self.dt_s))
        return float(max(self.load_w[d * per_day:][self.window(start_h, hours)].max() for d in range(self.days)))

    def summary(self) -> dict[str, float]:
        load = self.load_w
        cold_per_day = self.per_home["cold_l"] / self.days
        limit = self.limit_w
        return dict(
            homes=float(self.num_homes), days=float(self.days),
            peak_kw=float(load.max() / 1e3), evening_peak_kw=self.evening_peak_w() / 1e3,
            energy_kwh=float(load.sum() * self.dt_s / 3.6e6),
            kwh_per_home_day=float(load.sum() * self.dt_s / 3.6e6 / self.num_homes / self.days),
            cold_l_per_home_day_mean=float(cold_per_day.mean()),
            cold_l_per_home_day_p95=float(np.percentile(cold_per_day, 95)),
            steps_over_limit=float(np.sum(load > limit)),
        )


def _whole_vectors(n: int) -> int:
    """``n`` homes rounded up to whole vectors of 16: XLA's CPU code computes a remainder with
    scalar code that rounds differently (one float32 ulp, see jaxheat.evaluation.evaluator.BLOCK), so a
    home's float totals would depend on how many homes share its array."""
    return -(-n // VECTOR_EPISODES) * VECTOR_EPISODES


def _pad_homes(state: FleetState, params, size: int):
    """Pad to ``size`` homes with copies of the last whose weight is 0 (counted nowhere)."""
    n = state.homes.weight.shape[0]
    if size == n:
        return state, params
    pad = lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], size - n, axis=0)])  # noqa: E731
    state = jax.tree.map(pad, state)
    state = state.replace(homes=state.homes.replace(weight=state.homes.weight.at[n:].set(0)))
    params = jax.tree.map(lambda x: pad(x) if jnp.ndim(x) else x, params)
    return state, params


def _day_runner(seed: int, steps: int, block: int | None, axis_name: str | None = None):
    """``(params, state, controller, signals, bank) -> (state, (load_units [steps], hist [steps,
    200]))``: ``steps`` steps of the fleet from its state; with ``block``, in blocks of that
    many homes (their integer totals summed in block order: the same as one pass); with
    ``axis_name``, the totals are over every process's homes (``psum``)."""

    def run(params, state, controller, signals, bank):
        def policy(s, key):
            now = signals_now(signals, s.homes, s.env_state.time_step[0])
            return controller.act(params, s, now)

        def record(step):
            load = jnp.sum(heating_units(step.state, step.info))
            hist = temp_histogram(step.next_state.env_state.temp_c, step.next_state.homes.weight)
            if axis_name is not None:
                load, hist = jax.lax.psum(load, axis_name), jax.lax.psum(hist, axis_name)
            return load, hist

        return rollout(params, state, policy, steps, None, step_fn=fleet_step(bank, seed), record=record,
                       block_size=None)

    if block is None:
        return run
    return lambda params, state, controller, signals, bank: map_blocks(
        lambda p, s: run(p, s, controller, signals, bank), params, state, block, sum_steps=True)


@partial(jax.jit, static_argnames=("seed", "steps", "block", "kinds"))
def _run_day(params, state, controller, signals, bank, seed: int, steps: int, block: int | None, kinds: tuple):
    """One jitted day; the controller, the signals and the bank are arguments, so a run of
    other signals (the dual ascent's prices) or another fleet of the same size reuses it.
    ``kinds``: the controller's classes (:func:`jaxheat.core.pytrees.type_signature`)."""
    return _day_runner(seed, steps, block)(params, state, controller, signals, bank)


def run_fleet(fleet: Fleet, controller, signals: FleetSignals, days: int, *, block_size: int | str | None = "auto",
              progress: bool | None = False) -> FleetRun:
    """Run the fleet for ``days`` continuing days under ``controller`` and ``signals``, one
    jitted day at a time (so a long run compiles once and shows progress per day).

    Under ``jax.distributed`` (``jax.process_count() > 1``) every process runs its share of
    the homes (contiguous, in process order) and the fleet's totals, the coordinator's
    included, are summed over processes in integers (``psum``): the same loads, histograms,
    decisions and per-home litres and temperatures, bit for bit, as one process (per-home
    energy sums to float32 rounding); every process gets the whole :class:`FleetRun`."""

    if not isinstance(days, (int, np.integer)) or isinstance(days, bool) or days < 1:
        raise ValueError(f"days must be an integer >= 1, got {days!r}")
    per_day = fleet.steps_per_day
    if signals.num_steps < days * per_day:
        raise ValueError(f"signals cover {signals.num_steps} steps, the run needs {days * per_day} "
                         f"({days} days of {per_day}): make them with fleet_signals(fleet, days={days})")
    if signals.event.shape[1] != fleet.num_groups:
        raise ValueError(f"signals have events for {signals.event.shape[1]} groups, the fleet has {fleet.num_groups}")
    if jax.process_count() > 1:
        return _run_fleet_processes(fleet, controller, signals, days, progress)
    n = fleet.num_homes
    coupled = bool(getattr(controller, "coupled", True))
    block = None if coupled or block_size is None else (block_size_for(n) if block_size == "auto" else int(block_size))
    state = init_fleet_state(fleet, days * per_day)
    params = fleet.params
    size = _whole_vectors(n) if block is None else -(-n // block) * block
    state, params = _pad_homes(state, params, size)
    kinds = type_signature(controller)
    day = lambda p, st: _run_day(p, st, controller, signals, jnp.asarray(fleet.bank), fleet.seed, per_day, block,  # noqa: E731
                                 kinds)
    state, loads, hists = _run_days(lambda st: day(params, st), state, days, progress)
    return _fleet_run(fleet, signals, days, loads, hists, jax.tree.map(np.asarray, _per_home_totals(state)))


PNNL_SHED_KW = 1.64  # per resistance heater, PNNL's CTA-2045 lab tests, for 4.5 kW US elements
PNNL_ELEMENT_KW = 4.5
REBOUND_HOURS = 4.0  # the rebound is the largest load in this many hours after a shed ends


def compare_runs(run: FleetRun, baseline: FleetRun, events: Sequence[Event] = (),
                 mean_element_kw: float | None = None) -> dict[str, float]:
    """A run's fleet metrics against the baseline's on the same homes and days: peak and
    evening peak (kW) and their reduction, the energy shifted (half the summed absolute
    difference of the loads, kWh), cold litres per home and day (mean, p95, and the mean's
    increase), and per event the per-heater shed or load-up (kW, the mean load difference
    over the event per home it was sent to) and, after a shed, the rebound peak (the
    largest load in the 4 hours after it) against the baseline's own peak. ``mean_element_kw`` scales
    PNNL's 1.64 kW per 4.5 kW heater to our elements."""
    if run.load_w.shape != baseline.load_w.shape or run.num_homes != baseline.num_homes:
        raise ValueError("compare_runs needs the run and its baseline on the same homes and days")
    out = {f"{k}": v for k, v in run.summary().items()}
    base_peak = float(baseline.load_w.max())
    out["baseline_peak_kw"] = base_peak / 1e3
    out["baseline_evening_peak_kw"] = baseline.evening_peak_w() / 1e3
    out["evening_peak_reduction"] = 1.0 - run.evening_peak_w() / max(baseline.evening_peak_w(), 1e-9)
    out["energy_shifted_kwh"] = float(0.5 * np.abs(run.load_w - baseline.load_w).sum() * run.dt_s / 3.6e6)
    base_cold = baseline.per_home["cold_l"] / baseline.days
    out["baseline_cold_l_per_home_day_mean"] = float(base_cold.mean())
    out["cold_l_per_home_day_increase"] = out["cold_l_per_home_day_mean"] - float(base_cold.mean())
    if mean_element_kw is not None:
        out["pnnl_shed_kw_scaled"] = PNNL_SHED_KW * mean_element_kw / PNNL_ELEMENT_KW
    for i, e in enumerate(events):
        window = run.window(e.start_h, e.duration_h)
        homes = run.num_homes if e.group is None else int(np.sum(run.per_home["group"] == e.group))
        diff_kw = (baseline.load_w[window] - run.load_w[window]).mean() / 1e3 / max(homes, 1)
        out[f"event{i}_{e.kind}_kw_per_heater"] = float(diff_kw if e.kind == "shed" else -diff_kw)
        if e.kind == "shed":
            after = run.window(e.start_h + e.duration_h, REBOUND_HOURS)
            out[f"event{i}_rebound_peak_kw"] = float(run.load_w[after].max() / 1e3)
            out[f"event{i}_rebound_vs_baseline_peak"] = float(run.load_w[after].max() / base_peak)
    return out


def _run_days(day, state, days: int, progress):
    """``day(state) -> (state, (load, hist))`` for ``days`` days, with a bar; the records as int64 NumPy."""
    from tqdm.auto import tqdm

    loads, hists = [], []
    for _ in tqdm(range(days), desc="fleet days", unit="day", disable=None if progress is None else not progress):
        state, (load, hist) = day(state)
        loads.append(np.asarray(load.addressable_data(0), np.int64))  # a replicated result: this process's copy
        hists.append(np.asarray(hist.addressable_data(0), np.int64))
    return state, loads, hists


def _per_home_totals(state: FleetState) -> dict:
    """What a run reports per home (with each home's weight, to drop the padding)."""
    totals = state.tally
    out = {name: getattr(totals, name) for name in ("cold_l", "draw_l", "elec_wh", "heat_wh", "deficit_cl")}
    return {**out, "final_temp_c": totals.env_state.temp_c, "weight": state.homes.weight}


def _fleet_run(fleet: Fleet, signals: FleetSignals, days: int, loads, hists, totals: dict) -> FleetRun:
    real = np.asarray(totals.pop("weight")) > 0
    per_home = {name: np.asarray(values)[real] for name, values in totals.items()}
    per_home["group"] = np.asarray(fleet.homes.group)
    return FleetRun(load_units=np.concatenate(loads), temp_hist=np.concatenate(hists),
                    limit_units=np.asarray(signals.limit_units[:days * fleet.steps_per_day], np.int64),
                    per_home=per_home, dt_s=float(np.asarray(fleet.params.dt_s)), num_homes=fleet.num_homes,
                    days=int(days))


def _run_fleet_processes(fleet: Fleet, controller, signals: FleetSignals, days: int, progress) -> FleetRun:
    """:func:`run_fleet` with the homes sharded over every device of every process."""
    from jax.experimental import multihost_utils
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    devices = jax.devices()
    mine = [i for i, d in enumerate(devices) if d.process_index == jax.process_index()]
    if mine != list(range(mine[0], mine[0] + len(mine))):
        raise RuntimeError("jaxheat.fleet needs each process's devices next to each other in jax.devices()")
    n, per_day = fleet.num_homes, fleet.steps_per_day
    share = _whole_vectors(-(-n // len(devices)))  # homes per device, the last ones padded with homes of weight 0
    start, stop = min(n, mine[0] * share), min(n, (mine[-1] + 1) * share)
    if start >= stop:
        raise ValueError(f"a fleet of {n} homes cannot be shared by {len(devices)} devices: give every one a home")
    local = fleet.slice(start, stop)
    state, params = _pad_homes(init_fleet_state(local, days * per_day), local.params, share * len(mine))
    mesh = Mesh(np.array(devices), ("homes",))
    sharding = NamedSharding(mesh, PartitionSpec("homes"))
    to_global = lambda x: jax.make_array_from_process_local_data(sharding, np.asarray(x))  # noqa: E731
    home_leaves, rebuild = split_per_episode(params)
    home_leaves, state = [to_global(x) for x in home_leaves], jax.tree.map(to_global, state)
    if hasattr(controller, "axis_name"):
        controller = controller.replace(axis_name="homes")
    day = _day_runner(fleet.seed, per_day, None, axis_name="homes")
    homes = PartitionSpec("homes")
    run = jax.jit(jax.shard_map(lambda leaves, s: day(rebuild(leaves), s, controller, signals, fleet.bank), mesh=mesh,
                                in_specs=([homes] * len(home_leaves), homes), out_specs=(homes, PartitionSpec())))
    state, loads, hists = _run_days(lambda st: run(home_leaves, st), state, days,
                                    False if jax.process_index() != 0 else progress)
    gathered = jax.tree.map(lambda x: np.asarray(multihost_utils.process_allgather(x, tiled=True)),
                            _per_home_totals(state))
    return _fleet_run(fleet, signals, days, loads, hists, gathered)

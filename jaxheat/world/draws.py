"""Hot-water draw series: litres drawn in each step, for ``Task.draw_l``.

* :class:`DrawGenerator`: a stochastic, DHWcalc-like generator (Jordan & Vajen 2001):
  draws of a few types (a short tap, a medium tap, a shower, a bath), each with a flow in
  litres per minute and a duration, a Poisson number of each per day, and start times
  drawn from an hourly profile with morning and evening peaks. Pure JAX, so the PPO
  trainer draws a new day at every reset inside jit.
* :func:`load_vdi_4655`: real profiles: the VDI 4655 typical days of a single-family
  house (10 day types: winter/transition/summer, workday/Sunday, clear/cloudy), at 2-minute
  resolution, scaled to litres with the standard's own daily DHW energy in each of its 15
  climate regions (150 days). Shipped as ``jaxheat/world/data/vdi4655_dhw_efh.csv`` (derived
  from the tables of the ``demandlib`` package, MIT; see ``jaxheat/world/data/README.md``).
* :class:`DrawBank`: fixed rows of draws to sample from (e.g. the real days).

Every series is in litres per step of ``dt_s`` (120 s by default) from midnight; a draw's
volume is counted at the tank's temperature (no mixing valve is modelled).
"""

from __future__ import annotations

import csv
from functools import lru_cache, partial
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

DATA_FILE = Path(__file__).parent / "data" / "vdi4655_dhw_efh.csv"
DAY_S = 86400
VDI_DAY_TYPES = ("UWH", "UWB", "USH", "USB", "SWX", "SSX", "WWH", "WWB", "WSH", "WSB")

# Hourly start-time weights from midnight: a morning peak (6-9 h), a smaller midday and an
# evening peak (18-22 h), the shape of DHWcalc's default single-family profile.
HOURLY_WEIGHTS = (
    0.2,
    0.1,
    0.1,
    0.1,
    0.2,
    1.0,
    3.0,
    4.0,
    3.0,
    1.5,
    1.0,
    1.0,
    1.2,
    1.0,
    0.8,
    0.8,
    1.0,
    1.5,
    2.5,
    3.0,
    2.5,
    1.8,
    1.0,
    0.5,
)
# (name, draws per day, flow L/min, minutes): about 126 litres a day on average.
DRAW_TYPES = (
    ("short", 16.0, 1.0, 1.0),
    ("medium", 8.0, 6.0, 1.0),
    ("shower", 1.2, 8.0, 5.0),
    ("bath", 0.1, 14.0, 10.0),
)


@struct.dataclass
class DrawGenerator:
    """Random days of draws. ``sample(key, shape) -> [*shape, days * 86400 / dt_s]`` litres
    per step; each day is drawn on its own. ``scale`` multiplies every volume."""

    days: int = struct.field(pytree_node=False, default=1)
    dt_s: float = struct.field(pytree_node=False, default=120.0)
    scale: float = struct.field(pytree_node=False, default=1.0)
    draw_types: tuple = struct.field(pytree_node=False, default=DRAW_TYPES)
    hourly_weights: tuple = struct.field(pytree_node=False, default=HOURLY_WEIGHTS)

    def __post_init__(self):
        if isinstance(self.days, bool) or not isinstance(self.days, (int, np.integer)) or not 1 <= self.days <= 366:
            raise ValueError(f"DrawGenerator.days must be an integer in [1, 366], got {self.days!r}")
        if not (np.isfinite(self.dt_s) and self.dt_s > 0 and (DAY_S / self.dt_s).is_integer()):
            raise ValueError(f"DrawGenerator.dt_s must divide a day (86400 s) into whole steps, got {self.dt_s!r}")
        if not (np.isfinite(self.scale) and self.scale >= 0):
            raise ValueError(f"DrawGenerator.scale must be a finite number >= 0, got {self.scale!r}")
        weights = np.asarray(self.hourly_weights, float)
        if weights.shape != (24,) or not np.all(np.isfinite(weights)) or np.any(weights < 0) or weights.sum() <= 0:
            raise ValueError("DrawGenerator.hourly_weights must be 24 finite weights >= 0, not all 0")
        for item in self.draw_types:
            if len(item) != 4 or not all(np.isfinite(v) and v >= 0 for v in item[1:]):
                raise ValueError(
                    f"DrawGenerator.draw_types holds (name, per day, L/min, minutes) with numbers >= 0, got {item!r}"
                )

    @property
    def steps_per_day(self) -> int:
        return int(DAY_S / self.dt_s)

    @property
    def horizon(self) -> int:
        return self.days * self.steps_per_day

    @property
    def mean_daily_l(self) -> float:
        """Expected litres per day."""
        return self.scale * sum(n * flow * minutes for _, n, flow, minutes in self.draw_types)

    def _day(self, key):
        """One day: litres per step [steps_per_day]."""
        steps = self.steps_per_day
        log_weights = jnp.log(jnp.asarray(self.hourly_weights, jnp.float32) + 1e-30)
        day = jnp.zeros(steps, jnp.float32)
        for k, (_, per_day, flow, minutes) in enumerate(self.draw_types):
            if per_day == 0 or flow == 0 or minutes == 0:
                continue
            slots = int(np.ceil(per_day + 5 * np.sqrt(per_day) + 2))
            k_n, k_h, k_u = jax.random.split(jax.random.fold_in(key, k), 3)
            count = jax.random.poisson(k_n, per_day)
            hour = jax.random.categorical(k_h, log_weights, shape=(slots,))
            start = ((hour + jax.random.uniform(k_u, (slots,))) * (3600.0 / self.dt_s)).astype(jnp.int32)
            day = place_draws(day, start, jnp.arange(slots) < count, self.scale * flow, minutes, self.dt_s)
        return day

    def sample(self, key: jax.Array, shape: tuple[int, ...] = ()) -> jax.Array:
        return _sample(self, key, tuple(int(n) for n in shape))


def place_draws(day, start, live, flow_l_per_min, minutes: float, dt_s: float):
    """``day`` (litres per step) with a draw of ``flow * minutes`` litres spread evenly over
    its steps from each ``start`` step where ``live``; a late draw wraps to the morning."""
    steps = day.shape[-1]
    length = max(1, int(np.ceil(minutes * 60.0 / dt_s)))
    per_step = flow_l_per_min * minutes / length
    idx = (start[:, None] + jnp.arange(length)[None, :]) % steps
    return day.at[idx.reshape(-1)].add(jnp.repeat(jnp.where(live, per_step, 0.0), length))


@partial(jax.jit, static_argnames=("shape",))
def _sample(generator: DrawGenerator, key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    """``generator``'s days for a batch ``shape``, jitted (op by op it is several times slower)."""
    n = int(np.prod(shape)) if shape else 1
    keys = jax.random.split(key, n * generator.days)
    days = jax.vmap(generator._day)(keys).reshape(n, generator.horizon)
    return days.reshape(shape + (generator.horizon,))


ROUTINE_KEY = 1_000  # folded into a household's key: whether it keeps a weekly routine


@struct.dataclass
class HouseholdGenerator:
    """Weeks of households whose habits persist, so that a home's history tells about its
    next days (the VDI weeks repeat exactly; :class:`DrawGenerator`'s days are independent).

    A household is drawn once: its clock (its draws come ``shift_h`` hours from the
    generator's profile, uniform in +-1.5 h), its volume factor (uniform 0.6-1.4 on every
    draw type's count), its showers a day (uniform 0.5-2.0, in place of the generator's 1.2)
    and its bath days (each day of the week with probability 0.2; a bath those days at its
    evening peak, 19 h + its shift). Each day then draws the generator's draw types with
    those counts (Poisson), at times from the generator's hourly profile moved by the
    household's shift, plus that day's own noise (normal, 0.25 h, the same for the day's
    draws). ``sample(key, shape) -> [*shape, weeks * 7 * 86400 / dt_s]``; week 1 starts on
    a Monday.

    ``routine_share`` (0-1, default 0): the chance that a household keeps a strict weekly
    routine, every week a copy of its first, day for day, as the VDI weeks are. At 0 every
    household is what it was without it, bit for bit."""

    weeks: int = struct.field(pytree_node=False, default=1)
    dt_s: float = struct.field(pytree_node=False, default=120.0)
    routine_share: float = struct.field(pytree_node=False, default=0.0)

    def __post_init__(self):
        if isinstance(self.weeks, bool) or not isinstance(self.weeks, (int, np.integer)) or not 1 <= self.weeks <= 52:
            raise ValueError(f"HouseholdGenerator.weeks must be an integer in [1, 52], got {self.weeks!r}")
        if not (np.isfinite(self.dt_s) and self.dt_s > 0 and (DAY_S / self.dt_s).is_integer()):
            raise ValueError(f"HouseholdGenerator.dt_s must divide a day (86400 s) into whole steps, got {self.dt_s!r}")
        share = self.routine_share
        if (
            isinstance(share, bool)
            or not isinstance(share, (int, float, np.integer, np.floating))
            or not 0 <= share <= 1
        ):
            raise ValueError(f"HouseholdGenerator.routine_share must be a number in [0, 1], got {share!r}")

    def sample(self, key: jax.Array, shape: tuple[int, ...] = ()) -> jax.Array:
        return _households(self, key, tuple(int(n) for n in shape))

    def household_week(self, key):
        """One household: litres per step over its weeks."""
        base = DrawGenerator(dt_s=self.dt_s)
        steps = int(DAY_S / self.dt_s)
        k_shift, k_volume, k_showers, k_bath, k_days = jax.random.split(key, 5)
        shift_h = jax.random.uniform(k_shift, (), minval=-1.5, maxval=1.5)
        volume = jax.random.uniform(k_volume, (), minval=0.6, maxval=1.4)
        showers = jax.random.uniform(k_showers, (), minval=0.5, maxval=2.0)
        bath_days = jax.random.bernoulli(k_bath, 0.2, (7,))
        log_weights = jnp.log(jnp.asarray(base.hourly_weights, jnp.float32) + 1e-30)
        per_step_h = 3600.0 / self.dt_s

        def one_day(day_key, weekday):
            k_noise, k_types, k_bath_time = jax.random.split(day_key, 3)
            offset_h = shift_h + 0.25 * jax.random.normal(k_noise, ())
            day = jnp.zeros(steps, jnp.float32)
            for k, (name, per_day, flow, minutes) in enumerate(base.draw_types):
                if name == "bath":
                    continue  # baths come on the household's bath days only
                rate = volume * (showers if name == "shower" else per_day)
                slots = int(np.ceil(2.0 * 1.4 * per_day + 5 * np.sqrt(2.0 * 1.4 * per_day) + 2))
                k_n, k_h, k_u = jax.random.split(jax.random.fold_in(k_types, k), 3)
                hour = jax.random.categorical(k_h, log_weights, shape=(slots,))
                start = jnp.mod((hour + jax.random.uniform(k_u, (slots,)) + offset_h) * per_step_h, steps)
                day = place_draws(
                    day,
                    start.astype(jnp.int32),
                    jnp.arange(slots) < jax.random.poisson(k_n, rate),
                    flow,
                    minutes,
                    self.dt_s,
                )
            _, _, bath_flow, bath_minutes = next(t for t in base.draw_types if t[0] == "bath")
            bath_start = jnp.mod((19.0 + offset_h + 0.5 * jax.random.uniform(k_bath_time, (1,))) * per_step_h, steps)
            return place_draws(
                day, bath_start.astype(jnp.int32), bath_days[weekday][None], bath_flow, bath_minutes, self.dt_s
            )

        days = 7 * self.weeks
        litres = jax.vmap(one_day)(jax.random.split(k_days, days), jnp.arange(days) % 7)
        # its own key (folded, so the five above, and every household at share 0, stay as they were)
        routine = jax.random.bernoulli(jax.random.fold_in(key, ROUTINE_KEY), float(self.routine_share))
        return jnp.where(routine, litres[jnp.arange(days) % 7], litres).reshape(-1)


@partial(jax.jit, static_argnames=("shape",))
def _households(generator: HouseholdGenerator, key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    n = int(np.prod(shape)) if shape else 1
    # lax.map, not vmap: the same draws bit for bit, and it compiles in 5.5 s where vmap took 7.7
    weeks = jax.lax.map(generator.household_week, jax.random.split(key, n))
    return weeks.reshape(shape + (weeks.shape[-1],))


@struct.dataclass
class DrawBank:
    """Rows of draws ``[R, H]`` litres per step; ``sample`` picks rows uniformly."""

    draws: Any  # [R, H] float32

    @property
    def horizon(self) -> int:
        return int(np.shape(self.draws)[-1])

    def __post_init__(self):
        draws = np.asarray(self.draws, np.float64)
        if draws.ndim != 2 or draws.shape[0] < 1 or not np.all(np.isfinite(draws)) or np.any(draws < 0):
            raise ValueError(
                f"DrawBank.draws must be a finite [rows, steps] array of litres >= 0, got shape {draws.shape}"
            )

    def sample(self, key: jax.Array, shape: tuple[int, ...] = ()) -> jax.Array:
        rows = jax.random.randint(key, shape, 0, np.shape(self.draws)[0])
        return jnp.asarray(self.draws, jnp.float32)[rows]


@lru_cache(maxsize=1)
def _vdi_table():
    with DATA_FILE.open() as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    regions = sum(1 for name in header if name.startswith("f_try"))
    day_types = tuple(r[0] for r in body)
    factors = np.array([[float(x) for x in r[1 : 1 + regions]] for r in body])  # [day type, region]
    shares = np.array([[float(x) for x in r[1 + regions :]] for r in body])  # [day type, 720]
    return day_types, factors, shares


def load_vdi_4655(persons: int = 4, kwh_per_person_year: float = 500.0, delta_c: float = 45.0):
    """The VDI 4655 single-family typical days as litres per 2-minute step.

    Returns ``(draws [150, 720], labels)``: every (climate region 1-15, day type) pair, with
    the day's DHW energy ``Q = persons * kwh_per_person_year * (1/365 + persons * F_TWW_TT)``
    (VDI 4655 eq. 6.4; 500 kWh per person and year is its default) turned into litres of
    water heated by ``delta_c`` (default 45 K: 10 -> 55 degC). ``labels`` are
    ``"TRY01-WWB"``-style names (region, then W/U/S season, W/S workday/Sunday, H/B clear/
    cloudy, X either).
    """
    if isinstance(persons, bool) or not isinstance(persons, (int, np.integer)) or not 1 <= persons <= 12:
        raise ValueError(f"persons must be an integer in [1, 12] (VDI 4655's range for a house), got {persons!r}")
    for name, value in (("kwh_per_person_year", kwh_per_person_year), ("delta_c", delta_c)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    day_types, factors, shares = _vdi_table()
    annual_kwh = persons * kwh_per_person_year
    daily_kwh = np.maximum(annual_kwh * (1.0 / 365.0 + persons * factors), 0.0)  # [day type, region]
    litres_per_kwh = 3.6e6 / (4184.0 * delta_c)
    draws, labels = [], []
    for region in range(factors.shape[1]):
        for d, day in enumerate(day_types):
            draws.append(shares[d] * daily_kwh[d, region] * litres_per_kwh)
            labels.append(f"TRY{region + 1:02d}-{day}")
    return np.asarray(draws, np.float32), labels


def read_step_csv(path, optional: tuple[str, ...] = ("ambient_c", "wetbulb_c")) -> dict[str, np.ndarray]:
    """Per-step columns of a CSV, one row per step: ``litres`` (the litres drawn in the step,
    >= 0) and any of ``optional`` that its header has (e.g. the air's ``ambient_c`` and
    ``wetbulb_c``, degC, as ``Task`` conditions). ``ValueError`` names the row and column."""
    path = Path(path)
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            if reader.fieldnames is None or "litres" not in reader.fieldnames:
                raise ValueError(
                    f"{path}: needs a header with a 'litres' column (one row per step), got {reader.fieldnames}"
                )
            names = ["litres"] + [name for name in optional if name in reader.fieldnames]
            columns = {name: [] for name in names}
            for line, row in enumerate(reader, start=2):
                for name in names:
                    try:
                        value = float(row[name])
                    except (TypeError, ValueError):
                        raise ValueError(f"{path}:{line}: {name} must be a number, got {row[name]!r}") from None
                    if not np.isfinite(value) or (name == "litres" and value < 0):
                        raise ValueError(
                            f"{path}:{line}: {name} must be a finite number"
                            f"{' >= 0' if name == 'litres' else ''}, got {value}"
                        )
                    columns[name].append(value)
    except OSError as err:
        raise ValueError(f"cannot read draws {path}: {err.strerror or err}") from None
    if not columns["litres"]:
        raise ValueError(f"{path}: no rows")
    return {name: np.asarray(values) for name, values in columns.items()}


def read_draws_csv(path) -> np.ndarray:
    """The ``litres`` column of :func:`read_step_csv`: the litres drawn in each step."""
    return read_step_csv(path, optional=())["litres"]


def vdi_week(persons: int = 4, region: int = 4, season: str = "W"):
    """Seven consecutive VDI days (Monday first) of one region and season (W, U or S):
    workdays alternate cloudy and clear, Saturday and Sunday are the Sunday type; [5040]."""
    if season not in ("W", "U", "S"):
        raise ValueError(f"season must be W (winter), U (transition) or S (summer), got {season!r}")
    draws, labels = load_vdi_4655(persons)
    by_label = dict(zip(labels, draws))
    if season == "S":
        workdays, sundays = ["SWX"] * 5, ["SSX"] * 2
    else:
        workdays, sundays = [f"{season}WB", f"{season}WH"] * 2 + [f"{season}WB"], [f"{season}SH", f"{season}SB"]
    return np.concatenate([by_label[f"TRY{region:02d}-{day}"] for day in workdays + sundays])

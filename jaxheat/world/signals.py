"""Price and carbon signals for tasks: built-in real data, tariff presets and banks to draw from.

A task's ``price`` and ``carbon`` are per-step arrays over its horizon (``DESIGN.md``
section 4). This module makes them from hourly series, the way a day-ahead market or a
time-of-use tariff gives them: step ``j`` of a window starting at hour ``h0`` takes the
value of hour ``h0 + floor(j * dt_s / 3600)``.

* :func:`load_de_2018`: the built-in German day-ahead prices and grid carbon intensity of
  2018, hour by hour (``jaxheat/world/data/README.md``: sources, licences, derivation);
* :func:`two_rate_night` and :func:`peak_window`: synthetic time-of-use tariffs;
* :func:`windows`: per-step windows of an hourly series, one per start hour;
* :class:`SignalBank`: a set of per-step signals that a ``TaskDistribution`` draws a row
  from for every task (training on random real days).

No network: the data are files in the package.
"""

from __future__ import annotations

import dataclasses
from importlib import resources

import jax
import jax.numpy as jnp
import numpy as np

DATA_FILE = "de_2018_hourly.csv"
HOURS_PER_YEAR = 8760


@dataclasses.dataclass(frozen=True, eq=False)
class HourlySignals:
    """Hourly series: ``price`` (currency per kWh), ``carbon`` (gCO2 per kWh), ``hours`` (labels)."""

    price: np.ndarray
    carbon: np.ndarray
    hours: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.price)


def load_de_2018() -> HourlySignals:
    """Germany 2018: day-ahead price in EUR/kWh (SMARD, CC BY 4.0) and grid-mix carbon in
    gCO2eq/kWh (ENTSO-E generation x Tranberg et al. 2019 factors), 8760 hours from local
    midnight of 1 January. Read from the file in the package; no network."""
    text = resources.files("jaxheat.world").joinpath("data", DATA_FILE).read_text()
    lines = text.strip().splitlines()
    if lines[0].split(",") != ["local_time", "price_eur_per_kwh", "carbon_g_per_kwh"]:
        raise ValueError(f"{DATA_FILE}: unexpected header {lines[0]!r}")
    rows = [line.split(",") for line in lines[1:]]
    values = np.array([[float(r[1]), float(r[2])] for r in rows])
    if values.shape != (HOURS_PER_YEAR, 2) or not np.all(np.isfinite(values)):
        raise ValueError(f"{DATA_FILE}: expected {HOURS_PER_YEAR} finite rows, got {values.shape[0]}")
    return HourlySignals(price=values[:, 0], carbon=values[:, 1], hours=tuple(r[0] for r in rows))


def _steps_per_hour(dt_s: float) -> float:
    dt_s = float(dt_s)
    if not (np.isfinite(dt_s) and 0 < dt_s <= 3600):
        raise ValueError(f"dt_s must be in (0, 3600] s to take hourly signals, got {dt_s}")
    return 3600.0 / dt_s


def windows(hourly, start_hours, num_steps: int, dt_s: float = 120.0) -> np.ndarray:
    """Per-step windows of an hourly series: ``out[i, j] = hourly[start_hours[i] + floor(j*dt_s/3600)]``,
    float32 ``[len(start_hours), num_steps]``. A window must end within the series."""
    hourly = np.asarray(hourly, np.float64)
    starts = np.atleast_1d(np.asarray(start_hours))
    if int(num_steps) != num_steps or num_steps < 1:
        raise ValueError(f"num_steps must be an integer >= 1, got {num_steps}")
    if starts.size and (np.any(starts != np.round(starts)) or starts.min() < 0):
        raise ValueError("start_hours must be integers >= 0")
    hour_of_step = np.floor(np.arange(int(num_steps)) / _steps_per_hour(dt_s)).astype(np.int64)
    index = starts.astype(np.int64)[:, None] + hour_of_step[None, :]
    if index.size and index.max() >= len(hourly):
        raise ValueError(
            f"a window of {num_steps} steps of {dt_s:g} s from hour {int(starts.max())} runs past the "
            f"series' {len(hourly)} hours"
        )
    return hourly[index].astype(np.float32)


def daily_starts(hour_of_day: int, num_steps: int, dt_s: float = 120.0, hours: int = HOURS_PER_YEAR) -> np.ndarray:
    """The start hour of every day's window at ``hour_of_day`` that ends within ``hours``."""
    if int(hour_of_day) != hour_of_day or not 0 <= hour_of_day < 24:
        raise ValueError(f"hour_of_day must be an integer in [0, 23], got {hour_of_day}")
    span = int(np.ceil(num_steps / _steps_per_hour(dt_s)))
    starts = np.arange(int(hour_of_day), hours, 24)
    return starts[starts + span <= hours]


def _tariff(hourly_day: np.ndarray, num_steps: int, dt_s: float, start_hour: int) -> np.ndarray:
    """A 24-hour price profile repeated over the days, as a per-step window from ``start_hour``."""
    if int(start_hour) != start_hour or not 0 <= start_hour < 24:
        raise ValueError(f"start_hour must be an integer in [0, 23], got {start_hour}")
    days = int(np.ceil((start_hour + num_steps / _steps_per_hour(dt_s)) / 24)) + 1
    return windows(np.tile(hourly_day, days), [start_hour], num_steps, dt_s)[0]


def _rates(name: str, **rates) -> None:
    for key, value in rates.items():
        if not np.isfinite(value):
            raise ValueError(f"{name}: {key} must be finite, got {value}")


def _hours(name: str, first: int, last: int) -> np.ndarray:
    """Mask of the hours from ``first`` up to, not including, ``last`` (wrapping past midnight)."""
    for key, h in (("first", first), ("last", last)):
        if int(h) != h or not 0 <= h < 24:
            raise ValueError(f"{name}: the {key} hour must be an integer in [0, 23], got {h}")
    hours = np.arange(24)
    return (hours >= first) & (hours < last) if first <= last else (hours >= first) | (hours < last)


def two_rate_night(
    num_steps: int,
    dt_s: float = 120.0,
    start_hour: int = 19,
    *,
    day_rate: float = 0.34,
    night_rate: float = 0.22,
    night_hours: tuple[int, int] = (23, 6),
) -> np.ndarray:
    """Two-rate tariff (like the UK's Economy 7): ``night_rate`` for the 7 hours from 23:00 to
    06:00 (``night_hours``), ``day_rate`` otherwise, in currency per kWh; per step from
    ``start_hour`` o'clock."""
    _rates("two_rate_night", day_rate=day_rate, night_rate=night_rate)
    night = _hours("two_rate_night", *night_hours)
    return _tariff(np.where(night, night_rate, day_rate), num_steps, dt_s, start_hour)


def peak_window(
    num_steps: int,
    dt_s: float = 120.0,
    start_hour: int = 19,
    *,
    base_rate: float = 0.28,
    peak_rate: float = 0.45,
    peak_hours: tuple[int, int] = (17, 21),
) -> np.ndarray:
    """Peak-window tariff: ``peak_rate`` from 17:00 to 21:00 (``peak_hours``), ``base_rate``
    otherwise, in currency per kWh; per step from ``start_hour`` o'clock."""
    _rates("peak_window", base_rate=base_rate, peak_rate=peak_rate)
    peak = _hours("peak_window", *peak_hours)
    return _tariff(np.where(peak, peak_rate, base_rate), num_steps, dt_s, start_hour)


TARIFF_PRESETS = {"two_rate_night": two_rate_night, "peak_window": peak_window}


class SignalBank:
    """Rows of per-step signals to draw a task's ``price`` and ``carbon`` from, one row per task.

    ``price`` and ``carbon`` are ``[n, H]`` (``carbon`` may be None: zero). Drawn rows are
    uniform over the n. Hashable by identity, so a ``TaskDistribution`` holding it can be
    closed over by jitted code.
    """

    def __init__(self, price, carbon=None):
        price = np.asarray(price, np.float32)
        carbon = np.zeros_like(price) if carbon is None else np.asarray(carbon, np.float32)
        for name, value in (("price", price), ("carbon", carbon)):
            if value.ndim != 2 or value.shape[0] < 1 or value.shape[1] < 1:
                raise ValueError(
                    f"SignalBank.{name} must be [rows, steps] with at least one of each, got shape {value.shape}"
                )
            if not np.all(np.isfinite(value)):
                raise ValueError(f"SignalBank.{name} must be finite")
        if carbon.shape != price.shape:
            raise ValueError(f"SignalBank.carbon must have the shape of price {price.shape}, got {carbon.shape}")
        self.price, self.carbon = price, carbon

    @property
    def horizon(self) -> int:
        return int(self.price.shape[1])

    def __len__(self) -> int:
        return int(self.price.shape[0])

    def sample(self, key: jax.Array, shape: tuple[int, ...] = ()) -> tuple[jax.Array, jax.Array]:
        """``(price, carbon)`` of shape ``shape + (H,)``: a random row per task."""
        rows = jax.random.randint(key, shape, 0, len(self))
        return jnp.asarray(self.price)[rows], jnp.asarray(self.carbon)[rows]

    def split(self, every: int = 5, offset: int = 0) -> tuple["SignalBank", "SignalBank"]:
        """``(train, held_out)``: every ``every``-th row from ``offset`` held out, the rest kept."""
        if int(every) != every or every < 2 or not 0 <= offset < every:
            raise ValueError(f"split needs an integer every >= 2 and 0 <= offset < every, got {every}, {offset}")
        held = np.arange(len(self)) % every == offset
        if held.all() or not held.any():
            raise ValueError(f"split of {len(self)} rows by every={every} leaves one side empty")
        return (SignalBank(self.price[~held], self.carbon[~held]), SignalBank(self.price[held], self.carbon[held]))

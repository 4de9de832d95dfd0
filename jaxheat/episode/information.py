"""What an observation tells of the draws: the information modes, as parts.

A mode is an object (:class:`Information`); an :class:`jaxheat.episode.specs.ObservationSpec`
holds one. Each owns

* its **state**: what a controller must keep to know it (:meth:`Information.keeps_past`:
  the past draws, :class:`PastDraws`, kept in ``EnvState.history``; the oracle keeps
  nothing);
* its **observation**: the columns it adds after the day's clock (:meth:`Information.observe`,
  :meth:`Information.width`, their bounds :meth:`Information.bounds`), and the litres it
  expects in the bins ahead (:meth:`Information.draws_ahead`, what just-in-time plans on);
* **what is known live**: whether a controller in a home could know it as the day runs
  (:attr:`Information.known_live`: the past is, the task's own draws ahead are not).

The modes:

* :data:`ORACLE` (``"oracle"``): the litres the task will draw in each of the next bins of
  ``draw_bin_steps`` steps (a bound: no home knows its future);
* :data:`HISTORY` (``"history"``): only the past: the week's clock, the litres of the half hour
  under way, of the last 48 whole half hours and of the bins a week before the one under way
  and after it;
* :data:`FORECAST` (``"forecast"``): a forecaster's litres for the next bins, from the past
  alone (:data:`HISTORY_FORECASTER`, the median by weekday and half hour).

Names are the command line's, config files' and JSON's (:func:`information`); the code
passes the objects.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from jaxheat.core.checks import check_range
from jaxheat.world.clock import BINS_PER_DAY, DAYS_PER_WEEK, WEEK_BINS

DAY_S = 86400.0
HISTORY_BIN_S = 1800.0  # the past is kept in half hours (jaxheat.world.forecast.BINS_PER_DAY)
HISTORY_DAY_BINS = BINS_PER_DAY  # the history observation's past: the last 24 h of half hours


def signal_window(signal, time_step, num_steps: int):
    """``signal[..., t : t + num_steps]`` per episode, repeating the last value past the end."""
    import jax.numpy as jnp

    t = jnp.clip(time_step[..., None] + jnp.arange(num_steps), 0, signal.shape[-1] - 1)
    return jnp.take_along_axis(jnp.broadcast_to(signal, t.shape[:-1] + signal.shape[-1:]), t, axis=-1)


def draw_forecast(spec, state):
    """Litres the task will draw in each of the next ``spec.draw_forecast_bins`` bins of
    ``spec.draw_bin_steps`` steps from t on (0 past the episode's horizon), ``(..., bins)``."""
    import jax.numpy as jnp

    bins, width = spec.draw_forecast_bins, spec.draw_bin_steps
    if state.draw_l.shape[-1] == 0:
        return jnp.zeros(state.temp_c.shape + (bins,), jnp.float32)
    t = state.time_step[..., None] + jnp.arange(bins * width)
    inside = t < state.deadline_steps[..., None]
    window = jnp.where(inside, signal_window(state.draw_l, state.time_step, bins * width), 0.0)
    return window.reshape(window.shape[:-1] + (bins, width)).sum(-1)


@dataclasses.dataclass(frozen=True)
class Information:
    """Base of the information modes (module docstring): frozen, hashable, compared by class."""

    name: ClassVar[str] = ""
    help: ClassVar[str] = ""
    knowledge: ClassVar[str] = ""  # what a controller that reads it knows of the draws, as the tables say
    known_live: ClassVar[bool] = False  # a controller in a home could know it as the day runs
    keeps_past: ClassVar[bool] = False  # the state keeps the past draws (PastDraws) for it

    def width(self, bins: int) -> int:
        """Columns it adds to the observation after the day's clock, with ``bins`` draw bins."""
        return int(bins)

    def draws_ahead(self, spec, state):
        """The litres it expects in each of the ``spec.draw_forecast_bins`` bins ahead, ``(..., bins)``."""
        raise NotImplementedError

    def observe(self, params, spec, state) -> list:
        """The observation's columns it adds after the day's clock (a list of ``(..., k)`` arrays)."""
        return [self.draws_ahead(spec, state)]

    def bounds(self, spec, litres_max: float) -> tuple[list, list]:
        """Lows and highs of its columns (:meth:`observe`), for a Gymnasium box."""
        bins = spec.draw_forecast_bins
        return [0.0] * bins, [litres_max] * bins

    def check(self, spec, episode, dt_s) -> None:
        """``ValueError`` when it cannot be shown on an episode like ``episode`` with steps of
        ``dt_s`` seconds (None: not known, e.g. traced)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__.upper()}"


@dataclasses.dataclass(frozen=True, repr=False)
class Oracle(Information):
    name: ClassVar[str] = "oracle"
    help: ClassVar[str] = "the task's own draws ahead, in the next bins (a bound: no home knows its future)"
    knowledge: ClassVar[str] = "the task's own draws ahead (oracle: a bound)"

    def draws_ahead(self, spec, state):
        return draw_forecast(spec, state)


def _need_past(state, mode: "Information"):
    """The past the state keeps (a PastDraws, :mod:`jaxheat.episode.past`); ``ValueError`` when
    it keeps none (the empty mapping of a state started for the oracle)."""
    if isinstance(state.history, dict):
        raise ValueError(
            f"information {mode.name!r} reads the past draws the state keeps: start the episode with "
            f"jaxheat.reset(key, params, task, observation=spec) or init_state(task, params, observation=spec), "
            f"spec an ObservationSpec with information {mode!r}"
        )
    return state.history


@dataclasses.dataclass(frozen=True, repr=False)
class _Past(Information):
    """A mode that knows only the past draws: a continuing day keeps them, in half hours."""

    known_live: ClassVar[bool] = True
    keeps_past: ClassVar[bool] = True

    def draws_ahead(self, spec, state):
        return _need_past(state, self).forecast(state.time_step, spec.draw_forecast_bins)

    def check(self, spec, episode, dt_s) -> None:
        if not episode.continuing or spec.draw_forecast_bins < 1:
            raise ValueError(
                f"information {self.name!r} needs a continuing day with draw bins: EpisodeSpec(continuing=True) "
                f"and ObservationSpec.draw_forecast_bins >= 1 (the daily scenario's specs)"
            )
        if dt_s is None:  # traced: the bins' seconds are checked where the params are concrete
            return
        bin_s = np.asarray(dt_s, np.float64) * spec.draw_bin_steps
        check_range(
            f"ObservationSpec.draw_bin_steps * HeaterParams.dt_s under information {self.name!r}",
            np.abs(bin_s - HISTORY_BIN_S) < 1e-6,
            f"{HISTORY_BIN_S:g} s (the past's half hours)",
            bin_s,
        )


@dataclasses.dataclass(frozen=True, repr=False)
class History(_Past):
    name: ClassVar[str] = "history"
    help: ClassVar[str] = "the past draws only: the last 24 h and a week ago, in half hours"
    knowledge: ClassVar[str] = "the past draws only (history)"

    def width(self, bins: int) -> int:
        return 3 + HISTORY_DAY_BINS + int(bins)

    def observe(self, params, spec, state) -> list:
        import jax.numpy as jnp

        past = _need_past(state, self)
        week = (2.0 * jnp.pi / (DAYS_PER_WEEK * DAY_S)) * jnp.mod(state.time_step * params.dt_s, DAYS_PER_WEEK * DAY_S)
        return [
            jnp.stack([jnp.sin(week), jnp.cos(week), past.bin_l], axis=-1).astype(jnp.float32),
            past.window(state.time_step, -HISTORY_DAY_BINS, HISTORY_DAY_BINS),
            past.window(state.time_step, -WEEK_BINS, spec.draw_forecast_bins),
        ]

    def bounds(self, spec, litres_max: float) -> tuple[list, list]:
        bins, day = spec.draw_forecast_bins, HISTORY_DAY_BINS
        return [-1.0, -1.0] + [0.0] * (1 + day + bins), [1.0, 1.0] + [litres_max] * (1 + day + bins)


@dataclasses.dataclass(frozen=True, repr=False)
class Forecast(_Past):
    name: ClassVar[str] = "forecast"
    help: ClassVar[str] = "a forecaster's draws ahead, from the past draws alone (the median by weekday and half hour)"
    knowledge: ClassVar[str] = "a forecast from the past draws only (forecast)"


ORACLE, HISTORY, FORECAST = Oracle(), History(), Forecast()
_MODES: dict[str, Information] = {}


def register_information(mode: Information) -> Information:
    """Add an information mode (an :class:`Information` instance with a ``name``)."""
    if not isinstance(mode, Information) or not mode.name:
        raise TypeError(f"register_information takes a named jaxheat.episode.information.Information, got {mode!r}")
    _MODES[mode.name] = mode
    return mode


for _mode in (ORACLE, HISTORY, FORECAST):
    register_information(_mode)


def information_names() -> tuple[str, ...]:
    return tuple(_MODES)


def information(mode: "str | Information") -> Information:
    """The registered mode of that name (the command line's and JSON's), or the mode itself;
    ``ValueError`` lists the names."""
    if isinstance(mode, Information):
        return mode
    found = _MODES.get(mode) if isinstance(mode, str) else None
    if found is None:
        raise ValueError(f"information must be one of {', '.join(_MODES)}, got {mode!r}")
    return found

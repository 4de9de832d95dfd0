"""Forecasts of a home's draws from its own history alone (no oracle): pure JAX.

The history is binned as a home would keep it: litres per half hour (:data:`BINS_PER_DAY`
= 48 bins a day), each with its day of the week (0 = Monday). A forecaster is a small
pytree with three pure functions:

    state = f.init(prior_l)                         # prior_l: [48] litres per bin, a mean day
    state = f.update(state, weekday, bin, litres)   # after each half hour
    ahead = f.predict(state, weekday, bin, n)       # litres in the next n bins, from (weekday, bin)

Before it has seen anything a forecaster predicts its prior; :func:`generator_prior` is the
mean day of :class:`jaxheat.world.draws.DrawGenerator` (its expected litres per bin), the
documented prior of a controller that starts with no history.

* :class:`Persistence`: the same half hour yesterday;
* :class:`HistoricalMean`: the mean by day of the week and half hour, with forgetting:
  ``m <- (1 - forgetting) * m + forgetting * x`` at each new value;
* :class:`HistoricalQuantile`: the ``quantile`` by day of the week and half hour, tracked by
  stochastic gradient on the pinball loss: ``q <- q + step * s * (tau - [x < q])``, with
  ``s`` the prior's litres in that half hour plus 1 L (the step's scale), and ``q >= 0``.

``python bench/forecasters.py`` reports their error on the real VDI 4655 weeks.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxheat.world.clock import BINS_PER_DAY, DAYS_PER_WEEK


def generator_prior(generator=None) -> np.ndarray:
    """The expected litres per half hour of :class:`jaxheat.world.draws.DrawGenerator` (default
    settings unless given): each draw type's mean daily litres spread over the hours by its
    start-time weights (a draw is counted in the half hour it starts in, each half of an
    hour taking half of the hour's weight). [48] float32."""
    from jaxheat.world.draws import DrawGenerator

    g = DrawGenerator() if generator is None else generator
    weights = np.repeat(np.asarray(g.hourly_weights, np.float64), 2) / 2.0
    return (g.mean_daily_l * weights / weights.sum()).astype(np.float32)


def bin_litres(draw_l, steps_per_bin: int) -> np.ndarray:
    """Litres per step ``[..., S]`` as litres per bin of ``steps_per_bin`` steps ``[..., S / steps_per_bin]``."""
    draw_l = np.asarray(draw_l, np.float32)
    if draw_l.shape[-1] % steps_per_bin:
        raise ValueError(f"{draw_l.shape[-1]} steps are not whole bins of {steps_per_bin} steps")
    return draw_l.reshape(draw_l.shape[:-1] + (-1, steps_per_bin)).sum(-1)


def clock_of(half_hour, first_weekday: int = 0):
    """(day of the week, half hour of the day) of the absolute half hour ``half_hour`` (0: the
    first of a day that is ``first_weekday``)."""
    return jnp.mod(first_weekday + half_hour // BINS_PER_DAY, DAYS_PER_WEEK), jnp.mod(half_hour, BINS_PER_DAY)


def predict_from(forecaster, state, weekday, bin_, n: int):
    """``forecaster``'s litres for the ``n`` half hours from ``(weekday, bin_)`` on, that one
    included (its ``predict`` gives those after the one it is given)."""
    before_day = jnp.where(bin_ == 0, jnp.mod(weekday - 1, DAYS_PER_WEEK), weekday)
    return forecaster.predict(state, before_day, jnp.mod(bin_ - 1, BINS_PER_DAY), n)


def _ahead(weekday, bin_, n: int):
    """(weekday, bin) of the next ``n`` bins after ``(weekday, bin)``."""
    index = bin_ + 1 + jnp.arange(n)
    return jnp.mod(weekday + index // BINS_PER_DAY, DAYS_PER_WEEK), jnp.mod(index, BINS_PER_DAY)


@struct.dataclass
class Persistence:
    """The same half hour yesterday (the prior until it has seen one)."""

    def init(self, prior_l):
        return jnp.asarray(prior_l, jnp.float32)  # [48] the last value seen of each half hour

    def update(self, state, weekday, bin_, litres):
        return state.at[bin_].set(litres)

    def predict(self, state, weekday, bin_, n: int):
        return state[_ahead(weekday, bin_, n)[1]]


@struct.dataclass
class HistoricalMean:
    """The mean by day of the week and half hour, forgetting old values at ``forgetting``
    per new one (0.25: the last four weeks weigh about two thirds)."""

    forgetting: float = struct.field(pytree_node=False, default=0.25)

    def __post_init__(self):
        if not 0.0 < self.forgetting <= 1.0:
            raise ValueError(f"HistoricalMean.forgetting must be in (0, 1], got {self.forgetting!r}")

    def init(self, prior_l):
        return jnp.tile(jnp.asarray(prior_l, jnp.float32), (DAYS_PER_WEEK, 1))  # [7, 48]

    def update(self, state, weekday, bin_, litres):
        return state.at[weekday, bin_].set((1.0 - self.forgetting) * state[weekday, bin_] + self.forgetting * litres)

    def predict(self, state, weekday, bin_, n: int):
        days, bins = _ahead(weekday, bin_, n)
        return state[days, bins]


@struct.dataclass
class HistoricalQuantile:
    """The ``quantile`` by day of the week and half hour (pinball-loss SGD, step ``step``
    times the prior's litres there plus 1 L)."""

    quantile: float = struct.field(pytree_node=False, default=0.75)
    step: float = struct.field(pytree_node=False, default=0.5)

    def __post_init__(self):
        if not 0.0 < self.quantile < 1.0:
            raise ValueError(f"HistoricalQuantile.quantile must be in (0, 1), got {self.quantile!r}")
        if not self.step > 0.0:
            raise ValueError(f"HistoricalQuantile.step must be > 0, got {self.step!r}")

    def init(self, prior_l):
        prior = jnp.asarray(prior_l, jnp.float32)
        return {"q": jnp.tile(prior, (DAYS_PER_WEEK, 1)), "scale": prior + 1.0}

    def update(self, state, weekday, bin_, litres):
        q = state["q"][weekday, bin_]
        moved = q + self.step * state["scale"][bin_] * (self.quantile - (litres < q).astype(jnp.float32))
        return {**state, "q": state["q"].at[weekday, bin_].set(jnp.maximum(moved, 0.0))}

    def predict(self, state, weekday, bin_, n: int):
        days, bins = _ahead(weekday, bin_, n)
        return state["q"][days, bins]


FORECASTERS = {"persistence": Persistence, "mean": HistoricalMean, "quantile": HistoricalQuantile}


def forecasts_ahead(forecaster, binned_l, prior_l, horizon_bins: int, first_weekday: int = 0) -> jax.Array:
    """The forecasts made at the start of every half hour of ``binned_l`` ``[B]`` (consecutive
    half hours, the first at midnight of a ``first_weekday``): litres of that half hour and
    the ``horizon_bins - 1`` after it, from the half hours before it alone, ``[B, horizon_bins]``.
    Pure JAX (``horizon_bins`` and ``first_weekday`` static under ``jit``)."""
    weekdays, bins = clock_of(jnp.arange(jnp.shape(binned_l)[0]), int(first_weekday))

    def body(state, inputs):
        weekday, bin_, litres = inputs  # predict this bin on, then see this bin
        return forecaster.update(state, weekday, bin_, litres), predict_from(
            forecaster, state, weekday, bin_, int(horizon_bins)
        )

    _, ahead = jax.lax.scan(
        body, forecaster.init(jnp.asarray(prior_l, jnp.float32)), (weekdays, bins, jnp.asarray(binned_l, jnp.float32))
    )
    return ahead


def forecast_run(forecaster, binned_l, first_weekday: int = 0, prior_l=None, horizon_bins: int = 12):
    """Run ``forecaster`` over consecutive days of binned litres ``[days, 48]`` (day 0 on
    ``first_weekday``): at the start of every half hour it predicts the next
    ``horizon_bins`` from what it has seen so far, then sees that half hour
    (:func:`forecasts_ahead`).

    Returns ``(ahead [days * 48, horizon_bins], day_ahead [days, 48])``: the forecasts made
    at each half hour, and the forecast of each whole day made at its midnight."""
    prior = generator_prior() if prior_l is None else prior_l
    binned = jnp.asarray(binned_l, jnp.float32).reshape(-1)
    ahead = np.asarray(
        _forecasts_jit(
            forecaster,
            binned,
            jnp.asarray(prior, jnp.float32),
            max(int(horizon_bins), BINS_PER_DAY),
            int(first_weekday),
        )
    )
    return ahead[:, : int(horizon_bins)], ahead[::BINS_PER_DAY, :BINS_PER_DAY]


_forecasts_jit = jax.jit(forecasts_ahead, static_argnames=("forecaster", "horizon_bins", "first_weekday"))


def forecast_errors(binned_l, ahead, day_ahead, skip_days: int = 0, big: int = 3) -> dict[str, float]:
    """Error of a :func:`forecast_run` on its days (after ``skip_days``):

    * ``mae_l``: mean absolute error per half hour of the forecasts made at each half hour
      for the next ones (litres), over every horizon;
    * ``mae_next_l``: the same, for the next half hour only;
    * ``big_hit_rate``: share of each day's ``big`` largest half hours that lie within one
      half hour of one of the ``big`` largest of the day-ahead forecast made at its midnight."""
    binned = np.asarray(binned_l, np.float64)
    days, horizon = binned.shape[0], ahead.shape[1]
    flat = np.concatenate([binned.reshape(-1), np.full(horizon, np.nan)])  # past the last day: not scored
    start = skip_days * BINS_PER_DAY
    times = np.arange(start, days * BINS_PER_DAY)
    actual = flat[times[:, None] + np.arange(horizon)]
    errors = np.abs(np.asarray(ahead, np.float64)[times] - actual)
    hits = []
    for d in range(skip_days, days):
        actual = np.argsort(-binned[d])[:big]
        predicted = np.argsort(-np.asarray(day_ahead[d], np.float64))[:big]
        hits += [bool(np.any(np.abs(predicted - a) <= 1)) for a in actual]
    return {
        "mae_l": float(np.nanmean(errors)),
        "mae_next_l": float(np.mean(errors[:, 0])),
        "big_hit_rate": float(np.mean(hits)),
    }

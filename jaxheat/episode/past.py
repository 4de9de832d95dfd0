"""The past draws a home's controller keeps, and the draw windows an observation reads (pure JAX).

:class:`PastDraws` is the state of the past-only information modes (``history``,
``forecast``; :mod:`jaxheat.episode.information`), kept in ``EnvState.history``.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxheat.world.clock import WEEK_BINS
from jaxheat.world.forecast import DAYS_PER_WEEK, HistoricalQuantile, clock_of, generator_prior, predict_from

HISTORY_FORECASTER = HistoricalQuantile(quantile=0.5)  # "forecast" information: the median by weekday and half hour


def _per_episode(fn, batch_shape, *args):
    """``fn`` of one episode mapped over the batch (leading axes ``batch_shape``) of ``args``."""
    size = int(np.prod(batch_shape, dtype=np.int64))
    flat = jax.tree.map(lambda x: jnp.reshape(x, (size,) + jnp.shape(x)[len(batch_shape) :]), args)
    out = jax.vmap(fn)(*flat)
    return jax.tree.map(lambda x: jnp.reshape(x, tuple(batch_shape) + jnp.shape(x)[1:]), out)


def _along(mask, leaf):
    """``mask`` (the batch's shape) with trailing axes for a leaf that has more."""
    return mask.reshape(mask.shape + (1,) * (jnp.ndim(leaf) - mask.ndim))


@struct.dataclass
class PastDraws:
    """What a home's controller keeps of the draws (``EnvState.history`` under a past-only
    mode). An episode starts at midnight on a Monday; the past is

    * ``binned_l`` ``[..., 336]``: litres in each of the last 336 whole half hours, the
      half hour of absolute index b (from the start) in slot ``b mod 336``;
    * ``bin_l``: litres drawn so far in the half hour now under way;
    * ``forecaster``: the state of :data:`HISTORY_FORECASTER` (:mod:`jaxheat.world.forecast`);
    * ``bin_steps`` (static): steps per half hour.

    Before the start it is the documented prior: the generator's mean day
    (:func:`jaxheat.world.forecast.generator_prior`) on every day. Its leaves (not
    ``bin_steps``) are what a checkpoint saves of it, as the ``history`` mapping of before."""

    binned_l: Any
    bin_l: Any
    forecaster: Any
    bin_steps: int = struct.field(pytree_node=False, default=15)

    @classmethod
    def start(cls, shape, bin_steps: int) -> "PastDraws":
        prior = jnp.asarray(generator_prior(), jnp.float32)
        grow = lambda x: jnp.broadcast_to(x, tuple(shape) + x.shape)  # noqa: E731
        return cls(
            binned_l=grow(jnp.tile(prior, DAYS_PER_WEEK)),
            bin_l=jnp.zeros(shape, jnp.float32),
            forecaster=jax.tree.map(grow, HISTORY_FORECASTER.init(prior)),
            bin_steps=int(bin_steps),
        )

    def clock(self, time_step):
        """(absolute half hour since the start, its day of the week, its half hour of the day) of step t."""
        b = time_step // self.bin_steps
        return (b, *clock_of(b))

    def advanced(self, time_step, draw_l, active) -> "PastDraws":
        """The past after step ``time_step`` drew ``draw_l`` litres: the litres join the half
        hour under way; when the step ends it, that half hour goes into its slot and the
        forecaster sees it."""
        bin_l = self.bin_l + jnp.where(active, draw_l, 0.0)
        closes = active & (jnp.mod(time_step + 1, self.bin_steps) == 0)
        b, weekday, bin_ = self.clock(time_step)
        slot = jnp.mod(b, WEEK_BINS)
        binned = jnp.where(
            closes[..., None] & (jnp.arange(WEEK_BINS) == slot[..., None]), bin_l[..., None], self.binned_l
        )
        seen = _per_episode(HISTORY_FORECASTER.update, jnp.shape(time_step), self.forecaster, weekday, bin_, bin_l)
        forecaster = jax.tree.map(lambda new, old: jnp.where(_along(closes, new), new, old), seen, self.forecaster)
        return self.replace(binned_l=binned, bin_l=jnp.where(closes, 0.0, bin_l), forecaster=forecaster)

    def forecast(self, time_step, bins: int) -> jax.Array:
        """The forecaster's litres for the next ``bins`` half hours of the clock, from the past
        alone: the first is the half hour under way, less what it has drawn so far (at least
        0), ``(..., bins)``."""
        _, weekday, bin_ = self.clock(time_step)
        predict = lambda f, day, half_hour: predict_from(HISTORY_FORECASTER, f, day, half_hour, bins)  # noqa: E731
        ahead = _per_episode(predict, jnp.shape(time_step), self.forecaster, weekday, bin_)
        first = jnp.maximum(ahead[..., 0] - self.bin_l, 0.0)
        return jnp.concatenate([first[..., None], ahead[..., 1:]], axis=-1)

    def window(self, time_step, start: int, num_bins: int) -> jax.Array:
        """Litres of the whole half hours ``b + start, ..., b + start + num_bins - 1``, oldest
        first (b: the half hour under way; ``-336 <= start <= -num_bins``, so all are past),
        ``(..., num_bins)``."""
        b = time_step // self.bin_steps
        slots = jnp.mod(b[..., None] + start + jnp.arange(num_bins), WEEK_BINS)
        return jnp.take_along_axis(self.binned_l, slots, axis=-1)

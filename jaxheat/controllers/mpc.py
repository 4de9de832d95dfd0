"""Model-predictive control: the optimum's temperature DP planning on a forecaster's draws.

The fair baseline for a controller that knows only the past draws (issue 23): the same
optimum as :mod:`jaxheat.controllers.temperature_dp`, but planning on what a home could
know. Every ``replan_steps`` steps (an hour), at step h, it plans the next
``horizon_steps`` (12 hours: prices are published a day ahead) by that module's backward DP,

    V_j(T) = max_a  r_j(T, a) + V_{j+1}(f_j(T, a)),   h <= j < h + horizon_steps,

on

* the prices and carbon of those steps (known),
* the draws the ``forecaster`` (:mod:`jaxheat.world.forecast`; by default the one behind the
  ``forecast`` information, :data:`jaxheat.episode.past.HISTORY_FORECASTER`) predicts at h from the
  half hours before h alone, each half hour's litres spread evenly over its steps,
* the optimum's end value at the horizon: heat below the episode's start temperature paid
  back at the horizon's mean on-step cost (:func:`temperature_dp.end_value`).

Between replans it acts in closed loop on that plan's values from the measured temperature:
at step t (h <= t < h + replan_steps) it heats iff ``Q_on > Q_off`` with ``V_{t+1}`` of the plan
made at h and the draw forecast for step t. So a draw the forecast missed is answered at the
next step, not at the next replan; what the forecast gets wrong is what the plan gets wrong.
The plans of one episode are all made in :meth:`prepare_episodes` from the task's draws; each
reads only the half hours before its own start (``tests/test_mpc.py`` checks that changing
the draws after step t changes no action before t). Replanning every step instead of every
hour multiplies the planning work by ``replan_steps``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxheat.controllers.base import ControllerBase
from jaxheat.controllers.temperature_dp import (
    Grid,
    check_replanning,
    end_value,
    kept_values,
    plan_steps,
    replanning_bin_steps,
    step_q_values,
    temperature_grid,
)
from jaxheat.core.params import HeaterParams
from jaxheat.core.tasks import batch_axes
from jaxheat.episode.env import PAPER_OBSERVATION, EnvState
from jaxheat.episode.information import FORECAST, Information
from jaxheat.episode.past import HISTORY_FORECASTER
from jaxheat.episode.specs import DEADLINE, EpisodeSpec
from jaxheat.world.forecast import BINS_PER_DAY, forecasts_ahead, generator_prior

NOT_PREPARED = (
    "ForecastMPC plans whole episodes: run it through jaxheat.evaluation.evaluator (it calls prepare_episodes "
    "before the first step)"
)


@struct.dataclass
class ForecastMPC(ControllerBase):
    """The optimum replanned every ``replan_steps`` over ``horizon_steps`` on a forecaster's
    draws (module docstring). ``grid_size`` temperatures per plan; ``comfort_margin_c`` as the
    optimum's; ``episode_batch`` episodes planned at once."""

    stochastic = False
    requires = ("closed_form",)  # the DP steps the lumped tank
    horizon_steps: int = struct.field(pytree_node=False, default=360)
    replan_steps: int = struct.field(pytree_node=False, default=30)
    grid_size: int = struct.field(pytree_node=False, default=128)
    comfort_margin_c: float = 0.05  # a leaf: a sweep of margins compiles once
    episode_batch: int = struct.field(pytree_node=False, default=4)
    forecaster: object = struct.field(pytree_node=False, default=HISTORY_FORECASTER)
    prior_l: tuple | None = struct.field(
        pytree_node=False, default=None
    )  # [48] L per half hour; None: the generator's mean day
    values: jax.Array | None = None  # [N, S, grid] V_{t+1} of the plan in force at each step t
    draws: jax.Array | None = None  # [N, S] the draw forecast for each step, as that plan saw it
    grid: Grid | None = None  # per episode
    plan_start: jax.Array | None = None  # [N] the time step values[:, 0] is for
    episode: EpisodeSpec = struct.field(pytree_node=False, default=DEADLINE)  # prepare's: how its episodes run
    bin_steps: int = struct.field(pytree_node=False, default=0)  # prepare's: steps per half hour (0: not prepared)

    def __post_init__(self):
        check_replanning(
            "ForecastMPC",
            self.horizon_steps,
            self.replan_steps,
            self.episode_batch,
            self.grid_size,
            self.comfort_margin_c,
        )
        if self.prior_l is not None and (len(self.prior_l) != BINS_PER_DAY or min(self.prior_l) < 0):
            raise ValueError(
                f"ForecastMPC.prior_l must be {BINS_PER_DAY} litres >= 0 (one per half hour of a day), "
                f"got {len(self.prior_l)} values"
            )

    def knows(self, observation) -> Information:
        return FORECAST

    def prepare(self, params, num_steps, *, episode=DEADLINE, observation=PAPER_OBSERVATION) -> "ForecastMPC":
        """Keeps the episode spec and the half hour's steps (``observation.draw_bin_steps``: the
        forecaster's bins) it plans with; ``ValueError`` unless they suit it."""
        bin_steps = replanning_bin_steps("ForecastMPC", self.horizon_steps, self.replan_steps, episode, observation)
        return self.replace(episode=episode, bin_steps=bin_steps)

    def prepare_episodes(self, params: HeaterParams, states: EnvState, num_steps: int) -> "ForecastMPC":
        """Every plan of every episode (module docstring): ``values`` and ``draws`` for each step."""
        if not self.bin_steps:
            raise ValueError(NOT_PREPARED)
        bin_steps, episode = self.bin_steps, self.episode
        replans = -(-int(num_steps) // self.replan_steps)
        steps = replans * self.replan_steps
        horizon_bins = self.horizon_steps // bin_steps
        prior = jnp.asarray(generator_prior() if self.prior_l is None else self.prior_l, jnp.float32)
        batched = any(jax.tree.leaves(jax.tree.map(lambda x: jnp.ndim(x) > 0, params)))

        def plan_episode(xs):
            p, state = xs if batched else (params, xs)
            grid = temperature_grid(p, state, self.grid_size, episode)
            drawn = state.draw_l
            bins = -(-max(steps + self.horizon_steps, drawn.shape[-1]) // bin_steps)
            padded = jnp.zeros(bins * bin_steps, jnp.float32).at[: drawn.shape[-1]].set(drawn)
            ahead = forecasts_ahead(self.forecaster, padded.reshape(bins, bin_steps).sum(-1), prior, horizon_bins)
            # draws of step j of a plan made at a bin's start: its half hour's forecast, spread over its steps
            per_step = jnp.repeat(ahead / bin_steps, bin_steps, axis=-1)  # [bins, horizon_steps]

            def plan_at(r):
                start = state.time_step + r * self.replan_steps
                at_start = state.replace(time_step=start)
                cost, _, active = plan_steps(p, at_start, self.horizon_steps)
                draw = per_step[start // bin_steps]
                v_end = end_value(p, at_start, grid.temps, self.horizon_steps, episode)
                keep = self.replan_steps
                sure = jnp.ones((self.horizon_steps, 1), jnp.float32)
                v_near = kept_values(
                    p, grid, cost, draw[:, None], sure, active, v_end, keep, self.comfort_margin_c, episode
                )
                return v_near, draw[:keep]

            values, draws = jax.vmap(plan_at)(jnp.arange(replans))
            return values.reshape(steps, self.grid_size), draws.reshape(steps), grid

        per_episode = (params, states) if batched else states
        values, draws, grid = jax.lax.map(plan_episode, per_episode, batch_size=self.episode_batch)
        return self.replace(values=values, draws=draws, grid=grid, plan_start=states.time_step)

    def memory_bytes(self, num_steps: int, continuing: bool = False) -> tuple[int, int]:
        """(float32 bytes of the plans being made at once: every replan of ``episode_batch``
        episodes, each with its horizon's cost, draws and mask, the values it keeps and two
        being backed up; per episode the values and draw forecast of every step)."""
        replans = -(-int(num_steps) // self.replan_steps)
        per_plan = 3 * self.horizon_steps + (self.replan_steps + 2) * self.grid_size
        return 4 * self.episode_batch * replans * per_plan, 4 * replans * self.replan_steps * (self.grid_size + 1)

    def act_batch(self, params: HeaterParams, states: EnvState, keys) -> jax.Array:
        if self.values is None:
            raise ValueError(NOT_PREPARED)
        j = jnp.clip(states.time_step - self.plan_start, 0, self.values.shape[1] - 1)

        def act_one(p, state, values, draws, grid, j):
            cost, _, _ = plan_steps(p, state, 1)
            q_off, q_on = step_q_values(
                p, grid, values[j], state.temp_c, cost[0], draws[j], self.comfort_margin_c, self.episode
            )
            return ((state.time_step < state.deadline_steps) & (q_on > q_off)).astype(jnp.int32)

        return jax.vmap(act_one, in_axes=(batch_axes(params), 0, 0, 0, 0, 0))(
            params, states, self.values, self.draws, self.grid, j
        )

    def act(self, params, state, key):
        raise ValueError(NOT_PREPARED)

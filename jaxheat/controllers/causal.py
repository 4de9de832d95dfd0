"""The causal optimum: the exact stochastic DP on what a home can know, its draw model of the past.

A controller that knows only the past draws cannot do better than plan on a distribution of
the draws ahead. This one learns that distribution, a :class:`jaxheat.world.draw_model.SlotDrawModel`
of the home's own past half hours (from the prior alone at the start), and plans on it by the
optimum's temperature DP in expectation (:mod:`jaxheat.controllers.expected_step`):

    V_t(T) = max_a  E_d[ -c_t a - comfort(T, d) - cold(T, d) + V_{t+1}(f(T, a, d)) ],

d the litres of step t: its half hour's outcome litres spread evenly over the half hour's
steps, with that outcome's probability (the model's distribution of the half hour).

* Every ``replan_steps`` (a day) at step h it plans ``horizon_steps`` (36 hours) ahead, on the
  model learnt from the half hours before h, with the optimum's grid over the episode's
  temperatures (:func:`temperature_dp.temperature_grid`) and its end value (heat below the
  start paid back at the horizon's mean on-step cost, :func:`temperature_dp.end_value`).
* Prices and carbon are known to the end of the plan's day (day-ahead publication); a planned
  step after that assumes the same step of the day before.
* Between replans it acts in closed loop on that plan's values from the tank's temperature:
  heat iff ``Q_on > Q_off`` at the measured temperature, the expectation over step t's draw.
  The evaluator's lumped tank is stepped by the same formula as the planner's
  (:func:`jaxheat.plants.physics.lumped_next_temp`), so :meth:`CausalOptimum.prepare_episodes` follows
  each episode's true temperature while it plans and keeps only the actions (as the
  optimum's plan does): the draws of a step reach the model only when its half hour and its
  day are over, so changing the draws after step t changes no action before t
  (``tests/test_causal_optimum.py``).
* With one outcome of probability 1 on the true draws, the horizon the episode's steps and the
  optimum's grid, its actions are the optimum's (:func:`temperature_dp.temperature_plan`),
  step for step (tested).

Run through :class:`jaxheat.controllers.PlanWith` on another plant, its plan follows the model's
temperature, not the plant's: :class:`jaxheat.controllers.ForecastMPC` acts from the sensor there.

The home service runs the same backward step on NumPy (:func:`jaxheat.controllers.expected_step.values_loop`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxheat.controllers import expected_step
from jaxheat.controllers.base import ControllerBase
from jaxheat.controllers.temperature_dp import (
    check_replanning,
    end_value,
    follow,
    kept_values,
    replanning_bin_steps,
    temperature_grid,
)
from jaxheat.core.params import HeaterParams
from jaxheat.core.reward import comfort_scaled, params_step_cost
from jaxheat.episode.env import PAPER_OBSERVATION, EnvState
from jaxheat.episode.information import HISTORY, Information
from jaxheat.episode.specs import DEADLINE, EpisodeSpec
from jaxheat.world.draw_model import SlotDrawModel, generator_days
from jaxheat.world.forecast import BINS_PER_DAY

NOT_PREPARED = (
    "CausalOptimum plans whole episodes: run it through jaxheat.evaluation.evaluator (it calls prepare_episodes "
    "before the first step)"
)


def plan_costs(params, state: EnvState, start, num_steps: int, day_steps: int):
    """The on-step costs ``[num_steps]`` of the steps ``start + j`` as a plan made at ``start``
    sees them (module docstring): the task's price and carbon up to the end of ``start``'s day,
    and after it those of the same step on the last day it knows."""
    j = jnp.arange(num_steps)
    known = day_steps - jnp.mod(start, day_steps)  # steps to the end of the plan's day
    days_back = jnp.where(j >= known, (j - known) // day_steps + 1, 0)
    steps = start + j - days_back * day_steps

    def at(signal):
        return signal[jnp.clip(steps, 0, signal.shape[-1] - 1)]

    return params_step_cost(params, at(state.price), at(state.carbon))


def step_distributions(model: SlotDrawModel, model_state, first_bin, num_bins: int, bin_steps: int, prior, spread):
    """The draw distribution of each step of ``num_bins`` half hours from ``first_bin``:
    ``(outcomes_l, probs)`` ``[num_bins * bin_steps, K]``. A half hour's litres are drawn at
    its first step (``spread`` False: one draw, so a shower is the risk it is), or spread
    evenly over its steps, each step drawn on its own (``spread`` True)."""
    bins = first_bin + jnp.arange(num_bins)
    outcomes, probs = jax.vmap(lambda b: model.distribution(model_state, b, prior, jnp))(bins)
    if spread:
        return jnp.repeat(outcomes / bin_steps, bin_steps, axis=0), jnp.repeat(probs, bin_steps, axis=0)
    first = (jnp.arange(bin_steps) == 0)[None, :, None]  # [1, steps, 1]
    none = jnp.zeros_like(probs).at[:, 0].set(1.0)  # the other steps: 0 L for sure
    outcomes = jnp.where(first, outcomes[:, None, :], 0.0).reshape(-1, outcomes.shape[-1])
    probs = jnp.where(first, probs[:, None, :], none[:, None, :]).reshape(-1, probs.shape[-1])
    return outcomes, probs


@struct.dataclass
class CausalOptimum(ControllerBase):
    """The optimum in expectation over a draw model of the home's own past (module docstring):
    replanned every ``replan_steps`` over ``horizon_steps`` on ``grid_size`` temperatures;
    ``comfort_margin_c`` as the optimum's; ``episode_batch`` episodes planned at once."""

    stochastic = False
    per_params_prepare = False  # prepare keeps the specs; each episode is planned on its own tank
    requires = ("closed_form",)  # the DP steps the lumped tank
    model: SlotDrawModel = struct.field(pytree_node=False, default=SlotDrawModel())
    horizon_steps: int = struct.field(pytree_node=False, default=1080)
    replan_steps: int = struct.field(pytree_node=False, default=720)
    grid_size: int = struct.field(pytree_node=False, default=256)
    comfort_margin_c: float = 0.05  # a leaf: a sweep of margins compiles once
    spread: bool = struct.field(pytree_node=False, default=False)  # a half hour's litres over its steps
    draw_pieces: int = struct.field(pytree_node=False, default=8)  # a half hour's draw served in pieces
    comfort_scale: float = 1.0  # plans with w_comfort and w_cold_l times this (a leaf, like the margin)
    episode_batch: int = struct.field(pytree_node=False, default=8)
    plan: jax.Array | None = None  # [N, S] int8: the actions it took, following each episode's temperature
    plan_start: jax.Array | None = None  # [N] the time step plan[:, 0] is for
    episode: EpisodeSpec = struct.field(pytree_node=False, default=DEADLINE)  # prepare's: how its episodes run
    bin_steps: int = struct.field(pytree_node=False, default=0)  # prepare's: steps per half hour (0: not prepared)

    def __post_init__(self):
        check_replanning(
            "CausalOptimum",
            self.horizon_steps,
            self.replan_steps,
            self.episode_batch,
            self.grid_size,
            self.comfort_margin_c,
        )
        if isinstance(self.comfort_scale, (int, float)) and not 0.0 < self.comfort_scale <= 1e4:
            raise ValueError(f"CausalOptimum.comfort_scale must be in (0, 10000], got {self.comfort_scale!r}")
        if not isinstance(self.model, SlotDrawModel):
            raise ValueError(
                f"CausalOptimum.model must be a jaxheat.world.draw_model.SlotDrawModel, got {self.model!r}"
            )
        if isinstance(self.draw_pieces, bool) or int(self.draw_pieces) != self.draw_pieces or self.draw_pieces < 1:
            raise ValueError(f"CausalOptimum.draw_pieces must be an integer >= 1, got {self.draw_pieces!r}")

    def knows(self, observation) -> Information:
        return HISTORY

    def prepare(self, params, num_steps, *, episode=DEADLINE, observation=PAPER_OBSERVATION) -> "CausalOptimum":
        """Keeps the episode spec and the half hour's steps (``observation.draw_bin_steps``)."""
        bin_steps = replanning_bin_steps("CausalOptimum", self.horizon_steps, self.replan_steps, episode, observation)
        return self.replace(episode=episode, bin_steps=bin_steps)

    def plan_days(self, params: HeaterParams, states: EnvState, num_steps: int, on_day):
        """Each episode's days, planned on the model learnt from its half hours before each
        day (module docstring): ``on_day(p, grid, day, temp) -> (temp, out)`` is called with
        the day's ``p`` (the params the plan weighs), ``grid``, ``day`` (a dict of the first
        ``replan_steps`` steps' ``v_after`` ``[keep, G]`` (``V_{j+1}``), ``cost``, ``outcomes``,
        ``probs``, ``active`` and the task's true ``draw``) and the temperature it carries.
        Returns ``(grids, outs)``, per episode: the grid, and ``out`` stacked over the days."""
        if not self.bin_steps:
            raise ValueError(NOT_PREPARED)
        bin_steps, episode, model = self.bin_steps, self.episode, self.model
        day_steps = bin_steps * BINS_PER_DAY
        keep, horizon = self.replan_steps, self.horizon_steps
        replans = -(-int(num_steps) // keep)
        prior = tuple(jnp.asarray(x) for x in model.prior_from_days(generator_days()))
        batched = any(jax.tree.leaves(jax.tree.map(lambda x: jnp.ndim(x) > 0, params)))
        pieces = 1 if self.spread else self.draw_pieces
        draw_steps = 1 if self.spread else bin_steps

        def plan_episode(xs):
            p, state = xs if batched else (params, xs)
            p = comfort_scaled(p, self.comfort_scale)
            grid = temperature_grid(p, state, self.grid_size, episode)
            drawn = state.draw_l
            length = -(-max(replans * keep + horizon, drawn.shape[-1]) // bin_steps) * bin_steps
            padded = jnp.zeros(length, jnp.float32).at[: drawn.shape[-1]].set(drawn)
            binned = padded.reshape(-1, bin_steps).sum(-1)

            def plan_at(carry, r):
                model_state, temp = carry
                start = state.time_step + r * keep
                at_start = state.replace(time_step=start)
                steps = start + jnp.arange(horizon)
                active = steps < state.deadline_steps
                cost = plan_costs(p, state, start, horizon, day_steps)
                outcomes, probs = step_distributions(
                    model, model_state, start // bin_steps, horizon // bin_steps, bin_steps, prior, self.spread
                )
                outcomes = jnp.where(active[:, None], outcomes, 0.0)
                v_end = end_value(p, at_start, grid.temps, horizon, episode)
                v_near = kept_values(
                    p,
                    grid,
                    cost,
                    outcomes,
                    probs,
                    active,
                    v_end,
                    keep,
                    self.comfort_margin_c,
                    episode,
                    pieces,
                    draw_steps,
                )
                day = dict(
                    v_after=v_near,
                    cost=cost[:keep],
                    outcomes=outcomes[:keep],
                    probs=probs[:keep],
                    active=active[:keep],
                    draw=jax.lax.dynamic_slice(padded, (start,), (keep,)),
                )
                temp, out = on_day(p, grid, day, temp)

                def learn(k, m):  # the day's half hours, once they are over
                    b = start // bin_steps + k
                    return model.update(m, b, binned[b], jnp)

                model_state = jax.lax.fori_loop(0, keep // bin_steps, learn, model_state)
                return (model_state, temp), out

            first = model.init(jnp, state.time_step // bin_steps)
            _, outs = jax.lax.scan(plan_at, (first, state.temp_c), jnp.arange(replans))
            return grid, outs

        per_episode = (params, states) if batched else states
        return jax.lax.map(plan_episode, per_episode, batch_size=self.episode_batch)

    def prepare_episodes(self, params: HeaterParams, states: EnvState, num_steps: int) -> "CausalOptimum":
        """Plans every episode day by day, following its temperature (module docstring)."""
        episode, pieces = self.episode, 1 if self.spread else self.draw_pieces

        def follow_day(p, grid, day, temp):
            return follow(
                p,
                grid,
                day["v_after"],
                temp,
                day["cost"],
                day["outcomes"],
                day["probs"],
                day["active"],
                day["draw"],
                self.comfort_margin_c,
                episode,
                pieces,
            )

        _, plan = self.plan_days(params, states, num_steps, follow_day)
        return self.replace(plan=plan.reshape(plan.shape[0], -1), plan_start=states.time_step)

    def heat_below_c(self, params: HeaterParams, states: EnvState, num_steps: int, bisections: int = 16) -> jax.Array:
        """``[N, num_steps]`` degC: per episode and step, the temperature below which the plan
        heats, wherever the tank is then. Its action at temperature T is ``Q_on(T) > Q_off(T)``
        (:func:`temperature_dp.follow`), which holds below one crossing: found by ``bisections``
        halvings of the plan's grid range (77 K / 2**16 = 0.0012 K on the weeks' tank). ``+inf``:
        it heats at the top of the grid; ``-inf``: not at its bottom (and after the deadline).
        Where ``Q_on - Q_off`` crosses more than once (0.06% of the steps of 8 held-out
        households, on the grid) the bisection finds one crossing. A teacher's label at any state
        a learner reaches (:mod:`train.distill`). Needs :meth:`prepare`."""
        episode, pieces, margin = self.episode, 1 if self.spread else self.draw_pieces, self.comfort_margin_c

        def day_thresholds(p, grid, day, temp):
            def gain(temps):  # Q_on - Q_off at one temperature per kept step
                q_off, q_on = jax.vmap(
                    lambda v_next, t, cost_j, outcomes_j, probs_j: expected_step.expected_q(
                        p,
                        grid.lo,
                        grid.spacing,
                        v_next,
                        t,
                        cost_j,
                        outcomes_j,
                        probs_j,
                        episode.may_heat(p, t),
                        jnp,
                        margin,
                        episode.continuing,
                        pieces,
                    )
                )(day["v_after"], temps, day["cost"], day["outcomes"], day["probs"])
                return jnp.where(day["active"], q_on - q_off, -jnp.inf)

            keep = day["active"].shape[0]
            lo = jnp.full(keep, grid.temps[0])
            hi = jnp.full(keep, grid.temps[-1])

            def halve(_, bounds):
                lo, hi = bounds
                mid = 0.5 * (lo + hi)
                heats = gain(mid) > 0
                return jnp.where(heats, mid, lo), jnp.where(heats, hi, mid)

            below, _ = jax.lax.fori_loop(0, bisections, halve, (lo, hi))
            below = jnp.where(gain(hi) > 0, jnp.inf, below)
            return temp, jnp.where(gain(lo) > 0, below, -jnp.inf).astype(jnp.float32)

        _, below = self.plan_days(params, states, num_steps, day_thresholds)
        return below.reshape(below.shape[0], -1)[:, : int(num_steps)]

    def memory_bytes(self, num_steps: int, continuing: bool = False) -> tuple[int, int]:
        """(float32 bytes of the plans being made at once: per episode of ``episode_batch`` the
        values it keeps, two being backed up and the horizon's distributions and masks; per
        episode its actions)."""
        k = self.model.outcomes
        per_plan = (self.replan_steps + 2) * self.grid_size + self.horizon_steps * (2 * k + 3) + 4 * k * self.grid_size
        replans = -(-int(num_steps) // self.replan_steps)
        return 4 * self.episode_batch * per_plan + self.model.state_bytes(), replans * self.replan_steps

    def act_batch(self, params: HeaterParams, states: EnvState, keys) -> jax.Array:
        if self.plan is None:
            raise ValueError(NOT_PREPARED)
        j = jnp.clip(states.time_step - self.plan_start, 0, self.plan.shape[1] - 1)
        planned = jnp.take_along_axis(self.plan, j[:, None], axis=1)[:, 0].astype(jnp.int32)
        return jnp.where(states.time_step < states.deadline_steps, planned, 0)

    def act(self, params, state, key):
        raise ValueError(NOT_PREPARED)

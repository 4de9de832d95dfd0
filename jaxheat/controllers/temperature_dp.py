"""The optimum with hot-water draws: backward DP over a temperature grid, per episode.

With draws the heat-needed trick of :mod:`jaxheat.controllers.optimal` no longer holds (a
draw removes a share of the tank's heat, not a fixed amount), but each step is still
affine in T with coefficients that vary with t (DESIGN.md section 4):

    T1 = T + k (eta P a - hA (T - Ta)),  k = dt/(m cp)        (heating and losses)
    f_t(T, a) = T1 - (v_t/m) (T1 - T_mains)                    (the draw v_t litres)

and the reward of step t is ``r_t(T, a) = -c_t a - v_t (w_comfort max(0, t_min - T) + w_cold
[T < t_min])`` (the draw is served at T before the step; ``c_t`` the on-step's energy, price
and carbon cost).
So on a uniform grid over the reachable temperatures,

    V_t(T) = max_a  r_t(T, a) + V_{t+1}(f_t(T, a)),   a = 1 only below the cut-out,

with ``V_{t+1}`` interpolated linearly (extrapolated past the grid's ends), and a step at
or past the episode's deadline a no-op (``V_t = V_{t+1}``). The end value is

* a deadline task: ``V_D(T) = -beta |target - T|``;
* a continuing task (``episode=CONTINUING``, the cut-out and the comfort terms too): ``V_H(T) = -(mean_t c_t / q) max(0, T_0 - T)``: heat borrowed from
  the tank's start is paid back at the horizon's mean on-step cost (q = heat_rise_c), so
  the plan does not drain the tank at the end of the day and call that a saving.

The plan follows the table forward from the exact start with the exact dynamics (which
action's one-step return plus interpolated V_{t+1} is larger), so its true return is that
of a feasible action sequence. The grid's spacing limits how finely the plan rides the
comfort kink at t_min; ``comfort_margin_c`` plans as if t_min were that much higher, so
draws land just above t_min, not a rounding error below it. The legionella term is not
planned (it needs the hold time as a second state); its metric is reported as for any
controller. ``tests/test_optimal_draws.py`` checks the plan against brute force for
horizons up to 12 steps.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxheat.controllers import expected_step
from jaxheat.core.params import HeaterParams
from jaxheat.core.reward import params_step_cost
from jaxheat.episode.env import EnvState
from jaxheat.episode.specs import DEADLINE, EpisodeSpec
from jaxheat.plants.base import lumped_next_temp


def temperature_bounds(params: HeaterParams, state: EnvState, episode: EpisodeSpec = DEADLINE):
    """``(lo, hi)`` degC holding every temperature an episode can reach
    (:func:`jaxheat.controllers.expected_step.grid_bounds`)."""
    return expected_step.grid_bounds(params, state.temp_c, state.target_c, episode.continuing, jnp)


def _interp(values, lo, spacing, x):
    """:func:`jaxheat.controllers.expected_step.interp` on JAX."""
    return expected_step.interp(values, lo, spacing, x, jnp)


def plan_steps(params: HeaterParams, state: EnvState, num_steps: int):
    """``(cost, draw, active)`` of the planned steps ``state.time_step + j``, j < num_steps."""
    steps = state.time_step + jnp.arange(num_steps)
    active = steps < state.deadline_steps

    def at(signal):
        return signal[jnp.clip(steps, 0, signal.shape[-1] - 1)]

    cost = params_step_cost(params, at(state.price), at(state.carbon))
    draw = jnp.where(active, at(state.draw_l), 0.0) if state.draw_l.shape[-1] else jnp.zeros(num_steps)
    return cost, draw, active


def end_value(params: HeaterParams, state: EnvState, temp_c, num_steps: int, episode: EpisodeSpec = DEADLINE):
    """The planner's value of ending the horizon at ``temp_c`` (module docstring): the
    deadline penalty, or for a continuing task the heat below the start paid back."""
    cost, _, active = plan_steps(params, state, num_steps)
    if not episode.continuing:
        return -params.beta_per_c * jnp.abs(state.target_c - temp_c)
    mean_cost = jnp.sum(jnp.where(active, cost, 0.0)) / jnp.maximum(jnp.sum(active), 1)
    return expected_step.continuing_end_value(mean_cost, params.heat_rise_c, state.temp_c, temp_c, jnp)


class Grid(NamedTuple):
    """The uniform temperature grid ``lo + i * spacing`` (degC), i < size, of one episode."""

    lo: jax.Array
    spacing: jax.Array
    temps: jax.Array  # [size]


def temperature_grid(params: HeaterParams, state: EnvState, grid_size: int, episode: EpisodeSpec = DEADLINE) -> Grid:
    """The grid over :func:`temperature_bounds` with ``grid_size`` points."""
    lo, hi = temperature_bounds(params, state, episode)
    spacing = (hi - lo) / (grid_size - 1)
    return Grid(lo, spacing, lo + spacing * jnp.arange(grid_size, dtype=jnp.float32))


def step_q_values(
    params: HeaterParams,
    grid: Grid,
    v_next,
    temp_c,
    cost,
    draw_l,
    comfort_margin_c: float = 0.0,
    episode: EpisodeSpec = DEADLINE,
):
    """``(Q_off, Q_on)`` of one step at temperatures ``temp_c``: the step's reward (its on-step
    ``cost``, the comfort of its ``draw_l`` litres) plus ``V_{t+1}`` (``v_next`` on ``grid``,
    interpolated) of where each action leads; ``Q_on = -inf`` at or above the cut-out."""
    one = jnp.ones((1,), jnp.float32)  # the draw known: one outcome of probability 1
    return expected_step.expected_q(
        params,
        grid.lo,
        grid.spacing,
        v_next,
        temp_c,
        cost,
        jnp.reshape(draw_l, (1,)),
        one,
        episode.may_heat(params, temp_c),
        jnp,
        comfort_margin_c,
        episode.continuing,
    )


def backward_values(
    params: HeaterParams,
    grid: Grid,
    cost,
    draw_l,
    active,
    v_end,
    comfort_margin_c: float = 0.0,
    episode: EpisodeSpec = DEADLINE,
):
    """``V_{j+1}`` on ``grid`` for every planned step j (``[n, size]``): the backward DP of the
    module docstring over the steps' ``cost``, ``draw_l`` and ``active`` ``[n]``, from ``v_end``
    (:func:`expected_values` with each step's draw its one sure outcome)."""
    sure = jnp.ones(jnp.shape(draw_l) + (1,), jnp.float32)
    return expected_values(params, grid, cost, draw_l[..., None], sure, active, v_end, comfort_margin_c, episode)


def expected_values(
    params,
    grid: Grid,
    cost,
    outcomes_l,
    probs,
    active,
    v_end,
    margin_c,
    episode: EpisodeSpec,
    pieces: int = 1,
    draw_steps: int = 1,
):
    """``V_{j+1}`` on ``grid`` for every planned step j ``[n, G]``: the expected backward step of
    :mod:`jaxheat.controllers.expected_step` scanned from ``v_end`` over ``cost`` ``[n]``, the
    draws' ``outcomes_l`` and ``probs`` ``[n, K]`` and ``active`` ``[n]``.

    With ``draw_steps`` > 1 only the first step of each ``draw_steps`` may draw (a half hour's
    litres at its first step); the others draw nothing for sure, and are backed up with that
    one outcome (the same values: the other outcomes have probability 0), K times cheaper."""

    def step(v_next, xs, pieces=pieces):
        cost_j, outcomes_j, probs_j, active_j = xs
        v = expected_step.backup(
            params,
            grid.lo,
            grid.spacing,
            grid.temps,
            v_next,
            cost_j,
            outcomes_j,
            probs_j,
            active_j,
            episode.may_heat(params, grid.temps),
            jnp,
            margin_c,
            episode.continuing,
            pieces,
        )
        return v, v_next

    if draw_steps <= 1:
        _, v_after = jax.lax.scan(step, v_end, (cost, outcomes_l, probs, active), reverse=True)
        return v_after
    n, k = outcomes_l.shape
    bins = n // draw_steps
    nothing, sure = jnp.zeros((1,), jnp.float32), jnp.ones((1,), jnp.float32)

    def half_hour(v_next, xs):
        cost_b, active_b, outcomes_b, probs_b = xs
        quiet = lambda v, ys: step(v, (ys[0], nothing, sure, ys[1]), pieces=1)  # noqa: E731
        v, later = jax.lax.scan(quiet, v_next, (cost_b[1:], active_b[1:]), reverse=True)
        v_first, _ = step(v, (cost_b[0], outcomes_b, probs_b, active_b[0]))
        return v_first, jnp.concatenate([v[None], later])

    first = lambda x: x.reshape((bins, draw_steps) + x.shape[1:])[:, 0]  # noqa: E731
    by_bin = lambda x: x.reshape(bins, draw_steps)  # noqa: E731
    _, v_after = jax.lax.scan(
        half_hour, v_end, (by_bin(cost), by_bin(active), first(outcomes_l), first(probs)), reverse=True
    )
    return v_after.reshape(n, -1)


def follow(params, grid: Grid, v_after, temp_c, cost, outcomes_l, probs, active, draw_l, margin_c, episode, pieces=1):
    """Closed loop on a plan: from ``temp_c``, at each step heat iff ``Q_on > Q_off`` (expected
    over its outcomes, ``V_{j+1}`` = ``v_after[j]``), then step the lumped tank on the true
    ``draw_l``. Returns ``(temperature after, actions [n] int8)``."""

    def step(temp, xs):
        v_next, cost_j, outcomes_j, probs_j, active_j, draw_j = xs
        q_off, q_on = expected_step.expected_q(
            params,
            grid.lo,
            grid.spacing,
            v_next,
            temp,
            cost_j,
            outcomes_j,
            probs_j,
            episode.may_heat(params, temp),
            jnp,
            margin_c,
            episode.continuing,
            pieces,
        )
        on = active_j & (q_on > q_off)
        nxt = lumped_next_temp(params, temp, on.astype(jnp.float32), draw_j)
        return jnp.where(active_j, nxt, temp), on.astype(jnp.int8)

    return jax.lax.scan(step, temp_c, (v_after, cost, outcomes_l, probs, active, draw_l))


def kept_values(
    params, grid: Grid, cost, outcomes_l, probs, active, v_end, keep: int, margin_c, episode, pieces=1, draw_steps=1
):
    """``V_{j+1}`` ``[keep, G]`` of the first ``keep`` steps of a horizon that a replanning controller
    follows: the steps after them are backed up (:func:`expected_values`) into the first ones'
    end value without keeping theirs."""
    v_far = v_end
    if cost.shape[0] > keep:
        later = slice(keep, None)
        v_far = expected_values(
            params,
            grid,
            cost[later],
            outcomes_l[later],
            probs[later],
            active[later],
            v_end,
            margin_c,
            episode,
            pieces,
            draw_steps,
        )[0]
    near = slice(None, keep)
    return expected_values(
        params,
        grid,
        cost[near],
        outcomes_l[near],
        probs[near],
        active[near],
        v_far,
        margin_c,
        episode,
        pieces,
        draw_steps,
    )


def check_replanning(name: str, horizon_steps, replan_steps, episode_batch, grid_size, comfort_margin_c) -> None:
    """The settings of a controller that replans (``name``: its class): ``ValueError`` naming the field."""

    def positive(field, value) -> int:
        if isinstance(value, bool) or int(value) != value or value < 1:
            raise ValueError(f"{name}.{field} must be an integer >= 1, got {value!r}")
        return int(value)

    for field, value in (
        ("horizon_steps", horizon_steps),
        ("replan_steps", replan_steps),
        ("episode_batch", episode_batch),
    ):
        positive(field, value)
    if positive("grid_size", grid_size) < 16:
        raise ValueError(f"{name}.grid_size must be >= 16, got {grid_size}")
    if isinstance(comfort_margin_c, (int, float)) and not 0.0 <= comfort_margin_c < 100.0:
        raise ValueError(f"{name}.comfort_margin_c must be in [0, 100) degC, got {comfort_margin_c!r}")
    if replan_steps > horizon_steps:
        raise ValueError(
            f"{name}.replan_steps ({replan_steps}) must be at most horizon_steps ({horizon_steps}): a plan is "
            f"followed only as far as it reaches"
        )


def replanning_bin_steps(name: str, horizon_steps: int, replan_steps: int, episode, observation) -> int:
    """The half hour's steps (``observation.draw_bin_steps``) a replanning controller plans in;
    ``ValueError`` unless its plans are whole half hours of continuing days."""
    bin_steps = int(observation.draw_bin_steps)
    if replan_steps % bin_steps or horizon_steps % bin_steps:
        raise ValueError(
            f"{name}.replan_steps ({replan_steps}) and horizon_steps ({horizon_steps}) must be whole half hours "
            f"of ObservationSpec.draw_bin_steps = {bin_steps} steps"
        )
    if not episode.continuing:
        raise ValueError(
            f"{name} plans continuing days with draws (EpisodeSpec(continuing=True)); a deadline task has no "
            f"draws to plan on: run controllers.Optimal()"
        )
    return bin_steps


def temperature_plan(
    params: HeaterParams,
    state: EnvState,
    num_steps: int,
    grid_size: int,
    comfort_margin_c: float = 0.0,
    episode: EpisodeSpec = DEADLINE,
) -> jax.Array:
    """The optimal actions ``[num_steps]`` (int8) of one episode (scalar params and state, its
    signals over their last axis) run as ``episode`` says, by the DP of the module docstring."""
    cost, draw, active = plan_steps(params, state, num_steps)
    grid = temperature_grid(params, state, grid_size, episode)
    v_after = backward_values(
        params,
        grid,
        cost,
        draw,
        active,
        end_value(params, state, grid.temps, num_steps, episode),
        comfort_margin_c,
        episode,
    )

    sure = jnp.ones((num_steps, 1), jnp.float32)
    _, plan = follow(
        params, grid, v_after, state.temp_c, cost, draw[:, None], sure, active, draw, comfort_margin_c, episode
    )
    return plan


def plan_memory_bytes(num_steps: int, grid_size: int, batch: int) -> int:
    """Bytes of the value tables of ``batch`` episodes planned at once (V for every step)."""
    return 2 * 4 * batch * (int(num_steps) + 1) * grid_size

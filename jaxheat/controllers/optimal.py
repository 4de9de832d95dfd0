"""The exact optimum, by backward dynamic programming on one task-independent table.

With g = 1 - hA*dt/(m*cp) and q = eta*P*dt/(m*cp), the final temperature is
``T_D - Ta = g^s (T - Ta) + q * sum_j a_j g^j`` over the s steps left (j = 0 is the last).
So the heat still needed, measured at the deadline,

    y = (target - Ta) - g^s (T - Ta),

is unchanged by an off-step and drops by ``q g^(s-1)`` by an on-step, and the best return
from (y, s) obeys

    V_0(y) = -beta |y|,    V_s(y) = max(V_{s-1}(y), -c + V_{s-1}(y - q g^(s-1)))

with c = alpha*eta*P*dt. V depends on params only, not on the task: one table of
``(num_steps + 1) x grid_size`` values serves every task. Off the grid it is exact:
``V_s(y) = beta*y`` for y <= 0 (heating only hurts) and slope -beta above the largest
reachable heat. The closed-loop controller compares the two actions' values at the
exact current state, so its true return is that of a feasible action sequence.

Time-varying costs (a task's price and carbon signals, DESIGN.md section 4) make the cost
of an on-step depend on the step: ``c_t = w_energy*alpha*eta*P*dt + (w_cost*price[t] +
w_carbon*carbon[t]) * P*dt/3.6e6``. The same recursion holds with ``c_{D-s}`` in place of
c, so the table becomes one per task (its signal and deadline). For each episode,
:func:`signal_plan` builds it on a grid over [0, y0] only (y never grows, so no lookup
leaves it from above), with the exact closed form below the grid,

    V_s(y) = beta*y + sum_{r<=s} max(0, -c_{D-r} - beta*q*g^(r-1))   for y <= 0

(every on-step now adds to the overshoot; it pays only at a price below -beta*q*g^(r-1)),
and then follows the table forward from the exact start to a plan of actions. Episodes
are planned a few at a time, so memory stays bounded by ``signal_batch`` tables.

With costs that vary, the heat of a plan, ``sum_t a_t q g^(D-1-t)``, can be tuned finely
by the choice of steps (a subset-sum), below the grid's spacing; linear interpolation
then misses part of that (about beta * spacing per step). So the grid's plan is polished
by exact moves (:func:`polish_plan`), and ``bench/tariff.py`` measures how far
plans on the default grid are from ones on a grid 8x finer. For D <= 14 the result is
the brute-force optimum (``tests/test_optimal_signals.py``).

Hot-water draws and continuing tasks break the heat-needed structure; their episodes are
planned by a DP over temperature instead (:mod:`jaxheat.controllers.temperature_dp`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxheat.controllers.base import ControllerBase
from jaxheat.controllers.temperature_dp import plan_memory_bytes, temperature_plan
from jaxheat.core.params import HeaterParams
from jaxheat.core.reward import energy_cost, on_step_cost, params_step_cost
from jaxheat.core.tasks import batch_axes
from jaxheat.episode.env import EnvState
from jaxheat.episode.specs import DEADLINE, EpisodeSpec
from jaxheat.plants.physics import heat_needed_c


def _lookup(values, row, y, y_top, beta):
    """V_row(y) from the table on the uniform grid [0, y_top], exact off the grid.

    Gathers only the two neighbouring entries (never a whole row: under vmap that would
    copy the row for every episode and step).
    """
    grid_size = values.shape[-1]
    pos = jnp.clip(y / y_top * (grid_size - 1), 0.0, grid_size - 1.0)
    lo = jnp.minimum(jnp.floor(pos).astype(jnp.int32), grid_size - 2)
    frac = pos - lo
    inside = values[row, lo] * (1.0 - frac) + values[row, lo + 1] * frac
    above = values[row, grid_size - 1] - beta * (y - y_top)
    return jnp.where(y <= 0.0, beta * y, jnp.where(y >= y_top, above, inside))


def value_table(params: HeaterParams, num_steps: int, grid_size: int, step_cost=None):
    """Return ``(values [num_steps+1, grid_size], y_top)`` for scalar params; ``step_cost`` is
    c (default: the energy term ``w_energy*alpha*eta*P*dt``)."""
    g = 1.0 - params.loss_factor
    q = params.heat_rise_c
    c = energy_cost(params) if step_cost is None else step_cost
    beta = params.beta_per_c
    # Largest heat reachable with num_steps on-steps, plus one step of margin.
    y_top = q * (jnp.sum(g ** jnp.arange(num_steps + 1, dtype=jnp.float32)))
    y = jnp.linspace(0.0, 1.0, grid_size, dtype=jnp.float32) * y_top
    v0 = -beta * y

    def backup(v_prev, s):
        shift = q * g ** (s - 1).astype(jnp.float32)
        v_on = -c + _lookup(v_prev[None], 0, y - shift, y_top, beta)
        v = jnp.maximum(v_prev, v_on)
        return v, v

    _, rows = jax.lax.scan(backup, v0, jnp.arange(1, num_steps + 1))
    return jnp.concatenate([v0[None], rows], axis=0), y_top


def heat_needed(params: HeaterParams, temp_c, target_c, steps_left):
    """y: the temperature still to be added, as measured at the deadline."""
    return heat_needed_c(temp_c, target_c, params.ambient_c, steps_left.astype(jnp.float32), params.loss_factor)


def step_costs(params: HeaterParams, state: EnvState) -> jax.Array:
    """c_t of one episode: the reward cost of an on-step at every step t of its signals, [H]."""
    return params_step_cost(params, state.price, state.carbon)


def signal_plan(params: HeaterParams, state: EnvState, num_steps: int, grid_size: int) -> jax.Array:
    """The optimal actions of one episode with time-varying costs, from ``state`` on:
    ``plan[j]`` is the action at step ``state.time_step + j``, for j < num_steps (int8)."""
    g = 1.0 - params.loss_factor
    q = params.heat_rise_c
    beta = params.beta_per_c
    costs = step_costs(params, state)
    t_start = state.time_step
    steps_left0 = jnp.maximum(state.deadline_steps - t_start, 0)
    y0 = heat_needed_c(
        state.temp_c, state.target_c, params.ambient_c, steps_left0.astype(jnp.float32), params.loss_factor
    )
    y_top = jnp.maximum(y0, 1e-3)
    delta = y_top / (grid_size - 1)
    grid = jnp.arange(grid_size, dtype=jnp.float32) * delta

    def cost_at(s):  # the cost with s steps left, and whether that step is in this episode
        t = state.deadline_steps - s
        return costs[jnp.clip(t, 0, costs.shape[0] - 1)], (t >= t_start) & (s >= 1)

    def lookup(v_row, bonus, y):
        """V(y) from one row, exact (beta*y + bonus) below the grid; y <= y_top."""
        pos = jnp.clip(y / delta, 0.0, grid_size - 1.0)
        lo = jnp.minimum(jnp.floor(pos).astype(jnp.int32), grid_size - 2)
        frac = pos - lo
        inside = v_row[lo] * (1.0 - frac) + v_row[lo + 1] * frac
        return jnp.where(y <= 0.0, beta * y + bonus, inside)

    def backup(carry, s):
        v_prev, bonus_prev = carry
        cost, valid = cost_at(s)
        shift = q * g ** (s - 1).astype(jnp.float32)
        # V_{s-1}(y_i - shift) for every grid point: a shifted copy of the row, by linear
        # interpolation, with the closed form below the grid (a left extension of the row).
        m = shift / delta
        k = jnp.ceil(m)
        frac = k - m
        below = beta * (jnp.arange(-grid_size, 0, dtype=jnp.float32) * delta) + bonus_prev
        ext = jnp.concatenate([below, v_prev])
        start = jnp.clip(grid_size - k.astype(jnp.int32), 0, grid_size)
        lo = jax.lax.dynamic_slice(ext, (start,), (grid_size,))
        hi = jax.lax.dynamic_slice(jnp.concatenate([ext, v_prev[-1:]]), (start + 1,), (grid_size,))
        shifted = jnp.where(k >= grid_size, beta * (grid - shift) + bonus_prev, lo * (1.0 - frac) + hi * frac)
        v = jnp.maximum(v_prev, -cost + shifted)
        bonus = bonus_prev + jnp.maximum(0.0, -cost - beta * shift)
        v, bonus = jnp.where(valid, v, v_prev), jnp.where(valid, bonus, bonus_prev)
        return (v, bonus), (v_prev, bonus_prev)  # row s-1, what step s looks up

    v0 = -beta * grid
    _, (rows, bonuses) = jax.lax.scan(backup, (v0, jnp.zeros((), jnp.float32)), jnp.arange(1, num_steps + 1))

    def forward(y, j):
        s = steps_left0 - j
        row = jnp.clip(s - 1, 0, num_steps - 1)
        cost, valid = cost_at(s)
        shift = q * g ** (s - 1).astype(jnp.float32)
        v_off = lookup(rows[row], bonuses[row], y)
        v_on = -cost + lookup(rows[row], bonuses[row], y - shift)
        on = valid & (v_on > v_off)
        return jnp.where(on, y - shift, y), on.astype(jnp.int8)

    _, plan = jax.lax.scan(forward, y0, jnp.arange(num_steps))
    return plan


def plan_terms(params: HeaterParams, state: EnvState, num_steps: int):
    """Per planned step j (time ``state.time_step + j``): its cost c, the heat w it adds at
    the deadline (q g^(steps left - 1)), whether it is before the deadline; and y0."""
    g = 1.0 - params.loss_factor
    t = state.time_step + jnp.arange(num_steps)
    costs = step_costs(params, state)
    cost = costs[jnp.clip(t, 0, costs.shape[0] - 1)]
    valid = t < state.deadline_steps
    heat = jnp.where(
        valid, params.heat_rise_c * g ** jnp.maximum(state.deadline_steps - 1 - t, 0).astype(jnp.float32), 0.0
    )
    steps_left0 = jnp.maximum(state.deadline_steps - state.time_step, 0).astype(jnp.float32)
    y0 = heat_needed_c(state.temp_c, state.target_c, params.ambient_c, steps_left0, params.loss_factor)
    return jnp.where(valid, cost, 0.0), heat, valid, y0


def polish_plan(params: HeaterParams, state: EnvState, plan, num_steps: int, rounds: int):
    """Improve a plan by exact moves: the best single flip (add or drop an on-step) or swap
    (drop one, add another) while one raises the return, at most ``rounds`` times."""
    cost, heat, valid, y0 = plan_terms(params, state, num_steps)
    beta = params.beta_per_c

    def gain(a):
        r = y0 - jnp.sum(jnp.where(a, heat, 0.0))  # heat still missing at the deadline
        on = a & valid
        off = ~a & valid
        flip = jnp.where(
            on, cost - beta * (jnp.abs(r + heat) - jnp.abs(r)), -cost - beta * (jnp.abs(r - heat) - jnp.abs(r))
        )
        flip = jnp.where(valid, flip, -jnp.inf)
        swap = (
            cost[:, None] - cost[None, :] - beta * (jnp.abs(r + heat[:, None] - heat[None, :]) - jnp.abs(r))
        )  # drop i, add j
        swap = jnp.where(on[:, None] & off[None, :], swap, -jnp.inf)
        return flip, swap

    def body(carry):
        a, _, k = carry
        flip, swap = gain(a)
        best_flip, best_swap = jnp.max(flip), jnp.max(swap)
        i_flip = jnp.argmax(flip)
        i, j = jnp.unravel_index(jnp.argmax(swap), swap.shape)
        use_swap = best_swap > best_flip
        improves = jnp.maximum(best_flip, best_swap) > 1e-7
        new = jnp.where(use_swap, a.at[i].set(False).at[j].set(True), a.at[i_flip].set(~a[i_flip]))
        return jnp.where(improves, new, a), improves, k + 1

    a0 = (plan != 0) & valid
    a, _, _ = jax.lax.while_loop(lambda c: c[1] & (c[2] < rounds), body, (a0, jnp.array(True), 0))
    return a.astype(jnp.int8)


@struct.dataclass
class Optimal(ControllerBase):
    """Closed-loop exact optimum. ``prepare`` builds the value table for given params."""

    stochastic = False
    requires = ("closed_form",)  # the DP is over the lumped tank's heat still needed
    grid_size: int = struct.field(pytree_node=False, default=65536)
    signal_grid_size: int = struct.field(pytree_node=False, default=8192)  # per task, over [0, y0]
    signal_batch: int = struct.field(pytree_node=False, default=8)  # episodes planned at once
    polish_rounds: int = struct.field(pytree_node=False, default=32)  # exact improving moves after the grid
    draw_grid_size: int = struct.field(pytree_node=False, default=4096)  # temperature grid (draws, continuing)
    comfort_margin_c: float = struct.field(pytree_node=False, default=0.05)  # planned above t_min_c by this
    values: jax.Array | None = None
    y_top: jax.Array | None = None
    plan: jax.Array | None = None  # [N, num_steps] int8 per-episode actions (time-varying costs)
    plan_start: jax.Array | None = None  # [N] the time step plan[:, 0] is for
    episode: EpisodeSpec = struct.field(pytree_node=False, default=DEADLINE)  # how its episodes run (prepare's)

    def prepare(self, params: HeaterParams, num_steps: int, *, episode=DEADLINE, observation=None) -> "Optimal":
        if self.grid_size < 16:
            raise ValueError(f"Optimal.grid_size must be >= 16, got {self.grid_size}")
        if episode.continuing:  # every continuing episode is planned by the temperature DP (prepare_episodes)
            return self.replace(episode=episode)
        values, y_top = value_table(params, int(num_steps), self.grid_size)
        return self.replace(values=values, y_top=y_top, episode=episode)

    def prepare_episodes(self, params: HeaterParams, states: EnvState, num_steps: int) -> "Optimal":
        """For a batch of states whose signals vary over time (H > 1): plan each episode
        (:func:`signal_plan`). Flat signals (H = 1: scalars, shared by the batch) add a constant
        to c, so one params table serves them, built here with that c (with a zero signal, the
        table of :meth:`prepare`, bit for bit). Episodes with draws (or continuing) are
        planned by the temperature DP (:func:`temperature_plan`)."""
        by_temperature = self.episode.continuing or states.draw_l.shape[-1] > 0
        if states.price.shape[-1] == 1 and states.carbon.shape[-1] == 1 and not by_temperature:
            if self.values is None:
                return self
            first = jax.tree.map(lambda x: x if x.size == 0 else x.reshape(-1, x.shape[-1])[0], states)
            flat_cost = jnp.reshape(step_costs(params, first), ())
            signal_cost = on_step_cost(
                0.0, params.w_cost, params.w_carbon, params.step_kwh, first.price[0], first.carbon[0]
            )  # the signals' part of c
            values, y_top = jax.lax.cond(  # rebuilt only when the signal costs something (not under vmap: once)
                signal_cost == 0,
                lambda: (self.values, self.y_top),
                lambda: value_table(params, int(self.values.shape[0]) - 1, self.grid_size, flat_cost),
            )
            return self.replace(values=values, y_top=y_top)
        if self.signal_grid_size < 16 or self.signal_batch < 1:
            raise ValueError(
                f"Optimal.signal_grid_size must be >= 16 and signal_batch >= 1, got "
                f"{self.signal_grid_size} and {self.signal_batch}"
            )
        batched = jax.tree.map(lambda x: jnp.ndim(x) > 0, params)
        per_episode = (params, states) if any(jax.tree.leaves(batched)) else states

        if self.draw_grid_size < 16:
            raise ValueError(f"Optimal.draw_grid_size must be >= 16, got {self.draw_grid_size}")

        def plan_one(xs):
            p, state = xs if isinstance(xs, tuple) else (params, xs)
            if by_temperature:
                return temperature_plan(
                    p, state, int(num_steps), self.draw_grid_size, self.comfort_margin_c, self.episode
                )
            plan = signal_plan(p, state, int(num_steps), self.signal_grid_size)
            return polish_plan(p, state, plan, int(num_steps), self.polish_rounds)

        plan = jax.lax.map(plan_one, per_episode, batch_size=self.signal_batch)
        return self.replace(plan=plan, plan_start=states.time_step)

    def memory_bytes(self, num_steps: int, continuing: bool = False) -> tuple[int, int]:
        """(bytes of the value table and its build, once per params, none on continuing days;
        nothing per episode)."""
        return (0 if continuing else 3 * 4 * (int(num_steps) + 1) * self.grid_size), 0

    def signal_memory_bytes(self, num_steps: int, draws_only: bool = False) -> tuple[int, int]:
        """What planning tasks with signals adds: (the per-task tables being built at once,
        the plan per episode and its exact-move search); with ``draws_only`` (flat prices)
        the temperature DP's alone."""
        steps = int(num_steps) + 1
        if draws_only:
            return plan_memory_bytes(num_steps, self.draw_grid_size, self.signal_batch), steps
        tables = 2 * 4 * self.signal_batch * steps * self.signal_grid_size
        moves = 3 * 4 * self.signal_batch * steps**2  # the swap gains of the exact-move search
        draws = plan_memory_bytes(num_steps, self.draw_grid_size, self.signal_batch)
        return max(tables + moves, draws), steps

    def _require(self):
        if self.values is None:
            raise ValueError(
                "Optimal controller is not prepared: call .prepare(params, num_steps) first "
                "(jaxheat.evaluation.evaluator does this for you)"
            )

    def value(self, params, temp_c, target_c, steps_left):
        """Grid value V_s(y) of the state (the best return still obtainable)."""
        self._require()
        steps_left = jnp.clip(steps_left, 0, self.values.shape[0] - 1)
        y = heat_needed(params, temp_c, target_c, steps_left)
        return _lookup(self.values, steps_left, y, self.y_top, params.beta_per_c)

    def act_batch(self, params, states, keys):
        if self.plan is None:
            return jax.vmap(self.act, in_axes=(batch_axes(params), 0, 0))(params, states, keys)
        j = jnp.clip(states.time_step - self.plan_start, 0, self.plan.shape[1] - 1)
        planned = jnp.take_along_axis(self.plan, j[:, None], axis=1)[:, 0].astype(jnp.int32)
        return jnp.where(states.time_step < states.deadline_steps, planned, 0)

    def act(self, params, state, key):
        self._require()
        if (
            state.price.shape[-1] > 1
            or state.carbon.shape[-1] > 1
            or state.draw_l.shape[-1] > 0
            or self.episode.continuing
        ):
            raise ValueError(
                "Optimal.act plans one episode at a time only for flat signals and no draws; with "
                "price, carbon or draw signals, or a continuing task, run it through jaxheat.evaluation.evaluator "
                "(it plans each episode)"
            )
        steps_left = jnp.clip(state.deadline_steps - state.time_step, 1, self.values.shape[0] - 1)
        y = heat_needed(params, state.temp_c, state.target_c, steps_left)
        g = 1.0 - params.loss_factor
        row = steps_left - 1
        beta = params.beta_per_c
        y_on = y - params.heat_rise_c * g ** row.astype(jnp.float32)
        v_off = _lookup(self.values, row, y, self.y_top, beta)
        v_on = -step_costs(params, state)[0] + _lookup(self.values, row, y_on, self.y_top, beta)
        return (v_on > v_off).astype(jnp.int32)

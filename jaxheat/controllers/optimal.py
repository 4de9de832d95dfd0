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
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxheat.params import HeaterParams
from jaxheat.physics import heat_needed_c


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


def value_table(params: HeaterParams, num_steps: int, grid_size: int):
    """Return ``(values [num_steps+1, grid_size], y_top)`` for scalar params."""
    g = 1.0 - params.loss_factor
    q = params.heat_rise_c
    c = params.step_energy_cost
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


@struct.dataclass
class Optimal:
    """Closed-loop exact optimum. ``prepare`` builds the value table for given params."""

    stochastic = False
    grid_size: int = struct.field(pytree_node=False, default=65536)
    values: jax.Array | None = None
    y_top: jax.Array | None = None

    def prepare(self, params: HeaterParams, num_steps: int) -> "Optimal":
        if self.grid_size < 16:
            raise ValueError(f"Optimal.grid_size must be >= 16, got {self.grid_size}")
        values, y_top = value_table(params, int(num_steps), self.grid_size)
        return self.replace(values=values, y_top=y_top)

    def memory_bytes(self, num_steps: int) -> tuple[int, int]:
        """(bytes of the value table and its build, once per params; nothing per episode)."""
        return 3 * 4 * (int(num_steps) + 1) * self.grid_size, 0

    def _require(self):
        if self.values is None:
            raise ValueError("Optimal controller is not prepared: call .prepare(params, num_steps) first "
                             "(jaxheat.evaluate does this for you)")

    def value(self, params, temp_c, target_c, steps_left):
        """Grid value V_s(y) of the state (the best return still obtainable)."""
        self._require()
        steps_left = jnp.clip(steps_left, 0, self.values.shape[0] - 1)
        y = heat_needed(params, temp_c, target_c, steps_left)
        return _lookup(self.values, steps_left, y, self.y_top, params.beta_per_c)

    def act(self, params, state, key):
        self._require()
        steps_left = jnp.clip(state.deadline_steps - state.time_step, 1, self.values.shape[0] - 1)
        y = heat_needed(params, state.temp_c, state.target_c, steps_left)
        g = 1.0 - params.loss_factor
        row = steps_left - 1
        beta = params.beta_per_c
        y_on = y - params.heat_rise_c * g ** row.astype(jnp.float32)
        v_off = _lookup(self.values, row, y, self.y_top, beta)
        v_on = -params.step_energy_cost + _lookup(self.values, row, y_on, self.y_top, beta)
        return (v_on > v_off).astype(jnp.int32)

"""One backward step of the temperature DP, in expectation over a step's draw: written once, on ``xp``.

On a uniform temperature grid ``lo + i * spacing``, with ``V_{t+1}`` the values of the next
step there (linearly interpolated, extrapolated past the ends), a step with on-step cost
``c_t`` whose draw is ``d_k`` litres with probability ``p_k`` (k < K) has the action values

    Q_a(T) = sum_k p_k [ -c_t a - comfort(T, d_k) - cold(T, d_k) + V_{t+1}(f(T, a, d_k)) ]

(the draw is served at T before the step: :func:`jaxheat.core.reward.draw_comfort`; ``f`` is
:func:`jaxheat.plants.physics.lumped_next_temp`), and ``V_t(T) = max_a Q_a(T)`` with
``Q_on = -inf`` at or above the cut-out (the action is chosen before the draw is seen). With
one outcome of probability 1 this is the optimum's deterministic step, bit for bit
(:func:`jaxheat.controllers.temperature_dp.step_q_values` calls it so).

Plain arithmetic on an array module ``xp`` (NumPy or ``jax.numpy``), without JAX: the JAX
planners scan it (:mod:`jaxheat.controllers.causal`) and the NumPy-only home service loops
it (:func:`values_loop`, :mod:`jaxheat.apps.home.planner`), so the two plan the same values
(``tests/test_causal_optimum.py`` holds them together).
"""

from __future__ import annotations

import numpy as np

from jaxheat.core import reward as reward_terms
from jaxheat.plants.physics import lumped_next_temp, mix_draw, tempered_litres


def grid_bounds(params, temp_c, target_c, continuing: bool, xp):
    """``(lo, hi)`` degC holding every temperature an episode from ``temp_c`` can reach.

    T never falls below min(T0, Ta, T_mains) (each step mixes towards Ta and T_mains); with
    the cut-out (a ``continuing`` episode) it never rises above max_temp_c + one step's rise. A
    deadline task has no cut-out: its grid reaches four rises past max(T0, Ta, target) and
    extrapolates beyond.
    """
    rise = params.heat_rise_c
    lo = xp.minimum(xp.minimum(temp_c, params.ambient_c), params.mains_c) - 0.5
    top = params.max_temp_c if continuing else xp.maximum(target_c, temp_c) + 3.0 * rise
    hi = xp.maximum(xp.maximum(top, temp_c), params.ambient_c) + rise + 0.5
    return lo, hi


def continuing_end_value(mean_cost, heat_rise_c, start_c, temps, xp):
    """A continuing plan's value of ending at ``temps``: the heat below the start ``start_c`` paid
    back at the horizon's ``mean_cost`` per on-step, ``-(mean_cost / q) max(0, T_0 - T)``."""
    return -(mean_cost / heat_rise_c) * xp.maximum(start_c - temps, 0.0)


def interp(values, lo, spacing, x, xp):
    """Linear interpolation of ``values`` ``[G]`` on the grid ``lo + i*spacing`` at ``x`` (any
    shape), extrapolated with the end segments outside it."""
    n = values.shape[-1]
    pos = (x - lo) / spacing
    i = xp.clip(xp.floor(pos).astype(xp.int32), 0, n - 2)
    frac = pos - i
    return values[i] * (1.0 - frac) + values[i + 1] * frac


def expected_q(
    params,
    lo,
    spacing,
    v_next,
    temp_c,
    cost,
    outcomes_l,
    probs,
    may_heat,
    xp,
    margin_c=0.0,
    continuing=True,
    pieces=1,
):
    """``(Q_off, Q_on)`` at temperatures ``temp_c`` ``[...]`` (module docstring): the step's draw is
    ``outcomes_l`` ``[K]`` litres with ``probs`` ``[K]``; ``may_heat`` (bool like ``temp_c``) is
    the cut-out's answer; the comfort terms count on a ``continuing`` task only (as in the env).

    With ``pieces`` > 1 a draw is served in that many equal pieces, one after another, each at
    the temperature the pieces before it left (mixed in by the same formulas), the step's
    heating and losses with the last: a half hour's shower planned as one draw, served as it
    cools the tank. One piece is the env's step."""
    shape = (-1,) + (1,) * xp.ndim(temp_c)
    draw = xp.reshape(outcomes_l, shape) / pieces if pieces > 1 else xp.reshape(outcomes_l, shape)
    p = xp.reshape(probs, shape)
    served = temp_c
    comfort = cold = 0.0
    for piece in range(pieces):
        if continuing:  # the env's terms, in the env's order (reward - comfort - cold litres)
            deficit_cl, cold_l = reward_terms.draw_comfort(params, draw, served, xp, margin_c)
            more_comfort, more_cold, _ = reward_terms.continuing_penalties(params, deficit_cl, cold_l, 0.0)
            comfort, cold = (more_comfort, more_cold) if piece == 0 else (comfort + more_comfort, cold + more_cold)
        if piece < pieces - 1:
            served = mix_draw(params, served, tempered_litres(params, draw, served, xp))
    q = [
        xp.sum(
            p
            * (
                -cost * on
                - comfort
                - cold
                + interp(v_next, lo, spacing, lumped_next_temp(params, served, on, draw, xp), xp)
            ),
            axis=0,
        )
        for on in (0.0, 1.0)
    ]
    return q[0], xp.where(may_heat, q[1], -xp.inf)


def backup(
    params,
    lo,
    spacing,
    temps,
    v_next,
    cost,
    outcomes_l,
    probs,
    active,
    may_heat,
    xp,
    margin_c=0.0,
    continuing=True,
    pieces=1,
):
    """``V_t`` on the grid ``temps`` from ``V_{t+1}``: ``max(Q_off, Q_on)``, or ``V_{t+1}`` itself
    where the step is not ``active`` (past the episode's end)."""
    q_off, q_on = expected_q(
        params, lo, spacing, v_next, temps, cost, outcomes_l, probs, may_heat, xp, margin_c, continuing
    )
    return xp.where(active, xp.maximum(q_off, q_on), v_next)


def values_loop(params, lo, spacing, temps, cost, outcomes_l, probs, active, may_heat, v_end, margin_c=0.0, pieces=1):
    """:func:`jaxheat.controllers.temperature_dp.expected_values` on NumPy, a loop of the same
    backward step: ``V_{j+1}`` ``[n, G]`` float32 (``may_heat`` ``[G]``: the cut-out on the grid).
    The home service plans its day with it."""
    n = len(cost)
    v_after = np.empty((n, len(temps)), np.float32)
    v = np.asarray(v_end, np.float32)
    for j in range(n - 1, -1, -1):
        v_after[j] = v
        v = backup(
            params,
            lo,
            spacing,
            temps,
            v,
            cost[j],
            outcomes_l[j],
            probs[j],
            active[j],
            may_heat,
            np,
            margin_c,
            True,
            pieces,
        ).astype(np.float32)
    return v_after

"""Closed-form facts of the lumped tank, in plain arithmetic (NumPy, JAX or floats; no imports).

Unheated, the excess over ambient decays by ``g = 1 - loss_factor`` per step, so after
``s`` steps ``T - Ta`` becomes ``g^s (T - Ta)``; an on-step ``j`` steps before the deadline
adds ``heat_rise_c * g^j`` there.

The lumped tank's step itself (:func:`transition_temp`, :func:`mix_draw`,
:func:`tempered_litres`, :func:`lumped_next_temp`) is written here once, on ``xp`` (NumPy or
``jax.numpy``): the env's plant, the optimum's DP and the NumPy-only planners of the home
service step the same formulas.
"""


def transition_temp(params, temp_c, on):
    """One forward-Euler step of the lumped tank (``DESIGN.md`` section 1); ``on`` is 0/1 (float):

    T' = T + dt/(m*cp) * (eta*P*on - hA*(T - Ta))
    """
    dt = params.dt_s / (params.mass_kg * params.cp_j_per_kg_k)
    loss_w = params.h_w_per_m2_k * params.area_m2 * (temp_c - params.ambient_c)
    return temp_c + dt * (params.eta * params.power_on_w * on - loss_w)


def mix_draw(params, temp_c, draw_l):
    """A draw of ``draw_l`` litres replaced by mains water: ``T - (V/m)(T - T_mains)`` (1 L as 1 kg)."""
    return temp_c - (draw_l / params.mass_kg) * (temp_c - params.mains_c)


def tempered_litres(params, draw_l, outlet_c, xp):
    """The tank's litres a draw of ``draw_l`` litres at the tap takes through a tempering
    valve set to ``params.tap_c``: ``V (tap_c - mains_c) / (T_out - mains_c)`` when the
    outlet ``T_out`` is hotter than the tap (mains water makes up the rest), else all ``V``
    (OCHRE's rule, with the outlet read before the step). Params without a valve
    (``tap_c <= mains_c``): ``draw_l`` itself. The one tempering formula of every plant."""
    tap = params.tap_c
    valve = (tap > params.mains_c) & (outlet_c > tap)
    share = (tap - params.mains_c) / xp.where(valve, outlet_c - params.mains_c, 1.0)
    return xp.where(valve, draw_l * share, draw_l)


def lumped_next_temp(params, temp_c, on, draw_l, xp):
    """The lumped tank one step on from ``temp_c``: :func:`transition_temp`, then the draw's
    tank litres (:func:`tempered_litres`, at the outlet before the step) mixed in."""
    return mix_draw(params, transition_temp(params, temp_c, on), tempered_litres(params, draw_l, temp_c, xp))


def heat_needed_c(temp_c, target_c, ambient_c, steps_left, loss_factor):
    """y: the temperature still to be added, as measured at the deadline ``steps_left`` away.

    Unchanged by an off-step; an on-step with ``s`` steps left lowers it by ``q g^(s-1)``.
    """
    return (target_c - ambient_c) - (1.0 - loss_factor) ** steps_left * (temp_c - ambient_c)


def latest_start_on(temp_c, target_c, ambient_c, steps_left, loss_factor, heat_rise_c, xp):
    """The latest-start rule (:class:`jaxheat.controllers.LatestStart`): on (1) when the
    heat still needed, less what full power can deliver in the ``s - 1`` steps after this
    one, ``q (1 - g^(s-1)) / (1 - g)``, exceeds half of what this on-step delivers,
    ``q g^(s-1)``; else off (0). ``steps_left`` is at least 1 (float); ``xp`` is NumPy or
    ``jax.numpy``.
    """
    g = 1.0 - loss_factor
    q = heat_rise_c
    needed = heat_needed_c(temp_c, target_c, ambient_c, steps_left, loss_factor)
    later = xp.where(
        loss_factor > 0, q * (1.0 - g ** (steps_left - 1.0)) / xp.maximum(loss_factor, 1e-12), q * (steps_left - 1.0)
    )
    this_step = q * g ** (steps_left - 1.0)
    return needed - later > 0.5 * this_step

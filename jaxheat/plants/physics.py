"""Closed-form facts of the lumped tank, in plain arithmetic (NumPy, JAX or floats; no imports).

Unheated, the excess over ambient decays by ``g = 1 - loss_factor`` per step, so after
``s`` steps ``T - Ta`` becomes ``g^s (T - Ta)``; an on-step ``j`` steps before the deadline
adds ``heat_rise_c * g^j`` there.
"""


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

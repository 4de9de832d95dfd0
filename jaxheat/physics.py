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

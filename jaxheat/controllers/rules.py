"""Control rules shared by the JAX controllers, the fleet and the NumPy home service.

Each is written once for arrays of any kind (NumPy, ``jax.numpy`` or Python scalars), so
the thermostat that a fleet simulates is the one a home runs.
"""

from __future__ import annotations


def thermostat_on(temp_c, low_c, high_c, was_on):
    """A thermostat with hysteresis: on below ``low_c``, off at or above ``high_c``, and in
    between as it was (``was_on``, a boolean): ``on = (T < low) | (was_on & (T < high))``."""
    return (temp_c < low_c) | (was_on & (temp_c < high_c))

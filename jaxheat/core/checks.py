"""Checks of concrete values, host side: every refusal names the field and the allowed range.

Under tracing there are no values to check: :func:`is_traced` tells, and the validators of
:mod:`jaxheat.core.params` and :mod:`jaxheat.core.tasks` then pass their input through.
"""

from __future__ import annotations

import sys

import numpy as np


def is_traced(tree) -> bool:
    """Whether any leaf of ``tree`` is a JAX tracer (False when JAX is not loaded: NumPy values)."""
    jax = sys.modules.get("jax")
    if jax is None:
        return False
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(tree))


def finite_values(name: str, value) -> np.ndarray:
    """``value`` as float64, or ``ValueError`` naming ``name`` when any of it is not finite."""
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def check_range(name: str, ok: np.ndarray, allowed: str, value) -> None:
    """``ValueError`` "``name`` must be ``allowed``, got ..." (the first bad values) unless ``ok`` holds everywhere."""
    if not np.all(ok):
        bad = np.asarray(value)
        shown = bad.item() if bad.ndim == 0 else bad[~np.broadcast_to(ok, bad.shape)][:3]
        raise ValueError(f"{name} must be {allowed}, got {shown!r}")

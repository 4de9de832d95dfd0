"""Controllers: all share ``act(params, state, key)`` and ``prepare(params, num_steps)``.

The names below load on first use, so the NumPy-only modules of this wing
(:mod:`jaxheat.controllers.rules`) are imported without JAX.
"""

from __future__ import annotations

import importlib

_LAZY = {
    **dict.fromkeys(
        (
            "ActionSequence",
            "BangBang",
            "CheapestSteps",
            "Constant",
            "Controller",
            "JustInTime",
            "LatestStart",
            "Informed",
            "PlanWith",
            "Stateless",
            "Thermostat",
            "batched_act",
        ),
        "jaxheat.controllers.base",
    ),
    "CausalOptimum": "jaxheat.controllers.causal",
    "ChanceMcts": "jaxheat.controllers.chance_mcts",
    "HostPolicy": "jaxheat.controllers.host",
    "ForecastMPC": "jaxheat.controllers.mpc",
    "Optimal": "jaxheat.controllers.optimal",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'jaxheat.controllers' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))

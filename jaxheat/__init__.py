"""jaxheat: deadline-aware, energy-efficient control of immersion water heaters in JAX.

The names below load on first use, so ``import jaxheat.deploy`` needs NumPy alone.
Importing jaxheat registers ``jaxheat/ImmersionHeater-v0`` and every registered scenario's
Gymnasium id (``jaxheat/DailyHeater-v0``, ``jaxheat/TariffHeater-v0``; :mod:`jaxheat.scenarios`)
with Gymnasium (when it is installed) by name only: the env module loads when an env is made.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

ENV_ID = "jaxheat/ImmersionHeater-v0"
DAILY_ENV_ID = "jaxheat/DailyHeater-v0"

_LAZY = {
    "HeaterParams": "jaxheat.params", "Task": "jaxheat.params", "TaskDistribution": "jaxheat.params",
    "TankDistribution": "jaxheat.params", "home_tank": "jaxheat.params", "SignalBank": "jaxheat.signals",
    "batch_axes": "jaxheat.params", "validate_params": "jaxheat.params", "validate_task": "jaxheat.params",
    "params_from_overrides": "jaxheat.params",
    "EnvState": "jaxheat.env", "reset": "jaxheat.env", "step": "jaxheat.env", "observe": "jaxheat.env",
    "init_state": "jaxheat.env", "rollout": "jaxheat.loop", "Step": "jaxheat.loop",
    "DrawGenerator": "jaxheat.draws", "DrawBank": "jaxheat.draws",
}

__all__ = [*_LAZY, "ENV_ID", "DAILY_ENV_ID", "__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'jaxheat' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


def _register_with_gymnasium() -> None:
    try:
        import gymnasium
    except ImportError:  # a NumPy-only deployment
        return
    from jaxheat import scenarios  # the registry alone: no scenario (and no JAX) is loaded

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="jaxheat.gym:HeaterEnv", vector_entry_point="jaxheat.gym:HeaterVectorEnv")
    for gym_id, scenario in scenarios.gym_ids().items():
        if gym_id not in gymnasium.registry:
            gymnasium.register(id=gym_id, entry_point="jaxheat.gym:scenario_env",
                               vector_entry_point="jaxheat.gym:scenario_vector_env", kwargs={"scenario": scenario})


_register_with_gymnasium()

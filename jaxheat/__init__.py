"""jaxheat: deadline-aware, energy-efficient control of immersion water heaters in JAX.

The names below load on first use, so ``import jaxheat.policy.deploy`` needs NumPy alone.
Importing jaxheat registers ``jaxheat/ImmersionHeater-v0`` and every registered scenario's
Gymnasium id (``jaxheat/DailyHeater-v0``, ``jaxheat/TariffHeater-v0``; :mod:`jaxheat.scenarios`)
with Gymnasium (when it is installed) by name only: the env module loads when an env is made.
"""

from __future__ import annotations

import importlib

from jaxheat.apps.gym_ids import DAILY_ENV_ID, ENV_ID, register_envs
from jaxheat.core.version import __version__

_LAZY = {
    "HeaterParams": "jaxheat.core.params",
    "Task": "jaxheat.core.tasks",
    "TaskDistribution": "jaxheat.core.tasks",
    "TankDistribution": "jaxheat.core.tasks",
    "home_tank": "jaxheat.core.params",
    "SignalBank": "jaxheat.world.signals",
    "batch_axes": "jaxheat.core.tasks",
    "validate_params": "jaxheat.core.params",
    "validate_task": "jaxheat.core.tasks",
    "params_from_overrides": "jaxheat.core.params",
    "EnvState": "jaxheat.episode.env",
    "reset": "jaxheat.episode.env",
    "step": "jaxheat.episode.env",
    "observe": "jaxheat.episode.env",
    "init_state": "jaxheat.episode.env",
    "rollout": "jaxheat.episode.loop",
    "Step": "jaxheat.episode.loop",
    "DrawGenerator": "jaxheat.world.draws",
    "DrawBank": "jaxheat.world.draws",
    "EpisodeSpec": "jaxheat.episode.specs",
    "ObservationSpec": "jaxheat.episode.specs",
    "DEADLINE": "jaxheat.episode.specs",
    "CONTINUING": "jaxheat.episode.specs",
    "ORACLE": "jaxheat.episode.information",
    "HISTORY": "jaxheat.episode.information",
    "FORECAST": "jaxheat.episode.information",
    "evaluate": "jaxheat.evaluation.evaluator",
    "Evaluation": "jaxheat.evaluation.evaluator",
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


register_envs()

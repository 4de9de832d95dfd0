"""The Gymnasium ids jaxheat registers on ``import jaxheat``, by name only: the env module
(:mod:`jaxheat.apps.gym`, and JAX with it) loads when an env is made.

``jaxheat/ImmersionHeater-v0`` is the paper's env (any :class:`jaxheat.HeaterParams` and task
fields as keywords); every registered scenario with a ``gym_id`` adds its own
(``jaxheat/DailyHeater-v0``, ``jaxheat/TariffHeater-v0``; :mod:`jaxheat.scenarios`).
"""

from __future__ import annotations

ENV_ID = "jaxheat/ImmersionHeater-v0"
DAILY_ENV_ID = "jaxheat/DailyHeater-v0"


def register_envs() -> None:
    """Register the ids with Gymnasium (nothing when it is not installed: a NumPy-only deployment)."""
    try:
        import gymnasium
    except ImportError:
        return
    from jaxheat import scenarios  # the registry alone: no scenario (and no JAX) is loaded

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID, entry_point="jaxheat.apps.gym:HeaterEnv", vector_entry_point="jaxheat.apps.gym:HeaterVectorEnv"
        )
    for gym_id, scenario in scenarios.gym_ids().items():
        if gym_id not in gymnasium.registry:
            gymnasium.register(
                id=gym_id,
                entry_point="jaxheat.apps.gym:scenario_env",
                vector_entry_point="jaxheat.apps.gym:scenario_vector_env",
                kwargs={"scenario": scenario},
            )

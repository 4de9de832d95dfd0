"""jaxheat: deadline-aware, energy-efficient control of immersion water heaters in JAX."""

__version__ = "0.1.0"

from jaxheat.params import HeaterParams, Task, TaskDistribution, batch_axes, validate_params, validate_task
from jaxheat.env import EnvState, observe, reset, step
from jaxheat import gym as _gym

_gym.register()

__all__ = [
    "HeaterParams", "Task", "TaskDistribution", "EnvState",
    "reset", "step", "observe", "batch_axes", "validate_params", "validate_task", "__version__",
]

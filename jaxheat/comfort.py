"""The comfort-matched thermostat: the baseline an energy saving is measured against.

A controller that serves more cold water than the 60 degC thermostat saves energy by
serving lukewarm water; one that serves less spends more. The fair baseline serves the
same comfort:

    the lowest setpoint on a 0.5 degC grid (deadband 5 K) whose mean litres served below
    ``t_min_c`` over the evaluation set are no more than the controller's.

If no setpoint up to 80 degC matches, the match is "unmatched" and the 80 degC thermostat
stands in (issue 23). :func:`comfort_matched_thermostat` finds it with one evaluation per
grid point (the setpoint is a pytree leaf, so they share one compiled run).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxheat.controllers.base import Thermostat
from jaxheat.evaluate import Evaluation, evaluate

GRID_C = (45.0, 80.0, 0.5)  # lowest setpoint, highest, step


@dataclasses.dataclass(frozen=True)
class ComfortMatch:
    """The match: its setpoint (80 degC when ``matched`` is False), its evaluation, and the
    cold litres it was matched to (the mean per task)."""

    setpoint_c: float
    matched: bool
    evaluation: Evaluation
    cold_l_target: float

    @property
    def label(self) -> str:
        return f"thermostat matched at {self.setpoint_c:g} degC" if self.matched else \
            f"thermostat unmatched (80 degC serves {float(np.mean(self.evaluation['cold_l'])):.2f} L)"


def comfort_matched_thermostat(params, tasks, cold_l: float, *, deadband_c: float = 5.0,
                               grid_c: tuple[float, float, float] = GRID_C, key=None) -> ComfortMatch:
    """The lowest thermostat setpoint of ``grid_c`` whose mean cold litres on ``tasks`` are at
    most ``cold_l`` (a controller's mean over the same tasks)."""
    low, high, step = grid_c
    if not (np.isfinite(cold_l) and cold_l >= 0):
        raise ValueError(f"cold_l must be a number of litres >= 0, got {cold_l!r}")
    if not (np.isfinite(low) and np.isfinite(high) and step > 0 and low <= high):
        raise ValueError(f"grid_c must be (low, high, step) with low <= high and step > 0, got {grid_c!r}")
    setpoints = low + step * np.arange(int(round((high - low) / step)) + 1)
    last = None
    for setpoint in setpoints:
        last = evaluate(Thermostat(float(setpoint), deadband_c), params, tasks, key, with_optimum=False)
        if float(np.mean(last["cold_l"])) <= cold_l + 1e-9:
            return ComfortMatch(float(setpoint), True, last, float(cold_l))
    return ComfortMatch(float(setpoints[-1]), False, last, float(cold_l))

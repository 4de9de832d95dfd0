"""The comfort-matched thermostat: the baseline an energy saving is measured against.

A controller that serves more cold water than the 60 degC thermostat saves energy by
serving lukewarm water; one that serves less spends more. The fair baseline serves the
same comfort:

    the lowest setpoint on a 0.5 degC grid (deadband 5 K) whose mean litres served below
    ``t_min_c`` over the evaluation set are no more than the controller's.

If no setpoint up to 80 degC matches, the match is "unmatched" and the 80 degC thermostat
stands in (issue 23). :func:`comfort_matched_thermostat` finds it with one evaluation per
grid point, all in one evaluation (:func:`thermostat_frontier`, which serves many controllers
on the same tasks): the tasks are repeated once per setpoint, each copy with
the setpoint as its ``target_c``, which ``Thermostat(setpoint_c=None)`` heats to (a
continuing day's reward and cold litres do not read ``target_c``).
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from jaxheat.controllers.base import Thermostat
from jaxheat.core.tasks import as_task
from jaxheat.episode.specs import CONTINUING, EpisodeSpec
from jaxheat.evaluation.evaluator import Evaluation, evaluate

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
        return (
            f"thermostat matched at {self.setpoint_c:g} degC"
            if self.matched
            else f"thermostat unmatched (80 degC serves {float(np.mean(self.evaluation['cold_l'])):.2f} L)"
        )


@dataclasses.dataclass(frozen=True)
class ThermostatFrontier:
    """The thermostats of a setpoint grid, each evaluated on the same tasks: what
    :meth:`match` picks from (so one evaluation of the grid serves every controller)."""

    setpoints_c: np.ndarray
    cold_l: np.ndarray  # the mean litres below t_min_c per task, per setpoint
    metrics: dict  # name -> [setpoints, tasks, ...]

    def match(self, cold_l: float) -> ComfortMatch:
        """The lowest setpoint whose mean cold litres are at most ``cold_l``; 80 degC (the
        grid's top), unmatched, when none is."""
        if not (np.isfinite(cold_l) and cold_l >= 0):
            raise ValueError(f"cold_l must be a number of litres >= 0, got {cold_l!r}")
        matched = np.flatnonzero(self.cold_l <= cold_l + 1e-9)
        index = int(matched[0]) if matched.size else len(self.setpoints_c) - 1
        evaluation = Evaluation(metrics={name: v[index] for name, v in self.metrics.items()})
        return ComfortMatch(float(self.setpoints_c[index]), bool(matched.size), evaluation, float(cold_l))


def thermostat_frontier(
    params,
    tasks,
    *,
    deadband_c: float = 5.0,
    grid_c: tuple[float, float, float] = GRID_C,
    key=None,
    episode: EpisodeSpec = CONTINUING,
) -> ThermostatFrontier:
    """Every thermostat of ``grid_c`` (low, high, step in degC; deadband ``deadband_c``) on
    ``tasks`` (continuing days: ``episode``), in one evaluation."""
    low, high, step = grid_c
    if not (np.isfinite(low) and np.isfinite(high) and step > 0 and low <= high):
        raise ValueError(f"grid_c must be (low, high, step) with low <= high and step > 0, got {grid_c!r}")
    setpoints = low + step * np.arange(int(round((high - low) / step)) + 1)
    tasks = as_task(tasks)
    if not episode.continuing:
        raise ValueError(
            "the comfort-matched thermostat serves continuing days (EpisodeSpec(continuing=True)): a deadline "
            "task's target is its own"
        )
    n = _episodes(tasks)
    k = len(setpoints)
    grid = jax.tree.map(lambda x: _repeat(x, n, k), tasks).replace(target_c=np.repeat(setpoints.astype(np.float32), n))
    every = evaluate(
        Thermostat(None, deadband_c),
        jax.tree.map(lambda x: _repeat(x, n, k), params),
        grid,
        key,
        with_optimum=False,
        episode=episode,
    )
    cold = np.asarray(every["cold_l"]).reshape(k, n).mean(axis=1)
    metrics = {name: np.asarray(v).reshape((k, n) + np.shape(v)[1:]) for name, v in every.metrics.items()}
    return ThermostatFrontier(setpoints, cold, metrics)


def comfort_matched_thermostat(
    params,
    tasks,
    cold_l: float,
    *,
    deadband_c: float = 5.0,
    grid_c: tuple[float, float, float] = GRID_C,
    key=None,
    episode: EpisodeSpec = CONTINUING,
) -> ComfortMatch:
    """The lowest thermostat setpoint of ``grid_c`` whose mean cold litres on ``tasks`` are at
    most ``cold_l`` (a controller's mean over the same tasks)."""
    if not (np.isfinite(cold_l) and cold_l >= 0):
        raise ValueError(f"cold_l must be a number of litres >= 0, got {cold_l!r}")
    return thermostat_frontier(params, tasks, deadband_c=deadband_c, grid_c=grid_c, key=key, episode=episode).match(
        cold_l
    )


def _episodes(tasks) -> int:
    """The number of episodes of a 1-D batch of tasks; ``ValueError`` for another shape."""
    shape = np.broadcast_shapes(
        np.shape(tasks.t0_c),
        np.shape(tasks.target_c),
        np.shape(tasks.deadline_steps),
        *(
            np.shape(getattr(tasks, f))[:-1]
            for f in ("draw_l", "price", "carbon")
            if getattr(tasks, f) is not None and np.ndim(getattr(tasks, f)) > 1
        ),
    )
    if len(shape) != 1:
        raise ValueError(f"the comfort match takes a 1-D batch of tasks, got batch shape {shape}")
    return int(shape[0])


def _repeat(x, n: int, k: int):
    """A leaf of the batch (leading axis n) repeated k times along it; other leaves as they are."""
    if x is None or np.ndim(x) == 0 or np.shape(x)[0] != n:
        return x
    return np.concatenate([np.asarray(x)] * k)

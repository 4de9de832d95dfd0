"""Sweeps: grids of tasks and params turned into one batch, evaluated in one call per controller.

    tasks, params, coords = grid(t0_c=np.arange(10, 31), deadline_steps=[30, 60, 90], mass_kg="30:300:10")
    ev = evaluate(Optimal(), params, tasks)      # ev["heat_wh"].shape == (21, 3, 28)

The paper's three one-dimensional sweeps and its representative trajectory are presets.
"""

from __future__ import annotations

import numpy as np

from jaxheat.core.params import PARAM_FIELDS, HeaterParams
from jaxheat.core.tasks import TASK_FIELDS, Task

# name -> (swept field, values, fixed task fields); paper section "Evaluation protocol".
PAPER_SWEEPS = {
    "t0": ("t0_c", (10.0, 15.0, 20.0, 25.0, 30.0), dict(target_c=60.0, deadline_steps=60)),
    "deadline": ("deadline_steps", (30, 45, 60, 75, 90), dict(t0_c=20.0, target_c=60.0)),
    "target": ("target_c", (40.0, 50.0, 60.0, 70.0, 80.0), dict(t0_c=20.0, deadline_steps=60)),
}
TRAJECTORY = Task(t0_c=20.0, target_c=60.0, deadline_steps=60)


def parse_range(spec) -> np.ndarray:
    """``"30:300:10"`` -> 30, 40, ..., 300 (inclusive); ``"1,2,5"`` -> [1, 2, 5]; arrays pass through."""
    if not isinstance(spec, str):
        return np.asarray(spec, dtype=np.float64).ravel()
    try:
        if ":" in spec:
            parts = [float(x) for x in spec.split(":")]
            if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
                raise ValueError
            start, stop, step = parts
            return start + step * np.arange(int(np.floor((stop - start) / step + 1e-9)) + 1)
        return np.array([float(x) for x in spec.split(",")])
    except ValueError:
        raise ValueError(
            f"range must be START:STOP:STEP (STEP > 0, STOP >= START) or a comma list, got {spec!r}"
        ) from None


def grid(base_task: Task = TRAJECTORY, base_params: HeaterParams = HeaterParams(), **axes):
    """A dense grid over any task and params fields; one array axis per swept field, in order.

    Returns ``(tasks, params, coords)`` with ``coords`` mapping each swept field to its values.
    """
    unknown = set(axes) - set(TASK_FIELDS) - set(PARAM_FIELDS)
    if unknown:
        raise ValueError(f"unknown sweep field(s) {sorted(unknown)}; allowed: {TASK_FIELDS + PARAM_FIELDS}")
    coords = {name: parse_range(values) for name, values in axes.items()}
    for name, values in coords.items():
        if values.size == 0:
            raise ValueError(f"sweep field {name} has no values")
        if name == "deadline_steps" and np.any(values != np.round(values)):
            raise ValueError(f"deadline_steps values must be integers, got {values}")
    n = len(coords)
    shaped = {}
    for i, (name, values) in enumerate(coords.items()):
        shape = [1] * n
        shape[i] = values.size
        shaped[name] = values.reshape(shape)
    full = tuple(v.size for v in coords.values())
    task_values = {f: np.broadcast_to(shaped.get(f, np.asarray(getattr(base_task, f))), full) for f in TASK_FIELDS}
    tasks = Task(
        t0_c=task_values["t0_c"].astype(np.float32),
        target_c=task_values["target_c"].astype(np.float32),
        deadline_steps=task_values["deadline_steps"].astype(np.int32),
    )
    params = base_params.replace(
        **{f: np.broadcast_to(shaped[f], full).astype(np.float32) for f in coords if f in PARAM_FIELDS}
    )
    return tasks, params, coords


def paper_points() -> tuple[Task, list[dict]]:
    """The 15 points of the paper's three sweeps as one batch, with a label per point."""
    t0, target, deadline, labels = [], [], [], []
    for sweep, (field, values, fixed) in PAPER_SWEEPS.items():
        for v in values:
            point = dict(fixed, **{field: v})
            t0.append(point["t0_c"]), target.append(point["target_c"]), deadline.append(point["deadline_steps"])
            labels.append(dict(sweep=sweep, swept=field, value=v))
    tasks = Task(
        t0_c=np.array(t0, np.float32),
        target_c=np.array(target, np.float32),
        deadline_steps=np.array(deadline, np.int32),
    )
    return tasks, labels

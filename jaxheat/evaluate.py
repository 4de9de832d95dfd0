"""One batched evaluator for every controller.

``evaluate(controller, params, tasks, key)`` runs a batch of tasks (any batch shape of
the task fields and of the params fields, broadcast together): one ``lax.scan`` over
steps up to the batch's longest deadline, each step acting and stepping the whole batch
(``act_batch``, ``vmap`` of ``step``); finished
episodes are frozen by ``step`` itself. It returns per-episode metrics, by default with
the gap to the exact optimum (``regret``, ``excess_heat_wh``), and optionally the
trajectories for plots. The batch is sharded over ``jax.devices()`` when there are
several.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxheat.controllers.base import Controller, Stateless, rollout_controller
from jaxheat.controllers.optimal import Optimal
from jaxheat.env import init_state
from jaxheat.params import HeaterParams, Task, validate_params, validate_task
from jaxheat.loop import Step

@dataclasses.dataclass
class Evaluation:
    """Per-episode metrics (NumPy arrays of the batch shape) and optional trajectories.

    ``trajectory`` (when asked for) holds ``temp_c`` [..., S+1] (the start included),
    ``action`` [..., S], ``reward`` [..., S] and ``valid`` [..., S] (step taken before
    the deadline), with S the batch's longest deadline.
    """

    metrics: dict[str, np.ndarray]
    trajectory: dict[str, np.ndarray] | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.metrics[name]

    def summary(self) -> dict[str, float]:
        """Mean, median and p95 of heat and regret, and rates, as plain floats."""
        out: dict[str, float] = {"episodes": float(np.size(self.metrics["heat_wh"]))}
        for name in ("heat_wh", "elec_wh", "on_steps", "episode_return", "regret", "excess_heat_wh"):
            if name in self.metrics:
                values = np.asarray(self.metrics[name], np.float64).ravel()
                out[f"{name}_mean"] = float(values.mean())
                out[f"{name}_median"] = float(np.median(values))
                out[f"{name}_p95"] = float(np.percentile(values, 95))
        out["on_target_rate"] = float(np.mean(self.metrics["on_target"]))
        out["abs_terminal_error_c_mean"] = float(np.mean(np.abs(self.metrics["terminal_error_c"])))
        return out


def _run(controller: Controller, params: HeaterParams, tasks: Task, keys: jax.Array, num_steps: int,
         record: bool, params_batched: bool):
    """Roll a batch of episodes out for ``num_steps`` steps; returns (metrics, trajectory or None)."""
    def trajectory_step(s: Step):
        return (s.next_state.env_state.temp_c, s.next_state.on_steps - s.state.on_steps, s.reward,
                s.state.env_state.time_step < s.state.env_state.deadline_steps)

    states0 = init_state(tasks)
    final, ys = rollout_controller(controller, params, states0, jax.vmap(jax.random.wrap_key_data)(keys), num_steps,
                                   record=trajectory_step if record else None)
    states, on_steps = final.env_state, final.on_steps
    # Energy per on-step is a params constant, so totals follow from the on-step count.
    heat = on_steps * params.step_heat_wh
    elec = on_steps * params.step_elec_wh
    error = states.temp_c - states.target_c
    metrics = dict(
        episode_return=final.episode_return, heat_wh=heat, elec_wh=elec, on_steps=on_steps,
        final_temp_c=states.temp_c, terminal_error_c=error,
        on_target=jnp.abs(error) <= params.band_c,
    )
    trajectory = None
    if record:
        temps, actions, rewards, valid = (jnp.moveaxis(y, 0, 1) for y in ys)
        trajectory = dict(temp_c=jnp.concatenate([states0.temp_c[:, None], temps], axis=1),
                          action=actions, reward=rewards, valid=valid)
    return metrics, trajectory


_run = partial(jax.jit, static_argnames=("num_steps", "record", "params_batched"))(_run)


@partial(jax.jit, static_argnames=("num_steps",))
def _prepare(controller, params, num_steps: int):
    return controller.prepare(params, num_steps)


def _run_on_devices(controller, params, tasks, keys, num_steps: int, record: bool, params_batched: bool):
    """Pad the episode axis to a multiple of the device count, shard it over a 1-D mesh of
    all devices, run, and return NumPy results for the real episodes only."""
    n = tasks.t0_c.shape[0]
    devices = jax.devices()
    batch = (params, tasks, keys) if params_batched else (tasks, keys)
    n_pad = -(-n // len(devices)) * len(devices)
    if n_pad != n:  # repeat the last episode; its results are dropped below
        batch = jax.tree.map(lambda x: np.concatenate([x, np.repeat(x[-1:], n_pad - n, axis=0)]), batch)
    if len(devices) > 1:
        batch = jax.device_put(batch, NamedSharding(Mesh(np.array(devices), ("batch",)), PartitionSpec("batch")))
    if not params_batched:
        batch = (params, *batch)
    out = _run(controller, *batch, num_steps, record, params_batched)
    return jax.tree.map(lambda x: np.asarray(x)[:n], out)


def _flatten_batch(params: HeaterParams, tasks: Task):
    """Broadcast task and params leaves to one batch shape; flatten to (N,)."""
    task_leaves = {f.name: np.asarray(getattr(tasks, f.name)) for f in dataclasses.fields(Task)}
    param_leaves = {f.name: np.asarray(getattr(params, f.name), np.float32) for f in dataclasses.fields(HeaterParams)}
    try:
        shape = np.broadcast_shapes(*(v.shape for v in task_leaves.values()), *(v.shape for v in param_leaves.values()))
    except ValueError as err:
        raise ValueError(f"task and params fields must broadcast to one batch shape: {err}") from None
    flat_task = Task(
        t0_c=np.broadcast_to(task_leaves["t0_c"], shape).reshape(-1).astype(np.float32),
        target_c=np.broadcast_to(task_leaves["target_c"], shape).reshape(-1).astype(np.float32),
        deadline_steps=np.broadcast_to(task_leaves["deadline_steps"], shape).reshape(-1).astype(np.int32),
    )
    batched = any(v.ndim > 0 for v in param_leaves.values())
    if batched:
        flat_params = HeaterParams(**{k: np.broadcast_to(v, shape).reshape(-1) for k, v in param_leaves.items()})
    else:
        flat_params = HeaterParams(**{k: v for k, v in param_leaves.items()})
    return flat_params, flat_task, shape, batched


def _run_flat(controller, params, tasks, keys, num_steps, record, batched):
    """Run N episodes, preparing the controller once per distinct params."""
    if not batched:
        return _run_on_devices(_prepare(controller, params, num_steps), params, tasks, keys, num_steps, record, False)
    if isinstance(controller, Stateless):
        return _run_on_devices(controller, params, tasks, keys, num_steps, record, True)
    # A controller with per-params preparation (the optimum's table): one prepared
    # controller per distinct params, each run on its episodes, padded to one size so
    # this compiles once.
    n = tasks.t0_c.shape[0]
    rows = np.stack([np.asarray(getattr(params, f.name)) for f in dataclasses.fields(HeaterParams)], axis=1)
    unique, group = np.unique(rows, axis=0, return_inverse=True)
    group = group.reshape(-1)
    size = int(np.bincount(group).max())
    result = None
    for u, row in enumerate(unique):
        idx = np.flatnonzero(group == u)
        sel = np.concatenate([idx, np.repeat(idx[-1:], size - idx.size)])
        p = HeaterParams(*[np.float32(v) for v in row])
        out = _run_on_devices(_prepare(controller, p, num_steps), p, jax.tree.map(lambda x: x[sel], tasks),
                              keys[sel], num_steps, record, False)
        if result is None:
            result = jax.tree.map(lambda x: np.zeros((n,) + x.shape[1:], x.dtype), out)
        for dst, src in zip(jax.tree.leaves(result), jax.tree.leaves(out)):
            dst[idx] = src[: idx.size]
    return result


def _typed_key(key) -> jax.Array:
    """Accept new-style typed keys and legacy uint32 ``PRNGKey`` arrays alike."""
    key = jnp.asarray(key) if not isinstance(key, jax.Array) else key
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return key
    return jax.random.wrap_key_data(key.astype(jnp.uint32))


def evaluate(
    controller: Controller,
    params: HeaterParams,
    tasks: Task,
    key: jax.Array | None = None,
    *,
    trajectory: bool = False,
    with_optimum: bool = True,
    optimum: Controller | None = None,
) -> Evaluation:
    """Run ``controller`` on every task; return per-episode metrics (and trajectories).

    ``tasks`` and ``params`` fields may be scalars or arrays that broadcast together.
    With ``with_optimum`` the metrics also hold ``optimal_return``, ``optimal_heat_wh``,
    ``regret = optimal_return - episode_return`` and ``excess_heat_wh``.
    """
    validate_params(params)
    validate_task(tasks)
    if not callable(getattr(controller, "act", None)) or not callable(getattr(controller, "prepare", None)):
        raise TypeError(f"controller must have act(params, state, key) and prepare(params, num_steps), got {type(controller).__name__}")
    key = jax.random.key(0) if key is None else key
    flat_params, flat_tasks, shape, batched = _flatten_batch(params, tasks)
    n = flat_tasks.t0_c.shape[0]
    if n == 0:
        raise ValueError("tasks is an empty batch")
    num_steps = int(flat_tasks.deadline_steps.max())
    keys = np.asarray(jax.random.key_data(jax.random.split(_typed_key(key), n)))
    metrics, traj = _run_flat(controller, flat_params, flat_tasks, keys, num_steps, trajectory, batched)
    if with_optimum:
        reference = optimum if optimum is not None else (controller if isinstance(controller, Optimal) else Optimal())
        if reference is controller:
            best = metrics
        else:
            best, _ = _run_flat(reference, flat_params, flat_tasks, keys, num_steps, False, batched)
        metrics = dict(metrics)
        metrics["optimal_return"] = best["episode_return"]
        metrics["optimal_heat_wh"] = best["heat_wh"]
        metrics["regret"] = best["episode_return"] - metrics["episode_return"]
        metrics["excess_heat_wh"] = metrics["heat_wh"] - best["heat_wh"]
    metrics = {k: np.asarray(v).reshape(shape) for k, v in metrics.items()}
    if traj is not None:
        traj = {k: np.asarray(v).reshape(shape + v.shape[1:]) for k, v in traj.items()}
    return Evaluation(metrics=metrics, trajectory=traj)


def optimal_return(params: HeaterParams, tasks: Task) -> np.ndarray:
    """True return of the exact optimum's action sequence for every task."""
    return evaluate(Optimal(), params, tasks, with_optimum=False)["episode_return"]

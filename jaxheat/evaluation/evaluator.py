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
import warnings
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from tqdm.auto import tqdm

from jaxheat.controllers.base import Controller, as_controller, check_requirements, rollout_controller
from jaxheat.controllers.optimal import Optimal
from jaxheat.core.memory import memory_budget
from jaxheat.core.params import HeaterParams, leaf_fields, static_fields, validate_params
from jaxheat.core.pytrees import type_signature
from jaxheat.core.tasks import (
    CONDITION_FIELDS,
    SIGNAL_FIELDS,
    TASK_FIELDS,
    Task,
    task_conditions,
    validate_conditions,
    validate_draws,
    validate_task,
)
from jaxheat.episode.env import PAPER_OBSERVATION, check_specs, init_state
from jaxheat.episode.loop import Step
from jaxheat.episode.specs import DEADLINE, EpisodeSpec, ObservationSpec
from jaxheat.plants.base import actions_text, plant_for
from jaxheat.policy.domain import FIX


@dataclasses.dataclass
class Evaluation:
    """Per-episode metrics (NumPy arrays of the batch shape) and optional trajectories.

    ``trajectory`` (when asked for) holds ``temp_c`` [..., S+1] (the start included),
    ``action`` [..., S], ``reward`` [..., S] and ``valid`` [..., S] (step taken before
    the deadline), with S the batch's longest deadline.
    """

    metrics: dict[str, np.ndarray]
    trajectory: dict[str, np.ndarray] | None = None
    outside_domain: str | None = None  # why the controller ran outside its training domain (allowed), else None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.metrics[name]

    def summary(self) -> dict[str, float | str]:
        """Mean, median and p95 of heat and regret, and rates, as plain floats (and
        ``outside_domain``, the reason, when the controller ran outside its domain)."""
        out: dict[str, float] = {"episodes": float(np.size(self.metrics["heat_wh"]))}
        for name in (
            "heat_wh",
            "elec_wh",
            "on_steps",
            "cost",
            "carbon_g",
            "episode_return",
            "regret",
            "excess_heat_wh",
            "net_heat_wh",
            "draw_l",
            "cold_l",
            "deficit_cl",
            "served_hot_share",
            "legionella_overdue_h",
        ):
            if name in self.metrics:
                values = np.asarray(self.metrics[name], np.float64).ravel()
                out[f"{name}_mean"] = float(values.mean())
                out[f"{name}_median"] = float(np.median(values))
                out[f"{name}_p95"] = float(np.percentile(values, 95))
        out["on_target_rate"] = float(np.mean(self.metrics["on_target"]))
        out["abs_terminal_error_c_mean"] = float(np.mean(np.abs(self.metrics["terminal_error_c"])))
        if "legionella_ok" in self.metrics:
            out["legionella_ok_rate"] = float(np.mean(self.metrics["legionella_ok"]))
        if self.outside_domain is not None:
            out["outside_domain"] = self.outside_domain
        return out


def _run(
    controller: Controller,
    params: HeaterParams,
    tasks: Task,
    keys: jax.Array,
    num_steps: int,
    record: bool,
    params_batched: bool,
    kinds: tuple = (),
    block_size: int | str | None = "auto",
    specs: tuple = (DEADLINE, PAPER_OBSERVATION),
):
    """Roll a batch of episodes out for ``num_steps`` steps; returns (metrics, trajectory or None).
    ``kinds``: :func:`jaxheat.core.pytrees.type_signature` of the controller and params (static),
    so that two classes of the same fields never share a compiled run; ``specs``: ``(episode,
    observation)``, how the episodes run and what their state keeps (static)."""
    episode, observation = specs

    def trajectory_step(s: Step):
        return (
            s.next_state.env_state.temp_c,
            s.next_state.on_steps - s.state.on_steps,
            s.reward,
            s.state.env_state.time_step < s.state.env_state.deadline_steps,
        )

    states0 = init_state(tasks, params, observation=observation)
    final, ys = rollout_controller(
        controller,
        params,
        states0,
        jax.vmap(jax.random.wrap_key_data)(keys),
        num_steps,
        episode=episode,
        record=trajectory_step if record else None,
        block_size=block_size,
    )
    states, on_steps = final.env_state, final.on_steps
    model = plant_for(params)
    heat, elec = final.heat_wh, final.elec_wh  # the plant's own delivered heat and metered energy, summed
    error = states.temp_c - states.target_c
    stored = model.stored_heat_change_wh(params, states0.plant, states.plant)  # Wh kept in the tank
    metrics = dict(
        episode_return=final.episode_return,
        heat_wh=heat,
        elec_wh=elec,
        on_steps=on_steps,
        cost=final.cost,
        carbon_g=final.carbon_g,
        peak_w=final.peak_elec_wh * (3600.0 / params.dt_s),
        final_temp_c=states.temp_c,
        terminal_error_c=error,
        on_target=jnp.abs(error) <= params.band_c,
        stored_heat_wh=stored,
        net_heat_wh=heat - stored,
        draw_l=final.draw_l,
        cold_l=final.cold_l,
        deficit_cl=final.deficit_cl,
        served_hot_share=jnp.where(final.draw_l > 0, 1.0 - final.cold_l / jnp.maximum(final.draw_l, 1e-9), 1.0),
        legionella_overdue_h=final.overdue_s / 3600.0,
        legionella_ok=final.overdue_s == 0,
    )
    trajectory = None
    if record:
        temps, actions, rewards, valid = (jnp.moveaxis(y, 0, 1) for y in ys)
        trajectory = dict(
            temp_c=jnp.concatenate([states0.temp_c[:, None], temps], axis=1),
            action=actions,
            reward=rewards,
            valid=valid,
        )
    return metrics, trajectory


_run = partial(jax.jit, static_argnames=("num_steps", "record", "params_batched", "kinds", "block_size", "specs"))(_run)


@partial(jax.jit, static_argnames=("num_steps", "kinds", "specs"))
def _prepare_jit(controller, params, num_steps: int, kinds: tuple, specs: tuple):
    episode, observation = specs
    return controller.prepare(params, num_steps, episode=episode, observation=observation)


def _prepare(controller, params, num_steps: int, specs: tuple):
    return _prepare_jit(controller, params, num_steps, type_signature((controller, params)), specs)


# Episodes are run in whole blocks of BLOCK per device (padded with copies of the last).
# XLA's CPU code computes a batch in vector blocks and the remainder with scalar code,
# whose rounding differs (FMA) by up to one float32 ulp; with whole blocks every episode
# takes the vector path, so results do not depend on the batch size, the chunking or the
# number of devices (tests/test_cli_hardening.py, tests/test_evaluate.py).
BLOCK = 16


def _padded(batch: tuple, size: int) -> tuple:
    """``(…, tasks, keys)`` padded to ``size`` episodes with copies of the last one that are
    finished from the start (deadline 0): the step leaves them alone and a host-side
    controller (UCB1, a HostPolicy) is not asked to plan for them."""
    n = batch[-1].shape[0]
    batch = jax.tree.map(lambda x: np.concatenate([x, np.repeat(x[-1:], size - n, axis=0)]), batch)
    tasks = batch[-2]
    deadline = np.asarray(tasks.deadline_steps).copy()
    deadline[n:] = 0
    return (*batch[:-2], tasks.replace(deadline_steps=deadline), batch[-1])


def _run_on_devices(
    controller, params, tasks, keys, num_steps: int, record: bool, params_batched: bool, block_size="auto", specs=()
):
    """Pad the episode axis to whole blocks of ``BLOCK`` episodes per device, shard it over a
    1-D mesh of all devices, run, and return NumPy results for the real episodes only. On one
    device the rollout runs in cache-sized blocks (``block_size``, :mod:`jaxheat.episode.loop`)."""
    n = tasks.t0_c.shape[0]
    devices = jax.devices()
    batch = (params, tasks, keys) if params_batched else (tasks, keys)
    block = len(devices) * BLOCK
    n_pad = -(-n // block) * block
    if n_pad != n:  # padding episodes: dropped below
        batch = _padded(batch, n_pad)
    if len(devices) > 1:
        batch = jax.device_put(batch, NamedSharding(Mesh(np.array(devices), ("batch",)), PartitionSpec("batch")))
    if not params_batched:
        batch = (params, *batch)
    out = _run(
        controller,
        *batch,
        num_steps,
        record,
        params_batched,
        type_signature((controller, params)),
        block_size if len(devices) == 1 else None,
        specs,
    )
    return jax.tree.map(lambda x: np.asarray(x)[:n], out)


def _run_chunked(
    controller,
    params,
    tasks,
    keys,
    num_steps: int,
    record: bool,
    params_batched: bool,
    chunk_size: int,
    bar,
    block_size="auto",
    specs=(),
) -> tuple:
    """:func:`_run_on_devices` over chunks of ``chunk_size`` episodes, a shorter one padded to
    that size (with finished episodes, so it compiles once and costs host planners nothing),
    written into preallocated NumPy results."""
    n = tasks.t0_c.shape[0]
    batch = (params, tasks, keys) if params_batched else (tasks, keys)
    result = None
    for start in range(0, n, chunk_size):
        stop = min(start + chunk_size, n)
        part = jax.tree.map(lambda x: x[start:stop], batch)
        if stop - start < chunk_size:
            part = _padded(part, chunk_size)
        part = part if params_batched else (params, *part)
        out = _run_on_devices(controller, *part, num_steps, record, params_batched, block_size, specs)
        if result is None:
            result = jax.tree.map(lambda x: np.empty((n,) + x.shape[1:], x.dtype), out)
        for dst, src in zip(jax.tree.leaves(result), jax.tree.leaves(out)):
            dst[start:stop] = src[: stop - start]
        bar.update(stop - start)
    return result


# ----------------------------------------------------------------------------------
# Memory: what an evaluation needs, checked before it starts.
# ----------------------------------------------------------------------------------

EPISODE_BYTES = 1024  # working memory of one episode in the rollout: state, keys, totals, XLA temporaries
RESULT_BYTES = 256  # inputs and NumPy results of one episode, kept for the whole batch
TRAJECTORY_BYTES_PER_STEP = 32  # temperature, action, reward, valid (kept) and their scan stacks
DEFAULT_CHUNK = 65_536  # episodes per jitted call: large enough to keep the CPU busy


def regret_share(regret, reference_return) -> float | None:
    """The mean regret as a share of the reference's mean |return| (the optimum's, usually);
    None where that mean is 0: a day that needs nothing has no share to lose."""
    scale = abs(float(np.mean(reference_return)))
    return None if scale == 0.0 else float(np.mean(regret)) / scale


def check_action_count(controller, params) -> None:
    """A controller with a fixed number of actions (a trained or exported policy) runs only on a
    plant with as many: on another, its actions would mean other things (``allow_outside_domain``
    does not lift this)."""
    picks = controller.action_count()
    plant = plant_for(params)
    if picks is not None and picks != plant.num_actions:
        raise ValueError(
            f"{type(controller).__name__} picks one of {picks} actions ({actions_text(picks)}), and this plant "
            f"({type(params).__name__}) takes {plant.num_actions} ({actions_text(plant.num_actions)}): its actions "
            f"would mean other things here; use a policy trained on this plant"
        )


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB" if n >= 1e8 else f"{n / 1e6:.3g} MB"


@dataclasses.dataclass(frozen=True)
class MemoryPlan:
    """How an evaluation fits in memory: ``shared_bytes`` once (the optimum's table),
    ``episode_bytes`` per episode of a chunk while it runs, ``result_bytes`` per episode
    for the whole batch; ``chunk_size`` episodes run per jitted call."""

    episodes: int
    num_steps: int
    chunk_size: int
    shared_bytes: int
    episode_bytes: int
    result_bytes: int
    budget_bytes: int

    @property
    def peak_bytes(self) -> int:
        return self.shared_bytes + self.chunk_size * self.episode_bytes + self.episodes * self.result_bytes


def _controller_memory(
    controller, num_steps: int, signals: bool = False, episode: EpisodeSpec = DEADLINE
) -> tuple[int, int]:
    """(bytes once per distinct params, bytes per episode) the controller adds; ``signals``:
    the tasks carry signals over time (what planning on them adds, where it says), on
    episodes run as ``episode`` (continuing days: the optimum plans them by temperature)."""
    controller = as_controller(controller)
    planned = bool(signals) and episode.continuing
    shared, per_episode = (int(x) for x in controller.memory_bytes(num_steps, continuing=planned))
    if signals:
        more_shared, more_episode = controller.signal_memory_bytes(num_steps, draws_only=planned)
        shared, per_episode = shared + int(more_shared), per_episode + int(more_episode)
    return shared, per_episode


def _signals_vary(tasks) -> bool:
    """Whether the tasks carry price, carbon or draws that vary over time (:func:`memory_plan`)."""
    return max(tasks.price.shape[-1], tasks.carbon.shape[-1], tasks.draw_l.shape[-1]) > 1


def memory_plan(
    controller,
    num_episodes: int,
    num_steps: int,
    *,
    trajectory: bool = False,
    with_optimum: bool = True,
    chunk_size: int | None = None,
    signals: bool = False,
    episode: EpisodeSpec = DEADLINE,
) -> MemoryPlan:
    """The chunking of an evaluation, or ``ValueError`` with the estimate when it cannot fit.
    ``signals``: the tasks' price, carbon or draws vary over time (the optimum plans per task:
    by its table search on deadline tasks, by its temperature DP, with no value table, on
    continuing days: ``episode``)."""
    if chunk_size is not None and (int(chunk_size) != chunk_size or chunk_size < 1):
        raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size}")
    budget, source = memory_budget()
    shared, per_episode = _controller_memory(controller, num_steps, signals, episode)
    if with_optimum:
        opt_shared, opt_episode = _controller_memory(Optimal(), num_steps, signals, episode)
        shared, per_episode = max(shared, opt_shared), max(per_episode, opt_episode)
    per_episode += EPISODE_BYTES + (TRAJECTORY_BYTES_PER_STEP * (num_steps + 1) if trajectory else 0)
    result = RESULT_BYTES + (16 * (num_steps + 1) if trajectory else 0)
    fixed = shared + num_episodes * result
    if fixed + per_episode > budget:
        parts = [
            (num_episodes * result, f"{num_episodes:,} episodes' inputs and results need {_gb(num_episodes * result)}"),
            (shared, f"the optimum's table for {num_steps:,} steps needs {_gb(shared)}"),
            (per_episode, f"one episode needs {_gb(per_episode)} while it runs"),
        ]
        parts = [text for size, text in parts if size > budget / 10] or [text for _, text in parts]
        raise ValueError(
            f"this evaluation does not fit in memory: {'; '.join(parts)}, against a budget of "
            f"{_gb(budget)} ({source}). Use fewer tasks, a "
            f"shorter deadline, fewer simulations, or leave out the optimum "
            f"(with_optimum=False, --no-optimum)"
        )
    fits = max(1, (budget - fixed) // per_episode)
    largest = int(min(num_episodes, chunk_size or DEFAULT_CHUNK, fits))
    # Equal chunks (in whole blocks) rather than full ones and a padded remainder: no wasted work.
    num_chunks = -(-num_episodes // largest)
    chunk = -(-num_episodes // num_chunks)
    if num_chunks > 1:
        chunk = min(largest, -(-chunk // BLOCK) * BLOCK) if largest >= BLOCK else chunk
    return MemoryPlan(num_episodes, num_steps, chunk, shared, per_episode, result, budget)


def _flatten_batch(params: HeaterParams, tasks: Task):
    """Broadcast task and params leaves to one batch shape; flatten to (N,) (signals to (N, H),
    with H = 1 when both are scalars: flat)."""
    task_leaves = {name: np.asarray(getattr(tasks, name)) for name in TASK_FIELDS}
    task_leaves["legionella_age_s"] = np.asarray(0.0 if tasks.legionella_age_s is None else tasks.legionella_age_s)
    signals = {
        name: np.asarray(0.0 if getattr(tasks, name) is None else getattr(tasks, name), np.float32)
        for name in SIGNAL_FIELDS
        if name not in CONDITION_FIELDS
    }
    conditions = {name: np.asarray(getattr(tasks, name), np.float32) for name in task_conditions(tasks)}
    param_leaves = {name: np.asarray(getattr(params, name), np.float32) for name in leaf_fields(params)}
    try:
        shape = np.broadcast_shapes(
            *(v.shape for v in task_leaves.values()),
            *(v.shape for v in param_leaves.values()),
            *(v.shape[:-1] for v in (*signals.values(), *conditions.values()) if v.ndim),
        )
    except ValueError as err:
        raise ValueError(
            f"task and params fields must broadcast to one batch shape (a signal's last axis is time): {err}"
        ) from None
    # price and carbon share one horizon (H = 1 when both are scalars: flat); draws keep
    # their own, 1 when there are none, else the longest deadline at least (a constant
    # draw is spread over the steps, so the optimum plans it as draws)
    horizon = max([1] + [v.shape[-1] for name, v in signals.items() if v.ndim and name != "draw_l"])
    draws = signals["draw_l"]
    if tasks.draw_l is None:  # no draws: a time axis of no steps (the step then skips them statically)
        draws = np.zeros((0,), np.float32)
    elif draws.ndim == 0:  # a constant draw: every step of the longest deadline
        draws = np.full(int(np.max(task_leaves["deadline_steps"])), draws, np.float32)
    draw_horizon = draws.shape[-1]

    def flat_signal(v, horizon=horizon):
        v = v[..., None] if v.ndim == 0 else v
        steps = v.shape[-1] if v.shape[-1] != 1 else horizon
        return np.broadcast_to(v, shape + (steps,)).reshape(int(np.prod(shape)), steps)

    flat_task = Task(
        t0_c=np.broadcast_to(task_leaves["t0_c"], shape).reshape(-1).astype(np.float32),
        target_c=np.broadcast_to(task_leaves["target_c"], shape).reshape(-1).astype(np.float32),
        deadline_steps=np.broadcast_to(task_leaves["deadline_steps"], shape).reshape(-1).astype(np.int32),
        legionella_age_s=np.broadcast_to(task_leaves["legionella_age_s"], shape).reshape(-1).astype(np.float32),
        price=flat_signal(signals["price"]),
        carbon=flat_signal(signals["carbon"]),
        draw_l=flat_signal(draws, draw_horizon),
        **{name: flat_signal(v, 1) for name, v in conditions.items()},  # each keeps its own steps (1: constant)
    )
    batched = any(v.ndim > 0 for v in param_leaves.values())
    static = static_fields(params)  # a plant model's shape (a stratified tank's nodes)
    if batched:
        flat_params = type(params)(
            **{k: np.broadcast_to(v, shape).reshape(-1) for k, v in param_leaves.items()}, **static
        )
    else:
        flat_params = type(params)(**param_leaves, **static)
    return flat_params, flat_task, shape, batched


def _run_flat(
    controller, params, tasks, keys, num_steps, record, batched, chunk_size: int, bar, block_size="auto", specs=()
):
    """Run N episodes in chunks, preparing the controller once per distinct params (and for
    ``specs``: ``(episode, observation)``)."""
    if not batched:
        return _run_chunked(
            _prepare(controller, params, num_steps, specs),
            params,
            tasks,
            keys,
            num_steps,
            record,
            False,
            chunk_size,
            bar,
            block_size,
            specs,
        )
    if not controller.per_params_prepare:  # one preparation serves every tank
        return _run_chunked(
            _prepare(controller, params, num_steps, specs),
            params,
            tasks,
            keys,
            num_steps,
            record,
            True,
            chunk_size,
            bar,
            block_size,
            specs,
        )
    # A controller with per-params preparation (the optimum's table): one prepared
    # controller per distinct params, each run on its episodes in chunks of one size so
    # this compiles once.
    n = tasks.t0_c.shape[0]
    fields = leaf_fields(params)
    rows = np.stack([np.asarray(getattr(params, name)) for name in fields], axis=1)
    unique, group = np.unique(rows, axis=0, return_inverse=True)
    group = group.reshape(-1)
    size = min(int(np.bincount(group).max()), chunk_size)
    result = None
    for u, row in enumerate(unique):
        idx = np.flatnonzero(group == u)
        p = type(params)(**{name: np.float32(v) for name, v in zip(fields, row)}, **static_fields(params))
        out = _run_chunked(
            _prepare(controller, p, num_steps, specs),
            p,
            jax.tree.map(lambda x: x[idx], tasks),
            keys[idx],
            num_steps,
            record,
            False,
            size,
            bar,
            block_size,
            specs,
        )
        if result is None:
            result = jax.tree.map(lambda x: np.zeros((n,) + x.shape[1:], x.dtype), out)
        for dst, src in zip(jax.tree.leaves(result), jax.tree.leaves(out)):
            dst[idx] = src
    return result


CONTROLLER_HELP = (
    "a controller is a JAX pytree (a flax.struct dataclass) with act(params, state, key) -> int32 action "
    "(0 off, 1 on) and prepare(params, num_steps) -> controller (see jaxheat.controllers.base); to score a "
    "Python function, a NumPy policy or a Stable-Baselines3 model, wrap it: "
    "jaxheat.controllers.HostPolicy(fn) or HostPolicy.from_sb3(model)"
)


def check_controller(controller):
    """The controller with its declared hooks (:func:`jaxheat.controllers.base.as_controller`), or
    ``TypeError`` that explains what a controller must be, before anything is traced."""
    name = type(controller).__name__
    if callable(getattr(controller, "predict", None)) and not callable(getattr(controller, "act", None)):
        raise TypeError(
            f"{name} looks like a Stable-Baselines3 model: wrap it with "
            f"jaxheat.controllers.HostPolicy.from_sb3(model); {CONTROLLER_HELP}"
        )
    if not callable(getattr(controller, "act", None)) or not callable(getattr(controller, "prepare", None)):
        raise TypeError(f"{name} is not a controller: {CONTROLLER_HELP}")
    leaves = jax.tree.leaves(controller)
    if any(not isinstance(leaf, (jax.Array, np.ndarray, np.generic, int, float, bool)) for leaf in leaves):
        raise TypeError(
            f"{name} has act and prepare but is not a JAX pytree, so it cannot be traced: {CONTROLLER_HELP}"
        )
    return as_controller(controller)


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
    with_optimum: bool | None = None,
    optimum: "Controller | Evaluation | None" = None,
    chunk_size: int | None = None,
    progress: bool | None = False,
    allow_outside_domain: bool = False,
    block_size: int | str | None = "auto",
    episode: EpisodeSpec = DEADLINE,
    observation: ObservationSpec = PAPER_OBSERVATION,
) -> Evaluation:
    """Run ``controller`` on every task; return per-episode metrics (and trajectories).

    ``episode`` and ``observation`` (:mod:`jaxheat.episode.specs`) say how the episodes run
    and what the env shows: a scenario gives both (``Scenario.episode``, ``.observation``).
    The controller reads what it declares (``reads``: a policy reads what it was trained on),
    and each episode's state keeps what that needs (the past draws of a past-only mode).

    ``tasks`` and ``params`` fields may be scalars or arrays that broadcast together.
    With ``with_optimum`` the metrics also hold ``optimal_return``, ``optimal_heat_wh``,
    ``regret = optimal_return - episode_return`` and ``excess_heat_wh``; ``None`` (the
    default) means "when the reference can run on these params": on a plant without the
    one-node closed form (a stratified tank, a heat pump) it is skipped with a warning that
    says why, and ``True`` makes that an error. ``optimum`` is the
    reference controller (default :class:`Optimal`), or the :class:`Evaluation` of one on
    the same params and tasks, computed once to score many controllers (the optimum's
    table is built per distinct tank, ~20 ms each on a CPU).

    Large batches run in chunks of at most ``chunk_size`` episodes (default 65,536, fewer
    if memory asks for it; see :func:`memory_plan`), with the same results as one batch:
    episode i always gets key ``split(key, N)[i]``. Work that cannot fit in memory is
    refused before it starts, with the estimate. ``progress`` shows a bar over episodes
    (``None``: only on a terminal).

    A controller trained on a domain (a PPO policy: :mod:`jaxheat.policy.domain`) is refused on
    params outside it, with the reason and the fix; ``allow_outside_domain`` runs it with
    a warning, and the result's ``outside_domain`` (and its summary) says why.

    ``block_size``: the rollout runs a chunk's episodes in blocks that stay in cache
    (:mod:`jaxheat.episode.loop`; ``"auto"`` blocks chunks of at least 32,768 episodes, ``None``
    never); the results are the same bit for bit.
    """
    validate_params(params)
    validate_task(tasks)
    validate_draws(params, tasks)
    validate_conditions(params, tasks)
    controller = check_controller(controller)
    check_specs(params, episode, observation)
    seen = controller.reads(observation)
    check_specs(params, episode, seen)
    check_requirements(controller, params, tasks, seen)
    check_action_count(controller, params)
    outside = controller.outside_domain(params)
    if outside is not None:
        if not allow_outside_domain:
            raise ValueError(f"{type(controller).__name__} would act outside its training domain: {outside}; {FIX}")
        warnings.warn(f"{type(controller).__name__} runs outside its training domain: {outside}", stacklevel=2)
    if not (
        block_size is None
        or block_size == "auto"
        or (isinstance(block_size, (int, np.integer)) and not isinstance(block_size, bool) and block_size >= 1)
    ):
        raise ValueError(f"block_size must be 'auto', None or an integer >= 1, got {block_size!r}")
    block_size = int(block_size) if isinstance(block_size, (int, np.integer)) else block_size
    key = jax.random.key(0) if key is None else key
    if np.size(tasks.deadline_steps) == 0:
        raise ValueError("tasks is an empty batch")
    num_steps = int(np.max(tasks.deadline_steps))
    flat_params, flat_tasks, shape, batched = _flatten_batch(params, tasks)
    n = flat_tasks.t0_c.shape[0]
    if n == 0:
        raise ValueError("tasks is an empty batch")
    reference = None
    if with_optimum is None:
        with_optimum = optimum is not None
        if optimum is None:
            try:
                check_requirements(Optimal(), params, tasks, observation)
                with_optimum = True
            except ValueError as err:
                warnings.warn(f"no regret in these results: the regret's reference {err}", stacklevel=2)
    if isinstance(optimum, Evaluation):
        if not with_optimum:
            raise ValueError("optimum= is given but with_optimum=False")
        if np.shape(optimum["episode_return"]) != shape:
            raise ValueError(
                f"optimum= holds results of batch shape {np.shape(optimum['episode_return'])}, "
                f"these params and tasks have {shape}: evaluate the optimum on the same batch"
            )
        best = {name: np.asarray(optimum[name]).reshape(-1) for name in ("episode_return", "heat_wh")}
    elif with_optimum:
        reference = optimum if optimum is not None else (controller if isinstance(controller, Optimal) else Optimal())
        if optimum is not None:
            reference = check_controller(optimum)
        try:
            check_requirements(reference, params, tasks, reference.reads(observation))
        except ValueError as err:
            raise ValueError(
                f"the regret's reference {err}; evaluate with with_optimum=False "
                "(jaxheat evaluate --no-optimum) to score without it"
            ) from None
    plan = memory_plan(
        controller,
        n,
        num_steps,
        trajectory=trajectory,
        with_optimum=reference is not None,
        chunk_size=chunk_size,
        signals=_signals_vary(flat_tasks),
        episode=episode,
    )
    keys = np.asarray(jax.random.key_data(jax.random.split(_typed_key(key), n)))
    runs = 1 if reference is None or reference is controller else 2
    with tqdm(
        total=n * runs,
        unit="episode",
        disable=None if progress is None else not progress,
        desc=f"evaluate {type(controller).__name__}",
        leave=False,
    ) as bar:
        try:
            metrics, traj = _run_flat(
                controller,
                flat_params,
                flat_tasks,
                keys,
                num_steps,
                trajectory,
                batched,
                plan.chunk_size,
                bar,
                block_size,
                (episode, seen),
            )
        except jax.errors.JaxRuntimeError:
            failed = controller.failure()
            if failed is None:
                raise
            raise RuntimeError(
                f"{type(controller).__name__} failed during the rollout: its host code raised "
                f"{type(failed).__name__}: {failed}"
            ) from None
        if reference is not None and reference is not controller:
            best, _ = _run_flat(
                reference,
                flat_params,
                flat_tasks,
                keys,
                num_steps,
                False,
                batched,
                plan.chunk_size,
                bar,
                block_size,
                (episode, reference.reads(observation)),
            )
    if with_optimum:
        if reference is controller:
            best = metrics
        metrics = dict(metrics)
        metrics["optimal_return"] = best["episode_return"]
        metrics["optimal_heat_wh"] = best["heat_wh"]
        metrics["regret"] = best["episode_return"] - metrics["episode_return"]
        metrics["excess_heat_wh"] = metrics["heat_wh"] - best["heat_wh"]
    metrics = {k: np.asarray(v).reshape(shape) for k, v in metrics.items()}
    if traj is not None:
        traj = {k: np.asarray(v).reshape(shape + v.shape[1:]) for k, v in traj.items()}
    return Evaluation(metrics=metrics, trajectory=traj, outside_domain=outside)


def optimal_return(params: HeaterParams, tasks: Task, episode: EpisodeSpec = DEADLINE) -> np.ndarray:
    """True return of the exact optimum's action sequence for every task."""
    return evaluate(Optimal(), params, tasks, with_optimum=False, episode=episode)["episode_return"]

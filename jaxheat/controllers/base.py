"""The one controller interface shared by every controller.

A controller is a pytree (a ``flax.struct`` dataclass) with

* ``act(params, state, key) -> action``: one episode's int32 action (0 off, 1 on) from
  the env state (``jaxheat.observe(params, state)`` gives the observation); pure, so
  the evaluator can ``vmap`` it over a batch and ``lax.scan`` it over time;
* ``prepare(params, num_steps, *, episode, observation) -> controller``: called once per
  evaluation (outside the time loop) for work that depends only on params and the env's
  specs, e.g. the optimum's value table (a controller that plans keeps the
  :class:`jaxheat.episode.specs.EpisodeSpec` it is given; one that reads the observation,
  the :class:`jaxheat.episode.specs.ObservationSpec`).

Every other hook is declared by :class:`ControllerBase`, with its meaning and default; a
controller subclasses it (directly or through :class:`Stateless`) and overrides what it
needs. The evaluator reads these declarations and nothing else:

========================  =======================================================  ==============
hook                      meaning                                                  default
========================  =======================================================  ==============
``stochastic``            ``act`` reads its key (a fresh key per step is derived)  True
``per_params_prepare``    ``prepare`` reads the params' values, so a batch of       True
                          tanks is prepared once per distinct tank
``requires``              capabilities of the params it needs (:data:`REQUIREMENTS`)  ()
``requirement_note``      why it needs one, and what to run instead (for the error)  ""
``prepare_episodes``      per-episode work at the start of a rollout (the optimum   returns self
                          plans each task whose signals vary)
``act_batch``             actions of a whole batch (the mctx planner searches all   vmap of act
                          episodes in one call)
``memory_bytes``          (bytes once per params, bytes per episode) it needs       (0, 0)
                          (``continuing``: on continuing days)
``signal_memory_bytes``   more of both when the tasks carry signals                 (0, 0)
``outside_domain``        why ``params`` lie outside what it was trained on           None
                          (:mod:`jaxheat.policy.domain`), or None
``failure``               the exception its host code raised during a rollout        None
                          (``HostPolicy``), reported instead of XLA's runtime error
``reads``                 the ObservationSpec it observes when the env shows        the env's
                          ``observation`` (the state keeps what it needs: a
                          policy reads the spec it was trained on)
``knows``                 what it knows of the draws, for the tables:               ORACLE
                          ``knows(observation)`` is None (nothing: it reads the
                          sensor), ORACLE (the task's own draws ahead: all an
                          undeclared controller could read), HISTORY or FORECAST
                          (:mod:`jaxheat.episode.information`)
``trained_features``      the feature set a trained policy reads (a scenario        None
                          checks it can show it), None for any other controller
``blockable``             its episodes may run in blocks (:mod:`jaxheat.episode.loop`):      True
                          each episode's actions do not depend on the others'
                          (False: host code, which sees whole steps; the mctx
                          search)
========================  =======================================================  ==============

A pytree with ``act`` and ``prepare`` that does not subclass it is wrapped by
:func:`as_controller`, with every default. Asking a controller for what it cannot do
(:func:`check_requirements`) fails before anything is traced, naming it and what it lacks.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple, Protocol, runtime_checkable

import jax
import jax.numpy as jnp
from flax import struct

from jaxheat.controllers.rules import thermostat_on
from jaxheat.core.params import HeaterParams, validate_params
from jaxheat.core.reward import params_step_cost
from jaxheat.core.tasks import batch_axes, task_conditions
from jaxheat.episode.env import PAPER_OBSERVATION, EnvState
from jaxheat.episode.information import ORACLE, Information, information
from jaxheat.episode.loop import map_blocks, resolve_block_size, rollout
from jaxheat.episode.specs import DEADLINE, EpisodeSpec, ObservationSpec
from jaxheat.episode.wrappers import TallyState, tally, tally_step
from jaxheat.plants.base import plant_for
from jaxheat.plants.physics import heat_needed_c, latest_start_on
from jaxheat.policy.features import cheaper_shortfall, draw_shortfall


class Requirement(NamedTuple):
    """A capability a controller may require: ``test(params, observation)``, what it means (for
    the error), and whether it reads the params alone (a PlanWith's own params may give it)."""

    test: Callable
    meaning: str
    of_params: bool

    def holds_for_params(self, params) -> bool:
        return self.of_params and self.test(params, None)


REQUIREMENTS = {
    "closed_form": Requirement(
        lambda params, observation: "closed_form" in plant_for(params).capabilities_of(params),
        "a plant model with the one-node closed form of jaxheat.plants.physics (the lumped tank, "
        "HeaterParams); this plant is ",
        of_params=True,
    ),
    "draw_forecast": Requirement(
        lambda params, observation: observation.draw_forecast_bins >= 1,
        "a draw forecast in the observation (ObservationSpec.draw_forecast_bins >= 1; "
        "the daily scenario's observation has 12 bins of 30 min)",
        of_params=False,
    ),
}

NOTHING = "present"  # what a controller that knows nothing of the draws is called in the tables


def knowledge_name(mode: Information | None) -> str:
    """The tables' name of what a controller knows (:meth:`ControllerBase.knows`): its mode's, or "present"."""
    return NOTHING if mode is None else mode.name


def knowledge_text(name: str) -> str:
    """What a :func:`knowledge_name` means, in the words the tables and the command line print."""
    return "nothing (the sensor and the clock)" if name == NOTHING else information(name).knowledge


class ControllerBase:
    """The optional hooks of a controller with their defaults (see the module docstring)."""

    stochastic = True
    per_params_prepare = True
    blockable = True
    requires: tuple = ()

    def prepare(
        self,
        params: HeaterParams,
        num_steps: int,
        *,
        episode: EpisodeSpec = DEADLINE,
        observation: ObservationSpec = PAPER_OBSERVATION,
    ):
        return self

    def reads(self, observation: ObservationSpec) -> ObservationSpec:
        return observation

    def prepare_episodes(self, params: HeaterParams, states: EnvState, num_steps: int):
        return self

    def act_batch(self, params: HeaterParams, states: EnvState, keys: jax.Array) -> jax.Array:
        return jax.vmap(self.act, in_axes=(batch_axes(params), 0, 0))(params, states, keys)

    def memory_bytes(self, num_steps: int, continuing: bool = False) -> tuple[int, int]:
        return (0, 0)

    def signal_memory_bytes(self, num_steps: int, draws_only: bool = False) -> tuple[int, int]:
        return (0, 0)

    def outside_domain(self, params: HeaterParams) -> str | None:
        return None

    def action_count(self) -> int | None:
        """How many actions it picks from (0 .. n - 1), where that is fixed (a trained or exported
        policy's output layer), else None: it acts for any plant."""
        return None

    def failure(self) -> BaseException | None:
        return None

    def requirement_note(self, need: str) -> str:
        return ""

    def knows(self, observation: ObservationSpec) -> Information | None:
        return ORACLE

    def trained_features(self) -> str | None:
        return None


@struct.dataclass
class _Adapted(ControllerBase):
    """A controller that only has ``act`` and ``prepare(params, num_steps)``, with every other
    hook's default (the specs it is prepared with are not passed on)."""

    inner: object

    def prepare(self, params, num_steps, *, episode=DEADLINE, observation=PAPER_OBSERVATION):
        return self.replace(inner=self.inner.prepare(params, num_steps))

    def act(self, params, state, key):
        return self.inner.act(params, state, key)


def as_controller(controller) -> ControllerBase:
    """``controller`` itself when it declares its hooks (:class:`ControllerBase`), else wrapped
    with the defaults."""
    return controller if isinstance(controller, ControllerBase) else _Adapted(controller)


def check_requirements(
    controller, params: HeaterParams, tasks=None, observation: ObservationSpec = PAPER_OBSERVATION
) -> None:
    """``ValueError`` naming the controller and the capability it needs that ``params``, the
    ``observation`` it reads, or ``tasks`` (the closed form plans with a constant ambient, so
    no condition signals) lack."""
    adapted = as_controller(controller)
    for need in adapted.requires:
        test, meaning, _ = REQUIREMENTS[need]
        if not test(params, observation):
            if meaning.endswith("this plant is "):
                meaning += type(plant_for(params)).__name__
            raise ValueError(
                f"{type(controller).__name__} cannot run here: it needs {meaning}{adapted.requirement_note(need)}"
            )
        carried = () if tasks is None else task_conditions(tasks)
        if need == "closed_form" and carried:
            raise ValueError(
                f"{type(controller).__name__} cannot run here: its one-node closed form plans with the "
                f"params' constant {', '.join(carried)}, and these tasks carry {', '.join(carried)} "
                f"per step (Task.{carried[0]}); plan with a model of constant conditions "
                f"(PlanWith(controller, params)), or run a controller that reads the sensor"
            )


def batched_act(controller, params: HeaterParams, states: EnvState, keys: jax.Array) -> jax.Array:
    """Actions for a batch of states; params may be shared or batched along the same axis."""
    return as_controller(controller).act_batch(params, states, keys)


def act_one(controller, params: HeaterParams, state: EnvState, key) -> jax.Array:
    """``act`` for a controller that works on batches (``act_batch``): a batch of one."""
    one = jax.tree.map(lambda x: x[None], state)
    return controller.act_batch(params, one, None if key is None else key[None])[0]


def rollout_controller(
    controller,
    params: HeaterParams,
    states: EnvState,
    keys: jax.Array,
    num_steps: int,
    *,
    episode: EpisodeSpec = DEADLINE,
    record=None,
    stop=None,
    count_on_steps: bool = True,
    block_size: int | str | None = "auto",
) -> tuple[TallyState, object]:
    """Roll ``controller`` out from a batch of states with running totals (:func:`jaxheat.rollout`).

    ``keys`` holds one key per episode; a stochastic controller gets ``fold_in(key, t)``
    at step t. A deterministic one (``stochastic = False``) gets the keys unchanged, so no
    per-step key is derived (XLA does not remove unused threefry calls, which would cost
    more than the whole step). ``record`` and ``stop`` are passed to the rollout, whose
    state is a :class:`jaxheat.episode.wrappers.TallyState` (``count_on_steps``: see ``tally_step``),
    stepped as ``episode`` says.
    ``block_size`` (:mod:`jaxheat.episode.loop`): episodes run in blocks, each prepared
    (``prepare_episodes``) and rolled out on its own, unless the controller is not
    ``blockable``; the results are the same bit for bit.
    """
    controller = as_controller(controller)
    block = resolve_block_size(block_size, (states, keys)) if controller.blockable and stop is None else None

    def run(params, batch):
        states, keys = batch
        prepared = controller.prepare_episodes(params, states, num_steps)

        def policy(state, step_keys):
            return prepared.act_batch(params, state.env_state, keys if step_keys is None else step_keys)

        return rollout(
            params,
            tally(states),
            policy,
            num_steps,
            keys if prepared.stochastic else None,
            step_fn=tally_step(episode=episode, count_on_steps=count_on_steps),
            record=record,
            stop=stop,
            block_size=None,
        )

    if block is None:
        return run(params, (states, keys))
    return map_blocks(run, params, (states, keys), block)


@runtime_checkable
class Controller(Protocol):
    """What the evaluator needs of any controller; :class:`ControllerBase` declares the rest."""

    def act(self, params: HeaterParams, state: EnvState, key: jax.Array) -> jax.Array: ...

    def prepare(self, params: HeaterParams, num_steps: int) -> "Controller": ...


class Stateless(ControllerBase):
    """A deterministic controller whose ``prepare`` is a no-op (so it serves a batch of tanks
    as one); it reads no draws ("present") unless it says so."""

    stochastic = False
    per_params_prepare = False

    def knows(self, observation: ObservationSpec) -> Information | None:
        return None


@struct.dataclass
class BangBang(Stateless):
    """The paper's baseline: full power until T >= target, then a thermostat that turns on
    again whenever T drops below target - band (``band_c``; None uses ``params.band_c``).
    Between the two thresholds it keeps the relay state (``state.last_action``).
    """

    band_c: float | None = struct.field(pytree_node=False, default=None)

    def __post_init__(self):
        if self.band_c is not None:  # the one check of a band, as for HeaterParams.band_c
            try:
                validate_params(HeaterParams(band_c=self.band_c))
            except (TypeError, ValueError) as err:
                raise ValueError(f"BangBang.band_c: {err}") from None

    def act(self, params, state, key):
        band = params.band_c if self.band_c is None else self.band_c
        below_target = state.temp_c < state.target_c
        below_band = state.temp_c < state.target_c - band
        hysteresis = jnp.where(below_target, jnp.where(below_band, 1, state.last_action), 0)
        return jnp.where(state.time_step == 0, below_target.astype(jnp.int32), hysteresis).astype(jnp.int32)


@struct.dataclass
class Constant(Stateless):
    """Always the same action (0: always off, 1: always on)."""

    action: int = struct.field(pytree_node=False, default=1)

    def act(self, params, state, key):
        return jnp.full(jnp.shape(state.temp_c), self.action, jnp.int32)


@struct.dataclass
class ActionSequence(Stateless):
    """Open loop: action ``actions[t]`` at step t (0 after the sequence ends)."""

    actions: jax.Array

    @classmethod
    def from_string(cls, bits: str) -> "ActionSequence":
        if not bits or set(bits) - {"0", "1"}:
            raise ValueError(f"actions must be a non-empty string of 0s and 1s, got {bits!r}")
        return cls(actions=jnp.array([int(b) for b in bits], jnp.int32))

    def act(self, params, state, key):
        n = self.actions.shape[-1]
        return jnp.where(state.time_step < n, self.actions[jnp.minimum(state.time_step, n - 1)], 0).astype(jnp.int32)


@struct.dataclass
class LatestStart(Stateless):
    """Model-based "optimal start" heuristic: stay off while full power could still reach
    the target in the steps left after this one; then heat. It switches on only when the
    shortfall from waiting is over half of what this on-step would deliver, so it does
    not overshoot by a whole step. Fast and close to optimal; also the default MCTS rollout.
    """

    requires = ("closed_form",)

    def act(self, params, state, key):
        steps_left = jnp.maximum(state.deadline_steps - state.time_step, 1).astype(jnp.float32)
        return latest_start_on(
            state.temp_c, state.target_c, params.ambient_c, steps_left, params.loss_factor, params.heat_rise_c, jnp
        ).astype(jnp.int32)


@struct.dataclass
class CheapestSteps(Stateless):
    """Price-aware heuristic: heat in the cheapest steps left before the deadline.

    Each step it ranks the steps left (this one included) by their reward cost ``c_u``
    (energy, price and carbon at their weights; ties go to the later step, which loses
    less heat) and switches on when the steps cheaper than this one cannot deliver the
    heat still needed: ``y - sum_{u cheaper} q g^(D-1-u) > half of this step's heat``,
    and only while the step is worth its cost (``c_t < beta * q g^(D-1-t)``). With flat
    costs it is :class:`LatestStart`. It reads the whole signal to the deadline (a perfect
    forecast), as the optimum does.
    """

    requires = ("closed_form",)

    def act(self, params, state, key):
        horizon = state.price.shape[-1]
        if horizon == 1:  # flat: every step costs the same; the later ones are the cheaper
            return LatestStart().act(params, state, key)
        g = 1.0 - params.loss_factor
        t, deadline = state.time_step, state.deadline_steps
        u = jnp.arange(horizon)  # absolute steps: masks, not gathers (this runs in every MCTS rollout step)
        cost = params_step_cost(params, state.price, state.carbon)
        heat = params.heat_rise_c * g ** jnp.maximum(deadline - 1 - u, 0).astype(jnp.float32)
        now = jnp.clip(t, 0, horizon - 1)
        steps_left = jnp.maximum(deadline - t, 1).astype(jnp.float32)
        needed = heat_needed_c(state.temp_c, state.target_c, params.ambient_c, steps_left, params.loss_factor)
        shortfall, _ = cheaper_shortfall(needed, cost, heat, (u > t) & (u < deadline), cost[now], heat[now], jnp)
        worth = cost[now] < params.beta_per_c * heat[now]
        return ((shortfall > 0) & worth & (t < deadline)).astype(jnp.int32)


@struct.dataclass
class Thermostat(Stateless):
    """What homes run today: heat when the tank falls below ``setpoint_c - deadband_c``,
    stop at ``setpoint_c``, and in between keep the relay as it was (hysteresis).

    With ``legionella_boost`` it also raises the setpoint to ``params.legionella_c + 1``
    once the last disinfection is ``boost_lead_s`` from overdue, and holds it until the
    tank has disinfected (``params.legionella_hold_s`` at >= ``legionella_c``).
    """

    setpoint_c: float | None = 60.0  # None: each task's own target_c (a grid of setpoints in one batch)
    deadband_c: float = 5.0
    legionella_boost: bool = struct.field(pytree_node=False, default=False)
    boost_lead_s: float = 86400.0

    def __post_init__(self):
        for name in ("setpoint_c", "deadband_c", "boost_lead_s"):
            value = getattr(self, name)
            if isinstance(value, (int, float)) and not math.isfinite(value):
                raise ValueError(f"Thermostat.{name} must be finite, got {value}")
        if isinstance(self.deadband_c, (int, float)) and self.deadband_c < 0:
            raise ValueError(f"Thermostat.deadband_c must be >= 0, got {self.deadband_c}")

    def act(self, params, state, key):
        chosen = state.target_c if self.setpoint_c is None else jnp.asarray(self.setpoint_c, jnp.float32)
        setpoint = chosen
        if self.legionella_boost:
            due = state.legionella_age_s >= params.legionella_period_s - self.boost_lead_s
            setpoint = jnp.where(due, jnp.maximum(setpoint, params.legionella_c + 1.0), setpoint)
        low = jnp.where(setpoint > chosen, setpoint - 0.5, setpoint - self.deadband_c)
        on = thermostat_on(state.temp_c, low, setpoint, state.last_action != 0)
        return (on & (state.time_step < state.deadline_steps)).astype(jnp.int32)


@struct.dataclass
class JustInTime(Stateless):
    """Draw-aware heuristic for a day with a draw forecast: heat only while the draws of the
    next hours (the observation's ``draw_forecast_bins``) need a hotter tank than now, by
    :func:`jaxheat.policy.features.draw_shortfall` (each bin's draws taken at its start; the task's
    ``target_c`` is the temperature they need, ``margin_c`` more). It plans for what it can
    see, so it needs an observation with draw bins (``ObservationSpec.draw_forecast_bins >=
    1``): the task's own draws under the oracle, else the forecaster's from the past alone
    (:meth:`jaxheat.episode.information.Information.draws_ahead`). ``observation``: the spec
    it reads (None: the env's, given to :meth:`prepare`).
    """

    margin_c: float = 0.5
    observation: ObservationSpec | None = struct.field(pytree_node=False, default=None)
    requires = ("draw_forecast", "closed_form")

    def reads(self, observation):
        return observation if self.observation is None else self.observation

    def knows(self, observation):
        return self.reads(observation).information

    def prepare(self, params, num_steps, *, episode=DEADLINE, observation=PAPER_OBSERVATION):
        return self.replace(observation=self.reads(observation))

    def act(self, params, state, key):
        seen = self.observation
        if seen is None:
            raise ValueError(
                "JustInTime reads the observation's draw bins: prepare it with the env's observation "
                "(jaxheat.evaluation.evaluate does) or give JustInTime(observation=spec)"
            )
        check_requirements(self, params, observation=seen)  # static: also refused under tracing
        short = draw_shortfall(
            state.temp_c,
            state.target_c + self.margin_c,
            seen.information.draws_ahead(seen, state),
            params.mass_kg,
            params.mains_c,
            params.heat_rise_c,
            seen.draw_bin_steps,
            jnp,
        )
        return ((short > 0) & (state.time_step < state.deadline_steps)).astype(jnp.int32)


class Delegating(ControllerBase):
    """A controller acting through ``self.controller`` on the params :meth:`acting_params`
    and the observation :meth:`acting_observation` give it (the evaluator steps the env with
    its own): every hook passes through."""

    def acting_params(self, params: HeaterParams) -> HeaterParams:
        return params

    def acting_observation(self, observation: ObservationSpec) -> ObservationSpec:
        return observation

    @property
    def stochastic(self) -> bool:
        return self.controller.stochastic

    @property
    def blockable(self) -> bool:
        return self.controller.blockable

    @property
    def per_params_prepare(self) -> bool:
        return self.controller.per_params_prepare

    @property
    def requires(self) -> tuple:
        return self.controller.requires

    def memory_bytes(self, num_steps: int, continuing: bool = False):
        return self.controller.memory_bytes(num_steps, continuing)

    def signal_memory_bytes(self, num_steps: int, draws_only: bool = False):
        return self.controller.signal_memory_bytes(num_steps, draws_only)

    def outside_domain(self, params):
        return self.controller.outside_domain(self.acting_params(params))

    def failure(self):
        return self.controller.failure()

    def reads(self, observation):
        return self.controller.reads(self.acting_observation(observation))

    def knows(self, observation):
        return self.controller.knows(self.acting_observation(observation))

    def trained_features(self):
        return self.controller.trained_features()

    def prepare(self, params, num_steps, *, episode=DEADLINE, observation=PAPER_OBSERVATION):
        prepared = self.controller.prepare(
            self.acting_params(params), num_steps, episode=episode, observation=self.acting_observation(observation)
        )
        return self.replace(controller=prepared)

    def prepare_episodes(self, params: HeaterParams, states: EnvState, num_steps: int):
        return self.replace(controller=self.controller.prepare_episodes(self.acting_params(params), states, num_steps))

    def act(self, params, state, key):
        return self.controller.act(self.acting_params(params), state, key)

    def act_batch(self, params, states, keys):
        return self.controller.act_batch(self.acting_params(params), states, keys)


@struct.dataclass
class PlanWith(Delegating):
    """``controller`` acting as if the tank were ``params`` (e.g. identified from a log),
    while the evaluator steps the true tank: how a controller fares on a model that is
    not quite right. ``params`` must be one tank (scalar leaves)."""

    controller: object
    params: HeaterParams

    def __post_init__(self):
        validate_params(self.params)
        if any(jnp.ndim(leaf) for leaf in jax.tree.leaves(self.params)):
            raise ValueError("PlanWith.params must be one tank (scalar fields), not a batch")
        object.__setattr__(self, "controller", as_controller(self.controller))

    per_params_prepare = False  # prepares with its own params, whatever tank it acts on

    def acting_params(self, params):
        return self.params

    @property
    def requires(self) -> tuple:
        """What the inner controller needs and its own planning params do not give."""
        return tuple(need for need in self.controller.requires if not REQUIREMENTS[need].holds_for_params(self.params))


@struct.dataclass
class Informed(Delegating):
    """``controller`` knowing the draws as ``information`` (an information mode,
    :mod:`jaxheat.episode.information`) says, whatever the env's observation shows: ORACLE the
    task's own draws ahead, FORECAST (or HISTORY) the forecaster's from the past. It reads
    the env's observation with that mode, so the state keeps the past for the past-only
    ones. E.g. just-in-time on the oracle beside just-in-time on the forecast, in one table."""

    controller: object
    information: Information = struct.field(pytree_node=False, default=ORACLE)

    def __post_init__(self):
        if not isinstance(self.information, Information):
            raise TypeError(
                f"Informed.information must be an information mode (jaxheat.ORACLE, HISTORY or FORECAST), "
                f"got {self.information!r}"
            )
        object.__setattr__(self, "controller", as_controller(self.controller))

    def acting_observation(self, observation):
        return observation.replace(information=self.information)

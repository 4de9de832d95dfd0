"""Reward shapings for the learner, as registered parts (``PPOConfig.shaping`` names one).

A shaping adds ``gamma * Phi(s') - Phi(s)`` (or, where the episode ends, what keeps the
return's optimum) to each step's reward, for a potential ``Phi`` of the state: the optimal
policy is unchanged (Ng, Harada and Russell 1999), the learner gets a signal at every step.
Each part says what it needs of the scenario (:meth:`Shaping.check`) and shapes one
transition (:meth:`Shaping.shape`); the trainer knows none by name.

* ``none``: the reward as it is;
* ``heat``: ``Phi = -beta |heat still needed|`` (:func:`heat_potential`), the terminal penalty
  if nothing more were heated; deadline tasks;
* ``draws``: ``Phi = -30 L * w_comfort * max(0, shortfall)`` (:func:`draw_potential`), the
  comfort penalty of a typical draw served the just-in-time shortfall too cold; continuing
  days with a draw forecast;
* ``stored``: the same with the shortfall of the heat stored now (no heating counted before
  the draws).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from jaxheat.core.params import HeaterParams
from jaxheat.episode.information import draw_forecast
from jaxheat.episode.specs import EpisodeSpec, ObservationSpec
from jaxheat.plants.physics import heat_needed_c
from jaxheat.policy.features import draw_shortfall

SHORTFALL_LITRES = 30.0  # the draw potential weighs each degC of shortfall as this many litres served that much cold


def heat_potential(params: HeaterParams, state) -> jax.Array:
    """Phi(s) = -beta * |y|: the terminal penalty if nothing more were heated (y, the heat still
    needed at the deadline, is unchanged by an off-step). Shaping with it adds
    ``-beta (|y'| - |y|)`` to each step: what the step did to the final error, at once."""
    steps_left = (state.deadline_steps - state.time_step).astype(jnp.float32)
    y = heat_needed_c(state.temp_c, state.target_c, params.ambient_c, steps_left, params.loss_factor)
    return -params.beta_per_c * jnp.abs(y)


def draw_potential(params: HeaterParams, state, observation: ObservationSpec, recovery: bool = True) -> jax.Array:
    """Phi(s) = -30 L * w_comfort * max(0, shortfall): the comfort penalty of a typical draw
    served the just-in-time shortfall (:func:`jaxheat.policy.features.draw_shortfall`) too cold.
    Heating while the tank lacks heat for the draws ahead then pays at once; shaping with
    ``gamma*Phi(s') - Phi(s)`` keeps the optimal policy. Without ``recovery`` (shaping
    "stored") the shortfall counts no heating before the draws: the heat the tank must hold
    now, so keeping it hot for draws a policy cannot foresee pays before they come (with
    recovery a tank at the comfort minimum looks short of nothing until the draw is near)."""
    rise = params.heat_rise_c if recovery else 0.0 * params.heat_rise_c
    short = draw_shortfall(
        state.temp_c,
        state.target_c,
        draw_forecast(observation, state),
        params.mass_kg,
        params.mains_c,
        rise,
        observation.draw_bin_steps,
        jnp,
    )
    return -SHORTFALL_LITRES * params.w_comfort * jnp.maximum(short, 0.0)


@dataclasses.dataclass(frozen=True)
class Shaping:
    """A reward shaping (module docstring): ``check`` refuses a scenario it does not suit,
    ``shape`` gives a transition's shaped reward. The states are env states; ``params`` the
    episodes' (one per env); ``next_state`` is after any auto-reset, ``reached`` before it."""

    name: str = "none"
    help: str = "the reward as it is"

    def check(self, episode: EpisodeSpec, observation: ObservationSpec, scenario: str) -> None:
        """``ValueError`` naming the scenario when its episodes or observation do not suit."""

    def shape(self, reward, *, gamma, params, state, next_state, reached, done, observation):
        return reward


@dataclasses.dataclass(frozen=True)
class HeatShaping(Shaping):
    name: str = "heat"
    help: str = "Phi = -beta*|heat still needed|: the terminal penalty if nothing more were heated (deadline tasks)"

    def check(self, episode, observation, scenario):
        if episode.continuing:
            raise ValueError(
                f"PPOConfig.shaping 'heat' is for deadline tasks; scenario {scenario!r} is a continuing day: "
                f"use draws or none"
            )

    def shape(self, reward, *, gamma, params, state, next_state, reached, done, observation):
        # Phi(terminal) = 0: the shaped return is the return + beta*|y0|
        return reward + jnp.where(done, 0.0, heat_potential(params, next_state)) - heat_potential(params, state)


@dataclasses.dataclass(frozen=True)
class DrawShaping(Shaping):
    name: str = "draws"
    help: str = "Phi = -30 L * w_comfort * the just-in-time shortfall of the draws ahead (continuing days)"
    recovery: bool = True  # the shortfall counts full power's heating before each draw

    def check(self, episode, observation, scenario):
        if not (episode.continuing and observation.draw_forecast_bins):
            raise ValueError(
                f"PPOConfig.shaping {self.name!r} needs a continuing day with a draw forecast; scenario "
                f"{scenario!r} has none: use heat or none"
            )

    def shape(self, reward, *, gamma, params, state, next_state, reached, done, observation):
        # Phi of the state the step reached (before any reset)
        return (
            reward
            + gamma * draw_potential(params, reached, observation, self.recovery)
            - draw_potential(params, state, observation, self.recovery)
        )


_SHAPINGS: dict[str, Shaping] = {}


def register_shaping(shaping: Shaping) -> Shaping:
    """Add a shaping part (a named :class:`Shaping`); returns it."""
    if not isinstance(shaping, Shaping) or not shaping.name:
        raise TypeError(f"register_shaping takes a named train.shaping.Shaping, got {shaping!r}")
    _SHAPINGS[shaping.name] = shaping
    return shaping


for _shaping in (
    Shaping(),
    HeatShaping(),
    DrawShaping(),
    DrawShaping(
        name="stored",
        help="the draws shaping with the shortfall of the heat stored now (no heating before the draws counted)",
        recovery=False,
    ),
):
    register_shaping(_shaping)


def shaping_names() -> tuple[str, ...]:
    return tuple(_SHAPINGS)


def shaping(name: str) -> Shaping:
    """The registered shaping of that name; ``ValueError`` lists the names."""
    found = _SHAPINGS.get(name) if isinstance(name, str) else None
    if found is None:
        raise ValueError(f"shaping must be one of {', '.join(_SHAPINGS)}, got {name!r}")
    return found

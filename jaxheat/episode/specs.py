"""How an episode runs and what its observation shows: two frozen, hashable specs.

The params (:class:`jaxheat.HeaterParams`, a plant's) hold the physics and the reward's
weights: traced values a sweep can vmap. How an episode ends and what a controller sees are
not values to vmap but the shape of the problem, so they are specs, passed as static
arguments to :func:`jaxheat.reset`, :func:`jaxheat.step`, :func:`jaxheat.observe`,
:func:`jaxheat.evaluation.evaluate` and the Gymnasium constructors. A scenario gives its
specs (``Scenario.episode``, ``Scenario.observation``); a policy file saves the one it reads;
a controller declares the one it reads (``ControllerBase.reads``).

* :class:`EpisodeSpec`: a deadline task (the paper's) or a continuing day;
* :class:`ObservationSpec`: the forecast of prices and carbon, the bins of draws and the
  information mode that fills them (:mod:`jaxheat.episode.information`).

``to_dict``/``from_dict`` are their JSON form (the information mode by name).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from jaxheat.episode.information import ORACLE, Information, information

MAX_FORECAST_STEPS = 10_000
MAX_DRAW_BINS = 1000
MAX_BIN_STEPS = 10_000


@dataclasses.dataclass(frozen=True)
class EpisodeSpec:
    """How an episode runs (``DESIGN.md`` sections 1 and 4).

    * ``continuing=False`` (:data:`DEADLINE`, the paper's): a task takes exactly D actions; the
      D-th transition is terminal and pays ``-beta |target - T[D]|``;
    * ``continuing=True`` (:data:`CONTINUING`): a day without a deadline, truncated (not
      terminated) at its horizon ``deadline_steps``, whose value goes on past it; no deadline
      penalty, but the comfort, cold-litre and legionella terms. Its heater cuts out at
      ``max_temp_c`` (on is ignored at or above it): nothing else bounds a continuing day's
      temperature, where a deadline task's target and penalty do.
    """

    continuing: bool = False

    def __post_init__(self):
        if not isinstance(self.continuing, bool):
            raise TypeError(f"EpisodeSpec.continuing must be True or False, got {self.continuing!r}")

    def may_heat(self, params, temp_c):
        """Whether the element may heat at ``temp_c``: in a continuing episode only below
        ``max_temp_c`` (its cut-out), in a deadline episode always (True). The env's step and the
        optimum's DP both ask this."""
        return temp_c < params.max_temp_c if self.continuing else True

    def to_dict(self) -> dict:
        return {"continuing": self.continuing}

    @classmethod
    def from_dict(cls, data: dict) -> "EpisodeSpec":
        """From JSON: ``{"continuing": true}``; ``ValueError`` names a bad key or value."""
        if not isinstance(data, dict) or set(data) - {"continuing"}:
            raise ValueError(f"an episode spec is a JSON object with the key continuing, got {data!r}")
        value = data.get("continuing", False)
        if value not in (True, False, 0, 1):
            raise ValueError(f"EpisodeSpec.continuing must be true or false, got {value!r}")
        return cls(continuing=bool(value))


DEADLINE = EpisodeSpec()
CONTINUING = EpisodeSpec(continuing=True)


def _count(name: str, value, lo: int, hi: int) -> int:
    """``value`` as an int in ``[lo, hi]`` (a whole float from JSON too), or ``ValueError`` naming the field."""
    number = value if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) else None
    if number is None or not np.isfinite(number) or number != int(number) or not lo <= number <= hi:
        raise ValueError(f"ObservationSpec.{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return int(number)


@dataclasses.dataclass(frozen=True)
class ObservationSpec:
    """What the observation shows besides ``[T, T_target, Ta, D - t]``
    (:func:`jaxheat.observe`):

    * ``draw_forecast_bins = b > 0``: the day's clock ``[sin, cos(time of day), days since the
      last disinfection]``, then what ``information`` tells of the draws
      (:mod:`jaxheat.episode.information`) in bins of ``draw_bin_steps`` steps;
    * ``forecast_steps = k > 0``: ``price[t:t+k]`` and ``carbon[t:t+k]``.

    The default shows the paper's four numbers. The feature set a policy computes from the
    observation is the policy's (:mod:`jaxheat.policy.features`), not the env's.
    """

    forecast_steps: int = 0
    draw_forecast_bins: int = 0
    draw_bin_steps: int = 30
    information: Information = ORACLE

    def __post_init__(self):
        object.__setattr__(self, "forecast_steps", _count("forecast_steps", self.forecast_steps, 0, MAX_FORECAST_STEPS))
        object.__setattr__(
            self, "draw_forecast_bins", _count("draw_forecast_bins", self.draw_forecast_bins, 0, MAX_DRAW_BINS)
        )
        object.__setattr__(self, "draw_bin_steps", _count("draw_bin_steps", self.draw_bin_steps, 1, MAX_BIN_STEPS))
        if not isinstance(self.information, Information):
            raise TypeError(
                f"ObservationSpec.information must be an information mode (jaxheat.ORACLE, HISTORY or FORECAST; "
                f"jaxheat.episode.information.information(name) for a name), got {self.information!r}"
            )

    def replace(self, **changes) -> "ObservationSpec":
        return dataclasses.replace(self, **changes)

    @property
    def width(self) -> int:
        """Columns of the observation."""
        bins = self.draw_forecast_bins
        return 4 + (3 + self.information.width(bins) if bins else 0) + 2 * self.forecast_steps

    def check(self, episode: EpisodeSpec, dt_s=None) -> "ObservationSpec":
        """``ValueError`` when its information cannot be shown on ``episode`` with steps of
        ``dt_s`` seconds (None: not checked)."""
        self.information.check(self, episode, dt_s)
        return self

    def to_dict(self) -> dict:
        return {
            "forecast_steps": self.forecast_steps,
            "draw_forecast_bins": self.draw_forecast_bins,
            "draw_bin_steps": self.draw_bin_steps,
            "information": self.information.name,
        }

    @classmethod
    def from_dict(cls, data: dict) -> "ObservationSpec":
        """From JSON (the information mode by name); ``ValueError`` names a bad key or value."""
        fields = {f.name for f in dataclasses.fields(cls)}
        if not isinstance(data, dict) or set(data) - fields:
            raise ValueError(f"an observation spec is a JSON object with keys {sorted(fields)}, got {data!r}")
        values: dict[str, Any] = dict(data)
        if "information" in values:
            values["information"] = information(values["information"])
        return cls(**values)


def specs_from_legacy(fields: dict) -> tuple[dict, EpisodeSpec, ObservationSpec]:
    """``(physics fields, episode, observation)`` of a params mapping saved before the specs
    (a checkpoint's or a policy file's ``params``, which held ``continuing``,
    ``forecast_steps``, ``draw_forecast_bins``, ``draw_bin_steps`` and ``draw_information``)."""
    fields = dict(fields)
    episode = EpisodeSpec(continuing=bool(fields.pop("continuing", False)))
    observation = {
        name: fields.pop(name) for name in ("forecast_steps", "draw_forecast_bins", "draw_bin_steps") if name in fields
    }
    if "draw_information" in fields:
        observation["information"] = fields.pop("draw_information")
    return fields, episode, ObservationSpec.from_dict(observation)

"""Training configuration: one frozen dataclass, settable from flags or a JSON file.

Every field is checked in one place, :func:`parse_field`, whether it comes from the
constructor, a ``--flag`` (a string) or a ``--config`` file (a JSON value): integers
must be whole numbers, floats finite and in range, booleans one of true/false/1/0/yes/no.
A bad value raises ``ValueError`` naming the field and what it allows.

Every field defaults to "not given" (:data:`NOT_GIVEN`): a value the user gives always
wins, and the rest come from the scenario's recipe (:meth:`jaxheat.scenarios.Scenario.ppo_defaults`,
for its tank set), then from :data:`BASE_DEFAULTS`. A config holds resolved values only,
so two configs compare equal when they train the same run.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from jaxheat import scenarios
from jaxheat.episode.information import information, information_names
from jaxheat.policy.features import feature_set, feature_set_names, features_for_information
from jaxheat.policy.networks import OBS_CENTER, OBS_SCALE
from train.shaping import shaping, shaping_names


@dataclass(frozen=True)
class Spec:
    """What a field holds: ``kind`` (int, float, bool, str or a tuple of int/float), its
    range ``[lo, hi]`` (``open_lo``: lo itself excluded), and a line of help."""

    kind: Any
    help: str
    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False
    length: int | None = None  # tuples: exact length
    choices: tuple | None = None

    def allowed(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        what = {int: "an integer", float: "a finite number", bool: "true or false", str: "a string"}.get(self.kind, "")
        if isinstance(self.kind, tuple):
            item = "integers" if self.kind[0] is int else "finite numbers"
            what = f"{self.length} comma-separated {item}" if self.length else f"a non-empty list of {item}"
        if self.lo is not None and self.hi not in (None, math.inf):
            what += f" in {'(' if self.open_lo else '['}{_num(self.lo)}, {_num(self.hi)}]"
        elif self.lo is not None:
            what += f" {'>' if self.open_lo else '>='} {_num(self.lo)}"
        return what


def _num(x: float) -> str:
    return f"{int(x):,}" if float(x).is_integer() else f"{x:g}"


_TRUE, _FALSE = ("true", "1", "yes"), ("false", "0", "no")
MAX_TIMESTEPS = 10**13  # env steps per seed (years of this machine's time), beyond which nothing is meant
MAX_UPDATES = 2**31 - 1  # the optimiser counts updates in int32

SPECS: dict[str, Spec] = {
    "total_timesteps": Spec(
        int, "env steps per seed; run in whole chunks of updates (the real number is printed)", 1, MAX_TIMESTEPS
    ),
    "num_envs": Spec(int, "parallel envs", 1, 2**20),
    "num_steps": Spec(int, "rollout length per env per update", 1, 10_000),
    "update_epochs": Spec(int, "passes over each batch", 1, 1_000),
    "num_minibatches": Spec(int, "minibatches per epoch (must divide num_envs*num_steps)", 1),
    "learning_rate": Spec(float, "Adam learning rate", 0, 1, open_lo=True),
    "anneal_lr": Spec(bool, "decay the learning rate linearly to 0"),
    "max_grad_norm": Spec(float, "global gradient-norm clip", 0, math.inf, open_lo=True),
    "gamma": Spec(float, "discount (1: the task is finite-horizon and undiscounted)", 0, 1, open_lo=True),
    "gae_lambda": Spec(float, "GAE lambda", 0, 1),
    "clip_eps": Spec(float, "PPO ratio clip", 0, 1, open_lo=True),
    "ent_coef": Spec(float, "entropy bonus weight", 0, math.inf),
    "vf_coef": Spec(float, "value-loss weight", 0, math.inf),
    "reward_scale": Spec(
        float, "reward multiplier for the critic (rewards are ~1e-2 per step)", 0, math.inf, open_lo=True
    ),
    "comfort_scale": Spec(
        float,
        "the learner's reward weighs comfort (w_comfort, w_cold_l) times this, as the causal optimum's "
        "comfort_scale plans; the policy is still scored on the scenario's own reward and metrics",
        0,
        1e4,
        open_lo=True,
    ),
    "hidden": Spec((int,), "hidden layer widths, e.g. 64,64", 1, 65_536),
    "obs_center": Spec(
        (float,), "observation normalisation (obs - center) / scale: center of T, target, Ta, steps left", length=4
    ),
    "obs_scale": Spec((float,), "scale of T, target, Ta, steps left (> 0)", 0, math.inf, open_lo=True, length=4),
    "features": Spec(
        str,
        "network inputs (jaxheat.policy.features); auto: the scenario's (tank with --tanks wide)",
        choices=feature_set_names() + ("auto",),
    ),
    "information": Spec(
        str,
        "what the policy knows of the draws: oracle (the task's own draws ahead: a bound), history "
        "(the past only: the last 24 h and a week ago in half hours) or forecast (a forecaster's "
        "draws ahead from the past alone); it picks the features' variant that reads it; auto: "
        "what the features read",
        choices=("auto",) + information_names(),
    ),
    "scenario": Spec(
        str, "what the run trains on: a registered scenario (`jaxheat scenarios` lists them) or package.module:NAME"
    ),
    "shaping": Spec(
        str,
        "reward shaping for the learner: none, or heat (add Phi(s') - Phi(s) with Phi = -beta*|heat "
        "still needed|, the terminal penalty if nothing more were heated: the same optimal policy, "
        "a signal at every step on long horizons), or draws (continuing days: add gamma*Phi(s') - "
        "Phi(s) with Phi = -30 L * w_comfort * the just-in-time shortfall, degC the tank lacks for the "
        "draws ahead), or stored (the same with the shortfall of the heat stored now, no heating "
        "counted before the draws); auto: the scenario's",
        choices=("auto",) + shaping_names(),
    ),
    "tanks": Spec(
        str,
        "tank of each episode: paper (the one tank of the params) or wide (a tank drawn per env at "
        "every reset from jaxheat.TankDistribution()); the scenario's first by default",
        choices=scenarios.tank_set_names(),
    ),
    "chunk_updates": Spec(int, "updates per jitted chunk (progress, checkpoints)", 1),
    "eval_tasks": Spec(
        int, "validation tasks of the periodic evaluation (and held-out tasks of the final one)", 1, 1_000_000
    ),
    "eval_every_chunks": Spec(int, "evaluate every this many chunks", 1),
    "seed": Spec(int, "random seed", 0, 2**32 - 1),
    "num_seeds": Spec(int, "seeds trained at once (vmapped)", 1, 1_024),
}


def _scalar(name: str, spec: Spec, kind, value):
    bad = ValueError(f"PPOConfig.{name} must be {spec.allowed()}, got {value!r}")
    if kind is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.strip().lower() in _TRUE + _FALSE:
            return value.strip().lower() in _TRUE
        raise bad
    if kind is str:
        if not isinstance(value, str) or (spec.choices and value not in spec.choices):
            raise bad
        return value
    if isinstance(value, bool):  # True is an int to Python, never to a config
        raise bad
    if isinstance(value, str):
        try:
            value = float(value.strip())
        except ValueError:
            raise bad from None
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise bad
    if kind is int:
        if value != int(value):
            raise bad
        value = int(value)
    else:
        value = float(value)
    if spec.lo is not None and (value < spec.lo or (spec.open_lo and value == spec.lo)):
        raise bad
    if spec.hi is not None and value > spec.hi:
        raise bad
    return value


def parse_field(name: str, value):
    """The value of field ``name`` checked and converted (strings are parsed as flags are)."""
    spec = SPECS[name]
    if not isinstance(spec.kind, tuple):
        return _scalar(name, spec, spec.kind, value)
    items = value.split(",") if isinstance(value, str) else value
    if not isinstance(items, (list, tuple)) or not items or (spec.length and len(items) != spec.length):
        raise ValueError(f"PPOConfig.{name} must be {spec.allowed()}, got {value!r}")
    try:
        return tuple(_scalar(name, spec, spec.kind[0], x) for x in items)
    except ValueError:
        raise ValueError(f"PPOConfig.{name} must be {spec.allowed()}, got {value!r}") from None


class _NotGiven:
    """The default of every PPOConfig field: resolved from the scenario's recipe."""

    def __repr__(self) -> str:
        return "NOT_GIVEN"


NOT_GIVEN: Any = _NotGiven()

# The recipe when the scenario sets nothing (the paper's: its README numbers come from it).
BASE_DEFAULTS: dict[str, Any] = dict(
    total_timesteps=5_000_000,
    num_envs=256,
    num_steps=32,
    update_epochs=4,
    num_minibatches=8,
    learning_rate=1e-3,
    anneal_lr=True,
    max_grad_norm=0.5,
    gamma=1.0,
    gae_lambda=0.99,
    clip_eps=0.2,
    ent_coef=0.001,
    vf_coef=0.5,
    reward_scale=10.0,
    comfort_scale=1.0,
    hidden=(64, 64),
    obs_center=OBS_CENTER,
    obs_scale=OBS_SCALE,
    features="auto",
    information="auto",
    scenario="paper",
    shaping="auto",
    tanks=None,
    chunk_updates=20,
    eval_tasks=1000,
    eval_every_chunks=5,
    seed=0,
    num_seeds=1,
)


def scenario_defaults(scenario: str = "paper", tanks: str | None = None) -> dict:
    """Every field's default for a scenario and tank set: its recipe over :data:`BASE_DEFAULTS`."""
    found = scenarios.make(scenario)
    tanks = found.check_tanks(found.tank_sets[0] if tanks is None else tanks)
    return {**BASE_DEFAULTS, **found.ppo_defaults(tanks), "scenario": scenario, "tanks": tanks}


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters (``SPECS`` gives each field's meaning and range).

    Fields left out take the scenario's recipe (module docstring); ``PPOConfig()`` is the
    paper's. ``total_timesteps`` is rounded up to whole chunks of updates: ``env_steps``
    is the number actually run per seed.
    """

    total_timesteps: int = NOT_GIVEN
    num_envs: int = NOT_GIVEN
    num_steps: int = NOT_GIVEN
    update_epochs: int = NOT_GIVEN
    num_minibatches: int = NOT_GIVEN
    learning_rate: float = NOT_GIVEN
    anneal_lr: bool = NOT_GIVEN
    max_grad_norm: float = NOT_GIVEN
    gamma: float = NOT_GIVEN
    gae_lambda: float = NOT_GIVEN
    clip_eps: float = NOT_GIVEN
    ent_coef: float = NOT_GIVEN
    vf_coef: float = NOT_GIVEN
    reward_scale: float = NOT_GIVEN
    comfort_scale: float = NOT_GIVEN
    hidden: tuple[int, ...] = NOT_GIVEN
    obs_center: tuple[float, ...] = NOT_GIVEN
    obs_scale: tuple[float, ...] = NOT_GIVEN
    features: str = NOT_GIVEN
    information: str = NOT_GIVEN
    scenario: str = NOT_GIVEN
    shaping: str = NOT_GIVEN
    tanks: str = NOT_GIVEN
    chunk_updates: int = NOT_GIVEN
    eval_tasks: int = NOT_GIVEN
    eval_every_chunks: int = NOT_GIVEN
    seed: int = NOT_GIVEN
    num_seeds: int = NOT_GIVEN

    def __post_init__(self):
        given = {
            f.name: getattr(self, f.name) for f in dataclasses.fields(self) if getattr(self, f.name) is not NOT_GIVEN
        }
        scenario_name = parse_field("scenario", given.get("scenario", BASE_DEFAULTS["scenario"]))
        try:
            scenario = scenarios.make(scenario_name)
        except ValueError as err:
            raise ValueError(f"PPOConfig.scenario: {err}") from None
        tanks = parse_field("tanks", given["tanks"]) if "tanks" in given else None
        try:
            defaults = scenario_defaults(scenario_name, tanks)
        except ValueError as err:
            raise ValueError(f"PPOConfig.tanks: {err}") from None
        for field in dataclasses.fields(self):
            value = given.get(field.name, defaults[field.name])
            if field.name in ("features", "shaping") and value == "auto":
                value = scenario.ppo_defaults(defaults["tanks"])[field.name]
            object.__setattr__(self, field.name, parse_field(field.name, value))
        self._resolve_information()
        self._check_scenario(scenario)
        if self.batch_size % self.num_minibatches:
            raise ValueError(
                f"PPOConfig.num_minibatches ({self.num_minibatches}) must divide num_envs*num_steps ({self.batch_size})"
            )
        if self.num_updates * self.update_epochs * self.num_minibatches > MAX_UPDATES:
            raise ValueError(
                f"PPOConfig.total_timesteps {self.total_timesteps:,} needs {self.num_updates:,} updates of "
                f"{self.batch_size:,} steps, {self.update_epochs * self.num_minibatches} optimiser steps "
                f"each: more than the {MAX_UPDATES:,} the optimiser counts; use fewer steps or more envs"
            )

    def _resolve_information(self) -> None:
        """``information`` picks the features' variant that reads it (``daily`` under history:
        ``history``), and is then what the features read ("auto" for features that read no draws)."""
        if self.information != "auto":
            try:
                variant = features_for_information(self.features, information(self.information))
            except ValueError as err:
                raise ValueError(f"PPOConfig.information: {err}") from None
            object.__setattr__(self, "features", variant)
        mode = feature_set(self.features).draw_information
        object.__setattr__(self, "information", "auto" if mode is None else mode.name)

    def _check_scenario(self, scenario) -> None:
        """The features, shaping and discount must suit the scenario's observation and episodes."""
        try:
            scenario.check_features(self.features)
        except ValueError as err:
            raise ValueError(f"PPOConfig.{err}") from None
        continuing = scenario.episode.continuing
        shaping(self.shaping).check(scenario.episode, scenario.observation, scenario.name)
        if continuing and self.gamma >= 1.0:
            raise ValueError(
                f"PPOConfig.gamma must be < 1 for scenario {scenario.name!r}: its days are truncated, "
                f"not ended, so the return is bootstrapped (its recipe uses "
                f"{scenario.ppo_defaults().get('gamma', 'a discount')})"
            )

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def num_chunks(self) -> int:
        return -(-self.total_timesteps // (self.batch_size * self.chunk_updates))

    @property
    def num_updates(self) -> int:
        """Updates actually run: whole chunks, so the one-call ``train`` and the chunked loop agree."""
        return self.num_chunks * self.chunk_updates

    @property
    def env_steps(self) -> int:
        """Env steps actually run per seed (``total_timesteps`` rounded up to whole chunks)."""
        return self.num_updates * self.batch_size

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "PPOConfig":
        if not isinstance(d, dict):
            raise ValueError(f"a PPO config is a JSON object of PPOConfig fields, got {type(d).__name__}")
        unknown = set(d) - set(SPECS)
        if unknown:
            raise ValueError(f"unknown config key(s) {sorted(unknown)}; allowed: {sorted(SPECS)}")
        return cls(**d)

    @classmethod
    def from_file(cls, path: str | Path) -> "PPOConfig":
        return cls(**read_config_file(path))

    def differences(self, other: "PPOConfig") -> list[str]:
        """Names of the fields whose values differ."""
        return [f.name for f in dataclasses.fields(self) if getattr(self, f.name) != getattr(other, f.name)]


def read_config_file(path: str | Path) -> dict:
    """The fields a JSON config file sets, each checked; ``ValueError`` names the file and the field."""
    try:
        d = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot read config file {path}: {getattr(err, 'strerror', None) or err}") from None
    if not isinstance(d, dict):
        raise ValueError(f"config file {path} must hold a JSON object of PPOConfig fields, got {type(d).__name__}")
    unknown = set(d) - set(SPECS)
    if unknown:
        raise ValueError(f"config file {path}: unknown key(s) {sorted(unknown)}; allowed: {sorted(SPECS)}")
    try:
        return {name: parse_field(name, value) for name, value in d.items()}
    except ValueError as err:
        raise ValueError(f"config file {path}: {err}") from None

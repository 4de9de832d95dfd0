"""Run an exported policy with NumPy alone (no JAX), e.g. on a small device.

    policy = NumpyPolicy.load("policy.npz")
    action = policy.act([temp_c, target_c, ambient_c, steps_left])   # 0 or 1

A policy trained over many tanks (``jaxheat train --tanks wide``, input features "tank")
takes the tank at act time, as HeaterParams fields (e.g. the ``params`` of the JSON that
``jaxheat identify`` writes):

    tank = json.load(open("tank.json"))["params"]
    action = policy.act([temp_c, target_c, tank["ambient_c"], steps_left], tank=tank)

A policy trained on the past draws alone (``jaxheat train --scenario weeks``, features
"daily-history" or "clock") keeps its own history, as a home's controller would: call ``step``
once per control step, from a Monday midnight, with the sensor and the litres drawn since
the last call, and it returns the relay:

    policy.reset_history()                                  # a Monday, midnight
    relay = policy.step(temp_c, litres_since_last)          # every dt_s

A policy trained on prices (``jaxheat train --scenario tariff``, features "tariff") reads
the observation with its forecast: ``[T, T_target, Ta, D - t, price[t:t+k], carbon[t:t+k]]``
with the k of its export (``policy.forecast_steps``), e.g. from the day-ahead prices.

``export_policy`` (``jaxheat export``) writes the actor's weights as plain arrays, with
the observation normalisation and the tank constants of the input features (and for
"tariff" the forecast length and the cost weights).
"""

from __future__ import annotations

import json
import warnings
import zipfile
from pathlib import Path

import numpy as np

from jaxheat.core.io import atomic_write
from jaxheat.episode.information import HISTORY, HISTORY_BIN_S, HISTORY_DAY_BINS
from jaxheat.episode.specs import ObservationSpec
from jaxheat.policy.domain import FIX, outside_domain
from jaxheat.policy.features import DEFAULT_COSTS, feature_set, policy_inputs, tank_observation
from jaxheat.world.clock import WEEK_BINS

FORMAT = "jaxheat-policy/3"
OLD_FORMATS = ("jaxheat-policy/2", "jaxheat-policy/1")  # 2: no spec; 1: raw-observation policies, before the features
OLD_FORMAT = OLD_FORMATS[-1]
SPEC_VERSION = 3


def policy_spec(policy) -> dict:
    """The spec an export carries (its ``spec`` entry, JSON), format 3:

    * ``feature_spec``: the feature set, its inputs' order and width, their normalisation
      (``obs_center``, ``obs_scale``) and what they need from the task (``forecast_steps``
      of ``forecast_field``) and from the training tank (``loss_factor``, ``heat_rise_c``,
      ``costs``);
    * ``information``: what the policy reads of the future (:class:`jaxheat.policy.features.FeatureSet`);
    * ``observation``: the :class:`jaxheat.episode.specs.ObservationSpec` it reads (its JSON form);
    * ``history``: what a stateful policy keeps between steps (None: it keeps nothing);
    * ``domain``: what it was trained on: the ``scenario``, the tank set (``tanks``), the
      training tank's fields (``params``) and, for a tank per episode, the tanks' range
      (``tank_range``: field -> [low, high]); :mod:`jaxheat.policy.domain` checks a tank against it.

    Later versions add fields; readers ignore the ones they do not know.
    """
    features = feature_set(policy.features)
    trained = policy.trained_params
    return {
        "spec_version": SPEC_VERSION,
        "feature_spec": {
            "name": features.name,
            "observation": features.describe(policy.forecast_steps),
            "observation_width": features.sensor_width(policy.forecast_steps),
            "inputs": features.num_inputs(policy.forecast_steps),
            "obs_center": [float(x) for x in policy.obs_center],
            "obs_scale": [float(x) for x in policy.obs_scale],
            "forecast_field": features.forecast_field,
            "forecast_steps": int(policy.forecast_steps),
            "training_tank": features.training_tank,
            "episode_tank": features.episode_tank,
            "tank_constants": list(features.constant_names) if features.episode_tank else [],
            "loss_factor": float(policy.loss_factor),
            "heat_rise_c": float(policy.heat_rise_c),
            "costs": [float(c) for c in policy.costs],
        },
        "information": features.information,
        "observation": policy.reads(None).to_dict(),
        "history": history_spec(policy),
        "domain": policy.domain
        or {"scenario": policy.scenario, "tanks": policy.tanks, "params": dict(trained) if trained else None},
    }


def history_spec(policy) -> dict | None:
    """What a policy on the past draws keeps between steps (None for the others): the step
    ``dt_s``, the half hour's ``bin_steps``, a week of half hours, the prior it starts from
    (``prior_l``, the generator's mean day) and the legionella hold it tracks, with the
    comfort minimum and the room the observation shows by default (the training tank's)."""
    if feature_set(policy.features).draw_information is not HISTORY:
        return None
    from jaxheat.world.forecast import generator_prior

    trained = dict(policy.trained_params or ())
    needed = ("dt_s", "legionella_c", "legionella_hold_s", "t_min_c", "ambient_c")
    if any(name not in trained for name in needed):
        raise ValueError(
            f"a {policy.features!r} policy exports its history with its training params "
            f"({', '.join(needed)}); this one has none: train it with jaxheat train"
        )
    return {
        "dt_s": trained["dt_s"],
        "bin_steps": int(round(HISTORY_BIN_S / trained["dt_s"])),
        "week_bins": WEEK_BINS,
        "past_bins": HISTORY_DAY_BINS,
        "prior_l": [float(x) for x in generator_prior()],
        **{name: trained[name] for name in needed[1:]},
    }


def export_policy(policy, path) -> Path:
    """Write a PPOPolicy's actor, its input normalisation and feature constants to ``path`` (.npz)."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"export path must end in .npz, got {path}")
    actor = policy.network["params"]["actor"]
    layers = sorted(actor, key=lambda name: int(name.split("_")[-1]))
    arrays = {
        "format": np.array(FORMAT),
        "spec": np.array(json.dumps(policy_spec(policy))),
        "obs_center": np.asarray(policy.obs_center, np.float32),
        "obs_scale": np.asarray(policy.obs_scale, np.float32),
        "features": np.array(policy.features),
        "loss_factor": np.array(policy.loss_factor, np.float64),
        "heat_rise_c": np.array(policy.heat_rise_c, np.float64),
    }
    if feature_set(policy.features).forecast_field is not None:
        arrays.update(
            forecast_steps=np.array(int(policy.forecast_steps), np.int64), costs=np.asarray(policy.costs, np.float64)
        )
    for i, name in enumerate(layers):
        arrays[f"kernel_{i}"] = np.asarray(actor[name]["kernel"], np.float32)
        arrays[f"bias_{i}"] = np.asarray(actor[name]["bias"], np.float32)
    return atomic_write(path, lambda fh: np.savez(fh, **arrays))


class NumpyPolicy:
    """The greedy actor as a NumPy MLP: tanh hidden layers, argmax of the logits.

    The constructor checks what it is given (shapes that chain from the input width of
    the feature set to 2 logits, or 3 for a heat pump's device modes, finite weights, a positive scale), so a damaged export
    fails at load time with the array it concerns, not at the first action.
    """

    def __init__(
        self,
        kernels: list[np.ndarray],
        biases: list[np.ndarray],
        obs_center,
        obs_scale,
        features: str = "raw",
        loss_factor: float | None = None,
        heat_rise_c: float | None = None,
        forecast_steps: int = 0,
        costs=DEFAULT_COSTS,
    ):
        self.feature_set = feature_set(str(features))
        self.features = self.feature_set.name
        if self.feature_set.training_tank and (loss_factor is None or heat_rise_c is None):
            raise ValueError(f"features={self.features!r} needs the training tank's loss_factor and heat_rise_c")
        forecast = self.feature_set.forecast_field is not None
        self.forecast_steps = int(forecast_steps) if forecast else 0
        if forecast and self.forecast_steps < 1:
            raise ValueError(f"features {self.features!r} need forecast_steps >= 1, got {forecast_steps}")
        costs = _finite("costs", costs, 1)
        if costs.shape not in ((4,), (5,)):  # five: a tariff policy's since 0.2.0 (features.cost_terms)
            raise ValueError(f"costs must hold 4 or 5 numbers, got shape {costs.shape}")
        self.costs = tuple(float(c) for c in costs)
        self.kernels = [_finite(f"kernel_{i}", k, 2) for i, k in enumerate(kernels)]
        self.biases = [_finite(f"bias_{i}", b, 1) for i, b in enumerate(biases)]
        if not self.kernels or len(self.kernels) != len(self.biases):
            raise ValueError(
                f"a policy needs as many biases as kernels (at least one), got {len(self.kernels)} "
                f"kernels and {len(self.biases)} biases"
            )
        width = self.feature_set.num_inputs(self.forecast_steps)
        for i, (kernel, bias) in enumerate(zip(self.kernels, self.biases)):
            if kernel.shape[0] != width or bias.shape != (kernel.shape[1],):
                raise ValueError(
                    f"kernel_{i} of shape {kernel.shape} and bias_{i} of shape {bias.shape} do not "
                    f"follow a layer of width {width} (expected ({width}, k) and (k,))"
                )
            width = kernel.shape[1]
        if width not in (2, 3):
            raise ValueError(
                f"the last layer must give 2 logits (off, on) or 3 (off, heat pump, element: "
                f"HeatPumpModeParams), got {width}"
            )
        self.num_actions = width
        self.obs_center = _finite("obs_center", obs_center, 1, (4,))
        self.obs_scale = _finite("obs_scale", obs_scale, 1, (4,))
        if np.any(self.obs_scale <= 0):
            raise ValueError(f"obs_scale must be > 0, got {self.obs_scale}")
        self.loss_factor = 0.0 if loss_factor is None else float(_finite("loss_factor", loss_factor, 0))
        self.heat_rise_c = 1.0 if heat_rise_c is None else float(_finite("heat_rise_c", heat_rise_c, 0))
        if not 0 <= self.loss_factor < 1 or self.heat_rise_c <= 0:
            raise ValueError(
                f"loss_factor must be in [0, 1) and heat_rise_c > 0, got {self.loss_factor}, {self.heat_rise_c}"
            )

    @classmethod
    def load(cls, path, *, allow_outside_domain: bool = False) -> "NumpyPolicy":
        """Read an export of ``jaxheat export``; ``ValueError`` says what is wrong with the file.

        ``act(obs, tank=...)`` then refuses a tank outside the policy's training domain
        (:mod:`jaxheat.policy.domain`), unless ``allow_outside_domain`` (it warns once per tank)."""
        try:
            with open(path, "rb") as fh:
                magic = fh.read(4)
        except OSError as err:
            raise ValueError(
                f"cannot read policy {path}: {err.strerror or err} (expected the .npz of `jaxheat export`)"
            ) from None
        if magic != b"PK\x03\x04":
            raise ValueError(
                f"{path} is not a policy export (an .npz file): a training checkpoint is exported with "
                f"`jaxheat export --checkpoint RUN --out policy.npz`"
            )
        policy = cls._load(path)
        policy.allow_outside_domain = bool(allow_outside_domain)
        return policy

    @classmethod
    def _load(cls, path) -> "NumpyPolicy":
        try:
            with np.load(path, allow_pickle=False) as data:
                fmt = str(data["format"]) if "format" in data.files else ""
                if fmt not in (FORMAT, *OLD_FORMATS):
                    raise ValueError(f"{path} is not a jaxheat policy export (format {FORMAT})")
                first = fmt == OLD_FORMATS[-1]
                n = sum(1 for k in data.files if k.startswith("kernel_"))
                required = ["obs_center", "obs_scale", *(f"{a}_{i}" for i in range(n) for a in ("kernel", "bias"))]
                required += [] if first else ["features", "loss_factor", "heat_rise_c"]
                missing = [name for name in required if name not in data.files]
                if missing:
                    raise KeyError(", ".join(repr(name) for name in missing))
                extra = (
                    dict(features="raw")
                    if first
                    else dict(
                        features=str(data["features"]), loss_factor=data["loss_factor"], heat_rise_c=data["heat_rise_c"]
                    )
                )
                spec = _read_spec(data["spec"]) if "spec" in data.files else None
                if feature_set(extra["features"]).forecast_field is not None:
                    for name in ("forecast_steps", "costs"):
                        if name not in data.files:
                            raise KeyError(repr(name))
                    extra.update(forecast_steps=int(data["forecast_steps"]), costs=data["costs"])
                policy = cls(
                    [data[f"kernel_{i}"] for i in range(n)],
                    [data[f"bias_{i}"] for i in range(n)],
                    data["obs_center"],
                    data["obs_scale"],
                    **extra,
                )
                policy.spec = spec
                return policy
        except ValueError as err:
            if str(err).startswith(str(path)):
                raise
            raise ValueError(f"policy {path}: {err}") from None
        except KeyError as err:
            raise ValueError(
                f"policy {path} lacks the array {err.args[0]}; export it again with `jaxheat export`"
            ) from None
        except (OSError, EOFError, zipfile.BadZipFile) as err:
            raise ValueError(
                f"cannot read policy {path}: {getattr(err, 'strerror', None) or err} "
                f"(expected the .npz of `jaxheat export`)"
            ) from None

    spec: dict | None = None  # format 3: the export's spec (policy_spec); None for older files
    _history: dict | None = None  # what step() keeps (reset_history starts it)
    allow_outside_domain: bool = False

    @property
    def observation(self) -> ObservationSpec:
        """The observation it reads: its export's (``spec["observation"]``), or for an export
        from before the specs the one its feature set reads with its forecast and constants."""
        saved = (self.spec or {}).get("observation")
        if saved is not None:
            return ObservationSpec.from_dict(saved)
        return self.feature_set.legacy_observation(self.forecast_steps, self.costs)

    _checked_tanks: dict | None = None  # tank -> why it is outside the domain (or None), per distinct tank

    def outside_domain(self, tank) -> str | None:
        """Why ``tank`` (HeaterParams fields; missing ones are the training tank's) lies
        outside the policy's training domain (:func:`jaxheat.policy.domain.outside_domain`), or None."""
        trained = (self.domain or {}).get("params") or {}
        fields = {**trained, **dict(tank)} if isinstance(tank, dict) else tank
        return outside_domain(self.domain, fields)

    def check_tank(self, tank) -> None:
        """``ValueError`` with the reason and the fix when ``tank`` is outside the domain (a
        warning instead with ``allow_outside_domain``); each distinct tank is checked once."""
        key = (
            tuple(sorted((k, np.asarray(v, np.float64).tobytes()) for k, v in dict(tank).items()))
            if isinstance(tank, dict)
            else id(tank)
        )
        if self._checked_tanks is None:
            self._checked_tanks = {}
        if key in self._checked_tanks:
            return
        reason = self.outside_domain(tank)
        if reason is not None and not self.allow_outside_domain:
            raise ValueError(f"this policy would act outside its training domain: {reason}; {FIX}")
        if reason is not None:
            warnings.warn(f"this policy acts outside its training domain: {reason}", stacklevel=3)
        self._checked_tanks[key] = reason

    @property
    def information(self) -> str:
        """What the policy reads of the future ("present", "forecast" or "oracle")."""
        return self.feature_set.information

    @property
    def domain(self) -> dict | None:
        """The scenario, tank set and tank it was trained on (None for exports before format 3)."""
        return None if self.spec is None else self.spec.get("domain")

    def logits(self, obs, tank=None) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        width = self.feature_set.sensor_width(self.forecast_steps)
        if obs.shape[-1:] != (width,):
            raise ValueError(
                f"an observation is {self.feature_set.describe(self.forecast_steps)} (last axis {width}), "
                f"got shape {obs.shape}"
            )
        if not np.all(np.isfinite(obs)):
            raise ValueError(f"observations must be finite (a sensor fault?), got {obs[~np.isfinite(obs).all(-1)][:3]}")
        if self.feature_set.episode_tank:
            constants = self._tank(tank)
            self.check_tank(tank)
            obs = tank_observation(obs, constants)
        elif tank is not None:
            raise ValueError(f"this policy was trained on one tank (features {self.features!r}); it takes no tank=")
        x = policy_inputs(
            obs,
            features=self.features,
            obs_center=self.obs_center,
            obs_scale=self.obs_scale,
            loss_factor=self.loss_factor,
            heat_rise_c=self.heat_rise_c,
            forecast_steps=self.forecast_steps,
            costs=self.costs,
        )
        for kernel, bias in zip(self.kernels[:-1], self.biases[:-1]):
            x = np.tanh(x @ kernel + bias)
        return x @ self.kernels[-1] + self.biases[-1]

    # ------------------------------------------------------------------------------
    # A policy on the past draws: its own history (spec["history"]), as jaxheat.episode.env keeps it.
    # ------------------------------------------------------------------------------

    def reset_history(self, age_s: float = 0.0) -> None:
        """Start the history at a Monday midnight, from the prior (the generator's mean day in
        every half hour of the week before), ``age_s`` since the tank last disinfected."""
        spec = self._history_spec()
        f32 = np.float32
        self._history = {
            "t": 0,
            "binned_l": np.tile(np.asarray(spec["prior_l"], f32), 7),
            "bin_l": f32(0.0),
            "hot_s": f32(0.0),
            "age_s": f32(age_s),
        }

    def _history_spec(self) -> dict:
        spec = (self.spec or {}).get("history")
        if spec is None:
            raise ValueError(
                f"step() keeps the history of a policy on the past draws (features 'daily-history', 'clock' "
                f"or 'home': jaxheat train --scenario weeks or home); this one (features {self.features!r}) reads "
                f"{self.feature_set.describe(self.forecast_steps)}: call act(obs)"
            )
        return spec

    def step(
        self,
        temp_c: float,
        litres_since_last: float = 0.0,
        *,
        ambient_c: float | None = None,
        t_min_c: float | None = None,
        price_ahead=None,
        carbon_ahead=None,
        tank=None,
    ) -> int:
        """The relay (0 or 1) for now, after the last step drew ``litres_since_last`` litres
        and left the tank at ``temp_c`` (the sensor). Updates the history first: the litres
        join the half hour under way, a half hour that ended goes into the week's record,
        and the legionella hold follows ``temp_c``. ``ambient_c`` and ``t_min_c`` default
        to the training tank's. The first call (after :meth:`reset_history`) takes no litres.

        A policy that reads prices (features ``home``) takes ``price_ahead``: the price per
        kWh of each of the next ``forecast_steps`` steps from now (``carbon_ahead`` the same
        in g/kWh, default 0), and one that serves any tank its ``tank`` (HeaterParams fields,
        such as the ``params`` of ``jaxheat identify``)."""
        spec = self._history_spec()
        signals = self._signals_ahead(price_ahead, carbon_ahead)  # checked before the history moves on
        if self.feature_set.episode_tank:
            self._tank(tank)
        if self._history is None:
            self.reset_history()
        h, f32 = self._history, np.float32
        for name, value in (("temp_c", temp_c), ("litres_since_last", litres_since_last)):
            if not np.isfinite(value):
                raise ValueError(f"{name} must be finite (a sensor fault?), got {value!r}")
        if litres_since_last < 0:
            raise ValueError(f"litres_since_last must be >= 0, got {litres_since_last!r}")
        temp, dt, bin_steps = f32(temp_c), f32(spec["dt_s"]), int(spec["bin_steps"])
        if h["t"] > 0:  # what the last step did: its litres, and the legionella hold at the temperature it left
            h["bin_l"] = f32(h["bin_l"] + f32(litres_since_last))
            if h["t"] % bin_steps == 0:
                h["binned_l"][(h["t"] // bin_steps - 1) % spec["week_bins"]] = h["bin_l"]
                h["bin_l"] = f32(0.0)
            h["hot_s"] = f32(h["hot_s"] + dt) if temp >= f32(spec["legionella_c"]) else f32(0.0)
            h["age_s"] = f32(0.0) if h["hot_s"] >= f32(spec["legionella_hold_s"]) else f32(h["age_s"] + dt)
        elif litres_since_last:
            raise ValueError("the first step after reset_history() has no litres since the last one; give 0")
        obs = self.history_observation(
            temp, spec["t_min_c"] if t_min_c is None else t_min_c, spec["ambient_c"] if ambient_c is None else ambient_c
        )
        h["t"] += 1
        if signals is not None:
            obs = np.concatenate([obs, signals])
        return self.act(obs, tank)

    def _signals_ahead(self, price_ahead, carbon_ahead):
        """``[price, carbon]`` ahead for a policy that reads them (None for one that does not)."""
        k = int(self.forecast_steps)
        if self.feature_set.forecast_field != "forecast_steps":
            if price_ahead is not None or carbon_ahead is not None:
                raise ValueError(
                    f"this policy (features {self.features!r}) reads no prices; call step() without price_ahead"
                )
            return None
        if price_ahead is None:
            raise ValueError(
                f"this policy (features {self.features!r}) reads the prices of the next {k} steps: "
                f"give step(..., price_ahead=[{k} prices per kWh])"
            )
        out = []
        for name, values in (
            ("price_ahead", price_ahead),
            ("carbon_ahead", np.zeros(k) if carbon_ahead is None else carbon_ahead),
        ):
            values = np.asarray(values, np.float32)
            if values.shape != (k,) or not np.all(np.isfinite(values)):
                raise ValueError(f"{name} must be {k} finite values (one per step from now), got shape {values.shape}")
            out.append(values)
        return np.concatenate(out)

    def history_observation(self, temp_c, t_min_c, ambient_c) -> np.ndarray:
        """The observation :func:`jaxheat.episode.env.observe` shows under the history information
        at the history's step (the steps left: 0, which the inputs do not read)."""
        spec, h = self._history_spec(), self._history
        f32, t, bin_steps, week_bins = np.float32, h["t"], int(spec["bin_steps"]), int(spec["week_bins"])
        day_s, week_s = f32(86400.0), f32(7 * 86400.0)
        elapsed = f32(t) * f32(spec["dt_s"])
        phase = f32(2.0 * np.pi / 86400.0) * np.mod(elapsed, day_s)
        week = f32(2.0 * np.pi / (7 * 86400.0)) * np.mod(elapsed, week_s)
        now = t // bin_steps
        past = h["binned_l"][(now - spec["past_bins"] + np.arange(spec["past_bins"])) % week_bins]
        week_ago = h["binned_l"][
            (now - week_bins + np.arange(self.feature_set.week_ago_bins(self.forecast_steps))) % week_bins
        ]
        head = [
            temp_c,
            t_min_c,
            ambient_c,
            0.0,
            np.sin(phase),
            np.cos(phase),
            h["age_s"] / day_s,
            np.sin(week),
            np.cos(week),
            h["bin_l"],
        ]
        return np.concatenate([np.asarray(head, f32), past, week_ago]).astype(f32)

    def _tank(self, tank) -> tuple:
        if tank is None:
            raise ValueError(
                f"this policy serves any tank (features {self.features!r}): give the tank, act(obs, "
                f"tank=params), with params a dict of HeaterParams fields such as the 'params' of "
                f"`jaxheat identify`"
            )
        try:
            constants = self.feature_set.episode_constants(tank)
        except KeyError as err:
            raise ValueError(f"tank lacks the HeaterParams field {err.args[0]!r}") from None
        except (TypeError, AttributeError, ZeroDivisionError) as err:
            raise ValueError(f"tank must map HeaterParams fields to numbers ({err})") from None
        values = dict(zip(self.feature_set.constant_names, (np.asarray(c, np.float64) for c in constants)))
        bad = [
            name
            for name, ok in (
                ("heat_rise_c", lambda v: v > 0),
                ("step_cost_c", lambda v: v >= 0),
                ("loss_factor", lambda v: (v >= 0) & (v < 1)),
                ("mass_kg", lambda v: v > 0),
            )
            if name in values and not np.all(np.isfinite(values[name]) & ok(values[name]))
        ]
        if bad:
            raise ValueError(
                f"tank gives {values}: needs a loss_factor in [0, 1), heat_rise_c > 0, step_cost_c >= 0 "
                f"and mass_kg > 0 (of what it gives: {', '.join(bad)})"
            )
        return constants

    def act(self, obs, tank=None) -> np.ndarray | int:
        """Action(s) for one observation [T, T_target, Ta, D - t] or a batch of them; ``tank``
        (HeaterParams fields) for a policy that serves any tank."""
        actions = np.argmax(self.logits(obs, tank), axis=-1)
        return int(actions) if np.ndim(actions) == 0 else actions.astype(np.int64)


def _read_spec(value) -> dict:
    try:
        spec = json.loads(str(value))
    except json.JSONDecodeError as err:
        raise ValueError(f"its spec is not JSON ({err})") from None
    if not isinstance(spec, dict) or not isinstance(spec.get("spec_version"), int):
        raise ValueError("its spec has no spec_version")
    return spec


def _finite(name: str, value, ndim: int, shape: tuple | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value, np.float64 if ndim == 0 else np.float32)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {type(value).__name__}") from None
    if arr.ndim != ndim or (shape is not None and arr.shape != shape):
        raise ValueError(
            f"{name} must have {'shape ' + str(shape) if shape else str(ndim) + ' dimensions'}, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got non-finite values")
    return arr

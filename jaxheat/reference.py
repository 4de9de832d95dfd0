"""Plain NumPy reference environment (float64), written from DESIGN.md sections 1 and 4 alone.

It imports nothing from the JAX core on purpose: parity tests compare the two.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

DEFAULTS = dict(
    mass_kg=50.0,
    cp_j_per_kg_k=4184.0,
    h_w_per_m2_k=50.0,
    area_m2=1.5,
    dt_s=120.0,
    eta=0.95,
    power_on_w=6000.0,
    ambient_c=20.0,
    alpha_per_j=1.86e-8,
    beta_per_c=0.03,
    band_c=1.0,
    w_energy=1.0,
    w_cost=0.0,
    w_carbon=0.0,
)


class ReferenceHeaterEnv(gym.Env):
    """One lumped tank, actions {0: off, 1: on}; observation [T, T_target, Ta, D - t],
    followed by ``price[t:t+k]`` and ``carbon[t:t+k]`` when ``forecast_steps = k > 0``
    (the last value repeated past the signal's end).

    Give ``t0_c``, ``target_c`` and ``deadline_steps`` for a fixed task; any left out is
    drawn uniformly from its ``*_range`` at every reset. ``price`` (per kWh) and ``carbon``
    (gCO2 per kWh) are per-step sequences (default: 0 at every step); ``reset(options=
    {"price": ..., "carbon": ...})`` sets them for one episode.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        t0_c: float | None = None,
        target_c: float | None = None,
        deadline_steps: int | None = None,
        t0_range_c=(10.0, 30.0),
        target_range_c=(40.0, 80.0),
        deadline_range=(30, 90),
        price=None,
        carbon=None,
        forecast_steps: int = 0,
        **physics,
    ):
        unknown = set(physics) - set(DEFAULTS)
        if unknown:
            raise TypeError(f"unknown parameter(s): {sorted(unknown)}")
        self.p = self._checked({**DEFAULTS, **{k: float(v) for k, v in physics.items()}})
        p = self.p
        self.cooling = p["h_w_per_m2_k"] * p["area_m2"] * p["dt_s"] / (p["mass_kg"] * p["cp_j_per_kg_k"])
        self.fixed = (t0_c, target_c, deadline_steps)
        if int(forecast_steps) != forecast_steps or forecast_steps < 0:
            raise ValueError(f"forecast_steps must be an integer >= 0, got {forecast_steps}")
        self.forecast_steps = int(forecast_steps)
        self.signals = {"price": self._signal("price", price), "carbon": self._signal("carbon", carbon)}
        self.ranges = (tuple(t0_range_c), tuple(target_range_c), tuple(int(d) for d in deadline_range))
        if deadline_steps is not None and (int(deadline_steps) != deadline_steps or deadline_steps < 1):
            raise ValueError(f"deadline_steps must be an integer >= 1, got {deadline_steps}")

        t0_hi = t0_c if t0_c is not None else self.ranges[0][1]
        t0_lo = t0_c if t0_c is not None else self.ranges[0][0]
        tg = (target_c, target_c) if target_c is not None else self.ranges[1]
        d_hi = deadline_steps if deadline_steps is not None else self.ranges[2][1]
        rise = p["eta"] * p["power_on_w"] * p["dt_s"] / (p["mass_kg"] * p["cp_j_per_kg_k"])
        temp_lo = min(t0_lo, p["ambient_c"]) - 1.0
        temp_hi = max(t0_hi, p["ambient_c"]) + d_hi * rise + 1.0
        low = np.array([temp_lo, tg[0], p["ambient_c"], 0.0], np.float32)
        high = np.array([temp_hi, tg[1], p["ambient_c"], float(d_hi)], np.float32)
        k = self.forecast_steps
        low = np.concatenate([low, np.full(2 * k, -np.inf, np.float32)])
        high = np.concatenate([high, np.full(2 * k, np.inf, np.float32)])
        self.observation_space = spaces.Box(low, np.where(high > low, high, low + 1.0), dtype=np.float32)
        self.action_space = spaces.Discrete(2)
        self.temp = self.target = None
        self.deadline = self.t = 0

    @staticmethod
    def _checked(p: dict) -> dict:
        for k, v in p.items():
            if not math.isfinite(v):
                raise ValueError(f"{k} must be finite, got {v}")
        for k in ("mass_kg", "cp_j_per_kg_k", "dt_s", "power_on_w"):
            if p[k] <= 0:
                raise ValueError(f"{k} must be > 0, got {p[k]}")
        if not 0 < p["eta"] <= 1:
            raise ValueError(f"eta must be in (0, 1], got {p['eta']}")
        cooling = p["h_w_per_m2_k"] * p["area_m2"] * p["dt_s"] / (p["mass_kg"] * p["cp_j_per_kg_k"])
        if cooling >= 1:
            raise ValueError(f"loss factor hA*dt/(m*cp) must be < 1 for explicit Euler, got {cooling}")
        return p

    @staticmethod
    def _signal(name, values) -> np.ndarray:
        values = np.zeros(1) if values is None else np.atleast_1d(np.asarray(values, np.float64))
        if values.ndim != 1 or values.size == 0 or not np.all(np.isfinite(values)):
            raise ValueError(f"{name} must be a finite 1-D sequence over the steps")
        return values

    def _at(self, name: str, t: int) -> float:
        values = self.signals[name]
        return float(values[min(t, len(values) - 1)])

    def _obs(self) -> np.ndarray:
        base = [self.temp, self.target, self.p["ambient_c"], self.deadline - self.t]
        ahead = range(self.t, self.t + self.forecast_steps)
        forecast = [self._at("price", t) for t in ahead] + [self._at("carbon", t) for t in ahead]
        return np.array(base + forecast, np.float32)

    def reset(self, *, seed=None, options=None):
        """``options={"tank": {field: value}}`` sets the tank of this episode (any fields of
        DEFAULTS; the others keep the env's values), as the JAX env's per-episode params."""
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"tank", "price", "carbon"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; allowed: ['tank', 'price', 'carbon']")
        for name in ("price", "carbon"):
            if name in options:
                self.signals[name] = self._signal(name, options[name])
        if "tank" in options:
            bad = set(options["tank"]) - set(DEFAULTS)
            if bad:
                raise TypeError(f"unknown parameter(s): {sorted(bad)}")
            self.p = self._checked({**self.p, **{k: float(v) for k, v in options["tank"].items()}})
            p = self.p
            self.cooling = p["h_w_per_m2_k"] * p["area_m2"] * p["dt_s"] / (p["mass_kg"] * p["cp_j_per_kg_k"])
        t0, target, deadline = self.fixed
        r = self.np_random
        self.temp = float(t0) if t0 is not None else float(r.uniform(*self.ranges[0]))
        self.target = float(target) if target is not None else float(r.uniform(*self.ranges[1]))
        self.deadline = int(deadline) if deadline is not None else int(r.integers(self.ranges[2][0], self.ranges[2][1] + 1))
        for name, values in self.signals.items():
            if len(values) > 1 and len(values) < self.deadline:
                raise ValueError(f"{name} has {len(values)} steps, fewer than the deadline {self.deadline}")
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        if self.temp is None:
            raise RuntimeError("call reset() before step()")
        if self.t >= self.deadline:
            raise RuntimeError("episode is over: call reset()")
        if action not in (0, 1):
            raise ValueError(f"action must be 0 or 1, got {action!r}")
        p = self.p
        power = p["power_on_w"] * int(action)
        self.temp = self.temp + p["dt_s"] / (p["mass_kg"] * p["cp_j_per_kg_k"]) * (
            p["eta"] * power - p["h_w_per_m2_k"] * p["area_m2"] * (self.temp - p["ambient_c"])
        )
        kwh = power * p["dt_s"] / 3.6e6
        price, carbon = self._at("price", self.t), self._at("carbon", self.t)
        self.t += 1
        reward = -(p["w_energy"] * p["alpha_per_j"] * p["eta"] * power * p["dt_s"]
                   + (p["w_cost"] * price + p["w_carbon"] * carbon) * kwh)
        terminated = self.t == self.deadline
        if terminated:
            reward -= p["beta_per_c"] * abs(self.target - self.temp)
        info = {
            "heat_wh": p["eta"] * power * p["dt_s"] / 3600.0,
            "elec_wh": power * p["dt_s"] / 3600.0,
            "temp_c": self.temp,
            "cost": price * kwh,
            "carbon_g": carbon * kwh,
        }
        if terminated:
            info["on_target"] = abs(self.temp - self.target) <= p["band_c"]
        return self._obs(), float(reward), terminated, False, info

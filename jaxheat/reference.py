"""Plain NumPy reference environment (float64), written from DESIGN.md sections 1 and 4 alone.

It imports nothing from the JAX core on purpose: parity tests compare the two.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

TANK_OPTION = "tank"  # reset option: HeaterParams fields of the next episode's tank
RESET_OPTIONS = (TANK_OPTION, "price", "carbon", "draw_l")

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
    mains_c=10.0,
    t_min_c=45.0,
    w_comfort=0.0,
    w_cold_l=0.0,
    legionella_c=60.0,
    legionella_hold_s=3600.0,
    legionella_period_s=7 * 86400.0,
    w_legionella=0.0,
    max_temp_c=85.0,
)


class ReferenceHeaterEnv(gym.Env):
    """One lumped tank, actions {0: off, 1: on}; observation [T, T_target, Ta, D - t],
    followed by ``price[t:t+k]`` and ``carbon[t:t+k]`` when ``forecast_steps = k > 0``
    (the last value repeated past the signal's end).

    Give ``t0_c``, ``target_c`` and ``deadline_steps`` for a fixed task; any left out is
    drawn uniformly from its ``*_range`` at every reset. ``price`` (per kWh) and ``carbon``
    (gCO2 per kWh) are per-step sequences (default: 0 at every step), and so is ``draw_l``
    (litres drawn in each step, mixed in with mains water after heating and losses, served
    at the temperature before the step); ``reset(options={"price": ..., "carbon": ...,
    "draw_l": ...})`` sets them for one episode.

    ``continuing=True``: no deadline penalty, ``truncated`` (not terminated) at the horizon,
    the heater cut out at ``max_temp_c``, and comfort and legionella terms in the reward.
    ``draw_forecast_bins = b > 0`` inserts ``[sin, cos(time of day), days since the last
    disinfection]`` and the litres drawn in each of the next b bins of ``draw_bin_steps``
    steps after the first four entries.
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
        draw_l=None,
        legionella_age_s: float = 0.0,
        continuing: bool = False,
        draw_forecast_bins: int = 0,
        draw_bin_steps: int = 30,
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
        self.signals = {"price": self._signal("price", price), "carbon": self._signal("carbon", carbon),
                        "draw_l": self._draws(draw_l)}
        self.continuing = bool(continuing)
        self.bins, self.bin_steps = int(draw_forecast_bins), int(draw_bin_steps)
        self.age0 = float(legionella_age_s)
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
        k = self.forecast_steps + (3 + self.bins if self.bins else 0) / 2
        low = np.concatenate([low, np.full(int(2 * k), -np.inf, np.float32)])
        high = np.concatenate([high, np.full(int(2 * k), np.inf, np.float32)])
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

    def _draws(self, values) -> np.ndarray:
        values = self._signal("draw_l", values)
        if np.any(values < 0) or np.any(values > self.p["mass_kg"]):
            raise ValueError(f"draw_l must be in [0, mass_kg = {self.p['mass_kg']}] litres per step")
        return values

    def _at(self, name: str, t: int) -> float:
        values = self.signals[name]
        return float(values[min(t, len(values) - 1)])

    def _obs(self) -> np.ndarray:
        base = [self.temp, self.target, self.p["ambient_c"], self.deadline - self.t]
        if self.bins:
            hour_angle = 2 * math.pi * ((self.t * self.p["dt_s"]) % 86400.0) / 86400.0
            def drawn(t):  # litres in step t, 0 past the horizon
                return 0.0 if t >= self.deadline else self._at("draw_l", t)
            bins = [sum(drawn(t) for t in range(self.t + b * self.bin_steps, self.t + (b + 1) * self.bin_steps))
                    for b in range(self.bins)]
            base += [math.sin(hour_angle), math.cos(hour_angle), self.age / 86400.0] + bins
        ahead = range(self.t, self.t + self.forecast_steps)
        forecast = [self._at("price", t) for t in ahead] + [self._at("carbon", t) for t in ahead]
        return np.array(base + forecast, np.float32)

    def reset(self, *, seed=None, options=None):
        """``options={"tank": {field: value}}`` sets the tank of this episode (any fields of
        DEFAULTS; the others keep the env's values), as the JAX env's per-episode params."""
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; allowed: {list(RESET_OPTIONS)}")
        for name in ("price", "carbon"):
            if name in options:
                self.signals[name] = self._signal(name, options[name])
        tank = options.get(TANK_OPTION)
        if tank is not None:
            bad = set(tank) - set(DEFAULTS)
            if bad:
                raise TypeError(f"unknown parameter(s): {sorted(bad)}")
            self.p = self._checked({**self.p, **{k: float(v) for k, v in tank.items()}})
            p = self.p
            self.cooling = p["h_w_per_m2_k"] * p["area_m2"] * p["dt_s"] / (p["mass_kg"] * p["cp_j_per_kg_k"])
        if "draw_l" in options:
            self.signals["draw_l"] = self._draws(options["draw_l"])
        self.age, self.hot = self.age0, 0.0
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
        if np.ndim(action) != 0 or action not in (0, 1):
            raise ValueError(f"action must be one int, 0 or 1, got {action!r}")
        p = self.p
        served_c = self.temp
        cut_out = self.continuing and self.temp >= p["max_temp_c"]
        power = 0.0 if cut_out else p["power_on_w"] * int(action)
        heated = self.temp + p["dt_s"] / (p["mass_kg"] * p["cp_j_per_kg_k"]) * (
            p["eta"] * power - p["h_w_per_m2_k"] * p["area_m2"] * (self.temp - p["ambient_c"])
        )
        litres = self._at("draw_l", self.t)
        self.temp = heated - litres / p["mass_kg"] * (heated - p["mains_c"])
        kwh = power * p["dt_s"] / 3.6e6
        price, carbon = self._at("price", self.t), self._at("carbon", self.t)
        self.t += 1
        # legionella (continuing only): held at >= legionella_c for legionella_hold_s resets the age
        overdue_s = 0.0
        if self.continuing:
            self.hot = self.hot + p["dt_s"] if self.temp >= p["legionella_c"] else 0.0
            self.age = 0.0 if self.hot >= p["legionella_hold_s"] else self.age + p["dt_s"]
            overdue_s = min(max(self.age - p["legionella_period_s"], 0.0), p["dt_s"])
        deficit = litres * max(p["t_min_c"] - served_c, 0.0)
        cold_l = litres if served_c < p["t_min_c"] else 0.0
        reward = -(p["w_energy"] * p["alpha_per_j"] * p["eta"] * power * p["dt_s"]
                   + (p["w_cost"] * price + p["w_carbon"] * carbon) * kwh)
        ended = self.t == self.deadline
        terminated, truncated = ended and not self.continuing, ended and self.continuing
        if terminated:
            reward -= p["beta_per_c"] * abs(self.target - self.temp)
        if self.continuing:
            reward -= p["w_comfort"] * deficit + p["w_cold_l"] * cold_l + p["w_legionella"] * overdue_s / 3600.0
        info = {
            "heat_wh": p["eta"] * power * p["dt_s"] / 3600.0,
            "elec_wh": power * p["dt_s"] / 3600.0,
            "temp_c": self.temp,
            "cost": price * kwh,
            "carbon_g": carbon * kwh,
            "draw_l": litres,
            "cold_l": cold_l,
            "deficit_cl": deficit,
            "overdue_s": overdue_s,
        }
        if terminated:
            info["on_target"] = abs(self.temp - self.target) <= p["band_c"]
        return self._obs(), float(reward), terminated, truncated, info

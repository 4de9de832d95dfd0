"""A NumPy reference of the coupled fleet (:mod:`jaxheat.fleet`), for parity tests at small N.

Each home is its own :class:`jaxheat.episode.reference.ReferenceHeaterEnv` (float64, a Python loop)
with its draws laid out in full from the same bank, hash, shift and scale; the fleet's
controllers are written again here from their definitions, and the coordinator's rule in
its plain form: sort the requesting homes by (priority bin, index) and grant the longest
prefix whose load fits the limit.
"""

from __future__ import annotations

import numpy as np

from jaxheat.episode.reference import ReferenceHeaterEnv
from jaxheat.fleet.controllers import PRIORITY_BINS, Coordinated, Thermostats
from jaxheat.fleet.homes import AREA_M2, Fleet, home_hash
from jaxheat.fleet.signals import EVENT_KINDS, FleetSignals


def home_draws(fleet: Fleet, home: int, num_steps: int) -> np.ndarray:
    """Litres home ``home`` (its row in the fleet) draws at every step of the run."""
    bank = np.asarray(fleet.bank, np.float64)
    days, per_day = bank.shape
    t = np.arange(num_steps) - int(fleet.homes.shift_steps[home])
    day = np.floor_divide(t, per_day)
    rows = home_hash(fleet.seed, np.full(num_steps, int(fleet.homes.home_id[home])), day + 4096) % np.uint32(days)
    return bank[rows.astype(np.int64), t - day * per_day] * float(fleet.homes.volume_scale[home])


def _setpoints(controller, t_min_c: float, max_temp_c: float, code: np.ndarray):
    if isinstance(controller, Thermostats):
        return np.full(code.shape, controller.setpoint_c), np.full(code.shape, controller.deadband_c)
    c = controller
    setpoint = np.full(code.shape, c.setpoint_c)
    deadband = np.full(code.shape, c.deadband_c)
    shed, load_up, advanced = (code == 1 + EVENT_KINDS.index(k) for k in EVENT_KINDS)
    setpoint[shed], deadband[shed] = t_min_c + c.shed_floor_band_c, c.shed_floor_band_c
    deadband[load_up | advanced] = c.load_up_deadband_c
    setpoint[advanced] = min(c.setpoint_c + c.advanced_rise_c, max_temp_c - 1.0)
    return setpoint, deadband


def reference_fleet_run(fleet: Fleet, controller, signals: FleetSignals, days: int):
    """``(load_units [S], actions [S, N], final temps [N], cold litres [N])`` of the fleet."""
    n, steps = fleet.num_homes, days * fleet.steps_per_day
    p = fleet.params
    shared = {
        name: float(np.asarray(getattr(p, name)))
        for name in ("cp_j_per_kg_k", "dt_s", "eta", "ambient_c", "mains_c", "t_min_c", "max_temp_c")
    }
    envs = []
    for h in range(n):
        env = ReferenceHeaterEnv(
            t0_c=float(fleet.t0_c[h]),
            target_c=shared["t_min_c"],
            deadline_steps=steps,
            continuing=True,
            draw_l=home_draws(fleet, h, steps),
            area_m2=AREA_M2,
            mass_kg=float(p.mass_kg[h]),
            h_w_per_m2_k=float(p.h_w_per_m2_k[h]),
            power_on_w=float(p.power_on_w[h]),
            **shared,
        )
        env.reset()
        envs.append(env)
    inner = controller.inner if isinstance(controller, Coordinated) else controller
    units = np.asarray(fleet.homes.power_units, np.int64)
    last = np.zeros(n, np.int64)
    loads, actions, cold = np.zeros(steps, np.int64), np.zeros((steps, n), np.int64), np.zeros(n)
    for t in range(steps):
        temp = np.array([env.temp for env in envs])
        code = np.asarray(signals.event)[t][np.asarray(fleet.homes.group)]
        setpoint, deadband = _setpoints(inner, shared["t_min_c"], shared["max_temp_c"], code)
        want = np.where(temp < setpoint - deadband, 1, np.where(temp < setpoint, last, 0))
        if isinstance(controller, Coordinated):
            soc = (temp - shared["mains_c"]) / np.maximum(setpoint - shared["mains_c"], 1.0)
            priority = np.clip(np.floor(soc * (PRIORITY_BINS / 1.25)), 0, PRIORITY_BINS - 1)
            asking = np.flatnonzero(want)
            order = asking[np.lexsort((asking, priority[asking]))]
            fits = np.cumsum(units[order]) <= int(signals.limit_units[t])
            granted = np.zeros(n, np.int64)
            granted[order[: np.argmin(fits) if not fits.all() else len(order)]] = 1
            want = granted
        for h, env in enumerate(envs):
            _, _, _, _, info = env.step(int(want[h]))
            loads[t] += units[h] if info["elec_wh"] > 0 else 0
            cold[h] += info["cold_l"]
        actions[t] = want
        last = want
    return loads, actions, np.array([env.temp for env in envs]), cold

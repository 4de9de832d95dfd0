"""The reward, as a sum of named terms with one weight each (``DESIGN.md`` section 4).

Per transition, with ``on`` the relay (0/1) and ``E = P*dt/3.6e6`` the kWh an on-step meters:

    r = -c_t * on                                   energy, cost and carbon of the step
        - beta * |target - T[D]|                    deadline: the terminal transition of a deadline task
        - w_comfort * deficit - w_cold_l * cold     comfort: continuing tasks, draws served below t_min_c
        - w_legionella * overdue_h                  legionella: continuing tasks, hours past the period

    c_t = w_energy*alpha*eta*P*dt + (w_cost*price[t] + w_carbon*carbon[t]) * E

``c_t`` is written once, here (:func:`on_step_cost`): the env's step, the optimum, the
heuristics and the PPO inputs call it. Plain arithmetic on floats, NumPy or JAX arrays
(no imports), so the NumPy-only deployment uses it too. The NumPy reference env and the
plain-Python UCB1 planner keep their own copies on purpose: they are the second opinion.
"""

from __future__ import annotations


def _field(params, name: str):
    return params[name] if isinstance(params, dict) else getattr(params, name)


def energy_cost(params):
    """The energy term of an on-step: ``w_energy * alpha*eta*P*dt`` (the paper's 0.0127 at
    defaults). ``params`` is a HeaterParams or a mapping of its fields (``w_energy`` 1 if absent)."""
    get = lambda name: _field(params, name)  # noqa: E731
    w_energy = params.get("w_energy", 1.0) if isinstance(params, dict) else params.w_energy
    return w_energy * (get("alpha_per_j") * get("eta") * get("power_on_w") * get("dt_s"))


def on_step_cost(energy, w_cost, w_carbon, kwh, price, carbon):
    """c_t = energy + (w_cost*price + w_carbon*carbon) * kwh: the reward cost of an on-step."""
    return energy + (w_cost * price + w_carbon * carbon) * kwh


def metered_step_cost(params, heat_wh, elec_kwh, price, carbon):
    """:func:`on_step_cost` from a step's delivered heat and metered kWh, for any plant:
    the energy term ``w_energy*alpha*heat_J``; for the lumped tank it equals ``c_t * on``."""
    return on_step_cost(
        params.w_energy * params.alpha_per_j * heat_wh * 3600.0, params.w_cost, params.w_carbon, elec_kwh, price, carbon
    )


def metered_electricity_cost(params, elec_kwh, price, carbon):
    """:func:`on_step_cost` with the energy term on the metered energy, ``w_energy*alpha*elec_J``:
    for a plant whose action picks the device (and so its COP). On delivered heat, a heat
    pump's compressor and its element would cost the same per joule, and the reward could not
    tell them apart."""
    return on_step_cost(
        params.w_energy * params.alpha_per_j * elec_kwh * 3.6e6, params.w_cost, params.w_carbon, elec_kwh, price, carbon
    )


def params_step_cost(params, price, carbon):
    """:func:`on_step_cost` with the weights of a HeaterParams, at a step's price and carbon."""
    return on_step_cost(energy_cost(params), params.w_cost, params.w_carbon, params.step_kwh, price, carbon)


def deadline_penalty(params, target_c, temp_c, xp):
    """beta * |target - T|: the deadline term, paid on a deadline task's terminal transition."""
    return params.beta_per_c * xp.abs(target_c - temp_c)


def draw_comfort(params, draw_l, served_c, xp, margin_c=0.0) -> tuple:
    """``(deficit_cl, cold_l)`` of ``draw_l`` litres served at ``served_c``: the degree-litres
    below ``t_min_c`` (plus ``margin_c``), ``draw * max(t_min - served, 0)``, and the litres
    served below it. What :func:`continuing_penalties` weighs."""
    t_min = params.t_min_c + margin_c
    return draw_l * xp.maximum(t_min - served_c, 0.0), xp.where(served_c < t_min, draw_l, 0.0)


# The home's reward in EUR: the home scenario's (jaxheat.scenarios.home) and the home service's
# causal optimum's. The cost of the electricity at the prices, and the comfort terms in EUR
# (the daily scenario's weights at 0.25 EUR/kWh: 0.04 EUR per degree-litre below t_min_c,
# 0.016 EUR per litre below it).
HOME_REWARD_EUR = {
    "w_energy": 0.0,
    "w_cost": 1.0,
    "w_carbon": 0.0,
    "w_comfort": 0.04,
    "w_cold_l": 0.016,
    "w_legionella": 0.0,
}


def continuing_penalties(params, deficit_cl, cold_l, overdue_s) -> tuple:
    """The comfort, cold-litre and legionella terms of a continuing task's step (each >= 0,
    subtracted from the reward in this order)."""
    return params.w_comfort * deficit_cl, params.w_cold_l * cold_l, params.w_legionella * overdue_s / 3600.0


def comfort_scaled(params, scale):
    """``params`` with the comfort terms' weights ``w_comfort`` and ``w_cold_l`` times ``scale``:
    what a planner plans with, or a learner learns on, to weigh comfort more than the task's
    own reward does (``scale`` 1 returns ``params`` itself). ``params``: a HeaterParams or a
    mapping of its fields (then a new dict)."""
    if isinstance(scale, (int, float)) and scale == 1:
        return params
    scaled = dict(w_comfort=_field(params, "w_comfort") * scale, w_cold_l=_field(params, "w_cold_l") * scale)
    return {**params, **scaled} if isinstance(params, dict) else params.replace(**scaled)

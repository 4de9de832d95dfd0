"""A tank's two constants, from its fields: plain arithmetic (no imports), so the NumPy-only
deployment, identification's JSON and the JAX params share one formula."""

from __future__ import annotations


def tank_ratios(get) -> tuple:
    """``(loss_factor, heat_rise_c)`` of a tank, from its fields (``get(name)``: a HeaterParams'
    attribute or a JSON's key): ``hA dt/(m cp)``, the share of the excess over ambient lost a
    step, and ``eta P dt/(m cp)``, the rise of one on-step in degC. The one place they are written."""
    heat_capacity = get("mass_kg") * get("cp_j_per_kg_k")
    return (
        get("h_w_per_m2_k") * get("area_m2") * get("dt_s") / heat_capacity,
        get("eta") * get("power_on_w") * get("dt_s") / heat_capacity,
    )


def step_kwh(get) -> float:
    """The kWh one on-step meters, ``P dt / 3.6e6`` (``get(name)`` as for :func:`tank_ratios`):
    what price and carbon are per."""
    return get("power_on_w") * get("dt_s") / 3.6e6

"""A policy's training domain, and whether a tank and reward lie inside it (NumPy only).

A trained policy has seen one tank (or a range of tanks) and one reward. Run elsewhere it
acts without complaint and badly (a paper-tank PPO on a 150 L home tank ends on target
0 times in 1,000), so the domain travels with the policy (:mod:`jaxheat.policy.deploy`'s spec,
``domain``) and is checked where it acts: :func:`jaxheat.evaluation.evaluator.evaluate` and
:meth:`jaxheat.policy.deploy.NumpyPolicy.act` refuse a tank or reward outside it, unless told
``allow_outside_domain``. Inside means:

* **the task's reward and step**: every field of :data:`TASK_DEFINING_FIELDS` equals the
  training params' (relative ``1e-6``): a policy trained on the paper's reward is not one
  for a tariff's or a day's;
* **one training tank**: the tank's ``loss_factor`` and ``heat_rise_c`` within
  :data:`TANK_TOLERANCE` (2%) of the training tank's, and its ambient within
  :data:`AMBIENT_TOLERANCE_C` (2 degC);
* **a range of tanks** (``tank_range``, e.g. ``--tanks wide``): mass, loss (``h*A``), power,
  ambient and eta each inside the trained range, widened by :data:`TANK_TOLERANCE`.

A domain that does not say checks nothing: exports before format 3 and policies built by
hand check nothing, and format-3 exports from before ``tank_range`` was recorded check the
reward only.
"""

from __future__ import annotations

import numpy as np

TANK_TOLERANCE = 0.02  # share of loss_factor and heat_rise_c (and of a range's bounds)
AMBIENT_TOLERANCE_C = 2.0
# Fields that set what the task rewards and how a step is timed: a policy trained on one
# value of any of them is not trained for another (the tank's own fields are checked apart).
TASK_DEFINING_FIELDS = (
    "dt_s",
    "alpha_per_j",
    "beta_per_c",
    "w_energy",
    "w_cost",
    "w_carbon",
    "mains_c",
    "t_min_c",
    "w_comfort",
    "w_cold_l",
    "legionella_c",
    "legionella_hold_s",
    "legionella_period_s",
    "w_legionella",
    "max_temp_c",
)
RANGE_FIELDS = ("mass_kg", "loss_w_per_k", "power_on_w", "ambient_c", "eta")
FIX = (
    "train a policy for it (`jaxheat train --tanks wide` serves any tank, `jaxheat train --param-file "
    "tank.json` this one, `--scenario S` another reward), or pass --allow-outside-domain "
    "(allow_outside_domain=True) to run it anyway"
)


def _get(fields, name: str):
    value = fields[name] if isinstance(fields, dict) else getattr(fields, name)
    return np.asarray(value, np.float64)


def _constants(fields) -> dict[str, np.ndarray]:
    heat_capacity = _get(fields, "mass_kg") * _get(fields, "cp_j_per_kg_k")
    loss_w_per_k = _get(fields, "h_w_per_m2_k") * _get(fields, "area_m2")
    return {
        "loss_factor": loss_w_per_k * _get(fields, "dt_s") / heat_capacity,
        "heat_rise_c": _get(fields, "eta") * _get(fields, "power_on_w") * _get(fields, "dt_s") / heat_capacity,
        "loss_w_per_k": loss_w_per_k,
    }


def _where(bad: np.ndarray, what: str) -> str:
    n = int(np.size(bad))
    return what if n <= 1 else f"{what} (in {int(np.sum(bad))} of {n} tanks)"


def outside_domain(domain: dict | None, fields) -> str | None:
    """Why the tank and reward ``fields`` (HeaterParams, or a dict of its fields; leaves may
    be batched) lie outside the training ``domain`` (the spec's ``domain`` entry), or None."""
    if not domain or not domain.get("params"):
        return None
    trained = domain["params"]
    scenario = domain.get("scenario")
    trained_for = f"scenario {scenario!r}" if scenario else "its training params"
    for name in TASK_DEFINING_FIELDS:
        if name not in trained:
            continue
        try:
            value = _get(fields, name)
        except (KeyError, AttributeError):
            continue
        bad = ~np.isclose(value, float(trained[name]), rtol=1e-6, atol=0.0)
        if np.any(bad):
            shown = float(np.ravel(value)[np.argmax(np.ravel(bad))])
            return _where(
                bad, f"it was trained for {trained_for} with {name} = {float(trained[name]):g}, here {name} = {shown:g}"
            )
    here = _constants(fields)
    tank_range = domain.get("tank_range")
    if tank_range:
        values = {
            **here,
            "mass_kg": _get(fields, "mass_kg"),
            "power_on_w": _get(fields, "power_on_w"),
            "ambient_c": _get(fields, "ambient_c"),
            "eta": _get(fields, "eta"),
        }
        for name in RANGE_FIELDS:
            if name not in tank_range:
                continue
            lo, hi = (float(v) for v in tank_range[name])
            slack = TANK_TOLERANCE * max(abs(lo), abs(hi), 1.0) if name == "ambient_c" else TANK_TOLERANCE
            low, high = (lo - slack, hi + slack) if name == "ambient_c" else (lo * (1 - slack), hi * (1 + slack))
            bad = (values[name] < low) | (values[name] > high)
            if np.any(bad):
                shown = float(np.ravel(values[name])[np.argmax(np.ravel(bad))])
                return _where(
                    bad, f"it was trained on tanks with {name} in [{lo:g}, {hi:g}], here {name} = {shown:.4g}"
                )
        return None
    if "tank_range" not in domain:  # an export from before the tank range was recorded: no tank check
        return None
    trained_constants = _constants(trained)
    for name in ("loss_factor", "heat_rise_c"):
        want = float(trained_constants[name])
        bad = np.abs(here[name] - want) > TANK_TOLERANCE * abs(want)
        if np.any(bad):
            shown = float(np.ravel(here[name])[np.argmax(np.ravel(bad))])
            return _where(
                bad,
                f"it was trained on one tank with {name} = {want:.4g}, here {name} = {shown:.4g} "
                f"(more than {TANK_TOLERANCE:.0%} off)",
            )
    bad = np.abs(_get(fields, "ambient_c") - float(trained["ambient_c"])) > AMBIENT_TOLERANCE_C
    if "ambient_c" in trained and np.any(bad):
        shown = float(np.ravel(_get(fields, "ambient_c"))[np.argmax(np.ravel(bad))])
        return _where(
            bad,
            f"it was trained at ambient_c = {float(trained['ambient_c']):g}, here {shown:g} "
            f"(more than {AMBIENT_TOLERANCE_C:g} degC off)",
        )
    return None

"""The causal optimum in the home service, NumPy only: ``[controller] kind = "causal-optimum"``.

The service's version of :class:`jaxheat.controllers.CausalOptimum`, on the identified tank's
physics (``[controller] tank``) and the day-ahead prices (``prices_file``), rewarded as the home
scenario is (:data:`jaxheat.core.reward.HOME_REWARD_EUR`: the cost at the prices and the comfort
terms in EUR, those times ``[controller] comfort_scale``), whatever weights the tank file holds
(one of ``jaxheat identify`` holds the paper's, energy alone, on which it would never heat):

* **It learns** a :class:`jaxheat.world.draw_model.SlotDrawModel` from the ``litres`` topic (a
  flow sensor's litres since the last reading): each step's litres go to the half hour they
  were drawn in (local time; the week starts on a Monday), and a half hour joins the model
  when it is over. The model is kept in ``state.json`` (``draw_model``), so a restart keeps
  what it learnt. Half hours the service missed (it was down) count as dry when the gap is at
  most a day; after a longer gap the model starts afresh from its prior.
* **It plans** every ``replan_steps`` (a day), and after a restart, ``horizon_steps`` (36 h) ahead
  from the measured temperature: the same expected backward step as the JAX planner
  (:func:`jaxheat.controllers.expected_step.values_loop`), its grid (:func:`grid_bounds`) and end value, each
  half hour's litres drawn at its first step in ``draw_pieces`` pieces.
* **It acts** in closed loop from each valid reading: on iff ``Q_on > Q_off`` at the reading,
  with the plan's values of that step. The guard (:func:`jaxheat.apps.home.control.safe_relay`)
  has the last word, as for every controller; the plan itself never heats at or above the
  tank's ``max_temp_c``.
"""

from __future__ import annotations

import dataclasses
import datetime

import numpy as np

from jaxheat.controllers import expected_step
from jaxheat.core.reward import HOME_REWARD_EUR, comfort_scaled, params_step_cost
from jaxheat.core.tank import step_kwh, tank_ratios
from jaxheat.world.clock import BINS_PER_DAY, WEEK_BINS
from jaxheat.world.draw_model import SlotDrawModel, generator_days

A_MONDAY = datetime.date(2024, 1, 1)  # half hours are counted from a Monday midnight (local time)
HALF_HOUR_S = 1800.0
DAY_S = 86400.0
# The physics the planner reads from the tank (a tank.json of `jaxheat identify` holds every
# HeaterParams field); it plans on the home's reward (HOME_REWARD_EUR), not the tank file's weights.
PLAN_FIELDS = (
    "mass_kg",
    "cp_j_per_kg_k",
    "h_w_per_m2_k",
    "area_m2",
    "dt_s",
    "eta",
    "power_on_w",
    "ambient_c",
    "mains_c",
    "tap_c",
    "t_min_c",
    "max_temp_c",
    "alpha_per_j",
)


class TankFields:
    """A tank.json's physics (:data:`PLAN_FIELDS`) and a reward's weights (``weights``: the
    HeaterParams ``w_*`` fields) read as attributes, with the tank's two derived constants (the
    formulas of :mod:`jaxheat.core.tank`): what the plain-arithmetic physics reads."""

    def __init__(self, fields: dict, weights: dict):
        missing = [name for name in PLAN_FIELDS if name not in fields]
        if missing:
            raise ValueError(
                f"the tank lacks {missing}: the causal optimum plans on the tank.json of `jaxheat identify`"
            )
        self.__dict__.update({name: float(fields[name]) for name in PLAN_FIELDS})
        self.__dict__.update({name: float(value) for name, value in weights.items()})

    @property
    def heat_rise_c(self) -> float:
        return tank_ratios(self.__dict__.__getitem__)[1]

    @property
    def step_kwh(self) -> float:
        return step_kwh(self.__dict__.__getitem__)


def slot_of(now_s: float) -> int:
    """The absolute half hour (local time) of a moment, counted from a Monday midnight."""
    local = datetime.datetime.fromtimestamp(now_s).astimezone()
    days = local.date().toordinal() - A_MONDAY.toordinal()
    return days * BINS_PER_DAY + local.hour * 2 + local.minute // 30


@dataclasses.dataclass
class Plan:
    start_s: float
    steps: int
    lo: float
    spacing: float
    values: np.ndarray  # [steps, G] V_{j+1}
    cost: np.ndarray  # [steps]
    outcomes_l: np.ndarray  # [steps, K]
    probs: np.ndarray  # [steps, K]


class HomePlanner:
    """The causal optimum on one identified tank (module docstring)."""

    def __init__(
        self,
        tank: dict,
        dt_s: float,
        model: SlotDrawModel = SlotDrawModel(),
        comfort_scale: float = 1.0,
        horizon_s: float = 1.5 * DAY_S,
        replan_s: float = DAY_S,
        grid_size: int = 256,
        comfort_margin_c: float = 0.05,
        draw_pieces: int = 8,
    ):
        self.bin_steps = HALF_HOUR_S / float(dt_s)
        if self.bin_steps != int(self.bin_steps):
            raise ValueError(
                f"the causal optimum plans in half hours: [controller] dt_s must divide 1800 s, got {dt_s!r}"
            )
        if not 0.0 < comfort_scale <= 1e4:
            raise ValueError(f"[controller] comfort_scale must be in (0, 10000], got {comfort_scale!r}")
        self.bin_steps = int(self.bin_steps)
        self.dt_s = float(dt_s)
        self.plan_params = TankFields(tank, comfort_scaled(dict(HOME_REWARD_EUR), comfort_scale))
        self.model = model
        self.prior = model.prior_from_days(generator_days())
        self.horizon_steps = int(round(horizon_s / dt_s))
        self.replan_steps = int(round(replan_s / dt_s))
        self.grid_size = int(grid_size)
        self.margin_c = float(comfort_margin_c)
        self.pieces = int(draw_pieces)
        self.plan: Plan | None = None  # not saved: made again after a restart

    # -- the draw model, in the service's state --------------------------------------
    def fresh(self, slot: int) -> dict:
        return {**self.model.init(np, slot), "bin": int(slot), "bin_l": 0.0}

    def observe(self, saved: dict | None, now_s: float, litres: float) -> dict:
        """The model after ``litres`` drawn in the step that ends at ``now_s`` (``saved``: the
        state's ``draw_model``, None at first); JSON-ready."""
        slot = slot_of(now_s - 0.5 * self.dt_s)
        model = self.load(saved) if saved is not None else self.fresh(slot)
        if slot != model["bin"]:
            if slot < model["bin"] or slot - model["bin"] > BINS_PER_DAY:  # the clock went back, or a long gap
                model = self.fresh(slot)
            else:  # close the half hour under way (and any the service missed, dry)
                inner = {k: model[k] for k in ("binned_l", "first", "seen")}
                for b in range(model["bin"], slot):
                    inner = self.model.update(inner, b, model["bin_l"] if b == model["bin"] else 0.0, np)
                model = {**inner, "bin": slot, "bin_l": 0.0}
        model["bin_l"] = float(model["bin_l"]) + max(float(litres), 0.0)
        return self.dump(model)

    def load(self, saved: dict) -> dict:
        """The model from ``state.json``'s ``draw_model``; ``ValueError`` names what is wrong."""
        shape = (self.model.weeks, WEEK_BINS)
        try:
            binned = np.asarray(saved["binned_l"], np.float32)
            first, seen, bin_, bin_l = (saved[k] for k in ("first", "seen", "bin", "bin_l"))
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"state: draw_model must hold binned_l, first, seen, bin and bin_l ({err})") from None
        if binned.shape != shape or not np.all(np.isfinite(binned)) or np.any(binned < 0):
            raise ValueError(f"state: draw_model.binned_l must be {shape[0]} x {shape[1]} litres >= 0")
        if not all(isinstance(x, int) and not isinstance(x, bool) for x in (first, seen, bin_)) or not (
            first <= seen <= bin_ + 1
        ):
            raise ValueError("state: draw_model first, seen and bin must be whole half hours, first <= seen <= bin + 1")
        if not (isinstance(bin_l, (int, float)) and np.isfinite(bin_l) and bin_l >= 0):
            raise ValueError(f"state: draw_model.bin_l must be litres >= 0, got {bin_l!r}")
        return {"binned_l": binned, "first": np.int32(first), "seen": np.int32(seen), "bin": bin_, "bin_l": bin_l}

    @staticmethod
    def dump(model: dict) -> dict:
        return {
            "binned_l": np.asarray(model["binned_l"], np.float32).round(3).tolist(),
            "first": int(model["first"]),
            "seen": int(model["seen"]),
            "bin": int(model["bin"]),
            "bin_l": round(float(model["bin_l"]), 3),
        }

    # -- planning and acting -----------------------------------------------------------
    def make_plan(self, saved: dict | None, now_s: float, temp_c: float, prices_ahead) -> Plan:
        """A plan from ``now_s`` and the measured ``temp_c``, on the model so far and the prices."""
        p, steps = self.plan_params, self.horizon_steps
        model = self.load(saved) if saved is not None else self.fresh(slot_of(now_s))
        inner = {k: model[k] for k in ("binned_l", "first", "seen")}
        times = now_s + self.dt_s * np.arange(steps)
        slots = np.array([slot_of(t) for t in times])
        starts = np.concatenate([[slots[0] != model["bin"]], slots[1:] != slots[:-1]])  # a half hour's first step
        k = self.model.outcomes
        outcomes, probs = np.zeros((steps, k), np.float32), np.zeros((steps, k), np.float32)
        probs[:, 0] = 1.0
        for j in np.flatnonzero(starts):
            outcomes[j], probs[j] = self.model.distribution(inner, int(slots[j]), self.prior, np)
        cost = np.asarray(params_step_cost(p, np.asarray(prices_ahead(now_s, steps), np.float64), 0.0), np.float32)
        lo, hi = expected_step.grid_bounds(p, temp_c, temp_c, True, np)
        spacing = (hi - lo) / (self.grid_size - 1)
        temps = (lo + spacing * np.arange(self.grid_size)).astype(np.float32)
        v_end = expected_step.continuing_end_value(float(np.mean(cost)), p.heat_rise_c, temp_c, temps, np)
        values = expected_step.values_loop(
            p,
            lo,
            spacing,
            temps,
            cost,
            outcomes,
            probs,
            np.ones(steps, bool),
            temps < p.max_temp_c,
            v_end,
            self.margin_c,
            self.pieces,
        )
        return Plan(now_s, steps, float(lo), float(spacing), values, cost, outcomes, probs)

    def act(self, saved: dict | None, now_s: float, temp_c: float, prices_ahead) -> int:
        """On (1) or off (0) at the reading ``temp_c``: the plan's expected step (module docstring)."""
        j = None if self.plan is None else int(round((now_s - self.plan.start_s) / self.dt_s))
        if j is None or not 0 <= j < min(self.replan_steps, self.plan.steps):
            self.plan, j = self.make_plan(saved, now_s, temp_c, prices_ahead), 0
        plan, p = self.plan, self.plan_params
        if temp_c >= p.max_temp_c:
            return 0
        q_off, q_on = expected_step.expected_q(
            p,
            plan.lo,
            plan.spacing,
            plan.values[j],
            np.float32(temp_c),
            plan.cost[j],
            plan.outcomes_l[j],
            plan.probs[j],
            True,
            np,
            self.margin_c,
            True,
            self.pieces,
        )
        return int(q_on > q_off)

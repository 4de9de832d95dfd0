"""Side by side with NREL's OCHRE: the same tanks, draws and thermostats through both.

OCHRE (ochre-nrel 0.9.2, BSD-3) pins NumPy 1.x, so it runs in its own venv (``make ochre``)
as a subprocess, ``bench/ochre_side.py``, which reads a :func:`ochre_spec` as JSON. This
module holds what both sides share and our side of it: the cases, the set-up, our run and
the agreement figures. ``bench/validate_ochre.py`` prints the table; a committed set of
OCHRE's outputs (``tests/data/ochre_reference.npz``) lets the tests check the agreement
without OCHRE.

The set-up is OCHRE's own (``Equipment/WaterHeater.py``, ``Models/Water.py``): a 189.3 L
(50 gal) tank 1.22 m tall with UA 2.17 W/K, 4.5 kW elements at nodes 3 and 10 of 12 (heights
0.8 and 0.2 here), the resistance heater's thermostat on the mean of node 10 and the one
above (height 0.25) with OCHRE's 5.56 K deadband; the heat pump's on 3/4 of node 3 plus 1/4
of node 10 with its 8.17 K deadband, COP 3.5 at 500 W, 35 W fan and 1 W standby, backup
below setpoint - 13 K (upper) and - 15 K (lower). Water: 4183 J/kg/K, as OCHRE's. Setpoint
51 degC (OCHRE refuses water above 65 degC), ambient 20, wet bulb 15, mains 7 degC (its
schedule's), 60 s steps; the tank starts at setpoint - 0.5 K in both.

Differences by design: OCHRE steps its RC network with a matrix exponential and applies the
draw's heat inside it; we take the lumped tank's Euler step and mix the draw after it (so
one node is the paper's tank). OCHRE's heat pump also stops when its upper node passes
setpoint + 1 K; our thermostat stops on its own reading alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jaxheat.controllers import Thermostat
from jaxheat.controllers.base import rollout_controller
from jaxheat.core.params import validate_params
from jaxheat.core.tasks import Task
from jaxheat.episode.env import init_state
from jaxheat.episode.specs import CONTINUING
from jaxheat.plants.heatpump import HeatPumpParams
from jaxheat.plants.stratified import StratifiedParams
from jaxheat.world.draws import vdi_week

SETPOINT_C = 51.0
AMBIENT_C, WETBULB_C, MAINS_C = 20.0, 15.0, 7.0
VOLUME_L, HEIGHT_M, UA_W_PER_K, ELEMENT_W, COP = 189.3, 1.22, 2.17, 4500.0, 3.5
RESISTANCE_DEADBAND_C, HEAT_PUMP_DEADBAND_C = 5.56, 8.17
OCHRE_TEMPERED_C = 40.5556  # OCHRE's mixed delivery temperature, 105 F
TARGETS = {"energy_pct": 2.0, "heat_pump_energy_pct": 3.0, "outlet_rmse_c": 1.0, "bath_min_outlet_c": 1.5}
REFERENCE_FILE = Path(__file__).resolve().parents[2] / "tests" / "data" / "ochre_reference.npz"


@dataclass(frozen=True)
class Case:
    """A draw schedule, one value per minute: litres of the tank's hot water, or with
    ``tempered_c`` litres at the tap at that temperature (OCHRE's showers and sinks)."""

    name: str
    litres: np.ndarray
    tempered_c: float | None = None
    bath_minutes: tuple[int, int] | None = None  # the bath's first and last minute, for its lowest outlet


def vdi_week_case() -> Case:
    """A week of VDI 4655 days (4 persons, region 4, winter), each 2-minute volume split evenly over its two minutes."""
    return Case("VDI week", np.repeat(vdi_week() / 2.0, 2).astype(np.float64))


def bath_day_case() -> Case:
    """A day with one 120 L bath at 12 L/min from 19:00."""
    litres = np.zeros(1440)
    litres[19 * 60 : 19 * 60 + 10] = 12.0
    return Case("bath", litres, bath_minutes=(19 * 60, 19 * 60 + 10))


def standard_day_case(litres) -> Case:
    """OCHRE's 24-hour medium-use test pattern (``WH Medium UEF Schedule.csv``, its first day), tempered as OCHRE takes it."""
    return Case("standard day", np.asarray(litres, np.float64)[:1440], tempered_c=OCHRE_TEMPERED_C)


def ochre_spec(case: Case, model: str, nodes: int) -> dict:
    """What ``bench/ochre_side.py`` runs: the shared set-up as OCHRE's inputs."""
    return dict(
        litres=[float(x) for x in case.litres],
        tempered_c=case.tempered_c,
        model=model,
        nodes=nodes,
        ambient_c=AMBIENT_C,
        wetbulb_c=WETBULB_C,
        mains_c=MAINS_C,
        setpoint_c=SETPOINT_C,
        t0_c=SETPOINT_C - 0.5,
        volume_l=VOLUME_L,
        height_m=HEIGHT_M,
        ua_w_per_k=UA_W_PER_K,
        element_w=ELEMENT_W,
        cop=COP,
    )


def ochre_layout(nodes: int) -> tuple[float, float | None, float]:
    """OCHRE's resistance-heater layout at ``nodes`` nodes as heights (0 bottom, 1 top):
    ``(lower element, upper element or None, thermostat)``. At 12 nodes or more its elements
    sit at nodes 3 and 10 from the top, else at the top and bottom nodes; its thermostat
    reads the lower element's node, averaged with the node above from 3 nodes on."""
    if nodes >= 12:
        lower_from_bottom, upper_from_bottom = nodes - 10, nodes - 3
    else:
        lower_from_bottom, upper_from_bottom = 0, nodes - 1
    centre = lambda i: (i + 0.5) / nodes  # noqa: E731
    sensor = centre(lower_from_bottom) if nodes <= 2 else (lower_from_bottom + 1.0) / nodes
    upper = None if upper_from_bottom == lower_from_bottom else centre(upper_from_bottom)
    return centre(lower_from_bottom), upper, sensor


def _common(nodes: int, tempered_c: float | None) -> dict:
    """The tank both set-ups share: OCHRE's volume, height, loss, element and water."""
    return dict(
        mass_kg=VOLUME_L,
        cp_j_per_kg_k=4183.0,
        h_w_per_m2_k=UA_W_PER_K / 1.5,
        area_m2=1.5,
        dt_s=60.0,
        eta=1.0,
        power_on_w=ELEMENT_W,
        ambient_c=AMBIENT_C,
        mains_c=MAINS_C,
        max_temp_c=99.0,
        tap_c=tempered_c or 0.0,
        height_m=HEIGHT_M,
        nodes=nodes,
    )


def _resistance(nodes: int, tempered_c: float | None):
    lower, upper, sensor = ochre_layout(nodes)
    params = StratifiedParams(
        **_common(nodes, tempered_c),
        lower_element_height=lower,
        upper_element_height=upper,
        sensor_height=sensor,
        upper_on_below_c=SETPOINT_C - RESISTANCE_DEADBAND_C,
        upper_off_c=SETPOINT_C,
    )
    return validate_params(params), Thermostat(setpoint_c=SETPOINT_C, deadband_c=RESISTANCE_DEADBAND_C)


def _heat_pump(nodes: int, tempered_c: float | None):
    if nodes != 12:
        raise ValueError(
            f"OCHRE's heat pump water heater is defined at 12 nodes here (its condenser weights), got nodes={nodes}"
        )
    params = HeatPumpParams(
        **_common(nodes, tempered_c),
        compressor_w=500.0,
        cop_nominal=COP,
        wetbulb_c=WETBULB_C,
        upper_on_below_c=SETPOINT_C - 13.0,
        upper_off_c=SETPOINT_C,
        lower_backup_below_c=SETPOINT_C - 15.0,
    )
    return validate_params(params), Thermostat(setpoint_c=SETPOINT_C, deadband_c=HEAT_PUMP_DEADBAND_C)


@dataclass(frozen=True)
class Setup:
    """One of OCHRE's water heaters as we set it up: ``build(nodes, tempered_c) -> (params,
    thermostat)``, and the target its daily energy is held to (:data:`TARGETS`)."""

    build: Callable
    energy_target: str


# OCHRE's models, by the name its Equipment table gives them
SETUPS = {
    "resistance": Setup(_resistance, "energy_pct"),
    "heat-pump": Setup(_heat_pump, "heat_pump_energy_pct"),
}
MODELS = tuple(SETUPS)


def our_setup(model: str, nodes: int, tempered_c: float | None):
    """``(params, controller)``: our plant and thermostat for OCHRE's set-up."""
    if model not in SETUPS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    return SETUPS[model].build(nodes, tempered_c)


def run_ours(case: Case, model: str, nodes: int) -> dict:
    """Our side, per minute: ``power_kw`` metered and ``outlet_c`` (what a draw is served at; the
    top node when nothing is drawn), as OCHRE reports them."""
    params, controller = our_setup(model, nodes, case.tempered_c)
    steps = len(case.litres)
    task = Task(
        t0_c=SETPOINT_C - 0.5,
        target_c=SETPOINT_C,
        deadline_steps=steps,
        draw_l=jnp.asarray(case.litres, jnp.float32)[None],
    )
    state = init_state(task, params)

    def record(s):
        return (
            s.info["elec_wh"],
            s.info["served_c"],
            s.info["heat_wh"],
            jnp.mean(s.next_state.env_state.plant.profile_c, -1),
        )

    _, (elec_wh, outlet_c, heat_wh, mean_c) = jax.jit(
        lambda st: rollout_controller(
            controller,
            params,
            st,
            jax.random.split(jax.random.key(0), 1),
            steps,
            episode=CONTINUING,
            record=record,
        )
    )(state)
    per_minute = 60.0 / params.dt_s
    return dict(
        power_kw=np.asarray(elec_wh)[:, 0] * per_minute * 60.0 / 1000.0,
        outlet_c=np.asarray(outlet_c)[:, 0],
        delivered_w=np.asarray(heat_wh)[:, 0] * per_minute * 60.0,
        mean_c=np.asarray(mean_c)[:, 0],
    )


def agreement(case: Case, ours: dict, theirs: dict) -> dict:
    """The figures the targets are on: daily electricity's difference (% of OCHRE's), the
    outlet temperature's RMSE over the run, and for a bath the difference of its lowest outlet.
    Besides, ``demand_pct``: the difference of the heat the draws and losses took (heat
    delivered less the heat left in store), which a thermostat's timing does not move."""
    ours_kwh, theirs_kwh = float(np.sum(ours["power_kw"])) / 60.0, float(np.sum(theirs["power_kw"])) / 60.0
    kwh_per_k = VOLUME_L * 4183.0 / 3.6e6
    start_c = SETPOINT_C - 0.5

    def demand_kwh(run):
        return float(np.sum(run["delivered_w"])) / 60.0 / 1000.0 - (float(run["mean_c"][-1]) - start_c) * kwh_per_k

    out = dict(
        ours_kwh_per_day=ours_kwh * 1440 / len(case.litres),
        ochre_kwh_per_day=theirs_kwh * 1440 / len(case.litres),
        energy_pct=100.0 * (ours_kwh / theirs_kwh - 1.0),
        demand_pct=100.0 * (demand_kwh(ours) / demand_kwh(theirs) - 1.0),
        outlet_rmse_c=float(np.sqrt(np.mean((ours["outlet_c"] - theirs["outlet_c"]) ** 2))),
    )
    if case.bath_minutes is not None:
        first, last = case.bath_minutes
        out["bath_min_outlet_c"] = float(np.min(ours["outlet_c"][first:last]) - np.min(theirs["outlet_c"][first:last]))
    return out


def target(figure: str, model: str) -> float:
    """The target of an agreement figure (:data:`TARGETS`): each model's energy has its own."""
    return TARGETS[SETUPS[model].energy_target if figure == "energy_pct" else figure]


def rows(figures: dict, model: str) -> list[tuple[str, float, float, bool]]:
    """``(figure, value, target, met)`` of :func:`agreement`'s figures for one case and model."""
    return [
        (name, figures[name], target(name, model), abs(figures[name]) <= target(name, model))
        for name in ("energy_pct", "outlet_rmse_c", "bath_min_outlet_c")
        if name in figures
    ]

"""A tank that stratifies: ``n`` equal-volume nodes, hot water on top (a plant model).

Node 0 is the top of the tank, where the outlet is; node ``n - 1`` the bottom, where mains
water comes in. With ``m`` kg of water in a cylinder of height ``H`` (1 L as 1 kg), node
``i`` holds ``m/n`` kg and ``C = (m/n) cp`` J/K. The geometry (top area ``a = V/H``, radius
``r = sqrt(a/pi)``, side ``2 pi r H``) sets

* each node's share of the tank's loss ``UA = h_w_per_m2_k * area_m2`` (the lumped tank's
  total), by its share of the surface: the side divided evenly, the top cap to node 0, the
  bottom cap to node ``n - 1``: ``UA_i = UA * (side/n + a[i = 0] + a[i = n-1]) / (side + 2a)``;
* the conductance between neighbours, ``G = k a / (H/n)`` W/K (water: ``k = 0.6406`` W/m/K).

One step of ``dt`` (the order of the lumped tank's, ``DESIGN.md`` section 1):

1. **served**: the draw's hot litres leave from the top, at the state before the step:
   ``served_c`` is the volume-weighted mean of the top ``V_hot`` litres (a draw larger than
   the top node takes from the nodes below; beyond the tank, mains water).
2. **heat, losses and conduction** (forward Euler, as the lumped tank):
   ``T_i' = T_i + dt/C * (q_i - UA_i (T_i - Ta) + G (T_{i-1} - T_i) + G (T_{i+1} - T_i))``,
   ``q_i = eta P`` at the node of the element that runs, 0 elsewhere.
3. **plug flow** of the step's ``V_hot`` litres, exactly: with ``s = V_hot / (m/n)`` nodes,
   ``k = floor(s)``, ``f = s - k``, node ``i`` takes the water that was ``s`` nodes below it,
   ``T_i'' = T'_{i+k} - f (T'_{i+k} - T'_{i+k+1})`` (mains below the bottom).
4. **inversion mixing**: a node warmer than the one above it mixes with it until no node is;
   the result is the non-increasing profile with the same heat in every mixed block, the
   isotonic regression ``T_i = min_{a<=i} max_{b>=i} mean(T_a..T_b)``.

**Elements** sit at heights (0 bottom, 1 top; the node that holds that height): one near the
bottom (many UK cylinders), or an upper and a lower one with the usual US priority logic:
the upper element has its own thermostat, which runs it while the upper node is below
``upper_on_below_c`` (and, once on, until it reaches ``upper_off_c``) whatever the
controller says; the controller's heat goes to the lower element when the upper one is
satisfied. Never both: each delivers ``eta P`` and meters ``P``.

**The sensor** reads the tank at ``sensor_height`` (linear between node centres; OCHRE's
lower thermostat, the mean of the lower element's node and the one above, is height 0.25 at
12 nodes); it is the state's ``temp_c``, what the controllers, the observation and the
deadline read. **A tempering valve** (``tap_c > mains_c``): a draw of ``V`` litres asked
for at ``tap_c`` takes ``V (tap_c - mains)/(T_0 - mains)`` litres of the tank's when its
top is hotter (:func:`jaxheat.plants.base.tempered_litres`; OCHRE's rule), else all ``V``.

With one node every step is the lumped tank's (:class:`jaxheat.plants.base.LumpedTank`), bit for
bit. Sources: OCHRE's ``StratifiedWaterModel`` (NREL, BSD-3; geometry, conductance, the
plug flow's volume bookkeeping and its outlet mean), the EnergyPlus Engineering Reference,
``WaterHeater:Stratified`` (node losses by surface share, inversion mixing), and HPWHsim's
tank (upper/lower element priority). OCHRE discretises with a matrix exponential and adds
the draw's heat before it; this model keeps the lumped tank's Euler step and order, so that
its one-node case is the paper's.
"""

from __future__ import annotations

import math
from typing import Any

import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxheat.core.checks import check_range, finite_values
from jaxheat.core.params import MAX_LOSS_FACTOR, WATER_C, HeaterParams
from jaxheat.plants import base as plant_models

WATER_CONDUCTIVITY_W_PER_M_K = 0.6406  # OCHRE's Models/Water.py
MAX_NODES = 64
MAX_CONDUCTION_FACTOR = 0.25  # G dt / C: the explicit step of conduction stays accurate below


@struct.dataclass
class StratifiedParams(HeaterParams):
    """A stratified tank's constants: :class:`HeaterParams`' (``area_m2 * h_w_per_m2_k`` is
    the whole tank's UA, ``power_on_w`` each element's) plus its geometry, elements, sensor
    and valve (see the module docstring). Heights are shares of the tank's height."""

    height_m: Any = 0.8
    conductivity_w_per_m_k: Any = WATER_CONDUCTIVITY_W_PER_M_K
    upper_on_below_c: Any = 45.0  # the upper element's thermostat: on below this ...
    upper_off_c: Any = 50.0  # ... and, once on, until the upper node reaches this
    nodes: int = struct.field(pytree_node=False, default=12)
    lower_element_height: float = struct.field(pytree_node=False, default=0.1)
    upper_element_height: float | None = struct.field(pytree_node=False, default=None)  # None: one element
    sensor_height: float = struct.field(pytree_node=False, default=0.25)

    def validate_extension(self) -> None:
        """The stratified fields' ranges (called by :func:`jaxheat.core.params.validate_params`)."""
        name = type(self).__name__
        n = self.nodes
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= MAX_NODES:
            raise ValueError(f"{name}.nodes must be an integer in [1, {MAX_NODES}], got {n!r}")
        heights = {"lower_element_height": self.lower_element_height, "sensor_height": self.sensor_height}
        if self.upper_element_height is not None:
            heights["upper_element_height"] = self.upper_element_height
        for field, value in heights.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
                raise ValueError(f"{name}.{field} must be a share of the tank's height in [0, 1], got {value!r}")
        if self.upper_element_height is not None and element_node(self, self.upper_element_height) == element_node(
            self, self.lower_element_height
        ):
            raise ValueError(
                f"{name}.upper_element_height {self.upper_element_height} puts the upper element in the "
                f"lower element's node at {n} nodes; give it a height above the lower one's node"
            )
        values = {
            f: finite_values(f"{name}.{f}", getattr(self, f))
            for f in ("height_m", "conductivity_w_per_m_k", "upper_on_below_c", "upper_off_c")
        }
        check_range(f"{name}.height_m", values["height_m"] > 0, "> 0 m", values["height_m"])
        check_range(
            f"{name}.conductivity_w_per_m_k",
            values["conductivity_w_per_m_k"] >= 0,
            ">= 0",
            values["conductivity_w_per_m_k"],
        )
        for field in ("upper_on_below_c", "upper_off_c"):
            check_range(
                f"{name}.{field}",
                (values[field] > WATER_C[0]) & (values[field] < WATER_C[1]),
                f"in ({WATER_C[0]:g}, {WATER_C[1]:g}) degC",
                values[field],
            )
        check_range(
            f"{name}.upper_off_c",
            values["upper_off_c"] >= values["upper_on_below_c"],
            ">= upper_on_below_c",
            values["upper_off_c"],
        )
        if n > 1:
            conduction = np.asarray(conductance_w_per_k(self) * self.dt_s / node_capacity_j_per_k(self))
            check_range(
                f"{name}.dt_s as a share of a node's conduction time constant C/G (G dt / C)",
                conduction <= MAX_CONDUCTION_FACTOR,
                f"<= {MAX_CONDUCTION_FACTOR:g} (use a smaller dt_s or fewer nodes)",
                conduction,
            )
            top_loss = np.asarray(node_loss_w_per_k(self)[0] * self.dt_s / node_capacity_j_per_k(self))
            check_range(
                f"{name}.dt_s as a share of the top node's loss time constant C/UA_0",
                top_loss <= MAX_LOSS_FACTOR,
                f"<= {MAX_LOSS_FACTOR:g} (use a smaller dt_s or fewer nodes)",
                top_loss,
            )


@struct.dataclass
class StratifiedState:
    """The tank's node temperatures, top first, and what its sensor reads."""

    node_c: Any  # tuple of n float32 arrays, top first (one leaf a node: the step fuses)
    temp_c: Any  # float32: the sensor (module docstring)
    upper_on: Any  # int32: the upper element ran last step (its thermostat's hysteresis)

    @property
    def profile_c(self):
        """The nodes as one array ``[..., n]``, top first."""
        return jnp.stack(self.node_c, axis=-1)


def element_node(params: StratifiedParams, height: float) -> int:
    """The node (0 = top) that holds ``height`` (0 bottom .. 1 top)."""
    n = params.nodes
    return n - 1 - min(int(math.floor(height * n)), n - 1)


def sensor_weights(params: StratifiedParams) -> np.ndarray:
    """Weights over the nodes (top first) of a reading at ``sensor_height``: linear between
    the two nearest node centres, the nearest node's alone past the first or last centre."""
    n = params.nodes
    position = min(max(params.sensor_height * n - 0.5, 0.0), n - 1.0)  # in node centres from the bottom
    below = int(math.floor(position))
    above = min(below + 1, n - 1)
    weights = np.zeros(n)
    weights[n - 1 - below] += 1.0 - (position - below)
    weights[n - 1 - above] += position - below
    return weights


def node_capacity_j_per_k(params: StratifiedParams):
    """``C = (m/n) cp``: one node's heat capacity."""
    return params.mass_kg / params.nodes * params.cp_j_per_kg_k


def _geometry(params: StratifiedParams):
    top_area = params.mass_kg / 1000.0 / params.height_m  # m^2 (1 kg = 1 L)
    side = 2.0 * jnp.sqrt(jnp.pi * top_area) * params.height_m  # 2 pi r H with r = sqrt(a/pi)
    return top_area, side


def node_loss_w_per_k(params: StratifiedParams):
    """``UA_i`` (W/K), top first: the tank's ``h*A`` by each node's share of the surface."""
    n = params.nodes
    ua = params.h_w_per_m2_k * params.area_m2
    if n == 1:
        return [ua]
    top_area, side = _geometry(params)
    total = side + 2.0 * top_area
    side_share = side / n / total
    cap_share = top_area / total
    return [ua * (side_share + cap_share * ((i == 0) + (i == n - 1))) for i in range(n)]


def conductance_w_per_k(params: StratifiedParams):
    """``G = k a / (H/n)``: conduction between neighbouring nodes, W/K."""
    top_area, _ = _geometry(params)
    return params.conductivity_w_per_m_k * top_area * params.nodes / params.height_m


def _nodes(node_c) -> list:
    """A profile ``[..., n]`` as the list of its n nodes."""
    return [node_c[..., i] for i in range(node_c.shape[-1])]


def _served(nodes: list, hot_l, node_l, mains_c):
    shift = hot_l / node_l
    heat = sum(temp * jnp.clip(shift - j, 0.0, 1.0) for j, temp in enumerate(nodes))
    heat = heat + mains_c * jnp.maximum(shift - len(nodes), 0.0)
    return jnp.where(shift <= 1.0, nodes[0], heat / jnp.maximum(shift, 1e-30))


def _plug(nodes: list, hot_l, node_l, mains_c) -> list:
    n = len(nodes)
    shift = hot_l / node_l
    whole = jnp.clip(jnp.floor(shift), 0, n).astype(jnp.int32)
    frac = shift - whole
    mains = jnp.broadcast_to(jnp.asarray(mains_c, jnp.float32), jnp.shape(nodes[0]))
    nodes = [here - frac * (here - under) for here, under in zip(nodes, nodes[1:] + [mains])]
    bit = 1
    while bit <= n:
        moves = (whole & bit) != 0
        nodes = [jnp.where(moves, nodes[i + bit] if i + bit < n else mains, nodes[i]) for i in range(n)]
        bit *= 2
    return nodes


def _mix(nodes: list) -> list:
    n = len(nodes)
    mixed = [None] * n
    for a in range(n):
        running, means = 0.0, [nodes[a]]
        for b in range(a + 1, n):
            running = running + (nodes[b] - nodes[a])
            means.append(nodes[a] + running / (b - a + 1))  # mean(T_a..T_b)
        best_below = means[-1]
        for i in range(n - 1, a - 1, -1):  # max over b >= i, then min over the starts a <= i
            best_below = jnp.maximum(best_below, means[i - a])
            mixed[i] = best_below if mixed[i] is None else jnp.minimum(mixed[i], best_below)
    return mixed


def served_temp_c(node_c, hot_l, node_l, mains_c):
    """Volume-weighted mean of the top ``hot_l`` litres of a profile ``[..., n]`` of nodes of
    ``node_l`` litres (top first, mains below the bottom): node ``j`` gives ``clip(s - j, 0,
    1)`` of its volume, ``s = hot_l / node_l``; the top node's own when the draw fits in it."""
    return _served(_nodes(node_c), hot_l, node_l, mains_c)


def plug_flow(node_c, hot_l, node_l, mains_c):
    """The profile ``[..., n]`` after ``hot_l`` litres left the top and mains water came in at
    the bottom (step 3 of the module docstring): the fractional shift ``f`` between
    neighbours, then the whole ``k`` nodes, one binary digit of ``k`` at a time."""
    return jnp.stack(_plug(_nodes(node_c), hot_l, node_l, mains_c), axis=-1)


def mix_inversions(node_c):
    """Inversion mixing (step 4) of a profile ``[..., n]``: the non-increasing profile (top
    first) that mixes each inverted block to its mean, ``T_i = min_{a<=i} max_{b>=i}
    mean(T_a..T_b)``. Each block's mean is taken as ``T_a + mean(T_j - T_a)``, so a stable
    profile comes back unchanged, bit for bit, and rounding scales with the differences."""
    return jnp.stack(_mix(_nodes(node_c)), axis=-1)


def advance(params: StratifiedParams, nodes, heat_w, draw_l):
    """Steps 1-4 of the module docstring for ``n > 1`` nodes (a tuple of arrays, top first),
    with ``heat_w[i]`` W delivered into node i; returns the new nodes (a tuple, float32) and
    the draw's ``served_c``. The step is written node by node (``n`` is static) and the
    nodes are separate leaves, so that XLA fuses it into elementwise work over the batch."""
    n = params.nodes
    capacity = node_capacity_j_per_k(params)
    g = conductance_w_per_k(params)
    ua = node_loss_w_per_k(params)
    temps = list(nodes)
    heated = []
    for i in range(n):
        w = heat_w[i] - ua[i] * (temps[i] - params.ambient_c)
        if i > 0:
            w = w + g * (temps[i - 1] - temps[i])
        if i < n - 1:
            w = w + g * (temps[i + 1] - temps[i])
        heated.append(temps[i] + (params.dt_s / capacity) * w)
    served = temps[0]
    if draw_l is not None:
        node_l = params.mass_kg / n
        hot = plant_models.tempered_litres(params, draw_l, temps[0])
        served = _served(temps, hot, node_l, params.mains_c)
        heated = _plug(heated, hot, node_l, params.mains_c)
    return tuple(t.astype(jnp.float32) for t in _mix(heated)), served


class StratifiedTank(plant_models.PlantModel):
    """The ``n``-node tank of the module docstring; actions 0 (off) and 1 (heat)."""

    capabilities = frozenset({"one_element"})

    def capabilities_of(self, params):
        """With an upper element (its own thermostat heats whatever the controller says) it
        is no longer one switched element."""
        return self.capabilities if params.upper_element_height is None else frozenset()

    def init(self, params: StratifiedParams, t0_c) -> StratifiedState:
        t0 = jnp.asarray(t0_c, jnp.float32)
        nodes = (t0,) * params.nodes
        return StratifiedState(node_c=nodes, temp_c=self.sensor(params, nodes), upper_on=jnp.zeros(t0.shape, jnp.int32))

    def sensor(self, params: StratifiedParams, nodes):
        """The reading at ``sensor_height`` (:func:`sensor_weights`) of the nodes (a tuple)."""
        if params.nodes == 1:
            return nodes[0]
        weights = sensor_weights(params)
        return sum(float(weights[i]) * nodes[i] for i in np.flatnonzero(weights)).astype(jnp.float32)

    def element_heat(self, params: StratifiedParams, state: StratifiedState, on):
        """``(heat_w, upper_on, heating)``: the watts into each node this step (a list); whether
        the upper element runs; whether any does (0/1 float)."""
        n = params.nodes
        lower_node = element_node(params, params.lower_element_height)
        element_w = params.eta * params.power_on_w
        zero = jnp.zeros_like(on)
        if params.upper_element_height is None:
            return [on * element_w if i == lower_node else zero for i in range(n)], jnp.zeros_like(state.upper_on), on
        upper_node = element_node(params, params.upper_element_height)
        top = state.node_c[upper_node]
        upper_on = (top < params.upper_on_below_c) | ((state.upper_on != 0) & (top < params.upper_off_c))
        upper = upper_on.astype(jnp.float32)
        heating = jnp.maximum(on, upper)
        heat_w = [
            upper * element_w if i == upper_node else (heating - upper) * element_w if i == lower_node else zero
            for i in range(n)
        ]
        return heat_w, upper_on.astype(jnp.int32), heating

    def step(self, params: StratifiedParams, state: StratifiedState, action, draw_l):
        on = (jnp.asarray(action) != 0).astype(jnp.float32)
        if params.nodes == 1:  # the lumped tank's step, which tempers the draw itself (tempered_litres, once)
            lumped, out = plant_models.LumpedTank().step(params, plant_models.LumpedState(state.node_c[0]), on, draw_l)
            return StratifiedState(node_c=(lumped.temp_c,), temp_c=lumped.temp_c, upper_on=state.upper_on), out
        heat_w, upper_on, on = self.element_heat(params, state, on)
        mixed, served = advance(params, state.node_c, heat_w, draw_l)
        f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
        out = plant_models.PlantStep(
            heat_wh=f32(on * params.step_heat_wh),
            elec_wh=f32(on * params.step_elec_wh),
            elec_kwh=on * params.step_kwh,
            served_c=f32(served),
            duty=on,
        )
        return StratifiedState(node_c=mixed, temp_c=self.sensor(params, mixed), upper_on=upper_on), out

    def stored_heat_change_wh(self, params, start: StratifiedState, end: StratifiedState):
        """``sum_i (T_i,end - T_i,start) * C`` in Wh."""
        gained = sum(b - a for a, b in zip(start.node_c, end.node_c))
        return gained * params.mass_kg * params.cp_j_per_kg_k / params.nodes / 3600.0  # at 1 node: the lumped form

    def full_duty(self, params, state):
        return params.step_heat_wh, params.step_kwh

    def step_cost(self, params, state, price, carbon):
        """An element's step costs what the lumped tank's does (:meth:`LumpedTank.step_cost`)."""
        return plant_models.LumpedTank().step_cost(params, state, price, carbon)


plant_models.register_plant(StratifiedParams, StratifiedTank())

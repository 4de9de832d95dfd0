"""The built-in tank sets: one tank (the params'), or a wide distribution of tanks."""

from __future__ import annotations

from jaxheat.core.tasks import TankDistribution
from jaxheat.scenarios.base import TankSet

ONE_TANK = TankSet("paper", "every episode on the one tank of the params", lambda base: None)

# Training on "wide" tanks draws mass and power log-uniform over the same ranges (and hA, as
# TankDistribution() does): more of the small, strong tanks whose large heat rise per step
# makes the last pulses hardest. Measured in one run each, lr 2e-3 / 15M steps, on 1,000 pairs
# from TankDistribution(): regret 0.14% -> 0.09% of mean |R*|, per-pair p95 2.7% -> 1.7%; on the
# paper tank 1.75% -> 1.16%. The held-out evaluation stays on TankDistribution() itself.
TRAINING_LOG_UNIFORM = ("loss_w_per_k", "mass_kg", "power_on_w")

WIDE = TankSet(
    "wide",
    "a tank per episode from jaxheat.TankDistribution() (mass 30-300 kg, hA 0.5-150 W/K, 1-6 kW, ambient 0-30 C)",
    lambda base: TankDistribution(),
    training_log_uniform=TRAINING_LOG_UNIFORM,
    evaluate_note=" on a tank each from jaxheat.TankDistribution()",
)


# The home plants of the plant scenarios (daily-* and tariff-*): the home tank's shape. The
# scenario's own params function puts the home tank's volume, loss and element on them.
HOME_NODES, HOME_HEIGHT_M = 12, 1.2


def stratified_home():
    """A 12-node stratified tank, 1.2 m tall, its one element near the bottom and its
    thermostat sensor at a quarter of the height (jaxheat.plants.stratified)."""
    from jaxheat.plants.stratified import StratifiedParams

    return StratifiedParams(nodes=HOME_NODES, height_m=HOME_HEIGHT_M)


def heat_pump_home(params_type=None):
    """A heat pump water heater on that tank at 120 s steps, a 500 W compressor at a nominal
    COP of 3.5 (jaxheat.plants.heatpump); ``params_type``: HeatPumpModeParams for three actions."""
    from jaxheat.plants.heatpump import HeatPumpParams

    return (params_type or HeatPumpParams)(nodes=HOME_NODES, height_m=HOME_HEIGHT_M, dt_s=120.0)

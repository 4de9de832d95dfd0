"""The built-in tank sets: one tank (the params'), or a wide distribution of tanks."""

from __future__ import annotations

from jaxheat.params import TankDistribution
from jaxheat.scenarios.base import TankSet

ONE_TANK = TankSet("paper", "every episode on the one tank of the params", lambda base: None)

# Training on "wide" tanks draws mass and power log-uniform over the same ranges (and hA, as
# TankDistribution() does): more of the small, strong tanks whose large heat rise per step
# makes the last pulses hardest. Measured in one run each, lr 2e-3 / 15M steps, on 1,000 pairs
# from TankDistribution(): regret 0.14% -> 0.09% of mean |R*|, per-pair p95 2.7% -> 1.7%; on the
# paper tank 1.75% -> 1.16%. The held-out evaluation stays on TankDistribution() itself.
TRAINING_LOG_UNIFORM = ("loss_w_per_k", "mass_kg", "power_on_w")

WIDE = TankSet("wide", "a tank per episode from jaxheat.TankDistribution() (mass 30-300 kg, hA 0.5-150 W/K, "
                       "1-6 kW, ambient 0-30 C)",
               lambda base: TankDistribution(), training_log_uniform=TRAINING_LOG_UNIFORM,
               evaluate_note=" on a tank each from jaxheat.TankDistribution()")

"""Controllers: all share ``act(params, state, key)`` and ``prepare(params, num_steps)``."""

from jaxheat.controllers.base import (ActionSequence, BangBang, CheapestSteps, Constant, Controller, JustInTime, LatestStart,
                                     Informed, PlanWith,
                                     Stateless, Thermostat, batched_act)
from jaxheat.controllers.host import HostPolicy
from jaxheat.controllers.mpc import ForecastMPC
from jaxheat.controllers.optimal import Optimal

__all__ = ["ActionSequence", "BangBang", "CheapestSteps", "Constant", "Controller", "ForecastMPC", "HostPolicy", "Informed", "JustInTime", "LatestStart", "Optimal", "PlanWith", "Stateless",
           "Thermostat", "batched_act"]

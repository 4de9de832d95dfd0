"""Evaluation: the one evaluator every controller runs through, sweeps, the comfort-matched
thermostat and the side-by-side with OCHRE.

* :mod:`~jaxheat.evaluation.evaluator`: :func:`evaluate` and :class:`Evaluation`;
* :mod:`~jaxheat.evaluation.sweeps`: the paper's sweeps and grids;
* :mod:`~jaxheat.evaluation.comfort`: the comfort-matched thermostat;
* :mod:`~jaxheat.evaluation.versus_ochre`: our plants beside NREL's OCHRE.

``evaluate`` and ``Evaluation`` load on first use.
"""

from __future__ import annotations

import importlib

__all__ = ["Evaluation", "evaluate"]


def __getattr__(name: str):
    if name in __all__:
        value = getattr(importlib.import_module("jaxheat.evaluation.evaluator"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'jaxheat.evaluation' has no attribute {name!r}")

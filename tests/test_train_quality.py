"""The issue's quality promise, end to end: the default config trains to the target.

About 65 s on 2 CPU cores, so it is marked slow (``make test-all``); it guards the defaults
(features, schedule, scales) as a whole. ``tests/test_quality.py`` keeps a short quality test
of every scenario in the fast tier.
"""

import numpy as np
import pytest

import jaxheat
from jaxheat.controllers import Optimal
from jaxheat.evaluation.evaluator import evaluate
from train import PPOConfig
from train.loop import held_out_tasks, train_run


@pytest.mark.slow
def test_default_config_reaches_the_quality_target(tmp_path):
    config = PPOConfig()
    final = train_run(config, tmp_path / "run", progress=False)
    result = final["seeds"][0]
    optimum = evaluate(Optimal(), jaxheat.HeaterParams(), held_out_tasks(config.eval_tasks), with_optimum=False)
    assert result["regret_mean"] <= 0.02 * float(np.mean(np.abs(optimum["episode_return"])))
    assert result["on_target_rate"] >= 0.98
    assert result["canonical_on_steps"] == [17] * 5

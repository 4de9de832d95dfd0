"""Scoring any Python policy (or a Stable-Baselines3 model) with the one evaluator (issue #14)."""

import re

import jax
import numpy as np
import pytest

import jaxheat
from jaxheat.controllers import BangBang, HostPolicy
from jaxheat.evaluation.evaluator import evaluate


def numpy_bang_bang(obs):
    """The paper's baseline written against the Gymnasium observation, with no hysteresis state."""
    return (obs[:, 0] < obs[:, 1]).astype(np.int64)


def test_a_python_function_is_scored_like_a_jax_controller():
    params = jaxheat.HeaterParams()
    tasks = jaxheat.TaskDistribution().sample(jax.random.key(0), (50,))
    ours = evaluate(HostPolicy(numpy_bang_bang), params, tasks)
    rule = evaluate(BangBang(band_c=0.0), params, tasks)  # T < target: on, else off
    np.testing.assert_array_equal(ours["on_steps"], rule["on_steps"])
    np.testing.assert_array_equal(ours["regret"], rule["regret"])


class FakeSB3Model:
    """What Stable-Baselines3's predict looks like: (actions, state) for a batch of observations."""

    def __init__(self):
        self.calls = 0

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        assert deterministic
        self.calls += 1
        steps_left, heat_c = observation[:, 3], observation[:, 1] - observation[:, 0]
        return (heat_c > 3.0 * steps_left).astype(np.int64), None


def test_an_sb3_style_model_gets_a_regret_and_is_only_asked_about_unfinished_episodes():
    model = FakeSB3Model()
    tasks = jaxheat.Task(20.0, 60.0, np.array([10, 30]))
    ev = evaluate(HostPolicy.from_sb3(model), jaxheat.HeaterParams(), tasks)
    assert model.calls == 1 + 30  # the probe, then one call per step (the padding is never asked)
    assert ev["regret"].shape == (2,) and np.all(ev["regret"] >= -1e-6)


def test_a_real_sb3_model_if_installed():
    sb3 = pytest.importorskip("stable_baselines3")
    import gymnasium as gym

    model = sb3.PPO(
        "MlpPolicy", gym.make("jaxheat/ImmersionHeater-v0"), n_steps=64, batch_size=32, seed=0, device="cpu"
    )
    model.learn(64)
    ev = evaluate(HostPolicy.from_sb3(model), jaxheat.HeaterParams(), jaxheat.Task(20.0, 60.0, 30))
    assert np.isfinite(ev["regret"]).all()


@pytest.mark.parametrize(
    "fn, message",
    [
        (lambda obs: np.zeros(3), "one action per observation row"),
        (lambda obs: np.full(len(obs), 2), "actions 0 (off) or 1 (on)"),
        (42, "needs a callable"),
    ],
)
def test_policies_that_return_the_wrong_thing_fail_at_construction(fn, message):
    with pytest.raises((TypeError, ValueError), match=re.escape(message)):
        HostPolicy(fn)


class PlainObject:
    def act(self, obs):
        return 1

    def prepare(self, params, num_steps):
        return self


@pytest.mark.parametrize(
    "controller, message",
    [
        (PlainObject(), "has act and prepare but is not a JAX pytree"),
        (FakeSB3Model(), "looks like a Stable-Baselines3 model: wrap it with jaxheat.controllers.HostPolicy.from_sb3"),
        (numpy_bang_bang, "is not a controller"),
    ],
)
def test_things_that_are_not_controllers_get_an_explanation(controller, message):
    with pytest.raises(TypeError, match=message) as err:
        evaluate(controller, jaxheat.HeaterParams(), jaxheat.Task())
    assert "HostPolicy(fn)" in str(err.value)


def test_ucb_and_host_policies_do_not_plan_for_the_evaluators_padding():
    seen = []

    def record(obs):
        seen.append(len(obs))
        return LatestStartNumpy()(obs)

    evaluate(HostPolicy(record), jaxheat.HeaterParams(), jaxheat.Task(20.0, 60.0, 5), with_optimum=False)
    assert seen[1:] == [1] * 5  # one real episode, though the batch is padded to a block of 16


class LatestStartNumpy:
    def __call__(self, obs):
        return (obs[:, 1] - obs[:, 0] > 3.0 * (obs[:, 3] - 1)).astype(np.int64)


def test_a_host_function_that_fails_mid_run_is_reported_as_its_own_error():
    import jax

    from jaxheat.core.params import HeaterParams
    from jaxheat.core.tasks import TaskDistribution
    from jaxheat.evaluation.evaluator import evaluate

    calls = []

    def flaky(obs):
        calls.append(len(obs))
        if len(calls) > 5:  # the probe and a few steps pass
            raise ZeroDivisionError("the sensor bus is gone")
        return (obs[:, 0] < obs[:, 1]).astype(int)

    policy = HostPolicy(flaky)
    with pytest.raises(
        RuntimeError,
        match="HostPolicy failed during the rollout: its host code raised ZeroDivisionError: the sensor bus is gone",
    ):
        evaluate(policy, HeaterParams(), TaskDistribution().sample(jax.random.key(0), (4,)), with_optimum=False)


def test_an_exported_policy_on_numpy_acts_as_its_jax_checkpoint(tmp_path):
    """``HostPolicy.from_numpy`` (``--controller exported``): the export of a PPO checkpoint
    makes the checkpoint's decisions, and it carries the checkpoint's training domain."""
    from jaxheat.policy.deploy import NumpyPolicy, export_policy
    from tests.corpus import cases
    from train.checkpoint import load_policy

    checkpoint = load_policy(cases.POLICIES / "paper.msgpack")
    exported = HostPolicy.from_numpy(NumpyPolicy.load(export_policy(checkpoint, tmp_path / "paper.npz")))
    assert exported.features == checkpoint.features and exported.obs_width == 4
    params = jaxheat.HeaterParams()
    tasks = jaxheat.TaskDistribution().sample(jax.random.key(3), (40,))
    ours, theirs = evaluate(exported, params, tasks), evaluate(checkpoint, params, tasks)
    np.testing.assert_array_equal(ours["on_steps"], theirs["on_steps"])
    np.testing.assert_array_equal(ours["episode_return"], theirs["episode_return"])
    with pytest.raises(ValueError, match="outside its training domain: it was trained on one tank"):
        evaluate(exported, params.replace(mass_kg=80.0), tasks)

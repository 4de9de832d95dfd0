"""The NumPy-only policy: what it refuses at load time and at act time (issue #14), and the
history a policy on the past draws keeps for itself (issue #23)."""

import json

import numpy as np
import pytest

from jaxheat.episode.reference import ReferenceHeaterEnv
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.policy.deploy import FORMAT, NumpyPolicy, export_policy

rng = np.random.default_rng(0)


def _arrays(**changes):
    arrays = {
        "format": np.array(FORMAT),
        "features": np.array("physics"),
        "obs_center": np.array([40.0, 60.0, 20.0, 60.0], np.float32),
        "obs_scale": np.array([15.0, 15.0, 10.0, 30.0], np.float32),
        "loss_factor": np.array(0.0574),
        "heat_rise_c": np.array(3.27),
        "kernel_0": rng.normal(size=(8, 16)).astype(np.float32),
        "bias_0": np.zeros(16, np.float32),
        "kernel_1": rng.normal(size=(16, 2)).astype(np.float32),
        "bias_1": np.zeros(2, np.float32),
    }
    arrays.update(changes)
    return {k: v for k, v in arrays.items() if v is not None}


def _save(tmp_path, **changes):
    path = tmp_path / "policy.npz"
    np.savez(path, **_arrays(**changes))
    return path


def test_a_well_formed_export_loads_and_acts(tmp_path):
    policy = NumpyPolicy.load(_save(tmp_path))
    assert policy.act([20.0, 60.0, 20.0, 30.0]) in (0, 1)
    assert policy.act(np.zeros((5, 4)) + [20.0, 60.0, 20.0, 30.0]).shape == (5,)


@pytest.mark.parametrize(
    "changes, message",
    [
        (
            dict(kernel_0=np.zeros((4, 16), np.float32)),
            "kernel_0 of shape (4, 16) and bias_0 of shape (16,) do not follow a layer of width 8",
        ),
        (dict(bias_1=np.zeros(3, np.float32)), "bias_1 of shape (3,)"),
        (dict(kernel_1=np.zeros((16, 5), np.float32), bias_1=np.zeros(5, np.float32)), "must give 2 logits"),
        (dict(kernel_0=np.zeros(8, np.float32)), "kernel_0 must have 2 dimensions"),
        (dict(obs_scale=np.array([1.0, 0.0, 1.0, 1.0], np.float32)), "obs_scale must be > 0"),
        (dict(obs_center=np.zeros(3, np.float32)), "obs_center must have shape (4,)"),
        (dict(kernel_1=np.full((16, 2), np.nan, np.float32)), "kernel_1 must be finite"),
        (dict(loss_factor=np.array(np.inf)), "loss_factor must be finite"),
        (dict(bias_1=None), "lacks the array 'bias_1'"),
        (dict(heat_rise_c=None), "lacks the array 'heat_rise_c'"),
        (dict(format=np.array("something/else")), "is not a jaxheat policy export"),
        (dict(features=np.array("fourier")), "features must be one of"),
    ],
)
def test_damaged_exports_are_refused_at_load_time_naming_the_array(tmp_path, changes, message):
    with pytest.raises(ValueError, match="policy") as err:
        NumpyPolicy.load(_save(tmp_path, **changes))
    assert message in str(err.value)


def test_files_that_are_not_exports_give_a_clear_error(tmp_path):
    not_zip = tmp_path / "policy.npz"
    not_zip.write_bytes(b"PK\x03\x04 this is not really a zip file")
    with pytest.raises(ValueError, match="cannot read policy"):
        NumpyPolicy.load(not_zip)
    truncated = _save(tmp_path)
    truncated.write_bytes(truncated.read_bytes()[:200])
    with pytest.raises(ValueError, match="policy"):
        NumpyPolicy.load(truncated)
    with pytest.raises(ValueError, match="cannot read policy"):
        NumpyPolicy.load(tmp_path / "missing.npz")
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, **_arrays(kernel_0=np.array([object()], dtype=object)))
    with pytest.raises(ValueError, match="policy"):
        NumpyPolicy.load(pickled)


@pytest.mark.parametrize("obs", [[np.nan, 60.0, 20.0, 30.0], [20.0, 60.0, np.inf, 30.0]])
def test_non_finite_observations_are_refused_not_answered_with_off(tmp_path, obs):
    policy = NumpyPolicy.load(_save(tmp_path))
    with pytest.raises(ValueError, match="observations must be finite"):
        policy.act(obs)
    with pytest.raises(ValueError, match="last axis 4"):
        policy.act([20.0, 60.0, 20.0])


def test_an_export_carries_its_spec_and_older_formats_still_load(tmp_path):
    import json

    from jaxheat.policy.deploy import NumpyPolicy, export_policy
    from tests.corpus.cases import POLICIES
    from train.checkpoint import load_policy

    for name, information in (("paper", "present"), ("tariff", "forecast"), ("daily", "oracle"), ("wide", "present")):
        policy = load_policy(POLICIES / f"{name}.msgpack")  # format-2 checkpoints of the corpus
        path = export_policy(policy, tmp_path / f"{name}.npz")
        loaded = NumpyPolicy.load(path)
        assert loaded.spec["spec_version"] == 3 and loaded.information == information
        assert loaded.spec["feature_spec"]["name"] == policy.features
        assert loaded.spec["feature_spec"]["inputs"] == loaded.kernels[0].shape[0]
        assert loaded.domain["scenario"] == policy.scenario and loaded.domain["tanks"] == policy.tanks
        assert loaded.spec["history"] is None
        # a format-2 file (no spec) loads as before, with an unknown domain
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files if k != "spec"}
        arrays["format"] = np.array("jaxheat-policy/2")
        old = tmp_path / f"{name}-2.npz"
        np.savez(old, **arrays)
        assert NumpyPolicy.load(old).domain is None
    with np.load(path) as data:
        broken = {k: data[k] for k in data.files}
    broken["spec"] = np.array("{not json")
    np.savez(tmp_path / "broken.npz", **broken)
    with pytest.raises(ValueError, match="spec is not JSON"):
        NumpyPolicy.load(tmp_path / "broken.npz")
    assert json.loads(str(np.load(path)["spec"]))["domain"]["tanks"] == "wide"


def test_a_history_policy_keeps_its_own_history_and_acts_as_the_jax_policy_over_a_week(tmp_path):
    """Open loop on the JAX run's sensor and draws: the same actions; closed loop, the NumPy
    policy driving the tank for the week: at least 99.9% of the JAX policy's own actions."""
    import jax

    from jaxheat import scenarios
    from jaxheat.controllers.ppo import PPOPolicy
    from jaxheat.policy.networks import init_network, make_network
    from jaxheat.scenarios import daily
    from jaxheat.world.draws import vdi_week
    from train.config import PPOConfig

    config = PPOConfig(scenario="weeks", hidden=(32,))
    weeks = scenarios.make("weeks")
    params = weeks.params()
    network = make_network(config, params, weeks.observation, weeks.episode)
    policy = PPOPolicy.from_config(init_network(network, jax.random.key(5)), config, params)
    path = export_policy(policy, tmp_path / "history.npz")
    numpy_policy = NumpyPolicy.load(path)
    assert numpy_policy.observation == weeks.observation  # the export says what it reads
    draws = vdi_week(region=7, season="U")
    task = daily.day_tasks(draws[None])
    ev = evaluate(policy, params, task, trajectory=True, with_optimum=False, **weeks.specs)
    temps, actions = np.asarray(ev.trajectory["temp_c"][0]), np.asarray(ev.trajectory["action"][0])
    assert 0.05 < actions.mean() < 0.95  # it acts on what it sees
    numpy_policy.reset_history()
    open_loop = [numpy_policy.step(float(temps[t]), float(draws[t - 1]) if t else 0.0) for t in range(draws.size)]
    assert np.array_equal(open_loop, actions)
    # closed loop on the NumPy reference tank (float64: the temperatures drift ~1e-4 degC from XLA's)
    phys = {
        name: float(getattr(params, name))
        for name in ("mass_kg", "h_w_per_m2_k", "area_m2", "power_on_w", "tap_c", "dt_s", "max_temp_c")
    }
    tank = ReferenceHeaterEnv(
        t0_c=55.0, target_c=45.0, deadline_steps=draws.size, draw_l=draws, continuing=True, **phys
    )
    tank.reset(seed=0)
    numpy_policy.reset_history()
    closed = []
    for t in range(draws.size):
        closed.append(numpy_policy.step(float(tank.temp), float(draws[t - 1]) if t else 0.0))
        tank.step(closed[-1])
    assert np.mean(np.asarray(closed) == actions) >= 0.999
    with pytest.raises(ValueError, match="litres_since_last must be >= 0"):
        numpy_policy.step(50.0, -1.0)
    assert (
        export_policy(policy, tmp_path / "again.npz")
        and json.loads(str(np.load(tmp_path / "again.npz")["spec"]))["history"]["bin_steps"] == 15
    )

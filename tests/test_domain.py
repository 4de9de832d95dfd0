"""A policy's training domain (jaxheat.policy.domain): refused outside it with the reason and the fix,
run with a warning and a note when allowed, on the JAX side and in the NumPy deployment."""

import json
import shutil
import warnings

import jax
import numpy as np
import pytest

from jaxheat import scenarios
from jaxheat.apps.cli import main
from jaxheat.core.params import PARAM_FIELDS, HeaterParams
from jaxheat.core.tasks import TankDistribution, TaskDistribution
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.policy.deploy import NumpyPolicy, export_policy
from jaxheat.policy.domain import outside_domain
from tests.corpus import cases
from train.checkpoint import load_policy

TASKS = TaskDistribution().sample(jax.random.key(1), (8,))


@pytest.fixture(scope="module")
def paper_policy():
    return load_policy(cases.POLICIES / "paper.msgpack")


@pytest.fixture(scope="module")
def wide_policy():
    return load_policy(cases.POLICIES / "wide.msgpack")


def test_a_one_tank_policy_is_refused_on_another_tank_with_the_reason_and_the_fix(paper_policy):
    evaluate(paper_policy, HeaterParams(), TASKS)  # its own tank
    evaluate(paper_policy, HeaterParams(mass_kg=50.5), TASKS)  # within 2%
    with pytest.raises(
        ValueError,
        match=r"loss_factor = 0.04302, here loss_factor = 0.02689 \(more than 2% off\).*"
        r"--tanks wide.*--allow-outside-domain",
    ):
        evaluate(paper_policy, HeaterParams(mass_kg=80.0), TASKS)
    with pytest.raises(ValueError, match="ambient_c = 20, here 10"):
        evaluate(paper_policy, HeaterParams(ambient_c=10.0), TASKS)


@pytest.mark.parametrize("scenario", ["tariff", "daily"])
def test_a_policy_is_refused_on_another_scenarios_reward(paper_policy, scenario):
    with pytest.raises(ValueError, match="trained for scenario 'paper' with"):
        evaluate(paper_policy, scenarios.make(scenario).params(), TASKS)


def test_allowed_outside_the_domain_it_warns_and_the_result_says_so(paper_policy):
    with pytest.warns(UserWarning, match="outside its training domain"):
        ev = evaluate(paper_policy, HeaterParams(mass_kg=80.0), TASKS, allow_outside_domain=True)
    assert "loss_factor" in ev.outside_domain and ev.summary()["outside_domain"] == ev.outside_domain
    assert evaluate(paper_policy, HeaterParams(), TASKS).outside_domain is None


def test_a_tank_set_policy_runs_inside_its_ranges_and_not_beyond(wide_policy):
    tanks = TankDistribution().sample(jax.random.key(3), (8,), base=HeaterParams())
    assert evaluate(wide_policy, tanks, TASKS).outside_domain is None
    with pytest.raises(ValueError, match=r"mass_kg in \[30, 300\], here mass_kg = 500"):
        evaluate(wide_policy, HeaterParams(mass_kg=500.0), TASKS)
    batch = tanks.replace(power_on_w=np.where(np.arange(8) < 3, 9000.0, np.asarray(tanks.power_on_w)))
    with pytest.raises(ValueError, match="in 3 of 8 tanks"):
        evaluate(wide_policy, batch, TASKS)


def test_the_command_line_refuses_and_allows_with_the_flag(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(cases.POLICIES / "paper.msgpack", run / "checkpoint.msgpack")
    args = [
        "evaluate",
        "--controller",
        "ppo",
        "--checkpoint",
        str(run),
        "--n-tasks",
        "8",
        "--no-progress",
        "--param",
        "mass_kg=80",
    ]
    with pytest.raises(SystemExit, match="error: PPOPolicy would act outside its training domain"):
        main(args)
    out = tmp_path / "summary.json"
    assert main(args + ["--allow-outside-domain", "--out", str(out)]) == 0
    assert "warning: the controller runs outside its training domain" in capsys.readouterr().err
    assert "loss_factor" in json.loads(out.read_text())[0]["outside_domain"]


def test_the_exported_policy_checks_the_tank_it_is_given(tmp_path, wide_policy):
    path = export_policy(wide_policy, tmp_path / "policy.npz")
    policy = NumpyPolicy.load(path)
    assert policy.domain["tank_range"]["mass_kg"] == [30.0, 300.0]
    obs = [40.0, 60.0, 20.0, 30.0]
    home = HeaterParams(mass_kg=150.0, h_w_per_m2_k=2.0, power_on_w=3000.0, ambient_c=18.0)
    inside = {name: float(getattr(home, name)) for name in PARAM_FIELDS}
    assert policy.act(obs, tank=inside) in (0, 1)
    with pytest.raises(ValueError, match="power_on_w in \\[1000, 6000\\], here power_on_w = 1.2e\\+04"):
        policy.act(obs, tank=dict(inside, power_on_w=12000.0))
    lenient = NumpyPolicy.load(path, allow_outside_domain=True)
    with pytest.warns(UserWarning, match="outside its training domain"):
        lenient.act(obs, tank=dict(inside, power_on_w=12000.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # each distinct tank warns once
        lenient.act(obs, tank=dict(inside, power_on_w=12000.0))


def test_loading_a_checkpoint_as_an_export_says_how_to_export_it():
    with pytest.raises(ValueError, match="jaxheat export --checkpoint") as err:
        NumpyPolicy.load(cases.POLICIES / "paper.msgpack")
    assert "pickle" not in str(err.value)


def test_a_domain_that_does_not_say_checks_nothing():
    assert outside_domain(None, HeaterParams(mass_kg=500.0)) is None
    trained = {
        "scenario": "paper",
        "tanks": "paper",
        "params": {"mass_kg": 50.0, "ambient_c": 20.0, "beta_per_c": 0.03},
    }
    assert outside_domain(trained, HeaterParams(mass_kg=500.0)) is None  # no tank_range entry: from before it
    assert "beta_per_c" in outside_domain(trained, HeaterParams(beta_per_c=0.1))

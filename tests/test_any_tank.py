"""Any tank: the tank distribution, per-episode tanks in training, policies that read the
tank at act time, and the CLI path train --tanks wide -> evaluate on a given tank."""

import json

import jax
import numpy as np
import pytest

import jaxheat
from jaxheat.apps.cli import main
from jaxheat.controllers import LatestStart, Optimal, PlanWith
from jaxheat.controllers.ppo import PPOPolicy
from jaxheat.core.params import validate_params
from jaxheat.core.tasks import TankDistribution
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.policy.deploy import NumpyPolicy, export_policy
from jaxheat.policy.features import tank_constants
from jaxheat.policy.networks import init_network, make_network
from train import PPOConfig
from train.checkpoint import load_policy
from train.loop import held_out_tasks
from train.trainer import make_trainer


def test_wide_tanks_lie_in_their_ranges_and_are_valid():
    tanks = TankDistribution().sample(jax.random.key(0), (20_000,))
    validate_params(tanks)
    loss = np.asarray(tanks.h_w_per_m2_k * tanks.area_m2)
    assert 0.5 <= loss.min() and loss.max() <= 150.0
    assert abs(np.median(loss) - np.sqrt(0.5 * 150.0)) < 1.0  # log-uniform: the median is the geometric mean
    for name, (lo, hi) in (
        ("mass_kg", (30, 300)),
        ("power_on_w", (1000, 6000)),
        ("ambient_c", (0, 30)),
        ("eta", (0.8, 1.0)),
    ):
        values = np.asarray(getattr(tanks, name))
        assert lo <= values.min() and values.max() <= hi and values.std() > 0
    assert np.all(np.asarray(tanks.dt_s) == 120.0)


def test_log_uniform_fields_are_denser_at_the_low_end():
    uniform = np.asarray(TankDistribution().sample(jax.random.key(2), (20_000,)).mass_kg)
    log = np.asarray(TankDistribution(log_uniform=("mass_kg",)).sample(jax.random.key(2), (20_000,)).mass_kg)
    assert 30.0 <= log.min() and log.max() <= 300.0
    assert abs(np.median(log) - np.sqrt(30.0 * 300.0)) < 3.0 and abs(np.median(uniform) - 165.0) < 3.0


def test_the_paper_preset_is_the_paper_tank():
    tank = TankDistribution.paper().sample(jax.random.key(1), (3,))
    np.testing.assert_allclose(tank.loss_factor, float(jaxheat.HeaterParams().loss_factor), rtol=1e-6)
    np.testing.assert_allclose(tank.heat_rise_c, float(jaxheat.HeaterParams().heat_rise_c), rtol=1e-6)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(mass_kg=(300.0, 30.0)), "mass_kg"),
        (dict(loss_w_per_k=(0.0, 5.0)), "loss_w_per_k"),
        (dict(eta=(0.5, 1.2)), "eta"),
        (dict(ambient_c=(float("nan"), 3.0)), "ambient_c"),
        (dict(power_on_w=5), "power_on_w"),
        (dict(log_uniform=("eta",)), "log_uniform"),
    ],
)
def test_bad_tank_ranges_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"TankDistribution.{field}"):
        TankDistribution(**kwargs)


def test_an_unstable_extreme_tank_is_refused_for_its_dt():
    with pytest.raises(ValueError, match="lightest, leakiest, strongest tank"):
        TankDistribution(mass_kg=(1.0, 10.0)).check_base(jaxheat.HeaterParams(dt_s=1800.0, mass_kg=300.0))


def test_the_wide_tanks_lie_inside_the_plausibility_bounds():
    """The extremes of jaxheat.TankDistribution() at the paper's dt pass validate_params."""
    tanks = TankDistribution()
    for mass in tanks.mass_kg:
        for loss in tanks.loss_w_per_k:
            for power in tanks.power_on_w:
                for ambient in tanks.ambient_c:
                    jaxheat.validate_params(
                        jaxheat.HeaterParams(mass_kg=mass, h_w_per_m2_k=loss / 1.5, power_on_w=power, ambient_c=ambient)
                    )


@pytest.mark.slow  # test budget: the vector env test draws a tank per episode in the fast tier
def test_training_draws_a_tank_per_env_and_a_new_one_at_each_reset():
    config = PPOConfig(tanks="wide", num_envs=64, num_steps=32, total_timesteps=64 * 32 * 20)
    fns = make_trainer(config)
    runner = jax.jit(fns.init)(jax.random.key(0))
    first = np.asarray(runner.env_state.env_state.params.mass_kg)
    assert first.shape == (64,) and len(np.unique(first)) == 64
    runner, metrics = jax.jit(fns.run_chunk)(runner)
    later = np.asarray(runner.env_state.env_state.params.mass_kg)
    assert np.mean(later != first) > 0.9  # 640 steps: every env has finished episodes (D <= 90)
    assert np.all(np.isfinite(metrics["episode_return"]))
    assert config.features == "tank" and PPOConfig().features == "physics"


def tank_policy():
    config = PPOConfig(tanks="wide")
    network = make_network(config)
    return PPOPolicy.from_config(init_network(network, jax.random.key(3)), config)


@pytest.mark.slow  # test budget: test_train.py checks the NumPy export in the fast tier
def test_numpy_export_acts_like_the_policy_on_every_tank(tmp_path):
    policy = tank_policy()
    tanks = TankDistribution().sample(jax.random.key(5), (256,))
    tasks = jaxheat.TaskDistribution().sample(jax.random.key(6), (256,))
    state, obs = jaxheat.reset(jax.random.key(0), tanks, tasks)
    logits = policy.logits(tanks, state)
    exported = NumpyPolicy.load(export_policy(policy, tmp_path / "p.npz"))
    tank = {name: np.asarray(getattr(tanks, name)) for name in jaxheat.core.params.PARAM_FIELDS}
    np.testing.assert_allclose(exported.logits(np.asarray(obs), tank=tank), np.asarray(logits), atol=2e-5)
    with pytest.raises(ValueError, match="give the tank"):
        exported.act(np.asarray(obs[0]))


def test_the_policy_reads_the_episode_tank_not_a_stored_one():
    policy = tank_policy()
    task = jaxheat.Task(20.0, 60.0, 40)
    a = jaxheat.HeaterParams()
    b = a.replace(mass_kg=250.0, power_on_w=1500.0)
    state, _ = jaxheat.reset(jax.random.key(0), a, task)
    assert not np.allclose(policy.logits(a, state), policy.logits(b, state))
    assert [float(c) for c in tank_constants(b)] != [float(c) for c in tank_constants(a)]


def test_a_precomputed_optimum_gives_the_same_regret():
    tanks = TankDistribution().sample(jax.random.key(7), (12,))
    tasks = jaxheat.TaskDistribution().sample(jax.random.key(8), (12,))
    optimum = evaluate(Optimal(), tanks, tasks, with_optimum=False)
    direct = evaluate(LatestStart(), tanks, tasks)
    reused = evaluate(LatestStart(), tanks, tasks, optimum=optimum)
    np.testing.assert_array_equal(direct["regret"], reused["regret"])
    with pytest.raises(ValueError, match="batch shape"):
        evaluate(
            LatestStart(), jax.tree.map(lambda x: x[:5], tanks), jax.tree.map(lambda x: x[:5], tasks), optimum=optimum
        )


@pytest.mark.slow  # test budget: PlanWith planning priced tasks with its own tank is fast in test_optimal_signals
def test_plan_with_the_true_params_is_the_controller_itself_and_with_wrong_ones_worse():
    true = jaxheat.HeaterParams(mass_kg=120.0, h_w_per_m2_k=2.0, power_on_w=3000.0)
    tasks = held_out_tasks(200)
    exact = evaluate(Optimal(), true, tasks)
    same = evaluate(PlanWith(Optimal(), true), true, tasks, optimum=exact)
    np.testing.assert_array_equal(same["episode_return"], exact["episode_return"])
    wrong = evaluate(PlanWith(Optimal(), true.replace(power_on_w=4000.0)), true, tasks, optimum=exact)
    assert wrong["regret"].mean() > 0
    with pytest.raises(ValueError, match="one tank"):
        PlanWith(Optimal(), TankDistribution().sample(jax.random.key(0), (2,)))


@pytest.mark.slow  # 20 s; the corpus and the wide quality runs cover the path
def test_cli_train_wide_then_evaluate_and_deploy_on_a_given_tank(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert (
        main(
            [
                "train",
                "--tanks",
                "wide",
                "--total-timesteps",
                "8192",
                "--chunk-updates",
                "1",
                "--eval-tasks",
                "20",
                "--runs-dir",
                str(runs),
                "--name",
                "w",
                "--no-progress",
            ]
        )
        == 0
    )
    assert json.loads((runs / "w" / "config.json").read_text())["features"] == "tank"
    capsys.readouterr()
    assert (
        main(
            [
                "evaluate",
                "--controller",
                "ppo",
                "--checkpoint",
                str(runs / "w"),
                "--param",
                "mass_kg=120",
                "--param",
                "h_w_per_m2_k=2",
                "--n-tasks",
                "30",
                "--no-progress",
            ]
        )
        == 0
    )
    assert "regret" in capsys.readouterr().out
    assert (
        main(
            [
                "evaluate",
                "--controller",
                "latest-start",
                "--tanks",
                "wide",
                "--n-tasks",
                "30",
                "--no-progress",
                "--out",
                str(tmp_path / "e.csv"),
            ]
        )
        == 0
    )
    assert "mass_kg" in (tmp_path / "e.csv").read_text().splitlines()[0]
    policy = load_policy(runs / "w")
    assert policy.features == "tank"
    assert main(["export", "--checkpoint", str(runs / "w"), "--out", str(tmp_path / "w.npz")]) == 0
    tank = dict(jaxheat.core.params.HeaterParams().__dict__)
    action = NumpyPolicy.load(tmp_path / "w.npz").act(
        [20.0, 60.0, 20.0, 30.0], tank={k: float(v) for k, v in tank.items() if not isinstance(v, str)}
    )  # not draw_information
    assert action in (0, 1)


@pytest.mark.slow
def test_the_general_policy_meets_its_targets_on_held_out_tanks(tmp_path):
    """The README's `jaxheat train --tanks wide --total-timesteps 15e6 --learning-rate 3e-3`
    (about 3 minutes on 2 cores): regret <= 0.5% of mean |R*| and below latest-start on 1,000
    held-out (tank, task) pairs, on_target within 0.01 of the optimum's."""
    from train.loop import train_run

    config = PPOConfig(tanks="wide", total_timesteps=15_000_000, learning_rate=3e-3)
    train_run(config, tmp_path / "run", progress=False)
    policy = load_policy(tmp_path / "run")
    tanks = TankDistribution().sample(jax.random.key(31), (1000,))
    tasks = jaxheat.TaskDistribution().sample(jax.random.key(32), (1000,))
    optimum = evaluate(Optimal(), tanks, tasks, with_optimum=False)
    scale = np.abs(optimum["episode_return"]).mean()
    ppo = evaluate(policy, tanks, tasks, optimum=optimum)
    latest = evaluate(LatestStart(), tanks, tasks, optimum=optimum)
    assert ppo["regret"].mean() / scale <= 0.005
    assert ppo["regret"].mean() < latest["regret"].mean()
    assert abs(ppo["on_target"].mean() - optimum["on_target"].mean()) <= 0.01


def test_the_vector_env_draws_a_tank_per_episode_and_steps_each_with_its_own():
    from jaxheat.apps.gym import HeaterVectorEnv
    from jaxheat.episode.reference import ReferenceHeaterEnv

    env = HeaterVectorEnv(num_envs=4, tanks="wide")
    obs, _ = env.reset(seed=1)
    assert obs.shape == (4, 7) and env.observation_space.contains(obs)
    tanks = env.episode_params
    refs = []
    for i in range(4):
        ref = ReferenceHeaterEnv()
        ref.reset(options={"tank": {k: float(getattr(tanks, k)[i]) for k in jaxheat.core.params.PARAM_FIELDS}})
        ref.temp, ref.target, ref.deadline = float(obs[i, 0]), float(obs[i, 1]), int(obs[i, 3])
        refs.append(ref)
    obs, reward, terminated, _, _ = env.step(np.ones(4, int))
    for i, ref in enumerate(refs):
        _, r, _, _, _ = ref.step(1)
        np.testing.assert_allclose(obs[i, 0], ref.temp, atol=2e-4)
        np.testing.assert_allclose(reward[i], r, atol=1e-5)
    for _ in range(100):  # every episode has ended by now (D <= 90): new tanks
        env.step(np.zeros(4, int))
    assert np.all(np.asarray(env.episode_params.mass_kg) != np.asarray(tanks.mass_kg))

import json

import jax
import numpy as np
import pytest

import jaxheat
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.policy.deploy import NumpyPolicy, export_policy
from train import PPOConfig, checkpoint, make_train
from train.loop import train_run

TINY = PPOConfig(
    total_timesteps=3 * 2 * 32 * 8,
    num_envs=32,
    num_steps=8,
    num_minibatches=4,
    update_epochs=2,
    chunk_updates=2,
    eval_tasks=16,
    eval_every_chunks=2,
    hidden=(16, 16),
)


def leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def test_same_seed_and_config_give_bit_identical_metrics():
    train = make_train(TINY)
    a_state, a_metrics = jax.jit(train)(jax.random.key(3))
    b_state, b_metrics = jax.jit(train)(jax.random.key(3))
    for x, y in zip(leaves((a_state.network, a_metrics)), leaves((b_state.network, b_metrics))):
        np.testing.assert_array_equal(x, y)
    c_state, _ = jax.jit(train)(jax.random.key(4))
    assert any(not np.array_equal(x, y) for x, y in zip(leaves(a_state.network), leaves(c_state.network)))


@pytest.mark.slow  # test budget: the corpus pins the first PPO updates bit for bit in the fast tier
def test_chunked_run_equals_the_single_jitted_train(tmp_path):
    train = make_train(TINY)
    whole, _ = jax.jit(train)(jax.random.key(TINY.seed))
    train_run(TINY, tmp_path / "run", progress=False)
    _, state_dict = checkpoint.read(tmp_path / "run")
    saved = jax.tree.leaves(state_dict["network"])
    for x, y in zip(leaves(whole.network), sorted_like(whole.network, state_dict["network"])):
        np.testing.assert_array_equal(x, y)
    assert len(saved) == len(jax.tree.leaves(whole.network))


def sorted_like(template, state_dict):
    from flax import serialization

    return leaves(serialization.from_state_dict(template, state_dict))


def test_resume_after_interruption_ends_with_the_same_parameters(tmp_path):
    train_run(TINY, tmp_path / "full", progress=False)
    out = train_run(TINY, tmp_path / "cut", progress=False, stop_after_chunks=1)
    assert out["interrupted"]
    meta, _ = checkpoint.read(tmp_path / "cut")
    assert meta["update"] == TINY.chunk_updates and not meta["finished"]
    train_run(TINY, tmp_path / "cut", resume=True, progress=False)
    _, full = checkpoint.read(tmp_path / "full")
    _, cut = checkpoint.read(tmp_path / "cut")
    for x, y in zip(jax.tree.leaves(full), jax.tree.leaves(cut)):
        np.testing.assert_array_equal(x, y)
    rows = (tmp_path / "cut" / "metrics.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + TINY.num_updates  # header + one row per update, none duplicated
    updates = [int(r.split(",")[0]) for r in rows[1:]]
    assert updates == list(range(1, TINY.num_updates + 1))
    assert json.loads((tmp_path / "cut" / "final_eval.json").read_text())["seeds"]


def test_a_finished_run_is_not_overwritten(tmp_path):
    train_run(TINY, tmp_path / "run", progress=False)
    with pytest.raises(FileExistsError, match="--resume"):
        train_run(TINY, tmp_path / "run", progress=False)


def test_bad_checkpoint_paths_give_clear_errors(tmp_path):
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint"):
        checkpoint.load_policy(tmp_path / "missing")
    train_run(TINY, tmp_path / "run", progress=False)
    for name, which in ((checkpoint.CHECKPOINT_NAME, "last"), (checkpoint.BEST_NAME, "best")):
        file = tmp_path / "run" / name
        data = file.read_bytes()
        file.write_bytes(data[: len(data) // 2])
        with pytest.raises(checkpoint.CheckpointError, match="truncated or corrupted"):
            checkpoint.load_policy(tmp_path / "run", which=which)
        flipped = bytearray(data)
        flipped[-100] ^= 0xFF
        file.write_bytes(bytes(flipped))
        with pytest.raises(checkpoint.CheckpointError, match="corrupted"):
            checkpoint.load_policy(tmp_path / "run", which=which)
    (tmp_path / "junk.msgpack").write_bytes(b"not a checkpoint")
    with pytest.raises(checkpoint.CheckpointError):
        checkpoint.load_policy(tmp_path / "junk.msgpack")


def test_exported_numpy_policy_acts_exactly_like_the_jax_policy(tmp_path):
    train_run(TINY, tmp_path / "run", progress=False)
    policy = checkpoint.load_policy(tmp_path / "run")
    path = export_policy(policy, tmp_path / "policy.npz")
    numpy_policy = NumpyPolicy.load(path)
    tasks = jaxheat.TaskDistribution().sample(jax.random.key(0), (256,))
    ev = evaluate(policy, jaxheat.HeaterParams(), tasks, trajectory=True, with_optimum=False)
    traj = ev.trajectory
    steps = traj["action"].shape[1]
    temps = traj["temp_c"][:, :steps]
    steps_left = np.asarray(tasks.deadline_steps)[:, None] - np.arange(steps)[None]
    obs = np.stack(
        [
            temps,
            np.broadcast_to(np.asarray(tasks.target_c)[:, None], temps.shape),
            np.full(temps.shape, 20.0),
            steps_left.astype(np.float32),
        ],
        -1,
    ).astype(np.float32)
    valid = traj["valid"].astype(bool)
    np.testing.assert_array_equal(numpy_policy.act(obs)[valid], traj["action"][valid])
    assert numpy_policy.act(obs[0, 0]) in (0, 1)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="num_minibatches"):
        PPOConfig(num_envs=10, num_steps=3, num_minibatches=4)
    with pytest.raises(ValueError, match="learning_rate"):
        PPOConfig(learning_rate=0.0)
    with pytest.raises(ValueError, match="unknown config key"):
        PPOConfig.from_dict({"lr": 1})


def test_loaded_critic_is_in_return_units_not_training_units(tmp_path):
    train_run(TINY, tmp_path / "run", progress=False)
    policy = checkpoint.load_policy(tmp_path / "run")
    assert policy.reward_scale == TINY.reward_scale
    state, _ = jaxheat.reset(jax.random.key(0), jaxheat.HeaterParams(), jaxheat.Task())
    module = policy._module()
    raw = module.apply(policy.network, jaxheat.observe(jaxheat.HeaterParams(), state), method=module.value)
    np.testing.assert_allclose(
        float(policy.value(jaxheat.HeaterParams(), state)), float(raw) / TINY.reward_scale, rtol=1e-6
    )


@pytest.mark.slow  # test budget
def test_learning_rate_anneals_to_zero_and_never_goes_negative():
    config = PPOConfig(**{**TINY.to_dict(), "hidden": TINY.hidden, "total_timesteps": 5 * 256 * 2 - 7})
    train = make_train(config)
    _, metrics = jax.jit(train)(jax.random.key(0))
    lr = np.asarray(metrics["learning_rate"])
    assert lr.shape == (config.num_updates,) and config.num_updates % config.chunk_updates == 0
    assert lr.min() > 0 and lr[0] == pytest.approx(config.learning_rate)
    assert np.all(np.diff(lr) < 0) and lr[-1] <= config.learning_rate / config.num_updates + 1e-9


@pytest.mark.slow  # test budget
def test_a_run_keeps_its_observation_normalisation(tmp_path):
    config = PPOConfig(**{**TINY.to_dict(), "hidden": TINY.hidden, "obs_scale": (20.0, 20.0, 20.0, 40.0)})
    train_run(config, tmp_path / "run", progress=False)
    policy = checkpoint.load_policy(tmp_path / "run")
    assert policy.obs_scale == (20.0, 20.0, 20.0, 40.0) and policy.obs_center == tuple(config.obs_center)
    numpy_policy = NumpyPolicy.load(export_policy(policy, tmp_path / "p.npz"))
    np.testing.assert_array_equal(numpy_policy.obs_scale, [20.0, 20.0, 20.0, 40.0])
    with pytest.raises(ValueError, match="obs_scale"):
        PPOConfig(obs_scale=(1.0, 0.0, 1.0, 1.0))


def test_multi_seed_run_trains_every_seed_and_each_can_be_loaded(tmp_path):
    config = PPOConfig(**{**TINY.to_dict(), "hidden": TINY.hidden, "num_seeds": 2})
    final = train_run(config, tmp_path / "run", progress=False)
    assert [s["seed_index"] for s in final["seeds"]] == [0, 1]
    a, b = (checkpoint.load_policy(tmp_path / "run", i) for i in (0, 1))
    assert any(not np.array_equal(x, y) for x, y in zip(leaves(a.network), leaves(b.network)))
    with pytest.raises(checkpoint.CheckpointError, match="seed_index"):
        checkpoint.load_policy(tmp_path / "run", 2)
    rows = (tmp_path / "run" / "metrics.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 2 * config.num_updates
    assert {r.split(",")[2] for r in rows[1:]} == {"0", "1"}  # seed_index


def test_training_keeps_each_seeds_best_validation_checkpoint_beside_the_last(tmp_path):
    """Every evaluated chunk scores each seed on the validation tasks (never the held-out
    ones); best.msgpack holds each seed's network at its best mean validation return, says
    which update that was, survives a resume, and is what a run folder loads by default."""
    import csv

    from train.loop import validation_tasks

    config = PPOConfig.from_dict(
        {**TINY.to_dict(), "total_timesteps": 6 * 2 * 32 * 8, "eval_every_chunks": 1, "num_seeds": 2}
    )
    run = tmp_path / "run"
    train_run(config, run, progress=False, stop_after_chunks=3)
    train_run(config, run, resume=True, progress=False)
    with (run / "metrics.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["eval_return"]]
    meta, _ = checkpoint.read(run / checkpoint.BEST_NAME)
    for seed in (0, 1):
        scored = [(float(r["eval_return"]), int(r["update"])) for r in rows if int(r["seed_index"]) == seed]
        assert len(scored) == 6
        best_return, best_update = max(scored, key=lambda x: (x[0], -x[1]))  # the first of equal bests
        assert meta["best_updates"][seed] == best_update and meta["best_returns"][seed] == pytest.approx(best_return)
    final = json.loads((run / "final_eval.json").read_text())
    assert [b["update"] for b in final["best"]] == meta["best_updates"]
    best, last = checkpoint.load_policy(run, 1), checkpoint.load_policy(run, 1, which="last")
    if meta["best_updates"][1] != 12:  # the best is not the last: the two networks differ
        assert not all(
            np.array_equal(a, b) for a, b in zip(jax.tree.leaves(best.network), jax.tree.leaves(last.network))
        )
    held, val = scenario_tasks(config), validation_tasks(config.eval_tasks, config)
    assert not np.array_equal(np.asarray(held.t0_c), np.asarray(val.t0_c))


def scenario_tasks(config):
    from train.loop import held_out_tasks

    return held_out_tasks(config.eval_tasks, config)


def test_comfort_scale_weighs_the_learners_comfort_and_keeps_the_policys_domain(tmp_path):
    """``comfort_scale`` rewards the learner with the comfort weights times it (what
    ``CausalOptimum.comfort_scale`` plans with); the run still records the scenario's params,
    so the policy is scored on the scenario's own reward without leaving its domain. A
    scenario without comfort terms (the paper's deadline tasks) trains bit for bit as before."""
    from jaxheat.scenarios import daily
    from train.loop import Trainer

    sizes = ("total_timesteps", "num_envs", "num_steps", "num_minibatches", "update_epochs", "chunk_updates")
    small = {**{k: getattr(TINY, k) for k in sizes}, "hidden": TINY.hidden, "scenario": "daily", "eval_tasks": 4}
    params = daily.scenario_params()
    plain = Trainer(PPOConfig.from_dict(small), params)
    heavy = Trainer(PPOConfig.from_dict({**small, "comfort_scale": 4.0}), params)
    assert plain.learner_params is params
    assert heavy.learner_params.w_comfort == pytest.approx(4 * params.w_comfort)
    assert heavy.learner_params.w_cold_l == pytest.approx(4 * params.w_cold_l)
    assert heavy.learner_params.replace(w_comfort=params.w_comfort, w_cold_l=params.w_cold_l) == params
    first = [leaves(t.chunk(t.init())[0].network) for t in (plain, heavy)]
    assert any(not np.array_equal(a, b) for a, b in zip(*first))  # the comfort terms pay 4 times as much

    run = tmp_path / "run"
    train_run(PPOConfig.from_dict({**small, "comfort_scale": 4.0}), run, progress=False, params=params)
    assert checkpoint.params_of(*checkpoint.read(run)[:1], run) == params
    policy = checkpoint.load_policy(run)
    tasks = daily.held_out_tasks(2)
    assert policy.outside_domain(params) is None
    assert np.isfinite(evaluate(policy, params, tasks, episode=daily.EPISODE).summary()["episode_return_mean"])

    paper = {**TINY.to_dict(), "hidden": TINY.hidden}
    for a, b in zip(
        *[
            leaves(
                jax.jit(make_train(PPOConfig.from_dict({**paper, "comfort_scale": s})))(jax.random.key(0))[0].network
            )
            for s in (1.0, 5.0)
        ]
    ):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("bad", [0.0, -1.0, 2e4, float("nan"), "x"])
def test_comfort_scale_out_of_range_is_refused_naming_the_field(bad):
    with pytest.raises(ValueError, match="comfort_scale"):
        PPOConfig(comfort_scale=bad)

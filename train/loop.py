"""The Python loop around jitted chunks: progress bar, metrics.csv, evaluation, checkpoints."""

from __future__ import annotations

import csv
import dataclasses
import json
import shutil
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxheat import scenarios
from jaxheat.controllers.base import check_requirements
from jaxheat.controllers.optimal import Optimal
from jaxheat.controllers.ppo import PPOPolicy
from jaxheat.core.io import atomic_write_text, folder_lock, remove_stale_temp_files, write_table
from jaxheat.core.params import HeaterParams
from jaxheat.core.tasks import Task
from jaxheat.episode.specs import ObservationSpec
from jaxheat.evaluation.evaluator import Evaluation, evaluate, regret_share
from jaxheat.policy.features import feature_set
from train import checkpoint
from train.config import BASE_DEFAULTS, PPOConfig
from train.trainer import METRIC_NAMES, make_trainer, scenario_distribution

EVAL_SEED = 10_007  # held-out tanks: a key the training never uses (the +1 of the tasks' key)
VALIDATION_SEED = 20_011  # the validation tasks (and +1: their tanks), drawn from the training distribution
# One row per update and seed. seed_index: which seed of the run (0 unless --num-seeds);
# wall_s: training seconds at the end of the update's chunk, summed over resumes; the
# eval_* columns are filled in the last row of every evaluated chunk: the validation tasks'
# (validation_tasks; before best checkpoints, the held-out tasks').
CSV_FIELDS = (
    "update",
    "env_steps",
    "seed_index",
    "wall_s",
    "steps_per_s",
    *METRIC_NAMES,
    "eval_regret",
    "eval_on_target",
    "eval_heat_wh",
    "eval_return",
)
LOSS_NAMES = ("policy_loss", "value_loss", "entropy")


class TrainingDiverged(ValueError):
    """A loss or a network parameter became NaN or infinite."""


def held_out_tasks(n: int, config: PPOConfig | None = None) -> Task:
    """The tasks of the periodic evaluation: the scenario's held-out tasks (``n`` of them;
    the paper's are drawn with a key the training never uses)."""
    return scenarios.make(BASE_DEFAULTS["scenario"] if config is None else config.scenario).held_out_tasks(n)


def validation_tasks(n: int, config: PPOConfig) -> Task:
    """The tasks of the periodic evaluation that picks the best checkpoint: ``n`` drawn from the
    scenario's training distribution with a key of their own (:data:`VALIDATION_SEED`), so
    never the held-out tasks the reports score; for a scenario that trains on a bank (of
    households, days, fortnights) they are rows of that bank, which training also sees."""
    distribution = scenarios.make(config.scenario).training_tasks()
    tasks = distribution.sample(jax.random.key(VALIDATION_SEED), (int(n),))
    return jax.tree.map(np.asarray, tasks)


def validation_tanks(config: PPOConfig, params: HeaterParams, n: int) -> HeaterParams:
    """The tanks of the validation tasks: ``params``, or one per task of the tank set (their own key)."""
    return scenarios.tank_set(config.tanks).sample(jax.random.key(VALIDATION_SEED + 1), n, params)


def held_out_tanks(config: PPOConfig, params: HeaterParams, n: int) -> HeaterParams:
    """The params of the held-out evaluation: ``params`` itself, or with a tank set that draws
    one per episode, one held-out tank per task (drawn with a key the training never uses)."""
    return scenarios.tank_set(config.tanks).sample(jax.random.key(EVAL_SEED + 1), n, params)


def has_optimum(params: HeaterParams) -> bool:
    """The exact optimum solves this plant (the one-node closed form): the regret exists."""
    try:
        check_requirements(Optimal(), params)
    except ValueError:
        return False
    return True


def evaluate_policy(
    network,
    config: PPOConfig,
    params: HeaterParams,
    tasks: Task,
    eval_params: HeaterParams | None = None,
    optimum: Evaluation | None = None,
    observation: ObservationSpec | None = None,
) -> dict:
    """Greedy-policy metrics on held-out tasks (on ``eval_params``, default ``params``; against
    ``optimum``, the optimum's Evaluation there, computed if not given) and on the paper's
    canonical case (on ``params``); ``observation``: what the policy was trained to see
    (default: its scenario's, with the information its features read)."""
    scenario = scenarios.make(config.scenario)
    if observation is None:
        observation = feature_set(config.features).with_information(scenario.observation)
    policy = PPOPolicy.from_config(network, config, params, observation, scenario.episode)
    eval_params = params if eval_params is None else eval_params
    summary = evaluate(
        policy,
        eval_params,
        tasks,
        optimum=optimum,
        with_optimum=True if optimum is not None else has_optimum(eval_params),
        episode=scenario.episode,
        observation=scenario.observation,
    ).summary()
    regret = summary.get("regret_mean")  # None on a plant the optimum cannot solve
    canonical_tasks = scenario.canonical_tasks
    if canonical_tasks is None:  # the paper's canonical case is the paper scenario's
        return dict(
            return_mean=summary["episode_return_mean"],
            regret_mean=regret,
            on_target_rate=summary["on_target_rate"],
            heat_wh_mean=summary["heat_wh_mean"],
            excess_heat_wh_mean=summary.get("excess_heat_wh_mean"),
            regret_share=None if optimum is None or regret is None else regret_share(regret, optimum["episode_return"]),
            cold_l_mean=summary["cold_l_mean"],
            canonical_on_steps=[],
            canonical_on_target=[],
        )
    canonical = evaluate(
        policy,
        params,
        canonical_tasks(),
        with_optimum=False,
        episode=scenario.episode,
        observation=scenario.observation,
    )
    return dict(
        return_mean=summary["episode_return_mean"],
        regret_mean=regret,
        on_target_rate=summary["on_target_rate"],
        heat_wh_mean=summary["heat_wh_mean"],
        excess_heat_wh_mean=summary.get("excess_heat_wh_mean"),
        canonical_on_steps=[int(x) for x in canonical["on_steps"]],
        canonical_on_target=[bool(x) for x in canonical["on_target"]],
    )


@dataclasses.dataclass
class Best:
    """Each seed's network at its best mean validation return so far, with that update."""

    num_seeds: int
    network: object = None  # the runner's network pytree (seeds stacked when num_seeds > 1)
    updates: list = dataclasses.field(default_factory=list)
    returns: list = dataclasses.field(default_factory=list)
    runner: object = None

    @classmethod
    def empty(cls, num_seeds: int) -> "Best":
        return cls(num_seeds, None, [0] * num_seeds, [-np.inf] * num_seeds)

    @classmethod
    def load(cls, path: Path, num_seeds: int, runner) -> "Best":
        """The best of a run being resumed (none yet: empty; a run from before best checkpoints);
        ``runner``: the run's state, the template it is read into."""
        if not path.exists():
            return cls.empty(num_seeds)
        meta, state_dict = checkpoint.read(path)
        saved = checkpoint.restore(runner, state_dict, path)
        return cls(
            num_seeds,
            jax.device_get(saved.network),
            [int(u) for u in meta["best_updates"]],
            [float(r) for r in meta["best_returns"]],
            saved,
        )

    def improve(self, runner, returns: list, update: int) -> bool:
        """Keep each seed's network where its validation return beats its best; whether any did."""
        better = [r > b for r, b in zip(returns, self.returns)]
        if not any(better):
            return False
        network = jax.device_get(runner.network)
        if self.network is None or self.num_seeds == 1:  # the first evaluation improves every seed (from -inf)
            self.network = network
        else:
            mask = np.asarray(better)
            self.network = jax.tree.map(
                lambda new, old: np.where(mask.reshape((-1,) + (1,) * (np.ndim(new) - 1)), new, old),
                network,
                jax.tree.map(np.asarray, self.network),
            )
        self.updates = [update if b else u for b, u in zip(better, self.updates)]
        self.returns = [float(r) if b else o for b, r, o in zip(better, returns, self.returns)]
        self.runner = runner
        return True

    def save(self, path: Path, meta: dict) -> None:
        """``best.msgpack``: the run's state with each seed's best network, and which updates they are."""
        state = self.runner.replace(network=jax.tree.map(jnp.asarray, self.network))
        checkpoint.save(path, state, dict(meta, best_updates=self.updates, best_returns=self.returns))

    def networks(self) -> list:
        if self.num_seeds == 1:
            return [jax.tree.map(jnp.asarray, self.network)]
        return [jax.tree.map(lambda x: jnp.asarray(x[i]), self.network) for i in range(self.num_seeds)]


class Trainer:
    """Builds the jitted init/chunk functions for a config (batched over seeds if asked)."""

    def __init__(self, config: PPOConfig, params: HeaterParams = HeaterParams()):
        self.config, self.params = config, params
        fns = make_trainer(config, params, scenario_distribution(config))
        init, run_chunk = fns.init, fns.run_chunk
        self.episode, self.observation, self.learner_params = fns.episode, fns.observation, fns.params
        if config.num_seeds > 1:
            # One jitted init per seed, stacked: a vmapped init (orthogonal-init QR next to the
            # task draw) stalls the XLA CPU runtime of jax 0.10 more often than not.
            init_one = jax.jit(init)
            keys = jax.random.split(jax.random.key(config.seed), config.num_seeds)
            self.init = lambda: jax.tree.map(lambda *xs: jnp.stack(xs), *[init_one(k) for k in keys])
            self.chunk = jax.jit(jax.vmap(run_chunk))
        else:
            self.init = jax.jit(lambda: init(jax.random.key(config.seed)))
            self.chunk = jax.jit(run_chunk)

    def networks(self, runner):
        """One network per seed."""
        if self.config.num_seeds == 1:
            return [runner.network]
        return [jax.tree.map(lambda x: x[i], runner.network) for i in range(self.config.num_seeds)]


def _read_csv(path: Path, max_update: int) -> list[dict]:
    """The rows of a run's metrics.csv up to its checkpoint (older runs named seed_index "seed")."""
    if not path.exists():
        return []
    with path.open() as fh:
        rows = [row for row in csv.DictReader(fh) if int(row["update"]) <= max_update]
    for row in rows:
        if "seed" in row:
            row["seed_index"] = row.pop("seed")
    return [{k: row.get(k, "") for k in CSV_FIELDS} for row in rows]


def _first_non_finite(metrics: dict, networks: list, first_update: int) -> str | None:
    """What became non-finite in a chunk whose first update is ``first_update``: a loss
    (with its update) or a seed's parameters."""
    last_update = first_update + np.asarray(metrics[LOSS_NAMES[0]]).reshape(len(networks), -1).shape[1] - 1
    for name in LOSS_NAMES:
        values = np.asarray(metrics[name]).reshape(len(networks), -1)
        for seed_index, row in enumerate(values):
            bad = np.flatnonzero(~np.isfinite(row))
            if bad.size:
                return f"{name} (seed index {seed_index}) became non-finite at update {first_update + int(bad[0])}"
    for seed_index, net in enumerate(networks):
        if not all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(net)):
            return f"the network parameters (seed index {seed_index}) became non-finite by update {last_update}"
    return None


def _write_csv(path: Path, rows: list[dict]) -> None:
    write_table(path, rows, CSV_FIELDS)


def train_run(
    config: PPOConfig,
    run_dir: str | Path,
    resume: bool = False,
    progress: bool = True,
    params: HeaterParams = HeaterParams(),
    stop_after_chunks: int | None = None,
) -> dict:
    """Train (or continue) the run in ``run_dir``; returns the final evaluation summary.

    The folder is locked for the whole call (:func:`jaxheat.core.io.folder_lock`): a second
    process training into it gets ``FolderInUse``. Training stops with
    :class:`TrainingDiverged` the first time a loss or a parameter is non-finite, before
    that chunk is saved, so the last good checkpoint stays. ``stop_after_chunks`` ends
    early after that many chunks of this call (as an interruption would); the checkpoint
    lets ``resume=True`` finish the run.
    """
    run_dir = Path(run_dir)
    new_folder = not run_dir.exists()
    try:
        with folder_lock(run_dir, "run folder"):
            remove_stale_temp_files(run_dir)
            return _train_locked(config, run_dir, resume, progress, params, stop_after_chunks)
    except BaseException:
        # A new run that fails or is interrupted before its first checkpoint leaves nothing behind.
        if new_folder and not resume and run_dir.is_dir() and not (run_dir / checkpoint.CHECKPOINT_NAME).exists():
            shutil.rmtree(run_dir, ignore_errors=True)
        raise


def _train_locked(
    config: PPOConfig, run_dir: Path, resume: bool, progress: bool, params: HeaterParams, stop_after_chunks: int | None
) -> dict:
    from tqdm.auto import tqdm

    ckpt = run_dir / checkpoint.CHECKPOINT_NAME
    trainer = Trainer(config, params)
    runner = trainer.init()
    rows: list[dict] = []
    if resume:
        meta, state_dict = checkpoint.read(run_dir)
        differ = config.differences(checkpoint.config_of(meta, ckpt))
        if differ:
            raise ValueError(
                f"{run_dir} was started with another config ({', '.join(differ)} differ); "
                f"resume it with its own config, or start a new run"
            )
        if checkpoint.params_of(meta, ckpt) != params:
            raise ValueError(
                f"{run_dir} was started for another tank (its params differ); resume it with its own params"
            )
        runner = checkpoint.restore(runner, state_dict, ckpt)
        rows = _read_csv(run_dir / "metrics.csv", int(meta["update"]))
    elif ckpt.exists():
        raise FileExistsError(f"{run_dir} already holds a run; continue it with --resume or choose another --name")
    atomic_write_text(run_dir / "config.json", json.dumps(config.to_dict(), indent=1))
    wall_before = max((float(row["wall_s"]) for row in rows), default=0.0)  # earlier sessions of this run
    eval_tasks = held_out_tasks(config.eval_tasks, config)
    # Scored during training on the learner's reward (the checkpoint records the scenario's params:
    # the policy's domain, what it is judged on)
    learner_params = trainer.learner_params
    eval_params = held_out_tanks(config, learner_params, config.eval_tasks)
    if progress and eval_params is not learner_params:
        print(f"scoring the exact optimum on the {config.eval_tasks:,} held-out tanks and tasks (once per run)")
    scoring_started = time.time()
    episode = trainer.episode
    optimum = (
        evaluate(Optimal(), eval_params, eval_tasks, with_optimum=False, episode=episode)
        if has_optimum(eval_params)
        else None
    )
    optimum_s = time.time() - scoring_started
    val_tasks = validation_tasks(config.eval_tasks, config)
    val_params = validation_tanks(config, learner_params, config.eval_tasks)
    val_optimum = (
        evaluate(Optimal(), val_params, val_tasks, with_optimum=False, episode=episode)
        if has_optimum(val_params)
        else None
    )
    best = (
        Best.load(run_dir / checkpoint.BEST_NAME, config.num_seeds, runner) if resume else Best.empty(config.num_seeds)
    )

    def evaluations(networks, on_validation: bool):
        tasks, tanks, opt = (
            (val_tasks, val_params, val_optimum) if on_validation else (eval_tasks, eval_params, optimum)
        )
        return [
            evaluate_policy(net, config, learner_params, tasks, tanks, opt, trainer.observation) for net in networks
        ]

    done_updates = int(np.ravel(jax.device_get(runner.update))[0])
    if done_updates % config.chunk_updates:
        raise checkpoint.CheckpointError(
            f"checkpoint at update {done_updates} is not on a chunk boundary of {config.chunk_updates}"
        )
    first_chunk = done_updates // config.chunk_updates
    total_updates = config.num_chunks * config.chunk_updates
    bar = tqdm(
        total=total_updates * config.batch_size,
        initial=done_updates * config.batch_size,
        unit="step",
        unit_scale=True,
        disable=not progress,
        desc=run_dir.name,
        dynamic_ncols=True,
    )
    start = time.time()
    chunks_run = 0
    try:
        for chunk in range(first_chunk, config.num_chunks):
            t0 = time.time()
            runner, metrics = trainer.chunk(runner)
            metrics = jax.device_get(metrics)
            elapsed = time.time() - t0
            update = (chunk + 1) * config.chunk_updates
            bad = _first_non_finite(metrics, trainer.networks(runner), chunk * config.chunk_updates + 1)
            if bad is not None:
                kept = (
                    f"the last good checkpoint (update {chunk * config.chunk_updates}) is kept in {run_dir}"
                    if chunk > 0
                    else "no checkpoint was saved"
                )
                raise TrainingDiverged(
                    f"training diverged: {bad}; {kept}. Try a lower --learning-rate, --reward-scale or --max-grad-norm"
                )
            evals = None
            if (chunk + 1) % config.eval_every_chunks == 0 or chunk + 1 == config.num_chunks:
                evals = evaluations(trainer.networks(runner), on_validation=True)
            wall_s = round(wall_before + time.time() - start, 3)
            steps_per_s = round(config.chunk_updates * config.batch_size * config.num_seeds / elapsed, 1)
            for i in range(config.chunk_updates):
                u = chunk * config.chunk_updates + i + 1
                for s in range(config.num_seeds):
                    m = {k: np.asarray(v).reshape(config.num_seeds, -1)[s] for k, v in metrics.items()}
                    row = dict(
                        update=u,
                        env_steps=u * config.batch_size,
                        seed_index=s,
                        wall_s=wall_s,
                        steps_per_s=steps_per_s,
                        **{k: float(m[k][i]) for k in METRIC_NAMES},
                        eval_regret="",
                        eval_on_target="",
                        eval_heat_wh="",
                        eval_return="",
                    )
                    if evals is not None and u == update:
                        regret = evals[s]["regret_mean"]
                        row.update(
                            eval_regret="" if regret is None else regret,
                            eval_on_target=evals[s]["on_target_rate"],
                            eval_heat_wh=evals[s]["heat_wh_mean"],
                            eval_return=evals[s]["return_mean"],
                        )
                    rows.append(row)
            _write_csv(run_dir / "metrics.csv", rows)
            meta = checkpoint.run_meta(
                config,
                params,
                trainer.episode,
                trainer.observation,
                update=update,
                finished=chunk + 1 == config.num_chunks,
            )
            if evals is not None and best.improve(runner, [e["return_mean"] for e in evals], update):
                best.save(run_dir / checkpoint.BEST_NAME, meta)
            checkpoint.save(ckpt, runner, meta)
            # The episodes that ended in this chunk (seed index 0): a long episode may end in
            # none of a chunk's single updates, so the last update alone often has none.
            ended = [
                r
                for r in rows[-config.chunk_updates * config.num_seeds :]
                if r["seed_index"] == 0 and r["episodes"] > 0
            ]
            count = sum(r["episodes"] for r in ended)
            postfix = (
                {}
                if not count
                else dict(
                    ret=f"{sum(r['episode_return'] * r['episodes'] for r in ended) / count:.4f}",
                    heat_wh=f"{sum(r['episode_heat_wh'] * r['episodes'] for r in ended) / count:.0f}",
                )
            )
            postfix["sps"] = f"{rows[-1]['steps_per_s']:.3g}"
            if evals is not None:
                if evals[0]["regret_mean"] is not None:
                    postfix["regret"] = f"{evals[0]['regret_mean']:.4f}"
                postfix["on_target"] = f"{evals[0]['on_target_rate']:.3f}"
            bar.set_postfix(postfix)
            bar.update(config.chunk_updates * config.batch_size)
            chunks_run += 1
            if stop_after_chunks is not None and chunks_run >= stop_after_chunks and chunk + 1 < config.num_chunks:
                bar.close()
                return {"interrupted": True, "update": update}
    except KeyboardInterrupt:
        bar.close()
        if ckpt.exists():
            print(f"\ninterrupted; the last finished chunk is saved. Continue with: jaxheat train --resume {run_dir}")
        else:
            print("\ninterrupted before the first chunk was saved: there is nothing to resume; start the run again")
        raise
    bar.close()
    held_out = evaluations(trainer.networks(runner), on_validation=False)  # the last networks, on held-out tasks
    best_held_out = evaluations(best.networks(), on_validation=False) if best.network is not None else None
    if progress and best.network is not None:
        print(
            "best checkpoint (by the mean validation return): "
            + ", ".join(f"seed {i} update {u} ({r:.4g})" for i, (u, r) in enumerate(zip(best.updates, best.returns)))
            + f", in {run_dir / checkpoint.BEST_NAME}"
        )
    final = dict(
        seeds=[dict(seed_index=i, **e) for i, e in enumerate(held_out)],
        best=None
        if best_held_out is None
        else [
            dict(seed_index=i, update=u, validation_return=r, **e)
            for i, (u, r, e) in enumerate(zip(best.updates, best.returns, best_held_out))
        ],
        wall_s=wall_before + time.time() - start,
        optimum_s=optimum_s,
        env_steps_per_seed=config.env_steps,
        env_steps=config.env_steps * config.num_seeds,
        total_timesteps_asked=config.total_timesteps,
    )
    atomic_write_text(run_dir / "final_eval.json", json.dumps(final, indent=1))
    return final

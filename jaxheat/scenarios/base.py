"""The parts a scenario is made of: :class:`Scenario`, :class:`TankSet` and :class:`ReproduceSpec`.

A scenario is data and small functions, in the Jumanji way: its task generator (a
``TaskDistribution``) and its params (whose reward weights are its reward terms,
:mod:`jaxheat.core.reward`) are injected, and everything above the core reads them from here
instead of comparing names.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from jaxheat.core.params import HeaterParams
from jaxheat.core.tasks import TankDistribution, Task, TaskDistribution
from jaxheat.episode.specs import DEADLINE, EpisodeSpec, ObservationSpec


@dataclass(frozen=True)
class TankSet:
    """Which tank each episode runs on.

    ``build(base)`` gives a :class:`jaxheat.TankDistribution` to draw a tank per episode
    from (with ``base``'s dt, cp and reward weights), or None: every episode on ``base``.
    Training may draw some fields log-uniform (``training_log_uniform``); the held-out
    evaluation draws from ``build(base)`` itself, with a key training never uses.
    """

    name: str
    help: str
    build: Callable[[HeaterParams], TankDistribution | None]
    training_log_uniform: tuple[str, ...] | None = None
    evaluate_note: str = ""  # appended to evaluate's description of its tasks

    def distribution(self, base: HeaterParams) -> TankDistribution | None:
        return self.build(base)

    @property
    def per_episode(self) -> bool:
        return self.build(HeaterParams()) is not None

    def training_distribution(self, base: HeaterParams) -> TankDistribution | None:
        tanks = self.build(base)
        if tanks is not None and self.training_log_uniform is not None:
            tanks = dataclasses.replace(tanks, log_uniform=self.training_log_uniform)
        return tanks

    def sample(self, key, n: int, base: HeaterParams) -> HeaterParams:
        """``n`` tanks (batched params), or ``base`` itself for a set of one tank."""
        tanks = self.build(base)
        if tanks is None:
            return base
        return tanks.sample(key, (n,), base=tanks.check_base(base))


@dataclass(frozen=True)
class ReproduceSpec:
    """What ``jaxheat reproduce --scenario S`` runs after training (or loading) PPO.

    ``report`` writes the report: ``report(args, ppo, note, built)`` writes it into
    ``args.out`` and returns the exit code. It is that function itself (a scenario of your
    own), or the name of one the apps register (:func:`jaxheat.apps.reproduce.register_report`:
    the built-in reports sit above the scenarios, which do not import them). ``ppo`` adds to
    the scenario's PPO recipe for the reproduction (e.g. how often to evaluate);
    ``check(args)`` validates scenario-specific flags before anything runs.
    """

    report: str | Callable[..., int]
    out_dir: str
    mcts_simulations: int = 256
    ppo: Mapping[str, Any] = field(default_factory=dict)
    check: Callable[[Any], None] | None = None
    trains_on: str = "the training tasks"  # what the stage line says PPO trains on
    demo_args: Mapping[str, Any] = field(default_factory=dict)  # reproduce options of the demo-sized run (make demo)
    stages: int = 5  # the report's numbered stages, PPO's the first


@dataclass(frozen=True)
class Scenario:
    """A registered scenario (see :mod:`jaxheat.scenarios`).

    * ``params()``: its HeaterParams (the tank's physics and the reward's weights);
    * ``episode`` and ``observation``: its specs (:mod:`jaxheat.episode.specs`): how its episodes
      run and what its observation shows;
    * ``training_tasks()``: the TaskDistribution PPO trains on;
    * ``held_out_tasks(n)``: the fixed held-out tasks (``n`` of them): the reports' and PPO's final evaluation;
    * ``evaluation_tasks(n, seed)``: what ``jaxheat evaluate`` scores (default: the held-out
      tasks);
    * ``tank_sets``: the tank sets it allows (the first is its default);
    * ``features`` and ``shaping``: PPO's default inputs and reward shaping;
    * ``ppo``: its PPO recipe (PPOConfig fields); ``ppo_by_tanks``: more per tank set;
    * ``causal``: the causal optimum's settings chosen for it (``CausalOptimum`` fields: its
      draw model, its comfort weight), as the reports and the distilled learner
      (:mod:`train.distill`) use it; empty: the defaults;
    * ``horizon_steps``: the longest deadline of its tasks; ``signals``: they carry price,
      carbon or draws over time (what the optimum's memory plan needs to know before it sees them);
    * ``summary_metrics``: what ``evaluate`` prints besides heat, energy and regret;
      ``regret_as_share``: also the regret as a share of the optimum's mean |return|;
    * ``canonical_tasks``: the paper's fixed case (its on-steps are printed after training),
      or None;
    * ``reproduce``: its report (:class:`ReproduceSpec`); ``gym_id``: a Gymnasium id;
    * ``named_tasks(spec)``: tasks it can name (``jaxheat evaluate --tasks SPEC``, e.g. the
      daily scenario's ``week:4:W``), described by ``named_tasks_help``; None: none.
    """

    name: str
    summary: str
    params: Callable[[], HeaterParams]
    training_tasks: Callable[[], TaskDistribution]
    held_out_tasks: Callable[[int | None], Task]
    tasks_help: str  # evaluate's description of its tasks; {n} and {seed} are filled in
    held_out_label: str = "tasks"
    evaluation_tasks: Callable[[int, int], Task] | None = None
    tank_sets: tuple[str, ...] = ("paper",)
    features: str = "physics"
    shaping: str = "none"
    ppo: Mapping[str, Any] = field(default_factory=dict)
    ppo_by_tanks: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    causal: Mapping[str, Any] = field(default_factory=dict)
    horizon_steps: int = 90
    signals: bool = False
    episode: EpisodeSpec = DEADLINE
    observation: ObservationSpec = ObservationSpec()
    summary_metrics: tuple[str, ...] = ()
    regret_as_share: bool = False
    canonical_tasks: Callable[[], Task] | None = None
    reproduce: ReproduceSpec | None = None
    gym_id: str | None = None
    named_tasks: Callable[[str], Task] | None = None
    named_tasks_help: tuple[str, ...] = ()

    @property
    def specs(self) -> dict:
        """``{"episode": ..., "observation": ...}``: its specs as the keywords of ``reset``, ``step``,
        ``evaluate`` and the Gymnasium envs (``evaluate(c, params, tasks, **scenario.specs)``)."""
        return {"episode": self.episode, "observation": self.observation}

    def ppo_defaults(self, tanks: str | None = None) -> dict:
        """Its PPO recipe for a tank set (default: its first): the PPOConfig fields it sets."""
        tanks = self.tank_sets[0] if tanks is None else tanks
        return {"features": self.features, "shaping": self.shaping, **self.ppo, **self.ppo_by_tanks.get(tanks, {})}

    def check_features(self, features: str) -> str:
        """``ValueError`` unless the feature set ``features`` reads this scenario's observation:
        the forecast it shows (price and carbon, or draws) is the one the set reads, if any."""
        from jaxheat import scenarios
        from jaxheat.policy.features import feature_set

        found = feature_set(features)
        shown = {name for name in ("forecast_steps", "draw_forecast_bins") if getattr(self.observation, name)}
        if shown == found.forecast_fields:
            return features
        if found.forecast_fields - shown:
            owners = scenarios.with_features(features)
            where = " or ".join(repr(name) for name in owners) or "one that shows it"
            how = f" (train and evaluate it with --scenario {owners[0]})" if owners else ""
            raise ValueError(
                f"features {features!r} read a forecast ({', '.join(sorted(found.forecast_fields - shown))}) "
                f"that scenario "
                f"{self.name!r} does not show: they go with scenario {where}{how}"
            )
        raise ValueError(
            f"features {features!r} do not read the observation of scenario {self.name!r} "
            f"({', '.join(sorted(shown)) or 'no forecast'}): it needs features {self.features!r}"
        )

    def check_tanks(self, tanks: str) -> str:
        if tanks not in self.tank_sets:
            raise ValueError(
                f"scenario {self.name!r} runs on the tank set(s) {', '.join(self.tank_sets)}, not {tanks!r}"
            )
        return tanks

    def on_plant(
        self, name: str, summary: str, params: Callable[[], HeaterParams], report: ReproduceSpec | None
    ) -> "Scenario":
        """This scenario on another plant (``params`` makes a plant's params): the same tasks,
        observation, reward and recipe, with ``report`` written to ``results/<name>``. No
        optimum solves such plants, so evaluate scores them without regret."""
        report = None if report is None else dataclasses.replace(report, out_dir=f"results/{name}")
        return dataclasses.replace(
            self, name=name, summary=summary, params=params, reproduce=report, gym_id=None, regret_as_share=False
        )

    def tasks_named(self, spec: str) -> Task:
        """The tasks ``spec`` names (``ValueError`` when it names none, or the scenario names none)."""
        if self.named_tasks is None:
            raise ValueError(f"scenario {self.name!r} names no tasks (--tasks); it scores random tasks (--n-tasks)")
        return self.named_tasks(spec)

    def tasks_for_evaluation(self, n: int, seed: int) -> Task:
        if self.evaluation_tasks is not None:
            return self.evaluation_tasks(n, seed)
        return self.held_out_tasks(n)

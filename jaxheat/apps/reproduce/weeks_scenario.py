"""``jaxheat reproduce --scenario weeks``: what a controller in a home can know, and what it costs.

The scenario is :mod:`jaxheat.scenarios.daily`'s weeks: the home tank for two weeks of a household
in a row, with tempered draws (litres at a 40 degC tap). Every controller runs through the
one evaluator on two sets it never trained on:

* ``households``: 150 generated households (:class:`jaxheat.world.draws.HouseholdGenerator`,
  after the training ones), two weeks each: their habits persist, so the past informs;
* ``vdi-weeks``: the 45 real VDI 4655 weeks, each twice in a row: labelled synthetic, since
  a VDI week repeats (so "a week ago" is an oracle there).

Each row says what the controller knew of the draws (``knows``). Energy is net of the heat
left in the tank, per day. The baseline of every saving is the comfort-matched thermostat
(:mod:`jaxheat.evaluation.comfort`): the lowest 0.5 degC setpoint that serves no more litres below
45 degC than the controller does, matched per controller and per set; the 60 degC
thermostat is reported beside it. PPO on the history is trained with 5 seeds (the mean, a 95%
interval and the worst reported); PPO on the clock alone is the ablation that prices the history, PPO with
the oracle and the optimum (known draws) price not knowing.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import jax
import numpy as np

from jaxheat import controllers, scenarios
from jaxheat.apps.reproduce.report import stage
from jaxheat.controllers.base import as_controller, knowledge_name, knowledge_text
from jaxheat.core.io import atomic_write_text, write_table
from jaxheat.episode.information import FORECAST, ORACLE
from jaxheat.episode.specs import EpisodeSpec, ObservationSpec
from jaxheat.evaluation.comfort import ThermostatFrontier, thermostat_frontier
from jaxheat.evaluation.evaluator import Evaluation, evaluate, regret_share
from jaxheat.evaluation.seeds import SeedSummary, summarize_seeds
from jaxheat.scenarios import daily

DAYS_PER_TASK = 7 * daily.WEEKS
TARGET_MEAN_PCT, TARGET_WORST_PCT = 8.0, 5.0  # history PPO below the comfort-matched thermostat
# and against the causal optimum (issue 38): the mean seed's saving within 1 point of its, the worst within 2
CAUSAL_GAP_MEAN_POINTS, CAUSAL_GAP_WORST_POINTS = 1.0, 2.0
COLUMNS = (
    "days",
    "controller",
    "knows",
    "tasks",
    "net_heat_kwh_day",
    "heat_kwh_day",
    "cold_l_day",
    "matched_setpoint_c",
    "saving_vs_matched_pct",
    "saving_vs_thermostat_pct",
    "regret_pct",
    "regret_vs_causal_pct",
)


def evaluation_sets(n_households: int | None = None) -> dict:
    """The two held-out sets: ``households`` (generated, 150 unless ``n_households``) and ``vdi-weeks``."""
    return {"households": daily.held_out_households(n_households), "vdi-weeks": daily.vdi_weeks_tasks()}


CAUSAL = "causal optimum"
OPTIMUM = "optimum"  # the oracle optimum's row
THERMOSTAT = "thermostat"  # the 60 degC thermostat's row: the bar of cold litres


def causal_optimum() -> controllers.CausalOptimum:
    """The causal optimum with the weeks scenario's draw model and comfort weight
    (:data:`jaxheat.scenarios.daily.CAUSAL_MODEL`, chosen on training households)."""
    return controllers.CausalOptimum(**daily.WEEKS_SCENARIO.causal)


def heuristics() -> dict:
    """The controllers that need no training: the 60 degC thermostat, just-in-time on the
    oracle and on the forecaster, the causal optimum (the past draws) and the optimum (known
    draws)."""
    return {
        THERMOSTAT: controllers.Thermostat(60.0, 5.0),
        "just-in-time (oracle)": controllers.Informed(controllers.JustInTime(), ORACLE),
        "just-in-time (forecast)": controllers.Informed(controllers.JustInTime(), FORECAST),
        CAUSAL: causal_optimum(),
        OPTIMUM: controllers.Optimal(),
    }


def score_weeks(
    named: dict,
    params,
    tasks,
    seed: int = 0,
    with_optimum: bool = True,
    measure: str = "net_heat_wh",
    baseline: str | None = None,
    *,
    episode: EpisodeSpec = daily.EPISODE,
    observation: ObservationSpec = daily.WEEKS_OBSERVATION,
) -> tuple[list[dict], dict]:
    """Rows (one per controller) on ``tasks`` and the evaluations: each controller against
    one run of the optimum (unless not ``with_optimum``: no regret), with its
    comfort-matched thermostat. The savings are of ``measure`` (an evaluation metric: net
    heat, or ``cost`` under prices, then also in the rows as ``cost_eur_day``). With
    ``baseline`` (a name in ``named``) every row also has ``regret_vs_baseline_pct``: that
    controller's return minus this one's, episode by episode, as a share of its mean |return|.
    ``episode`` and ``observation``: the scenario's specs (default the weeks scenario's)."""
    specs = dict(episode=episode, observation=observation)
    optimum = evaluate(controllers.Optimal(), params, tasks, with_optimum=False, **specs) if with_optimum else None
    results = {
        name: optimum
        if isinstance(c, controllers.Optimal)
        else evaluate(c, params, tasks, jax.random.key(seed), optimum=optimum, with_optimum=with_optimum, **specs)
        for name, c in named.items()
    }
    # once: every controller matches on it
    frontier = thermostat_frontier(params, tasks, key=jax.random.key(seed), episode=episode)
    rows = weeks_rows(named, results, frontier, optimum, measure, observation, DAYS_PER_TASK)
    for row, ev in zip(rows, results.values()):
        for name, column in ((baseline, "regret_vs_baseline_pct"), (CAUSAL, "regret_vs_causal_pct")):
            if name is not None and name in results:
                reference = np.asarray(results[name]["episode_return"], np.float64)
                row[column] = _share_pct(reference - np.asarray(ev["episode_return"], np.float64), reference)
    return rows, results


def weeks_rows(named, results, frontier, optimum, measure, observation, days_per_task) -> list[dict]:
    """One row per controller from its evaluation (``results``), matched on ``frontier``."""
    thermostat = results.get(THERMOSTAT)
    rows = []
    for name, ev in results.items():
        cold = float(np.mean(ev["cold_l"]))
        match = frontier.match(cold)
        net, spent = float(np.mean(ev["net_heat_wh"])), float(np.mean(ev[measure]))
        knows = knowledge_name(as_controller(named[name]).knows(observation))
        rows.append(
            dict(
                **({"cost_eur_day": round(float(np.mean(ev["cost"])) / days_per_task, 4)} if measure == "cost" else {}),
                controller=name,
                knows=knows,
                tasks=int(np.size(ev["heat_wh"])),
                net_heat_kwh_day=round(net / 1000 / days_per_task, 3),
                heat_kwh_day=round(float(np.mean(ev["heat_wh"])) / 1000 / days_per_task, 3),
                cold_l_day=round(cold / days_per_task, 2),
                matched_setpoint_c=match.setpoint_c if match.matched else f"unmatched ({match.setpoint_c:g})",
                saving_vs_matched_pct=round(100.0 * (1.0 - spent / float(np.mean(match.evaluation[measure]))), 2),
                saving_vs_thermostat_pct=round(100.0 * (1.0 - spent / float(np.mean(thermostat[measure]))), 2)
                if thermostat is not None
                else "",
                regret_pct=float("nan")
                if optimum is None
                else _share_pct(ev["regret"], optimum["episode_return"])
                if "regret" in ev.metrics
                else 0.0,
            )
        )
    return rows


SUMMED = ("net_heat_wh", "heat_wh", "cold_l", "episode_return", "cost")


def later_weeks(
    named: dict,
    params,
    tasks,
    skip_weeks: int = 2,
    seed: int = 0,
    *,
    episode: EpisodeSpec = daily.EPISODE,
    observation: ObservationSpec = daily.WEEKS_OBSERVATION,
) -> tuple[list[dict], dict]:
    """Rows like :func:`score_weeks` for the weeks after the first ``skip_weeks`` of ``tasks``:
    each controller's run less its run of the first ``skip_weeks`` alone (the heat left in store
    telescopes, so the net heat is that of the later weeks). Exact for a controller that never
    reads the draws ahead (each row's ``knows`` says), and so for the thermostats it is matched
    with; the optimum is not run (its plan of the first weeks reads the later ones)."""
    skip = int(skip_weeks) * daily.WEEK_STEPS
    total = int(np.max(tasks.deadline_steps))
    if not 0 < skip < total:
        raise ValueError(f"skip_weeks must leave some of the {total // daily.WEEK_STEPS} weeks, got {skip_weeks!r}")
    first = tasks.replace(draw_l=tasks.draw_l[:, :skip], deadline_steps=np.minimum(tasks.deadline_steps, skip))
    specs = dict(episode=episode, observation=observation)
    key = jax.random.key(seed)

    def less(long, short):
        return Evaluation(
            metrics={
                k: np.asarray(long[k], np.float64) - np.asarray(short[k], np.float64)
                for k in SUMMED
                if k in long.metrics
            }
        )

    results = {
        name: less(
            evaluate(c, params, tasks, key, with_optimum=False, **specs),
            evaluate(c, params, first, key, with_optimum=False, **specs),
        )
        for name, c in named.items()
    }
    whole = thermostat_frontier(params, tasks, key=key, episode=episode)
    start = thermostat_frontier(params, first, key=key, episode=episode)
    frontier = ThermostatFrontier(
        whole.setpoints_c,
        whole.cold_l - start.cold_l,
        {k: whole.metrics[k] - start.metrics[k] for k in SUMMED if k in whole.metrics},
    )
    days = (total - skip) // daily.DAY_STEPS
    rows = weeks_rows(named, results, frontier, None, "net_heat_wh", observation, days)
    if CAUSAL in results:
        reference = np.asarray(results[CAUSAL]["episode_return"], np.float64)
        for row, ev in zip(rows, results.values()):
            row["regret_vs_causal_pct"] = _share_pct(reference - np.asarray(ev["episode_return"]), reference)
    return rows, results


def _share_pct(regret, reference_return) -> float:
    """:func:`jaxheat.evaluation.evaluator.regret_share` as a percentage, to 2 decimals (NaN where it has none)."""
    share = regret_share(regret, reference_return)
    return float("nan") if share is None else round(100.0 * share, 2)


@dataclasses.dataclass(frozen=True)
class LearnerTargets:
    """What a learner's seeds must reach on a set, in saving against each one's comfort-matched
    thermostat: the mean at least ``mean_pct`` and the worst at least ``worst_pct`` (None: no
    floor), and where the set has the causal optimum, the mean within ``gap_mean_points`` of
    its saving and the worst within ``gap_worst_points``; both with no seed serving more
    litres below 45 degC than the 60 degC thermostat."""

    mean_pct: float = TARGET_MEAN_PCT
    worst_pct: float | None = TARGET_WORST_PCT
    gap_mean_points: float = CAUSAL_GAP_MEAN_POINTS
    gap_worst_points: float = CAUSAL_GAP_WORST_POINTS


def targets(rows: list[dict], seeds: list[str], set_key: str = "days", goals=None) -> dict:
    """Per set (``set_key`` of the rows): a learner's saving against its comfort-matched
    thermostat, the mean, 95% interval and worst of ``seeds`` (``met``: the floors of the set's
    :class:`LearnerTargets`, ``goals[set]`` or the weeks' default), and its cold litres against
    the 60 degC thermostat's; where the set has the causal optimum, the gaps to its saving
    (``met_vs_causal``)."""
    out = {}
    for days in sorted({r[set_key] for r in rows}):
        goal = (goals or {}).get(days, LearnerTargets())
        row = {r["controller"]: r for r in rows if r[set_key] == days}
        if not seeds or not all(s in row for s in seeds) or THERMOSTAT not in row:
            continue
        savings = summarize_seeds([row[s]["saving_vs_matched_pct"] for s in seeds])
        colds = [row[s]["cold_l_day"] for s in seeds]
        out[days] = dict(
            mean_pct=round(savings.mean, 2),
            ci95_pct=[round(savings.low, 2), round(savings.high, 2)],
            worst_pct=round(savings.worst, 2),
            seeds=savings.n,
            cold_l_day_worst=max(colds),
            thermostat_cold_l_day=row[THERMOSTAT]["cold_l_day"],
            target_mean_pct=goal.mean_pct,
            target_worst_pct=goal.worst_pct,
        )
        served = out[days]["cold_l_day_worst"] <= out[days]["thermostat_cold_l_day"]
        floor_met = out[days]["mean_pct"] >= goal.mean_pct
        if goal.worst_pct is not None:
            floor_met = floor_met and out[days]["worst_pct"] >= goal.worst_pct
        out[days]["met"] = bool(floor_met and served)
        if CAUSAL in row:
            causal = row[CAUSAL]["saving_vs_matched_pct"]
            gap_mean, gap_worst = round(causal - savings.mean, 2), round(causal - savings.worst, 2)
            out[days].update(
                causal_pct=causal,
                gap_mean_points=gap_mean,
                gap_worst_points=gap_worst,
                gap_mean_limit=goal.gap_mean_points,
                gap_worst_limit=goal.gap_worst_points,
            )
            out[days]["met_vs_causal"] = bool(
                gap_mean <= goal.gap_mean_points and gap_worst <= goal.gap_worst_points and served
            )
    return out


def target_text(g: dict) -> str:
    """One set's targets of one learner (:func:`targets`), as the report prints them."""
    floor = f">= {g['target_mean_pct']:g}% (mean)"
    if g.get("target_worst_pct") is not None:
        floor += f" and {g['target_worst_pct']:g}% (worst)"
    text = (
        f"{_summary_text(g)}; {g['cold_l_day_worst']:.2f} L/day below 45 C at worst against the 60 C "
        f"thermostat's {g['thermostat_cold_l_day']:.2f}; {floor}: {'met' if g['met'] else 'NOT met'}"
    )
    if "causal_pct" in g:
        text += (
            f"; within {g['gap_mean_limit']:g} point{'s' if g['gap_mean_limit'] != 1 else ''} (mean) and "
            f"{g['gap_worst_limit']:g} (worst) of the causal optimum's {g['causal_pct']:.2f}%: "
            f"{g['gap_mean_points']:+.2f} and {g['gap_worst_points']:+.2f} points below it, "
            f"{'met' if g['met_vs_causal'] else 'NOT met'}"
        )
    return text


def _summary_text(goal: dict) -> str:
    low, high = goal["ci95_pct"]
    return SeedSummary(goal["seeds"], goal["mean_pct"], low, high, goal["worst_pct"]).text()


SEED_COLUMNS = ("days", "controller", "saving_vs_matched_pct", "cold_l_day", "net_heat_kwh_day", "regret_vs_causal_pct")


def write_seed_table(path: Path, rows: list[dict], seeds: list[str], set_key: str = "days") -> None:
    """``ppo_seeds.csv``: each learner seed's row on each set (the per-seed values behind the summaries)."""
    chosen = set(seeds)
    columns = (set_key, *SEED_COLUMNS[1:])
    kept = [{k: r.get(k, "") for k in columns} for r in rows if r["controller"] in chosen]
    write_table(path, kept, columns)


DISTILLED = "distilled"  # the rows of the learner distilled from the causal optimum: "distilled seed i"
PPO_ROWS = "ppo history"  # the rows of the reproduction's PPO: "ppo history seed i"
LEARNERS = ("history PPO", "distilled from the causal optimum")  # the learners whose seeds the targets summarise


def learner_policies(args, built: dict, ppo) -> tuple[dict, dict[str, list[str]], list[str]]:
    """Every seed of the reproduction's PPO run (``ppo`` alone for a loaded --checkpoint or one
    seed) and the same network distilled from the scenario's causal optimum with as many seeds
    (:mod:`train.distill`; none with ``--distill-iterations 0``). Returns the policies by row
    name (``ppo history seed i``, ``distilled seed i``), each learner's rows (:data:`LEARNERS`) and notes."""
    from jaxheat.apps.reproduce import distill_or_load, load_seeds
    from train.distill import DistillSpec

    config = built["--ppo-steps"]
    params = scenarios.make(config.scenario).params()
    loaded = built.get("--checkpoint") is not None
    seeds = load_seeds(args, config, params) if config.num_seeds > 1 and not loaded else [ppo]
    named = {f"{PPO_ROWS} seed {config.seed + i}": policy for i, policy in enumerate(seeds)}
    seeds_of, notes = {LEARNERS[0]: list(named)}, []
    iterations = args.distill_iterations
    if iterations == 0:
        notes.append(f"{DISTILLED}: not run (--distill-iterations 0)")
        return named, seeds_of, notes
    spec = DistillSpec() if iterations is None else DistillSpec(iterations=iterations)
    distilled, note = distill_or_load(args, config, params, spec)
    distilled_rows = {f"{DISTILLED} seed {config.seed + i}": policy for i, policy in enumerate(distilled)}
    named.update(distilled_rows)
    seeds_of[LEARNERS[1]] = list(distilled_rows)
    notes.append(f"{DISTILLED}: {note}")
    return named, seeds_of, notes


def trained_policies(args, built: dict, ppo) -> tuple[dict, dict[str, list[str]], list[str]]:
    """The learners (:func:`learner_policies`), and PPO on the clock alone and on the oracle,
    each trained (or reused) like the first with one seed. Returns the policies by row name,
    each learner's seed rows (history PPO's first) and the notes."""
    from jaxheat.apps.reproduce import train_or_load_ppo

    config = built["--ppo-steps"]
    params = scenarios.make(config.scenario).params()
    learners, seeds_of, learner_notes = learner_policies(args, built, ppo)
    named, notes = dict(learners), []
    for tag, change in (("clock", dict(features="clock")), ("oracle", dict(information="oracle"))):
        fields = {
            **{k: v for k, v in config.to_dict().items() if k not in ("features", "information")},
            **change,
            "num_seeds": 1,
        }
        policy, note = train_or_load_ppo(args, type(config).from_dict(fields), None, params, tag=tag)
        named[f"ppo {tag}"] = policy
        notes.append(f"{tag}: {note}")
    return named, seeds_of, notes + learner_notes


def run_weeks(args, ppo, ppo_note: str, built: dict | None = None) -> int:
    """The scenario's stages after PPO: the ablations, both sets, the table and a README."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.time()
    params = daily.scenario_params()
    t = stage(2, 6, "PPO on the clock alone (the ablation) and on the oracle (the bound)")
    policies, seeds_of, notes = trained_policies(args, built, ppo)
    seeds = seeds_of[LEARNERS[0]]
    print(f"      done ({time.time() - t:.1f} s)")
    named = {**heuristics(), **policies}
    rows, n_households = [], args.held_out
    for number, (days, tasks) in enumerate(evaluation_sets(n_households).items(), start=3):
        t = stage(
            number, 6, f"{days}: {int(np.size(tasks.t0_c))} two-week tasks, every controller and its comfort match"
        )
        set_rows, _ = score_weeks(named, params, tasks, args.seed)
        rows += [{"days": days, **r} for r in set_rows]
        print(f"      done ({time.time() - t:.1f} s)")
    long_tasks = daily.held_out_households(n_households, daily.LONG_WEEKS)
    t = stage(
        5,
        6,
        f"{LONG_SET}: the same {int(np.size(long_tasks.t0_c))} households for {daily.LONG_WEEKS} weeks, scored on "
        f"weeks 3-{daily.LONG_WEEKS} (every causal controller)",
    )
    causal_named = {name: c for name, c in named.items() if _causal(c)}
    set_rows, _ = later_weeks(causal_named, params, long_tasks, skip_weeks=2, seed=args.seed)
    rows += [{"days": LONG_SET, **r} for r in set_rows]
    print(f"      done ({time.time() - t:.1f} s)")
    stage(6, 6, f"table and README -> {out}")
    write_table(out / "table.csv", rows, COLUMNS)
    write_table(out / "table.md", rows, COLUMNS)
    goal = {learner: targets(rows, names) for learner, names in seeds_of.items()}
    atomic_write_text(out / "targets.json", json.dumps(goal, indent=2) + "\n")
    write_seed_table(out / "ppo_seeds.csv", rows, [name for names in seeds_of.values() for name in names])
    write_readme(out, rows, goal, [ppo_note] + notes, time.time() - start, seeds)
    for learner, sets in goal.items():
        for days, g in sets.items():
            print(f"      {days}: {learner} below its comfort-matched thermostat, the mean over seeds {target_text(g)}")
    for line in information_lines(rows, seeds):
        print(f"      {line}")
    print(f"wrote {out}/ in {time.time() - start:.1f} s")
    return 0


def _seeds_words(seeds: list[str]) -> str:
    return f"{seeds[0]}" if len(seeds) == 1 else f"history PPO, mean of {len(seeds)} seeds"


def _causal(controller) -> bool:
    """Whether a controller knows nothing a home could not know as the weeks run (the sensor,
    the clock, the past draws): :attr:`jaxheat.episode.information.Information.known_live`."""
    knows = as_controller(controller).knows(daily.WEEKS_OBSERVATION)
    return knows is None or knows.known_live


LONG_SET = f"households {daily.LONG_WEEKS} weeks (weeks 3-{daily.LONG_WEEKS})"


def information_lines(rows: list[dict], seeds: list[str], set_key: str = "days") -> list[str]:
    """Per set, in saving against each controller's comfort-matched thermostat: the causal
    optimum's, the price of information (the oracle optimum's less the causal one's, where the
    set has the optimum) and what is left to the learner (the causal optimum's less the mean of
    the history PPO seeds)."""
    lines = []
    for days in dict.fromkeys(r[set_key] for r in rows):
        row = {r["controller"]: r for r in rows if r[set_key] == days}
        if CAUSAL not in row:
            continue
        causal = row[CAUSAL]["saving_vs_matched_pct"]
        text = f"{days}: causal optimum {causal:.1f}% below its comfort-matched thermostat"
        if OPTIMUM in row:
            text += f"; price of information {row[OPTIMUM]['saving_vs_matched_pct'] - causal:.1f} points"
        present = [s for s in seeds if s in row]
        if present:
            ppo = float(np.mean([row[s]["saving_vs_matched_pct"] for s in present]))
            text += f"; left to the learner {causal - ppo:.1f} points ({_seeds_words(present)})"
        lines.append(text)
    return lines


def write_readme(out: Path, rows: list[dict], goal: dict, notes: list[str], wall_s: float, seeds=()) -> None:
    lines = [
        "# Weeks: what a controller in a home can know",
        "",
        f"Made by `jaxheat reproduce --scenario weeks` in {wall_s:.0f} s after training ({'; '.join(notes)}).",
        "",
        "Two weeks of a household in a row, tempered draws (litres at a 40 °C tap), the tank from 55 °C on a "
        "Monday midnight. Energy is net of the heat left in the tank, per day. `knows`: what the controller knew "
        "of the draws. Every saving is against the comfort-matched thermostat (the lowest 0.5 °C setpoint "
        "serving no more litres below 45 °C), matched per controller and set; the 60 °C thermostat beside it.",
        "",
        f"The causal optimum plans on a draw model of the home's own past ({daily.CAUSAL_MODEL}, comfort weight "
        f"x{daily.CAUSAL_COMFORT_SCALE:g}, chosen on training households: `python bench/causal_settings.py`). "
        f"`{LONG_SET}`: the same households for {daily.LONG_WEEKS} weeks, each controller's run less its run of the "
        "first two weeks (exact for a controller that knows only the past; the oracle ones are not run there).",
        "",
        *[f"- {line}" for line in information_lines(rows, seeds)],
        "",
        "| set | controller | knows | net kWh/day | L/day below 45 °C | matched at °C | saving vs matched | "
        "saving vs 60 °C | regret | regret vs causal |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['days']} | {r['controller']} | {knowledge_text(r['knows'])} | "
            f"{r['net_heat_kwh_day']:.3f} | {r['cold_l_day']:.2f} | {r['matched_setpoint_c']} | "
            f"{r['saving_vs_matched_pct']:.1f}% | {r['saving_vs_thermostat_pct']}% | {r['regret_pct']:.1f}% | "
            f"{r.get('regret_vs_causal_pct', float('nan')):.1f}% |"
        )
    lines += [
        "",
        "Targets of each learner, over its seeds (per seed: `ppo_seeds.csv`): the mean >= 8% below the "
        "comfort-matched thermostat and the worst >= 5%; and the mean within 1 point of the causal optimum's "
        "saving, the worst within 2; both with no seed serving more litres below 45 °C than the 60 °C "
        f"thermostat. `{DISTILLED} seed i`: the PPO network distilled from the causal optimum by DAgger "
        "(`train.distill`), one run per seed.",
        "",
    ]
    for learner, sets in goal.items():
        lines += [f"- {days}, {learner}: {target_text(g)}" for days, g in sets.items()]
    atomic_write_text(out / "README.md", "\n".join(lines) + "\n")

"""``jaxheat train`` and ``jaxheat export`` (also ``python -m train``)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from jaxheat import scenarios
from jaxheat.core.io import FolderInUse, check_output_folder, check_output_path, os_error_text
from jaxheat.core.params import params_from_overrides
from jaxheat.policy.deploy import export_policy
from train import checkpoint
from train.checkpoint import CheckpointError, load_policy
from train.config import BASE_DEFAULTS, SPECS, PPOConfig, parse_field, read_config_file, scenario_defaults
from train.loop import train_run
from train.trainer import scenario_params


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each flag's default, except where there is none to show."""

    def _get_help_string(self, action):
        if (
            action.default is None
            or action.default is False
            or action.default is argparse.SUPPRESS
            or "(default" in (action.help or "")
        ):
            return action.help
        return super()._get_help_string(action)


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def add_train_parser(sub) -> None:
    p = sub.add_parser(
        "train",
        help="train PPO in pure JAX (progress bar, metrics.csv, checkpoints)",
        description="Train PPO in pure JAX. Every PPOConfig field is a flag; values are checked "
        "before training starts.",
        formatter_class=HelpFormatter,
    )
    p.add_argument("--config", help="JSON file of PPOConfig fields (flags override it)")
    p.add_argument("--name", default=None, help="run name (default: ppo-seed<seed>)")
    p.add_argument("--runs-dir", default="runs", help="parent folder of run folders")
    p.add_argument(
        "--resume",
        metavar="RUN_DIR",
        help="continue an interrupted run (its folder or its checkpoint.msgpack) with its own config; "
        "other flags must be left out or agree with it",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--distill",
        action="store_true",
        help="instead of PPO, distil the scenario's causal optimum into the same network by DAgger "
        "(train.distill, with its DistillSpec; the flags give the network, features and seeds): a scenario "
        "with the causal optimum's settings, e.g. weeks or home",
    )
    p.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="train for another tank (with --tanks wide: the dt and reward weights of the drawn tanks): "
        "override a HeaterParams field (repeatable)",
    )
    p.add_argument(
        "--param-file",
        metavar="JSON",
        help="HeaterParams fields from a JSON file, e.g. the tank.json of `jaxheat identify` (--param overrides it)",
    )
    recipes = recipe_defaults()
    for field in dataclasses.fields(PPOConfig):
        spec = SPECS[field.name]
        metavar = (
            "BOOL"
            if spec.kind is bool
            else "A,B,..."
            if isinstance(spec.kind, tuple)
            else "{" + ",".join(spec.choices) + "}"
            if spec.choices
            else None
        )
        # Strings here; PPOConfig checks and converts every field in one place (train.config.parse_field).
        p.add_argument(
            _flag(field.name),
            type=str,
            default=None,
            metavar=metavar,
            help=f"{spec.help}; {spec.allowed()} (default {recipes[field.name]})",
        )
    p.set_defaults(func=cmd_train)


def _shown(value) -> str:
    if isinstance(value, (tuple, list)):
        return ",".join(map(str, value))
    return str(value).lower() if isinstance(value, bool) else f"{value:g}" if isinstance(value, float) else str(value)


def recipe_defaults() -> dict[str, str]:
    """Each field's default as ``--help`` shows it: the paper's value, then where a registered
    scenario's recipe (or its tank set's) differs, that one (``tariff: 4000000``)."""
    base = scenario_defaults(BASE_DEFAULTS["scenario"])
    shown = {name: _shown(value) for name, value in base.items()}
    for name in scenarios.names():
        try:
            scenario = scenarios.make(name)
        except ValueError:  # an entry point that does not load: `jaxheat scenarios` says why
            continue
        for tanks in scenario.tank_sets:
            label = name if tanks == scenario.tank_sets[0] else f"{name} --tanks {tanks}"
            for field, value in scenario_defaults(name, tanks).items():
                if field not in ("scenario", "tanks") and value != base[field]:
                    shown[field] += f"; {label}: {_shown(value)}"
    return shown


def _given_fields(args) -> dict:
    """PPOConfig fields set on the command line (by flag or by --config file)."""
    given = read_config_file(args.config) if args.config else {}
    for field in dataclasses.fields(PPOConfig):
        value = getattr(args, field.name, None)
        if value is not None:
            given[field.name] = value
    return given


def config_from_args(args) -> PPOConfig:
    given = _given_fields(args)
    try:
        return PPOConfig.from_dict(given)
    except ValueError as err:
        raise ValueError(_with_flag_names(str(err))) from None


def _with_flag_names(message: str) -> str:
    """``PPOConfig.num_envs must ...`` -> ``--num-envs (PPOConfig.num_envs) must ...``."""
    for name in SPECS:
        if message.startswith(f"PPOConfig.{name} "):
            return f"{_flag(name)} (PPOConfig.{name}) " + message[len(f"PPOConfig.{name} ") :]
    return message


def _check_resume_flags(args, config: PPOConfig, params, run_dir: Path) -> None:
    """Refuse flags that disagree with the run being resumed, naming them."""
    given = _given_fields(args)
    try:
        parsed = {name: parse_field(name, value) for name, value in given.items()}
    except ValueError as err:
        raise ValueError(_with_flag_names(str(err))) from None
    differ = [name for name, value in parsed.items() if value != getattr(config, name)]
    if differ:
        raise ValueError(
            f"--resume continues {run_dir} with its own config, but "
            + ", ".join(f"{_flag(n)} {given[n]!r} (the run has {getattr(config, n)!r})" for n in differ)
            + " differ; leave those flags out, or start a new run with another --name"
        )
    if args.param or args.param_file:
        asked = (
            scenario_params(config, args.param_file, args.param)
            if args.param_file
            else params_from_overrides(args.param, base=params)
        )
        if asked != params:
            given = ", ".join([*(["--param-file " + args.param_file] if args.param_file else []), *(args.param or [])])
            raise ValueError(
                "--param and --param-file cannot change the tank of a run being resumed; it keeps the one "
                f"it started with ({given} differ from {run_dir}'s params)"
            )
    if args.name is not None:
        raise ValueError("--name names a new run; --resume continues the run in its own folder, so leave --name out")


def check_run_name(name: str) -> str:
    """A run name is one folder inside --runs-dir: no path separators, not '.' or '..'."""
    if not name or name in (".", "..") or any(sep in name for sep in ("/", "\\")) or name != name.strip():
        raise ValueError(
            f"--name must be a plain folder name inside --runs-dir (no '/', '\\', '.' or '..'), "
            f"got {name!r}; use --runs-dir to train elsewhere"
        )
    return name


def cmd_train(args) -> int:
    try:
        if args.resume and args.distill:
            raise ValueError("--distill starts a new run; a distilled run is not resumed (distil it again)")
        if args.resume:
            run_dir = checkpoint.run_folder(args.resume)
            meta, _ = checkpoint.read(run_dir)
            config = checkpoint.config_of(meta, run_dir)
            params = checkpoint.params_of(meta, run_dir)
            _check_resume_flags(args, config, params, run_dir)
            if meta.get("finished"):
                print(f"{run_dir} has already finished ({meta['update']} updates); nothing to do")
                return 0
            print(f"resuming {run_dir} from update {meta['update']} of {config.num_updates}")
        else:
            config = config_from_args(args)
            params = scenario_params(config, args.param_file, args.param)
            default_name = f"{'distilled' if args.distill else 'ppo'}-seed{config.seed}"
            run_dir = Path(args.runs_dir) / check_run_name(args.name or default_name)
            check_output_folder(run_dir)  # before the work: a folder that cannot be written is found now
            if args.distill:
                print(f"distilling the causal optimum of scenario {config.scenario!r} into {run_dir}")
                return _distill(args, config, params, run_dir)
            rounded = (
                f" ({config.total_timesteps:,} asked, rounded up to whole chunks of "
                f"{config.chunk_updates * config.batch_size:,})"
                if config.env_steps != config.total_timesteps
                else ""
            )
            print(f"training {config.env_steps:,} env steps per seed{rounded} into {run_dir}")
        final = train_run(config, run_dir, resume=bool(args.resume), progress=not args.no_progress, params=params)
    except (ValueError, FileExistsError, FolderInUse) as err:
        raise SystemExit(f"error: {err}") from None
    except OSError as err:
        raise SystemExit(f"error: {os_error_text(err)}") from None
    except KeyboardInterrupt:
        return 130
    for s in final["seeds"]:
        label = f"seed {config.seed}" if config.num_seeds == 1 else f"seed {config.seed}, seed index {s['seed_index']}"
        scenario = scenarios.make(config.scenario)
        tail = (
            f"T0=20, target 60, D=30..90 on-steps {s['canonical_on_steps']}"
            if s["canonical_on_steps"]
            else f"{100 * s['regret_share']:.2f}% of the optimum's mean |return| on the held-out "
            f"{scenario.held_out_label}"
            if s["regret_share"] is not None
            else f"no regret: the exact optimum does not solve this plant (held-out {scenario.held_out_label})"
        )
        regret = "n/a" if s["regret_mean"] is None else f"{s['regret_mean']:.4f}"
        service = (
            f"{s['cold_l_mean']:.2f} L below 45 C per task"
            if scenario.episode.continuing
            else f"on_target {s['on_target_rate']:.3f}"
        )  # a continuing day has no target to end on
        print(f"{label}: held-out regret {regret}, {service}, heat {s['heat_wh_mean']:.0f} Wh; {tail}")
    if config.num_seeds > 1:
        print(f"evaluate or export one seed with --seed-index 0..{config.num_seeds - 1}")
    print(
        f"{final['env_steps']:,} env steps in {final['wall_s']:.1f} s of training (and "
        f"{final.get('optimum_s', 0.0):.1f} s scoring the exact optimum on the held-out tasks, once); "
        f"checkpoint and metrics in {run_dir}"
    )
    return 0


def _distill(args, config: PPOConfig, params, run_dir: Path) -> int:
    """``jaxheat train --distill``: the scenario's causal optimum distilled into ``run_dir``."""
    from train.distill import DistillSpec, distill_run

    spec = DistillSpec(hidden=None) if args.hidden is not None else DistillSpec()  # --hidden: these layers
    summary = distill_run(config, run_dir, spec=spec, params=params, progress=not args.no_progress)
    for i, (update, value) in enumerate(zip(summary["best_iterations"], summary["best_val_returns"])):
        print(f"seed index {i}: best at iteration {update} (mean validation return {value:.3f})")
    print(
        f"evaluate it with `jaxheat evaluate --scenario {config.scenario} --controller ppo --checkpoint {run_dir}`"
        + (f" --seed-index 0..{config.num_seeds - 1}" if config.num_seeds > 1 else "")
    )
    return 0


def add_export_parser(sub) -> None:
    p = sub.add_parser(
        "export",
        help="write a trained policy as plain arrays (.npz) for jaxheat.policy.deploy",
        formatter_class=HelpFormatter,
    )
    p.add_argument("--checkpoint", required=True, help="run folder or checkpoint file")
    p.add_argument("--out", required=True, help="output .npz path")
    p.add_argument("--seed-index", type=int, default=0, help="which seed of a multi-seed run")
    p.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    try:
        check_output_path(args.out)
        policy = load_policy(args.checkpoint, args.seed_index)
        path = export_policy(policy, args.out)
    except (CheckpointError, ValueError) as err:
        raise SystemExit(f"error: {err}") from None
    except OSError as err:
        raise SystemExit(f"error: {os_error_text(err)}") from None
    print(f"wrote {path} (actor MLP {list(policy.hidden)}; load with jaxheat.policy.deploy.NumpyPolicy.load)")
    return 0


def main(argv=None) -> int:
    """``python -m train``: the ``jaxheat train`` command on its own."""
    parser = argparse.ArgumentParser(
        prog="python -m", description="Train PPO in pure JAX.", formatter_class=HelpFormatter
    )  # usage: python -m train
    sub = parser.add_subparsers(dest="command")
    add_train_parser(sub)
    args = parser.parse_args(["train", *(sys.argv[1:] if argv is None else argv)])
    return int(args.func(args) or 0)

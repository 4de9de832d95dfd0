"""``jaxheat train`` and ``jaxheat export`` (also ``python -m train``)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from jaxheat.deploy import export_policy
from jaxheat.features import FEATURE_SETS
from jaxheat.params import params_from_overrides
from train import checkpoint
from train.checkpoint import CheckpointError, load_policy
from train.config import TUPLE_FIELDS, PPOConfig
from train.loop import train_run


def add_train_parser(sub) -> None:
    p = sub.add_parser("train", help="train PPO in pure JAX (progress bar, metrics.csv, checkpoints)")
    p.add_argument("--config", help="JSON file of PPOConfig fields (flags override it)")
    p.add_argument("--name", default=None, help="run name (default: ppo-seed<seed>)")
    p.add_argument("--runs-dir", default="runs", help="parent folder of run folders")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue an interrupted run from its last checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="train for another tank: override a HeaterParams field (repeatable)")
    for field in dataclasses.fields(PPOConfig):
        flag = "--" + field.name.replace("_", "-")
        if field.name == "features":
            p.add_argument(flag, choices=FEATURE_SETS, default=None,
                           help="network inputs: the raw observation, or plus physics features (default physics)")
        elif field.type in ("bool", bool):
            p.add_argument(flag, type=lambda s: s.lower() in ("1", "true", "yes"), default=None, metavar="BOOL")
        elif field.name in TUPLE_FIELDS:
            kind = TUPLE_FIELDS[field.name]
            p.add_argument(flag, type=lambda s, kind=kind: tuple(kind(x) for x in s.split(",")), default=None,
                           metavar="A,B,...")
        else:
            kind = {"int": int, "float": float}.get(str(field.type), float)
            p.add_argument(flag, type=lambda s, kind=kind: kind(float(s)) if kind is int else kind(s), default=None)
    p.set_defaults(func=cmd_train)


def config_from_args(args) -> PPOConfig:
    base = PPOConfig.from_file(args.config).to_dict() if args.config else PPOConfig().to_dict()
    for field in dataclasses.fields(PPOConfig):
        value = getattr(args, field.name, None)
        if value is not None:
            base[field.name] = value
    return PPOConfig.from_dict(base)


def cmd_train(args) -> int:
    try:
        if args.resume:
            if args.param:
                raise ValueError("--param cannot change the tank of a run being resumed; it keeps the one it started with")
            meta, _ = checkpoint.read(args.resume)
            config = checkpoint.config_of(meta, args.resume)
            params = checkpoint.params_of(meta, args.resume)
            if meta.get("finished"):
                print(f"{args.resume} has already finished ({meta['update']} updates); nothing to do")
                return 0
            run_dir = Path(args.resume)
            print(f"resuming {run_dir} from update {meta['update']} of {config.num_chunks * config.chunk_updates}")
        else:
            config = config_from_args(args)
            params = params_from_overrides(args.param or [])
            run_dir = Path(args.runs_dir) / (args.name or f"ppo-seed{config.seed}")
        final = train_run(config, run_dir, resume=bool(args.resume), progress=not args.no_progress, params=params)
    except (ValueError, FileExistsError) as err:
        raise SystemExit(f"error: {err}") from None
    except KeyboardInterrupt:
        return 130
    for s in final["seeds"]:
        label = f"seed {config.seed}" if config.num_seeds == 1 else f"seed {config.seed}, --seed-index {s['seed']}"
        print(f"{label}: held-out regret {s['regret_mean']:.4f}, on_target {s['on_target_rate']:.3f}, "
              f"heat {s['heat_wh_mean']:.0f} Wh; T0=20, target 60, D=30..90 on-steps {s['canonical_on_steps']}")
    print(f"{final['env_steps']:,} env steps in {final['wall_s']:.1f} s; checkpoint and metrics in {run_dir}")
    return 0


def add_export_parser(sub) -> None:
    p = sub.add_parser("export", help="write a trained policy as plain arrays (.npz) for jaxheat.deploy")
    p.add_argument("--checkpoint", required=True, help="run folder or checkpoint file")
    p.add_argument("--out", required=True, help="output .npz path")
    p.add_argument("--seed-index", type=int, default=0, help="which seed of a multi-seed run")
    p.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    try:
        policy = load_policy(args.checkpoint, args.seed_index)
        path = export_policy(policy, args.out)
    except (CheckpointError, ValueError) as err:
        raise SystemExit(f"error: {err}") from None
    print(f"wrote {path} (actor MLP {list(policy.hidden)}; load with jaxheat.deploy.NumpyPolicy.load)")
    return 0


def main(argv=None) -> int:
    """``python -m train``: the ``jaxheat train`` command on its own."""
    parser = argparse.ArgumentParser(prog="python -m", description="Train PPO in pure JAX.")  # usage: python -m train
    sub = parser.add_subparsers(dest="command")
    add_train_parser(sub)
    args = parser.parse_args(["train", *(sys.argv[1:] if argv is None else argv)])
    return int(args.func(args) or 0)

"""Our stratified tank and heat pump beside NREL's OCHRE, on the same tanks and draws.

    make ochre                      # OCHRE 0.9.2 in .venv-ochre (it pins NumPy 1.x)
    python bench/validate_ochre.py  # the built-in cases: a standard day, a VDI week, a bath
    python bench/validate_ochre.py --draws my_day.csv [--nodes 12] [--model resistance|heat-pump]
                                   [--tempered 40] [--ochre-python .venv-ochre/bin/python]
    python bench/validate_ochre.py --write-reference tests/data/ochre_reference.npz

``--draws`` takes a CSV with a header ``litres`` and one row per minute: litres of the
tank's hot water (``--tempered C``: litres at the tap at C degC, as OCHRE takes showers and
sinks). It prints one row per figure and case, with its target and whether it is met; the
last line gives the worst figure against its target. Set-up and differences by design:
:mod:`jaxheat.evaluation.versus_ochre`. ``--write-reference`` saves OCHRE's outputs on the built-in
cases, which ``tests/test_versus_ochre.py`` checks our agreement against.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from jaxheat.evaluation import versus_ochre as vs
from jaxheat.world.draws import read_draws_csv

ROOT = Path(__file__).resolve().parents[1]
SIDE = ROOT / "bench" / "ochre_side.py"
DEFAULT_PYTHON = ROOT / ".venv-ochre" / "bin" / "python"
RUNS = (("resistance", 1), ("resistance", 12), ("heat-pump", 12))  # the built-in comparisons


def run_ochre(python: Path, case: vs.Case, model: str, nodes: int) -> dict:
    """OCHRE's per-minute power and outlet temperature for one case, from its own venv."""
    with tempfile.TemporaryDirectory() as tmp:
        spec, out = Path(tmp) / "spec.json", Path(tmp) / "out.npz"
        spec.write_text(json.dumps(vs.ochre_spec(case, model, nodes)))
        done = subprocess.run([str(python), str(SIDE), str(spec), str(out)], capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"OCHRE failed on {case.name} ({model}, {nodes} nodes):\n{done.stderr[-2000:]}")
        with np.load(out) as data:
            return {name: data[name] for name in data.files}


def draws_or_exit(path: Path) -> np.ndarray:
    try:
        return read_draws_csv(path)  # one row per minute here
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None


def standard_day(python: Path) -> vs.Case:
    """OCHRE's own medium-use day, read from the OCHRE install."""
    code = (
        "import os, ochre.utils as u; print(os.path.join(u.default_input_path, 'Water Heating', "
        "'WH Medium UEF Schedule.csv'))"
    )
    path = subprocess.run([str(python), "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    with open(path, newline="") as f:
        return vs.standard_day_case([float(row["Water Heating (L/min)"]) for row in csv.DictReader(f)])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--draws", type=Path, help="CSV with a 'litres' column, one row per minute")
    parser.add_argument("--nodes", type=int, default=12, help="the stratified tank's nodes (with --draws)")
    parser.add_argument("--model", choices=vs.MODELS, default="resistance", help="with --draws")
    parser.add_argument(
        "--tempered",
        type=float,
        default=None,
        metavar="C",
        help="read --draws as litres at the tap at C degC (OCHRE's showers and sinks)",
    )
    parser.add_argument("--ochre-python", type=Path, default=DEFAULT_PYTHON, help="the python of OCHRE's venv")
    parser.add_argument(
        "--write-reference", type=Path, metavar="NPZ", help="save OCHRE's outputs on the built-in cases (for the tests)"
    )
    args = parser.parse_args(argv)
    if not args.ochre_python.exists():
        raise SystemExit(f"{args.ochre_python} not found: run `make ochre` (or pass --ochre-python)")
    if args.draws is not None:
        if args.nodes < 1:
            raise SystemExit(f"--nodes must be >= 1, got {args.nodes}")
        if args.tempered is not None and not 0 < args.tempered < 100:
            raise SystemExit(f"--tempered must be in (0, 100) degC, got {args.tempered}")
        cases = [
            (vs.Case(args.draws.name, draws_or_exit(args.draws), tempered_c=args.tempered), args.model, args.nodes)
        ]
    else:
        built_in = [standard_day(args.ochre_python), vs.vdi_week_case(), vs.bath_day_case()]
        cases = [(case, model, nodes) for case in built_in for model, nodes in RUNS]
    saved, table = {}, []
    for case, model, nodes in cases:
        theirs = run_ochre(args.ochre_python, case, model, nodes)
        key = f"{case.name}|{model}|{nodes}"
        for name, values in theirs.items():  # float32 is finer than the figures' targets; the mean only at the end
            saved[f"{key}|{name}"] = (values[-1:] if name == "mean_c" else values).astype(np.float32)
        if case.name == "standard day":
            saved["standard day|litres"] = case.litres
        figures = vs.agreement(case, vs.run_ours(case, model, nodes), theirs)
        for name, value, target, met in vs.rows(figures, model):
            table.append((case.name, f"{model} {nodes}", name, value, target, met))
        print(
            f"{case.name:14s} {model:10s} {nodes:2d} nodes: ours {figures['ours_kwh_per_day']:.3f} "
            f"OCHRE {figures['ochre_kwh_per_day']:.3f} kWh/day; heat the draws and losses took: "
            f"{figures['demand_pct']:+.2f}%",
            file=sys.stderr,
        )
    print(f"{'case':14s} {'model':14s} {'figure':18s} {'value':>9s} {'target':>7s}  met")
    for case, model, name, value, target, met in table:
        print(f"{case:14s} {model:14s} {name:18s} {value:9.3f} {target:7.2f}  {'yes' if met else 'NO'}")
    worst = max(table, key=lambda row: abs(row[3]) / row[4])
    print(
        f"worst: {worst[2]} {worst[3]:.3f} against {worst[4]:g} ({worst[0]}, {worst[1]}): "
        f"{'met' if worst[5] else 'NOT met'}"
    )
    if args.write_reference is not None:
        args.write_reference.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(args.write_reference, **saved)
        print(f"wrote {args.write_reference}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``jaxheat fleet``: a fleet of homes behind one feeder, its load against a limit and events.

    jaxheat fleet --homes 100000 --days 2 --event shed@41:2 --out fleet/

runs the baseline (every home's own thermostat) and then each controller of
``--controllers`` on the same homes and days, with the feeder limit of ``--limit-share``
times the baseline's evening peak in the ``--limit-hours`` of every day (outside them the
limit is the baseline's own peak: the feeder's rating), and writes ``fleet.csv`` (the load
of every run per step, the limit, the tank temperature percentiles of the last run),
``fleet.png`` (that figure) and ``summary.json``, and prints the table.
"""

from __future__ import annotations

import argparse
import dataclasses
import errno
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from jaxheat.apps.registry import count
from jaxheat.core.io import atomic_write, atomic_write_text, check_output_path
from jaxheat.core.memory import MAX_TASK_STEPS, memory_budget
from jaxheat.fleet.bound import cold_litres_bound
from jaxheat.fleet.homes import UNIT_W, make_fleet
from jaxheat.fleet.registry import BASELINE, build_controller, fleet_controller_help, fleet_controller_names
from jaxheat.fleet.run import BANDS, compare_runs, run_fleet
from jaxheat.fleet.signals import fleet_signals, parse_event


def _hours(text: str) -> tuple[float, float]:
    try:
        start, stop = (float(x) for x in text.split(":"))
        if not 0 <= start < stop <= 24:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"hours are START:STOP within a day (0 <= START < STOP <= 24), e.g. 16:22, got {text!r}"
        ) from None
    return start, stop


def _positive_int(text: str) -> int:
    """A whole number >= 1 in any notation (``1000``, ``1e6``), as counts take it elsewhere."""
    value = count(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}")
    return value


def _address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` of process 0 (``[::1]:PORT`` for an IPv6 address); PORT and PORT + 1 are used."""
    host, sep, port = text.rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    if not sep or not host or any(c.isspace() for c in host) or not port.isdigit() or not 1 <= int(port) < 65535:
        raise argparse.ArgumentTypeError(
            f"must be HOST:PORT, the address of process 0 (a host name or IP address, a port 1-65534), got {text!r}"
        )
    return host, int(port)


def _share(text: str) -> float:
    try:
        value = float(text)
        if not 0 < value <= 10:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a share in (0, 10], got {text!r}") from None
    return value


def add_fleet_parser(sub, formatter) -> None:
    p = sub.add_parser(
        "fleet",
        help="a fleet of homes behind one feeder: its load against a limit and "
        "demand-response events, controllers side by side (jaxheat.fleet)",
        description=__doc__,
        formatter_class=formatter,
    )
    p.add_argument("--homes", type=_positive_int, default=10_000, help="number of homes")
    p.add_argument("--days", type=_positive_int, default=2, help="continuing days, the tanks' state carried")
    p.add_argument("--seed", type=int, default=0, help="the fleet's seed (its homes, tanks and draws)")
    p.add_argument("--groups", type=_positive_int, default=1, help="event groups the homes are split into")
    p.add_argument("--dt-s", type=float, default=120.0, help="step, s (must divide 120 s or be a multiple)")
    p.add_argument(
        "--event",
        action="append",
        default=[],
        metavar="KIND@START_H:DURATION_H[:GROUP]",
        help="a CTA-2045-style event (repeatable), hours from the first midnight: shed@41:2, "
        "load_up@39:2, advanced_load_up@39:2 (kinds: shed, load_up, advanced_load_up)",
    )
    p.add_argument(
        "--limit-share",
        type=_share,
        default=0.6,
        help="the feeder limit in --limit-hours, as a share of the baseline's evening peak",
    )
    p.add_argument(
        "--limit-hours",
        type=_hours,
        default=(16.0, 22.0),
        metavar="START:STOP",
        help="the hours of every day the limit applies (outside them: the baseline's own peak)",
    )
    p.add_argument(
        "--controllers",
        default="event,coordinated",
        help="comma list run after the thermostat baseline, of: "
        + "; ".join(f"{name}: {fleet_controller_help(name)}" for name in fleet_controller_names()),
    )
    p.add_argument("--out", default="fleet", help="folder for fleet.csv, fleet.png and summary.json")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (shown on a terminal otherwise)")
    p.add_argument(
        "--coordinator",
        metavar="HOST:PORT",
        type=_address,
        default=None,
        help="run on several processes or hosts (jax.distributed): the address of process 0; with "
        "--num-processes and --process-id (under SLURM all three may be left out). Process 0 also "
        "listens on PORT + 1 for the start-up handshake",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=START_TIMEOUT_S,
        help="seconds the processes wait for each other at start-up before a clear error",
    )
    p.add_argument("--num-processes", type=_positive_int, default=None, help="processes in all (jax.distributed)")
    p.add_argument("--process-id", type=int, default=None, help="this process's index, 0 to --num-processes - 1")
    p.add_argument("--slurm", action="store_true", help="take the processes from SLURM's environment (srun)")
    p.set_defaults(func=cmd_fleet)


START_TIMEOUT_S = 120.0  # the processes' wait for each other at start-up (--timeout)


def handshake(host: str, port: int, num_processes: int, process_id: int, timeout_s: float) -> None:
    """Wait until every process is up, over plain TCP on ``port + 1`` of process 0, so that a
    missing process is a clear error after ``timeout_s`` (JAX's own start-up aborts the
    process with a native stack trace after minutes). Process 0 listens and answers when all
    ``num_processes - 1`` others have said their id; the others connect until it answers."""
    import socket

    deadline = time.monotonic() + timeout_s
    where = f"{host}:{port}"
    print(
        f"process {process_id} of {num_processes}: waiting up to {timeout_s:g} s for the others at {where} "
        f"(port {port + 1} for the start-up; --timeout)",
        file=sys.stderr,
        flush=True,
    )
    if process_id == 0:
        with socket.create_server(("", port + 1), reuse_port=False) as server:
            server.settimeout(0.5)
            peers: dict[int, socket.socket] = {}
            try:
                while len(peers) < num_processes - 1:
                    if time.monotonic() > deadline:
                        missing = sorted(set(range(1, num_processes)) - set(peers))
                        raise TimeoutError(
                            f"--timeout {timeout_s:g} s: {len(peers)} of the {num_processes - 1} other process(es) "
                            f"reached the coordinator {where} (port {port + 1}); missing --process-id {missing}"
                        )
                    try:
                        conn, _ = server.accept()
                    except socket.timeout:
                        continue
                    conn.settimeout(5.0)
                    try:
                        said = int(conn.recv(16).decode() or "-1")
                    except (OSError, ValueError):
                        conn.close()
                        continue
                    if not 0 < said < num_processes or said in peers:
                        conn.close()
                        continue
                    peers[said] = conn
                for conn in peers.values():
                    conn.sendall(b"go")
            finally:
                for conn in peers.values():
                    conn.close()
        return
    last = None
    while time.monotonic() < deadline:
        try:
            with socket.create_connection((host, port + 1), timeout=2.0) as conn:
                conn.sendall(str(process_id).encode())
                conn.settimeout(max(deadline - time.monotonic(), 0.1))
                if conn.recv(2) == b"go":
                    return
        except socket.gaierror as err:
            raise ValueError(f"--coordinator {where}: cannot resolve the host ({err.strerror or err})") from None
        except OSError as err:
            last = err
        time.sleep(0.5)
    raise TimeoutError(
        f"--timeout {timeout_s:g} s: the coordinator {where} (process 0, port {port + 1} for the start-up) did not "
        f"answer with all {num_processes} processes up ({last}): is process 0 running, and is --coordinator right?"
    )


def start_processes(args) -> None:
    """``jax.distributed.initialize`` from the flags (or SLURM's environment), on CPU
    collectives (gloo), before anything else touches JAX's backends; with --coordinator,
    after :func:`handshake`."""
    if args.coordinator is None and not args.slurm:
        if args.num_processes is not None or args.process_id is not None:
            raise ValueError("--num-processes and --process-id need --coordinator HOST:PORT (or --slurm)")
        return
    if not (math.isfinite(args.timeout) and 1.0 <= args.timeout <= 3600.0):
        raise ValueError(f"--timeout must be in [1, 3600] s, got {args.timeout:g}")
    import jax

    if args.slurm:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(initialization_timeout=int(math.ceil(args.timeout)))
        return
    if args.num_processes is None or args.process_id is None or not 0 <= args.process_id < args.num_processes:
        raise ValueError(
            f"--coordinator needs --num-processes N and --process-id in [0, N), got "
            f"{args.num_processes} and {args.process_id}"
        )
    host, port = args.coordinator
    try:
        handshake(host, port, args.num_processes, args.process_id, args.timeout)
    except TimeoutError as err:
        raise ValueError(str(err)) from None
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(
        f"[{host}]:{port}" if ":" in host else f"{host}:{port}",
        num_processes=args.num_processes,
        process_id=args.process_id,
        initialization_timeout=int(math.ceil(args.timeout)),
    )


def limit_schedule(baseline, share: float, hours: tuple[float, float]) -> np.ndarray:
    """W per step: ``share`` of the baseline's evening peak in ``hours`` of each day, else its own peak."""
    per_day = int(round(86400.0 / baseline.dt_s))
    limit = np.full(baseline.load_w.shape, baseline.load_w.max())
    for day in range(baseline.days):
        window = baseline.window(hours[0], hours[1] - hours[0])
        limit[day * per_day :][window] = share * baseline.evening_peak_w(hours[0], hours[1] - hours[0])
    return limit


@dataclasses.dataclass(frozen=True)
class FleetReport:
    """What a fleet report runs (``jaxheat fleet``'s flags; ``jaxheat reproduce --fleet``'s recipe)."""

    homes: int = 10_000
    days: int = 2
    seed: int = 0
    groups: int = 1
    dt_s: float = 120.0
    events: tuple[str, ...] = ()
    limit_share: float = 0.6
    limit_hours: tuple[float, float] = (16.0, 22.0)
    controllers: tuple[str, ...] = ("event", "coordinated")


# The fleet report of `jaxheat reproduce` (make demo runs the small one; make demo-all the large one)
REPRODUCE = FleetReport(
    homes=100_000, days=2, events=("shed@41:2",), controllers=("event", "coordinated", "price-aware", "shadow-price")
)
REPRODUCE_DEMO = dataclasses.replace(REPRODUCE, homes=10_000)


def cmd_fleet(args) -> int:
    names = tuple(n.strip() for n in args.controllers.split(",") if n.strip())
    report = FleetReport(
        homes=args.homes,
        days=args.days,
        seed=args.seed,
        groups=args.groups,
        dt_s=args.dt_s,
        events=tuple(args.event),
        limit_share=args.limit_share,
        limit_hours=tuple(args.limit_hours),
        controllers=names,
    )
    check_size(report, args.num_processes or 1)  # before the processes wait for each other
    start_processes(args)
    return fleet_report(report, Path(args.out), progress=None if not args.no_progress else False)


MAX_TANK_STEPS = MAX_TASK_STEPS  # a fleet report asks for at most this many tank-steps (homes x steps x runs)
# Peak memory a home adds to a fleet run (bytes): bench/fleet_memory.py measured 679 (the slope of the
# peak RSS between 20,000 and 200,000 homes, two days, coordinated), here with a margin of 2x.
FLEET_BYTES_PER_HOME = 1_400


def check_size(report: FleetReport, processes: int = 1) -> None:
    """Refuse, before any work, a report of more than MAX_TANK_STEPS tank-steps or whose homes
    (``processes`` share them) need more memory than this process may use, naming the flags."""
    steps = report.days * int(round(86400.0 / report.dt_s))
    runs = 1 + len(report.controllers)
    tank_steps = float(report.homes) * steps * runs
    if tank_steps > MAX_TANK_STEPS:
        raise ValueError(
            f"--homes {report.homes:,} x --days {report.days:,} ({steps:,} steps of {report.dt_s:g} s) x {runs} runs "
            f"(the baseline and --controllers) is {tank_steps:.3g} tank-steps, more than {MAX_TANK_STEPS:.0e}: "
            f"use fewer homes or days"
        )
    need = report.homes / processes * FLEET_BYTES_PER_HOME
    budget, source = memory_budget()
    if need > budget:
        raise ValueError(
            f"--homes {report.homes:,} needs about {need / 1e9:.3g} GB on each of {processes} process(es) "
            f"({FLEET_BYTES_PER_HOME:,} bytes a home), more than the {budget / 1e9:.3g} GB a process may use "
            f"({source}): use fewer homes, or more processes (--coordinator)"
        )


def fleet_report(report: FleetReport, out: Path, progress: bool | None = None) -> int:
    """Run the baseline and the report's controllers, print the table, and (on process 0)
    write ``fleet.csv``, ``fleet.png``, ``summary.json`` and ``README.md`` into ``out``."""
    import jax

    lead = jax.process_index() == 0  # the one process that prints and writes
    unknown = [n for n in report.controllers if n not in fleet_controller_names()]
    if unknown:
        raise ValueError(f"--controllers: unknown {unknown}; choose from {', '.join(fleet_controller_names())}")
    check_size(report, jax.process_count())
    events = [parse_event(text) for text in report.events]
    if lead and out.exists() and not out.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "is a file, not a folder (--out names a folder)", str(out))
    if lead:
        check_output_path(out / "fleet.csv" if out.is_dir() else out)  # its folder's parent must exist, writable
    fleet = make_fleet(report.homes, seed=report.seed, groups=report.groups, dt_s=report.dt_s)
    days = report.days
    for e in events:
        if e.start_h + e.duration_h > 24 * days:
            raise ValueError(f"--event {e.kind}@{e.start_h:g}:{e.duration_h:g} ends after the run's {days} days")
    mean_element_kw = float(np.mean(fleet.params.power_on_w)) / 1e3
    started = time.time()
    calm = fleet_signals(fleet, days)
    baseline = run_fleet(fleet, build_controller(BASELINE, fleet, calm, days)[0], calm, days, progress=progress)
    say = print if lead else (lambda *a, **k: None)
    say(
        f"baseline: {report.homes:,} homes' own thermostats for {days} day(s) in {time.time() - started:.1f} s"
        + (f" on {jax.process_count()} processes" if jax.process_count() > 1 else "")
    )
    limit = limit_schedule(baseline, report.limit_share, report.limit_hours)
    signals = fleet_signals(fleet, days, limit_w=limit, events=events)
    runs = {BASELINE: baseline}
    rows = [dict(controller=BASELINE, **compare_runs(baseline, baseline, (), mean_element_kw))]
    for name in report.controllers:
        started = time.time()
        controller, run_signals = build_controller(name, fleet, signals, days, progress)
        run = run_fleet(fleet, controller, run_signals, days, progress=progress)
        runs[name] = run
        rows.append(dict(controller=name, **compare_runs(run, baseline, events, mean_element_kw)))
        say(f"{name}: {time.time() - started:.1f} s")
    bound = float(cold_litres_bound(fleet, days).mean() / days)
    for row in rows:
        row["cold_l_bound_per_home_day"] = bound
        row["cold_l_gap_to_bound"] = row["cold_l_per_home_day_mean"] - bound
    if not lead:
        return 0
    text = table_text(rows, events, limit, report) + (
        f"\n\nbound: no controller, under any limit, serves fewer than {bound:.2f} cold litres per home and day "
        f"(the element on at every step, cut-out removed; jaxheat.fleet.cold_litres_bound); gap: "
        + ", ".join(f"{r['controller']} {r['cold_l_gap_to_bound']:+.2f}" for r in rows)
    )
    print()
    print(text)
    out.mkdir(exist_ok=True)
    last = list(runs)[-1]
    write_csv(out / "fleet.csv", runs, limit, last)
    write_figure(out / "fleet.png", runs, limit, last)
    summary = dict(dataclasses.asdict(report), events=[e.__dict__ for e in events], runs=rows)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    atomic_write_text(
        out / "README.md",
        f"# A fleet of {report.homes:,} homes for {days} day(s)\n\n"
        f"Made by `jaxheat fleet` (jaxheat.fleet, docs/fleet.md); the figure is fleet.png, the loads "
        f"per step fleet.csv.\n\n{text}\n",
    )
    print(f"\nwrote {out / 'fleet.csv'}, {out / 'fleet.png'}, {out / 'summary.json'} and {out / 'README.md'}")
    return 0


def table_text(rows, events, limit, report) -> str:
    """The markdown table of the runs."""
    lines = [
        f"feeder limit {report.limit_share:g} x the baseline's evening peak in {report.limit_hours[0]:g}-"
        f"{report.limit_hours[1]:g} h ({np.min(limit) / 1e3:,.0f} kW), its own peak outside",
        "",
        "| controller | peak kW | evening peak kW | reduction | kWh/home/day | cold L/home/day (p95) | "
        "cold L increase | steps over limit | energy shifted kWh |"
        + "".join(
            f" {e.kind} {e.start_h:g} h: kW/heater | " + ("rebound / baseline peak |" if e.kind == "shed" else "")
            for e in events
        ),
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|"
        + "".join("---:|" + ("---:|" if e.kind == "shed" else "") for e in events),
    ]
    for r in rows:
        cells = [
            r["controller"],
            f"{r['peak_kw']:,.0f}",
            f"{r['evening_peak_kw']:,.0f}",
            f"{100 * r['evening_peak_reduction']:.1f}%",
            f"{r['kwh_per_home_day']:.2f}",
            f"{r['cold_l_per_home_day_mean']:.2f} ({r['cold_l_per_home_day_p95']:.1f})",
            f"{r['cold_l_per_home_day_increase']:+.2f}",
            f"{r['steps_over_limit']:.0f}",
            f"{r['energy_shifted_kwh']:,.0f}",
        ]
        for i, e in enumerate(events):
            cells.append(f"{r.get(f'event{i}_{e.kind}_kw_per_heater', float('nan')):.2f}")
            if e.kind == "shed":
                cells.append(f"{r.get(f'event{i}_rebound_vs_baseline_peak', float('nan')):.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    if rows and "pnnl_shed_kw_scaled" in rows[0]:
        lines.append(
            f"\nPNNL's 1.64 kW shed per 4.5 kW resistance heater, scaled to these elements "
            f"(mean {rows[0]['pnnl_shed_kw_scaled'] * 4.5 / 1.64:.2f} kW): {rows[0]['pnnl_shed_kw_scaled']:.2f} kW"
        )
    return "\n".join(lines)


def write_csv(path: Path, runs, limit, last: str) -> None:
    first = next(iter(runs.values()))
    bands = runs[last].bands_c()
    header = ["step", "time_h", "limit_w"] + [f"{name}_w" for name in runs] + [f"{last}_temp_p{p}_c" for p in BANDS]
    steps = np.arange(first.load_w.size)

    def write(fh):
        fh.write(",".join(header) + "\n")
        for t in steps:  # loads in whole watts (exact: the fleet sums integers)
            cells = [str(t), f"{t * first.dt_s / 3600.0:.6g}", f"{limit[t]:.0f}"]
            cells += [str(int(run.load_units[t]) * UNIT_W) for run in runs.values()]
            fh.write(",".join(cells + [f"{v:g}" for v in bands[t]]) + "\n")

    atomic_write(path, write, mode="w")


def write_figure(path: Path, runs, limit, last: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = next(iter(runs.values()))
    hours = np.arange(first.load_w.size) * first.dt_s / 3600.0
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 7), sharex=True, gridspec_kw=dict(height_ratios=(3, 2)))
    top.plot(hours, runs[BASELINE].load_w / 1e6, color="0.55", lw=1.0, label="baseline: own thermostats")
    for name, run in runs.items():
        if name != BASELINE:
            top.plot(hours, run.load_w / 1e6, lw=1.2, label=name)
    top.step(hours, limit / 1e6, where="post", color="crimson", lw=1.0, ls="--", label="feeder limit")
    top.set_ylabel("fleet load, MW")
    top.set_title(f"{first.num_homes:,} homes, {first.days} day(s): the fleet's load against the limit")
    top.legend(loc="upper left", fontsize=8)
    bands = runs[last].bands_c()
    bottom.fill_between(hours, bands[:, 0], bands[:, 4], color="tab:blue", alpha=0.2, label="p5-p95")
    bottom.fill_between(hours, bands[:, 1], bands[:, 3], color="tab:blue", alpha=0.4, label="p25-p75")
    bottom.plot(hours, bands[:, 2], color="tab:blue", lw=1.0, label="median")
    bottom.set_ylabel(f"tank temperature, degC\n({last})")
    bottom.set_xlabel("hours from the first midnight")
    bottom.legend(loc="lower left", fontsize=8)
    fig.tight_layout()

    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=110))
    plt.close(fig)

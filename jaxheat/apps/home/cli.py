"""``jaxheat control``: run the home service, or replay a trace through its decisions.

    jaxheat control --config home.toml                    # live, over MQTT
    jaxheat control --config home.toml --replay trace.csv --out decisions.csv

The command loads no JAX (the entry point routes it here before the library's command line
is imported), so it runs where only NumPy and paho-mqtt are installed.
"""

from __future__ import annotations

import argparse
import csv
import io
import logging
import math
import sys
import time
from pathlib import Path

import numpy as np

from jaxheat.apps.home.config import ConfigError, ServiceConfig, load_config
from jaxheat.apps.home.control import Controller, ControlState, read_tank
from jaxheat.apps.home.controllers import home_controller
from jaxheat.core.io import atomic_write_text, check_output_path, totals_text


def build_controller(config: ServiceConfig, live: bool, simulated: bool = False) -> Controller:
    """The configured controller; a policy is checked for what the service can give it
    (``simulated``: a simulated tank's whole observation, in a closed-loop replay)."""
    policy = None
    tank = read_tank(config.tank)
    if "policy_file" in home_controller(config.controller).needs:
        from jaxheat.policy.deploy import NumpyPolicy

        policy = NumpyPolicy.load(config.policy, allow_outside_domain=config.allow_outside_domain)
        if policy.num_actions != 2:
            raise ValueError(
                f"policy {config.policy} picks one of {policy.num_actions} devices (a heat pump's modes); "
                f"the service switches one relay: use a policy with two actions (off, on)"
            )
        if live and not policy.feature_set.known_live:
            raise ValueError(
                f"policy {config.policy} reads the future of the task itself (information 'oracle': "
                f"{policy.feature_set.describe(policy.forecast_steps)}); no home knows that live. It runs "
                f"in replay (--replay); live, use a policy that reads the present or a published forecast"
            )
        if policy.feature_set.sensor_width(policy.forecast_steps) != 4 and not simulated:
            raise ValueError(
                f"policy {config.policy} reads {policy.feature_set.describe(policy.forecast_steps)}; the "
                f"service gives [T, target, Ta, steps left] only (no price or draw forecast yet)"
            )
        if tank is not None:
            try:
                policy.check_tank(dict(tank))
            except ValueError as err:
                raise ValueError(f"{err} (for the service: [controller] allow_outside_domain = true)") from None
        elif policy.feature_set.episode_tank:
            raise ValueError(
                f"policy {config.policy} serves any tank and needs the tank's constants: set [controller] "
                f"tank to the tank.json of `jaxheat identify`"
            )
        elif live:
            raise ValueError(
                f"policy {config.policy} was trained for tanks of its domain, and the service checks yours "
                f"against it and reads its room temperature from [controller] tank: set it to the tank.json "
                f"of `jaxheat identify` (without it, only --replay and --replay-week run)"
            )
    return Controller(config, policy=policy, tank=tank)


def replay(config: ServiceConfig, trace_path: str | Path) -> list[dict]:
    """Open loop: each row of a trace (``time_s``, ``temp_c``; the service's own or any
    ``jaxheat identify`` trace) through the controller and its guard, as if read live."""
    controller = build_controller(config, live=False)
    text = Path(trace_path).read_text()
    rows = list(csv.DictReader(io.StringIO(text)))
    if not rows or not {"time_s", "temp_c"} <= set(rows[0]):
        raise ValueError(f"trace {trace_path} needs the columns time_s and temp_c")
    state, out = ControlState(), []
    for number, row in enumerate(rows, start=2):
        try:
            now = float(row["time_s"])
            temp = float(row["temp_c"]) if row["temp_c"].strip() else None
        except ValueError:
            raise ValueError(f"trace {trace_path} row {number}: time_s and temp_c must be numbers") from None
        if not math.isfinite(now):
            raise ValueError(f"trace {trace_path} row {number}: time_s must be finite")
        decision = controller.step(state, now, temp, None if temp is None else now)
        out.append(
            {
                "time_s": row["time_s"],
                "temp_c": row["temp_c"],
                "target_c": decision.target_c,
                "steps_left": decision.steps_left,
                "proposed": "" if decision.proposed is None else decision.proposed,
                "relay": decision.relay,
                "reason": decision.reason,
            }
        )
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxheat control", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--config", required=True, help="the service's TOML file (README: Run it in your home)")
    parser.add_argument("--replay", metavar="TRACE", help="decide on a recorded trace instead of running live")
    parser.add_argument("--out", help="with --replay: write the decisions (.csv)")
    parser.add_argument(
        "--replay-week",
        metavar="REGION:SEASON",
        help="closed loop over a real VDI 4655 week (region 1-15, season W, U or S, e.g. 4:W) on the "
        "reference env: prints the energy and the litres served cold",
    )
    parser.add_argument("--steps", type=int, default=None, help="live: stop after this many steps (default: run on)")
    parser.add_argument(
        "--log-level",
        default="INFO",
        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
        help="what it logs (warnings: ignored payloads, fallbacks, a lost connection)",
    )
    return parser


def replay_week(config: ServiceConfig, region: int, season: str):
    """Closed loop over a real VDI 4655 week (Monday 00:00 to Sunday 24:00; draws from the
    library's data, so this loads JAX) on the NumPy reference env: the daily scenario's home
    tank from 55 degC with its 6-hour draw forecast, and the tank of ``[controller] tank``
    when given. Returns ``(decisions, totals)``."""
    from jaxheat.apps.home.control import closed_loop
    from jaxheat.core.params import PARAM_FIELDS
    from jaxheat.episode.reference import DEFAULTS, ReferenceHeaterEnv
    from jaxheat.scenarios import daily
    from jaxheat.world.draws import vdi_week

    params = daily.scenario_params()
    fields = {name: float(getattr(params, name)) for name in PARAM_FIELDS if name in DEFAULTS}
    fields.update({k: v for k, v in (read_tank(config.tank) or {}).items() if k in DEFAULTS})
    draws = np.asarray(vdi_week(region=region, season=season), np.float64)
    env = ReferenceHeaterEnv(
        t0_c=float(daily.EVAL_T0_C),
        target_c=float(params.t_min_c),
        deadline_steps=len(draws),
        draw_l=draws,
        continuing=daily.EPISODE.continuing,
        draw_forecast_bins=daily.OBSERVATION.draw_forecast_bins,
        draw_bin_steps=daily.OBSERVATION.draw_bin_steps,
        **fields,
    )
    controller = build_controller(config, live=False, simulated=True)
    start = time.mktime((2026, 1, 5, 0, 0, 0, 0, 0, -1))  # a Monday, local midnight
    decisions, _, totals = closed_loop(controller, env, start, len(draws), observed=True)
    return decisions, totals


def guard_summary(decisions) -> str:
    """How often the guard overrode the controller, and why (none: the controller's own run)."""
    overridden = {}
    for d in decisions:
        if d.reason != "controller":
            why = d.reason.split(" (")[0].split(";")[0]
            overridden[why] = overridden.get(why, 0) + 1
    if not overridden:
        return f"the guard overrode none of the {len(decisions)} decisions"
    return f"the guard overrode {sum(overridden.values())} of {len(decisions)} decisions: " + ", ".join(
        f"{why} {n}" for why, n in sorted(overridden.items(), key=lambda kv: -kv[1])
    )


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        config = load_config(args.config)
        if args.replay_week:
            region, _, season = args.replay_week.partition(":")
            if (
                not (region.isascii() and region.isdigit())
                or not 1 <= int(region) <= 15
                or season not in ("W", "U", "S")
            ):
                raise ValueError(
                    f"--replay-week must be REGION:SEASON with a region 1-15 and a season W, U or S, "
                    f"got {args.replay_week!r}"
                )
            decisions, totals = replay_week(config, int(region), season)
            print(
                f"a VDI 4655 week (region {region}, season {season}), {len(decisions)} steps, closed loop on the "
                f"reference env:"
            )
            print(totals_text(totals["elec_wh"], totals["heat_wh"], totals["draw_l"], totals["cold_l"]))
            print(guard_summary(decisions))
            return 0
        if args.replay:
            if args.out:
                check_output_path(args.out)
            rows = replay(config, args.replay)
            on = sum(int(r["relay"]) for r in rows)
            fallbacks = sum(r["reason"].startswith("fallback") for r in rows)
            print(f"replayed {len(rows)} step(s) of {args.replay}: relay on for {on}, {fallbacks} fallback step(s)")
            if args.out:
                buffer = io.StringIO()
                writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
                writer.writeheader()
                writer.writerows(rows)
                atomic_write_text(Path(args.out), buffer.getvalue())
                print(f"wrote {args.out}")
            return 0
        from jaxheat.apps.home.service import ControlService

        service = ControlService(config, build_controller(config, live=True))
        service.connect()
        if not service.connected.wait(5.0):
            logging.getLogger("jaxheat.control").warning(
                "not connected to the MQTT broker at %s:%s yet; it keeps trying, and until then no command "
                "reaches the relay (check [mqtt] host, port and credentials)",
                config.mqtt.host,
                config.mqtt.port,
            )
        try:
            service.run(args.steps)
        except KeyboardInterrupt:
            pass
        finally:
            service.close()
        return 0
    except (ConfigError, ValueError) as err:
        raise SystemExit(f"error: {err}") from None
    except OSError as err:
        raise SystemExit(f"error: {err.filename or ''}: {err.strerror or err}") from None


if __name__ == "__main__":
    sys.exit(main())

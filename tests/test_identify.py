"""jaxheat.plants.identify: the tank's constants from its own log, and the CLI round trip."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxheat.apps.cli import main
from jaxheat.core.params import HeaterParams
from jaxheat.episode.reference import thermostat_log
from jaxheat.plants.identify import identify, read_trace

DT = 120.0


def thermostat_trace(tank: dict, seed=0, **sensor):
    """One day of a thermostat (on below 55, off above 60) on the reference env, logged by a
    noisy, quantised sensor with missing rows. Returns (temp_c, relay, loss_factor, heat_rise_c)."""
    log = thermostat_log(tank, seed=seed, **sensor)
    p = HeaterParams(**tank)
    return log["temp_c"], log["relay"], float(p.loss_factor), float(p.heat_rise_c)


def random_tank(rng, loss_w_per_k=(5.0, 150.0)):
    loss = float(np.exp(rng.uniform(*np.log(loss_w_per_k))))
    return dict(
        mass_kg=float(rng.uniform(30, 300)),
        h_w_per_m2_k=loss / 1.5,
        power_on_w=float(rng.uniform(1000, 6000)),
        ambient_c=float(rng.uniform(0, 30)),
        eta=float(rng.uniform(0.8, 1.0)),
    )


@pytest.mark.parametrize("seed", range(6))
def test_one_day_of_thermostat_recovers_loss_factor_and_heat_rise_within_5_percent(seed):
    """Noise 0.3 C, 0.5 C steps, 5% missing rows, ambient measured; tanks from the wide
    ranges that lose at least 5 W/K (better-insulated ones: see the next test)."""
    tank = random_tank(np.random.default_rng(100 + seed))
    y, u, loss_factor, heat_rise = thermostat_trace(tank, seed=seed)
    fit = identify(y, u, dt_s=DT, ambient_c=tank["ambient_c"])
    assert abs(fit.loss_factor / loss_factor - 1) < 0.05
    assert abs(fit.heat_rise_c / heat_rise - 1) < 0.05


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 10_000), st.booleans())
def test_the_standard_errors_cover_the_truth_or_the_fit_refuses(seed, ambient_known):
    """Any wide tank, ambient known or not: the fit is within 4 standard errors of the true
    constants, or it says which constant the trace cannot identify."""
    rng = np.random.default_rng(seed)
    tank = random_tank(rng, (0.5, 150.0))
    y, u, loss_factor, heat_rise = thermostat_trace(tank, seed=seed)
    try:
        fit = identify(y, u, dt_s=DT, ambient_c=tank["ambient_c"] if ambient_known else None)
    except ValueError as err:
        assert "cannot identify" in str(err) or "always on" in str(err)
        return
    assert abs(fit.loss_factor - loss_factor) <= 4 * fit.loss_factor_se
    assert abs(fit.heat_rise_c - heat_rise) <= 4 * fit.heat_rise_c_se
    if not ambient_known:
        assert abs(fit.ambient_c - tank["ambient_c"]) <= 4 * fit.ambient_c_se + 1e-6


def test_unknown_ambient_is_fitted_on_a_leaky_tank():
    tank = dict(mass_kg=120.0, h_w_per_m2_k=20.0, power_on_w=3000.0, ambient_c=12.0, eta=0.95)
    y, u, loss_factor, heat_rise = thermostat_trace(tank)
    fit = identify(y, u, dt_s=DT)
    assert abs(fit.loss_factor / loss_factor - 1) < 0.05 and abs(fit.heat_rise_c / heat_rise - 1) < 0.05
    assert abs(fit.ambient_c - 12.0) < 1.0 and not fit.ambient_given


def test_identified_params_reproduce_the_dynamics():
    tank = dict(mass_kg=150.0, h_w_per_m2_k=20.0, power_on_w=3000.0, ambient_c=18.0, eta=0.9)
    y, u, loss_factor, heat_rise = thermostat_trace(tank, noise_c=0.0, quantum_c=0.0, missing=0.0)
    params = identify(y, u, dt_s=DT, ambient_c=18.0).params(HeaterParams(power_on_w=3000.0, eta=0.9))
    np.testing.assert_allclose(
        [float(params.loss_factor), float(params.heat_rise_c)], [loss_factor, heat_rise], rtol=1e-5
    )
    np.testing.assert_allclose(float(params.mass_kg), 150.0, rtol=1e-5)  # power and eta given: the mass itself


@pytest.mark.parametrize(
    "case, message",
    [
        ("never_on", "relay is never on"),
        ("always_on", "relay is always on"),
        ("at_ambient", "never moves more than 2 degC away from ambient"),
        ("short", "valid temperature samples"),
        ("bad_relay", "relay must be 0"),
    ],
)
def test_traces_that_cannot_identify_a_constant_say_why(case, message):
    n = 10 if case == "short" else 200
    temp = 20.0 + np.linspace(0, 30, n)
    relay = np.ones(n)
    ambient = None
    if case == "never_on":
        relay = np.zeros(n)
    if case == "at_ambient":
        temp, relay, ambient = np.full(n, 20.5), np.r_[np.ones(5), np.zeros(n - 5)], 20.0
    if case == "bad_relay":
        relay = np.full(n, 0.5)
    with pytest.raises(ValueError, match=message):
        identify(temp, relay, dt_s=DT, ambient_c=ambient)


def test_cli_identify_writes_params_that_simulate_and_evaluate_accept(tmp_path, capsys):
    tank = dict(mass_kg=150.0, h_w_per_m2_k=20.0, power_on_w=3000.0, ambient_c=18.0, eta=0.95)
    y, u, loss_factor, heat_rise = thermostat_trace(tank)
    trace = tmp_path / "trace.csv"
    lines = ["time_s,temp_c,relay"] + [
        f"{i * DT:g},{'' if np.isnan(a) else a},{'' if np.isnan(b) else int(b)}" for i, (a, b) in enumerate(zip(y, u))
    ]
    trace.write_text("\n".join(lines) + "\n")
    out = tmp_path / "tank.json"
    assert main(["identify", str(trace), "--power-w", "3000", "--ambient-c", "18", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "loss_factor" in printed and "heat_rise_c" in printed and str(out) in printed
    saved = json.loads(out.read_text())
    params = HeaterParams(**saved["params"])
    assert abs(float(params.loss_factor) / loss_factor - 1) < 0.05
    assert abs(float(params.heat_rise_c) / heat_rise - 1) < 0.05
    assert main(["simulate", "--param-file", str(out), "--controller", "optimal", "--deadline", "30"]) == 0
    assert "regret" in capsys.readouterr().out
    assert (
        main(["evaluate", "--param-file", str(out), "--param", "ambient_c=10", "--n-tasks", "20", "--no-progress"]) == 0
    )


def test_read_trace_names_the_row_and_column_of_a_bad_cell(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("temp_c,relay\n20,1\nhot,0\n")
    with pytest.raises(ValueError, match="row 3 column temp_c"):
        read_trace(bad)
    (tmp_path / "nocol.csv").write_text("temp,relay\n1,0\n")
    with pytest.raises(ValueError, match=r"lacks the column\(s\) \['temp_c'\]"):
        read_trace(tmp_path / "nocol.csv")
    (tmp_path / "uneven.csv").write_text("time_s,temp_c,relay\n0,1,0\n120,1,0\n300,1,0\n")
    with pytest.raises(ValueError, match="equal steps"):
        read_trace(tmp_path / "uneven.csv")


def test_param_file_errors_name_the_file_and_field(tmp_path):
    f = tmp_path / "p.json"
    f.write_text('{"mass_kg": -1}')
    with pytest.raises(SystemExit, match="mass_kg must be > 0"):
        main(["simulate", "--param-file", str(f)])
    f.write_text('{"volume": 3}')
    with pytest.raises(SystemExit, match="unknown field"):
        main(["simulate", "--param-file", str(f)])


# --- what real loggers write, and the mistakes identify names (hardening round two) ---

TANK = dict(mass_kg=150.0, h_w_per_m2_k=20.0, power_on_w=3000.0, ambient_c=18.0, eta=0.95)


def _write(path, header, rows, sep=","):
    path.write_text("\n".join([sep.join(header)] + [sep.join(row) for row in rows]) + "\n")
    return path


def _cell(x, fmt="{:.4f}"):
    return "" if np.isnan(x) else fmt.format(x)


def _log(**sensor):
    log = thermostat_log(TANK, seed=3, **sensor)
    return log["temp_c"], log["relay"]


def _fit_of(trace, **kw):
    return identify(trace["temp_c"], trace["relay"], dt_s=trace["dt_s"], ambient_c=18.0, **kw)


def test_empty_rows_are_missing_samples_and_blank_lines_are_ignored(tmp_path):
    y, u = _log()
    rows = [[_cell(a), _cell(b, "{:.0f}")] for a, b in zip(y, u)]
    lines = ["temp_c,relay"] + [",".join(r) for r in rows]
    lines.insert(100, "")  # a blank line: no sample
    (tmp_path / "t.csv").write_text("\n".join(lines) + "\n")
    trace = read_trace(tmp_path / "t.csv")
    assert trace["temp_c"].size == y.size and trace["missing"] == int(np.isnan(y).sum())
    expected = identify(np.round(y, 4), u, dt_s=DT, ambient_c=18.0)
    assert _fit_of(trace).loss_factor == pytest.approx(expected.loss_factor, rel=1e-9)


@pytest.mark.parametrize("unit, convert", [("K", lambda c: c + 273.15), ("F", lambda c: c * 9 / 5 + 32)])
def test_temperatures_in_another_unit_are_refused_by_name_and_converted_by_flag(tmp_path, unit, convert):
    y, u = _log()
    path = _write(
        tmp_path / "t.csv", ["temp_c", "relay"], [[_cell(convert(a)), _cell(b, "{:.0f}")] for a, b in zip(y, u)]
    )
    with pytest.raises(ValueError, match=f"--temp-unit {unit}"):
        read_trace(path)
    with pytest.raises(ValueError, match="outside the"):
        identify(convert(y), u, dt_s=DT)  # the API checks the same
    converted = read_trace(path, temp_unit=unit)
    np.testing.assert_allclose(converted["temp_c"], y, atol=1e-3)
    assert _fit_of(converted).loss_factor == pytest.approx(
        identify(y, u, dt_s=DT, ambient_c=18.0).loss_factor, rel=2e-3
    )


@pytest.mark.parametrize("unit, scale", [("min", 1 / 60), ("ms", 1000.0)])
def test_times_in_minutes_or_milliseconds_are_refused_by_name_and_read_by_flag(tmp_path, unit, scale):
    y, u = _log()
    rows = [[f"{i * DT * scale:g}", _cell(a), _cell(b, "{:.0f}")] for i, (a, b) in enumerate(zip(y, u))]
    path = _write(tmp_path / "t.csv", ["time_s", "temp_c", "relay"], rows)
    with pytest.raises(ValueError, match=f"--time-unit {unit}"):
        read_trace(path)
    assert read_trace(path, time_unit=unit)["dt_s"] == pytest.approx(DT)


def test_a_wrong_relay_column_is_named_by_the_residual_and_can_be_accepted():
    y, u = _log()
    wrong = np.where(np.isnan(u), np.nan, 1.0)
    with pytest.raises(ValueError, match="relay column is likely not the heater's state"):
        identify(y, wrong, dt_s=DT, ambient_c=18.0)
    fit = identify(y, wrong, dt_s=DT, ambient_c=18.0, check_fit=False)
    assert fit.residual_std_c > 3 * identify(y, u, dt_s=DT, ambient_c=18.0).residual_std_c


def test_an_inverted_relay_is_named_and_the_flag_fixes_it(tmp_path, capsys):
    y, u = _log()
    with pytest.raises(ValueError, match="relay looks inverted"):
        identify(y, 1.0 - u, dt_s=DT, ambient_c=18.0)
    path = _write(tmp_path / "t.csv", ["temp_c", "relay"], [[_cell(a), _cell(1 - b, "{:.0f}")] for a, b in zip(y, u)])
    with pytest.raises(SystemExit, match="relay looks inverted"):
        main(["identify", str(path), "--ambient-c", "18", "--power-w", "3000", "--out", str(tmp_path / "x.json")])
    assert (
        main(
            [
                "identify",
                str(path),
                "--ambient-c",
                "18",
                "--power-w",
                "3000",
                "--invert-relay",
                "--out",
                str(tmp_path / "tank.json"),
            ]
        )
        == 0
    )
    saved = json.loads((tmp_path / "tank.json").read_text())
    assert saved["params"]["mass_kg"] == pytest.approx(150.0, rel=0.05)


def test_real_logger_output_reads_as_the_clean_trace(tmp_path):
    """±1 s jitter, ISO timestamps, ';' with decimal commas and a 'Temp_C' header, and a gap
    of whole steps: each reads as the same trace on a 120 s grid."""
    import datetime

    y, u = _log(missing=0.0)
    rng = np.random.default_rng(0)
    keep = np.ones(y.size, bool)
    keep[200:203] = False  # three samples never logged
    start = datetime.datetime(2026, 3, 1, 0, 0, 0)
    rows = []
    for i in np.flatnonzero(keep):
        stamp = start + datetime.timedelta(seconds=i * DT + float(rng.uniform(-1, 1)))
        rows.append([stamp.isoformat(timespec="seconds"), f"{y[i]:.4f}".replace(".", ","), f"{u[i]:.0f}"])
    path = _write(tmp_path / "logger.csv", ["Timestamp", "Temp_C", "Relay"], rows, sep=";")
    trace = read_trace(path)
    assert trace["dt_s"] == pytest.approx(DT, rel=1e-3) and trace["temp_c"].size == y.size
    assert np.all(np.isnan(trace["temp_c"][200:203])) and trace["missing"] == 3
    expected = np.round(y, 4)
    expected[200:203] = np.nan
    np.testing.assert_allclose(trace["temp_c"], expected, atol=1e-9)


def test_irregular_sampling_is_refused_with_the_row(tmp_path):
    y, u = _log(missing=0.0)
    times = np.arange(y.size) * DT
    times[50:] += 40.0  # the clock jumps by a third of a step
    path = _write(
        tmp_path / "t.csv",
        ["time_s", "temp_c", "relay"],
        [[f"{t:g}", _cell(a), _cell(b, "{:.0f}")] for t, a, b in zip(times, y, u)],
    )
    with pytest.raises(ValueError, match="not on a fixed interval .*row 52"):
        read_trace(path)


def test_an_absurd_ambient_is_a_range_error_not_a_heat_rise_failure(tmp_path):
    y, u = _log()
    with pytest.raises(ValueError, match=r"ambient_c ranges from 1e\+09 to 1e\+09, outside the \(-40, 60\) degC"):
        identify(y, u, dt_s=DT, ambient_c=1e9)


def test_steps_with_a_draw_are_left_out_of_the_fit(tmp_path):
    """The home service's trace has a litres column: a drawn step has no model, so its
    transition is not fitted (the same as an unknown relay)."""
    y, u = _log(missing=0.0)
    litres = np.zeros(y.size)
    litres[100:110] = 5.0
    rows = [[f"{i * DT:g}", _cell(a), _cell(b, "{:.0f}"), f"{v:g}"] for i, (a, b, v) in enumerate(zip(y, u, litres))]
    trace = read_trace(_write(tmp_path / "t.csv", ["time_s", "temp_c", "relay", "litres"], rows))
    assert np.all(np.isnan(trace["relay"][100:110])) and not np.any(np.isnan(trace["relay"][:100]))
    cut = np.where(litres > 0, np.nan, u)
    assert _fit_of(trace).loss_factor == pytest.approx(
        identify(np.round(y, 4), cut, dt_s=DT, ambient_c=18.0).loss_factor
    )


# -- round three of hardening -------------------------------------------------------------
def test_a_stuck_sensor_is_refused_naming_it():
    """A constant 55.0 C log with a switching relay used to give a mass of 1.15e6 kg."""
    relay = np.tile([1.0] * 5 + [0.0] * 15, 36)
    with pytest.raises(ValueError, match=r"stays within 0 C .* relay is on for 25% .* sensor looks stuck"):
        identify(np.full(relay.size, 55.0), relay, dt_s=DT, ambient_c=18.0)


def test_an_inverted_relay_on_a_thermostat_day_is_named_before_the_residual():
    """The inversion check used to run only when the heat rise came out negative; here it
    comes out positive with a poor residual, and the residual check spoke first."""
    tank = random_tank(np.random.default_rng(1))
    log = thermostat_log(tank, seed=1)
    with pytest.raises(ValueError, match="relay looks inverted .* --invert-relay"):
        identify(log["temp_c"], 1.0 - log["relay"], dt_s=DT, ambient_c=tank["ambient_c"])


def test_a_row_far_in_the_future_is_named_as_a_gap(tmp_path):
    y, u = _log(missing=0.0)
    times = np.arange(y.size) * DT
    times[-1] = 1e12
    path = _write(
        tmp_path / "t.csv",
        ["time_s", "temp_c", "relay"],
        [[f"{t:.0f}", _cell(a), _cell(b, "{:.0f}")] for t, a, b in zip(times, y, u)],
    )
    with pytest.raises(ValueError, match=rf"rows {y.size} and {y.size + 1} are .* apart .* a wrong timestamp"):
        read_trace(path)


def test_a_log_whose_every_row_has_a_draw_says_so(tmp_path):
    y, u = _log(missing=0.0)
    path = _write(
        tmp_path / "t.csv",
        ["temp_c", "relay", "litres"],
        [[_cell(a), _cell(b, "{:.0f}"), "2.5"] for a, b in zip(y, u)],
    )
    with pytest.raises(ValueError, match=r"720 of its 720 rows with a relay state have a draw"):
        read_trace(path)


def test_a_negative_dt_is_refused_as_such(tmp_path):
    path = _write(tmp_path / "t.csv", ["temp_c", "relay"], [["50", "1"]] * 40)
    with pytest.raises(SystemExit, match=r"dt_s \(--dt-s\) must be a finite number of seconds > 0, got -1"):
        main(["identify", str(path), "--dt-s", "-1", "--out", str(tmp_path / "x.json")])


def test_a_byte_order_mark_and_a_duplicated_column(tmp_path):
    y, u = _log()
    rows = [[_cell(a), _cell(b, "{:.0f}")] for a, b in zip(y, u)]
    path = _write(tmp_path / "bom.csv", ["temp_c", "relay"], rows)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())  # what spreadsheet programs write
    assert read_trace(path)["temp_c"].size == y.size
    dup = _write(tmp_path / "dup.csv", ["temp_c", "relay", "litres", "litres"], [r + ["0", "1"] for r in rows])
    with pytest.raises(ValueError, match=r"the column litres appears 2 times \(columns \[3, 4\]\)"):
        read_trace(dup)


def test_a_long_log_reads_in_blocks_as_it_was_written(tmp_path):
    """More rows than a block of the reader (CHUNK), ISO timestamps, blank lines and a gap
    across block boundaries: the same arrays as the rows written, and the streamed fit
    equals the fit of the same samples as one array."""
    import datetime

    from jaxheat.plants import identify as module

    n = module.CHUNK + 5_000
    log = thermostat_log(TANK, steps=n, seed=4)
    keep = np.ones(n, bool)
    keep[module.CHUNK - 2 : module.CHUNK + 3] = False  # a gap across the block boundary
    start = datetime.datetime(2026, 1, 1)
    lines = ["Time;Temp_C;Relay"]
    for i in np.flatnonzero(keep):
        stamp = (start + datetime.timedelta(seconds=i * DT)).isoformat()
        lines.append(f"{stamp};{_cell(log['temp_c'][i]).replace('.', ',')};{_cell(log['relay'][i], '{:.0f}')}")
        if i % 40_000 == 7:
            lines.append("")
    (tmp_path / "long.csv").write_text("\n".join(lines) + "\n")
    trace = read_trace(tmp_path / "long.csv")
    expected = np.where(keep, np.round(log["temp_c"], 4), np.nan)
    np.testing.assert_array_equal(trace["temp_c"], expected)
    np.testing.assert_array_equal(np.isnan(trace["relay"]), ~keep | np.isnan(log["relay"]))
    assert trace["dt_s"] == DT  # a regular clock's dt, exactly
    fit = identify(trace["temp_c"], trace["relay"], dt_s=DT, ambient_c=18.0)
    monkeypatched = module.CHUNK
    try:
        module.CHUNK = 1 << 30  # one block: the fit as one array
        whole = identify(trace["temp_c"], trace["relay"], dt_s=DT, ambient_c=18.0)
    finally:
        module.CHUNK = monkeypatched
    # the blocks only change the order of the sums: far inside the standard errors
    assert abs(fit.loss_factor - whole.loss_factor) < 1e-3 * whole.loss_factor_se
    assert abs(fit.heat_rise_c - whole.heat_rise_c) < 1e-3 * whole.heat_rise_c_se
    assert fit.heat_rise_c_se == pytest.approx(whole.heat_rise_c_se, rel=1e-6)

"""jaxheat.identify: the tank's constants from its own log, and the CLI round trip."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxheat.apps.cli import main
from jaxheat.identify import identify, read_trace, thermostat_log
from jaxheat.params import HeaterParams

DT = 120.0


def thermostat_trace(tank: dict, seed=0, **sensor):
    """One day of a thermostat (on below 55, off above 60) on the reference env, logged by a
    noisy, quantised sensor with missing rows. Returns (temp_c, relay, loss_factor, heat_rise_c)."""
    log = thermostat_log(tank, seed=seed, **sensor)
    p = HeaterParams(**tank)
    return log["temp_c"], log["relay"], float(p.loss_factor), float(p.heat_rise_c)


def random_tank(rng, loss_w_per_k=(5.0, 150.0)):
    loss = float(np.exp(rng.uniform(*np.log(loss_w_per_k))))
    return dict(mass_kg=float(rng.uniform(30, 300)), h_w_per_m2_k=loss / 1.5, power_on_w=float(rng.uniform(1000, 6000)),
                ambient_c=float(rng.uniform(0, 30)), eta=float(rng.uniform(0.8, 1.0)))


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
    np.testing.assert_allclose([float(params.loss_factor), float(params.heat_rise_c)], [loss_factor, heat_rise], rtol=1e-5)
    np.testing.assert_allclose(float(params.mass_kg), 150.0, rtol=1e-5)  # power and eta given: the mass itself


@pytest.mark.parametrize("case, message", [
    ("never_on", "relay is never on"),
    ("always_on", "relay is always on"),
    ("at_ambient", "never moves more than 2 degC away from ambient"),
    ("short", "valid temperature samples"),
    ("bad_relay", "relay must be 0"),
])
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
    lines = ["time_s,temp_c,relay"] + [f"{i * DT:g},{'' if np.isnan(a) else a},{'' if np.isnan(b) else int(b)}"
                                       for i, (a, b) in enumerate(zip(y, u))]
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
    assert main(["evaluate", "--param-file", str(out), "--param", "ambient_c=10", "--n-tasks", "20",
                 "--no-progress"]) == 0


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

"""Fleets: the same homes wherever they run, blocks bit for bit, the limit at every step, parity
with the NumPy reference, events, and the command line."""

import json

import jax
import numpy as np
import pytest

from jaxheat.apps.cli import main
from jaxheat.fleet.bound import cold_litres_bound
from jaxheat.fleet.controllers import Coordinated, EventResponse, PriceAware, ShadowPrice, Thermostats, Tracking
from jaxheat.fleet.homes import make_fleet
from jaxheat.fleet.reference import reference_fleet_run
from jaxheat.fleet.registry import shadow_prices
from jaxheat.fleet.run import compare_runs, run_fleet
from jaxheat.fleet.signals import Event, fleet_signals, parse_event


@pytest.fixture(scope="module")
def small_fleet():
    return make_fleet(48, seed=3, groups=2)


def test_a_home_is_the_same_home_in_any_share_of_the_fleet():
    whole, part = make_fleet(100, seed=5), make_fleet(60, seed=5, first_home=40)
    for a, b in zip(jax.tree.leaves(whole.slice(40, 100)), jax.tree.leaves(part)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    p = whole.params
    assert 80 <= p.mass_kg.min() and p.mass_kg.max() <= 300
    assert 1.0 <= (p.h_w_per_m2_k * p.area_m2).min() and (p.h_w_per_m2_k * p.area_m2).max() <= 4.0
    assert np.all(p.power_on_w % 100 == 0) and 1500 <= p.power_on_w.min() and p.power_on_w.max() <= 4500


def test_homes_in_blocks_give_the_fleet_of_one_pass_bit_for_bit():
    fleet = make_fleet(100, seed=1)  # 4 blocks of 32 pad 28 homes that count nowhere
    signals = fleet_signals(fleet, 2, events=[Event("shed", 17.0, 2.0)])
    whole = run_fleet(fleet, EventResponse(), signals, 2, block_size=None)
    blocked = run_fleet(fleet, EventResponse(), signals, 2, block_size=32)
    np.testing.assert_array_equal(whole.load_units, blocked.load_units)
    np.testing.assert_array_equal(whole.temp_hist, blocked.temp_hist)
    assert whole.temp_hist.sum(1).tolist() == [100] * 1440
    for name in whole.per_home:
        np.testing.assert_array_equal(whole.per_home[name], blocked.per_home[name])


def test_the_coordinator_holds_the_limit_at_every_step_and_matches_the_numpy_reference(small_fleet):
    baseline = run_fleet(small_fleet, Thermostats(), fleet_signals(small_fleet, 1), 1)
    limit = np.full(720, 0.5 * baseline.load_w.max())
    events = [Event("shed", 17.0, 2.0, group=1), Event("advanced_load_up", 14.0, 2.0, group=0)]
    signals = fleet_signals(small_fleet, 1, limit_w=limit, events=events)
    for controller in (EventResponse(), Coordinated()):
        run = run_fleet(small_fleet, controller, signals, 1)
        loads, _, temps, cold = reference_fleet_run(small_fleet, controller, signals, 1)
        assert np.mean(loads == run.load_units) >= 0.99  # a float32 tie may flip a decision, rarely
        assert np.sum(np.abs(temps - run.per_home["final_temp_c"]) > 1e-3) <= 1
        np.testing.assert_allclose(cold, run.per_home["cold_l"], atol=0.5)
    assert np.all(run.load_w <= run.limit_w) and np.all(loads <= signals.limit_units)
    assert np.any(baseline.load_w > limit)  # the limit binds


def test_a_shed_cuts_the_fleets_load_and_its_rebound_is_reported():
    fleet = make_fleet(400, seed=2)
    baseline = run_fleet(fleet, Thermostats(), fleet_signals(fleet, 1), 1)
    events = [Event("shed", 17.0, 2.0)]
    run = run_fleet(fleet, EventResponse(), fleet_signals(fleet, 1, events=events), 1)
    shed = run.window(17.0, 2.0)
    assert run.load_w[shed].mean() < 0.3 * baseline.load_w[shed].mean()
    metrics = compare_runs(run, baseline, events, mean_element_kw=3.0)
    assert metrics["event0_shed_kw_per_heater"] > 0.2
    assert metrics["event0_rebound_vs_baseline_peak"] > 1.0  # the thermostats all come back at once
    assert metrics["pnnl_shed_kw_scaled"] == pytest.approx(1.64 * 3.0 / 4.5)
    bound = cold_litres_bound(fleet, 1)  # no controller serves fewer cold litres, home by home
    for r in (baseline, run):
        assert np.all(bound <= r.per_home["cold_l"] + 1e-3)
    assert bound.sum() < baseline.per_home["cold_l"].sum()


def test_bad_fleet_inputs_are_refused_with_the_field_and_range(small_fleet):
    with pytest.raises(ValueError, match="Event.kind must be one of"):
        Event("dim", 1.0, 1.0)
    with pytest.raises(ValueError, match="Event.group must be in \\[0, 2\\)"):
        fleet_signals(small_fleet, 1, events=[Event("shed", 1.0, 1.0, group=5)])
    with pytest.raises(ValueError, match="limit_w must be a number of W >= 0"):
        fleet_signals(small_fleet, 1, limit_w=np.nan)
    with pytest.raises(ValueError, match="KIND@START_H:DURATION_H"):
        parse_event("shed17")
    with pytest.raises(ValueError, match=r"num_homes must be an integer in \[1, 2\*\*31\)"):
        make_fleet(0)
    with pytest.raises(ValueError, match="signals cover 720 steps, the run needs 1440"):
        run_fleet(small_fleet, Thermostats(), fleet_signals(small_fleet, 1), 2)


def test_the_fleet_command_writes_its_table_figure_and_csv(tmp_path, capsys):
    out = tmp_path / "fleet"
    assert (
        main(["fleet", "--homes", "64", "--days", "1", "--event", "shed@17:2", "--out", str(out), "--no-progress"]) == 0
    )
    text = capsys.readouterr().out
    assert "| coordinated |" in text and "| thermostat |" in text and "rebound / baseline peak" in text
    header = (out / "fleet.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["step", "time_h", "limit_w", "thermostat_w"] and "coordinated_temp_p50_c" in header
    assert len((out / "fleet.csv").read_text().splitlines()) == 721
    assert (out / "fleet.png").read_bytes()[:4] == b"\x89PNG"
    runs = json.loads((out / "summary.json").read_text())["runs"]
    assert [r["controller"] for r in runs] == ["thermostat", "event", "coordinated"]
    assert runs[2]["steps_over_limit"] == 0
    with pytest.raises(SystemExit, match="ends after the run's 1 days"):
        main(["fleet", "--homes", "8", "--days", "1", "--event", "shed@23:2", "--out", str(out)])


@pytest.mark.slow
def test_a_fleet_of_stratified_tanks_holds_the_limit():
    from jaxheat.scenarios.tanks import stratified_home

    fleet = make_fleet(64, seed=4, base=stratified_home())
    baseline = run_fleet(fleet, Thermostats(), fleet_signals(fleet, 1), 1)
    run = run_fleet(fleet, Coordinated(), fleet_signals(fleet, 1, limit_w=0.5 * baseline.load_w.max()), 1)
    assert np.all(run.load_w <= run.limit_w) and run.load_w.max() < baseline.load_w.max()


def test_a_heat_pump_fleet_is_refused_until_its_own_thermostat_can_be_held():
    from jaxheat.scenarios.tanks import heat_pump_home

    with pytest.raises(ValueError, match="base must be a HeaterParams .* got HeatPumpParams"):
        make_fleet(4, base=heat_pump_home())


def test_price_aware_homes_move_their_heating_out_of_a_priced_window_and_the_shadow_price_holds_the_limit():
    fleet = make_fleet(300, seed=6)
    price = np.zeros(720)
    price[480:600] = 1.0  # 16-20 h
    calm = run_fleet(fleet, PriceAware.for_fleet(fleet), fleet_signals(fleet, 1), 1)
    priced = run_fleet(fleet, PriceAware.for_fleet(fleet), fleet_signals(fleet, 1, price=price), 1)
    inside, after = slice(480, 600), slice(600, 720)
    assert priced.load_w[inside].sum() < 0.5 * calm.load_w[inside].sum()
    assert priced.load_w[after].sum() > calm.load_w[after].sum()
    assert priced.load_w.sum() == pytest.approx(calm.load_w.sum(), rel=0.1)
    limit = np.full(720, np.inf)
    limit[480:660] = 0.6 * calm.load_w[480:660].max()
    signals = fleet_signals(fleet, 1, limit_w=limit)
    homes = PriceAware.for_fleet(fleet)
    shadowed, over = shadow_prices(fleet, homes, signals, 1, iterations=2)
    assert len(over) == 2 and np.all(shadowed.price >= 0) and shadowed.price[480:660].max() > 0
    run = run_fleet(fleet, ShadowPrice(homes), shadowed, 1)
    assert np.all(run.load_w <= run.limit_w)


def test_tracking_follows_a_target_load_within_one_element_and_never_above_it():
    fleet = make_fleet(200, seed=7)
    target = np.full(720, np.inf)
    target[300:420] = 300e3  # 10-14 h: 300 kW, about twice what the homes ask for then
    run = run_fleet(fleet, Tracking(), fleet_signals(fleet, 1, target_w=target), 1)
    window = run.load_w[300:420]
    assert np.all(window <= 300e3)
    assert np.mean(window >= 300e3 - fleet.params.power_on_w.max()) >= 0.9
    calm = run_fleet(fleet, EventResponse(), fleet_signals(fleet, 1), 1)
    assert window.mean() > 1.5 * calm.load_w[300:420].mean()  # it loads the fleet up to the target
    np.testing.assert_array_equal(run.load_w[:300], calm.load_w[:300])  # no target: the homes' own requests


@pytest.mark.slow
def test_reproduce_writes_the_fleet_report(tmp_path, capsys):
    out = tmp_path / "fleet"
    assert main(["reproduce", "--fleet", "--out", str(out)]) == 0
    assert "| shadow-price |" in capsys.readouterr().out
    runs = {r["controller"]: r for r in json.loads((out / "summary.json").read_text())["runs"]}
    assert runs["coordinated"]["steps_over_limit"] == 0 and runs["shadow-price"]["steps_over_limit"] == 0
    assert runs["coordinated"]["cold_l_per_home_day_increase"] <= 0.5
    assert runs["coordinated"]["event0_rebound_vs_baseline_peak"] <= 1.1
    assert "| coordinated |" in (out / "README.md").read_text()

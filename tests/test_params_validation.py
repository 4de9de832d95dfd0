import math

import jax
import numpy as np
import pytest

import jaxheat
from jaxheat import HeaterParams, Task
from jaxheat.controllers import BangBang
from jaxheat.evaluation.evaluator import evaluate


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("mass_kg", 0.0, "mass_kg must be > 0"),
        ("mass_kg", -3.0, "mass_kg must be > 0"),
        ("cp_j_per_kg_k", 0.0, "cp_j_per_kg_k must be > 0"),
        ("dt_s", -1.0, "dt_s must be > 0"),
        ("power_on_w", 0.0, "power_on_w must be > 0"),
        ("eta", 0.0, "eta must be in (0, 1]"),
        ("eta", 1.2, "eta must be in (0, 1]"),
        ("mass_kg", math.nan, "mass_kg must be finite"),
        ("ambient_c", math.inf, "ambient_c must be finite"),
        ("h_w_per_m2_k", -1.0, "h_w_per_m2_k must be >= 0"),
        ("dt_s", 3000.0, "loss factor"),  # 75*3000/(50*4184) > 1: explicit Euler unstable
    ],
)
def test_bad_params_raise_value_error_naming_the_field(field, value, message):
    params = HeaterParams().replace(**{field: value})
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)").replace("*", r"\*")):
        jaxheat.reset(jax.random.key(0), params, Task())


@pytest.mark.parametrize(
    "task, message",
    [
        (Task(t0_c=math.nan), "t0_c must be finite"),
        (Task(target_c=math.inf), "target_c must be finite"),
        (Task(deadline_steps=0), "deadline_steps must be an integer >= 1"),
        (Task(deadline_steps=-5), "deadline_steps must be an integer >= 1"),
        (Task(deadline_steps=2.5), "deadline_steps must be an integer >= 1"),
        (Task(t0_c=-300.0), "t0_c must be in"),
    ],
)
def test_bad_tasks_raise_value_error_naming_the_field(task, message):
    with pytest.raises(ValueError, match=message):
        jaxheat.reset(jax.random.key(0), HeaterParams(), task)


def test_evaluate_validates_batched_fields_and_reports_the_bad_values():
    tasks = Task(t0_c=np.array([20.0, 20.0]), target_c=60.0, deadline_steps=np.array([30, 0]))
    with pytest.raises(ValueError, match="deadline_steps"):
        evaluate(BangBang(), HeaterParams(), tasks)
    with pytest.raises(ValueError, match="mass_kg"):
        evaluate(BangBang(), HeaterParams(mass_kg=np.array([50.0, -1.0])), Task())


def test_validation_is_skipped_under_jit_so_reset_stays_jittable():
    state, obs = jax.jit(lambda k, p: jaxheat.reset(k, p))(jax.random.key(0), HeaterParams())
    assert obs.shape == (4,)


def test_task_distribution_rejects_bad_ranges():
    with pytest.raises(ValueError, match="deadline_steps"):
        jaxheat.TaskDistribution(deadline_steps=(0, 10))
    with pytest.raises(ValueError, match="t0_c"):
        jaxheat.TaskDistribution(t0_c=(30.0, 10.0))


@pytest.mark.parametrize(
    "overrides, message",
    [
        (dict(ambient_c=291.5), r"ambient_c must be in \(-40, 60\) degC"),
        (dict(ambient_c=-45.0), r"ambient_c must be in \(-40, 60\) degC"),
        (dict(mains_c=120.0), r"mains_c must be in \(0, 100\) degC"),
        (dict(max_temp_c=105.0), r"max_temp_c must be in \(0, 100\) degC"),
        (dict(power_on_w=1e12), r"power_on_w per litre .* must be <= 500 W per litre"),
        (dict(dt_s=600.0), r"loss time constant .* must be <= 0.2"),
    ],
)
def test_physically_absurd_params_are_refused_with_the_bound(overrides, message):
    with pytest.raises(ValueError, match=message):
        jaxheat.validate_params(HeaterParams(**overrides))


@pytest.mark.parametrize(
    "task, message",
    [
        (Task(t0_c=-5.0), r"t0_c must be in \(0, 100\) degC"),
        (Task(target_c=120.0), r"target_c must be in \(0, 100\) degC"),
        (Task(price=np.zeros(60), carbon=np.zeros(70)), "price and Task.carbon must cover the same steps"),
    ],
)
def test_tasks_outside_liquid_water_or_with_mismatched_signals_are_refused(task, message):
    with pytest.raises(ValueError, match=message):
        evaluate(BangBang(), HeaterParams(), task, with_optimum=False)


def test_the_mode_fields_of_before_are_refused_everywhere_naming_the_spec_that_holds_them(tmp_path):
    from jaxheat.core.params import load_params
    from jaxheat.scenarios import daily

    with pytest.raises(TypeError, match=r"no field 'continuing'.*EpisodeSpec\(continuing=True\)"):
        HeaterParams(continuing=True)
    with pytest.raises(TypeError, match=r"no field 'forecast_steps'.*ObservationSpec\(forecast_steps=k\)"):
        HeaterParams().replace(forecast_steps=4)
    with pytest.raises(TypeError, match=r"no field 'draw_information'.*ObservationSpec\(information="):
        daily.scenario_params(draw_information="history")
    with pytest.raises(ValueError, match=r"no field 'draw_forecast_bins'.*ObservationSpec"):
        load_params(overrides=["draw_forecast_bins=2"])
    path = tmp_path / "p.json"
    path.write_text('{"forecast_steps": 3, "continuing": false, "mass_kg": 80}')
    with pytest.raises(ValueError, match=r"param file .*no field 'continuing', 'forecast_steps'"):
        load_params(path)
    path.write_text('{"mass_kg": 80}')
    assert load_params(path).mass_kg == 80.0
    with pytest.raises(ValueError, match="mass_kg must be a number, got 'heavy'"):
        load_params(overrides=["mass_kg=heavy"])


def test_specs_refuse_bad_values_by_field_and_read_their_json_form():
    from jaxheat.episode.information import FORECAST, HISTORY
    from jaxheat.episode.specs import EpisodeSpec, ObservationSpec

    for bad, message in (
        (dict(forecast_steps=2.5), r"ObservationSpec.forecast_steps must be an integer in \[0, 10000\], got 2.5"),
        (dict(draw_forecast_bins=-1), r"draw_forecast_bins must be an integer in \[0, 1000\], got -1"),
        (dict(draw_bin_steps=0), r"draw_bin_steps must be an integer in \[1, 10000\], got 0"),
        (dict(forecast_steps="4"), r"forecast_steps must be an integer in \[0, 10000\], got '4'"),
    ):
        with pytest.raises(ValueError, match=message):
            ObservationSpec(**bad)
    with pytest.raises(TypeError, match="ObservationSpec.information must be an information mode"):
        ObservationSpec(information="history")
    with pytest.raises(TypeError, match="EpisodeSpec.continuing must be True or False"):
        EpisodeSpec(continuing=1)
    spec = ObservationSpec(forecast_steps=4, draw_forecast_bins=12, draw_bin_steps=15, information=HISTORY)
    assert ObservationSpec.from_dict(spec.to_dict()) == spec and hash(ObservationSpec.from_dict(spec.to_dict()))
    assert spec != spec.replace(information=FORECAST)  # modes compare by class
    assert EpisodeSpec.from_dict({"continuing": True}) == EpisodeSpec(continuing=True)
    with pytest.raises(ValueError, match="information must be one of oracle, history, forecast, got 'psychic'"):
        ObservationSpec.from_dict({"information": "psychic"})
    with pytest.raises(ValueError, match="an episode spec is a JSON object"):
        EpisodeSpec.from_dict({"continuing": True, "deadline": 3})

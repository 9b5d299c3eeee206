"""The HeartMate 3 and HeartMate II blocks without a simulation: the H-Q fits against the
published points in their data files, the artificial pulse's schedule, the motor and the
device's flow estimate, and the one-line errors of bad input (issue 21)."""

from __future__ import annotations

import numpy as np
import pytest

from vadlab.blocks.signals import RPM_TO_RAD_S
from vadlab.errors import InputError
from vadlab.model.parameters import ParameterSet
from vadlab.pumps import PUMPS
from vadlab.pumps.head_surface import fit_errors, fit_head_surface, surface
from vadlab.pumps.heartmate3 import pulse_rpm_at
from vadlab.pumps.motor import (
    drive_current_power,
    estimated_flow,
    load_torque,
    motor_kernel_values,
    viscosity,
)
from vadlab.scenarios.protocol import Protocol

FITTED = ("heartmate3", "heartmate2")


@pytest.mark.parametrize("name", FITTED)
def test_the_head_surface_holds_the_published_points(name):
    """Acceptance: RMSE <= 5 mmHg over the published speeds, against the points in the data
    file (the fit's targets); no speed worse than 5 mmHg either."""
    block = PUMPS.get(name)
    points = block.published_hq()
    errors = fit_errors(block.head_coefficients(block.defaults()), points)
    assert errors["all"][0] <= 5.0
    assert all(rmse <= 5.0 for key, (rmse, _) in errors.items() if key != "all"), errors
    assert len(points) >= 3


@pytest.mark.parametrize("name", FITTED)
def test_the_data_file_holds_the_least_squares_fit(name):
    """The coefficients shipped are scipy's least-squares fit to the shipped points (a point
    edited without refitting fails here)."""
    block = PUMPS.get(name)
    shipped = np.array(block.head_coefficients(block.defaults()))
    refit = fit_head_surface(block.published_hq())
    np.testing.assert_allclose(shipped, refit, rtol=2e-6)


def test_the_heartmate3_points_are_the_digitised_6000_rpm_curve():
    q, h = PUMPS.get("heartmate3").published_hq()[6000.0]
    assert list(zip(q, h)) == [(0, 131), (2, 120), (4, 105), (6, 70), (7, 36), (7.4, 22)]


def test_the_heartmate2_points_lie_on_the_modelica_quadratic():
    """Points implied by Q = 245.16 - 3.6 dP + 0.0119 dP^2 (mL/s) at 9000 rpm."""
    q, dp = PUMPS.get("heartmate2").published_hq()[9000.0]
    np.testing.assert_allclose(q, (245.16 - 3.6 * dp + 0.0119 * dp ** 2) * 0.06, atol=6e-4)


def test_a_worse_surface_would_fail_the_bound():
    """The RMSE bound can fail: dropping the cubic term of the HeartMate 3 surface leaves
    more than 5 mmHg."""
    block = PUMPS.get("heartmate3")
    k = np.array(block.head_coefficients(block.defaults()))
    k[3] = 0.0
    assert fit_errors(k, block.published_hq())["all"][0] > 5.0


def test_the_compiled_head_is_the_fitted_surface():
    block = PUMPS.get("heartmate3")
    values = block.defaults()
    p = block.kernel_parameters(values, "instant")
    head = block.kernel_module().head
    for rpm, q in ((3000.0, 2.0), (5400.0, 4.3), (9000.0, 9.0)):
        assert head(p, 0, rpm * RPM_TO_RAD_S, q / 0.06) == pytest.approx(
            surface(block.head_coefficients(values), rpm / 1000.0, q), rel=1e-12)


# --- the artificial pulse -----------------------------------------------------------------

def _pulse(rpm, t, **changes):
    v = {**PUMPS.get("heartmate3").defaults(), **changes}
    return pulse_rpm_at(rpm, t, v["pulse_on"], v["pulse_period_s"], v["pulse_down_s"],
                        v["pulse_up_s"], v["pulse_depth_rpm"], v["pulse_rise_rpm"],
                        v["pulse_min_speed_rpm"])


def test_the_pulse_dips_then_rises_every_two_seconds():
    fs = 200.0
    t = np.arange(0, 2400) / fs
    rpm = np.array([_pulse(5400.0, ti) for ti in t])
    phase = np.round((t % 2.0) * fs).astype(int)            # samples into the period
    assert np.all(rpm[phase < 30] == 3400.0)                # 0 <= phase < 0.15 s
    assert np.all(rpm[(phase >= 30) & (phase < 70)] == 7400.0)   # 0.15 - 0.35 s
    assert np.all(rpm[phase >= 70] == 5400.0)


def test_the_pulse_runs_only_from_4000_rpm_and_when_on():
    assert _pulse(3999.0, 0.05) == 3999.0
    assert _pulse(4000.0, 0.05) == 2000.0
    assert _pulse(5400.0, 0.05, pulse_on=0.0) == 5400.0
    block = PUMPS.get("heartmate3")
    assert block.pulse_schedule(block.defaults(), 5400.0) == (2.0, (0.0, 0.15, 0.35))
    assert block.pulse_schedule(block.defaults(), 3500.0) is None
    assert PUMPS.get("heartmate2").pulse_schedule(PUMPS.get("heartmate2").defaults(),
                                                  9400.0) is None


def test_the_pulse_switches_off_per_patient():
    patient = ParameterSet.preset("lvad").with_pump("heartmate3", {"pulse_on": 0.0})
    assert patient["pulse_on"] == 0.0
    assert patient.replace(pulse_on=1.0)["pulse_on"] == 1.0


# --- the motor and the device's flow estimate ----------------------------------------------

def _steady(name, rpm, q_l_min, **changes):
    v = {**PUMPS.get(name).defaults(), **changes}
    friction, friction_set, q_max = motor_kernel_values(v)
    w = rpm * RPM_TO_RAD_S
    c = (v["torque_w3"], v["torque_qw2"], v["torque_qw"], v["torque_qq"])
    torque = load_torque(w, q_l_min / 0.06, friction, *c)
    current, power = drive_current_power(torque, w, v["motor_kt"], v["motor_resistance"])
    return current, power, estimated_flow(torque, w, friction_set, *c, q_max) * 0.06


def test_viscosity_meets_its_anchors():
    assert viscosity(0.0) == pytest.approx(1.2)
    assert viscosity(45.0) == pytest.approx(3.5)


@pytest.mark.parametrize("name,rpm", [("heartmate3", 5400.0), ("heartmate2", 9400.0),
                                      ("ventrassist", 2400.0)])
def test_the_estimate_inverts_the_steady_map(name, rpm):
    """At steady speed with the patient's haematocrit entered, the estimate is the flow."""
    for q in (1.0, 3.0, 5.0):
        assert _steady(name, rpm, q)[2] == pytest.approx(q, rel=1e-9)


def test_the_heartmate3_current_flow_map_is_two_valued():
    """Beyond the torque's peak (7 L/min at 5400 rpm) one current means two flows; the
    device reads the lower branch, so a high flow is estimated low."""
    i6, _, _ = _steady("heartmate3", 5400.0, 6.0)
    i8, _, est8 = _steady("heartmate3", 5400.0, 8.0)
    assert i8 == pytest.approx(i6, rel=0.02)
    assert est8 < 7.01
    # the axial pump's current rises with flow: one-valued
    assert _steady("heartmate2", 9400.0, 8.0)[0] > _steady("heartmate2", 9400.0, 6.0)[0]


def test_a_wrong_haematocrit_setting_biases_the_estimate():
    """Entering a higher haematocrit than the patient's assumes more friction: the flow is
    estimated low (and the other way round)."""
    low = _steady("heartmate3", 5400.0, 4.0, estimator_hematocrit=45.0)[2]
    high = _steady("heartmate3", 5400.0, 4.0, estimator_hematocrit=25.0)[2]
    assert low < 4.0 < high


def test_power_is_in_the_clinical_band_at_the_typical_operating_point():
    """The motor constants were chosen for it (a target, docs/pumps.md): below the 10 W the
    HeartMate 3 sheet asks to report, 4-7 W for the HeartMate II."""
    assert 3.0 < _steady("heartmate3", 5400.0, 4.3)[1] < 10.0
    assert 4.0 < _steady("heartmate2", 9400.0, 5.0)[1] < 7.0


# --- bad input: one line naming the pump and its range ---------------------------------------

@pytest.mark.parametrize("name,setting", [("ventrassist", "pulse_on"),
                                          ("heartmate2", "pulse_depth_rpm")])
def test_a_pulse_setting_on_a_pump_without_one_is_refused(name, setting):
    with pytest.raises(InputError) as err:
        ParameterSet.preset("lvad").with_pump(name, {setting: 1.0})
    msg = str(err.value)
    assert "\n" not in msg and name in msg and "has no artificial pulse" in msg
    assert "rpm" in msg and "heartmate3" in msg
    on_own = ParameterSet.preset("lvad").with_pump(name)
    with pytest.raises(InputError, match=f"the {name} pump .*has no artificial pulse"):
        on_own.replace(**{setting: 1.0})


def test_a_pulse_setting_in_a_parameter_file_is_refused(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('inherits = "lvad"\n[pump]\nname = "heartmate2"\n'
                 '[pump.parameters]\npulse_on = 1.0\n')
    with pytest.raises(InputError, match="heartmate2 pump .*6000-15000 rpm.*no artificial"):
        ParameterSet.from_toml(f)


def test_a_pulse_flag_other_than_0_or_1_is_refused():
    with pytest.raises(InputError, match="pulse_on: must be 1 .* or 0"):
        ParameterSet.preset("lvad").with_pump("heartmate3", {"pulse_on": 0.5})


@pytest.mark.parametrize("name,rpm", [("heartmate3", 2000.0), ("heartmate3", 9500.0),
                                      ("heartmate2", 5000.0), ("heartmate2", 16000.0)])
def test_a_set_speed_outside_the_pumps_range_is_refused(name, rpm):
    block = PUMPS.get(name)
    with pytest.raises(InputError) as err:
        block.check_operating_speed(rpm, "rpm")
    msg = str(err.value)
    assert "\n" not in msg and name in msg
    assert f"{block.speed_min_rpm:g}-{block.speed_max_rpm:g} rpm" in msg
    with pytest.raises(InputError, match=f"{name} pump"):
        Protocol(initial_speed_rpm=rpm).for_pump(block)


def test_a_speed_beyond_the_physical_limit_is_refused():
    with pytest.raises(InputError, match="heartmate3 pump's range .0-11000 rpm"):
        PUMPS.get("heartmate3").check_speed(12000.0)


def test_the_new_blocks_validate():
    for name in ("ventrassist", *FITTED):
        PUMPS.get(name).validate_block()


# --- every workflow on a chosen pump -----------------------------------------------------------

@pytest.mark.parametrize("command", ["study", "compare", "faults", "robustness", "sensitivity",
                                     "detect-eval", "tune-pid", "tune-mfac"])
def test_every_workflow_takes_pump(command):
    from vadlab.cli.main import build_parser

    args = build_parser().parse_args([command, "--pump", "heartmate3", "--out", "x.toml"])
    assert args.pump == "heartmate3"


def test_the_study_configuration_carries_the_pump():
    from vadlab.cli.main import build_parser
    from vadlab.cli.study import config_from_args

    parser = build_parser()
    config = config_from_args(parser.parse_args(["study", "--pump", "heartmate3", "--out", "x"]))
    assert config.pump == "heartmate3" and config.nominal_patient().pump.name == "heartmate3"
    assert config_from_args(parser.parse_args(["study", "--out", "x"])).pump is None


def test_an_unknown_pump_at_the_command_line_is_exit_2(tmp_path, capsys):
    from vadlab.cli import main

    assert main(["study", "--pump", "hvad", "--patients", "1", "--out",
                 str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "hvad" in err
    assert not (tmp_path / "s").exists()


def test_the_rl_environment_acts_in_the_pumps_range():
    pytest.importorskip("gymnasium")
    from vadlab.rl.env import LVADEnv

    env = LVADEnv(patients=1, pump="heartmate3")
    assert (float(env.action_space.low[0]), float(env.action_space.high[0])) == (3000.0, 9000.0)


def test_the_api_patient_on_a_pump():
    import vadlab as vl

    assert vl.Patient.preset("lvad", pump="heartmate2").pump.name == "heartmate2"
    assert vl.Patient.preset("lvad").pump.name == "ventrassist"


def test_the_pumps_own_pulse_is_not_the_controllers_effort():
    """On a pump that modulates its speed the effort and settling metrics read the set speed:
    a constant set speed under the artificial pulse costs nothing and settles at once, while
    the rotor's trace would count 8000 rpm per period."""
    from vadlab.blocks.signals import N_BEAT_COLS, N_CHANNELS, Ch
    from vadlab.experiments.metrics import modulates_speed, standard_metrics

    fs, n = 200.0, 200 * 60
    t = np.arange(n) / fs
    ch = np.zeros((n, N_CHANNELS))
    ch[:, Ch.SPEED_COMMAND] = 5400.0
    ch[:, Ch.SPEED] = [_pulse(5400.0, ti) for ti in t]
    beats = np.full((0, N_BEAT_COLS), np.nan)
    rotor = standard_metrics(ch, beats, fs, 10.0, onset_s=30.0)
    set_ = standard_metrics(ch, beats, fs, 10.0, onset_s=30.0, set_speed=True)
    assert rotor["speed_total_variation_rpm"] == pytest.approx(25 * 8000.0, rel=0.01)
    assert set_["speed_total_variation_rpm"] == 0.0 and set_["settling_time_s"] == 0.0
    assert np.isnan(rotor["settling_time_s"])
    hm3 = ParameterSet.preset("lvad").with_pump("heartmate3")
    assert modulates_speed(hm3.pump, hm3)
    assert not modulates_speed(hm3.pump, hm3.replace(pulse_on=0.0))
    va = ParameterSet.preset("lvad")
    assert not modulates_speed(va.pump, va)


def _doc_surface_pump_source() -> str:
    """The new surface pump that docs/add-a-pump.md shows, as its code block stands."""
    import re
    import textwrap
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "add-a-pump.md").read_text()
    blocks = [textwrap.dedent(b) for b in re.findall(r"```python\n(.*?)```", doc, re.S)]
    (source,) = [b for b in blocks if "(SurfacePump):" in b]
    return source


def test_the_documented_surface_pump_is_a_pump(tmp_path, monkeypatch):
    """docs/add-a-pump.md's short surface pump is a complete block: given the HeartMate II's
    data file (its ``data_file`` line pointed at a copy), it passes the block checks, its
    kernels are its own module's, and its kernel array, head and motor taps are the
    HeartMate II's to the bit (the same equations on the same data)."""
    import importlib
    import shutil

    source = _doc_surface_pump_source()
    hm2 = PUMPS.get("heartmate2")
    data = tmp_path / "mypump.toml"
    shutil.copy(hm2.data_path(), data)
    assert 'data_file = "mypump.toml"' in source
    source = source.replace('data_file = "mypump.toml"', f"data_file = {str(data)!r}")
    (tmp_path / "doc_mypump.py").write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("doc_mypump")
    pump = module.MyPump
    pump.validate_block()
    assert pump.kernel_module() is module
    values = pump.defaults()
    assert values == hm2.defaults()
    p_mine = pump.kernel_parameters(values, "rotor")
    p_hm2 = hm2.kernel_parameters(values, "rotor")
    assert p_mine.tobytes() == p_hm2.tobytes()
    assert pump.fastest_rate(values, 0.5) == hm2.fastest_rate(values, 0.5)
    hm2_module = hm2.kernel_module()
    omega, command, q = 9400.0 * RPM_TO_RAD_S, 9600.0 * RPM_TO_RAD_S, 80.0
    assert module.head(p_mine, 0, omega, q) == hm2_module.head(p_hm2, 0, omega, q)
    taps = module.motor_taps(p_mine, 0, omega, command, q)
    assert taps == hm2_module.motor_taps(p_hm2, 0, omega, command, q)
    assert np.all(np.isfinite(taps)) and taps[0] > 0.0

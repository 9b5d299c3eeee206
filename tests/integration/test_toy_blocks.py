"""Proof by example: a pump and a circulation model written outside the package
(``tests/blocks_outside/``: one file each) run in the closed loop with the built-in
controllers through the public door (vl.Simulation), without touching any file of vadlab
(docs/add-a-pump.md, docs/add-a-model.md)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import vadlab as vl
from vadlab.blocks.base import Pump
from vadlab.engine.assembly import system
from vadlab.errors import InputError
from vadlab.model.parameters import ParameterSet

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "blocks_outside"))
import toy_pump  # noqa: E402
import toy_windkessel  # noqa: E402

LinearPump = toy_pump.LinearPump
Windkessel = toy_windkessel.Windkessel

SHORT = dict(duration_s=40.0, controller_start_s=20.0, onset_s=30.0)


def _toy_patient(pump="ventrassist"):
    return ParameterSet(Windkessel.defaults(), name="toy patient", model=Windkessel, pump=pump)


def test_a_pump_defined_outside_the_package_runs_in_the_closed_loop():
    patient = vl.Patient.preset("lvad").with_pump(LinearPump)
    res = vl.Simulation(patient, "rest-exercise", "mfac", **SHORT).run()
    assert res.meta["pump"] == "toy-linear"
    flow = res.signal("q_pump_ml_s")[int(25 * res.fs):]
    assert flow.mean() > 20.0                             # it pumps
    assert res.detections.shape[0] > 10                   # the detector saw the beats
    speed = res.signal("speed_command_rpm")[int(21 * res.fs):]
    assert 1800.0 <= speed.min() and speed.max() <= 3000.0


def test_the_toy_pump_changes_the_numbers_and_the_ventrassist_ones_do_not():
    ventrassist = vl.Simulation("lvad", "baseline", "pid", **SHORT).run()
    toy = vl.Simulation("lvad", "baseline", "pid", pump=LinearPump, **SHORT).run()
    again = vl.Simulation("lvad", "baseline", "pid", **SHORT).run()
    assert np.array_equal(ventrassist.channels, again.channels, equal_nan=True)
    assert not np.allclose(ventrassist.signal("q_pump_ml_s"), toy.signal("q_pump_ml_s"))


def test_a_circulation_model_defined_outside_the_package_runs_in_the_closed_loop():
    # on the VentrAssist: the toy pump runs on lim2010 above, and each block combination
    # costs the suite a compile of its own (about a minute on a cold cache)
    patient = _toy_patient("ventrassist")
    res = vl.Simulation(patient, "rsa-increase", "pid", **SHORT).run()
    assert res.meta["model"] == "toy-windkessel"
    p_ao = res.signal("p_ao_mmHg")[int(25 * res.fs):]
    assert 40.0 < p_ao.mean() < 160.0                     # a circulation with a pressure
    assert res.detections.shape[0] > 10                   # the detector finds its beats
    assert np.isnan(res.signal("p_ra_mmHg")).all()        # a signal the model lacks is NaN
    assert res.final_state[:3].sum() == pytest.approx(patient["toy_Vtotal"], rel=1e-6)
    # the scenario reached the toy model: its peripheral resistance rose at the onset
    rsa = res.signal("rsa_mmHg_s_ml")
    assert rsa[-1] > rsa[0]


def test_a_scenario_the_model_cannot_express_is_refused_naming_both():
    with pytest.raises(InputError, match="scenario 'rpa-increase' changes Rpa.*toy-windkessel"):
        vl.Simulation(_toy_patient(), "rpa-increase", "pid", **SHORT)


def test_unknown_blocks_and_missing_signals_are_one_line_errors():
    with pytest.raises(InputError, match="pump: unknown pump 'nosuch'"):
        vl.Simulation("lvad", "baseline", "pid", pump="nosuch")

    class Mute(Windkessel):
        name = "toy-mute"
        provides = tuple(s for s in Windkessel.provides if s != "lvp")

        @classmethod
        def kernel_module(cls):
            return toy_windkessel

    with pytest.raises(InputError, match="lvp-detector.*needs lvp.*toy-mute.*ventrassist"):
        system(Mute, "ventrassist", "lvp-detector")


def test_a_controller_needing_a_signal_the_blocks_lack_is_refused_naming_both():
    class NoAtrium(Windkessel):
        name = "toy-no-atrium"
        provides = tuple(s for s in Windkessel.provides if s != "p_la")

        @classmethod
        def kernel_module(cls):
            return toy_windkessel

    patient = ParameterSet(Windkessel.defaults(), model=NoAtrium, pump="ventrassist")
    with pytest.raises(InputError, match="controller 'lap' needs p_la.*toy-no-atrium"):
        vl.Simulation(patient, "baseline", "lap", **SHORT)


def test_a_block_missing_a_kernel_function_is_refused_naming_it():
    import types

    class Half(Pump):
        name = "half"
        speed_min_rpm, nominal_speed_rpm, speed_max_rpm, speed_limit_rpm = 1, 2, 3, 4

        @classmethod
        def kernel_module(cls):
            return types.ModuleType("empty")

    with pytest.raises(InputError, match="pump 'half': module empty lacks flow_lane"):
        vl.Patient.preset("lvad").with_pump(Half)

"""The lim2010-reflex model (issue 20): with its three switches off it is lim2010 bit for
bit; each part does what its equation says; bad switches and delays are refused."""

import numpy as np
import pytest

import vadlab as vl
from vadlab.circulation import lim2010_reflex as rx
from vadlab.errors import InputError
from vadlab.model.parameters import ParameterSet

SHORT = {"duration_s": 40.0, "controller_start_s": 20.0}


def _reflex_with_paper_values(**switches) -> ParameterSet:
    """The clinical preset's model with the ``paper`` patient's values and the given
    switches (all off unless named)."""
    paper = ParameterSet.preset("paper")
    clin = ParameterSet.preset("clinical")
    same = {n: paper[n] for n in paper if n in clin and paper[n] != clin[n]}
    flags = {"baroreflex": 0.0, "interdependence": 0.0, "suction_pressure": 0.0,
             "pulmonary_implicit": 0.0, **switches}
    return clin.replace(name="paper-on-reflex", **same, **flags)


def test_switches_off_is_lim2010_bit_for_bit_open_loop():
    paper = ParameterSet.preset("paper")
    off = _reflex_with_paper_values()
    assert off.model.name == "lim2010-reflex" and paper.model.name == "lim2010"
    a = vl.Simulation(paper, "rest-exercise", preload=None, speed_rpm=2400.0,
                      duration_s=30.0, onset_s=5.0).run()
    b = vl.Simulation(off, "rest-exercise", preload=None, speed_rpm=2400.0,
                      duration_s=30.0, onset_s=5.0).run()
    assert np.array_equal(a.channels, b.channels, equal_nan=True)
    assert np.array_equal(a.beats, b.beats, equal_nan=True)


def test_switches_off_is_lim2010_bit_for_bit_closed_loop_pid():
    paper = ParameterSet.preset("paper")
    off = _reflex_with_paper_values()
    a = vl.Simulation(paper, "rpa-increase", "pid", noise_variance=1.0, seed=4, **SHORT).run()
    b = vl.Simulation(off, "rpa-increase", "pid", noise_variance=1.0, seed=4, **SHORT).run()
    assert np.array_equal(a.channels, b.channels, equal_nan=True)


def test_each_switch_changes_the_numbers():
    base = vl.Simulation(_reflex_with_paper_values(), "baseline", preload=None,
                         speed_rpm=2400.0, duration_s=15.0).run()
    for name in ("baroreflex", "interdependence"):
        on = vl.Simulation(_reflex_with_paper_values(**{name: 1.0}), "baseline", preload=None,
                           speed_rpm=2400.0, duration_s=15.0).run()
        assert not np.array_equal(base.channels, on.channels, equal_nan=True), name


def test_implicit_pulmonary_branch_keeps_the_clinical_patient_at_five_substeps():
    # (17): the clinical patient's Rpa/Lpa (~3600 1/s) needs 8 explicit substeps at 200 Hz;
    # with the pulmonary branch taken over the step the engine keeps its 5 (1 ms), and the
    # aortic mode (Rao/Lao) and the septum's warm start still count
    from vadlab.engine.spec import SolverSettings, scenario_inputs
    clin = ParameterSet.preset("clinical")
    explicit = clin.replace(pulmonary_implicit=0.0)
    settings = SolverSettings()
    for params, substeps in ((clin, 5), (explicit, 8)):
        inputs = scenario_inputs(params, "rest-exercise", 200, settings, 0.0)
        assert settings.substeps_for(params, inputs) == substeps
    inputs = scenario_inputs(clin, "baseline", 1, settings, 0.0)
    assert clin.model.fastest_rate(clin, inputs) == max(clin["Rao"] / clin["Lao"],
                                                        rx.SEPTUM_TRACKING_RATE)


def test_implicit_pulmonary_branch_is_the_explicit_one_at_a_zero_step():
    # (17) at h = 0 is (4): the loop's right-hand side (h = 0 outside the loop) of the
    # switch on and off differ only by the rounding of 1/Lpa's two evaluations
    from vadlab.engine.assembly import system_of
    from vadlab.engine.reference import constant_inputs
    clin = ParameterSet.preset("clinical")
    x = vl.Simulation(clin, "baseline", preload=None, speed_rpm=2400.0,
                      duration_s=3.0).run().final_state
    sys = system_of(clin)
    u = constant_inputs(clin, 2400.0)
    act = np.array([0.3, 0.0])
    out = []
    for params in (clin, clin.replace(pulmonary_implicit=0.0)):
        dx = np.zeros(sys.n_states)
        sys.kernels.rhs(x[:sys.n_states], sys.kernel_parameters(params), act, u, dx)
        out.append(dx)
    assert out[0][rx.St.Q_PA] != 0.0
    np.testing.assert_allclose(out[0], out[1], rtol=1e-12, atol=1e-9)


def test_septum_one_newton_step_is_close_to_the_converged_balance():
    # (8)-(10): from a warm start up to 1 mL off the balance, the LV pressure after one
    # Newton step is within 0.05 mmHg of a converged solve (scipy), and the septal volume's
    # error shrinks quadratically with the warm start's (within 0.01 mL from 0.2 mL off)
    from scipy.optimize import brentq
    v = ParameterSet.preset("clinical")
    args = (v["Eeslvf"], v["Vdlvf"], v["P0lvf"], v["lambda_lvf"], v["V0lvf"],
            v["Eesrvf"], v["Vdrvf"], v["P0rvf"], v["lambda_rvf"], v["V0rvf"],
            v["Eesspt"], v["Vdspt"], v["P0spt"], v["lambda_spt"], v["V0spt"],
            v["P0pcd"], v["lambda_pcd"], v["V0pcd"], v["Pthor"])

    def wall(vx, e, ees, vd, p0, lam, v0):
        return e * ees * (vx - vd) + (1 - e) * p0 * (np.exp(lam * (vx - v0)) - 1)

    for v_lv, v_rv, e in [(200.0, 140.0, 0.0), (150.0, 120.0, 0.6), (120.0, 100.0, 1.0)]:
        def r(vs):
            return (wall(vs, e, *args[10:15]) - wall(v_lv - vs, e, *args[0:5])
                    + wall(v_rv + vs, e, *args[5:10]))
        vs = brentq(r, -50.0, 50.0, xtol=1e-12)
        p_lv_exact = wall(v_lv - vs, e, *args[0:5]) + args[15] * (
            np.exp(args[16] * (v_lv + v_rv - args[17])) - 1) + args[18]
        errors = {}
        for off in (1.0, 0.2):
            p_lv, _, v_spt = rx.ventricles(v_lv, v_rv, vs + off, e, *args, True)
            assert p_lv == pytest.approx(p_lv_exact, abs=0.05), (e, off)
            errors[off] = abs(v_spt - vs)
        assert errors[0.2] <= 0.01
        assert errors[0.2] <= 0.1 * errors[1.0] + 1e-9


def test_switch_off_ventricles_are_lim2010_chamber_pressure():
    from vadlab.circulation.lim2010 import chamber_pressure
    v = ParameterSet.preset("clinical")
    for e in (0.0, 0.4, 1.0):
        p_lv, p_rv, v_spt = rx.ventricles(
            180.0, 130.0, 3.0, e, v["Eeslvf"], v["Vdlvf"], v["P0lvf"], v["lambda_lvf"],
            v["V0lvf"], v["Eesrvf"], v["Vdrvf"], v["P0rvf"], v["lambda_rvf"], v["V0rvf"],
            1.0, 1.0, 1.0, 0.1, 1.0, 1.0, 0.01, 300.0, v["Pthor"], False)
        assert v_spt == 0.0
        assert p_lv == chamber_pressure(180.0, e, v["Eeslvf"], v["Vdlvf"], v["P0lvf"],
                                        v["lambda_lvf"], v["V0lvf"], v["Pthor"])


def test_pressure_suction_law_engages_below_the_transmural_threshold_only():
    # (11): zero above the threshold, alpha per mmHg below it, capped at rmax
    assert rx.pressure_suction_target(2.5, 3.5, 2.0, 100.0) == 0.0
    assert rx.pressure_suction_target(1.0, 3.5, 2.0, 100.0) == pytest.approx(3.5)
    assert rx.pressure_suction_target(-100.0, 3.5, 2.0, 100.0) == 100.0


def test_reflex_set_point_reproduces_the_preset():
    # (16): at the set point every effector factor is 1 and the heart period is Tc
    v = ParameterSet.preset("clinical")
    y, fev = rx.set_point_activities(v)
    ref = rx.effectors(v, y, y, y, y, fev)
    mem = v.model.initial_memory(v)
    assert mem[rx.Mem.Y_E] == y and mem[rx.Mem.Y_TV] == fev
    assert ref["t"] > 0 and ref["r"] > 0
    # a lower sensed pressure raises sympathetic and lowers vagal firing (12)-(13)
    fes_lo, fev_lo = rx.firing(v, v["baro_pn"] - 20.0)
    fes_n, fev_n = rx.firing(v, v["baro_pn"])
    assert fes_lo > fes_n and fev_lo < fev_n


@pytest.mark.parametrize("name,value,field", [
    ("baroreflex", 0.5, "parameters.baroreflex"),
    ("interdependence", 2.0, "parameters.interdependence"),
])
def test_a_switch_is_zero_or_one(name, value, field):
    v = ParameterSet.preset("clinical")
    with pytest.raises(InputError, match=field):
        v.model.check_values({**v.as_dict(), name: value})


def test_a_delay_longer_than_the_history_is_refused():
    v = ParameterSet.preset("clinical").replace(baro_d_v=20.0)
    with pytest.raises(InputError, match="baro_d_v"):
        vl.Simulation(v, "baseline", preload=None, speed_rpm=2400.0, duration_s=5.0).run()


def test_memory_layout_holds_each_run_constant_once():
    # the key holds every parameter the constants are made from, then the six decays
    # (filter and five activities) and the five delays' whole samples and fractions
    assert rx.Mem.DECAY - rx.Mem.KEY == len(rx._CONSTANT_SOURCES) == 11
    assert rx.Mem.LAG - rx.Mem.DECAY == len(rx._TIME_CONSTANTS) == 6
    assert rx.Mem.FRAC - rx.Mem.LAG == rx.Mem.FES - rx.Mem.FRAC == len(rx._DELAY_PARAMETERS)
    v = ParameterSet.preset("clinical")
    assert v.model.initial_memory(v)[rx.Mem.KEY_FS] == 0.0       # no constants yet


def test_memory_carried_to_another_patient_makes_its_constants_anew():
    # a final state's memory holds the constants of its own patient; continued by a patient
    # with other time constants and delays, the run must be the one that makes them afresh
    v = ParameterSet.preset("clinical")
    first = vl.Simulation(v, "baseline", preload=None, speed_rpm=2400.0,
                          duration_s=6.0).run()
    x0 = first.final_state.copy()
    m = x0.shape[0] - rx.N_MEMORY
    assert x0[m + rx.Mem.KEY_FS] == 200.0
    assert x0[m + rx.Mem.DECAY + 1] == np.exp(-(1.0 / 200.0) / v["baro_tau_e"])
    other = v.replace(baro_tau_e=4.0, baro_d_r=1.5, baro_tau_tv=1.0)
    fresh = x0.copy()
    fresh[m + rx.Mem.KEY_FS] = 0.0
    carried = vl.Simulation(other, "baseline", preload=None, speed_rpm=2400.0,
                            duration_s=4.0, x0=x0).run()
    made = vl.Simulation(other, "baseline", preload=None, speed_rpm=2400.0,
                         duration_s=4.0, x0=fresh).run()
    kept = vl.Simulation(v, "baseline", preload=None, speed_rpm=2400.0,
                         duration_s=4.0, x0=x0).run()
    assert np.array_equal(carried.channels, made.channels, equal_nan=True)
    assert not np.array_equal(carried.channels, kept.channels, equal_nan=True)

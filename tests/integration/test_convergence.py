"""The convergence study that chose the integrator (SSPRK3) and its 1 ms step, kept as a
regression test.

The reference is ``scipy.integrate.solve_ivp`` (DOP853, rtol = atol = 1e-10).
"""

import numpy as np
import pytest

from vadlab.engine.reference import reference_solution
from vadlab.engine.simulation import Simulation, SolverSettings
from vadlab.errors import SimulationError
from vadlab.model.parameters import ParameterSet

DURATION = 2.0


def _compare(params, substeps=None):
    x0 = Simulation(params, "baseline", preload=None, speed_rpm=2400, duration_s=20.0).run().final_state
    t_eval = np.arange(int(DURATION * 200)) / 200.0
    _, ref_lvp = reference_solution(params, x0, DURATION, 2400.0, t_eval)
    settings = SolverSettings() if substeps is None else SolverSettings(
        substeps=substeps, auto_substeps=False)
    res = Simulation(params, "baseline", preload=None, speed_rpm=2400, duration_s=DURATION, x0=x0, solver=settings).run()
    return np.abs(res.signal("lvp_mmHg") - ref_lvp).max()


@pytest.mark.parametrize("preset", ["paper", "hf", "healthy"])
def test_default_settings_match_reference(preset):
    assert _compare(ParameterSet.preset(preset)) < 5e-3


def test_default_settings_are_accurate_at_the_highest_pulmonary_resistance():
    p = ParameterSet.preset("paper").replace(Rpa=500 / 1333.22)
    assert _compare(p) < 5e-3          # refined to 11 substeps (0.45 ms) automatically
    assert _compare(p, 10) < 5e-3


def test_clinical_patient_with_the_implicit_pulmonary_branch_matches_reference():
    # lim2010-reflex's (17) at the default 1 ms step (5 substeps; the explicit branch needs
    # 8 at this Rpa), septum and pressure-triggered suction on; the baroreflex off (the
    # reference integrates the ODE only, the reflex is a per-sample memory)
    p = ParameterSet.preset("clinical").replace(baroreflex=0.0)
    assert _compare(p) < 5e-3
    assert _compare(p.replace(pulmonary_implicit=0.0)) < 5e-3


def test_half_the_step_changes_little():
    p = ParameterSet.preset("paper")
    assert _compare(p, 5) < 5e-3 and _compare(p, 10) < 5e-3


def test_one_millisecond_step_diverges_at_rpa_500_and_is_reported():
    p = ParameterSet.preset("paper").replace(Rpa=500 / 1333.22)
    with pytest.raises(SimulationError, match=r"diverged at t = .* s \("):
        _compare(p, 5)


def test_automatic_substeps_keep_a_stiffer_patient_stable():
    # Lpa 20 % below nominal with Rpa at 500 dyn s cm^-5: -Rpa/Lpa = -6090 1/s, outside
    # the integrator's stability region at 0.5 ms; the solver refines the step for this run.
    p = ParameterSet.preset("paper").replace(Rpa=500 / 1333.22, Lpa=0.8 * 7.7e-5)
    res = Simulation(p, "baseline", preload=None, speed_rpm=2400, duration_s=20.0).run()
    assert np.isfinite(res.final_state).all() and np.isfinite(res.signal("lvp_mmHg")).all()
    with pytest.raises(SimulationError):
        Simulation(p, "baseline", preload=None, speed_rpm=2400, duration_s=20.0, solver=SolverSettings(auto_substeps=False)).run()
    paper = ParameterSet.preset("paper")
    assert SolverSettings().substeps_for(paper, np.full((1, 7), 100 / 1333.22)) == 5
    assert SolverSettings().substeps_for(paper, np.full((1, 7), 500 / 1333.22)) == 11

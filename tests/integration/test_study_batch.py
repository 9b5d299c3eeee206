"""The study's batched path (cohort draws and controller runs integrated LANES patients at a
time) gives the rows of one patient alone, bit for bit, and the metrics of the sequential
trial (:func:`vadlab.experiments.trial.run_controllers`, one run after another): accepted
cohort with redraws, sensor faults, the supervisor, a patient that no draw admits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vadlab.cohort.patients import InclusionRule
from vadlab.errors import SimulationError
from vadlab.experiments.cohort import cohort_patient, cohort_patients
from vadlab.experiments.metrics import METRIC_COLUMNS
from vadlab.experiments.supervision import fault_sensor, study_supervisor
from vadlab.experiments.trial import run_controllers
from vadlab.model.parameters import ParameterSet
from vadlab.scenarios.protocol import Protocol
from vadlab.workflows.study.config import StudyConfig
from vadlab.workflows.study.runner import (
    patient_noise,
    patient_sets,
    simulate_patient,
    simulate_patients,
    study_controllers,
)

SHORT = Protocol(duration_s=60.0, controller_start_s=25.0, scenario_onset_s=30.0)


def _same(va, vb) -> bool:
    if isinstance(va, float) and math.isnan(va):
        return isinstance(vb, float) and math.isnan(vb)
    return va == vb


def _sequential_rows(config, scenario, patient, base, sets):
    """The reference: the patient's trunk, then each controller's fork advanced alone."""
    n = int(round(config.protocol.duration_s * 200))
    additive, sensor = fault_sensor(config.sensor_faults,
                                    patient_noise(config, scenario, patient, n),
                                    config.protocol, 200.0, config.seed, scenario, patient)
    supervisor = study_supervisor(config.supervisor, config.protocol, 200.0)
    cp = cohort_patient(base, config.seed, scenario, patient, sets, config.protocol, additive,
                        config.cohort, sensor=sensor, supervisor=supervisor)
    rows, _ = run_controllers(cp.params, scenario, config.protocol, additive,
                              study_controllers(config), sensor=sensor, supervisor=supervisor,
                              trunk=cp.trunk)
    return rows


def _same_rows(a, b):
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert list(ra) == list(rb)                       # same columns, same order
        for k in ra:
            if k == "wall_s":
                continue
            assert _same(ra[k], rb[k]), (ra["patient"], ra["controller"], k, ra[k], rb[k])


@pytest.mark.parametrize("faults, supervisor", [((), False), (("spikes", "drift"), True)])
def test_batched_patients_equal_one_at_a_time(faults, supervisor):
    config = StudyConfig(patients=10, scenarios=("postural",), controllers=("mfac", "pid"),
                         protocol=SHORT, sensor_faults=faults, supervisor=supervisor)
    base = ParameterSet.preset(config.preset)
    sets = patient_sets(config)
    patients = list(range(10))                 # more than LANES: two groups of lanes
    batched = simulate_patients(config, "postural", patients, base, sets, keep_patient=3)
    attempts = []
    for patient, (rows, runs) in zip(patients, batched):
        ref, ref_runs = simulate_patient(config, "postural", patient, base, sets,
                                         keep_runs=patient == 3)
        _same_rows(rows, ref)
        assert set(runs) == set(ref_runs)
        for r, q in zip(rows, _sequential_rows(config, "postural", patient, base, sets)):
            assert r["controller"] == q["controller"] and r["status"] == q["status"]
            for k in METRIC_COLUMNS:
                assert _same(r[k], q[k]), (patient, r["controller"], k, r[k], q[k])
        attempts.append(rows[0]["cohort_attempts"])
    # the accepted cohort redraws some of these patients (the batched redraws are tested)
    assert max(attempts) >= 1


def test_batched_cohort_reports_a_patient_no_draw_admits():
    # a rule only some draws pass, and two attempts: admitted on draw 0, on draw 1, or never;
    # its LVEDP window holds the middle five of the nine first draws
    base = ParameterSet.preset("lvad")
    sets = patient_sets(StudyConfig(preset="lvad"))
    noise = np.zeros(int(SHORT.duration_s * 200))
    indices = list(range(9))
    first = cohort_patients(base, 1, "postural", indices, sets, SHORT, [noise] * 9,
                            cohort="literal")
    lvedp = sorted(cp.start_indices["lvedp_mmHg"] for cp in first)
    rule = InclusionRule(lvedp_mmHg=(lvedp[2], lvedp[6]))
    out = cohort_patients(base, 1, "postural", indices, sets, SHORT, [noise] * 9, rule=rule,
                          max_attempts=2)
    kinds = set()
    for i, cp in zip(indices, out):
        try:
            ref = cohort_patient(base, 1, "postural", i, sets, SHORT, noise, rule=rule,
                                 max_attempts=2)
        except SimulationError as exc:             # no draw admitted: the same message
            assert isinstance(cp, SimulationError) and str(cp) == str(exc)
            kinds.add("never")
        else:
            assert not isinstance(cp, SimulationError)
            assert cp.attempt == ref.attempt and cp.params == ref.params
            assert cp.rejection_summary == ref.rejection_summary
            kinds.add(cp.attempt)
    assert len(kinds) >= 2, kinds

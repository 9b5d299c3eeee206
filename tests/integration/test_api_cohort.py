"""``vadlab.Patient.from_cohort`` is the study's patient of that index (accepted cohort,
redraws included), and ``cohort="literal"`` the first draw."""

import vadlab as vl
from vadlab.model.parameters import ParameterSet
from vadlab.workflows.study.config import StudyConfig
from vadlab.workflows.study.runner import patient_sets, simulate_patient


def test_from_cohort_is_the_studys_patient_redraws_included():
    config = StudyConfig(patients=4, scenarios=("postural",))
    base = ParameterSet.preset(config.preset)
    sets = patient_sets(config)
    attempts = []
    for i in (1, 2):                   # seed 1, clinical: patient 1 enters at draw 0, patient 2
        # at draw 1
        rows, _ = simulate_patient(config, "postural", i, base, sets)
        p = vl.Patient.from_cohort("postural", i, seed=config.seed)
        for key, value in rows[0].items():
            if key.startswith("param_"):
                assert p[key[len("param_"):]] == value, (i, key)
        attempts.append(rows[0]["cohort_attempts"])
    assert attempts[0] == 0 and attempts[1] > 0
    literal = vl.Patient.from_cohort("postural", 2, seed=config.seed, cohort="literal")
    assert any(literal[k[len("param_"):]] != v for k, v in rows[0].items() if k.startswith("param_"))

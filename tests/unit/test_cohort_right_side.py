"""The right-side criteria of the clinical cohort's inclusion rule (issue 20).

RAP below PA diastolic pressure and a PA systolic pressure within the supported patients'
published spread (PMC10947813 Table 2) are rejections of the clinical cohort's rule; the
paper's Table III cohort keeps the paper's rule (so table-v-fit's studies are unchanged).
"""

import numpy as np
import pytest

from vadlab.cohort.patients import InclusionRule, PatientParameterSets
from vadlab.errors import InputError
from vadlab.experiments import clinical

GOOD = dict(lvedp=8.0, map_mmHg=85.0, output_l_min=4.5, suction=False)


def clinical_rule() -> InclusionRule:
    return PatientParameterSets.for_model("lim2010-reflex").inclusion_rule()


def test_the_clinical_cohort_has_the_right_side_criteria_and_table3_does_not():
    rule = clinical_rule()
    assert rule.right_side and rule.rap_below_pa_diastolic
    assert "PMC10947813" in rule.source
    paper = PatientParameterSets.paper().inclusion_rule()
    assert not paper.right_side and paper == InclusionRule()


def test_pa_systolic_range_is_the_references_pooled_mean_plus_minus_two_sd():
    # the file's literal range, recomputed from the published groups it cites
    ref = clinical.load_references()["sup_pa_systolic"]
    assert ref.source == "PMC10947813" and ref.rule == "pooled_mean_sd"
    mean, sd = ref.center, ref.sd
    lo, hi = clinical_rule().pa_systolic_mmHg
    assert lo == pytest.approx(mean - 2 * sd, abs=0.5)
    assert hi == pytest.approx(mean + 2 * sd, abs=0.5)


def test_rap_at_or_above_pa_diastolic_is_rejected():
    rule = clinical_rule()
    assert rule.reasons(**GOOD, rap_mmHg=8.0, pa_systolic_mmHg=38.0,
                        pa_diastolic_mmHg=15.0) == []
    assert rule.reasons(**GOOD, rap_mmHg=15.0, pa_systolic_mmHg=38.0,
                        pa_diastolic_mmHg=15.0) == ["rap_above_pa_diastolic"]
    assert "rap_or_pa_diastolic_missing" in rule.reasons(**GOOD)


def test_pa_systolic_outside_the_range_is_rejected():
    rule = clinical_rule()
    lo, hi = rule.pa_systolic_mmHg
    kw = dict(rap_mmHg=5.0, pa_diastolic_mmHg=12.0)
    assert rule.reasons(**GOOD, pa_systolic_mmHg=lo - 1.0, **kw) == ["pa_systolic_low"]
    assert rule.reasons(**GOOD, pa_systolic_mmHg=hi + 1.0, **kw) == ["pa_systolic_high"]


def test_the_papers_rule_ignores_the_right_side():
    # the 6 of 24 table-v-fit patients with RAP above PA diastolic stay in its cohort
    assert InclusionRule().reasons(**GOOD, rap_mmHg=9.0, pa_systolic_mmHg=10.0,
                                   pa_diastolic_mmHg=7.0) == []


@pytest.mark.parametrize("table, field", [
    ({"rap_below_pa_diastolic": "yes", "source": "x"}, "rap_below_pa_diastolic"),
    ({"pa_systolic_mmHg": [57.0, 20.0], "source": "x"}, "pa_systolic_mmHg"),
    ({"pa_systolic_mmHg": [20.0], "source": "x"}, "pa_systolic_mmHg"),
    ({"rap_below_pa_diastolic": True}, "source"),
    ({"rap_below_pad": True, "source": "x"}, "rap_below_pad"),
])
def test_a_bad_inclusion_table_is_one_line_naming_the_field(table, field):
    with pytest.raises(InputError) as exc:
        InclusionRule.from_table(table, "cohort.toml")
    assert field in str(exc.value) and "\n" not in str(exc.value)


def test_the_rule_measures_the_right_side_at_the_controller_start():
    # an accepted clinical patient's values at the start, as the rule judged them, agree
    # with the catheter indices measured on the same trunk (validate's measurement)
    from vadlab.experiments.cohort import cohort_patient
    from vadlab.experiments.hemodynamics import catheter_indices
    from vadlab.model.parameters import nominal_patient
    from vadlab.scenarios.protocol import Protocol
    from vadlab.workflows.validate import trunk_result

    protocol = Protocol()
    n = int(round(protocol.duration_s * 200))
    cp = cohort_patient(nominal_patient("clinical"), 1, "postural", 0,
                        PatientParameterSets.for_model("lim2010-reflex"), protocol,
                        np.zeros(n))
    idx = cp.start_indices
    cat = catheter_indices(trunk_result(cp.trunk), n_beats=8)
    assert idx["rap_mmHg"] == pytest.approx(cat["rap_mmHg"], abs=0.3)
    assert idx["pa_systolic_mmHg"] == pytest.approx(cat["pa_systolic_mmHg"], abs=0.5)
    assert idx["pa_diastolic_mmHg"] == pytest.approx(cat["pa_diastolic_mmHg"], abs=0.5)
    assert clinical_rule().reasons(idx["lvedp_mmHg"], idx["map_mmHg"], idx["output_l_min"],
                                   idx["suction"], idx["rap_mmHg"], idx["pa_systolic_mmHg"],
                                   idx["pa_diastolic_mmHg"]) == []


def test_validate_judges_the_rules_own_criteria_on_the_measured_cohort():
    from vadlab.workflows.validate import rule_right_side

    def rec(rap, pas, pad, status="ok"):
        return {"status": status, "measurements": {"on_support": {
            "rap_mmHg": rap, "pa_systolic_mmHg": pas, "pa_diastolic_mmHg": pad}}}

    records = [rec(5.0, 38.0, 15.0), rec(16.0, 38.0, 15.0), rec(5.0, 70.0, 15.0),
               rec(5.0, 38.0, 15.0), rec(99.0, 99.0, 0.0, status="SimulationError: x")]
    out = rule_right_side(records, clinical_rule())
    assert out["rule_rap_below_pad"] == 0.75 and out["rule_pa_systolic"] == 0.75
    assert out["rule_every_right_side_criterion"] == 0.5
    assert out["max_rap_minus_pad_mmHg"] == 1.0          # the failed record is not judged
    paper = rule_right_side(records, InclusionRule())
    assert paper["rule_right_side"].startswith("none")
    assert np.isnan(paper["rule_every_right_side_criterion"])

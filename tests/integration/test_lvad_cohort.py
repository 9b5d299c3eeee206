"""The accepted cohort, the calibration objective and the robustness analysis (issue #9)."""

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from vadlab.cli import main
from vadlab.cohort.patients import InclusionRule, PatientParameterSets
from vadlab.experiments.cohort import cohort_patient, start_indices
from vadlab.experiments.noise import sensor_noise
from vadlab.model.parameters import ParameterSet
from vadlab.scenarios.protocol import Protocol
from vadlab.workflows.calibrate import CalibrationSettings, Targets, loss
from vadlab.workflows.robustness import (
    VARIANTS,
    describe_change,
    robustness_table,
    variant_configs,
)
from vadlab.workflows.study.config import StudyConfig

PROTOCOL = Protocol(duration_s=160.0, scenario_onset_s=130.0)
N = int(PROTOCOL.duration_s * 200)


def test_inclusion_rule_names_every_reason():
    rule = InclusionRule()
    assert rule.reasons(8.0, 80.0, 5.0, False) == []
    assert rule.reasons(2.0, 120.0, 2.0, True) == ["lvedp_low", "map_high", "output_low",
                                                   "suction"]
    assert rule.reasons(math.nan, 80.0, 5.0, False) == ["lvedp_missing"]


def _patient(index, cohort, preset="hf", scenario="rpa-increase"):
    noise = sensor_noise(N, 0.0, 1, scenario, index)
    return cohort_patient(ParameterSet.preset(preset), 1, scenario, index,
                          PatientParameterSets.paper(), PROTOCOL, noise, cohort)


def test_accepted_patients_obey_the_rule_and_literal_ones_need_not():
    """On a failing-ventricle nominal patient part of the +/-20 % draws break the rule;
    the accepted cohort redraws them, the literal one keeps them."""
    rule = InclusionRule()
    redrawn = 0
    literal_outside = 0
    for i in range(12):
        acc = _patient(i, "accepted")
        idx = start_indices(acc.trunk, rule.window_s)
        assert rule.reasons(idx["lvedp_mmHg"], idx["map_mmHg"], idx["output_l_min"],
                            idx["suction"]) == []
        assert len(acc.rejections) == acc.attempt
        redrawn += acc.attempt > 0
        lit = _patient(i, "literal")
        assert lit.attempt == 0
        li = start_indices(lit.trunk, rule.window_s)
        literal_outside += not (3.0 <= li["lvedp_mmHg"] <= 15.0)
        if acc.attempt == 0:
            # the first draw is the literal patient itself
            assert acc.params.as_dict() == lit.params.as_dict()
    assert redrawn >= 1 and literal_outside >= 1


def test_accepted_patient_is_deterministic():
    a, b = _patient(5, "accepted"), _patient(5, "accepted")
    assert a.attempt == b.attempt and a.params.as_dict() == b.params.as_dict()
    assert a.rejection_summary == b.rejection_summary


def test_calibration_loss_is_zero_at_the_paper_and_grows_away_from_it():
    t = Targets.paper()
    s = CalibrationSettings()
    exact = {sc: {"n": 100, "failed": 0, "sae_mean": t.pid_sae_mean[sc],
                  "sae_std": t.pid_sae_std[sc], "snr_db": t.snr_db[sc]} for sc in t.snr_db}
    j0, res = loss(exact, t, s)
    assert j0 == pytest.approx(0.0, abs=1e-12)
    assert all(abs(r["log_mean"]) < 1e-12 for r in res.values())
    off = {sc: {**r, "sae_mean": 2.0 * r["sae_mean"], "sae_std": 2.0 * r["sae_std"]}
           for sc, r in exact.items()}
    j1, _ = loss(off, t, s)
    assert j1 == pytest.approx(6 * math.log(2.0) ** 2)
    # Table IV at variance 1 and Table V's PID column, as printed
    assert t.snr_db["rpa-increase"] == 30.11 and t.pid_sae_mean["postural"] == 3330.475


def test_variants_switch_one_assumption_each():
    base = StudyConfig(patients=2)
    configs = variant_configs(base)
    assert configs["default"] == base
    for name, cfg in configs.items():
        if name == "default":
            continue
        diff = [f for f in ("mfac_update", "noise_variance", "pid_gains", "mfac_values",
                            "cohort", "protocol") if getattr(cfg, f) != getattr(base, f)]
        assert len(diff) == 1, (name, diff)
    with pytest.raises(ValueError, match="unknown variant"):
        variant_configs(base, ["nope"])


def test_a_switched_reading_is_described_by_the_value_it_ran_with():
    base = StudyConfig(patients=2)
    configs = variant_configs(base)
    assert describe_change("run-length", base, configs["run-length"]) == \
        "runs of 300 s instead of 250 s"
    assert describe_change("cohort", base, configs["cohort"]) == \
        "the literal cohort instead of the accepted one"
    assert "'instant' instead of 'rotor'" in describe_change("pump-dynamics", base,
                                                             configs["pump-dynamics"])
    # from a 300 s base the run-length variant is the 250 s reading, and says so
    long = replace(base, protocol=replace(base.protocol, duration_s=300.0))
    assert describe_change("run-length", long, variant_configs(long)["run-length"]) == \
        "runs of 250 s instead of 300 s"


def test_robustness_table_has_a_row_per_scenario_and_variant():
    rows = []
    rng = np.random.default_rng(0)
    for scenario in ("postural", "rsa-increase"):
        for p in range(6):
            for c, shift in (("mfac", 0.0), ("pid", 500.0)):
                rows.append({"scenario": scenario, "patient": p, "controller": c,
                             "sae_mmHg": 1000.0 + shift + rng.random(), "status": "ok",
                             "congestion_events": 0, "suction_events": 0})
    res = pd.DataFrame(rows)
    table = robustness_table({"default": res, "noise-1": res}, {"noise-1": "noise, as run"})
    assert len(table) == 2 * 3
    assert set(table[table.variant == "noise-1"]["change"]) == {"noise, as run"}
    assert set(table[table.variant == "default"]["change"]) == {VARIANTS["default"][0]}
    assert set(table["variant"]) == {"default", "noise-1"}
    assert (table[table.scenario == "all"]["better"] == "mfac").all()
    assert {"p_signed_rank", "p_rank_sum", "mfac_suction_events"} <= set(table.columns)


@pytest.mark.slow
def test_robustness_command_end_to_end(tmp_path):
    out = tmp_path / "rob"
    assert main(["robustness", "--patients", "2", "--scenarios", "postural",
                 "--duration", "180", "--variants", "default,pid-paper", "--out", str(out)]) == 0
    table = pd.read_csv(out / "robustness.csv")
    assert set(table["variant"]) == {"default", "pid-paper"}
    assert (out / "robustness.html").is_file()
    assert "On which reading" in (out / "robustness.html").read_text()
    assert set(VARIANTS) >= set(table["variant"])

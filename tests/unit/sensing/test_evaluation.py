"""Tests of the detector evaluation (Table IV, Fig. 3) and of the alpha/beta tuning."""

from __future__ import annotations

import math
import tomllib
from importlib import resources

import numpy as np
import pandas as pd
import pytest

from vadlab.errors import InputError, SimulationError
from vadlab.experiments import noise
from vadlab.sensing import DetectorSettings, default_detector_settings
from vadlab.workflows import detector_eval
from vadlab.workflows.detector_eval import (
    EXTRA_COLUMNS,
    NOISE_STREAM,
    PAPER_PROTOCOL,
    TABLE4_COLUMNS,
    Protocol,
    Recording,
    compare_with_paper,
    evaluate_detector,
    paper_table4,
    patient_noise,
    patient_recording,
    plot_fig3,
    score_recording,
)
from vadlab.workflows.detector_tuning import (
    DEFAULT_TRAINING_SEED,
    TARGETS,
    TuningGrid,
    filter_order,
    objective,
    tune_detector,
    write_detector_toml,
)

SHORT = PAPER_PROTOCOL.replace(duration_s=30.0, onset_s=10.0)
SCEN = ["rpa-increase", "rest-exercise"]


@pytest.fixture(scope="module")
def table():
    return evaluate_detector(2, SCEN, [0, 1, 4], seed=7, workers=1, protocol=SHORT)


def test_table_columns_and_rows(table):
    assert list(table.columns) == list(TABLE4_COLUMNS + EXTRA_COLUMNS)
    assert list(table.columns[:10]) == [
        "scenario", "noise_variance", "snr_db_mean", "accuracy_mmHg_mean", "accuracy_mmHg_std",
        "latency_ms_mean", "latency_ms_std", "beats", "missed", "false_detections"]
    assert list(table["scenario"]) == [s for s in SCEN for _ in range(3)] + ["all"]
    assert list(table["noise_variance"][:3]) == [0.0, 1.0, 4.0]
    last = table.iloc[-1]
    assert math.isnan(last["noise_variance"]) and math.isnan(last["snr_db_mean"])
    body = table.iloc[:-1]
    assert last["beats"] == body["beats"].sum()
    assert last["missed"] == body["missed"].sum()
    assert last["false_detections"] == body["false_detections"].sum()
    assert last["simulations"] == 4


def test_rates_and_metrics_are_sane(table):
    for col in ("detection_rate", "false_rate"):
        assert table[col].between(0.0, 1.0).all()
    assert (table["beats"] > 0).all()
    np.testing.assert_allclose(table["detection_rate"], 1 - table["missed"] / table["beats"])
    np.testing.assert_allclose(table["false_rate"], table["false_detections"] / table["beats"])
    # latency_ms_* is the internal latency (eq. (1) with step 8's "LVEDP actual time")
    np.testing.assert_array_equal(table["latency_ms_mean"], table["internal_latency_ms_mean"])
    np.testing.assert_array_equal(table["latency_ms_std"], table["internal_latency_ms_std"])
    assert (table["latency_ms_mean"] > 0).all() and (table["onset_latency_ms_mean"] > 0).all()
    assert (table["accuracy_mmHg_mean"] >= 0).all() and (table["accuracy_mmHg_std"] >= 0).all()


def test_noise_widens_the_spread_of_latency_and_error(table):
    # (the mean error need not grow: with the second-order filter tuned on the LVAD patient
    # it is dominated by the filter's bias, 0.7-1.0 mmHg at every noise level)
    for sc in SCEN:
        rows = table[table["scenario"] == sc]
        lat = rows["latency_ms_std"].to_numpy()
        acc = rows["accuracy_mmHg_std"].to_numpy()
        assert lat[0] < lat[1] < lat[2]
        assert acc[0] < acc[2]


def test_snr_follows_table_iv_convention(table):
    for sc in SCEN:
        snr = table[table["scenario"] == sc]["snr_db_mean"].to_numpy()
        assert math.isnan(snr[0])
        assert snr[1] - snr[2] == pytest.approx(20 * math.log10(4.0), abs=1e-9)


def test_results_do_not_depend_on_workers(table):
    again = evaluate_detector(2, SCEN, [0, 1, 4], seed=7, workers=2, protocol=SHORT)
    pd.testing.assert_frame_equal(table, again)


def test_duration_parameter_and_seed():
    a = evaluate_detector(1, ["postural"], [2], seed=3, duration_s=12.0)
    b = evaluate_detector(1, ["postural"], [2], seed=4, duration_s=12.0)
    assert a.loc[0, "beats"] < 12 and a.loc[0, "beats"] >= 5
    assert a.loc[0, "accuracy_mmHg_mean"] != b.loc[0, "accuracy_mmHg_mean"]


def test_a_patient_whose_run_fails_is_counted_not_fatal(monkeypatch):
    """A draw whose open-loop circulation collapses (SimulationError) is left out of the
    scores and counted in failed_simulations; the evaluation goes on."""
    real = detector_eval.patient_recording

    def flaky(seed, scenario, patient, *args, **kwargs):
        if patient == 1:
            raise SimulationError("simulation diverged (test)")
        return real(seed, scenario, patient, *args, **kwargs)

    monkeypatch.setattr(detector_eval, "patient_recording", flaky)
    t = evaluate_detector(2, ["postural"], [0], seed=3, workers=1, duration_s=12.0)
    one = evaluate_detector(1, ["postural"], [0], seed=3, workers=1, duration_s=12.0)
    row, all_ = t.iloc[0], t.iloc[-1]
    assert row["failed_simulations"] == 1 and row["simulations"] == 1
    assert all_["failed_simulations"] == 1 and all_["simulations"] == 1
    assert row["beats"] == one.iloc[0]["beats"] and one.iloc[0]["failed_simulations"] == 0


@pytest.mark.parametrize("kwargs, field", [
    (dict(patients=0), "patients"),
    (dict(patients=1.5), "patients"),
    (dict(noise_variances=[-1]), "noise"),
    (dict(noise_variances=[]), "noise"),
    (dict(noise_variances=[1, 1]), "noise"),
    (dict(noise_variances=["x"]), "noise"),
    (dict(scenarios="nope"), "scenarios"),
    (dict(seed=-1), "seed"),
    (dict(workers=0), "workers"),
    (dict(settings={"alpha": 1}), "settings"),
    (dict(duration_s=3.0), "warmup_s"),
])
def test_bad_arguments(kwargs, field):
    args = dict(patients=1, scenarios=["postural"], noise_variances=[0], seed=1, duration_s=10.0)
    args.update(kwargs)
    with pytest.raises(InputError, match=f"^{field}:"):
        evaluate_detector(**args)


def test_protocol_validation():
    with pytest.raises(InputError, match="^exclude_suction:"):
        Protocol(exclude_suction=1)
    with pytest.raises(InputError, match="^tolerance_s:"):
        Protocol(tolerance_s=2.0)
    with pytest.raises(InputError, match="^duration_s:"):
        Protocol(duration_s=0.0)


def test_noise_is_seeded_and_shared_across_levels():
    rec = patient_recording(5, "rest-exercise", 1, SHORT)
    a = patient_noise(rec, 4.0)
    np.testing.assert_array_equal(a, patient_noise(rec, 4.0))
    np.testing.assert_allclose(a, 2.0 * patient_noise(rec, 1.0), rtol=1e-15)
    other = patient_recording(5, "rest-exercise", 2, SHORT)
    assert not np.allclose(a, patient_noise(other, 4.0))


def test_noise_is_the_registry_stream_detector_evaluation():
    rec = patient_recording(5, "postural", 3, SHORT)
    assert NOISE_STREAM == noise.DETECTOR_EVALUATION == 2          # unchanged stream number
    expected = noise.sensor_noise(rec.lvp.shape[0], 2.0, 5, "postural", 3,
                                  stream=noise.DETECTOR_EVALUATION)
    np.testing.assert_array_equal(patient_noise(rec, 2.0), expected)
    study = noise.sensor_noise(rec.lvp.shape[0], 2.0, 5, "postural", 3)   # the study's stream
    assert not np.allclose(expected, study)


def test_nominal_preset_is_an_argument():
    default = patient_recording(5, "postural", 0, SHORT)
    clinical = patient_recording(5, "postural", 0, SHORT, preset="clinical")
    paper = patient_recording(5, "postural", 0, SHORT, preset="paper")
    healthy = patient_recording(5, "postural", 0, SHORT, preset="healthy")
    np.testing.assert_array_equal(default.lvp, clinical.lvp)      # the study's default preset
    assert not np.allclose(paper.lvp, healthy.lvp)
    t_paper = evaluate_detector(1, ["postural"], [0], seed=5, protocol=SHORT)
    t_healthy = evaluate_detector(1, ["postural"], [0], seed=5, protocol=SHORT, preset="healthy")
    assert t_paper["beats"].iloc[0] != t_healthy["beats"].iloc[0] or \
        t_paper["accuracy_mmHg_mean"].iloc[0] != t_healthy["accuracy_mmHg_mean"].iloc[0]
    with pytest.raises(InputError, match="^preset: unknown parameter set"):
        evaluate_detector(1, ["postural"], [0], seed=5, protocol=SHORT, preset="athlete")


def _synthetic(heart, suction_every=None):
    rec = heart(40.0, hr=72)
    keep = np.ones(rec.onset_times_s.size, dtype=bool)
    keep[10::5] = False  # these beats vanish from the truth: their detections become false
    suction = np.zeros(keep.sum(), dtype=bool)
    if suction_every is not None:
        on = rec.onset_times_s[keep]
        dropped = rec.onset_times_s[~keep]
        k = np.searchsorted(on, dropped, side="right") - 1
        suction[k] = True  # the kept beat just before a dropped one is "in suction"
    return Recording(0, "synthetic", 0, rec.lvp, rec.onset_times_s[keep], rec.lvedp_true[keep], rec.fs, suction)


def test_false_detections_inside_suction_beats_are_counted_apart(heart):
    st = default_detector_settings()
    plain = score_recording(_synthetic(heart), st, 0.0)
    flagged = score_recording(_synthetic(heart, suction_every=5), st, 0.0)
    assert plain.false_detections >= 5 and plain.suction_beats == 0
    assert flagged.false_detections == 0
    assert flagged.suction_false_detections == plain.false_detections
    assert flagged.beats + flagged.suction_beats == plain.beats
    assert flagged.abs_error_mmHg.size == flagged.beats - flagged.missed
    # exclude_suction=False scores every beat
    every = score_recording(_synthetic(heart, suction_every=5), st, 0.0, PAPER_PROTOCOL.replace(
        exclude_suction=False, duration_s=40.0))
    assert every.beats == plain.beats and every.false_detections == plain.false_detections


def test_paper_table4_data():
    rows, overall = paper_table4()
    assert len(rows) == 30 and set(rows["scenario"]) == {
        "rpa-increase", "rpa-decrease", "rsa-increase", "rsa-decrease", "rest-exercise", "postural"}
    assert overall == {"accuracy_mmHg_mean": 0.71, "accuracy_mmHg_std": 0.61,
                       "latency_ms_mean": 31.62, "latency_ms_std": 12.67}
    r = rows[(rows["scenario"] == "rest-exercise") & (rows["noise_variance"] == 4)].iloc[0]
    assert (r["snr_db"], r["accuracy_mmHg_mean"], r["latency_ms_mean"], r["cycles"]) == (19.24, 1.26, 31.41, 217)
    assert rows[rows["noise_variance"] == 0]["snr_db"].isna().all()


def test_compare_with_paper(table):
    cmp = compare_with_paper(table)
    assert len(cmp) == len(table)
    r = cmp[(cmp["scenario"] == "rpa-increase") & (cmp["noise_variance"] == 1)].iloc[0]
    assert r["paper_accuracy_mmHg_mean"] == 0.38 and r["paper_latency_ms_mean"] == 32.65
    assert r["accuracy_mmHg_mean"] == table.iloc[1]["accuracy_mmHg_mean"]
    last = cmp.iloc[-1]
    assert last["paper_accuracy_mmHg_mean"] == 0.71 and last["paper_latency_ms_std"] == 12.67


def test_fig3(tmp_path):
    fig = plot_fig3(seed=2, variance=2.0, protocol=SHORT)
    assert len(fig.axes) == 3
    fig.savefig(tmp_path / "f.png", dpi=50)
    assert (tmp_path / "f.png").stat().st_size > 10_000


# --------------------------------------------------------------------------------------
# Tuning
# --------------------------------------------------------------------------------------
def _metrics(lat=30.0, acc4=1.0, acc0=0.3, rate=1.0, false=0.0):
    return {"latency_ms_4": lat, "accuracy_mmHg_4": acc4, "accuracy_mmHg_0": acc0, "latency_ms_0": 35.0,
            "detection_rate_0": 1.0, "detection_rate_4": rate, "false_rate_0": 0.0, "false_rate_4": false}


def test_objective():
    base = objective(_metrics())
    assert base == pytest.approx(0.65 / TARGETS["accuracy_weight_mmHg"])
    assert objective(_metrics(lat=35.0)) == pytest.approx(base + 1.0)
    assert objective(_metrics(lat=25.0)) == pytest.approx(base + 1.0)
    assert objective(_metrics(acc4=1.3)) > objective(_metrics(acc4=1.2)) + 0.9  # ceiling at 1.2 mmHg
    assert objective(_metrics(rate=0.97)) > base + 500
    assert objective(_metrics(false=0.02)) > base + 500
    assert objective(_metrics(lat=math.nan)) == math.inf
    assert objective(_metrics(acc0=math.nan)) == math.inf        # a level with no figure


def test_filter_order():
    assert filter_order(DetectorSettings(1.0, 0.3, pass_ripple_db=1.0, stop_atten_db=40.0)) == 4
    assert filter_order(DetectorSettings(1.0, 0.3, pass_ripple_db=3.0, stop_atten_db=12.0)) == 1


def test_tune_and_write(tmp_path):
    grid = TuningGrid(filters=((3.0, 12.0), (1.0, 40.0)), alphas=(1.0,), betas=(0.3, 0.05))
    res = tune_detector(1, seed=DEFAULT_TRAINING_SEED, scenarios=["rest-exercise"], grid=grid, duration_s=20.0)
    assert len(res.table) == 4
    assert res.table["objective"].is_monotonic_increasing
    assert res.objective == res.table.loc[0, "objective"]
    assert (res.best.beta, res.best.pass_ripple_db) == (res.table.loc[0, "beta"], res.table.loc[0, "pass_ripple_db"])
    path = write_detector_toml(res, "vadlab tune-detector --test", tmp_path / "d.toml", date="2000-01-01")
    doc = tomllib.loads(path.read_text())
    assert doc["alpha"] == res.best.alpha and doc["beta"] == res.best.beta
    prov = doc["provenance"]
    assert prov["command"] == "vadlab tune-detector --test" and prov["date"] == "2000-01-01"
    assert prov["training_seed"] == DEFAULT_TRAINING_SEED and prov["training_simulations"] == 1
    assert prov["objective"] == pytest.approx(res.objective, abs=1e-6)


def test_tuning_needs_the_target_level():
    with pytest.raises(InputError, match="^noise:"):
        tune_detector(1, scenarios=["postural"], grid=TuningGrid(noise_variances=(0.0, 2.0)), duration_s=10.0)


def test_packaged_defaults_match_their_provenance():
    """detector.toml was written by tune-detector on a training cohort, not the evaluation one."""
    doc = tomllib.loads(resources.files("vadlab").joinpath("data").joinpath("detector.toml").read_text())
    prov = doc["provenance"]
    assert prov["command"].startswith("vadlab tune-detector ") and "--write" in prov["command"]
    assert {"date", "note", "objective", "training_seed", "training_patients_per_scenario"} <= set(prov)
    assert prov["training_seed"] != 1  # the evaluation / study cohort
    st = default_detector_settings()
    assert (st.alpha, st.beta) == (doc["alpha"], doc["beta"])
    # the filter dB spec tuned with alpha and beta is the DetectorSettings default
    assert (st.pass_ripple_db, st.stop_atten_db) == (prov["pass_ripple_db"], prov["stop_atten_db"])
    assert filter_order(st) == prov["filter_order"]

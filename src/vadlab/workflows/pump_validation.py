"""A pump block against the clinic: its operating point on the nominal LVAD patient beside
published clinical ranges, and the device's flow estimate against the true flow on a small
cohort beside the published estimator error.

Both are checks, not fits: nothing here feeds back into a block's parameters.  (The motor
constants of the HeartMate 3 and HeartMate II were chosen so that the power at a typical
operating point lies in the clinical band -- ``data/pumps/*.toml`` -- so the power rows
test the model's operating point on this patient, not the motor constants themselves.)

* :func:`operating_point` -- a closed-loop run at constant speed (the rotor's dynamics,
  the artificial pulse where the pump has one): mean true and estimated pump flow, power,
  current, MAP, LVEDP and the device's pulsatility index over a window after settling;
* :data:`CLINICAL_RANGES` -- the published ranges per pump, each with its source;
* :func:`flow_estimate_cohort` -- virtual patients (detect-eval's and the study's Table III
  draws around the nominal patient) on one pump, each with its own haematocrit while the
  device keeps the value entered at implant, through the paper's scenarios: RMSE and
  Pearson r of the estimate against the true flow, sample by sample (200 Hz) and beat by
  beat, beside the HeartMate 3's published 1.63 L/min and r = 0.86 (Sci Rep 2025,
  doi 10.1038/s41598-025-03743-9: virtual patients on a hybrid mock loop).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
from scipy import stats

from vadlab.blocks.signals import ML_S_TO_L_MIN, Beat, Ch
from vadlab.cohort.patients import PatientParameterSets, make_patient
from vadlab.engine.simulation import Simulation
from vadlab.errors import InputError, SimulationError
from vadlab.model.parameters import DEFAULT_PRESET, ParameterSet
from vadlab.pumps import PUMPS
from vadlab.scenarios.scenario import PAPER_SCENARIOS

__all__ = ["CLINICAL_RANGES", "PUBLISHED_ESTIMATOR", "clinical_table", "flow_estimate_cohort",
           "operating_point"]

#: pump -> {index: (low, high, source)}; None: unbounded.  Flows are the devices' displayed
#: (estimated) flows, compared with the model's estimate and its true flow.
CLINICAL_RANGES = {
    "heartmate3": {
        "pump_flow_l_min": (3.37, 5.21, "Bansal et al., J Card Surg 2022, doi 10.1111/jocs."
                            "16452: 4.29 +/- 0.46 L/min at discharge, 5300 +/- 260 rpm "
                            "(mean +/- 2 SD)"),
        "power_w": (None, 10.0, "Abbott, HeartMate 3 Pump Parameter Overview: report "
                    "sustained power >= 10.0 W"),
        "pulsatility_index": (1.0, 10.0, "Abbott, HeartMate 3 Pump Parameter Overview: "
                              "observed clinical PI range 1-10"),
    },
    "heartmate2": {
        "pump_flow_l_min": (4.0, 6.0, "patient-education page 'LVAD Numbers and What They "
                            "Mean for Patients' (biologyinsights.com): estimated flow "
                            "typically 4-6 L/min at 8600-9800 rpm (a secondary source)"),
        "power_w": (4.0, 7.0, "the same page: typical power 4-7 W; HeartMate II LVAS manual: "
                    "power above 10-20 W may indicate thrombus"),
    },
}

#: The HeartMate 3 estimator's published error against measured flow.
PUBLISHED_ESTIMATOR = {"rmse_l_min": 1.63, "r": 0.86,
                       "source": "Sci Rep 2025, doi 10.1038/s41598-025-03743-9"}


def _run(params, scenario: str, duration_s: float, onset_s: float, start_s: float):
    return Simulation(params, scenario, duration_s=duration_s, onset_s=onset_s,
                      controller_start_s=start_s).run()


def operating_point(pump: str, rpm: float | None = None, preset: str = DEFAULT_PRESET,
                    settle_s: float = 60.0, window_s: float = 30.0,
                    pump_parameters: dict | None = None) -> dict:
    """The pump's operating point on ``preset`` at constant speed ``rpm`` (default: its
    nominal speed): means over ``window_s`` after ``settle_s`` of a closed-loop run at
    constant speed (rotor dynamics; the controller is the constant one)."""
    block = PUMPS.get(pump)
    params = ParameterSet.preset(preset).with_pump(block, pump_parameters)
    rpm = block.nominal_speed_rpm if rpm is None else block.check_operating_speed(rpm, "rpm")
    res = Simulation(params, "baseline", duration_s=settle_s + window_s, onset_s=1e9,
                     controller_start_s=min(10.0, settle_s), initial_speed_rpm=rpm).run()
    c = res.channels[res.time >= settle_s]
    return {
        "pump": block.name, "speed_rpm": rpm,
        "pulse": bool(block.pulse_schedule(params, rpm)),
        "pump_flow_l_min": float(c[:, Ch.Q_PUMP].mean() * ML_S_TO_L_MIN),
        "pump_flow_estimate_l_min": float(np.mean(c[:, Ch.Q_PUMP_ESTIMATE])),
        "power_w": float(c[:, Ch.MOTOR_POWER].mean()),
        "current_a": float(c[:, Ch.MOTOR_CURRENT].mean()),
        "pulsatility_index": float(c[-1, Ch.PULSATILITY_INDEX]),
        "map_mmHg": float(c[:, Ch.P_AO].mean()),
        "lvedp_mmHg": float(np.nanmean(res.beats[res.beats[:, Beat.ONSET_TIME] >= settle_s,
                                                 Beat.LVEDP_TRUE])),
        "speed_min_rpm": float(c[:, Ch.SPEED].min()),
        "speed_max_rpm": float(c[:, Ch.SPEED].max()),
    }


def clinical_table(points: list[dict]) -> pd.DataFrame:
    """Each operating point's indices beside its pump's clinical ranges (one row per index
    with a range; ``ok`` whether the model's value lies inside)."""
    rows = []
    for point in points:
        for index, (lo, hi, source) in CLINICAL_RANGES.get(point["pump"], {}).items():
            v = point[index]
            ok = math.isfinite(v) and (lo is None or v >= lo) and (hi is None or v <= hi)
            rows.append({"pump": point["pump"], "speed_rpm": point["speed_rpm"],
                         "index": index, "model": v, "low": lo, "high": hi, "ok": ok,
                         "source": source})
            if index == "pump_flow_l_min":
                e = point["pump_flow_estimate_l_min"]
                rows.append({"pump": point["pump"], "speed_rpm": point["speed_rpm"],
                             "index": "pump_flow_estimate_l_min", "model": e, "low": lo,
                             "high": hi, "ok": (lo is None or e >= lo) and (hi is None or e <= hi),
                             "source": source})
    return pd.DataFrame(rows)


@dataclasses.dataclass(frozen=True)
class CohortSettings:
    """The flow-estimate cohort: ``patients`` per pump, haematocrits drawn uniformly in
    ``hematocrit_range`` (%) while the device keeps ``estimator_hematocrit``; each run
    ``duration_s`` long at constant speed, its scenario (the paper's, in turn) starting at
    ``onset_s``, scored from ``score_from_s``."""

    patients: int = 12
    seed: int = 1
    hematocrit_range: tuple[float, float] = (25.0, 45.0)
    estimator_hematocrit: float = 35.0
    duration_s: float = 120.0
    onset_s: float = 60.0
    score_from_s: float = 30.0
    start_s: float = 20.0


def flow_estimate_cohort(pump: str = "heartmate3", settings: CohortSettings = CohortSettings(),
                         preset: str = DEFAULT_PRESET, pump_parameters: dict | None = None):
    """The device's flow estimate against the true flow on a small cohort.

    Returns
    -------
    summary : dict
        ``rmse_l_min``, ``r``, ``bias_l_min`` over every scored 200 Hz sample of every
        patient; ``beat_rmse_l_min``, ``beat_r`` over per-beat means; ``patients``,
        ``failed``; the published figures beside them.
    per_patient : pandas.DataFrame
        One row per patient: scenario, haematocrit, mean true and estimated flow, RMSE.
    """
    s = settings
    if s.patients < 2:
        raise InputError(f"patients: a correlation needs at least 2 patients, got {s.patients}")
    block = PUMPS.get(pump)
    base = ParameterSet.preset(preset).with_pump(
        block, {"estimator_hematocrit": s.estimator_hematocrit, **(pump_parameters or {})})
    rng = np.random.default_rng([s.seed, 21])
    hcts = rng.uniform(*s.hematocrit_range, size=s.patients)
    true_all, est_all, beat_true, beat_est, rows = [], [], [], [], []
    failed = 0
    for i in range(s.patients):
        scenario = PAPER_SCENARIOS[i % len(PAPER_SCENARIOS)]
        params, _ = make_patient(base.replace(blood_hematocrit=float(hcts[i])), s.seed,
                                 scenario, i, PatientParameterSets.paper())
        try:
            res = _run(params, scenario, s.duration_s, s.onset_s, s.start_s)
        except SimulationError:
            failed += 1
            continue
        keep = res.time >= s.score_from_s
        q = res.channels[keep, Ch.Q_PUMP] * ML_S_TO_L_MIN
        e = res.channels[keep, Ch.Q_PUMP_ESTIMATE]
        true_all.append(q)
        est_all.append(e)
        onsets = res.beats[:, Beat.ONSET_TIME]
        k = np.searchsorted(onsets, res.time[keep], side="right")
        for b in np.unique(k)[1:-1]:                      # complete beats only
            m = k == b
            beat_true.append(q[m].mean())
            beat_est.append(e[m].mean())
        rows.append({"patient": i, "scenario": scenario, "hematocrit": float(hcts[i]),
                     "true_flow_l_min": float(q.mean()), "estimate_l_min": float(e.mean()),
                     "rmse_l_min": float(np.sqrt(np.mean((e - q) ** 2)))})
    q, e = np.concatenate(true_all), np.concatenate(est_all)
    bq, be = np.array(beat_true), np.array(beat_est)
    summary = {
        "pump": block.name, "patients": len(rows), "failed": failed,
        "rmse_l_min": float(np.sqrt(np.mean((e - q) ** 2))),
        "r": float(stats.pearsonr(e, q).statistic),
        "bias_l_min": float(np.mean(e - q)),
        "beat_rmse_l_min": float(np.sqrt(np.mean((be - bq) ** 2))),
        "beat_r": float(stats.pearsonr(be, bq).statistic),
        "published_rmse_l_min": PUBLISHED_ESTIMATOR["rmse_l_min"],
        "published_r": PUBLISHED_ESTIMATOR["r"],
    }
    return summary, pd.DataFrame(rows)

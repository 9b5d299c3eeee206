"""Tuning of the detector's scaling factors alpha and beta (and the step-1 filter's dB spec).

The paper (§II.B) says alpha and beta "were empirically adjusted to give a latency of 30 ms
and [an] absolute error of 1.2 mmHg when a noise signal with variance of 4 mmHg was added".
:func:`tune_detector` does that reproducibly: a small grid search over a **training** cohort
of virtual patients (its own seed, disjoint from the evaluation cohort), each patient
simulated once at constant speed (same protocol as :mod:`vadlab.workflows.detector_eval`) and
every candidate run on its LVP at noise variance 0 and 4.

Objective (smaller is better), from metrics pooled over all training beats::

    J = ((lat4 - 30 ms) / 5 ms)^2                     latency target (two-sided)
      + (max(0, acc4 - 1.2 mmHg) / 0.1 mmHg)^2        the paper's error, as a ceiling
      + mean(acc0, acc4) / 0.25 mmHg                  otherwise: the more accurate the better
      + 1000 * (max(0, 0.98 - rate) + max(0, false - 0.01)) / 0.01   at each tuned level

``lat4`` is the internal latency (eq. (1): detection time minus the step-8 LVEDP actual
time) at variance 4, ``acc`` the mean |detected - true LVEDP| at variance 0 and 4, ``rate``
the fraction of beats detected and ``false`` the false detections per beat.  The error
target is one-sided: the paper's 1.2 mmHg is what its detector achieved at that noise, and
a detector that is *more* accurate on this plant should not be pushed back to it.

The grid (:data:`DEFAULT_GRID`) also spans the step-1 filter's pass-band ripple and
stop-band attenuation, which the paper does not give (pass 5 Hz and stop 20 Hz are fixed):
they set the Butterworth order and so the delay and smearing of the end-diastolic point.
"""

from __future__ import annotations

import dataclasses
import datetime
import itertools
import math
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.signal
import tomli_w

from vadlab.errors import InputError, SimulationError
from vadlab.experiments.execution import check_workers, run_all
from vadlab.io import write_text
from vadlab.sensing.detector import DetectorSettings
from vadlab.workflows.detector_eval import (
    DEFAULT_PRESET,
    PAPER_PROTOCOL,
    Protocol,
    _check_int,
    _check_noise,
    _check_scenarios,
    patient_noise,
    patient_recording,
    score_recording,
)

__all__ = [
    "DEFAULT_GRID",
    "DEFAULT_TRAINING_SEED",
    "TARGETS",
    "TuningGrid",
    "TuningResult",
    "filter_order",
    "objective",
    "tune_detector",
    "write_detector_toml",
]

DEFAULT_TRAINING_SEED = 1001
"""Seed of the training cohort (the evaluation and the control study use seed 1)."""

TARGETS = {
    "noise_variance": 4.0,  # mmHg^2, the paper's tuning condition
    "latency_ms": 30.0,
    "latency_scale_ms": 5.0,
    "accuracy_mmHg": 1.2,
    "accuracy_scale_mmHg": 0.1,
    "accuracy_weight_mmHg": 0.25,
    "detection_rate_min": 0.98,
    "false_rate_max": 0.01,
    "penalty": 1000.0,
}
"""Targets and scales of :func:`objective`."""


@dataclasses.dataclass(frozen=True)
class TuningGrid:
    """Candidate settings: every combination of ``filters`` x ``alphas`` x ``betas``.

    Attributes
    ----------
    filters : tuple of (float, float)
        (pass_ripple_db, stop_atten_db) pairs for ``scipy.signal.buttord`` at 5/20 Hz,
        200 Hz.  The defaults give: 1/40 dB order 4 (-3 dB at 5.9 Hz), 1/20 order 3
        (6.3 Hz), 1/12 order 2 (7.0 Hz), 3/20 order 2 (5.0 Hz), 2/10 order 1 (6.5 Hz),
        3/12 order 1 (5.0 Hz).  The ripple is kept <= 3 dB so that the paper's 5 Hz pass
        frequency stays inside the conventional -3 dB pass band.
    alphas, betas : tuple of float
        Step-5 and step-6 scaling factors.
    noise_variances : tuple of float
        Noise levels every candidate is run at; must contain 0 and the target level.
    """

    filters: tuple = ((1.0, 40.0), (1.0, 20.0), (1.0, 12.0), (3.0, 20.0), (2.0, 10.0), (3.0, 12.0))
    alphas: tuple = (1.0, 1.5, 2.0)
    betas: tuple = (0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45)
    noise_variances: tuple = (0.0, 4.0)

    def candidates(self, base: DetectorSettings | None = None) -> list[DetectorSettings]:
        """The candidate settings in grid order (filters, then alphas, then betas)."""
        base = base or DetectorSettings(alpha=1.0, beta=0.4)
        return [base.replace(alpha=float(a), beta=float(b), pass_ripple_db=float(r), stop_atten_db=float(s))
                for (r, s), a, b in itertools.product(self.filters, self.alphas, self.betas)]

    def size(self) -> int:
        """Number of candidates."""
        return len(self.filters) * len(self.alphas) * len(self.betas)


DEFAULT_GRID = TuningGrid()


def filter_order(settings: DetectorSettings) -> int:
    """Order of the step-1 Butterworth filter that ``scipy.signal.buttord`` picks."""

    order, _ = scipy.signal.buttord(settings.pass_hz, settings.stop_hz, settings.pass_ripple_db,
                                    settings.stop_atten_db, fs=settings.fs)
    return int(order)


def _sums(score) -> np.ndarray:
    e, i, o = score.abs_error_mmHg, score.internal_latency_ms, score.onset_latency_ms
    return np.array([e.size, e.sum(), (e * e).sum(), i.sum(), (i * i).sum(), o.sum(),
                     score.beats, score.missed, score.false_detections,
                     score.suction_beats, score.suction_false_detections], dtype=np.float64)


def _tune_job(job):
    """One training patient: simulate once, every candidate x noise level -> sums."""
    seed, scenario, patient, candidates, levels, protocol = job
    out = np.zeros((len(candidates), len(levels), 11))
    try:
        rec = patient_recording(seed, scenario, patient, protocol)
    except SimulationError:     # a collapsing draw adds nothing (as in detect-eval)
        return out
    unit = patient_noise(rec, 1.0)
    for c, st in enumerate(candidates):
        for k, v in enumerate(levels):
            out[c, k] = _sums(score_recording(rec, st, v, protocol, unit))
    return out


def objective(metrics: dict, targets: dict = TARGETS) -> float:
    """The tuning objective J (module docstring) of one candidate.

    Parameters
    ----------
    metrics : dict
        ``latency_ms_<v>``, ``accuracy_mmHg_<v>``, ``detection_rate_<v>`` and
        ``false_rate_<v>`` for each tuned level ``v`` (formatted ``%g``), and the target
        level among them.
    targets : dict
        :data:`TARGETS`.

    Returns
    -------
    float
    """
    tv = f"{targets['noise_variance']:g}"
    lat = metrics[f"latency_ms_{tv}"]
    acc = metrics[f"accuracy_mmHg_{tv}"]
    levels = [k[len("accuracy_mmHg_"):] for k in metrics if k.startswith("accuracy_mmHg_")]
    used = [lat, acc] + [metrics[f"{m}_{v}"] for v in levels
                         for m in ("accuracy_mmHg", "detection_rate", "false_rate")]
    if not all(math.isfinite(x) for x in used):
        return math.inf      # a level without a defined figure (no detection): unusable
    j = ((lat - targets["latency_ms"]) / targets["latency_scale_ms"]) ** 2
    j += (max(0.0, acc - targets["accuracy_mmHg"]) / targets["accuracy_scale_mmHg"]) ** 2
    j += float(np.mean([metrics[f"accuracy_mmHg_{v}"] for v in levels])) / targets["accuracy_weight_mmHg"]
    viol = 0.0
    for v in levels:
        viol += max(0.0, targets["detection_rate_min"] - metrics[f"detection_rate_{v}"])
        viol += max(0.0, metrics[f"false_rate_{v}"] - targets["false_rate_max"])
    return float(j + targets["penalty"] * viol / 0.01)


@dataclasses.dataclass(frozen=True)
class TuningResult:
    """Outcome of :func:`tune_detector`.

    Attributes
    ----------
    best : DetectorSettings
        The candidate with the smallest objective (first in grid order on ties).
    objective : float
        Its objective value.
    table : pandas.DataFrame
        One row per candidate: settings, filter order, metrics per level, objective,
        sorted by objective.
    seed, patients, scenarios : int, int, list of str
        The training cohort.
    grid : TuningGrid
    protocol : Protocol
    """

    best: DetectorSettings
    objective: float
    table: pd.DataFrame
    seed: int
    patients: int
    scenarios: list
    grid: TuningGrid
    protocol: Protocol

    def best_metrics(self) -> dict:
        """Metrics of the best candidate (one table row as a dict)."""
        return self.table.iloc[0].to_dict()


def tune_detector(patients: int = 10, seed: int = DEFAULT_TRAINING_SEED, scenarios=None,
                  grid: TuningGrid = DEFAULT_GRID, workers: int | None = 1,
                  protocol: Protocol = PAPER_PROTOCOL, duration_s: float | None = None) -> TuningResult:
    """Grid-search alpha, beta and the filter's dB spec on a training cohort.

    Parameters
    ----------
    patients : int
        Training patients per scenario.
    seed : int
        Training-cohort seed; must differ from the evaluation seed (default 1001; the
        evaluation and the control study use 1).
    scenarios : str or list of str, optional
        Default: the six paper scenarios.
    grid : TuningGrid
        Candidates and noise levels.
    workers : int or None
        Worker processes (None = all cores); results do not depend on it.
    protocol : Protocol
        Simulation protocol (default the paper's: 2400 rpm, 300 s, onset 150 s).
    duration_s : float, optional
        Overrides ``protocol.duration_s``.

    Returns
    -------
    TuningResult
    """

    n = _check_int("patients", patients, 1)
    seed = _check_int("seed", seed, 0)
    names = _check_scenarios(scenarios)
    levels = _check_noise(grid.noise_variances)
    tv = TARGETS["noise_variance"]
    if tv not in levels:
        raise InputError(f"noise: the tuning levels {levels} must include the target variance {tv:g}")
    if duration_s is not None:
        protocol = protocol.replace(duration_s=duration_s)
    workers = check_workers(workers)
    cands = grid.candidates()
    jobs = [(seed, sc, i, cands, tuple(levels), protocol) for sc in names for i in range(n)]
    total = np.sum(run_all(_tune_job, jobs, workers), axis=0)  # (candidates, levels, 11)

    rows = []
    for c, st in enumerate(cands):
        row = {"alpha": st.alpha, "beta": st.beta, "pass_ripple_db": st.pass_ripple_db,
               "stop_atten_db": st.stop_atten_db, "filter_order": filter_order(st)}
        for k, v in enumerate(levels):
            m, se, se2, si, si2, so, beats, missed, false, sbeats, sfalse = total[c, k]
            key = f"{v:g}"
            row[f"accuracy_mmHg_{key}"] = se / m if m else math.nan
            row[f"latency_ms_{key}"] = si / m if m else math.nan
            row[f"latency_std_ms_{key}"] = math.sqrt(max(0.0, si2 / m - (si / m) ** 2)) if m else math.nan
            row[f"onset_latency_ms_{key}"] = so / m if m else math.nan
            row[f"detection_rate_{key}"] = (beats - missed) / beats if beats else math.nan
            row[f"false_rate_{key}"] = false / beats if beats else math.nan
            row[f"suction_beats_{key}"] = int(sbeats)
            row[f"suction_false_per_beat_{key}"] = sfalse / sbeats if sbeats else math.nan
        metric_keys = [k for k in row if k.startswith(("accuracy_", "latency_ms_", "detection_", "false_"))]
        row["objective"] = objective({k: row[k] for k in metric_keys})
        row["_order"] = c
        rows.append(row)
    table = pd.DataFrame(rows).sort_values(["objective", "_order"], kind="stable").reset_index(drop=True)
    best_idx = int(table.loc[0, "_order"])
    table = table.drop(columns="_order")
    return TuningResult(cands[best_idx], float(table.loc[0, "objective"]), table, seed, n, names, grid, protocol)


_HEADER = """\
# Default scaling factors of the real-time LVEDP detector (paper §II.B, steps 5 and 6).
# Read by vadlab.sensing.detector.default_detector_settings() (keys alpha, beta).
# Written by `vadlab tune-detector --write` (vadlab.workflows.detector_tuning); see docs/detector.md.
# The step-1 filter's dB spec chosen with them is recorded under [provenance]; it is
# applied as the DetectorSettings defaults pass_ripple_db / stop_atten_db in detector.py.
"""


def _toml_path() -> Path:
    return Path(str(resources.files("vadlab").joinpath("data").joinpath("detector.toml")))


def write_detector_toml(result: TuningResult, command: str, path: str | Path | None = None,
                        date: str | None = None) -> Path:
    """Write the tuned alpha and beta with a ``[provenance]`` table.

    Parameters
    ----------
    result : TuningResult
        From :func:`tune_detector`.
    command : str
        The exact command that produced it.
    path : path-like, optional
        Default: the packaged ``vadlab/data/detector.toml``.
    date : str, optional
        ISO date (default today).

    Returns
    -------
    pathlib.Path
        The file written.
    """
    best = result.best
    m = result.best_metrics()
    tv = f"{TARGETS['noise_variance']:g}"
    levels = [f"{v:g}" for v in result.grid.noise_variances]
    doc = {
        "alpha": float(best.alpha),
        "beta": float(best.beta),
        "provenance": {
            "command": command,
            "date": date or datetime.date.today().isoformat(),
            "note": (
                "Grid search (vadlab.workflows.detector_tuning) on a training cohort disjoint from the evaluation "
                f"cohort (seed 1): the paper's protocol (2400 rpm, {result.protocol.duration_s:g} s, onset "
                f"{result.protocol.onset_s:g} s), noise variance {', '.join(levels)} mmHg^2. Objective J: "
                f"((internal latency at variance {tv} - 30 ms)/5 ms)^2 + (max(0, accuracy at variance {tv} - "
                "1.2 mmHg)/0.1 mmHg)^2 + mean accuracy/0.25 mmHg + penalties below 98 % detected or above "
                "1 % false detections. Beats in which the LV reached suction (Beat.SUCTION) are left out "
                "of the metrics (Protocol.exclude_suction). alpha is for step5='slope' (SFLVP >= "
                "alpha*MSFLVP). The chosen filter dB spec (pass_ripple_db, stop_atten_db below) is applied "
                "as the DetectorSettings defaults in detector.py."
            ),
            "training_preset": DEFAULT_PRESET,
            "training_seed": result.seed,
            "training_patients_per_scenario": result.patients,
            "training_scenarios": list(result.scenarios),
            "training_simulations": result.patients * len(result.scenarios),
            "objective": round(result.objective, 6),
            "pass_ripple_db": float(best.pass_ripple_db),
            "stop_atten_db": float(best.stop_atten_db),
            "filter_order": int(m["filter_order"]),
            "grid_filters": [[float(a), float(b)] for a, b in result.grid.filters],
            "grid_alphas": [float(a) for a in result.grid.alphas],
            "grid_betas": [float(b) for b in result.grid.betas],
            "grid_noise_variances": [float(v) for v in result.grid.noise_variances],
            "training_metrics": {k: round(float(v), 4) for k, v in m.items()
                                 if k.startswith(("accuracy_", "latency_", "onset_", "detection_", "false_",
                                                  "suction_"))},
        },
    }
    out = Path(path) if path is not None else _toml_path()
    text = _HEADER + tomli_w.dumps(_plain(doc))
    return write_text(out, text)


def _plain(v):
    """numpy scalars as Python numbers, tuples as lists (what tomli_w writes)."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v

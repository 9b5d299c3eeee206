"""The study's patients: draw, check the inclusion rule at the controller start, redraw.

``cohort = "accepted"`` (the default): patient ``i`` of scenario ``s`` is the first of the
draws ``j = 0, 1, 2 ...`` that passes :class:`vadlab.cohort.patients.InclusionRule` when
the controller starts.  Draw 0 is the literal cohort's patient ``i`` (stream
``[seed, crc32(s), i]``); draw ``j >= 1`` comes from the REDRAW stream
``[seed, crc32(s), i, 3, j]`` (:mod:`vadlab.experiments.noise`).  So patient ``i`` of seed
``seed`` is the same whatever the cohort size, the worker count or the scheduler, and the
run up to the controller start that checked it is the trunk its controllers continue.

``cohort = "literal"``: every draw enters (the paper's ``+/-20 %`` taken literally); a
measured LVEDP outside 3-15 mmHg then gets a clipped set point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vadlab.blocks.signals import ML_S_TO_L_MIN, Beat, Ch
from vadlab.cohort.patients import InclusionRule, PatientParameterSets, make_patient
from vadlab.engine.assembly import DEFAULT_PRELOAD
from vadlab.engine.closed_loop import ClosedLoopRun, Loop, advance_together
from vadlab.engine.simulation import Simulation, SolverSettings
from vadlab.errors import InputError, SimulationError
from vadlab.experiments.noise import REDRAW, rng
from vadlab.model.parameters import ParameterSet
from vadlab.scenarios.protocol import Protocol

COHORT_RULES = ("accepted", "literal")

#: Draws tried before a patient is given up (its row then says why).
MAX_ATTEMPTS = 50


@dataclass
class CohortPatient:
    """A patient of the study with the run that admitted it."""

    params: ParameterSet
    factors: dict
    trunk: ClosedLoopRun | None
    attempt: int
    rejections: list = field(default_factory=list)   # one list of reasons per rejected draw
    start_indices: dict = field(default_factory=dict)

    @property
    def rejection_summary(self) -> str:
        """``reason:count`` pairs over the rejected draws (empty when the first draw entered)."""
        counts: dict[str, int] = {}
        for reasons in self.rejections:
            for r in reasons:
                counts[r] = counts.get(r, 0) + 1
        return ";".join(f"{k}:{v}" for k, v in sorted(counts.items()))


def start_indices(trunk: ClosedLoopRun, window_s: float) -> dict:
    """Measured LVEDP, MAP, total output and suction at the controller start, and the
    right-side values of the inclusion rule: mean RAP, PA systolic and diastolic pressure
    (the means of each complete beat's highest and lowest PA pressure in the window, as
    :func:`vadlab.experiments.hemodynamics.catheter_indices` measures them)."""
    fs = trunk.settings.fs
    k = trunk.samples_done + int(trunk.loop[Loop.RESUME] > 0.5)
    k0 = max(0, k - int(round(window_s * fs)))
    rec = trunk.rec[k0:k]
    t0, t1 = k0 / fs, k / fs
    onsets = trunk.beats[:, Beat.ONSET_TIME]
    in_window = (onsets >= t0) & (onsets < t1)
    suction = bool(np.nansum(trunk.beats[in_window, Beat.SUCTION]) > 0)
    pas = pad = np.nan
    if len(rec):
        pa = rec[:, Ch.P_PA]
        first = np.flatnonzero(in_window)
        # complete beats: from one onset in the window to the next
        edges = np.round((onsets[first] - t0) * fs).astype(int) if len(first) else []
        beats = [pa[a:b] for a, b in zip(edges[:-1], edges[1:]) if b > a]
        if beats:
            pas = float(np.mean([b.max() for b in beats]))
            pad = float(np.mean([b.min() for b in beats]))
    return {
        "lvedp_mmHg": float(trunk.loop[Loop.LVEDP_HELD]),
        "map_mmHg": float(rec[:, Ch.P_AO].mean()) if len(rec) else np.nan,
        "output_l_min": float((rec[:, Ch.Q_AV] + rec[:, Ch.Q_PUMP]).mean() * ML_S_TO_L_MIN)
        if len(rec) else np.nan,
        "suction": suction,
        "rap_mmHg": float(rec[:, Ch.P_RA].mean()) if len(rec) else np.nan,
        "pa_systolic_mmHg": pas,
        "pa_diastolic_mmHg": pad,
    }


def cohort_patient(base: ParameterSet, seed: int, scenario: str, index: int,
                   sets: PatientParameterSets, protocol: Protocol, noise: np.ndarray,
                   cohort: str = "accepted", rule: InclusionRule | None = None,
                   settings: SolverSettings = SolverSettings(), sensor=None, supervisor=None,
                   max_attempts: int = MAX_ATTEMPTS) -> CohortPatient:
    """Patient ``index`` of ``scenario`` and its trunk (see the module docstring).

    Raises
    ------
    SimulationError
        If no draw passes the rule in ``max_attempts`` (the message counts the reasons), or
        the literal patient's trunk fails.
    """
    out = cohort_patients(base, seed, scenario, [index], sets, protocol, [noise], cohort, rule,
                          settings, [sensor], [supervisor], max_attempts)[0]
    if isinstance(out, SimulationError):
        raise out
    return out


def cohort_patients(base: ParameterSet, seed: int, scenario: str, indices, sets:
                    PatientParameterSets, protocol: Protocol, noises, cohort: str = "accepted",
                    rule: InclusionRule | None = None,
                    settings: SolverSettings = SolverSettings(), sensors=None,
                    supervisors=None, max_attempts: int = MAX_ATTEMPTS,
                    preload: str | None = None) -> list:
    """:func:`cohort_patient` for several patients (``noises``, ``sensors``, ``supervisors``:
    one each), their trunks integrated together draw after draw
    (:func:`vadlab.engine.closed_loop.advance_together`; the same patients, bit for bit).

    Returns one :class:`CohortPatient` per index, or the :class:`SimulationError` that
    :func:`cohort_patient` would raise for it.
    """
    return cohort_patients_of(base, seed, [(scenario, i) for i in indices], sets, protocol,
                              noises, cohort, rule, settings, sensors, supervisors,
                              max_attempts, preload)


def cohort_patients_of(base: ParameterSet, seed: int, pairs, sets: PatientParameterSets,
                       protocol: Protocol, noises, cohort: str = "accepted",
                       rule: InclusionRule | None = None,
                       settings: SolverSettings = SolverSettings(), sensors=None,
                       supervisors=None, max_attempts: int = MAX_ATTEMPTS,
                       preload: str | None = None) -> list:
    """:func:`cohort_patients` for patients of several scenarios: ``pairs`` lists
    ``(scenario, index)``, one per patient (the lanes of a vectorised RL environment, whose
    episodes are drawn from several scenarios)."""
    if cohort not in COHORT_RULES:
        raise InputError(f"cohort: must be one of {', '.join(COHORT_RULES)}, got {cohort!r}")
    if rule is None:                    # the cohort's own: the paper's, plus its file's
        rule = sets.inclusion_rule()
    pairs = list(pairs)
    n = len(pairs)
    sensors = list(sensors) if sensors is not None else [None] * n
    supervisors = list(supervisors) if supervisors is not None else [None] * n
    out: list = [None] * n
    rejections = [[] for _ in range(n)]
    pending = list(range(n))
    for attempt in range(max_attempts if cohort == "accepted" else 1):
        if not pending:
            break
        drawn = {}
        for k in pending:
            scenario, index = pairs[k]
            draw = None if attempt == 0 else rng(seed, scenario, index, REDRAW, attempt)
            params, factors = make_patient(base, seed, scenario, index, sets, draw)
            try:
                trunk = Simulation(params, scenario, protocol=protocol, noise=noises[k],
                                   solver=settings, sensor=sensors[k],
                                   supervisor=supervisors[k],
                                   preload=preload or DEFAULT_PRELOAD).new_run(None)
            except SimulationError as exc:
                trunk = exc
            drawn[k] = (params, factors, trunk)
        advance_together([t for *_, t in drawn.values() if isinstance(t, ClosedLoopRun)])
        still = []
        for k in pending:
            params, factors, trunk = drawn[k]
            if isinstance(trunk, ClosedLoopRun):
                try:
                    trunk.check()
                except SimulationError as exc:
                    trunk = exc
            if isinstance(trunk, SimulationError):
                if cohort == "literal":
                    out[k] = trunk
                else:
                    rejections[k].append([f"diverged({str(trunk).split('(')[0].strip()})"])
                    still.append(k)
                continue
            idx = start_indices(trunk, rule.window_s)
            if cohort == "literal":
                out[k] = CohortPatient(params, factors, trunk, 0, [], idx)
                continue
            reasons = rule.reasons(idx["lvedp_mmHg"], idx["map_mmHg"], idx["output_l_min"],
                                   idx["suction"], idx["rap_mmHg"], idx["pa_systolic_mmHg"],
                                   idx["pa_diastolic_mmHg"])
            if not reasons:
                out[k] = CohortPatient(params, factors, trunk, attempt, rejections[k], idx)
            else:
                rejections[k].append(reasons)
                still.append(k)
        pending = still
    for k in pending:
        scenario, index = pairs[k]
        summary = CohortPatient(base, {}, None, max_attempts, rejections[k]).rejection_summary
        out[k] = SimulationError(f"no draw of patient {index} ({scenario}) passed the "
                                 f"inclusion rule in {max_attempts} attempts ({summary})")
    return out


__all__ = ["COHORT_RULES", "CohortPatient", "MAX_ATTEMPTS", "cohort_patient", "cohort_patients",
           "cohort_patients_of", "start_indices"]

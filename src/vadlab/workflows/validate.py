"""``vadlab validate``: the nominal patient and its cohort read against clinical references.

What it does (issue 20, item 3):

1. the nominal patient (``preset`` on ``pump``) is measured under every condition of
   :mod:`vadlab.experiments.clinical` and judged against every reference of
   ``data/clinical/references.toml`` (:func:`~vadlab.experiments.clinical.run_checks`);
2. with ``cohort = N``, the accepted cohort of the study (N patients of each of
   ``scenarios``, drawn and admitted exactly as ``vadlab study`` admits them:
   :func:`vadlab.experiments.cohort.cohort_patients`, the same seed, noise and inclusion
   rule) is measured too: the on-support indices *at the controller start* come from each
   patient's trunk (the run up to the controller start that admitted it, at the protocol's
   initial speed), the other conditions (``cohort_conditions = "all"``) from the open-loop
   measurements of the patient's parameters; per check the median, IQR and the fraction
   in range, and the fraction of patients meeting each right-side criterion (RAP below
   PA diastolic pressure, PA systolic pressure in its range, both);
3. the folder (:class:`ValidateFolder`: the lock, marker, ``config.toml`` and resume checks
   of every command) gets ``checks.csv`` / ``checks.parquet`` (one row per check),
   ``measurements.json``, ``cohort_checks.parquet`` and ``cohort_summary.csv`` (with a
   cohort), ``validation.md``, the figures ``ramp.png`` and ``exercise_tilt.png`` and the
   page ``validation.html`` (written by :mod:`vadlab.report.validation`).

:func:`table_v_beside_paper` puts a study's Table V (both controllers, SAE mean and std,
the paired test's p and verdict) beside the paper's printed values (an out-of-sample check
of a patient that was not fitted to it); :func:`run_table_v` runs the paper's reading of the
study (printed PID gains and MFAC values, ``vadlab study --paper``) on a given preset first.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd

from vadlab._version import __version__
from vadlab.engine.result import SimulationResult
from vadlab.engine.simulation import SolverSettings
from vadlab.errors import InputError, SimulationError
from vadlab.experiments import clinical
from vadlab.experiments.cohort import cohort_patients
from vadlab.experiments.hemodynamics import catheter_indices
from vadlab.io import read_toml, write_csv, write_parquet, write_text
from vadlab.model.parameters import DEFAULT_PRESET, ParameterSet, nominal_patient
from vadlab.scenarios.scenario import PAPER_SCENARIOS
from vadlab.workflows.study.config import StudyConfig
from vadlab.workflows.study.runner import patient_noise, read_study_inputs
from vadlab.workflows.study.store import OutputFolder
from vadlab.workflows import paper as _paper
from vadlab.workflows.statistics import wilcoxon_table
from vadlab.workflows.study.study import run_study

#: The right-side criteria of the cohort (issue 20): reference names.
RIGHT_SIDE = ("sup_rap_below_pad", "sup_pa_systolic")
COHORT_CONDITIONS = ("all", "on_support")


@dataclass(frozen=True)
class ValidateConfig:
    """What determines a validation folder.

    Attributes
    ----------
    preset, pump : str
        The nominal patient (``pump`` None: the preset's own).
    cohort : int
        Patients per scenario of the cohort (0: the nominal patient only).
    scenarios : tuple of str
        The scenarios whose cohorts are measured (the study's: each scenario has its own
        patients).
    seed : int
        The study's seed (patient ``i`` of a scenario is the study's patient ``i``).
    cohort_conditions : str
        ``all`` (every condition for every patient) or ``on_support`` (only the values at
        the controller start: fast).
    settle_s, beats, bsa_m2 :
        :class:`~vadlab.experiments.clinical.ClinicalSettings`.
    targets : tuple of str
        References that were calibration targets (the others are then out-of-sample
        checks); empty: the roles of the reference file.
    """

    preset: str = DEFAULT_PRESET
    pump: str | None = None
    cohort: int = 0
    scenarios: tuple = PAPER_SCENARIOS
    seed: int = 1
    cohort_conditions: str = "all"
    settle_s: float = 60.0
    beats: int = 10
    bsa_m2: float | None = None
    targets: tuple = ()

    def __post_init__(self):
        if not (isinstance(self.cohort, int) and self.cohort >= 0):
            raise InputError(f"cohort: must be a non-negative integer, got {self.cohort!r}")
        if self.cohort_conditions not in COHORT_CONDITIONS:
            raise InputError(f"cohort-conditions: must be one of {', '.join(COHORT_CONDITIONS)}"
                             f", got {self.cohort_conditions!r}")
        if not self.scenarios:
            raise InputError("scenarios: at least one scenario")
        refs = clinical.load_references()
        unknown = [t for t in self.targets if t not in refs]
        if unknown:
            raise InputError(f"targets: unknown reference(s) {', '.join(unknown)} (see "
                             "data/clinical/references.toml)")
        self.settings()                                     # checks settle, beats, bsa
        self.nominal_patient()                              # checks preset and pump
        if self.cohort:                  # every scenario must have its patients' variation
            sets = read_study_inputs(self.study_config()).patient_sets
            for s in self.scenarios:
                sets.for_scenario(s)

    @property
    def patients(self) -> int:                   # what a growing resume changes
        return self.cohort

    def settings(self) -> clinical.ClinicalSettings:
        return clinical.ClinicalSettings(settle_s=self.settle_s, n_beats=self.beats,
                                         bsa_m2=self.bsa_m2)

    def roles(self) -> dict | None:
        if not self.targets:
            return None
        return {name: ("target" if name in self.targets else "check")
                for name in clinical.load_references()}

    def nominal_patient(self) -> ParameterSet:
        return nominal_patient(self.preset, self.pump)

    def study_config(self) -> StudyConfig:
        """The study whose cohort this validation measures."""
        return StudyConfig(patients=max(1, self.cohort), scenarios=tuple(self.scenarios),
                           seed=self.seed, preset=self.preset, pump=self.pump)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["scenarios"] = list(self.scenarios)
        d["targets"] = list(self.targets)
        return {k: v for k, v in d.items() if v is not None}

    @classmethod
    def from_dict(cls, doc: dict) -> "ValidateConfig":
        known = set(cls.__dataclass_fields__)
        extra = set(doc) - known
        if extra:
            raise InputError(f"validate: unknown field(s) {', '.join(sorted(extra))}")
        doc = dict(doc)
        for k in ("scenarios", "targets"):
            if k in doc:
                doc[k] = tuple(doc[k])
        return cls(**doc)


class ValidateFolder(OutputFolder):
    """The folder of a validation (the study's folder mechanism: lock, marker, recorded
    configuration, resume)."""

    kind = "validate"
    noun = "validation"

    def record(self, config: ValidateConfig) -> dict:
        return {"vadlab_version": __version__, "validate": config.as_dict()}

    def read_record(self, path: Path) -> ValidateConfig:
        doc = read_toml(path, "validation configuration")
        if not isinstance(doc.get("validate"), dict):
            raise InputError(f"{path}: not a validation configuration (no [validate] table)")
        try:
            return ValidateConfig.from_dict(doc["validate"])
        except (InputError, TypeError) as exc:
            raise InputError(f"{path}: {exc}") from None

    def resized(self, config: ValidateConfig, patients: int) -> ValidateConfig:
        return replace(config, cohort=patients)


# --------------------------------------------------------------------------- cohort

def trunk_result(trunk) -> SimulationResult:
    """The record of a run at the controller start as a :class:`SimulationResult`."""
    k = int(trunk.samples_done)
    beats = trunk.beats[np.isfinite(trunk.beats[:, 0])]
    return SimulationResult(fs=trunk.settings.fs, channels=trunk.rec[:k], beats=beats,
                            final_state=trunk.x.copy())


def cohort_measurements(config: ValidateConfig, progress=None) -> list[dict]:
    """One record per cohort patient: ``{"scenario", "patient", "attempts", "status",
    "measurements"}`` (see the module docstring)."""
    study = config.study_config()
    base = study.nominal_patient()
    sets = read_study_inputs(study).patient_sets
    settings = config.settings()
    n = int(round(study.protocol.duration_s * SolverSettings().fs))
    out = []
    for scenario in config.scenarios:
        patients = list(range(config.cohort))
        noises = [patient_noise(study, scenario, i, n) for i in patients]
        admitted = cohort_patients(base, study.seed, scenario, patients, sets, study.protocol,
                                   noises, study.cohort)
        for i, cp in zip(patients, admitted):
            row = {"scenario": scenario, "patient": i}
            if isinstance(cp, SimulationError):
                out.append({**row, "attempts": None, "status": f"SimulationError: {cp}",
                            "measurements": {}})
                continue
            start = catheter_indices(trunk_result(cp.trunk), n_beats=settings.n_beats,
                                     bsa_m2=settings.bsa())
            if config.cohort_conditions == "all":
                try:
                    m = clinical.measure_patient(cp.params, settings)
                except SimulationError as exc:
                    out.append({**row, "attempts": cp.attempt,
                                "status": f"SimulationError: {exc}", "measurements": {}})
                    continue
                m["on_support"] = start
                m["implant"] = clinical.implant_change(m["pre_implant"], start)
            else:
                m = {"on_support": start}
            out.append({**row, "attempts": cp.attempt, "status": "ok", "measurements": m})
            if progress:
                progress(f"cohort {scenario} patient {i}")
    return out


def cohort_tables(records: list[dict], references: dict, roles=None
                  ) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """``(per patient and check, per check, right-side fractions)``."""
    rows = []
    for rec in records:
        if rec["status"] != "ok":
            continue
        for c in clinical.evaluate(rec["measurements"], references, roles):
            rows.append({"scenario": rec["scenario"], "patient": rec["patient"],
                         "check": c.name, "value": c.value, "in_range": c.in_range,
                         "scored": c.scored, "role": c.role})
    long = pd.DataFrame(rows, columns=["scenario", "patient", "check", "value", "in_range",
                                       "scored", "role"])
    summary = []
    for name, ref in references.items():
        g = long[long["check"] == name]
        if g.empty:
            continue
        v = g["value"].to_numpy(dtype=float)
        finite = v[np.isfinite(v)]
        q1, med, q3 = (np.percentile(finite, [25, 50, 75]) if len(finite)
                       else (np.nan, np.nan, np.nan))
        summary.append({"check": name, "label": ref.label, "unit": ref.unit,
                        "n": int(len(g)), "median": float(med), "q1": float(q1),
                        "q3": float(q3), "range": ref.range_text(),
                        "fraction_in_range": float(g["in_range"].mean()),
                        "scored": ref.scored, "source": ref.source})
    summary = pd.DataFrame(summary)
    ok = long.pivot_table(index=["scenario", "patient"], columns="check", values="in_range",
                          aggfunc="first") if not long.empty else pd.DataFrame()
    sides = {}
    n_ok = sum(r["status"] == "ok" for r in records)
    sides["patients"] = len(records)
    sides["patients_measured"] = n_ok
    sides["not_measured"] = [f"{r['scenario']} patient {r['patient']}: {r['status']}"
                             for r in records if r["status"] != "ok"]
    for name in RIGHT_SIDE:
        sides[name] = float(ok[name].astype(bool).mean()) if name in ok else float("nan")
    present = [n for n in RIGHT_SIDE if n in ok]
    sides["every_right_side_criterion"] = (float(ok[present].astype(bool).all(axis=1).mean())
                                           if len(present) == len(RIGHT_SIDE) else float("nan"))
    if "sup_rap_below_pad" in ok:
        sides["rap_above_pa_diastolic_patients"] = int((~ok["sup_rap_below_pad"].astype(bool)).sum())
    return long, summary, sides


def rule_right_side(records: list[dict], rule) -> dict:
    """The inclusion rule's own right-side criteria judged on the cohort's measured values
    at the controller start (``catheter_indices`` of each trunk, not the rule's values): the
    rule's text, the share of measured patients with RAP below PA diastolic pressure, with
    PA systolic in the rule's range, with both, and the largest RAP - PA diastolic."""
    ok = [r["measurements"]["on_support"] for r in records if r["status"] == "ok"]
    rap = np.array([m["rap_mmHg"] for m in ok], dtype=float)
    pad = np.array([m["pa_diastolic_mmHg"] for m in ok], dtype=float)
    pas = np.array([m["pa_systolic_mmHg"] for m in ok], dtype=float)
    nan = float("nan")
    share = (lambda a: float(a.mean())) if len(ok) else (lambda a: nan)
    checked = []
    out = {"rule_rap_below_pad": nan, "rule_pa_systolic": nan}
    if rule.rap_below_pa_diastolic:
        checked.append(rap < pad)
        out["rule_rap_below_pad"] = share(checked[-1])
    if rule.pa_systolic_mmHg is not None:
        lo, hi = rule.pa_systolic_mmHg
        checked.append((pas >= lo) & (pas <= hi))
        out["rule_pa_systolic"] = share(checked[-1])
        out["rule_pa_systolic_range_mmHg"] = [float(lo), float(hi)]
    text = "; ".join((["RAP < PA diastolic"] if rule.rap_below_pa_diastolic else [])
                     + ([f"PA systolic {lo:g}-{hi:g} mmHg"] if rule.pa_systolic_mmHg else []))
    out["rule_right_side"] = text or "none (the paper's rule)"
    out["rule_every_right_side_criterion"] = (share(np.logical_and.reduce(checked))
                                              if checked else nan)
    out["max_rap_minus_pad_mmHg"] = float(np.max(rap - pad)) if len(ok) else nan
    return out


# ---------------------------------------------------------------------------- running

@dataclass
class Validation:
    """What :func:`run_validate` produced."""

    config: ValidateConfig
    checks: list
    measurements: dict
    tally: dict
    cohort_long: pd.DataFrame | None = None
    cohort_summary: pd.DataFrame | None = None
    right_side: dict = field(default_factory=dict)
    paths: dict = field(default_factory=dict)
    wall_s: float = 0.0


def validate(config: ValidateConfig, progress=None) -> Validation:
    """Measure and judge (module docstring, steps 1-2); writes nothing."""
    t0 = time.perf_counter()
    refs = clinical.load_references()
    roles = config.roles()
    checks, m = clinical.run_checks(config.nominal_patient(), config.settings(),
                                    references=refs, roles=roles)
    result = Validation(config, checks, m, clinical.tally(checks))
    if config.cohort:
        records = cohort_measurements(config, progress)
        result.cohort_long, result.cohort_summary, result.right_side = cohort_tables(
            records, refs, roles)
        result.right_side["attempts_mean"] = float(np.mean(
            [r["attempts"] for r in records if r["attempts"] is not None] or [np.nan]))
        rule = read_study_inputs(config.study_config()).patient_sets.inclusion_rule()
        result.right_side.update(rule_right_side(records, rule))
    result.wall_s = time.perf_counter() - t0
    return result


def checks_frame(checks) -> pd.DataFrame:
    return pd.DataFrame([c.as_dict() for c in checks])


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


def as_json(result: Validation) -> dict:
    """The validation as one JSON-ready document (``vadlab validate --json``)."""
    cfg = result.config
    params = cfg.nominal_patient()
    doc = {"preset": params.name, "model": params.model.name, "pump": params.pump.name,
           "nominal_speed_rpm": params.pump.nominal_speed_rpm,
           "settings": _jsonable(asdict(cfg.settings()) | {"bsa_m2": cfg.settings().bsa()}),
           "tally": result.tally,
           "checks": [_jsonable(c.as_dict()) for c in result.checks],
           "measurements": _jsonable(result.measurements)}
    if result.cohort_summary is not None:
        doc["cohort"] = {"patients_per_scenario": cfg.cohort,
                         "scenarios": list(cfg.scenarios),
                         "conditions": cfg.cohort_conditions,
                         "right_side": _jsonable(result.right_side),
                         "summary": _jsonable(result.cohort_summary.to_dict("records"))}
    return doc


def markdown(result: Validation) -> str:
    """The checks as a Markdown page (``validation.md``)."""
    cfg = result.config
    params = cfg.nominal_patient()
    t = result.tally
    lines = [f"# Clinical validation: {params.name} ({params.model.name} on "
             f"{params.pump.name}, nominal {params.pump.nominal_speed_rpm:g} rpm)", "",
             f"Scored checks in range: **{t['in_range']} of {t['scored']}** "
             f"({t['unscored']} printed for information only; targets "
             f"{t['target_in_range']}/{t['target_scored']}, out-of-sample checks "
             f"{t['check_in_range']}/{t['check_scored']}, unassigned "
             f"{t['unassigned_in_range']}/{t['unassigned_scored']}).", "",
             "| check | model | reference (range) | published | in range | scored | role | source |",
             "|---|---|---|---|---|---|---|---|"]
    for c in result.checks:
        value = "NaN" if not math.isfinite(c.value) else f"{c.value:.3g}"
        lines.append(f"| {c.label} | {value} {c.unit} | {c.range} | {c.published} | "
                     f"{'yes' if c.in_range else '**no**'} | {'yes' if c.scored else 'no'} | "
                     f"{c.role} | {c.source} ({c.verified}) |")
    out = [c for c in result.checks if not c.in_range]
    if out:
        lines += ["", "## Out of range, with causes", ""]
        lines += [f"- **{c.label}** ({c.name}{'' if c.scored else ', not scored'}): {c.cause}"
                  for c in out]
    if result.cohort_summary is not None:
        rs = result.right_side
        lines += ["", f"## Cohort ({cfg.cohort} patients per scenario x "
                      f"{len(cfg.scenarios)} scenarios, accepted at the controller start; "
                      f"conditions: {cfg.cohort_conditions})", "",
                  f"Right-side criteria: RAP < PA diastolic in "
                  f"{_pct(rs.get('sup_rap_below_pad'))}, PA systolic in range in "
                  f"{_pct(rs.get('sup_pa_systolic'))}, both in "
                  f"{_pct(rs.get('every_right_side_criterion'))} of "
                  f"{rs.get('patients_measured')} patients (PA systolic judged against "
                  f"the sup_pa_systolic check's range). The inclusion rule's right-side "
                  f"criteria ({rs.get('rule_right_side')}): RAP < PA diastolic in "
                  f"{_pct(rs.get('rule_rap_below_pad'))}, PA systolic in the rule's range in "
                  f"{_pct(rs.get('rule_pa_systolic'))}, both in "
                  f"{_pct(rs.get('rule_every_right_side_criterion'))}; largest RAP - PA "
                  f"diastolic {rs.get('max_rap_minus_pad_mmHg', float('nan')):.2f} mmHg.", "",
                  *[f"- not measured: {x}" for x in rs.get("not_measured", [])],
                  *([""] if rs.get("not_measured") else []),
                  "| check | median | IQR | in range | n |", "|---|---|---|---|---|"]
        for r in result.cohort_summary.itertuples():
            lines.append(f"| {r.label} | {r.median:.3g} {r.unit} | {r.q1:.3g} to {r.q3:.3g} | "
                         f"{_pct(r.fraction_in_range)} | {r.n} |")
    return "\n".join(lines) + "\n"


def _pct(x) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:.0f} %"


def write_validation(result: Validation, root: Path) -> dict:
    """The data files of a validation folder (the figures and page: the report layer)."""
    root = Path(root)
    frame = checks_frame(result.checks)
    paths = {"checks": write_csv(frame, root / "checks.csv", index=False),
             "checks_parquet": write_parquet(frame, root / "checks.parquet"),
             "measurements": write_text(root / "measurements.json",
                                        json.dumps(_jsonable(result.measurements), indent=2)),
             "markdown": write_text(root / "validation.md", markdown(result))}
    if result.cohort_long is not None:
        paths["cohort_checks"] = write_parquet(result.cohort_long, root / "cohort_checks.parquet")
        paths["cohort_summary"] = write_csv(result.cohort_summary, root / "cohort_summary.csv",
                                            index=False)
        paths["right_side"] = write_text(root / "cohort_right_side.json",
                                         json.dumps(_jsonable(result.right_side), indent=2))
    return paths


def run_validate(config: ValidateConfig, out, resume: bool = False, figures=None,
                 stream=None) -> Validation:
    """Validate into folder ``out`` (locked while it runs; ``figures(result, root)``, if
    given, writes the figures and page and returns their paths)."""
    stream = stream or sys.stderr
    folder = ValidateFolder.open(out, config, resume,
                                 log=lambda msg: print(f"vadlab: {msg}", file=stream, flush=True))
    try:
        result = validate(config)
        result.paths = write_validation(result, folder.root)
        if figures is not None:
            result.paths.update(figures(result, folder.root))
        return result
    finally:
        folder.close()


# ---------------------------------------------------------------------------- Table V

def _paper_results() -> dict:
    return read_toml(Path(str(resources.files("vadlab") / "data" / "paper_results.toml")),
                     "paper results")


def table_v_beside_paper(results: pd.DataFrame, a: str = "mfac", b: str = "pid") -> pd.DataFrame:
    """A study's Table V beside the paper's: one row per scenario (and ``all``).

    ``results``: the study's rows (``scenario``, ``patient``, ``controller``, ``sae_mmHg``,
    ``status``), run with the paper's printed gains for the comparison to mean anything.
    Columns: ``n``, ``{a|b}_sae_mean|std`` (ours) and ``paper_{a|b}_sae_mean|std``, the
    ratios ``{a|b}_ratio`` (ours / paper), ``p_value`` and ``paper_p_value``, ``better`` and
    ``paper_better``, ``verdict_agrees``.
    """
    paper = _paper_results()
    ours = wilcoxon_table(results, a, b)
    rows = []
    for r in ours.itertuples():
        s = r.scenario
        block = paper.get("sae_overall", {}) if s == "all" else paper.get("sae", {}).get(s, {})
        row = {"scenario": s, "n": r.n}
        for c in (a, b):
            row[f"{c}_sae_mean"] = getattr(r, f"{c}_sae_mean")
            row[f"{c}_sae_std"] = getattr(r, f"{c}_sae_std")
            pm = block.get(c, {}).get("mean", np.nan) if isinstance(block, dict) else np.nan
            row[f"paper_{c}_sae_mean"] = pm
            row[f"paper_{c}_sae_std"] = (block.get(c, {}).get("std", np.nan)
                                         if isinstance(block, dict) else np.nan)
            row[f"{c}_ratio"] = row[f"{c}_sae_mean"] / pm if pm and pm == pm else np.nan
        row["p_value"] = r.p_value
        row["paper_p_value"] = paper.get("wilcoxon", {}).get("p_value", {}).get(s, np.nan)
        row["better"] = r.better
        pb = paper.get("wilcoxon", {}).get("better", {}).get(s)
        row["paper_better"] = pb if pb is not None else ""
        row["verdict_agrees"] = (pb is not None and str(pb) == str(r.better))
        rows.append(row)
    return pd.DataFrame(rows)


def run_table_v(preset: str, out, patients: int = 100, workers: int | None = None,
                pump: str | None = None, seed: int = 1, resume: bool = False) -> pd.DataFrame:
    """Run the paper's reading of the study (``vadlab study --paper``: printed PID gains and
    MFAC values, the paper's protocol) on ``preset`` into ``out`` and return
    :func:`table_v_beside_paper` of it (also written as ``out/table_v_beside_paper.csv``)."""
    config = StudyConfig(patients=patients, preset=preset, pump=pump, seed=seed)
    config = _paper.apply(config, "study", {"patients", "preset", "pump", "seed"})
    run = run_study(config, out, workers=workers, resume=resume)
    table = table_v_beside_paper(run.results)
    write_csv(table, Path(out) / "table_v_beside_paper.csv", index=False)
    return table


__all__ = ["COHORT_CONDITIONS", "RIGHT_SIDE", "ValidateConfig", "ValidateFolder", "Validation",
           "as_json", "checks_frame", "cohort_measurements", "cohort_tables", "markdown",
           "run_table_v", "run_validate", "table_v_beside_paper", "trunk_result", "validate",
           "write_validation"]

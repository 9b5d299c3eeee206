"""Calibrate the nominal LVAD patient to published clinical haemodynamics (issue 20).

``vadlab calibrate --method clinical`` fits the parameters named in
``data/clinical/calibration.toml`` (its ``[parameters]``, with bounds) so that the patient,
measured as :mod:`vadlab.experiments.clinical` measures it (before implant, on support at
the pump's nominal speed, in a speed ramp over the pump's range), falls inside the cited
clinical ranges of the references named in its ``[targets]``, without breaking the
physiology of its ``[constraints]`` (a right heart that keeps RAP below PA diastolic
pressure and does positive work, PAPi above the RV-failure threshold, the EF and volume of
a failing, dilated LV, no suction at the nominal speed).  Every other scored reference of
``data/clinical/references.toml`` is a held-out check: the fit never sees it (the exercise,
tilt, implant-change and suction references among them).

Objective (minimised by Nelder-Mead on the log parameters within their bounds)::

    J = sum_targets w_i z_i^2 + c * sum_constraints e_k^2

with ``z_i = (value - centre) / half-width`` of a two-sided range and the excess over the
bound (in the reference's SD, or 1) of a one-sided one; ``e_k`` the violation of constraint
``k`` in its scale (0 when it holds); ``c`` = ``constraint_weight``.  A candidate whose run
fails (a state out of range) scores ``FAILED``.  No random draw: reruns are identical.
"""

from __future__ import annotations

import datetime as _dt
import math
import re
import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from vadlab.errors import InputError
from vadlab.experiments import clinical
from vadlab.io import read_toml, write_text
from vadlab.model.parameters import ParameterSet
from vadlab.workflows.calibrate import _simplex

#: Score of a candidate whose measurement failed.
FAILED = 1e6


def spec_path() -> Path:
    return Path(str(resources.files("vadlab").joinpath("data", "clinical", "calibration.toml")))


@dataclass(frozen=True)
class ClinicalSpec:
    """``data/clinical/calibration.toml``: what is fitted, to what, under which constraints."""

    base_preset: str
    parameters: dict            # name -> (low, high)
    targets: dict               # reference name -> weight
    reference_constraints: dict  # reference name -> scale
    constraints: dict           # name -> (measure, low, high, scale)
    conditions: tuple
    constraint_weight: float
    max_evaluations: int
    why: dict = field(default_factory=dict)
    informed: tuple = ()        # references that informed a hand-chosen value

    @classmethod
    def load(cls, path=None) -> "ClinicalSpec":
        path = spec_path() if path is None else Path(path)
        doc = read_toml(path, "clinical calibration")
        refs = clinical.load_references()
        params = {k: (float(v["low"]), float(v["high"])) for k, v in doc["parameters"].items()}
        for k, (lo, hi) in params.items():
            if not 0 < lo < hi:
                raise InputError(f"{path}: parameters.{k}: needs 0 < low < high")
        targets = {k: float(v) for k, v in doc["targets"].items()}
        cons = dict(doc.get("constraints", {}))
        ref_cons = {k: float(v) for k, v in cons.pop("references", {}).items()}
        informed = tuple(doc.get("informed", ()))
        for name in list(targets) + list(ref_cons) + list(informed):
            if name not in refs:
                raise InputError(f"{path}: {name}: not a reference of references.toml")
            if not refs[name].scored:
                raise InputError(f"{path}: {name}: an unscored reference cannot be a target")
        other = {k: (str(v[0]), float(v[1]), float(v[2]), float(v[3])) for k, v in cons.items()}
        return cls(base_preset=doc["base_preset"], parameters=params, targets=targets,
                   reference_constraints=ref_cons, constraints=other,
                   conditions=tuple(doc["conditions"]),
                   constraint_weight=float(doc["constraint_weight"]),
                   max_evaluations=int(doc["max_evaluations"]),
                   why={k: v.get("why", "") for k, v in doc["parameters"].items()},
                   informed=informed)

    def roles(self) -> dict:
        """Every reference's role: ``target`` if the fit saw it (a target, a constraint, or
        a reference a hand-chosen value was chosen by), ``check`` otherwise (held out)."""
        out = {}
        for name in clinical.load_references():
            seen = (name in self.targets or name in self.reference_constraints
                    or name in self.informed)
            out[name] = "target" if seen else "check"
        return out


def _measure_value(m: dict, measure: str) -> float:
    cond, index = measure.split(".", 1)
    if cond == "ramp" and index == "settings_without_suction":
        return float(len(m["ramp"]["speeds_rpm"]))
    return float(m[cond][index])


def _excess(value, low, high, scale) -> float:
    """How far ``value`` lies outside ``[low, high]``, in ``scale`` units (NaN: 10)."""
    if not math.isfinite(value):
        return 10.0
    if value < low:
        return (low - value) / scale
    if value > high:
        return (value - high) / scale
    return 0.0


def terms(m: dict, spec: ClinicalSpec) -> dict:
    """Each target's and constraint's contribution to J (``{name: term}``)."""
    refs = clinical.load_references()
    out = {}
    for name, w in spec.targets.items():
        ref = refs[name]
        v = _measure_value(m, ref.measure)
        if math.isfinite(ref.low) and math.isfinite(ref.high):
            z = (v - 0.5 * (ref.low + ref.high)) / (0.5 * (ref.high - ref.low)) \
                if math.isfinite(v) else 10.0
        else:
            z = _excess(v, ref.low, ref.high, ref.sd if ref.sd else 1.0)
        out[name] = w * z * z
    for name, scale in spec.reference_constraints.items():
        ref = refs[name]
        e = _excess(_measure_value(m, ref.measure), ref.low, ref.high, scale)
        out[name] = spec.constraint_weight * e * e
    for name, (measure, lo, hi, scale) in spec.constraints.items():
        e = _excess(_measure_value(m, measure), lo, hi, scale)
        out[name] = spec.constraint_weight * e * e
    return out


@dataclass
class ClinicalCalibration:
    values: dict
    objective: float
    terms: dict
    evaluations: int
    message: str
    wall_s: float
    spec: ClinicalSpec


def objective_of(values: dict, spec: ClinicalSpec, base: ParameterSet,
                 settings: clinical.ClinicalSettings) -> tuple[float, dict]:
    patient = base.replace(**values)
    try:
        m = clinical.measure_patient(patient, settings, conditions=spec.conditions)
        t = terms(m, spec)
    except Exception as exc:        # a candidate that does not settle fails
        return FAILED, {"error": str(exc)}
    return float(sum(t.values())), t


def calibrate_clinical(spec: ClinicalSpec | None = None, max_evaluations: int | None = None,
                       progress=None, settings=clinical.ClinicalSettings()
                       ) -> ClinicalCalibration:
    """Fit ``spec.parameters`` (module docstring); ``progress(i, values, J)`` after each
    evaluation."""
    t0 = time.perf_counter()
    spec = ClinicalSpec.load() if spec is None else spec
    base = ParameterSet.preset(spec.base_preset)
    names = list(spec.parameters)
    lo = np.log([spec.parameters[n][0] for n in names])
    hi = np.log([spec.parameters[n][1] for n in names])
    x0 = np.clip(np.log([base[n] for n in names]), lo, hi)
    best = {"j": math.inf}
    count = [0]

    def f(z):
        z = np.clip(z, lo, hi)
        values = {n: float(np.exp(v)) for n, v in zip(names, z)}
        j, t = objective_of(values, spec, base, settings)
        count[0] += 1
        if j < best["j"]:
            best.update(j=j, values=values, terms=t)
        if progress:
            progress(count[0], values, j)
        return j

    opt = minimize(f, x0, method="Nelder-Mead", bounds=list(zip(lo, hi)),
                   options={"maxfev": max_evaluations or spec.max_evaluations,
                            "xatol": 0.002, "fatol": 1e-3,
                            "initial_simplex": _simplex(x0, lo, hi)})
    return ClinicalCalibration(values=best["values"], objective=best["j"], terms=best["terms"],
                               evaluations=count[0], message=str(opt.message),
                               wall_s=time.perf_counter() - t0, spec=spec)


def write_clinical_preset(result: ClinicalCalibration, path, command: str = "",
                          template=None) -> Path:
    """Write the fitted values into a preset file at ``path``, in one atomic write: the text
    of ``template`` (default: ``path`` itself, fitted in place) with its other entries and
    comments kept and each fitted entry's value and source line replaced."""
    path = Path(path)
    text = Path(template if template is not None else path).read_text(encoding="utf-8")
    today = _dt.date.today().isoformat()
    for n, v in result.values.items():
        unit = ParameterSet.preset(result.spec.base_preset).unit(n)
        line = (f'{n} = {{ value = {v:.6g}, unit = "{unit}", source = "FIT: vadlab calibrate '
                f'--method clinical on {today}: {result.spec.why.get(n, "")} '
                f'(data/clinical/calibration.toml, docs/model.md)" }}')
        pat = re.compile(rf"^{re.escape(n)}\s*=\s*\{{.*\}}\s*$", re.M)
        if pat.search(text):
            text = pat.sub(line.replace("\\", "\\\\"), text)
        else:
            text = text.replace("[parameters]\n", "[parameters]\n" + line + "\n", 1)
    marker = "# calibration record"
    record = (f"{marker}: objective {result.objective:.4g} after {result.evaluations} "
              f"evaluations ({result.message}); {command}\n")
    text = re.sub(rf"^{marker}.*\n", "", text, flags=re.M)
    text = text.replace("[parameters]\n", record + "[parameters]\n", 1)
    write_text(path, text)
    return path


__all__ = ["ClinicalCalibration", "ClinicalSpec", "FAILED", "calibrate_clinical",
           "objective_of", "spec_path", "terms", "write_clinical_preset"]

"""Controller tuning: the same procedure for the PID and for MFAC (issue #9, paper II.E).

"PID gains with an anti-windup mechanism were tuned using a quasi-Newtonian optimization
algorithm to minimize (9)."  The paper tuned only its PID and chose MFAC's values
"empirically"; a fair comparison tunes both the same way, on the same training patients:

* **training patients**: ``patients`` per scenario of the study's cohort (same preset, cohort
  rule and protocol as the study) drawn from their own seed (1001), disjoint from the
  evaluation cohort (seed 1).  Each patient's run up to the controller start is simulated
  once and forked for every evaluation;
* **objective**: the summed SAE (eq. (9)) of the training runs plus ``speed_weight`` times
  the total variation of the speed (sum of |delta speed| over the control period, rpm), so
  that no setting wins by chattering the pump (1 mmHg of SAE per rpm of speed change by
  default: the tuned gains of a pure-SAE search swung the pump 6 000+ rpm in 200 s);
* **search**: Nelder-Mead on the base-10 logarithms of the settings within bounds, from the
  paper's values.  The quasi-Newton search the paper names (L-BFGS-B on finite differences)
  stops early ("ABNORMAL") on this objective, which is piecewise constant between beat
  detections; a derivative-free search treats both controllers alike and does converge;
* **bounds no optimum sits on**: when the best point lies within ``bound_margin`` (log10) of
  a bound, that bound is moved one decade out and the search restarts from the best point
  (at most ``max_extensions`` times); the result says whether a bound was still active.

The paper's printed values stay the ``paper`` variant of each controller (``pid-paper`` and
``mfac``); the tuned ones are written as the ``pid`` / ``mfac-tuned`` entries of the
controllers table with the command that made them.  How each is tuned (the settings, their
bounds, where the search starts) is the ``tuning`` table of the entry it writes.
"""

from __future__ import annotations

import datetime as _dt
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import tomli_w
from scipy.optimize import minimize

from vadlab.blocks.signals import Ch
from vadlab.cohort.patients import PatientParameterSets
from vadlab.control.presets import renamed
from vadlab.control.registry import BUILT_IN, create, preset_entry, settings_of
from vadlab.errors import InputError, SimulationError
from vadlab.experiments.cohort import cohort_patient
from vadlab.experiments.noise import sensor_noise
from vadlab.experiments.sizing import check_run_memory
from vadlab.experiments.trial import finish, score
from vadlab.io import check_out_file, read_toml, write_text
from vadlab.scenarios.scenario import resolve_scenarios
from vadlab.workflows.study.config import StudyConfig


def _tunable() -> dict:
    """Each tuning of the controllers table (entries with a ``tuning`` table), by the name
    of its command (``tune-pid`` -> ``pid``): the settings searched (in log10), their bounds,
    the values it starts from (``start``'s: the paper's), the controller it runs while
    searching (``start``, with the searched settings replaced), the entry it writes and the
    settings it keeps (``start``'s others)."""
    out = {}
    for name in BUILT_IN:
        entry = preset_entry(name)
        t = entry.get("tuning")
        if t is None:
            continue
        start = settings_of(t["start"])
        out[t["command"].removeprefix("tune-")] = {
            "settings": tuple(t["settings"]),
            "log_bounds": tuple(tuple(float(x) for x in b) for b in t["log10_bounds"]),
            "paper": {k: start[k] for k in t["settings"]},
            "registry": t["start"], "preset": name, "command": t["command"],
            "fixed": {"kind": entry["kind"],
                      **{k: v for k, v in start.items() if k not in t["settings"]}},
            "what": t["method"],
        }
    return out


#: The tunings (:func:`_tunable`), read from the controllers table.
TUNABLE = _tunable()
PAPER_GAINS = tuple(TUNABLE["pid"]["paper"].values())
TRAINING_SEED = 1001
#: SAE charged for a run that diverges, per sample of the control period (mmHg)
FAILED_RUN_PENALTY_MMHG = 100.0


def speed_variation(run) -> float:
    """Total variation of the speed over the control period (rpm)."""
    k0 = int(round(run.protocol.controller_start_s * run.settings.fs))
    speed = run.rec[k0:run.samples_done, Ch.SPEED]
    return float(np.abs(np.diff(speed)).sum())


class TrainingSet:
    """Training patients of the study's cohort, each run up to the controller start once."""

    def __init__(self, patients: int, scenarios: list[str], seed: int = TRAINING_SEED,
                 config: StudyConfig | None = None):
        config = config or StudyConfig()
        self.config = config
        self.protocol = config.protocol
        base = config.nominal_patient()
        sets = PatientParameterSets.for_model(base.model) \
            if config.patient_parameters == "paper" \
            else PatientParameterSets.from_toml(config.patient_parameters)
        n = int(round(self.protocol.duration_s * 200.0))
        self.runs = []
        for scenario in scenarios:
            for i in range(patients):
                noise = sensor_noise(n, config.noise_variance, seed, scenario, i)
                cp = cohort_patient(base, seed, scenario, i, sets, self.protocol, noise,
                                    config.cohort)
                self.runs.append(cp.trunk)

    def cost(self, controller: str, speed_weight: float, **settings) -> dict:
        """Summed SAE, speed variation and objective of the training set."""
        sae = tv = 0.0
        n_ctl = int(round((self.protocol.duration_s - self.protocol.controller_start_s) * 200))
        for trunk in self.runs:
            ctrl = create(controller, update=self.protocol.update, **settings)
            try:
                run = finish(trunk, ctrl)
                sae += score(run)["sae_mmHg"]
                tv += speed_variation(run)
            except SimulationError:
                sae += FAILED_RUN_PENALTY_MMHG * n_ctl
        return {"sae_mmHg": sae, "speed_variation_rpm": tv,
                "objective": sae + speed_weight * tv}


def tune_controller(controller: str, patients: int = 2, scenario: str = "all",
                    seed: int = TRAINING_SEED, out=None, max_evaluations: int = 80,
                    speed_weight: float = 1.0, config: StudyConfig | None = None,
                    bound_margin: float = 0.05, max_extensions: int = 2, start=None,
                    progress=None) -> dict:
    """Tune ``controller`` (``pid`` or ``mfac``) on training patients (module docstring).

    Returns
    -------
    dict
        Tuned and paper settings with their training SAE, speed variation and objective,
        the final bounds and whether one is still active, evaluations, wall time.
    """
    if controller not in TUNABLE:
        raise InputError(f"controller: cannot tune {controller!r} (choose from "
                         f"{', '.join(TUNABLE)})")
    if max_evaluations < 4:
        raise InputError("max-evaluations: must be >= 4")
    if not speed_weight >= 0:
        raise InputError("speed-weight: must be >= 0")
    spec = TUNABLE[controller]
    names = spec["settings"]
    bounds = [list(b) for b in spec["log_bounds"]]
    if out is not None:
        check_tuning_out(out)                 # before hours of tuning, not after
    scenarios = resolve_scenarios(scenario)
    # the training set keeps every patient's run to the controller start in memory
    check_run_memory((config or StudyConfig()).protocol.duration_s, "duration",
                     runs=patients * len(scenarios) + 1)
    t0 = time.perf_counter()
    training = TrainingSet(patients, scenarios, seed, config)
    evaluations = []

    def objective(z):
        values = dict(zip(names, (float(v) for v in 10.0 ** np.asarray(z))))
        cost = training.cost(spec["registry"], speed_weight, **values)
        evaluations.append((values, cost))
        if progress:
            progress(len(evaluations), values, cost)
        return cost["objective"] / len(training.runs)

    start = start or spec["paper"]
    x = np.log10([max(start[k], 1e-12) for k in names])
    extensions, active = 0, []
    while True:
        lo, hi = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])
        x = np.clip(x, lo, hi)
        res = minimize(objective, x, method="Nelder-Mead", bounds=list(zip(lo, hi)),
                       options={"maxfev": max_evaluations, "xatol": 0.01, "fatol": 1.0,
                                "initial_simplex": _simplex(x, lo, hi)})
        best_values, _ = min(evaluations, key=lambda e: e[1]["objective"])
        x = np.log10([best_values[k] for k in names])
        active = [(i, "low" if x[i] - lo[i] < bound_margin else "high") for i in range(len(x))
                  if x[i] - lo[i] < bound_margin or hi[i] - x[i] < bound_margin]
        if not active or extensions >= max_extensions:
            break
        for i, side in active:
            bounds[i][0 if side == "low" else 1] += -1.0 if side == "low" else 1.0
        extensions += 1
    best_values, best_cost = min(evaluations, key=lambda e: e[1]["objective"])
    paper_cost = training.cost(spec["registry"], speed_weight, **spec["paper"])
    result = {**best_values, "training": best_cost, "paper_values": dict(spec["paper"]),
              "paper_training": paper_cost, "training_runs": len(training.runs),
              "scenarios": scenarios, "patients_per_scenario": patients, "seed": seed,
              "speed_weight": speed_weight, "max_evaluations": max_evaluations,
              "preset": training.config.preset, "cohort": training.config.cohort,
              "pump": training.config.nominal_patient().pump.name,
              "protocol": training.protocol.as_dict(),
              "log10_bounds": {n: list(b) for n, b in zip(names, bounds)},
              "bound_extensions": extensions,
              "bounds_active": [names[i] + ":" + side for i, side in active],
              "evaluations": len(evaluations), "optimizer_message": str(res.message),
              "wall_s": round(time.perf_counter() - t0, 1)}
    if out is not None:
        write_tuned(out, controller, result)
    return result


def _simplex(x0, lo, hi, step: float = 0.3):
    """A first simplex of ``step`` decades inside the bounds."""
    pts = [x0.copy()]
    for i in range(len(x0)):
        p = x0.copy()
        p[i] = p[i] + step if p[i] + step <= hi[i] else p[i] - step
        pts.append(p)
    return np.array(pts)


def tune_pid(**kwargs) -> dict:
    """:func:`tune_controller` for the PID (the paper's procedure)."""
    return tune_controller("pid", **kwargs)


def tune_mfac(**kwargs) -> dict:
    """:func:`tune_controller` for MFAC, compact form (beyond the paper)."""
    return tune_controller("mfac", **kwargs)


def is_tuning_result(path) -> bool:
    """True if ``path`` is a tuning result written by vadlab (one ``[pid]`` or
    ``[mfac-tuned]`` table -- ``[pid_tuned]`` or ``[mfac_tuned]`` from an older vadlab --
    with a ``vadlab tune-...`` provenance)."""
    try:
        doc = read_toml(path, "tuning result")
    except InputError:
        return False
    written = {spec["preset"] for spec in TUNABLE.values()}
    return (isinstance(doc, dict) and len(doc) == 1
            and all((renamed(k) or k) in written for k in doc)
            and isinstance(entry := next(iter(doc.values())), dict)
            and str(entry.get("provenance", "")).startswith("vadlab tune-"))


def check_tuning_out(path) -> Path:
    """Refuse an ``--out`` that tuning could not write or would silently overwrite.

    The file must be named ``*.toml``; if it exists it must be a tuning result written by
    vadlab (:func:`is_tuning_result`: one ``[pid]`` or ``[mfac-tuned]`` table --
    ``[pid_tuned]`` or ``[mfac_tuned]`` from an older vadlab -- with a ``vadlab tune-...``
    provenance); its folder must exist and be writable (:func:`vadlab.io.check_out_file`).
    """
    return check_out_file(path, ".toml", is_tuning_result, "tuning result")


def write_tuned(path, controller: str, result: dict) -> Path:
    """Write a tuning result as a controllers.toml entry under the name of the entry it
    tunes (its kind, provenance and settings; the table keeps the entry's attributes)."""
    spec = TUNABLE[controller]
    path = Path(path)
    scen = result["scenarios"]
    cmd = (f"vadlab {spec['command']} --patients {result['patients_per_scenario']} --scenario "
           f"{'all' if len(scen) == 6 else ','.join(scen)} --seed {result['seed']} "
           f"--speed-weight {result['speed_weight']:g} --max-evaluations "
           f"{result['max_evaluations']} --update {result['protocol']['update']} "
           f"{_preset_option(result)}--out {path.name}")
    tr, pp = result["training"], result["paper_training"]
    entry = {
        "kind": spec["fixed"]["kind"],
        "provenance": (
            f"vadlab {spec['command']} on {_dt.date.today().isoformat()}: Nelder-Mead on "
            f"{spec['what']}, minimising summed SAE (eq. 9) + {result['speed_weight']:g} x "
            f"speed total variation over {result['training_runs']} training runs (seed "
            f"{result['seed']}, {result['patients_per_scenario']} patients x {len(scen)} "
            f"scenarios, preset {result['preset']} on the {result.get('pump', 'preset')} pump, "
            f"{result['cohort']} cohort, pump "
            f"{result['protocol'].get('pump_dynamics')}, {result['protocol'].get('duration_s'):g}"
            f" s runs). Training SAE {tr['sae_mmHg']:.0f} mmHg, speed variation "
            f"{tr['speed_variation_rpm']:.0f} rpm; the paper's values: {pp['sae_mmHg']:.0f} "
            f"mmHg, {pp['speed_variation_rpm']:.0f} rpm. Bounds active: "
            f"{', '.join(result['bounds_active']) or 'none'}. Command: {cmd}"),
        **{k: round(result[k], 6) for k in spec["settings"]},
        **{k: v for k, v in spec["fixed"].items() if k != "kind"},
    }
    return write_text(path, tomli_w.dumps({spec["preset"]: entry}))


def _preset_option(result: dict) -> str:
    """``--preset NAME --pump NAME `` of the command that reproduces ``result`` (each only
    when it is not the default -- the study's preset, that preset's own pump -- so a
    default tuning's command reads as before)."""
    default = StudyConfig()
    out = ""
    if result.get("preset", default.preset) != default.preset:
        out += f"--preset {result['preset']} "
    preset = result.get("preset", default.preset)
    if result.get("pump") not in (None, replace(default, preset=preset).nominal_patient().pump.name):
        out += f"--pump {result['pump']} "
    return out


def tuning_config(**changes) -> StudyConfig:
    """The study configuration tuning follows (the study's defaults, ``changes`` applied)."""
    config = StudyConfig()
    protocol = {k: changes.pop(k) for k in list(changes) if k in ("update", "duration_s")}
    if protocol:
        changes["protocol"] = replace(config.protocol, **protocol)
    return replace(config, **changes) if changes else config


__all__ = ["FAILED_RUN_PENALTY_MMHG", "PAPER_GAINS", "TRAINING_SEED", "TUNABLE", "TrainingSet",
           "check_tuning_out", "speed_variation", "tune_controller", "tune_mfac", "tune_pid",
           "tuning_config", "write_tuned"]

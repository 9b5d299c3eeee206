"""The resolved configuration of a cohort study (written as ``config.toml`` next to results)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import tomli_w

from vadlab._version import __version__
from vadlab.control.kernels import ESTIMATORS, SPEED_UNITS
from vadlab.control.registry import (BUILT_IN, MFAC_CONTROLLERS, aliases, check_name,
                                     tuned_alias)
from vadlab.errors import InputError, show
from vadlab.experiments.cohort import COHORT_RULES
from vadlab.experiments.guard import DEFAULT_CALL_BUDGET_S, check_budget
from vadlab.io import read_toml, write_text
from vadlab.model.parameters import (DEFAULT_PRESET, ParameterSet, canonical_preset,
                                     nominal_patient)
from vadlab.preload import PRELOAD_SOURCES
from vadlab.pumps import PUMPS
from vadlab.scenarios.protocol import Protocol
from vadlab.scenarios.scenario import resolve_scenarios
from vadlab.sensing.faults import FAULT_KINDS

#: ``pid_gains`` -> the controller that runs as the study's ``pid`` (the table's ``pid_gains``
#: attributes; ``paper-ideal``: the paper's printed gains read as Simulink's ideal PID form
#: P(1 + I/s + Ds))
PID_GAIN_SETS = aliases("pid_gains")
#: ``mfac_values`` -> the controller that runs as the study's ``mfac`` (``mfac_values``)
MFAC_VALUE_SETS = aliases("mfac_values")
#: The controllers ``mfac_update`` applies to (the MFAC forms of the table)
MFAC_KINDS = MFAC_CONTROLLERS
#: ``mfac_speed_unit`` values (:data:`vadlab.control.kernels.SPEED_UNITS`)
MFAC_SPEED_UNITS = tuple(SPEED_UNITS)
#: ``mfac_estimator`` values (:data:`vadlab.control.kernels.ESTIMATORS`)
MFAC_ESTIMATORS = tuple(ESTIMATORS)


def mfac_settings(config: "StudyConfig") -> dict:
    """The settings ``config`` gives its MFAC-family controllers beyond their table entry
    (``inner_updates``, ``speed_unit``, ``estimator``; only those that differ from the
    controller's own defaults, so a default study builds the controllers as before)."""
    _, inner = parse_mfac_update(config.mfac_update)
    out = {}
    if inner > 1:
        out["inner_updates"] = inner
    if config.mfac_speed_unit != "rpm":
        out["speed_unit"] = config.mfac_speed_unit
    if config.mfac_estimator != "every-update":
        out["estimator"] = config.mfac_estimator
    return out


def parse_mfac_update(text: str) -> tuple[str, int]:
    """``(update, inner_updates)`` of an ``mfac_update`` value (see :class:`StudyConfig`)."""
    if text in ("per-sample", "per-beat"):
        return text, 1
    if isinstance(text, str) and text.startswith("inner:"):
        try:
            n = int(text.split(":", 1)[1])
        except ValueError:
            n = 0
        if n >= 2:
            return "per-sample", n
    raise InputError(f"mfac-update: must be per-sample, per-beat or inner:N with N >= 2, "
                     f"got {show(text)}")


@dataclass(frozen=True)
class StudyConfig:
    """Everything that determines a study's numbers (execution settings excluded).

    Attributes
    ----------
    patients : int
        Virtual patients per scenario (paper: 100).
    scenarios : tuple of str
        Scenario names (paper: the six of Table II).
    controllers : tuple of str
        Controllers compared on every patient (paper: mfac, pid).
    pid_gains : str
        ``tuned`` (the default: the gains ``vadlab tune-pid`` found on the study's preset,
        ``clinical`` or ``table-v-fit``; a preset with no tuning of its own runs
        ``table-v-fit``'s), ``clinical`` or ``table-v-fit``'s by name (``clinical``,
        ``tuned`` with ``--preset table-v-fit``), ``paper`` (kp 133.09, ki 17.17, kd 10.21
        as printed, read as the parallel form) or ``paper-ideal`` (the printed P, I, D read
        as Simulink's ideal form P(1 + I/s + Ds)).
    mfac_values : str
        ``paper`` (the paper's "empirically chosen" values, the default), ``tuned`` (found
        by ``vadlab tune-mfac`` on the study's preset with the same procedure as the PID's,
        chosen like ``pid_gains``) or ``clinical``.
    noise_variance : float
        Sensor noise variance (mmHg^2).  0 by default: the paper's SAE values (e.g. 2946
        mmHg over the 30 000 samples of a 250 s run, MFAC, postural) imply a mean error of
        0.1 mmHg, which noisy detections (0.4 mmHg error at variance 1, Table IV) could not
        give.
    seed : int
        Root seed of patients and noise.
    preset : str
        Nominal parameter set the patients vary around (it names its circulation model and
        its pump).
    pump : str or None
        Run the cohort on this pump (its default parameters) instead of the preset's own
        (``--pump``); the protocol's speeds that it leaves open are the pump's.
    preload : str or None
        The preload source every controller reads its LVEDP from (``--preload``): None
        (``lvp-detector``, the implanted LV-pressure sensor and the paper's detector) or a
        sensorless estimator from the pump's own signals (``flow-mlp``, ``pump-kalman``).
    patient_parameters : str
        ``paper`` (Table III) or the path of a TOML file from ``vadlab sensitivity``.
    protocol : Protocol
        Timing and set-point rule (paper section II.E).
    chunk_patients : int
        Patients per unit of work (resume granularity; does not change results).  Their
        runs share the vector lanes (8 plants at a time), so multiples of 4 use them fully.
    cohort : str
        ``accepted`` (a patient enters only if physiological at the controller start,
        rejected draws are redrawn deterministically) or ``literal`` (every +/-20 % draw,
        out-of-range set points clipped).
    mfac_update : str
        When MFAC-family controllers update: ``per-sample`` (200 Hz, LVEDP held between
        beats), ``per-beat`` (on each detection) or ``inner:N`` (N updates per sample, as a
        Simulink base rate N times faster would give).
    mfac_speed_unit : str
        The speed unit MFAC-family controllers work in: ``rpm`` (default) or ``rad/s``
        (the paper does not say; λ, μ and ε are not unit-free, so the unit changes the
        controller: :class:`vadlab.control.MFAC`'s ``speed_unit``).
    mfac_estimator : str
        When MFAC's estimator (7)-(8) runs: ``every-update`` (default), ``at-detection``
        (only at an update with a new LVEDP detection, φ̂ held in between, Δu the change
        since the previous estimation) or ``at-detection-last-increment`` (the same, Δu the
        last applied increment); the compact form only.
    sensor_faults : tuple of str
        Sensor fault kinds applied in every run (:data:`vadlab.sensing.faults.FAULT_KINDS`).
    supervisor : bool
        The safety supervisor between detector and controller.
    reference : str or None
        Controller every other one is compared with (Wilcoxon); default ``pid`` when it is
        in the study, else the last controller.
    custom_controllers : dict
        Label -> provenance (class and a hash of the pickled object) of controllers given
        as Python objects (``vadlab.Study(controllers=[obj])``) rather than by name.
    controller_budget_s : float
        Time budget of one ``reset`` or ``update`` call of a user controller (Python
        object, plug-in, import path), s; a call that takes longer is stopped and its run
        fails, naming the controller (:mod:`vadlab.experiments.guard`; default
        :data:`~vadlab.experiments.guard.DEFAULT_CALL_BUDGET_S`, ``--controller-budget``).
        vadlab's own controllers are compiled and not timed.
    """

    patients: int = 20
    scenarios: tuple = ("rpa-increase", "rpa-decrease", "rsa-increase", "rsa-decrease",
                        "rest-exercise", "postural")
    controllers: tuple = ("mfac", "pid")
    pid_gains: str = "tuned"
    mfac_values: str = "paper"
    noise_variance: float = 0.0
    seed: int = 1
    preset: str = DEFAULT_PRESET
    pump: str | None = None
    preload: str | None = None
    patient_parameters: str = "paper"
    protocol: Protocol = field(default_factory=Protocol)
    chunk_patients: int = 8
    cohort: str = "accepted"
    mfac_update: str = "per-sample"
    mfac_speed_unit: str = "rpm"
    mfac_estimator: str = "every-update"
    sensor_faults: tuple = ()
    supervisor: bool = False
    reference: str | None = None
    custom_controllers: dict = field(default_factory=dict)
    controller_budget_s: float = DEFAULT_CALL_BUDGET_S

    def __post_init__(self):
        _check_int("patients", self.patients, 1)
        _check_int("chunk_patients", self.chunk_patients, 1)
        for name in ("scenarios", "controllers", "sensor_faults"):
            value = getattr(self, name)
            if isinstance(value, str):     # "a,b" as on the command line, not one name
                value = (resolve_scenarios(value) if name == "scenarios"
                         else [v.strip() for v in value.split(",") if v.strip()])
            if isinstance(value, list):    # lists are welcome from Python
                value = tuple(value)
            object.__setattr__(self, name, value)
            _check_names(name, value)
        for name in ("pid_gains", "preset", "patient_parameters", "cohort", "mfac_update",
                     "mfac_speed_unit", "mfac_estimator"):
            if not isinstance(getattr(self, name), str):
                raise InputError(f"{name}: must be a string, got {show(getattr(self, name))}")
        if self.pump is not None:
            PUMPS.get(self.pump)                  # an unknown pump is one line naming it
        if self.preload is not None:
            PRELOAD_SOURCES.get(self.preload)     # ... and an unknown preload source
        if not isinstance(self.protocol, Protocol):
            raise InputError(f"protocol: must be a table of protocol fields, got {show(self.protocol)}")
        if not isinstance(self.custom_controllers, dict):
            raise InputError(f"custom_controllers: must be a table, got {show(self.custom_controllers)}")
        if not self.controllers:
            raise InputError("controllers: empty list")
        for c in self.controllers:
            if not c:
                raise InputError(f"controllers: expected names, got {show(c)}")
            if c not in BUILT_IN and c not in self.custom_controllers:
                check_name(c)
        if len(set(self.controllers)) != len(self.controllers):
            raise InputError("controllers: listed twice")
        if self.reference is not None and self.reference not in self.controllers:
            raise InputError(f"reference: {self.reference!r} is not one of the controllers "
                             f"({', '.join(self.controllers)})")
        if self.cohort not in COHORT_RULES:
            raise InputError(f"cohort: must be one of {', '.join(COHORT_RULES)}, "
                             f"got {show(self.cohort)}")
        parse_mfac_update(self.mfac_update)
        if self.mfac_speed_unit not in MFAC_SPEED_UNITS:
            raise InputError(f"mfac-speed-unit: must be one of {', '.join(MFAC_SPEED_UNITS)}, "
                             f"got {show(self.mfac_speed_unit)}")
        if self.mfac_estimator not in MFAC_ESTIMATORS:
            raise InputError(f"mfac-estimator: must be one of {', '.join(MFAC_ESTIMATORS)}, "
                             f"got {show(self.mfac_estimator)}")
        for f in self.sensor_faults:
            if f not in FAULT_KINDS:
                raise InputError(f"sensor-fault: unknown fault {f!r} (choose from "
                                 f"{', '.join(FAULT_KINDS) or 'none available'})")
        if not isinstance(self.supervisor, bool):
            raise InputError(f"supervisor: must be true or false, got {show(self.supervisor)}")
        if self.pid_gains not in PID_GAIN_SETS:
            raise InputError(f"pid-gains: must be one of {', '.join(PID_GAIN_SETS)}, got "
                             f"{self.pid_gains!r}")
        if self.mfac_values not in MFAC_VALUE_SETS:
            raise InputError(f"mfac-values: must be one of {', '.join(MFAC_VALUE_SETS)}, got "
                             f"{show(self.mfac_values)}")
        if not (isinstance(self.noise_variance, (int, float)) and not isinstance(self.noise_variance, bool)
                and math.isfinite(self.noise_variance) and 0 <= self.noise_variance <= 100):
            raise InputError(f"noise-variance: must be in [0, 100] mmHg^2, got {show(self.noise_variance)}")
        _check_int("seed", self.seed, 0)
        object.__setattr__(self, "controller_budget_s",
                           check_budget(self.controller_budget_s, "controller-budget"))
        resolve_scenarios(list(self.scenarios))
        p = self.protocol
        if p.scenario_onset_s >= p.duration_s:
            raise InputError(f"protocol.scenario_onset_s: the scenario would start at "
                             f"{p.scenario_onset_s:g} s, at or after the end of the run "
                             f"({p.duration_s:g} s), so no run would see it")

    def nominal_patient(self) -> ParameterSet:
        """The patient the cohort varies around: :attr:`preset` on :attr:`pump` (None: the
        preset's own)."""
        return nominal_patient(self.preset, self.pump)

    def controller_preset(self, controller: str) -> str:
        """Controller name to run for ``controller`` (``pid`` follows ``pid_gains``,
        ``mfac`` ``mfac_values``; ``tuned`` picks the entry tuned on :attr:`preset`)."""
        preset = canonical_preset(self.preset)
        if controller == "pid":
            return tuned_alias("pid_gains", self.pid_gains, preset)
        if controller == "mfac":
            return tuned_alias("mfac_values", self.mfac_values, preset)
        return controller

    @property
    def reference_controller(self) -> str:
        """The controller the others are compared with."""
        if self.reference is not None:
            return self.reference
        return "pid" if "pid" in self.controllers else self.controllers[-1]

    def as_dict(self) -> dict:
        """Plain nested dict (TOML-ready: None values dropped)."""
        d = asdict(self)
        d["scenarios"] = list(self.scenarios)
        d["controllers"] = list(self.controllers)
        d["sensor_faults"] = list(self.sensor_faults)
        d = {k: v for k, v in d.items() if v is not None}
        d["protocol"] = self.protocol.as_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "StudyConfig":
        """Inverse of :meth:`as_dict` (unknown keys and wrong types rejected by name)."""
        if not isinstance(d, dict):
            raise InputError(f"config: expected a table of study fields, got {show(d)}")
        d = dict(d)
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise InputError(f"config: unknown key(s) {', '.join(sorted(unknown))}")
        if "protocol" in d:
            if not isinstance(d["protocol"], dict):
                raise InputError(f"protocol: must be a table of protocol fields, "
                                 f"got {show(d['protocol'])}")
            d["protocol"] = Protocol.from_dict(d["protocol"])
        for key in ("scenarios", "controllers", "sensor_faults"):
            if key in d:
                if not isinstance(d[key], (list, tuple)):
                    raise InputError(f"{key}: must be a list of names, got {show(d[key])}")
                d[key] = tuple(d[key])
        return cls(**d)

    def with_changes(self, **changes) -> "StudyConfig":
        """A copy with some fields changed."""
        return replace(self, **changes)


def write_config(path: Path, config: StudyConfig, extra: dict | None = None) -> None:
    """Write the resolved configuration as TOML (with vadlab's version), atomically."""
    doc = {"vadlab_version": __version__, "study": config.as_dict()}
    if extra:
        doc.update(extra)
    write_text(path, tomli_w.dumps(doc))


def read_config(path: Path) -> StudyConfig:
    """Read a ``config.toml`` written by :func:`write_config` (every problem one line naming
    the file and the field)."""
    doc = read_toml(path, "study configuration")
    if not isinstance(doc.get("study"), dict):
        raise InputError(f"{path}: no [study] table")
    try:
        return StudyConfig.from_dict(doc["study"])
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    except TypeError as exc:        # a value of a type no check anticipated
        raise InputError(f"{path}: {exc}") from None


def _check_int(field: str, value, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        what = {0: "a non-negative integer", 1: "a positive integer"}.get(
            minimum, f"an integer >= {minimum}")
        raise InputError(f"{field}: must be {what}, got {show(value)}")


def _check_names(field: str, value) -> None:
    if not isinstance(value, tuple) or not all(isinstance(v, str) for v in value):
        raise InputError(f"{field}: must be a list of names, got {show(value)}")

"""The user's API, flat: ``import vadlab as vl``.

::

    import vadlab as vl
    p = vl.Patient.from_cohort("rest-exercise", 3, seed=1)      # or vl.Patient.preset("paper")
    res = vl.simulate(p, "rest-exercise", controller=vl.MFAC())
    res.to_pandas(); res.metrics(); res.plot()

    study = vl.Study(patients=20, controllers=["mfac", "pid", MyController()]).run("out")
    study.results          # one row per scenario x patient x controller (DataFrame)
    study.wilcoxon()       # every controller against the reference, per scenario
    study.report()         # out/report.html

A controller is anything with ``rate``, ``reset(context)`` and ``update(observation)``
(:mod:`vadlab.control.protocol`); :class:`MFAC`, :class:`PID` and :class:`ConstantSpeed`
here are the built-ins with the LVAD's units, limits and the paper's values.
"""

from __future__ import annotations

import hashlib
import inspect
import math
import pickle
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from vadlab.circulation import MODELS
from vadlab.cohort.patients import PatientParameterSets, make_patient
from vadlab.control import controllers as _c
from vadlab.control.protocol import ControllerContext, Obs, Observation
from vadlab.control.registry import available as available_controllers
from vadlab.control.registry import create, settings_of
from vadlab.engine.result import SimulationResult
from vadlab.engine.simulation import Simulation, SolverSettings
from vadlab.errors import InputError, show
from vadlab.experiments.checks import check_plausible
from vadlab.experiments.cohort import COHORT_RULES, cohort_patient
from vadlab.experiments.guard import (
    DEFAULT_CALL_BUDGET_S,
    check_budget,
    check_controller,
    guard,
)
from vadlab.experiments.metrics import run_metrics
from vadlab.experiments.sizing import check_run_memory
from vadlab.model.parameters import (DEFAULT_PRESET, PRESETS, ParameterSet, nominal_patient,
                                     preset_for_model)
from vadlab.preload import PRELOAD_SOURCES
from vadlab.pumps import PUMPS
from vadlab.report.export import check_format, write_table
from vadlab.report.study_report import write_study_report
from vadlab.scenarios.protocol import Protocol
from vadlab.scenarios.scenario import (
    PAPER_SCENARIOS,
    available_scenarios,
    resolve_scenarios,
    shared_scenarios,
)
from vadlab.workflows import paper as _paper
from vadlab.workflows.statistics import significance_warning, wilcoxon_table
from vadlab.workflows.study.config import PID_GAIN_SETS, StudyConfig
from vadlab.workflows.study.store import column_dictionary
from vadlab.workflows.study.study import StudyRun, run_study

# --- patients ----------------------------------------------------------------------------

class Patient(ParameterSet):
    """A virtual patient: a named, unit-checked parameter set (:class:`ParameterSet`)."""

    @classmethod
    def preset(cls, name: str = DEFAULT_PRESET, pump: str | None = None) -> "Patient":
        """A shipped parameter set (:data:`vadlab.model.parameters.PRESETS`); ``pump``: on
        that pump with its defaults (:func:`vadlab.model.parameters.nominal_patient`)."""
        return cls._of(nominal_patient(name, pump))

    @classmethod
    def nominal(cls, model: str | None = None) -> "Patient":
        """The nominal patient of the circulation model ``model`` (``table-v-fit`` for
        lim2010, ``clinical`` for lim2010-reflex, ``simaan-hf`` for simaan2009: its block's
        ``default_preset``); None: vadlab's default patient (``clinical``)."""
        return cls.preset(preset_for_model(model, None, DEFAULT_PRESET))

    @classmethod
    def from_toml(cls, path) -> "Patient":
        """A parameter file (``inherits = "preset"`` fills what it omits)."""
        return cls._of(ParameterSet.from_toml(path))

    @classmethod
    def _of(cls, params: ParameterSet) -> "Patient":
        """``params`` as a Patient (the same values, model and pump)."""
        return cls(params.as_dict(), name=params.name, sources=params.sources,
                   model=params.model, pump=params.pump)

    @classmethod
    def from_cohort(cls, scenario: str, index: int, seed: int = 1, preset: str | None = None,
                    parameters: PatientParameterSets | None = None,
                    cohort: str = "accepted", model: str | None = None,
                    pump: str | None = None) -> "Patient":
        """Patient ``index`` of ``scenario``'s cohort: the study's patient of that index
        under its defaults (``cohort="accepted"``: the first draw that passes the inclusion
        rule at the controller start, noise-free sensor, the default protocol;
        ``"literal"``: the first draw, as Table III's +/-20 % reads).  ``model``: the
        cohort of that circulation model (its nominal patient and its shipped variation;
        ``preset`` default ``clinical``, or the model's nominal patient); ``pump``: the cohort
        on that pump (the study's ``--pump``)."""
        preset = preset_for_model(model, preset, DEFAULT_PRESET)
        if not isinstance(scenario, str):
            raise InputError(f"scenario: expected a scenario name, got {show(scenario)}")
        resolve_scenarios([scenario])
        index = _index("index", index)
        seed = _index("seed", seed)
        if cohort not in COHORT_RULES:
            raise InputError(f"cohort: must be one of {', '.join(COHORT_RULES)}, got "
                             f"{show(cohort)}")
        if parameters is not None and not isinstance(parameters, PatientParameterSets):
            raise InputError(f"parameters: expected PatientParameterSets, got "
                             f"{type(parameters).__name__}")
        base = nominal_patient(preset, pump)
        sets = parameters or PatientParameterSets.for_model(base.model)
        sets.for_scenario(scenario)
        if cohort == "literal":
            params, _ = make_patient(base, seed, scenario, index, sets)
        else:
            protocol = Protocol()
            n = int(round(protocol.duration_s * SolverSettings().fs))
            params = cohort_patient(base, seed, scenario, index, sets, protocol,
                                    np.zeros(n), cohort).params
        return cls._of(params)


def _index(field: str, value) -> int:
    """A non-negative integer (a patient index, a seed): bools, floats such as 1.5 and
    strings are refused by name, not converted."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) \
            or value < 0:
        raise InputError(f"{field}: must be a non-negative integer, got {show(value)}")
    return int(value)


def _check_settings(cls, settings: dict) -> None:
    """Unknown keyword arguments of a built-in controller, by name (not a bare TypeError)."""
    known = set(inspect.signature(cls.__init__).parameters) - {"self"}
    unknown = sorted(set(settings) - known)
    if unknown:
        raise InputError(f"{cls.__name__}: unknown setting(s) {', '.join(unknown)} (known: "
                         f"{', '.join(sorted(known))})")


# --- controllers -------------------------------------------------------------------------

class MFAC(_c.MFAC):
    """Compact-form MFAC (paper eqs. (5), (7), (8)) with the paper's values for the LVAD
    (controller ``mfac``); any setting can be given, plus ``rate`` and ``inner_updates``.
    Its starting speed and speed range are the loop's at the controller start."""

    def __init__(self, rate: str = "sample", inner_updates: int = 1, **settings):
        _check_settings(_c.MFAC, settings)
        super().__init__(**{**settings_of("mfac"), **settings})
        self.rate, self.inner_updates, self.name = rate, inner_updates, "mfac"


class PID(_c.PID):
    """PID with anti-windup for the LVAD: ``gains="tuned"`` (this model, controller ``pid``),
    ``"paper"`` (kp 133.09, ki 17.17, kd 10.21; ``pid-paper``) or ``"paper-ideal"`` (the
    printed P, I, D in Simulink's ideal form P(1 + I/s + Ds); ``pid-paper-ideal``); settings
    override the table's.  Its starting speed and speed range are the loop's."""

    def __init__(self, gains: str = "tuned", rate: str = "sample", **settings):
        if gains not in PID_GAIN_SETS:
            raise InputError(f"gains: must be one of {', '.join(PID_GAIN_SETS)}, got {gains!r}")
        _check_settings(_c.PID, settings)
        super().__init__(**{**settings_of(PID_GAIN_SETS[gains]), **settings})
        self.rate, self.name = rate, PID_GAIN_SETS[gains]


class ConstantSpeed(_c.ConstantSpeed):
    """The pump at a constant speed (rpm); by default the speed at the takeover (the
    protocol's initial speed)."""

    def __init__(self, rpm: float | None = None):
        super().__init__(rpm)
        self.name = "constant"


# --- one patient -------------------------------------------------------------------------

class Result(SimulationResult):
    """A closed-loop run: named signals (:meth:`to_pandas`, :meth:`plot`) and the study's
    metrics (:meth:`metrics`)."""

    protocol: Protocol | None = None

    def metrics(self) -> dict:
        """SAE (eq. (9)), time in range, congestion, suction ... over the control period."""
        pr = self.protocol or Protocol()
        return run_metrics(self.channels, self.beats, self.fs, pr.controller_start_s,
                           pr.lvedp_low_mmHg, pr.lvedp_high_mmHg)


def simulate(patient: ParameterSet | str = DEFAULT_PRESET, scenario: str = "baseline", controller=None,
             protocol: Protocol | None = None, noise_variance: float = 0.0, seed=0, *,
             pump=None, preload="lvp-detector",
             controller_budget_s: float = DEFAULT_CALL_BUDGET_S,
             **protocol_changes) -> Result:
    """Simulate one patient under the paper's protocol (section II.E): the one door,
    :class:`Simulation`, with the study's defaults, a Python controller under guard and
    the study's metrics on the result.

    Parameters
    ----------
    patient : ParameterSet or str
        A patient or a preset name (default ``clinical``, the study's nominal LVAD patient).
    scenario : str
        A scenario name (:func:`scenarios`).
    controller : object or str, optional
        Any controller of the protocol, or a registry name; constant speed if omitted.
    protocol : Protocol, optional
        Timing, set point, speed limits, pump dynamics; ``protocol_changes`` (e.g.
        ``duration_s=200``) replace single fields.
    noise_variance : float
        Sensor noise variance (mmHg^2).
    seed : int or sequence of int
        Seed of the noise.
    pump, preload : str, optional
        Run on another pump (its default parameters) or with another preload source
        (:func:`pumps`, :func:`preload_sources`).
    controller_budget_s : float
        Time budget of one call of a Python controller, s (:mod:`vadlab.experiments.guard`:
        a call that takes longer is stopped, and the run fails naming the controller).
    """
    params = ParameterSet.preset(patient) if isinstance(patient, str) else patient
    if not isinstance(params, ParameterSet):
        raise InputError(f"patient: expected a Patient, a ParameterSet or a preset name, got "
                         f"{show(patient)}")
    check_plausible(params, "patient")
    if protocol is not None and not isinstance(protocol, Protocol):
        raise InputError(f"protocol: expected a Protocol, got {type(protocol).__name__}")
    if not isinstance(scenario, str):
        raise InputError(f"scenario: expected a scenario name, got {show(scenario)}")
    if isinstance(noise_variance, bool) or not isinstance(noise_variance, (int, float)) \
            or not (math.isfinite(noise_variance) and 0 <= noise_variance <= 100):
        raise InputError(f"noise_variance: must be in [0, 100] mmHg^2, got "
                         f"{show(noise_variance)}")
    duration = protocol_changes.get("duration_s", (protocol or Protocol()).duration_s)
    if isinstance(duration, (int, float)) and not isinstance(duration, bool):
        check_run_memory(duration, "duration_s", runs=2)
    if controller is not None and not isinstance(controller, str):
        label = getattr(controller, "name", None) or type(controller).__name__
        check_controller(controller, label, "controller")
        controller = guard(controller, label, controller_budget_s)
    elif controller_budget_s != DEFAULT_CALL_BUDGET_S:
        check_budget(controller_budget_s, "controller_budget_s")
    sim = Simulation(params, scenario, controller, pump=pump, preload=preload,
                     protocol=protocol, noise_variance=noise_variance, seed=seed,
                     **protocol_changes)
    res = sim.run()
    out = Result(fs=res.fs, channels=res.channels, beats=res.beats,
                 final_state=res.final_state, states=res.states, detections=res.detections,
                 meta=res.meta, state_names=res.state_names)
    out.protocol = sim.spec.protocol
    return out


# --- the study ---------------------------------------------------------------------------

def _custom_label(obj, taken) -> str:
    label = getattr(obj, "name", None) or type(obj).__name__
    base, i = label, 2
    while label in taken:
        label, i = f"{base}-{i}", i + 1
    return label


class StudyResult:
    """A finished study: ``results`` (DataFrame), :meth:`wilcoxon`, :meth:`report`."""

    def __init__(self, run: StudyRun):
        self._run = run
        self.config = run.config
        self.results: pd.DataFrame = run.results
        self.timing = run.timing
        self.folder = run.store.root

    def wilcoxon(self, reference: str | None = None) -> pd.DataFrame:
        """Every controller against ``reference`` (default: the study's), per scenario."""
        ref = reference or self.config.reference_controller
        tables = [wilcoxon_table(self.results, a=c, b=ref)
                  for c in self.config.controllers if c != ref]
        warnings = [w for w in map(significance_warning, tables) if w]
        parts = [t.assign(controller=c, reference=ref)
                 for t, c in zip(tables, [c for c in self.config.controllers if c != ref])]
        out = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
        # e.g. 5 patients: a signed-rank test cannot go below p = 0.0625 ("better: none")
        out.attrs["significance_warning"] = " ".join(dict.fromkeys(warnings)) or None
        return out

    def report(self) -> Path:
        """Write the statistics, figures and ``report.html`` into the study folder."""
        return write_study_report(self._run)["report"]

    def export(self, fmt: str = "mat") -> Path:
        """Write ``results`` as ``results.csv`` or a MATLAB ``results.mat`` (struct of
        column vectors with the data dictionary, :mod:`vadlab.report.export`) into the
        study folder; returns the file."""
        if check_format(fmt) == "parquet":
            return self.folder / "results.parquet"
        return write_table(self.results, self.folder, "results", fmt,
                           column_dictionary(self.results.columns),
                           {"command": "vadlab.Study.run", "preset": self.config.preset,
                            "seed": self.config.seed, "patients": self.config.patients})


class Study:
    """The cohort study (paper section II.E): patients x scenarios x controllers.

    Parameters
    ----------
    controllers : sequence, optional
        Registry names (``"mfac"``, ``"pid"``, plug-ins, ``"pkg.mod:Class"``) and/or
        controller objects (labelled by their ``name`` or class); default mfac and pid.
    paper : bool
        The paper's reading (``vadlab study --paper``): its patient reading, printed PID
        gains and MFAC values, protocol, 100 patients per scenario and statistics; the
        fields given in ``config`` (and ``controllers``) win over it.  :meth:`run` prints
        what the paper does not specify and what was chosen (:mod:`vadlab.workflows.paper`).
    model : str, optional
        A circulation model: its default preset, unless ``preset`` names a patient of it.
    **config
        Any :class:`vadlab.workflows.study.config.StudyConfig` field (``patients``,
        ``scenarios``, ``seed``, ``preset``, ``protocol``, ``cohort`` ...).
    """

    def __init__(self, controllers=None, paper: bool = False, model: str | None = None,
                 **config):
        if not isinstance(paper, bool):
            raise InputError(f"paper: must be True or False, got {paper!r}")
        if model is not None:       # the model's default preset, or a check of the one given
            block = MODELS.get(model)
            config["preset"] = config.get("preset", block.default_preset)
            nominal_patient(config["preset"], model=block)
            # the default scenarios as the model can express them (docs/models.md)
            config.setdefault("scenarios", tuple(shared_scenarios(
                StudyConfig.scenarios, [block])[0]))
        settings = [k for k in StudyConfig.__dataclass_fields__
                    if k not in ("controllers", "custom_controllers")]
        unknown = sorted(set(config) - set(settings))
        if unknown:
            raise InputError(f"Study: unknown setting(s) {', '.join(unknown)} (known: "
                             f"{', '.join(settings)})")
        given = set(config) | ({"controllers"} if controllers is not None else set())
        controllers = ("mfac", "pid") if controllers is None else controllers
        if isinstance(controllers, str):              # "mfac,pid", as on the command line
            controllers = [c.strip() for c in controllers.split(",") if c.strip()]
        names, objects, provenance = [], {}, {}
        for c in controllers:
            if isinstance(c, str):
                names.append(c)
                continue
            label = _custom_label(c, set(names))
            check_controller(c, label)
            try:
                digest = hashlib.sha256(pickle.dumps(c)).hexdigest()[:16]
            except Exception as exc:       # the study sends it to worker processes
                raise InputError(f"controllers: {label} cannot be pickled for the worker "
                                 f"processes ({type(exc).__name__}: {exc})") from None
            provenance[label] = f"{type(c).__module__}.{type(c).__qualname__} (pickle sha256 {digest})"
            objects[label] = c
            names.append(label)
        if "scenarios" in config and isinstance(config["scenarios"], str):
            config["scenarios"] = tuple(resolve_scenarios(config["scenarios"]))
        self.objects = objects
        self.paper = paper
        self.config = StudyConfig(controllers=tuple(names), custom_controllers=provenance,
                                  **config)
        if paper:
            # a Protocol given as a whole is the user's: no protocol field is the paper's then
            if "protocol" in given:
                given |= {k for k in _paper.settings("study") if k.startswith("protocol.")}
            self.config = _paper.apply(self.config, "study", given)
        self._given = frozenset(given) if paper else frozenset()

    def run(self, out, workers: int | None = None, scheduler: str | None = None,
            resume: bool = False, report: bool = True) -> StudyResult:
        """Run (or resume) the study into folder ``out``; ``report`` writes report.html."""
        if self.paper:
            print("\n".join(_paper.unstated_lines("study", given=self._given)),
                  file=sys.stderr, flush=True)
        result = StudyResult(run_study(self.config, out, workers=workers, scheduler=scheduler,
                                       resume=resume, objects=self.objects))
        if report:
            result.report()
        return result


def scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return available_scenarios()


def controllers() -> list[str]:
    """Names of the registered controllers (built-ins and plug-ins)."""
    return available_controllers()


def presets() -> tuple[str, ...]:
    """Names of the shipped parameter sets."""
    return PRESETS


def models() -> list[str]:
    """Names of the circulation models (built-ins and plug-ins of ``vadlab.circulation_models``)."""
    return MODELS.names()


def pump_names() -> list[str]:
    """Names of the pumps (built-ins and plug-ins of ``vadlab.pumps``).  Not ``pumps()``:
    ``vadlab.pumps`` is the package of the pump blocks, and a function of that name on
    ``vadlab`` would hide it (``import vadlab.pumps.ventrassist as v`` failed)."""
    return PUMPS.names()


def preload_sources() -> list[str]:
    """Names of the preload sources (built-ins and plug-ins of ``vadlab.preload_sources``)."""
    return PRELOAD_SOURCES.names()


__all__ = ["ConstantSpeed", "ControllerContext", "MFAC", "Obs",
           "Observation", "PAPER_SCENARIOS", "PID", "Patient", "Protocol", "Result",
           "Simulation", "Study", "StudyResult", "controllers", "create", "models",
           "preload_sources", "presets", "pump_names", "scenarios", "simulate"]

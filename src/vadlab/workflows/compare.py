"""The controller benchmark: every controller x challenge scenario x patient -> a leaderboard.

``vadlab compare`` (:func:`run_compare`) runs the field's controllers
(:data:`vadlab.control.registry.BENCHMARK_CONTROLLERS`) through the challenge scenarios
(:data:`vadlab.scenarios.scenario.CHALLENGE_SCENARIOS`) on a cohort, with the study's
machinery: the trial (:mod:`vadlab.experiments.trial`: one trunk per patient up to the
controller start, forked per controller; each fork runs to the scenario onset once and is
branched per scenario -- exactly separate runs, but every run of a patient shares its first
100 s, its parameters and its sensor noise), the execution layer
(:func:`vadlab.experiments.execution.run_jobs`: local processes or Dask) and a resumable
store of chunks (:class:`CompareStore`, a :class:`~vadlab.workflows.study.store.ResultStore`).

The cohort: patient 0 is the nominal patient of the preset; patient i >= 1 has every
parameter of the paper's Table III (any scenario's list) drawn uniformly within +/- 20 % of
nominal, from the stream ``(seed, "compare", i)`` -- one parameter set per patient, whatever
the scenario, so the runs can share a trunk.

Gains: ``gains = "rule"`` (default) applies the one tuning rule of the field controllers
(:func:`gains_by_rule`) to sensitivities identified on the run's nominal patient
(:func:`identify_sensitivities`); ``gains = "preset"`` uses controllers.toml as shipped.
The settings used are written to ``config.toml`` and the report.

Outputs (``--out``): ``results.parquet`` / ``results.csv`` (tidy: one row per controller x
scenario x patient), ``native.csv`` (the native Starling response per scenario),
``leaderboard.csv`` (controllers x scenarios x metrics, with ranks), figures and
``report.html`` (:mod:`vadlab.report.compare`).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from vadlab._version import __version__
from vadlab.blocks.signals import Ch
from vadlab.cohort.patients import PatientParameterSets, make_patient
from vadlab.control.controllers import ConstantSpeed
from vadlab.control.protocol import MEASURED, PRESSURE_SENSOR, Obs, required_signals
from vadlab.control.presets import ALIAS_KEYS
from vadlab.control.registry import (BENCHMARK_CONTROLLERS, aliases, check_name, create,
                                     settings_of, tuned_alias)
from vadlab.engine.simulation import SolverSettings
from vadlab.errors import InputError, SimulationError, show
from vadlab.experiments.execution import check_workers, run_jobs
from vadlab.experiments.guard import (
    DEFAULT_CALL_BUDGET_S,
    check_budget,
    check_controller,
    guard,
)
from vadlab.experiments.metrics import native_response
from vadlab.experiments.noise import sensor_noise
from vadlab.experiments.progress import Progress
from vadlab.experiments.sizing import check_run_memory
from vadlab.experiments.trial import Trial, finish, run_trials, start
from vadlab.io import read_toml, write_csv
from vadlab.model.parameters import (DEFAULT_MODEL, DEFAULT_PRESET, ParameterSet,
                                     canonical_preset, nominal_patient)
from vadlab.scenarios.protocol import Protocol
from vadlab.scenarios.scenario import Scenario, resolve_scenarios
from vadlab.workflows.study.store import ResultStore, check_unique_runs, chunk_key

KIND = "compare"
COHORT_KEY = "compare"

#: Sensor sets (``--sensors``): the observation entries each can give.
SENSOR_SETS = {
    # the pump's own signals: speed, and the flow and head it estimates from speed and power
    "pump-only": tuple(o for o in MEASURED if o not in PRESSURE_SENSOR),
    # plus the paper's implanted LV pressure sensor (detected LVEDP)
    "implant": MEASURED,
    # plus added sensors and ideal states (left atrial and aortic pressure ...)
    "all": tuple(Obs),
}

#: Feedback of the paper's LVEDP controllers (they declare no ``signals``).
_LVEDP_SIGNALS = (Obs.LVEDP_MMHG, Obs.SETPOINT_MMHG)

#: Number of beats of the closed-loop time constant in the gain rule.
RULE_BEATS = 5.0
#: Speed step of the identification (rpm, either side of the start speed).
IDENTIFY_STEP_RPM = 100.0
#: Settling time of the identification runs (s).
IDENTIFY_SETTLE_S = 60.0
TRACE_STRIDE = 20                 # speed traces kept at 10 Hz
TRACE_PATIENT = 0


# ----------------------------------------------------------------------------- config
@dataclass(frozen=True)
class CompareConfig:
    """Everything that determines the benchmark's numbers (execution settings excluded).

    Attributes
    ----------
    patients : int
        Patients (patient 0 is the nominal one).
    scenarios, controllers : tuple of str
    sensors : str
        ``pump-only``, ``implant`` or ``all`` (:data:`SENSOR_SETS`).
    preset : str
        Parameter preset of the nominal patient.
    pump : str or None
        The pump every patient runs on (None: the preset's own).  The cross-model benchmark
        puts every model's patients on one pump, so that only the circulation model changes
        (docs/models.md).
    seed : int
        Root seed of the patients and the sensor noise.
    noise_variance : float
        Sensor noise variance (mmHg^2).
    gains : str
        ``rule`` (the field's controllers' gains identified on the nominal patient, and the
        tuned PID and MFAC, ``pid`` and ``mfac-tuned``, with the tuning of the preset where
        it has one of its own: ``clinical``'s) or ``preset`` (controllers.toml as shipped).
    controller_settings : dict
        Registry name -> settings overriding the preset (filled from ``gains``).
    sensitivities : dict
        The identified sensitivities behind ``controller_settings`` (for the record).
    protocol : Protocol
    chunk_patients : int
        Patients per unit of work (the resume granularity).
    controller_budget_s : float
        Time budget of one call of a user controller, s (:mod:`vadlab.experiments.guard`).
    """

    patients: int = 20
    scenarios: tuple = ()
    controllers: tuple = BENCHMARK_CONTROLLERS
    sensors: str = "all"
    preset: str = DEFAULT_PRESET
    pump: str | None = None
    seed: int = 1
    noise_variance: float = 0.0
    gains: str = "rule"
    controller_settings: dict = field(default_factory=dict)
    sensitivities: dict = field(default_factory=dict)
    protocol: Protocol = field(default_factory=Protocol)
    chunk_patients: int = 1
    controller_budget_s: float = DEFAULT_CALL_BUDGET_S

    def as_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if v is not None}    # TOML has no None
        d["protocol"] = self.protocol.as_dict()
        d["scenarios"] = list(self.scenarios)
        d["controllers"] = list(self.controllers)
        d["vadlab_version"] = __version__
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "CompareConfig":
        d = {k: v for k, v in d.items() if k != "vadlab_version"}
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise InputError(f"config: unknown key(s) {', '.join(sorted(unknown))}")
        d["protocol"] = Protocol.from_dict(d.get("protocol", {}))
        d["scenarios"] = tuple(d["scenarios"])
        d["controllers"] = tuple(d["controllers"])
        return cls(**d)


def signals_of(controller) -> tuple:
    """The observation entries ``controller`` reads (the LVEDP controllers: LVEDP and the
    set point)."""
    declared = required_signals(controller)
    if declared:
        return declared
    return _LVEDP_SIGNALS if getattr(controller, "needs_lvedp", True) else ()


def resolve_controllers(spec, sensors: str = "all") -> tuple[str, ...]:
    """Controller names from ``all`` or a comma-separated list, checked against ``sensors``.

    ``all`` is every benchmark controller the sensor set can serve; a named controller that
    needs a signal the set cannot give is an :class:`InputError` naming it.
    """
    if sensors not in SENSOR_SETS:
        raise InputError(f"sensors: must be one of {', '.join(SENSOR_SETS)}, got {show(sensors)}")
    available = set(SENSOR_SETS[sensors])
    names = [s.strip() for s in spec.split(",")] if isinstance(spec, str) else list(spec)
    names = [n for n in names if n]
    if names == ["all"]:
        return tuple(n for n in BENCHMARK_CONTROLLERS
                     if set(signals_of(create(n))) <= available)
    if not names:
        raise InputError("controllers: empty list")
    if len(set(names)) != len(names):
        raise InputError(f"controllers: a controller is listed twice in {', '.join(names)}")
    for n in names:
        check_name(n)
        missing = [o.name for o in signals_of(create(n)) if o not in available]
        if missing:
            raise InputError(f"controllers: {n} needs {', '.join(missing)}, which the sensor "
                             f"set {sensors!r} cannot give (choose --sensors "
                             f"{'implant or all' if sensors == 'pump-only' else 'all'})")
    return tuple(names)


# ------------------------------------------------------------------ gains by one rule
def identify_sensitivities(params: ParameterSet, protocol: Protocol = Protocol(),
                           step_rpm: float = IDENTIFY_STEP_RPM,
                           settle_s: float = IDENTIFY_SETTLE_S,
                           settings: SolverSettings = SolverSettings()) -> dict:
    """Sensitivities of the controllers' signals to the pump speed at the controller start.

    The patient runs the protocol's constant speed to the controller start (no scenario),
    then forks at the start speed and at +/- ``step_rpm``; after ``settle_s`` the last beat's
    observation (what the controllers see) is read.  Returns the start values (``*_0``) and
    the central differences ``d_<signal>`` per rpm.
    """
    pr = replace(protocol, duration_s=protocol.controller_start_s + settle_s,
                 scenario_onset_s=protocol.controller_start_s + settle_s + 1.0)
    n = int(round(pr.duration_s * settings.fs))
    trunk = start(params, "baseline", pr, np.zeros(n), settings)
    w0 = trunk.protocol.initial_speed_rpm         # the protocol's, or the pump's nominal
    names = {"flow": Obs.FLOW_MEAN_L_MIN, "flow_min": Obs.FLOW_MIN_L_MIN,
             "pulsatility": Obs.FLOW_PULSATILITY_L_MIN, "head": Obs.HEAD_MEAN_MMHG,
             "map": Obs.TRUE_MAP_MMHG, "lap": Obs.TRUE_LAP_MEAN_MMHG,
             "lvedp": Obs.LVEDP_MMHG, "period": Obs.BEAT_PERIOD_S}
    values = {}
    for w in (w0 - step_rpm, w0, w0 + step_rpm):
        run = finish(trunk, ConstantSpeed(w))
        run.check()
        values[w] = {k: float(run.obs[o]) for k, o in names.items()}
    out = {f"{k}_0": values[w0][k] for k in names}
    for k in names:
        out[f"d_{k}"] = (values[w0 + step_rpm][k] - values[w0 - step_rpm][k]) / (2 * step_rpm)
    return out


def _pi(g: float, beats: float) -> dict:
    if not (math.isfinite(g) and g != 0.0):
        raise InputError(f"gains: a sensitivity of {g!r} per rpm cannot set a gain")
    ki = 1.0 / (abs(g) * beats)
    return {"ki": _round(ki), "kp": _round(0.5 * ki), "direction": 1 if g > 0 else -1}


def _round(x: float) -> float:
    return float(f"{x:.4g}")


def gains_by_rule(sens: dict, beats: float = RULE_BEATS, presets: dict | None = None) -> dict:
    """The one gain rule of the field controllers, from :func:`identify_sensitivities`.

    Every "hold y" law runs e = d (y* - y); with G = dy/dw at the start (y chosen to rise
    or fall with speed as the law's variable does): ki = 1/(|G| * ``beats``), kp = ki/2,
    d = sign(G).  Starling (preload): y = Q - Q*(LVEDP), G = dQ/dw - Q*'(P0) dP/dw with the
    curve through the start point; immediate response: y = Q and the venous-return line is
    the model's system line dQ/dP, along which the target does not move with speed;
    linear Starling: y = Q - r* PI; suction-avoiding: c = beat period / (dQmin/dw).
    """
    presets = presets or {}
    out = {}
    q0, p0 = sens["flow_0"], sens["lvedp_0"]
    pre = presets.get("starling-preload", {})
    qmax, n = pre.get("qmax_l_min", 10.3), pre.get("hill_n", 2.3)
    x0 = q0 / (qmax - q0)
    curve_slope = q0 * n / (p0 * (1.0 + x0))            # dQ*/dP at the start point
    out["starling-preload"] = _pi(sens["d_flow"] - curve_slope * sens["d_lvedp"], beats)
    out["starling-ir"] = {**_pi(sens["d_flow"], beats),
                          "vr_slope_l_min_per_mmHg": _round(sens["d_flow"] / sens["d_lvedp"])}
    r0 = q0 / sens["pulsatility_0"]
    out["starling-linear"] = _pi(sens["d_flow"] - r0 * sens["d_pulsatility"], beats)
    out["pulsatility"] = _pi(sens["d_pulsatility"], beats)
    out["dp-aorta-atrium"] = _pi(sens["d_map"] - sens["d_lap"], beats)
    out["dp-pump"] = _pi(sens["d_head"], beats)
    out["lap"] = _pi(sens["d_lap"], beats)
    out["suction-avoiding"] = {"c_rpm_s_per_l_min": _round(sens["period_0"]
                                                           / sens["d_flow_min"])}
    return out


def rule_settings(config: CompareConfig, settings: SolverSettings = SolverSettings()):
    """``(controller_settings, sensitivities)`` of ``config`` (empty for ``gains=preset``)."""
    if config.gains == "preset":
        return {}, {}
    if config.gains != "rule":
        raise InputError(f"gains: must be 'rule' or 'preset', got {show(config.gains)}")
    sens = identify_sensitivities(nominal_patient(config.preset, config.pump), config.protocol,
                                  settings=settings)
    rules = gains_by_rule(sens)
    out = {k: v for k, v in rules.items() if k in config.controllers}
    return {**out, **tuned_settings(config)}, {k: _round(v) for k, v in sens.items()}


def tuned_settings(config: CompareConfig) -> dict:
    """The tuned controllers of the benchmark (the table's ``tuned`` aliases: ``pid``,
    ``mfac-tuned``) with the settings tuned on ``config.preset`` where the table has such a
    tuning (``pid-clinical``, ``mfac-clinical``): the study's ``--pid-gains tuned``, so that
    a benchmark on a patient runs the PID tuned on it, under the benchmark's name."""
    preset = canonical_preset(config.preset)
    out = {}
    for attribute in ALIAS_KEYS:
        shipped = aliases(attribute).get("tuned")
        own = tuned_alias(attribute, "tuned", preset)
        if shipped in config.controllers and own != shipped:
            out[shipped] = settings_of(own)
    return out


# ----------------------------------------------------------------------------- store
class CompareStore(ResultStore):
    """The files of one benchmark folder (chunks ``compare__<first patient>.parquet``): the
    study's folder mechanism (:class:`~vadlab.workflows.study.store.ResultStore`: lock,
    marker, recorded configuration, resume that may grow the cohort, parts checked against
    their configuration, name and content)."""

    kind = KIND
    noun = "benchmark"

    def record(self, config: CompareConfig) -> dict:
        return _toml_ready(config.as_dict())

    def read_record(self, path: Path) -> CompareConfig:
        doc = read_toml(path, "benchmark configuration")
        try:
            return CompareConfig.from_dict(doc)
        except InputError as exc:
            raise InputError(f"{path}: {exc}") from None
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InputError(f"{path}: not a benchmark configuration "
                             f"({type(exc).__name__}: {exc})") from None

    def expected_runs(self, key: str, patients) -> set:
        return {(s, int(p), c) for s in self.config.scenarios for p in patients
                for c in self.config.controllers}


def _toml_ready(d):
    """TOML cannot hold None or inf: drop None, write inf as a string."""
    if isinstance(d, dict):
        return {k: _toml_ready(v) for k, v in d.items() if v is not None}
    if isinstance(d, (list, tuple)):
        return [_toml_ready(v) for v in d]
    if isinstance(d, float) and not math.isfinite(d):
        return str(d)
    return d


# ------------------------------------------------------------------------- patients
def cohort_sets(model=None) -> PatientParameterSets:
    """The parameters varied in the benchmark's cohort: every parameter of the model's shipped
    variation (all of the paper's Table III for lim2010)."""
    shipped = PatientParameterSets.for_model(model or DEFAULT_MODEL)
    return PatientParameterSets({COHORT_KEY: shipped.union()}, shipped.spread,
                                f"{shipped.source} (union of the scenarios' lists)",
                                shipped.model)


def patient_params(config: CompareConfig, patient: int) -> ParameterSet:
    """Patient ``patient`` of the benchmark (0: the nominal patient of the preset)."""
    base = nominal_patient(config.preset, config.pump)
    if patient == 0:
        return base
    params, _ = make_patient(base, config.seed, COHORT_KEY, patient, cohort_sets(base.model))
    return params


def benchmark_controllers(config: CompareConfig) -> dict:
    """Registry name -> controller object (with the configuration's settings; a user
    controller under guard with the benchmark's time budget per call)."""
    return {name: guard(create(name, update=config.protocol.update,
                               **config.controller_settings.get(name, {})),
                        name, config.controller_budget_s)
            for name in config.controllers}


def _trace(runs: dict, scenario: str, patient: int, fs: float) -> pd.DataFrame:
    parts = []
    for name, run in runs.items():
        k = run.samples_done
        rec = run.rec[:k:TRACE_STRIDE]
        parts.append(pd.DataFrame({
            "scenario": scenario, "patient": patient, "controller": name,
            "time_s": np.arange(0, k, TRACE_STRIDE) / fs,
            "speed_rpm": rec[:, Ch.SPEED],
            "pump_flow_l_min": rec[:, Ch.Q_PUMP] * 0.06,
            "p_la_mmHg": rec[:, Ch.P_LA],
            "v_lv_ml": rec[:, Ch.V_LV],
        }))
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def simulate_patient(config: CompareConfig, patient: int, controllers: dict,
                     settings: SolverSettings = SolverSettings(), keep_trace: bool = False):
    """Every controller x scenario on one patient.  Returns ``(rows, trace)``.

    One :class:`vadlab.experiments.trial.Trial` of every scenario and controller: a trunk per
    integrator step size (the run to the controller start, shared by every controller and
    scenario), forked per controller, each fork run to where the scenarios part (their
    onset) and branched per scenario; every run is scored by the trial
    (:func:`vadlab.experiments.trial.score`).
    """
    params = patient_params(config, patient)
    pr = config.protocol
    n = int(round(pr.duration_s * settings.fs))
    noise = sensor_noise(n, config.noise_variance, config.seed, COHORT_KEY, patient)
    kept: dict[str, dict] = {}           # scenario -> controller -> trace frame

    def keep(_, scenario, label, run):
        # cut at once: a run holds every 200 Hz channel
        kept.setdefault(scenario, {})[label] = _trace({label: run}, scenario, patient,
                                                      settings.fs)

    trial = Trial(params, list(config.scenarios), pr, noise, controllers, settings)
    rows, _ = run_trials([trial], on_finished=keep if keep_trace else None)[0]
    # (a trial of one scenario has no scenario column: it is that one)
    blocks = {"model": params.model.name, "pump": params.pump.name, "preload": "lvp-detector"}
    rows = [{"scenario": r.get("scenario", config.scenarios[0]), "patient": int(patient),
             **{k: v for k, v in r.items() if k not in ("scenario", "wall_s")}, **blocks}
            for r in rows]
    traces = [t for s in config.scenarios for t in kept.get(s, {}).values()]
    trace = pd.concat(traces, ignore_index=True) if traces else None
    return rows, trace


def run_chunk(job: dict) -> dict:
    """One unit of work: a chunk of patients under every scenario and controller."""
    config = CompareConfig.from_dict(job["config"])
    controllers = benchmark_controllers(config)
    rows, trace = [], None
    t0 = time.perf_counter()
    for patient in job["patients"]:
        r, t = simulate_patient(config, patient, controllers,
                                keep_trace=patient == TRACE_PATIENT)
        rows.extend(r)
        if t is not None:
            trace = t
    return {"rows": rows, "trace": trace, "wall_s": time.perf_counter() - t0}


def plan_jobs(config: CompareConfig) -> list[dict]:
    cfg = config.as_dict()
    return [{"key": chunk_key(COHORT_KEY, first), "config": cfg,
             "patients": list(range(first, min(first + config.chunk_patients, config.patients)))}
            for first in range(0, config.patients, config.chunk_patients)]


def native_table(config: CompareConfig) -> pd.DataFrame:
    """The native Starling response (:func:`vadlab.experiments.metrics.native_response`)
    of every scenario."""
    pr = config.protocol
    healthy = nominal_patient(config.preset).model.healthy_preset or "healthy"
    rows = []
    for s in config.scenarios:
        r = native_response(s, pr.controller_start_s, pr.scenario_onset_s, pr.duration_s,
                            preset=healthy)
        rows.append({"scenario": s, **{f"native_{k}": v for k, v in r.items()
                                       if k.startswith(("co_", "lvedp_", "map_"))}})
    return pd.DataFrame(rows)


# ------------------------------------------------------------------------ leaderboard
#: Leaderboard metrics: (column, source column, aggregate, lower is better, resolution).
#: Ranks compare values rounded to the resolution, so numerical dust does not order
#: controllers that behave the same (e.g. 0.004 rpm of speed variation at baseline).
LEADERBOARD_METRICS = (
    ("suction_runs", "suction_any", "mean", True, 1e-9),
    ("suction_episodes", "suction_events", "mean", True, 1e-9),
    ("suction_state_runs", "suction_state_any", "mean", True, 1e-9),
    ("congestion_runs", "congestion_any", "mean", True, 1e-9),
    ("congestion_episodes", "congestion_episodes", "mean", True, 1e-9),
    ("congestion_time_s", "congestion_time_s", "mean", True, 0.1),
    ("pump_flow_response_l_min", "pump_flow_response_l_min", "mean", None, None),
    ("co_response_l_min", "co_response_l_min", "mean", None, None),
    ("co_response_error_l_min", "co_response_error_l_min", "mean", None, None),
    ("abs_co_response_error_l_min", "abs_co_response_error_l_min", "mean", True, 0.01),
    ("speed_total_variation_rpm", "speed_total_variation_rpm", "mean", True, 1.0),
    ("settling_time_s", "settling_time_s", "median", True, 0.1),
    ("unsettled_runs", "unsettled", "mean", True, 1e-9),
    ("sae_mmHg", "sae_for_setpoint", "mean", True, 1.0),
    ("lvedp_final_mmHg", "lvedp_final_mmHg", "mean", None, None),
    ("map_final_mmHg", "map_final_mmHg", "mean", None, None),
    ("speed_final_rpm", "speed_final_rpm", "mean", None, None),
)
#: The reference every controller is measured against: the pump left at its start speed.
REFERENCE_CONTROLLER = "constant"
#: Scenarios whose flow response the flow-adequacy objective judges (a controller's job
#: under exercise is to let the output rise as a native heart's would).
EXERCISE_SCENARIOS = ("rest-exercise", "exercise-vigorous", "rest-exercise-no-rpa",
                      "exercise-vigorous-no-rpa")


@dataclass(frozen=True)
class Objective:
    """One objective of the leaderboard: a per-run value, averaged per controller and
    ranked (lower is better; values compared at ``resolution``)."""

    name: str
    label: str
    column: str
    unit: str
    resolution: float
    scenarios: tuple | None = None      # None: every scenario
    meaning: str = ""


#: The four objectives ranked separately and weighted into the overall score.
OBJECTIVES = (
    Objective("safety", "safety events", "safety_event", "fraction of runs", 1e-9,
              meaning="runs with any suction or congestion episode (true states)"),
    Objective("preload", "preload tracking", "mae_mmHg", "mmHg", 0.01,
              meaning="mean |measured LVEDP - the protocol's set point| over the control "
                      "period (eq. (9) per sample; LVEDP held at its value at the takeover)"),
    Objective("flow", "flow adequacy in exercise", "abs_co_response_error_l_min", "L/min",
              0.01, EXERCISE_SCENARIOS,
              meaning="|CO response - the native heart's| in the exercise scenarios"),
    Objective("effort", "speed effort", "speed_total_variation_rpm", "rpm", 1.0,
              meaning="total variation of the pump speed over the control period"),
)

#: The overall score's weights (they sum to 1): safety first -- no suction, no
#: congestion is an LVAD controller's first duty -- then the two physiological aims, and
#: speed effort as a small tie-breaker (a controller that does nothing is not rewarded for
#: it).  ``vadlab compare --weights`` changes them; the report shows how the top five move.
DEFAULT_WEIGHTS = {"safety": 0.4, "preload": 0.25, "flow": 0.25, "effort": 0.1}

#: Other weightings the report compares the top five under.
WEIGHT_SETS = {
    "default": DEFAULT_WEIGHTS,
    "equal": {"safety": 0.25, "preload": 0.25, "flow": 0.25, "effort": 0.25},
    "safety first": {"safety": 0.7, "preload": 0.1, "flow": 0.1, "effort": 0.1},
    "physiology, no effort": {"safety": 0.2, "preload": 0.4, "flow": 0.4, "effort": 0.0},
    "effort-heavy": {"safety": 0.3, "preload": 0.1, "flow": 0.1, "effort": 0.5},
}
ALL_SCENARIOS = "all"


def check_weights(weights: dict) -> dict:
    """``weights`` (objective -> weight >= 0, not all zero) normalised to sum 1."""
    if not isinstance(weights, dict):
        raise InputError(f"weights: expected objective=weight pairs, got {weights!r}")
    names = [o.name for o in OBJECTIVES]
    unknown = set(weights) - set(names)
    if unknown:
        raise InputError(f"weights: unknown objective(s) {', '.join(sorted(unknown))} "
                         f"(choose from {', '.join(names)})")
    out = {}
    for n in names:
        w = weights.get(n, 0.0)
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) \
                or w < 0:
            raise InputError(f"weights: {n} must be a finite number >= 0, got {w!r}")
        out[n] = float(w)
    total = sum(out.values())
    if total <= 0:
        raise InputError("weights: at least one weight must be positive")
    return {k: v / total for k, v in out.items()}


def parse_weights(text: str) -> dict:
    """``safety=0.4,preload=0.25,...`` -> :func:`check_weights` (objectives left out weigh 0)."""
    weights = {}
    for item in (t.strip() for t in str(text).split(",") if t.strip()):
        name, sep, value = item.partition("=")
        try:
            weights[name.strip()] = float(value) if sep else math.nan
        except ValueError:
            raise InputError(f"weights: {item!r} is not objective=number") from None
        if not sep:
            raise InputError(f"weights: {item!r} is not objective=number")
    return check_weights(weights)


def describe_weights(weights: dict) -> str:
    """``"40 % safety events, 25 % preload tracking, ..."`` (what the overall rank rewards)."""
    labels = {o.name: o.label for o in OBJECTIVES}
    return ", ".join(f"{100 * w:.0f} % {labels[k]}" for k, w in weights.items() if w > 0)


def add_derived(results: pd.DataFrame, native: pd.DataFrame, lvedp_setpoint: set) -> pd.DataFrame:
    """Columns derived from the native response and the controllers' set points."""
    df = results.merge(native[["scenario", "native_co_response_l_min"]], on="scenario",
                       how="left")
    df["co_response_error_l_min"] = df["co_response_l_min"] - df["native_co_response_l_min"]
    df["abs_co_response_error_l_min"] = df["co_response_error_l_min"].abs()
    df["unsettled"] = df["settling_time_s"].isna().astype(float).where(df["status"] == "ok")
    # the paper's SAE (eq. 9) is the LVEDP tracking error: it applies where the LVEDP is the
    # set point (MFAC, PID); the others hold another variable
    df["sae_for_setpoint"] = df["sae_mmHg"].where(df["controller"].isin(lvedp_setpoint))
    return df


def _objective_values(ok: pd.DataFrame, scen: str, controllers) -> dict:
    """Per objective, per controller: the objective's mean over the runs that count."""
    safety = ((ok["suction_any"].fillna(0) > 0) | (ok["congestion_any"].fillna(0) > 0))
    frame = ok.assign(safety_event=safety.astype(float))
    out = {}
    for o in OBJECTIVES:
        if o.scenarios is not None:
            part = frame[frame["scenario"].isin(o.scenarios)]
        else:
            part = frame
        if scen != ALL_SCENARIOS:
            part = part[part["scenario"] == scen]
        means = part.groupby("controller")[o.column].mean()
        out[o.name] = {c: float(means.get(c, np.nan)) for c in controllers}
    return out


def _score(table: pd.DataFrame, weights: dict) -> pd.Series:
    """The weighted mean of the objective ranks (objectives without a value in this
    scenario -- flow outside the exercise scenarios -- are left out, the others' weights
    renormalised)."""
    num = pd.Series(0.0, index=table.index)
    den = pd.Series(0.0, index=table.index)
    for name, w in weights.items():
        r = table[f"rank_{name}"]
        have = r.notna()
        num[have] += w * r[have]
        den[have] += w
    return (num / den).where(den > 0)


def leaderboard(results: pd.DataFrame, controllers, scenarios,
                weights: dict | None = None) -> pd.DataFrame:
    """Controllers x scenarios (and ``all``) x metrics, with per-scenario ranks.

    Besides every metric of :data:`LEADERBOARD_METRICS` and its rank, each row has the four
    :data:`OBJECTIVES` (``safety``, ``preload``, ``flow``, ``effort``: value, rank, and the
    difference to the reference controller, constant speed, as ``<objective>_vs_constant``),
    the ``weight_<objective>`` the overall score used, the ``score`` (weighted mean of the
    objective ranks) and ``rank_overall``; ``reference`` marks constant speed.
    """
    weights = check_weights(weights or DEFAULT_WEIGHTS)
    ok = results[results["status"] == "ok"]
    frames = []
    for scen in list(scenarios) + [ALL_SCENARIOS]:
        sub = ok if scen == ALL_SCENARIOS else ok[ok["scenario"] == scen]
        rows = []
        for c in controllers:
            g = sub[sub["controller"] == c]
            row = {"scenario": scen, "controller": c,
                   "reference": c == REFERENCE_CONTROLLER,
                   "runs": int(((results["controller"] == c) & (
                       (results["scenario"] == scen) | (scen == ALL_SCENARIOS))).sum()),
                   "ok_runs": len(g)}
            for name, col, agg, _, _ in LEADERBOARD_METRICS:
                v = g[col].dropna()
                row[name] = float(getattr(v, agg)()) if len(v) else np.nan
            rows.append(row)
        table = pd.DataFrame(rows)
        for name, _, _, lower, resolution in LEADERBOARD_METRICS:
            if lower:
                table[f"rank_{name}"] = (table[name] / resolution).round().rank(
                    method="min", na_option="keep")
        values = _objective_values(ok, scen, controllers)
        for o in OBJECTIVES:
            v = table["controller"].map(values[o.name]).astype(float)
            table[o.name] = v
            table[f"rank_{o.name}"] = (v / o.resolution).round().rank(method="min",
                                                                      na_option="keep")
            ref = values[o.name].get(REFERENCE_CONTROLLER, np.nan)
            table[f"{o.name}_vs_constant"] = v - ref
        for o in OBJECTIVES:
            table[f"weight_{o.name}"] = weights[o.name]
        table["score"] = _score(table, weights)
        table["rank_overall"] = table["score"].rank(method="min")
        frames.append(table)
    return pd.concat(frames, ignore_index=True)


def weight_sensitivity(board: pd.DataFrame, weight_sets: dict | None = None,
                       top: int = 5) -> pd.DataFrame:
    """How the overall ranking's top ``top`` (all scenarios) changes with the weights: one
    row per weight set with the weights, the controllers ranked 1..top and the reference's
    rank.  Only the ranks of ``board`` are used (no run is repeated)."""
    sets = weight_sets or WEIGHT_SETS
    table = board[board["scenario"] == ALL_SCENARIOS].reset_index(drop=True)
    rows = []
    for label, w in sets.items():
        w = check_weights(w)
        score = _score(table, w)
        order = (table.assign(score=score, rank=score.rank(method="min"))
                 .sort_values(["rank", "controller"]))
        row = {"weights": label, **{f"weight_{k}": v for k, v in w.items()}}
        for i in range(top):
            row[f"rank_{i + 1}"] = (f"{order['controller'].iloc[i]} "
                                    f"({order['rank'].iloc[i]:.0f})") if i < len(order) else ""
        ref = order[order["controller"] == REFERENCE_CONTROLLER]
        row["constant_rank"] = float(ref["rank"].iloc[0]) if len(ref) else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


def lvedp_setpoint_controllers(controllers) -> set:
    """Controllers whose set point is the protocol's LVEDP set point (MFAC, PID)."""
    return {c for c in controllers
            if not required_signals(create(c)) and getattr(create(c), "needs_lvedp", True)}


# -------------------------------------------------------------------------------- run
@dataclass
class CompareRun:
    """What :func:`run_compare` produced."""

    config: CompareConfig
    store: CompareStore
    results: pd.DataFrame
    native: pd.DataFrame
    leaderboard: pd.DataFrame
    timing: dict
    paths: dict
    weights: dict = field(default_factory=lambda: dict(DEFAULT_WEIGHTS))
    weight_sensitivity: pd.DataFrame | None = None


def sort_results(df: pd.DataFrame, config: CompareConfig) -> pd.DataFrame:
    if df.empty:
        return df
    so = {s: i for i, s in enumerate(config.scenarios)}
    co = {c: i for i, c in enumerate(config.controllers)}
    df = df.assign(_s=df["scenario"].map(so), _c=df["controller"].map(co))
    return df.sort_values(["_s", "patient", "_c"]).drop(columns=["_s", "_c"]).reset_index(
        drop=True)


def warm_up(settings: SolverSettings = SolverSettings()) -> None:
    """Load the compiled kernels once in this process (forked workers inherit them), and
    check that the compiled loop dispatches the field's controllers.

    Numba's on-disk cache does not notice a change in a function that a cached kernel
    calls from another file; a closed loop cached before the field's kinds existed would run
    them as constant speed at their lower limit.  A field controller with zero gains must
    hold the start speed.
    """
    pr = Protocol(duration_s=3.0, controller_start_s=1.0, scenario_onset_s=0.0)
    trunk = start(ParameterSet.preset("paper"), "baseline", pr, np.zeros(600), settings)
    for name in ("constant", "mfac"):
        finish(trunk, create(name))
    run = finish(trunk, create("dp-pump", kp=0.0, ki=0.0))
    speed = run.rec[:, Ch.SPEED_COMMAND]
    if not np.all(speed[200:] == trunk.protocol.initial_speed_rpm):
        raise SimulationError("the compiled closed loop does not run the field's controllers "
                              "(a stale numba cache): delete the *.nbi and *.nbc files under "
                              "vadlab's __pycache__ folders and run again")


def run_compare(config: CompareConfig, out, workers: int | None = None,
                scheduler: str | None = None, resume: bool = False,
                progress_stream=None, weights: dict | None = None) -> CompareRun:
    """Run (or resume) the benchmark and write its tables to ``out`` (the report is written by
    :func:`vadlab.report.compare.write_compare_report`).  ``weights`` are the overall
    score's (:data:`DEFAULT_WEIGHTS`); they rank, they change no run."""
    weights = check_weights(weights or DEFAULT_WEIGHTS)
    check_compare(config, processes=1 if scheduler else check_workers(workers))
    stream = progress_stream or sys.stderr
    store = CompareStore.open(out, config, resume,
                              log=lambda msg: print(f"vadlab: {msg}", file=stream, flush=True))
    try:
        return _run_compare(config, store, workers, scheduler, stream, weights)
    finally:
        store.close()


def _run_compare(config, store, workers, scheduler, stream, weights) -> CompareRun:
    jobs = plan_jobs(config)
    done = store.done_keys(jobs)
    if not store.trace_is(None, TRACE_PATIENT):      # the trace's chunk is redone with it
        done -= {j["key"] for j in jobs if TRACE_PATIENT in j["patients"]}
    todo = [j for j in jobs if j["key"] not in done]
    per_patient = len(config.controllers) * len(config.scenarios)
    progress = Progress(per_patient * sum(len(j["patients"]) for j in todo), "runs",
                        stream=stream)
    t0 = time.perf_counter()
    if todo:
        if not scheduler:
            warm_up()
        for i, res in run_jobs(run_chunk, todo, workers=workers, scheduler=scheduler):
            job = todo[i]
            if res["trace"] is not None:
                store.write_trace(res["trace"], {"patient": TRACE_PATIENT})
            store.write_chunk(job["key"], res["rows"], job["patients"])
            progress.update(per_patient * len(job["patients"]))
    wall = time.perf_counter() - t0
    native = native_table(config)
    results = sort_results(store.collect([j["key"] for j in jobs]), config)
    check_unique_runs(results, store.root)       # before any output is replaced
    results = add_derived(results, native, lvedp_setpoint_controllers(config.controllers))
    board = leaderboard(results, config.controllers, config.scenarios, weights)
    # the leaderboard's pump axis: whose pump every rank is on (--pump)
    board.insert(0, "pump", nominal_patient(config.preset, config.pump).pump.name)
    sensitivity = weight_sensitivity(board, {**WEIGHT_SETS, "this run": weights})
    root = store.root
    paths = {"results": store.write_results(results)}
    for name, frame in (("results_csv", results), ("native", native), ("leaderboard", board),
                        ("leaderboard_weights", sensitivity)):
        path = root / ("results.csv" if name == "results_csv" else f"{name}.csv")
        paths[name] = write_csv(frame, path)
    n_runs = per_patient * sum(len(j["patients"]) for j in todo)
    timing = {"wall_s": round(wall, 2), "runs_computed": n_runs, "runs_total": len(results),
              "workers": workers, "scheduler": scheduler}
    return CompareRun(config, store, results, native, board, timing, paths, weights,
                      sensitivity)


#: Runs a benchmark worker holds at once: the patient's trunk, a controller's run to the
#: onset and its branches.
COMPARE_RUNS_PER_PROCESS = 4


def check_compare(config: CompareConfig, processes: int = 1) -> None:
    """Refuse up front, before any folder is made, a benchmark that cannot run or cannot fit
    in memory (one line each)."""
    check_run_memory(config.protocol.duration_s, "duration",
                     runs=COMPARE_RUNS_PER_PROCESS * processes)
    if not any(Scenario.load(s).changes for s in config.scenarios):
        raise InputError(f"scenarios: {', '.join(config.scenarios)} change nothing, so the "
                         "controllers would have no change to respond to; add a challenge "
                         "scenario (baseline may join them as the no-change reference)")
    for label in config.controllers:
        check_controller(create(label, update=config.protocol.update,
                                **config.controller_settings.get(label, {})), label)


#: Mansouri et al. 2015 (PLoS ONE 10:e0121413), abstract: (scenario, controller, quantity,
#: published value).  "pulsatility" stands for their pulsatility controller.
MANSOURI_2015 = (
    ("rest-exercise", "starling-preload", "pump_flow_change_percent", 54.0),
    ("rest-exercise", "pulsatility", "pump_flow_change_percent", 5.0),
    ("haemorrhage", "starling-preload", "lvedp_final_mmHg", 4.9),
    ("haemorrhage", "pulsatility", "lvedp_final_mmHg", 0.4),
    ("haemorrhage", "constant", "lvedp_final_mmHg", 0.2),
    ("haemorrhage", "starling-preload", "map_final_mmHg", 84.0),
    ("contractility-loss", "starling-preload", "pump_flow_final_l_min", 5.22),
    ("contractility-loss", "starling-preload", "lvedp_final_mmHg", 8.0),
    ("contractility-loss", "pulsatility", "pump_flow_final_l_min", 2.4),
    ("contractility-loss", "pulsatility", "lvedp_final_mmHg", 16.0),
    ("contractility-loss", "pulsatility", "map_final_mmHg", 55.0),
)


def mansouri_comparison(preset: str = "hf", gains: str = "rule",
                        extra_scenarios=("exercise-vigorous",)) -> pd.DataFrame:
    """Mansouri et al. 2015's published numbers beside vadlab's, on the nominal patient of
    ``preset`` (final 20 s of the run; the pump-flow change is final vs the 20 s before the
    onset).  Also reports the speed change and the pre-challenge values, and the same
    quantities for ``extra_scenarios`` (no published value)."""
    scenarios = ["rest-exercise", "haemorrhage", "contractility-loss", *extra_scenarios]
    cfg = make_config(patients=1, scenarios=",".join(scenarios),
                      controllers="constant,starling-preload,pulsatility", preset=preset,
                      gains=gains)
    rows, _ = simulate_patient(cfg, 0, benchmark_controllers(cfg))
    ours = {}
    for r in rows:
        r = dict(r)
        r["pump_flow_change_percent"] = 100.0 * (r["pump_flow_final_l_min"]
                                                 / r["pump_flow_pre_l_min"] - 1.0)
        r["speed_change_rpm"] = r["speed_final_rpm"] - r["speed_pre_rpm"]
        ours[r["scenario"], r["controller"]] = r
    published = {(s, c, q): v for s, c, q, v in MANSOURI_2015}
    out = []
    quantities = ("pump_flow_change_percent", "speed_change_rpm", "pump_flow_pre_l_min",
                  "pump_flow_final_l_min", "lvedp_pre_mmHg", "lvedp_final_mmHg",
                  "map_final_mmHg")
    for (s, c), r in ours.items():
        for q in quantities:
            out.append({"scenario": s, "controller": c, "quantity": q,
                        "published": published.get((s, c, q), np.nan), "vadlab": r[q]})
    return pd.DataFrame(out)


def make_config(patients: int = 20, scenarios="challenge", controllers="all",
                sensors: str = "all", preset: str = DEFAULT_PRESET, seed: int = 1,
                noise_variance: float = 0.0, gains: str = "rule",
                protocol: Protocol | None = None, chunk_patients: int = 1,
                controller_budget_s: float = DEFAULT_CALL_BUDGET_S,
                pump: str | None = None) -> CompareConfig:
    """A validated :class:`CompareConfig` with the controllers' settings resolved (checked
    up front: :func:`check_compare`)."""
    if isinstance(patients, bool) or not isinstance(patients, int) or patients < 1:
        raise InputError(f"patients: must be a positive integer, got {show(patients)}")
    if isinstance(chunk_patients, bool) or not isinstance(chunk_patients, int) \
            or chunk_patients < 1:
        raise InputError(f"chunk-patients: must be a positive integer, got {show(chunk_patients)}")
    if not (isinstance(noise_variance, (int, float)) and math.isfinite(noise_variance)
            and noise_variance >= 0):
        raise InputError(f"noise-variance: must be >= 0, got {show(noise_variance)}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"seed: must be a non-negative integer, got {show(seed)}")
    patient = nominal_patient(preset, pump)          # raises for an unknown preset or pump
    for s in resolve_scenarios(scenarios):           # a scenario the model cannot express
        Scenario.load(s).check_model(patient.model)
    (protocol or Protocol()).for_pump(patient)       # speeds given must fit the pump
    names = resolve_controllers(controllers, sensors)
    config = CompareConfig(patients=patients, scenarios=tuple(resolve_scenarios(scenarios)),
                           controllers=names, sensors=sensors, preset=preset, pump=pump,
                           seed=int(seed),
                           noise_variance=float(noise_variance), gains=gains,
                           protocol=protocol or Protocol(), chunk_patients=chunk_patients,
                           controller_budget_s=check_budget(controller_budget_s,
                                                            "controller-budget"))
    check_compare(config)      # before the gains are identified (a run of its own)
    settings, sens = rule_settings(config)
    return replace(config, controller_settings=settings, sensitivities=sens)


__all__ = ["MANSOURI_2015", "mansouri_comparison", "CompareConfig", "CompareRun", "CompareStore",
           "DEFAULT_WEIGHTS", "EXERCISE_SCENARIOS", "LEADERBOARD_METRICS", "OBJECTIVES",
           "REFERENCE_CONTROLLER", "SENSOR_SETS", "WEIGHT_SETS", "check_compare",
           "check_weights", "describe_weights", "parse_weights", "weight_sensitivity",
           "add_derived", "gains_by_rule", "identify_sensitivities", "leaderboard",
           "make_config", "native_table", "patient_params", "resolve_controllers",
           "run_chunk", "run_compare", "signals_of", "simulate_patient"]

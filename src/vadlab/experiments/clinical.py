"""A patient read as a clinician reads a catheter report: measurements and clinical checks.

One patient (a :class:`~vadlab.model.parameters.ParameterSet` on its pump, through
:class:`vadlab.Simulation`, open loop) is measured under the conditions of the published
references in ``data/clinical/references.toml`` (:func:`load_references`), and each
reference becomes a :class:`ClinicalCheck`: the model's value beside the reference's
range, spread and source, in range or not, scored or not, and whether the reference was a
calibration target or an out-of-sample check.

Conditions (each a function returning named values; the indices are those of
:func:`vadlab.experiments.hemodynamics.catheter_indices`, averaged over ``n_beats`` beats
after ``settle_s`` seconds):

``pre_implant``  the pump out of the circuit (:func:`pre_implant`)
``on_support``   at the pump's nominal speed, at rest (:func:`on_support`)
``implant``      on support minus before implant: ``delta_co_l_min``, ``delta_map_mmHg``,
                 ``delta_pulse_pressure_mmHg`` (:func:`implant_change`)
``ramp``         a speed ramp of :data:`RAMP_SETTINGS` equally spaced speeds over the pump's
                 ``[speed_min_rpm, speed_max_rpm]`` (the most settings of Uriel et al.
                 2016), each settled from the previous one, stopped at the first setting
                 with suction (as the clinical ramp is): per-setting series and their
                 least-squares slopes per step (``pcwp_per_step_mmHg``, ``co_per_step_l_min``,
                 ``cvp_per_step_mmHg``, ``map_per_step_mmHg``, ``lvedd_per_step_cm``) and
                 changes from the first to the last setting (``*_total``) (:func:`speed_ramp`)
``exercise``     the ``rest-exercise`` scenario at the nominal speed, from the settled
                 patient: the values after the response and their changes from rest
                 (``delta_*``) (:func:`scenario_response`)
``tilt``         the ``postural`` scenario (head-up tilt: 300 mL leave the heart), the same way
``suction``      suction onset: the speed ramp continued from the nominal speed upwards in
                 ramp steps to the pump's speed limit, stopped at the first suction; and
                 the same after the ``haemorrhage`` scenario; for each the onset speed, the
                 mean LAP at onset and the lowest mean LAP reached without suction
                 (:func:`suction_onset`)

A reference's range follows from its rule (:data:`RULES`; the file's header explains
them): mean +- k SD (k = the file's ``sd_multiple``, 1), the pooled mean +- SD of a
two-group table, a threshold, or a band.  Only *scored* references count as passed or
failed; a reference that could not be verified at its source is printed and never scored.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from vadlab.blocks.signals import Beat, Ch
from vadlab.engine.simulation import Simulation
from vadlab.errors import InputError, show
from vadlab.experiments.hemodynamics import catheter_indices
from vadlab.io import read_toml
from vadlab.model.parameters import DEFAULT_PRESET, ParameterSet
from vadlab.scenarios.scenario import Scenario

#: Rules that turn a reference's numbers into its range (see the data file's header).
RULES = ("mean_sd", "pooled_mean_sd", "at_least", "at_most", "above", "below", "within")
#: Where a value was read.
VERIFIED = ("primary", "abstract", "secondary", "criterion", "unverified")
#: What a reference was to the patient: a calibration target, an out-of-sample check, or
#: not yet decided (issue 20 part A decides).
ROLES = ("target", "check", "unassigned")
#: The conditions :func:`measure_patient` can run, in report order.
CONDITIONS = ("pre_implant", "on_support", "implant", "ramp", "exercise", "tilt", "suction")
#: Speed settings of the ramp (8 equal steps over the pump's range): the most settings of
#: the hemodynamic ramp study (Uriel et al. 2016: "up to 9 speed settings").
RAMP_SETTINGS = 9

_REF_KEYS = {"label", "measure", "unit", "rule", "mean", "sd", "n", "groups", "value", "low",
             "high", "spread", "published", "population", "source", "verified", "scored",
             "role", "note", "if_low", "if_high", "baseline_mean", "baseline_sd", "after_mean",
             "after_sd"}


def references_path() -> Path:
    return Path(str(resources.files("vadlab") / "data" / "clinical" / "references.toml"))


@dataclass(frozen=True)
class Reference:
    """One published reference value and the range a model value is judged against."""

    name: str
    label: str
    measure: str                 # "<condition>.<index>"
    unit: str
    rule: str
    low: float                   # -inf: no lower bound
    high: float                  # +inf: no upper bound
    center: float                # the published mean (pooled), threshold or band middle
    sd: float                    # the published (pooled) SD; NaN if none
    strict: bool                 # "above"/"below": the bound itself is out of range
    spread: str
    published: str
    population: str
    source: str                  # key of the file's [sources]
    citation: str
    verified: str
    scored: bool
    role: str
    note: str = ""
    if_low: str = ""
    if_high: str = ""
    #: published values before / after the change of a response reference (figures only)
    baseline: tuple | None = None
    after: tuple | None = None

    @property
    def condition(self) -> str:
        return self.measure.split(".", 1)[0]

    @property
    def index(self) -> str:
        return self.measure.split(".", 1)[1]

    def contains(self, value: float) -> bool:
        """True if ``value`` is finite and in this reference's range."""
        if value is None or not math.isfinite(value):
            return False
        if self.strict:
            return self.low < value < self.high
        return self.low <= value <= self.high

    def range_text(self) -> str:
        lo, hi = self.low, self.high
        if self.rule in ("mean_sd", "pooled_mean_sd"):
            return f"{lo:.3g} to {hi:.3g} (mean {self.center:.3g} +- {self.sd:.2g} SD)"
        if math.isinf(lo):
            return f"{'<' if self.strict else '<='} {hi:g}"
        if math.isinf(hi):
            return f"{'>' if self.strict else '>='} {lo:g}"
        return f"{lo:g} to {hi:g}"


def pooled(groups) -> tuple[float, float, int]:
    """Mean, SD (ddof 1) and size of the union of groups given as (n, mean, sd)."""
    n = np.array([g[0] for g in groups], dtype=float)
    m = np.array([g[1] for g in groups], dtype=float)
    s = np.array([g[2] for g in groups], dtype=float)
    total = n.sum()
    mean = float((n * m).sum() / total)
    ss = ((n - 1.0) * s ** 2).sum() + (n * (m - mean) ** 2).sum()
    return mean, float(math.sqrt(ss / (total - 1.0))), int(total)


def _number(doc, key, where) -> float:
    v = doc.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}.{key}: expected a finite number, got {show(v)}")
    return float(v)


def _text(doc, key, where, required=True) -> str:
    v = doc.get(key, None if required else "")
    if not isinstance(v, str) or (required and not v):
        raise InputError(f"{where}.{key}: expected a text, got {show(v)}")
    return v


def _reference(name: str, doc: dict, sources: dict, k: float, where: str) -> Reference:
    extra = set(doc) - _REF_KEYS
    if extra:
        raise InputError(f"{where}: unknown key(s) {', '.join(sorted(extra))}")
    rule = _text(doc, "rule", where)
    if rule not in RULES:
        raise InputError(f"{where}.rule: {rule!r} is not one of {', '.join(RULES)}")
    measure = _text(doc, "measure", where)
    cond = measure.split(".", 1)[0]
    if "." not in measure or cond not in CONDITIONS:
        raise InputError(f"{where}.measure: {measure!r} is not '<condition>.<index>' with a "
                         f"condition of {', '.join(CONDITIONS)}")
    sd, strict = float("nan"), False
    if rule == "mean_sd":
        center, sd = _number(doc, "mean", where), _number(doc, "sd", where)
        low, high = center - k * sd, center + k * sd
    elif rule == "pooled_mean_sd":
        groups = doc.get("groups")
        if not isinstance(groups, list) or len(groups) < 2:
            raise InputError(f"{where}.groups: expected two or more groups, got {show(groups)}")
        rows = [(_number(g, "n", f"{where}.groups[{i}]"), _number(g, "mean", f"{where}.groups[{i}]"),
                 _number(g, "sd", f"{where}.groups[{i}]")) for i, g in enumerate(groups)]
        center, sd, _ = pooled(rows)
        low, high = center - k * sd, center + k * sd
    elif rule in ("at_least", "above"):
        center = _number(doc, "value", where)
        low, high, strict = center, math.inf, rule == "above"
    elif rule in ("at_most", "below"):
        center = _number(doc, "value", where)
        low, high, strict = -math.inf, center, rule == "below"
    else:
        low, high = _number(doc, "low", where), _number(doc, "high", where)
        if not low < high:
            raise InputError(f"{where}.low: must be below high ({low:g} >= {high:g})")
        center = 0.5 * (low + high)
    if sd == sd and sd <= 0.0:
        raise InputError(f"{where}.sd: must be > 0, got {sd:g}")
    source = _text(doc, "source", where)
    if source not in sources:
        raise InputError(f"{where}.source: {source!r} is not a key of [sources]")
    verified = _text(doc, "verified", where)
    if verified not in VERIFIED:
        raise InputError(f"{where}.verified: {verified!r} is not one of {', '.join(VERIFIED)}")
    scored = doc.get("scored")
    if not isinstance(scored, bool):
        raise InputError(f"{where}.scored: expected true or false, got {show(scored)}")
    if scored and verified in ("unverified", "secondary"):
        raise InputError(f"{where}.scored: a {verified} value is never scored")
    role = _text(doc, "role", where)
    if role not in ROLES:
        raise InputError(f"{where}.role: {role!r} is not one of {', '.join(ROLES)}")
    return Reference(
        name=name, label=_text(doc, "label", where), measure=measure,
        unit=_text(doc, "unit", where), rule=rule, low=low, high=high, center=center, sd=sd,
        strict=strict, spread=_text(doc, "spread", where),
        published=_text(doc, "published", where), population=_text(doc, "population", where),
        source=source, citation=sources[source].get("citation", source), verified=verified,
        scored=scored, role=role, note=_text(doc, "note", where, False),
        if_low=_text(doc, "if_low", where, False), if_high=_text(doc, "if_high", where, False),
        baseline=_pair(doc, "baseline", where), after=_pair(doc, "after", where))


def _pair(doc, prefix, where):
    """``(mean, sd)`` of ``<prefix>_mean`` / ``<prefix>_sd``, or None if absent."""
    if f"{prefix}_mean" not in doc and f"{prefix}_sd" not in doc:
        return None
    return (_number(doc, f"{prefix}_mean", where), _number(doc, f"{prefix}_sd", where))


def load_references(path: str | Path | None = None) -> dict[str, Reference]:
    """The references of ``path`` (default: the shipped table), in file order, validated
    (one-line :class:`~vadlab.errors.InputError` naming the entry and field)."""
    path = references_path() if path is None else Path(path)
    doc = read_toml(path, "clinical reference file", {"meta", "sources", "reference"})
    meta, sources, refs = doc.get("meta", {}), doc.get("sources", {}), doc.get("reference", {})
    k = _number(meta, "sd_multiple", f"{path.name}: meta")
    if not k > 0:
        raise InputError(f"{path.name}: meta.sd_multiple: must be > 0, got {k:g}")
    if not isinstance(refs, dict) or not refs:
        raise InputError(f"{path.name}: no [reference.<name>] tables")
    return {name: _reference(name, entry, sources, k, f"{path.name}: reference.{name}")
            for name, entry in refs.items()}


def reference_meta(path: str | Path | None = None) -> dict:
    """The file's ``[meta]`` table (body surface area, notes)."""
    path = references_path() if path is None else Path(path)
    return dict(read_toml(path, "clinical reference file",
                          {"meta", "sources", "reference"}).get("meta", {}))


# ------------------------------------------------------------------------ measurement

@dataclass(frozen=True)
class ClinicalSettings:
    """How a patient is measured.

    Attributes
    ----------
    settle_s : float
        Time simulated before averaging, at every condition and ramp setting (s).
    n_beats : int
        Beats averaged.
    bsa_m2 : float or None
        Body surface area of the cardiac and stroke-work indices (None: the reference
        file's ``meta.body_surface_area_m2``).
    ramp_settings : int
        Speed settings of the ramp over the pump's range.
    exercise, tilt, haemorrhage : str
        Scenario names (``data/scenarios``) of the exercise, head-up tilt and haemorrhage.
    response_s : float or None
        Time after a scenario's onset before its response is averaged (None: six of its
        longest time constant, at least 60 s).
    """

    settle_s: float = 60.0
    n_beats: int = 10
    bsa_m2: float | None = None
    ramp_settings: int = RAMP_SETTINGS
    exercise: str = "rest-exercise"
    tilt: str = "postural"
    haemorrhage: str = "haemorrhage"
    response_s: float | None = None

    def __post_init__(self):
        for name in ("settle_s",):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name}: must be > 0 s, got {show(v)}")
        if not (isinstance(self.n_beats, int) and self.n_beats >= 2):
            raise InputError(f"beats: must be an integer >= 2, got {show(self.n_beats)}")
        if not (isinstance(self.ramp_settings, int) and self.ramp_settings >= 3):
            raise InputError(f"ramp_settings: must be an integer >= 3, got "
                             f"{show(self.ramp_settings)}")
        if self.bsa_m2 is not None and not (math.isfinite(self.bsa_m2) and self.bsa_m2 > 0):
            raise InputError(f"bsa: must be a positive area in m^2, got {show(self.bsa_m2)}")

    def bsa(self) -> float:
        return float(self.bsa_m2 if self.bsa_m2 is not None
                     else reference_meta()["body_surface_area_m2"])


def _patient(patient, pump=None) -> ParameterSet:
    params = ParameterSet.preset(patient) if isinstance(patient, str) else patient
    if not isinstance(params, ParameterSet):
        raise InputError(f"patient: expected a ParameterSet or a preset name, got {patient!r}")
    return params if pump is None else params.with_pump(pump)


def _run_span(params: ParameterSet, settings: ClinicalSettings, span_s: float) -> float:
    """Run length that holds ``span_s`` seconds plus the averaged beats (with margin for a
    heart rate that changes: a reflex may raise it, never above twice the resting rate
    in the conditions measured here; a reflex that slows it, to its longest beat)."""
    return span_s + (settings.n_beats + 3) * params.model.longest_heart_period(params)


def _settle(params, settings, rpm, pump_on=True, x0=None, scenario="baseline",
            span_s=None):
    """``(indices, result)`` of ``params`` at constant ``rpm`` after ``span_s`` (default
    ``settle_s``); a scenario starts at t = 0 of this run."""
    span = settings.settle_s if span_s is None else span_s
    res = Simulation(params, scenario, preload=None, speed_rpm=rpm if pump_on else 0.0,
                     pump_on=pump_on, duration_s=_run_span(params, settings, span),
                     onset_s=0.0 if scenario != "baseline" else 1e9, x0=x0).run()
    return catheter_indices(res, n_beats=settings.n_beats, after_s=span,
                            bsa_m2=settings.bsa()), res


def pre_implant(patient, settings: ClinicalSettings = ClinicalSettings()) -> dict:
    """Catheter indices with the pump out of the circuit (before implant)."""
    return _settle(_patient(patient), settings, 0.0, pump_on=False)[0]


def on_support(patient, settings: ClinicalSettings = ClinicalSettings(),
               rpm: float | None = None) -> dict:
    """Catheter indices at ``rpm`` (default: the pump's nominal speed), at rest."""
    params = _patient(patient)
    rpm = params.pump.nominal_speed_rpm if rpm is None else rpm
    return _settle(params, settings, rpm)[0]


def implant_change(pre: dict, sup: dict) -> dict:
    """What the implant changes: on support minus before implant."""
    return {"delta_co_l_min": sup["co_l_min"] - pre["co_l_min"],
            "delta_map_mmHg": sup["map_mmHg"] - pre["map_mmHg"],
            "delta_pulse_pressure_mmHg": sup["pulse_pressure_mmHg"] - pre["pulse_pressure_mmHg"]}


def ramp_speeds(pump, n_settings: int = RAMP_SETTINGS) -> np.ndarray:
    """``n_settings`` equally spaced speeds over the pump's ``[speed_min_rpm,
    speed_max_rpm]`` (``pump``: a pump block or a ParameterSet)."""
    pump = pump.pump if isinstance(pump, ParameterSet) else pump
    return np.linspace(pump.speed_min_rpm, pump.speed_max_rpm, n_settings)


def _slope(y) -> float:
    """Least-squares slope of ``y`` against its step index (NaN with fewer than 2 points)."""
    y = np.asarray(y, dtype=float)
    if len(y) < 2:
        return float("nan")
    return float(np.polyfit(np.arange(len(y), dtype=float), y, 1)[0])


#: ramp series name -> catheter index
_RAMP_SERIES = {"pcwp_mmHg": "pcwp_mmHg", "cvp_mmHg": "rap_mmHg", "map_mmHg": "map_mmHg",
                "co_l_min": "co_l_min", "pump_flow_l_min": "pump_flow_l_min",
                "lvedd_cm": "lvedd_cm", "pa_systolic_mmHg": "pa_systolic_mmHg",
                "rap_mmHg": "rap_mmHg", "svr_dyn_s_cm5": "svr_dyn_s_cm5",
                "hr_bpm": "hr_bpm", "suction_fraction": "suction_fraction"}


def speed_ramp(patient, settings: ClinicalSettings = ClinicalSettings()) -> dict:
    """The hemodynamic ramp (module docstring): series per setting, slopes and totals.

    Returns ``speeds_rpm`` (the settings measured), the series of :data:`_RAMP_SERIES`
    (lists, one value per setting), ``suction_rpm`` (the first setting with suction, NaN if
    none: the ramp stops there and the slopes use the settings before it),
    ``<series>_per_step`` slopes and ``<series>_total`` changes (last - first setting).
    """
    params = _patient(patient)
    speeds = ramp_speeds(params, settings.ramp_settings)
    series = {k: [] for k in _RAMP_SERIES}
    used, suction_rpm, x = [], float("nan"), None
    for rpm in speeds:
        idx, res = _settle(params, settings, float(rpm), x0=x)
        x = res.final_state
        if idx["suction_fraction"] > 0.0:
            suction_rpm = float(rpm)
            break
        used.append(float(rpm))
        for k, i in _RAMP_SERIES.items():
            series[k].append(float(idx[i]))
    out = {"speeds_rpm": used, "suction_rpm": suction_rpm,
           "step_rpm": float(speeds[1] - speeds[0]), **series}
    for name, short in (("pcwp_mmHg", "pcwp"), ("cvp_mmHg", "cvp"), ("map_mmHg", "map"),
                        ("co_l_min", "co"), ("pump_flow_l_min", "pump_flow"),
                        ("lvedd_cm", "lvedd"), ("svr_dyn_s_cm5", "svr"), ("hr_bpm", "hr")):
        unit = name[len(short):]                      # "_mmHg", "_l_min", "_cm", ...
        y = series[name]
        out[f"{short}_per_step{unit}"] = _slope(y)
        out[f"{short}_total{unit}"] = float(y[-1] - y[0]) if len(y) >= 2 else float("nan")
    return out


def response_time(scenario: Scenario) -> float:
    """Seconds after a scenario's onset before its response is taken as settled: six of
    its longest first-order time constant (99.75 % of the change), at least 60 s."""
    taus = [c.tau for c in scenario.changes if c.response == "first-order"]
    return max([60.0] + [6.0 * t for t in taus])


_DELTA_KEYS = ("co_l_min", "pump_flow_l_min", "map_mmHg", "hr_bpm", "pcwp_mmHg", "rap_mmHg",
               "mean_pap_mmHg", "pa_systolic_mmHg", "pa_diastolic_mmHg", "lvedd_cm",
               "aortic_valve_open_fraction", "suction_fraction", "svr_dyn_s_cm5")


def scenario_response(patient, scenario: str, settings: ClinicalSettings = ClinicalSettings(),
                      rpm: float | None = None, rest: tuple | None = None) -> dict:
    """The settled patient at ``rpm`` (default nominal) before and after ``scenario``.

    Returns the catheter indices after the response (``settings.response_s`` after the
    onset, default :func:`response_time`), ``rest_<index>`` before it and ``delta_<index>``
    for the indices of :data:`_DELTA_KEYS`.  ``rest`` is an ``(indices, result)`` pair of
    the settled patient to start from (saves a run).
    """
    params = _patient(patient)
    rpm = params.pump.nominal_speed_rpm if rpm is None else rpm
    scen = Scenario.load(scenario)
    rest_idx, rest_res = rest if rest is not None else _settle(params, settings, rpm)
    span = settings.response_s if settings.response_s is not None else response_time(scen)
    after, _ = _settle(params, settings, rpm, x0=rest_res.final_state, scenario=scen.name,
                       span_s=span)
    return {**after, **{f"rest_{k}": v for k, v in rest_idx.items()},
            **{f"delta_{k}": after[k] - rest_idx[k] for k in _DELTA_KEYS},
            "scenario": scen.name, "response_s": span}


def _beat_series(res, after_s: float = 0.0):
    """``(mean LAP, suction flag)`` of each complete beat starting after ``after_s``."""
    b = res.beats
    b = b[np.isfinite(b[:, Beat.ESV]) & (b[:, Beat.ONSET_TIME] >= after_s)]
    t, lap = res.time, res.channels[:, Ch.P_LA]
    means = np.array([lap[(t >= a) & (t < a + p)].mean()
                      for a, p in zip(b[:, Beat.ONSET_TIME], b[:, Beat.PERIOD])])
    return means, b[:, Beat.SUCTION] > 0.0


def _upward_ramp(params, settings, x0, lowest: float, start_rpm: float) -> dict:
    """From ``start_rpm`` upwards in ramp steps to the pump's speed limit, stopped at the
    first setting with suction.  ``lowest`` is the lowest suction-free mean LAP so far."""
    pump = params.pump
    step = (pump.speed_max_rpm - pump.speed_min_rpm) / (settings.ramp_settings - 1)
    n = int(math.floor((pump.speed_limit_rpm - start_rpm) / step + 1e-9))
    onset, lap_onset, x = float("nan"), float("nan"), x0
    for rpm in start_rpm + step * np.arange(1, n + 1):
        idx, res = _settle(params, settings, float(rpm), x0=x)
        x = res.final_state
        if idx["suction_fraction"] > 0.0:
            onset, lap_onset = float(rpm), idx["pcwp_mmHg"]
            break
        lowest = min(lowest, idx["pcwp_mmHg"])
    return {"onset_rpm": onset, "lap_at_onset_mmHg": lap_onset,
            "lowest_lap_without_suction_mmHg": lowest}


def suction_onset(patient, settings: ClinicalSettings = ClinicalSettings(),
                  rest: tuple | None = None) -> dict:
    """Suction onset in a speed ramp and after a haemorrhage (module docstring).

    Keys ``ramp_*`` and ``haemorrhage_*``: ``onset_rpm`` (NaN: no suction up to the pump's
    speed limit; the nominal speed itself if the patient sucks there),
    ``lap_at_onset_mmHg`` and ``lowest_lap_without_suction_mmHg`` (the lowest mean LAP of
    the suction-free settings, or beats of the haemorrhage before the first suction; NaN
    if the patient sucks from the start).
    """
    params = _patient(patient)
    nominal = params.pump.nominal_speed_rpm
    rest_idx, rest_res = rest if rest is not None else _settle(params, settings, nominal)
    out = {}
    if rest_idx["suction_fraction"] > 0.0:
        ramp = {"onset_rpm": nominal, "lap_at_onset_mmHg": rest_idx["pcwp_mmHg"],
                "lowest_lap_without_suction_mmHg": float("nan")}
    else:
        ramp = _upward_ramp(params, settings, rest_res.final_state, rest_idx["pcwp_mmHg"],
                            nominal)
    out.update({f"ramp_{k}": v for k, v in ramp.items()})
    # the haemorrhage at the nominal speed, beat by beat, then the same ramp
    scen = Scenario.load(settings.haemorrhage)
    span = settings.response_s if settings.response_s is not None else response_time(scen)
    idx, res = _settle(params, settings, nominal, x0=rest_res.final_state, scenario=scen.name,
                       span_s=span)
    laps, sucking = _beat_series(res)
    if sucking.any():
        first = int(np.argmax(sucking))
        hem = {"onset_rpm": nominal, "lap_at_onset_mmHg": float(laps[first]),
               "lowest_lap_without_suction_mmHg":
                   float(laps[:first].min()) if first else float("nan")}
    else:
        hem = _upward_ramp(params, settings, res.final_state, float(laps.min()), nominal)
    out.update({f"haemorrhage_{k}": v for k, v in hem.items()})
    out["haemorrhage_scenario"] = scen.name
    return out


def measure_patient(patient, settings: ClinicalSettings = ClinicalSettings(), *, pump=None,
                    conditions=None) -> dict[str, dict]:
    """Every condition of :data:`CONDITIONS` (or those named in ``conditions``) for one
    patient: ``{condition: {name: value}}`` (module docstring)."""
    params = _patient(patient, pump)
    wanted = CONDITIONS if conditions is None else tuple(conditions)
    unknown = [c for c in wanted if c not in CONDITIONS]
    if unknown:
        raise InputError(f"conditions: unknown {', '.join(unknown)} (choose from "
                         f"{', '.join(CONDITIONS)})")
    out: dict[str, dict] = {}
    nominal = params.pump.nominal_speed_rpm
    rest = None
    if {"on_support", "implant", "exercise", "tilt", "suction"} & set(wanted):
        rest = _settle(params, settings, nominal)
        out["on_support"] = rest[0]
    if {"pre_implant", "implant"} & set(wanted):
        out["pre_implant"] = _settle(params, settings, 0.0, pump_on=False)[0]
    if "implant" in wanted:
        out["implant"] = implant_change(out["pre_implant"], out["on_support"])
    if "ramp" in wanted:
        out["ramp"] = speed_ramp(params, settings)
    if "exercise" in wanted:
        out["exercise"] = scenario_response(params, settings.exercise, settings, rest=rest)
    if "tilt" in wanted:
        out["tilt"] = scenario_response(params, settings.tilt, settings, rest=rest)
    if "suction" in wanted:
        out["suction"] = suction_onset(params, settings, rest=rest)
    return {c: out[c] for c in CONDITIONS if c in out and c in wanted}


# ------------------------------------------------------------------------------ checks

@dataclass(frozen=True)
class ClinicalCheck:
    """A model value beside one clinical reference.

    ``in_range`` is whether the value lies in the reference's range; ``scored`` whether it
    counts in the pass/fail tally (an unverified reference never does); ``role`` whether
    the reference was a calibration ``target`` (in range by construction: no evidence),
    an out-of-sample ``check``, or ``unassigned``; ``cause`` says, for a value out of
    range, by how much and what usually moves it.
    """

    name: str
    label: str
    measure: str
    value: float
    unit: str
    low: float
    high: float
    center: float
    sd: float
    range: str
    spread: str
    published: str
    population: str
    source: str
    citation: str
    verified: str
    scored: bool
    role: str
    in_range: bool
    note: str = ""
    cause: str = ""

    def as_dict(self) -> dict:
        d = asdict(self)
        for k in ("low", "high", "center", "sd", "value"):
            v = d[k]
            d[k] = None if v is None or not math.isfinite(v) else v
        return d


def _facts(ref: Reference, measurements: dict) -> str:
    """What the measurements themselves say about a value out of range (model facts,
    beside the reference's physiological hint)."""
    m = measurements.get(ref.condition, {})
    if ref.condition in ("exercise", "tilt"):
        facts = []
        if m.get("delta_hr_bpm") == 0.0:
            facts.append("heart rate identical before and after (nothing acted on it)")
        if "delta_map_mmHg" in m:
            facts.append(f"MAP {m['delta_map_mmHg']:+.1f} mmHg, SVR "
                         f"{m['delta_svr_dyn_s_cm5']:+.0f} dyn*s/cm^5, pump flow "
                         f"{m['delta_pump_flow_l_min']:+.2f} L/min")
        return "; ".join(facts)
    if ref.condition == "ramp" and "svr_total_dyn_s_cm5" in m:
        return (f"over the ramp ({m['speeds_rpm'][0]:.0f}-{m['speeds_rpm'][-1]:.0f} rpm) SVR "
                f"{m['svr_total_dyn_s_cm5']:+.0f} dyn*s/cm^5, HR {m['hr_total_bpm']:+.1f} bpm")
    if ref.condition == "suction":
        key = "ramp" if ref.index.startswith("ramp") else "haemorrhage"
        onset = m.get(f"{key}_onset_rpm", float("nan"))
        return ("no suction up to the pump's speed limit" if not math.isfinite(onset) else
                f"suction began at {onset:.0f} rpm with mean LAP "
                f"{m[f'{key}_lap_at_onset_mmHg']:.1f} mmHg")
    return ""


def _cause(ref: Reference, value: float, measurements: dict | None = None) -> str:
    facts = _facts(ref, measurements or {})
    if value is None or not math.isfinite(value):
        text = "not measurable (NaN: e.g. the patient sucks from the start, or RAP <= 0)"
        return f"{text}; {facts}" if facts else text
    below = value < ref.low or (ref.strict and value <= ref.low)
    bound = ref.low if below else ref.high
    if value == bound:
        text = f"{value:.3g} {ref.unit} is at the excluded bound of {ref.range_text()}"
    else:
        text = (f"{value:.3g} {ref.unit} is {abs(value - bound):.3g} "
                f"{'below' if below else 'above'} the range {ref.range_text()}")
    if ref.sd == ref.sd:
        text += f" ({abs(value - ref.center) / ref.sd:.1f} SD from the mean)"
    hint = ref.if_low if below else ref.if_high
    return "; ".join(x for x in (text, hint, facts) if x)


def check_roles(roles, references) -> dict:
    """Validate a ``{reference name: role}`` mapping (one-line InputError)."""
    roles = dict(roles or {})
    for name, role in roles.items():
        if name not in references:
            raise InputError(f"roles: unknown reference {name!r} (see "
                             f"data/clinical/references.toml)")
        if role not in ROLES:
            raise InputError(f"roles.{name}: {role!r} is not one of {', '.join(ROLES)}")
    return roles


def evaluate(measurements: dict, references: dict | None = None, roles=None
             ) -> list[ClinicalCheck]:
    """One :class:`ClinicalCheck` per reference whose condition was measured, in the
    reference file's order; ``roles`` (``{name: role}``) overrides the file's roles."""
    references = load_references() if references is None else references
    roles = check_roles(roles, references)
    out = []
    for ref in references.values():
        if ref.condition not in measurements:
            continue
        values = measurements[ref.condition]
        if ref.index not in values:
            raise InputError(f"reference {ref.name}: measure {ref.measure!r} is not a value "
                             f"of the {ref.condition} condition")
        value = float(values[ref.index])
        ok = ref.contains(value)
        out.append(ClinicalCheck(
            name=ref.name, label=ref.label, measure=ref.measure, value=value, unit=ref.unit,
            low=ref.low, high=ref.high, center=ref.center, sd=ref.sd, range=ref.range_text(),
            spread=ref.spread, published=ref.published, population=ref.population,
            source=ref.source, citation=ref.citation, verified=ref.verified,
            scored=ref.scored, role=roles.get(ref.name, ref.role), in_range=ok,
            note=ref.note, cause="" if ok else _cause(ref, value, measurements)))
    return out


def run_checks(patient=DEFAULT_PRESET, settings: ClinicalSettings = ClinicalSettings(), *,
               pump=None, references: dict | None = None, roles=None, conditions=None
               ) -> tuple[list[ClinicalCheck], dict]:
    """Measure one patient and judge it against every reference:
    ``(checks, measurements)`` (:func:`measure_patient`, :func:`evaluate`)."""
    references = load_references() if references is None else references
    roles = check_roles(roles, references)
    if conditions is None:
        conditions = [c for c in CONDITIONS
                      if any(r.condition == c for r in references.values())]
        if "implant" in conditions:
            conditions += [c for c in ("pre_implant", "on_support") if c not in conditions]
    m = measure_patient(patient, settings, pump=pump, conditions=conditions)
    return evaluate(m, references, roles), m


def tally(checks: list[ClinicalCheck]) -> dict:
    """Counts of the scored checks in range, overall and per role."""
    scored = [c for c in checks if c.scored]
    out = {"checks": len(checks), "scored": len(scored),
           "in_range": sum(c.in_range for c in scored),
           "unscored": len(checks) - len(scored)}
    for role in ROLES:
        mine = [c for c in scored if c.role == role]
        out[f"{role}_scored"] = len(mine)
        out[f"{role}_in_range"] = sum(c.in_range for c in mine)
    return out


__all__ = ["CONDITIONS", "ClinicalCheck", "ClinicalSettings", "RAMP_SETTINGS", "ROLES",
           "RULES", "Reference", "VERIFIED", "check_roles", "evaluate", "implant_change",
           "load_references", "measure_patient", "on_support", "pooled", "pre_implant",
           "ramp_speeds", "reference_meta", "references_path", "response_time", "run_checks",
           "scenario_response", "speed_ramp", "suction_onset", "tally"]

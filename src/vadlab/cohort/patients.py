"""Virtual patients: the paper's interpatient and intrapatient variation (section II.E).

For each scenario, the parameters listed for it (Table III by default, or a file written by
``vadlab sensitivity``) are drawn uniformly within +/- ``spread`` (20 %) of their nominal
values.  Patient ``i`` of scenario ``s`` is a pure function of ``(seed, s, i)``: its
random stream is ``numpy.random.default_rng(SeedSequence([seed, crc32(s), i]))``, so it is
the same whatever the worker count, the order of the work or a resume.  Its other streams
(sensor noise, redraws, faults) are declared in :mod:`vadlab.experiments.noise`.

:class:`InclusionRule` states when a drawn patient is physiological at the controller start
(the paper's 3-15 mmHg LVEDP range, no suction, MAP and output ranges); the study's accepted
cohort (:mod:`vadlab.experiments.cohort`) redraws a rejected patient deterministically.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from vadlab.circulation import MODELS
from vadlab.errors import InputError, show
from vadlab.io import read_toml
from vadlab.model.parameters import DEFAULT_MODEL, TABLE1_NAMES, ParameterSet
from vadlab.pumps import PUMPS


def _data_dir() -> Path:
    return Path(str(resources.files("vadlab") / "data" / "cohort"))


def parameter_order(model) -> dict[str, int]:
    """Name -> position over the parameters a cohort of ``model`` may vary: the model's own
    (in its declaration order, Table I's for lim2010), then those of every built-in pump."""
    names = [s.name for s in MODELS.get(model).parameters]
    for pump in PUMPS.builtins:
        names += [s.name for s in PUMPS.get(pump).parameters if s.name not in names]
    return {n: i for i, n in enumerate(names)}


@dataclass(frozen=True)
class PatientParameterSets:
    """Which parameters vary in each scenario, and by how much.

    Attributes
    ----------
    varied : dict of str to tuple of str
        Scenario name -> parameter names (in the model's declaration order: Table I's for
        lim2010).
    spread : float
        Half-width of the uniform draw as a fraction of nominal (0.2 = +/- 20 %).
    source : str
        Where the lists come from.
    model : str
        The circulation model whose parameters the lists name (a file's ``model`` key;
        default ``lim2010``).
    """

    varied: dict
    spread: float = 0.2
    source: str = ""
    model: str = DEFAULT_MODEL
    #: the file's ``[inclusion]`` table (right-side criteria), None: the paper's rule
    inclusion: "InclusionRule | None" = None

    def inclusion_rule(self) -> "InclusionRule":
        """The inclusion rule of this cohort: the paper's, plus the file's right-side
        criteria when it has an ``[inclusion]`` table."""
        return self.inclusion if self.inclusion is not None else InclusionRule()

    @classmethod
    def paper(cls) -> "PatientParameterSets":
        """The paper's Table III (the lim2010 model's published variation)."""
        return cls.from_toml(_data_dir() / "table3.toml")

    @classmethod
    def for_model(cls, model) -> "PatientParameterSets":
        """The shipped variation of ``model``'s parameters (a name or a block): its
        ``cohort_variation`` file in ``vadlab/data/cohort`` (the lim2010 model's is the
        paper's Table III; simaan2009's is vadlab's choice, docs/models.md)."""
        block = MODELS.get(model)
        name = getattr(block, "cohort_variation", "")
        if not name:
            raise InputError(f"patient-parameters: the {block.name} model has no published "
                             "variation of its parameters; give a patient-parameters file")
        return cls.from_toml(_data_dir() / f"{name}.toml")

    #: The top-level keys of a patient-parameters file.
    FILE_KEYS = frozenset({"scenarios", "spread", "source", "model", "inclusion"})

    @classmethod
    def from_toml(cls, path: str | Path) -> "PatientParameterSets":
        """Load ``[scenarios] name = [params...]`` with optional ``spread`` and ``source``."""
        path = Path(path)
        return cls.from_document(read_toml(path, "patient-parameters file", cls.FILE_KEYS),
                                 path)

    @classmethod
    def from_document(cls, doc: dict, path: str | Path) -> "PatientParameterSets":
        """:meth:`from_toml` of a file already read (``doc``: its parsed TOML, ``path``:
        where it came from, for the messages)."""
        path = Path(path)
        spread = doc.get("spread", 0.2)
        if isinstance(spread, bool) or not isinstance(spread, (int, float)) or not 0 < spread < 1:
            raise InputError(f"{path.name}: spread must be in (0, 1), got {show(spread)}")
        scen = doc.get("scenarios")
        if not isinstance(scen, dict) or not scen:
            raise InputError(f"{path.name}: [scenarios] table missing or empty")
        model = doc.get("model", DEFAULT_MODEL)
        if not isinstance(model, str) or model not in MODELS:
            raise InputError(f"{path.name}: model must be a circulation model's name "
                             f"({', '.join(MODELS.names())}), got {show(model)}")
        order = parameter_order(model)
        varied = {}
        for name, plist in scen.items():
            if not isinstance(plist, list) or not all(isinstance(p, str) for p in plist):
                raise InputError(f"{path.name}: scenarios.{name} must be a list of names")
            bad = [p for p in plist if p not in order]
            if bad:
                raise InputError(f"{path.name}: scenarios.{name}: unknown parameter(s) "
                                 f"{', '.join(bad)} of the {model} model")
            varied[name] = tuple(sorted(set(plist), key=order.__getitem__))
        inclusion = (InclusionRule.from_table(doc["inclusion"], path.name)
                     if "inclusion" in doc else None)
        return cls(varied, float(spread), str(doc.get("source", path.name)), model, inclusion)

    def for_scenario(self, scenario: str) -> tuple[str, ...]:
        """Parameters varied in ``scenario`` (InputError if the scenario is not covered)."""
        if scenario not in self.varied:
            raise InputError(f"patient-parameters: no parameter list for scenario {scenario!r} "
                             f"(have {', '.join(self.varied)})")
        return self.varied[scenario]

    def union(self) -> tuple[str, ...]:
        """Every parameter varied in at least one scenario, in the model's order."""
        names = {n for v in self.varied.values() for n in v}
        return tuple(sorted(names, key=parameter_order(self.model).__getitem__))


def scenario_key(scenario: str) -> int:
    """A stable integer for a scenario name (part of every patient's seed)."""
    return zlib.crc32(scenario.encode("utf-8"))


def patient_rng(seed: int, scenario: str, patient: int, stream: int = 0) -> np.random.Generator:
    """The random stream of one patient (stream 0: parameters, 1: sensor noise)."""
    words = [int(seed), scenario_key(scenario), int(patient)]
    if stream:
        words.append(int(stream))
    return np.random.default_rng(np.random.SeedSequence(words))


def draw_factors(seed: int, scenario: str, patient: int, sets: PatientParameterSets,
                 rng: np.random.Generator | None = None) -> dict[str, float]:
    """Multiplicative factors (uniform in [1 - spread, 1 + spread]) of one patient.

    ``rng`` (default: the patient's first stream, :func:`patient_rng`) is the draw to use;
    the study's redraws pass their own stream (:mod:`vadlab.experiments.noise`).
    """
    names = sets.for_scenario(scenario)
    gen = patient_rng(seed, scenario, patient) if rng is None else rng
    u = gen.random(len(names))
    return {n: float(1.0 + sets.spread * (2.0 * ui - 1.0)) for n, ui in zip(names, u)}


def make_patient(base: ParameterSet, seed: int, scenario: str, patient: int,
                 sets: PatientParameterSets, rng: np.random.Generator | None = None
                 ) -> tuple[ParameterSet, dict[str, float]]:
    """Patient ``patient`` of ``scenario``: its parameters and its factors (a one-line
    InputError if ``sets`` name the parameters of another circulation model)."""
    # a variation of a model also draws patients of a model that extends it (a subclass
    # block has every parameter of its parent: Table III varies a lim2010-reflex patient)
    if not issubclass(base.model, MODELS.get(sets.model)):
        raise InputError(f"patient-parameters: the variation of the {sets.model} model "
                         f"({sets.source}) cannot draw patients of the {base.model.name} "
                         f"model ({base.name})")
    factors = draw_factors(seed, scenario, patient, sets, rng)
    return base.scaled(factors, name=f"{base.name}:{scenario}:{patient}"), factors


@dataclass(frozen=True)
class InclusionRule:
    """The paper's inclusion rule, made explicit (section II.E): a patient enters the study
    only if it is physiological when the controller starts.

    The paper sets the target only "if the measured LVEDP is between 3 mmHg to 15 mmHg" and
    calls 3-15 mmHg the normal range; a patient outside it, or already in suction, is not the
    stable supported patient the protocol assumes.  The MAP and total-output ranges exclude
    patients that are hypotensive or hypertensive, or under- or over-perfused, at rest on
    the pump (vadlab's choice; the paper states none): MAP 60-110 mmHg, output (aortic valve
    plus pump) 3.0-8.0 L/min.

    A cohort file may add the right-side criteria (its ``[inclusion]`` table, issue 20; the
    ``clinical`` cohort does, Table III's does not, so the paper's cohort is unchanged):

    * ``rap_below_pa_diastolic``: mean RAP below the mean beat-minimum PA pressure.  RAP
      above PA diastolic pressure means the RV does not raise the pressure above the atrium
      through the cardiac cycle -- the RV failure the inclusion rule exists to exclude;
    * ``pa_systolic_mmHg``: a range of the mean beat-maximum PA pressure (the file states
      its source; the clinical cohort's is the supported patients' published spread).

    Attributes
    ----------
    lvedp_mmHg : tuple of float
        Range of the measured LVEDP at the controller start.
    map_mmHg, output_l_min : tuple of float
        Ranges of mean aortic pressure and total output over ``window_s`` before the start.
    allow_suction : bool
        False rejects a patient with a suction beat in the window.
    window_s : float
        Averaging window before the controller start (s).
    rap_below_pa_diastolic : bool
        True rejects a patient whose mean RAP is not below its PA diastolic pressure.
    pa_systolic_mmHg : tuple of float or None
        Range of PA systolic pressure (None: not checked).
    source : str
        Where the right-side criteria come from (empty for the paper's rule).
    """

    lvedp_mmHg: tuple = (3.0, 15.0)
    map_mmHg: tuple = (60.0, 110.0)
    output_l_min: tuple = (3.0, 8.0)
    allow_suction: bool = False
    window_s: float = 10.0
    rap_below_pa_diastolic: bool = False
    pa_systolic_mmHg: tuple | None = None
    source: str = ""

    #: The keys of a cohort file's ``[inclusion]`` table.
    FILE_KEYS = frozenset({"rap_below_pa_diastolic", "pa_systolic_mmHg", "source"})

    @classmethod
    def from_table(cls, table: dict, where: str) -> "InclusionRule":
        """The paper's rule plus the right-side criteria of a cohort file's ``[inclusion]``
        table (``where`` names the file in the one-line messages)."""
        if not isinstance(table, dict):
            raise InputError(f"{where}: inclusion must be a table, got {show(table)}")
        unknown = set(table) - cls.FILE_KEYS
        if unknown:
            raise InputError(f"{where}: inclusion: unknown key(s) {', '.join(sorted(unknown))} "
                             f"(known: {', '.join(sorted(cls.FILE_KEYS))})")
        below = table.get("rap_below_pa_diastolic", False)
        if not isinstance(below, bool):
            raise InputError(f"{where}: inclusion.rap_below_pa_diastolic must be true or "
                             f"false, got {show(below)}")
        pas = table.get("pa_systolic_mmHg")
        if pas is not None:
            if (not isinstance(pas, list) or len(pas) != 2
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                               and np.isfinite(v) for v in pas) or not pas[0] < pas[1]):
                raise InputError(f"{where}: inclusion.pa_systolic_mmHg must be [low, high] "
                                 f"mmHg with low < high, got {show(pas)}")
            pas = (float(pas[0]), float(pas[1]))
        source = table.get("source", "")
        if (below or pas is not None) and not (isinstance(source, str) and source.strip()):
            raise InputError(f"{where}: inclusion.source must name where the right-side "
                             f"criteria come from")
        return cls(rap_below_pa_diastolic=below, pa_systolic_mmHg=pas, source=str(source))

    @property
    def right_side(self) -> bool:
        """True if the rule checks a right-side criterion."""
        return self.rap_below_pa_diastolic or self.pa_systolic_mmHg is not None

    def reasons(self, lvedp: float, map_mmHg: float, output_l_min: float,
                suction: bool, rap_mmHg: float = np.nan, pa_systolic_mmHg: float = np.nan,
                pa_diastolic_mmHg: float = np.nan) -> list[str]:
        """Why a patient with these values at the controller start is rejected (empty: in).
        The right-side values are needed only when the rule checks them."""
        out = []
        ranges = [("lvedp", lvedp, self.lvedp_mmHg), ("map", map_mmHg, self.map_mmHg),
                  ("output", output_l_min, self.output_l_min)]
        if self.pa_systolic_mmHg is not None:
            ranges.append(("pa_systolic", pa_systolic_mmHg, self.pa_systolic_mmHg))
        for name, value, (lo, hi) in ranges:
            if not np.isfinite(value):
                out.append(f"{name}_missing")
            elif value < lo:
                out.append(f"{name}_low")
            elif value > hi:
                out.append(f"{name}_high")
        if self.rap_below_pa_diastolic:
            if not (np.isfinite(rap_mmHg) and np.isfinite(pa_diastolic_mmHg)):
                out.append("rap_or_pa_diastolic_missing")
            elif not rap_mmHg < pa_diastolic_mmHg:
                out.append("rap_above_pa_diastolic")
        if suction and not self.allow_suction:
            out.append("suction")
        return out


__all__ = ["InclusionRule", "PatientParameterSets", "draw_factors", "make_patient",
           "parameter_order", "patient_rng", "scenario_key", "TABLE1_NAMES"]

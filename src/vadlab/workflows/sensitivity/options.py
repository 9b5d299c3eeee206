"""What determines a sensitivity analysis: :class:`SensitivityOptions` and its validation."""

from __future__ import annotations

import difflib
from dataclasses import asdict, dataclass, field, replace

from vadlab.control.registry import preset_entry
from vadlab.errors import InputError, show
from vadlab.experiments.execution import check_workers
from vadlab.experiments.sizing import BATCH_RUNS, check_run_memory
from vadlab.model.parameters import DEFAULT_PRESET, TABLE1_NAMES
from vadlab.scenarios.protocol import Protocol
from vadlab.scenarios.scenario import PAPER_SCENARIOS, resolve_scenarios
from vadlab.workflows.sensitivity.coefficients import (
    SIGNIFICANCE_THRESHOLD,
    check_perturbation,
)
from vadlab.workflows.study.config import StudyConfig

#: Sensitivity methods of ``vadlab sensitivity``.
METHODS = ("oat", "morris", "sobol")


#: Default sample counts: Morris trajectories, Sobol base samples.
DEFAULT_SAMPLES = {"morris": 10, "sobol": 64}


def check_parameters(names) -> tuple[str, ...]:
    """Validate parameter names against Table I.

    Parameters
    ----------
    names : str or sequence of str or None
        Comma-separated names, a sequence, or None / ``"all"`` for all 43 of Table I.

    Returns
    -------
    tuple of str
        The names in Table I order.

    Raises
    ------
    InputError
        On an unknown name, a repeated name or an empty list.
    """
    if names is None or (isinstance(names, str) and names.strip() in ("", "all")):
        return TABLE1_NAMES
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    names = list(names)
    if not names:
        raise InputError("parameters: empty list")
    for n in names:
        if n not in TABLE1_NAMES:
            close = difflib.get_close_matches(n, TABLE1_NAMES, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise InputError(f"parameters: unknown parameter {n!r}{hint}; "
                             "use the names of Table I, e.g. Eeslvf, Vtotal, lambda_rvf")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"parameters: listed twice: {', '.join(dup)}")
    return tuple(n for n in TABLE1_NAMES if n in set(names))


def check_samples(method: str, samples) -> int | None:
    """Validate the sample count of a method.

    Parameters
    ----------
    method : str
        ``oat`` (takes no sample count), ``morris`` (trajectories, >= 2) or ``sobol``
        (base samples N, a positive power of 2: Saltelli's scheme keeps the balance of
        the Sobol' sequence only for powers of 2).
    samples : int or str or None
        The count; None gives the default of the method.

    Returns
    -------
    int or None

    Raises
    ------
    InputError
        With a message naming the rule.
    """
    if method == "oat":
        if samples is not None:
            raise InputError("samples: --method oat takes no sample count "
                             "(it always runs +/- perturbation of each parameter)")
        return None
    if samples is None:
        return DEFAULT_SAMPLES[method]
    try:
        n = int(str(samples).strip())
    except ValueError:
        raise InputError(f"samples: must be an integer, got {show(samples)}") from None
    if method == "morris" and n < 2:
        raise InputError(f"samples: Morris needs at least 2 trajectories, got {n}")
    if method == "sobol":
        if n < 1:
            raise InputError(f"samples: Sobol needs a positive base sample count N, got {n}")
        if n & (n - 1):
            lo = 1 << (n.bit_length() - 1)
            raise InputError(f"samples: Sobol N must be a power of 2 (Saltelli sampling "
                             f"on a Sobol' sequence), got {n}; try {lo} or {lo * 2}")
    return n


def pid_gains_of(config) -> dict:
    """The PID gains a process uses for ``config`` (its ``pid_gains`` preset).

    Parameters
    ----------
    config : StudyConfig
        The configuration of the runs.

    Returns
    -------
    dict
        ``preset`` (the controller's name), ``kp``, ``ki``, ``kd`` and ``provisional``, as
        read from ``controllers.toml`` by this process.
    """
    name = config.controller_preset("pid")
    entry = preset_entry(name) or {}
    return {"preset": name, **{k: entry[k] for k in ("kp", "ki", "kd") if k in entry},
            "provisional": bool(entry.get("provisional", False))}


@dataclass(frozen=True)
class SensitivityOptions:
    """Everything that determines a sensitivity analysis (execution settings excluded).

    Attributes
    ----------
    method : str
        ``oat``, ``morris`` or ``sobol``.
    scenarios : tuple of str
        Scenario names (default: the six of the paper).
    parameters : tuple of str
        Parameters perturbed (default: the 43 of Table I).
    perturbation : float
        Half-width of the box as a fraction of nominal (paper: 0.2).
    samples : int or None
        Morris trajectories or Sobol base samples N (None for OAT).
    num_levels : int
        Morris grid levels (even; SALib default 4).
    second_order : bool
        Sobol second-order indices (cost N (2D + 2) instead of N (D + 2)).
    seed : int
        Seed of the Morris / Sobol sample and of the bootstrap.
    pid_gains : str
        ``tuned`` or ``paper`` (see :class:`vadlab.workflows.study.config.StudyConfig`).
    preset : str
        Nominal parameter preset.
    pump : str or None
        The pump the parameter sets run on (default: the preset's own).
    protocol : Protocol
        Closed-loop protocol (default: the paper's).
    """

    method: str = "oat"
    scenarios: tuple = PAPER_SCENARIOS
    parameters: tuple = TABLE1_NAMES
    perturbation: float = 0.2
    samples: int | None = None
    num_levels: int = 4
    second_order: bool = True
    seed: int = 1
    pid_gains: str = "tuned"
    preset: str = DEFAULT_PRESET
    protocol: Protocol = field(default_factory=Protocol)
    pump: str | None = None

    def __post_init__(self):
        if self.method not in METHODS:
            raise InputError(f"method: unknown method {self.method!r} "
                             f"(choose from {', '.join(METHODS)})")
        scenarios = self.scenarios if isinstance(self.scenarios, str) else list(self.scenarios)
        object.__setattr__(self, "scenarios", tuple(resolve_scenarios(scenarios)))
        object.__setattr__(self, "parameters", check_parameters(self.parameters))
        object.__setattr__(self, "perturbation", check_perturbation(self.perturbation))
        object.__setattr__(self, "samples", check_samples(self.method, self.samples))
        if self.method == "morris":
            if isinstance(self.num_levels, bool) or not isinstance(self.num_levels, int) \
                    or self.num_levels < 2 or self.num_levels % 2:
                raise InputError(f"levels: Morris num_levels must be an even integer >= 2, "
                                 f"got {show(self.num_levels)}")
            if len(self.parameters) < 2:
                raise InputError("parameters: Morris needs at least 2 parameters")
        if self.method == "sobol" and len(self.parameters) < 2:
            raise InputError("parameters: Sobol needs at least 2 parameters")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"seed: must be a non-negative integer, got {show(self.seed)}")
        self.study_config()                       # validates pid_gains, preset, pump, protocol

    def study_config(self):
        """The :class:`~vadlab.workflows.study.config.StudyConfig` of the runs (PID, noise-free).

        Returns
        -------
        StudyConfig
        """
        return StudyConfig(patients=1, scenarios=tuple(self.scenarios), controllers=("pid",),
                           pid_gains=self.pid_gains, noise_variance=0.0, seed=self.seed,
                           preset=self.preset, pump=self.pump, protocol=self.protocol)

    def pid_gains_used(self) -> dict:
        """The PID preset these runs use, as read from ``controllers.toml``.

        Returns
        -------
        dict
            ``preset``, ``kp``, ``ki``, ``kd``, ``provisional`` (True while the tuned
            ``pid`` is still a copy of the paper's gains).
        """
        return pid_gains_of(self.study_config())

    def n_runs(self) -> int:
        """Number of closed-loop runs (parameter sets x scenarios) of the analysis.

        Returns
        -------
        int
        """
        d = len(self.parameters)
        if self.method == "oat":
            sets = 2 * d + 1
        elif self.method == "morris":
            sets = self.samples * (d + 1) + 1
        else:
            sets = self.samples * ((2 * d + 2) if self.second_order else (d + 2)) + 1
        return sets * len(self.scenarios)

    def as_dict(self) -> dict:
        """Plain dict for ``config.toml`` (None values dropped).

        Returns
        -------
        dict
        """
        d = asdict(self)
        d["scenarios"] = list(self.scenarios)
        d["parameters"] = list(self.parameters)
        d["protocol"] = self.protocol.as_dict()
        d["significance_threshold"] = SIGNIFICANCE_THRESHOLD
        d["sum"] = "absolute"
        d["runs"] = self.n_runs()
        return {k: v for k, v in d.items() if v is not None}

    def with_changes(self, **changes) -> "SensitivityOptions":
        """A copy with some fields changed.

        Returns
        -------
        SensitivityOptions
        """
        return replace(self, **changes)


def check_sensitivity_size(options: SensitivityOptions, workers: int | None = None,
                           scheduler: str | None = None) -> None:
    """Refuse up front, before any folder is made, an analysis whose runs cannot fit in
    memory (one line naming ``protocol.duration_s``)."""
    processes = 1 if scheduler else check_workers(workers)
    check_run_memory(options.protocol.duration_s, "protocol.duration_s",
                     runs=BATCH_RUNS * processes)


__all__ = [
    "DEFAULT_SAMPLES", "METHODS", "SensitivityOptions", "check_parameters",
    "check_samples", "check_sensitivity_size", "pid_gains_of",
]

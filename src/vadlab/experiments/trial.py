"""The one trial of every workflow: run to the controller start, fork, branch, advance, score.

A patient's run before the controller start (constant speed, paper section II.E) does not
depend on the controller, and a controller's run before the scenario changes anything does
not depend on the scenario.  So a :class:`Trial` -- one patient under several controllers in
one or several scenarios -- is simulated as a tree:

* one *trunk* per group of scenarios that share their integrator step (built by
  :class:`vadlab.engine.simulation.Simulation`, the one door), run to the controller start;
* one *fork* per controller (:meth:`ClosedLoopRun.fork`: the same patient, the same past,
  the same sensor-noise draw), run to the last sample at which the group's scenarios still
  agree;
* one *branch* per scenario (:meth:`ClosedLoopRun.branch`, exactly a separate run of that
  scenario), run to the end and scored (:func:`score`).

:func:`run_trials` does this for any number of trials with the plants of up to
:data:`LANES` runs integrated together (:func:`vadlab.engine.closed_loop.advance_together`),
trunks, forks and branches taken ``LANES`` at a time so that memory stays bounded whatever
the size of the batch; the numbers are those of separate runs, bit for bit.  The study, the
comparison, the sensitivity analysis, robustness, faults, controller tuning and calibration
all run their patients through it.  Failures become rows with a ``status``.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from vadlab.control.registry import create
from vadlab.engine.assembly import DEFAULT_PRELOAD
from vadlab.engine.closed_loop import ClosedLoopRun, advance_together
from vadlab.engine.compilation import compile_notice
from vadlab.engine.layout import LANES
from vadlab.engine.simulation import Simulation, SolverSettings, scenario_inputs
from vadlab.errors import ControllerError, InputError, SimulationError
from vadlab.experiments.guard import check_controller, fresh_copy, guard
from vadlab.experiments.metrics import METRIC_COLUMNS, modulates_speed, run_metrics
from vadlab.model.parameters import ParameterSet
from vadlab.scenarios.protocol import Protocol
from vadlab.scenarios.scenario import Scenario


def controller_object(spec, protocol: Protocol, name: str | None = None):
    """A fresh controller for one run: a registry name is created, an object is copied; a
    user controller comes under guard (:func:`vadlab.experiments.guard.guard`: a time
    budget per call, its failures its run's own)."""
    if isinstance(spec, str):
        return guard(create(spec, update=protocol.update), name or spec)
    label = name or getattr(spec, "name", None) or type(spec).__name__
    ctrl = fresh_copy(spec, label)
    if name is not None and getattr(ctrl, "name", None) is None:
        try:
            ctrl.name = name
        except AttributeError:
            pass
    return guard(ctrl, label)


def start(params: ParameterSet, scenario, protocol: Protocol, noise: np.ndarray,
          settings: SolverSettings = SolverSettings(), detector_settings=None, sensor=None,
          supervisor=None, preload=None) -> ClosedLoopRun:
    """The run up to the controller start (raises :class:`SimulationError` if it fails):
    :meth:`Simulation.start` with the trial's arguments."""
    return Simulation(params, scenario, protocol=protocol, noise=noise, solver=settings,
                      detector=detector_settings, sensor=sensor,
                      supervisor=supervisor, preload=preload or DEFAULT_PRELOAD).start()


def finish(trunk: ClosedLoopRun, controller) -> ClosedLoopRun:
    """A fork of ``trunk`` under ``controller``, advanced to the end of the protocol."""
    return trunk.fork(controller).advance()


def score(run: ClosedLoopRun) -> dict:
    """The metrics of a finished run (:mod:`vadlab.experiments.metrics`)."""
    run.check()
    pr = run.protocol
    k = run.samples_done
    metrics = run_metrics(run.rec[:k], run.beats, run.settings.fs, pr.controller_start_s,
                          pr.lvedp_low_mmHg, pr.lvedp_high_mmHg, onset_s=pr.scenario_onset_s,
                          set_speed=modulates_speed(run.system.pump, run.params))
    metrics["setpoint_clipped"] = bool(run.setpoint_clipped)
    return metrics


def controller_items(controllers) -> list[tuple[str, object]]:
    """``[(label, spec)]`` of a mapping or a sequence of names and objects."""
    if isinstance(controllers, str):        # one name, not a sequence of its letters
        controllers = [controllers]
    if isinstance(controllers, Mapping):
        return list(controllers.items())
    items = []
    for c in controllers:
        label = c if isinstance(c, str) else (getattr(c, "name", None) or type(c).__name__)
        items.append((label, c))
    return items


def common_prefix_length(arrays: Sequence[np.ndarray]) -> int:
    """Number of leading rows on which all ``arrays`` are identical."""
    first = arrays[0]
    differs = np.zeros(first.shape[0], dtype=bool)
    for other in arrays[1:]:
        differs |= np.any(other != first, axis=tuple(range(1, first.ndim)))
    idx = np.flatnonzero(differs)
    return int(idx[0]) if idx.size else int(first.shape[0])


@dataclass
class Trial:
    """One patient under several controllers in one or several scenarios.

    Attributes
    ----------
    params : ParameterSet
        The patient and its pump.
    scenario : str, Scenario or sequence of them
        One scenario, or several (each controller runs each; rows carry ``scenario``).
    protocol : Protocol
    noise : ndarray
        The additive measurement signal (one value per sample).
    controllers : mapping of label -> spec, or sequence of specs
        A spec is a registry name or a controller object (copied for each run).
    settings, detector_settings, sensor, supervisor
        As :class:`vadlab.engine.simulation.Simulation`'s ``solver``, ``detector``,
        ``sensor`` and ``supervisor``.
    keep_runs : bool
        Return the finished runs (memory: one run holds every 200 Hz channel).
    trunk : ClosedLoopRun, optional
        The run at the controller start when the caller already has it (the cohort's
        inclusion check, :func:`vadlab.experiments.cohort.cohort_patients`); one scenario.
    """

    params: ParameterSet
    scenario: object
    protocol: Protocol
    noise: np.ndarray
    controllers: Mapping | Sequence
    settings: SolverSettings = field(default_factory=SolverSettings)
    detector_settings: object = None
    sensor: object = None
    supervisor: object = None
    keep_runs: bool = False
    trunk: ClosedLoopRun | None = None
    preload: str | None = None        # the preload source (None: the LV-pressure detector)

    @property
    def scenarios(self) -> list:
        s = self.scenario
        return list(s) if isinstance(s, (list, tuple)) else [s]

    def simulation(self, scenario) -> Simulation:
        return Simulation(self.params, scenario, protocol=self.protocol, noise=self.noise,
                          solver=self.settings, detector=self.detector_settings,
                          sensor=self.sensor, supervisor=self.supervisor,
                          preload=self.preload or DEFAULT_PRELOAD)


def _error(exc) -> str:
    return f"{type(exc).__name__}: {exc}"


def _row(label: str, metrics: dict | None, status: str, wall: float) -> dict:
    return {"controller": label, **(metrics or {k: np.nan for k in METRIC_COLUMNS}),
            "status": status, "wall_s": wall}


@dataclass
class _Unit:
    """One trunk of a trial: scenarios that share the integrator step, the sample up to
    which their inputs agree, and the run to the controller start."""

    trial: int
    scenarios: list
    k_fork: int
    run: object = None          # ClosedLoopRun, or the exception that stopped it


def _units(index: int, trial: Trial) -> list[_Unit]:
    """The trunks of ``trial`` (their runs not yet built)."""
    names = trial.scenarios
    if len(names) == 1:
        return [_Unit(index, names, -1)]
    n = int(round(trial.protocol.duration_s * trial.settings.fs))
    scen = [Scenario.load(s) if isinstance(s, str) else s for s in names]
    inputs = [scenario_inputs(trial.params, s, n, trial.settings,
                              trial.protocol.scenario_onset_s) for s in scen]
    groups: dict[int, list[int]] = {}
    for i, inp in enumerate(inputs):
        groups.setdefault(trial.settings.substeps_for(trial.params, inp), []).append(i)
    units = []
    for members in groups.values():
        k = common_prefix_length([inputs[i] for i in members])
        k_start = int(math.ceil(trial.protocol.controller_start_s * trial.settings.fs - 1e-9))
        if k <= k_start:             # they differ before the controller starts: no sharing
            units += [_Unit(index, [names[i]], -1) for i in members]
        else:
            units.append(_Unit(index, [names[i] for i in members], k))
    return units


def run_trials(trials: Sequence[Trial], lanes: int = LANES,
               extra: Callable[[ClosedLoopRun], dict] | None = None,
               on_finished: Callable | None = None) -> list[tuple[list[dict], dict]]:
    """Run every controller of every trial in each of its scenarios.

    Parameters
    ----------
    trials : sequence of Trial
    lanes : int
        Runs advanced together (the default fills the vector lanes).
    extra : callable, optional
        More columns of a finished run (``run -> dict``), merged into its row (e.g. the
        supervision metrics), so that the runs need not be kept.
    on_finished : callable, optional
        ``(trial index, scenario, label, run)`` for every finished, scored run, while it is
        still in memory (e.g. to keep a trace of it).

    Returns
    -------
    list of (rows, runs)
        Per trial: ``rows``, one dict per scenario x controller (``controller``, the
        metrics of :data:`METRIC_COLUMNS`, ``status``, ``wall_s``; and ``scenario`` for a
        trial of several scenarios), failures with NaN metrics and the error in
        ``status``; ``runs``, label -> finished run (or (scenario, label) -> run for
        several scenarios), for trials with ``keep_runs``.
    """
    if lanes < 1:
        raise InputError(f"lanes: must be >= 1, got {lanes}")
    trials = list(trials)
    items = [controller_items(t.controllers) for t in trials]
    for its in items:                     # an object that cannot run is refused up front
        for label, spec in its:
            if not isinstance(spec, str):
                check_controller(spec, label)
    results: list[dict] = [{} for _ in trials]      # (scenario, label) -> row
    kept: list[dict] = [{} for _ in trials]
    units: list[_Unit] = []
    for i, t in enumerate(trials):
        try:
            units += _units(i, t)
        except (SimulationError, InputError) as exc:
            for s in t.scenarios:
                for label, _ in items[i]:
                    results[i][_key(s), label] = _row(label, None, _error(exc), 0.0)
    for u0 in range(0, len(units), lanes):
        group = units[u0:u0 + lanes]
        t0 = time.perf_counter()
        _advance_trunks(trials, group)
        trunk_wall = (time.perf_counter() - t0) / len(group)
        forks = []                                   # (unit, label, spec)
        for u in group:
            if not isinstance(u.run, ClosedLoopRun):
                for s in u.scenarios:
                    for label, _ in items[u.trial]:
                        results[u.trial][_key(s), label] = _row(label, None, _error(u.run), 0.0)
                continue
            forks += [(u, label, spec) for label, spec in items[u.trial]]
        share_trunk = {id(u): trunk_wall / max(len(items[u.trial]) * len(u.scenarios), 1)
                       for u in group}
        for f0 in range(0, len(forks), lanes):
            _run_forks(trials, forks[f0:f0 + lanes], lanes, results, kept, share_trunk, extra,
                       on_finished)
        for u in group:
            u.run = None
    out = []
    for i, t in enumerate(trials):
        multi = len(t.scenarios) > 1
        rows = []
        for s in t.scenarios:
            for label, _ in items[i]:
                row = results[i][_key(s), label]
                rows.append({"scenario": _key(s), **row} if multi else row)
        runs = kept[i] if multi else {label: run for (_, label), run in kept[i].items()}
        out.append((rows, runs))
    return out


def _key(scenario) -> str:
    return scenario if isinstance(scenario, str) else scenario.name


def _advance_trunks(trials, group: list[_Unit]) -> None:
    """Build and advance the trunks of ``group`` to the controller start, together."""
    live = []
    for u in group:
        t = trials[u.trial]
        if t.trunk is not None:
            u.run = t.trunk
            continue
        try:
            u.run = t.simulation(u.scenarios[0]).new_run(None)
            live.append(u.run)
        except (SimulationError, InputError) as exc:
            u.run = exc
    advance_together(live)
    for u in group:
        if isinstance(u.run, ClosedLoopRun):
            try:
                u.run.check()
            except (SimulationError, InputError) as exc:
                u.run = exc


def _bind(run: ClosedLoopRun) -> ClosedLoopRun:
    """Bind the controller at the start (the takeover) without simulating: the errors of
    a controller that cannot start surface here, for this run only."""
    run.advance(run.time_s)
    return run


def _finish_runs(runs: list, untils=None) -> dict:
    """Advance bound runs (to ``untils``, default their ends): compiled controllers
    together, the others alone.

    Returns the failures of user controllers (``id(run) -> ControllerError``): each is its
    own run's, the other runs go on.
    """
    untils = untils if untils is not None else [None] * len(runs)
    shared = [(r, u) for r, u in zip(runs, untils) if not r.runs_alone]
    advance_together([r for r, _ in shared], [u for _, u in shared])
    failed = {}
    for r, u in zip(runs, untils):
        if r.runs_alone:
            try:
                r.advance(u)
            except ControllerError as exc:
                failed[id(r)] = exc
    return failed


def _run_forks(trials, forks, lanes, results, kept, share_trunk, extra, on_finished):
    """One wave of forks: bind, advance to their branch point, branch, finish, score."""
    t1 = time.perf_counter()
    live = []                                        # (unit, label, fork)
    for u, label, spec in forks:
        try:
            ctrl = controller_object(spec, trials[u.trial].protocol, label)
            live.append((u, label, _bind(u.run.fork(ctrl))))
        except (SimulationError, InputError) as exc:    # this controller's only
            for s in u.scenarios:
                results[u.trial][_key(s), label] = _row(label, None, _error(exc),
                                                        share_trunk[id(u)])
    fs = [trials[u.trial].settings.fs for u, _, _ in live]
    # a fork of several scenarios goes to where they part, then branches; one goes on
    untils = [None if u.k_fork < 0 else u.k_fork / f for (u, _, _), f in zip(live, fs)]
    failed = _finish_runs([run for _, _, run in live], untils)
    # (unit, scenario, label, run, branch?): a fork's branches are made wave by wave (at
    # most ``lanes`` copies in memory), before the fork itself goes on with its first scenario
    leaves = []
    for u, label, run in live:
        if u.k_fork < 0:
            leaves.append((u, u.scenarios[0], label, run, False))
            continue
        try:
            if id(run) in failed:
                raise failed[id(run)]
            run.check()
        except (SimulationError, InputError) as exc:
            for s in u.scenarios:
                results[u.trial][_key(s), label] = _row(label, None, _error(exc),
                                                        share_trunk[id(u)])
            continue
        leaves += [(u, s, label, run, True) for s in u.scenarios[1:]]
        leaves.append((u, u.scenarios[0], label, run, False))
    fork_wall = (time.perf_counter() - t1) / max(len(leaves), 1)
    for b0 in range(0, len(leaves), lanes):
        t2 = time.perf_counter()
        part = [(u, s, label, run.branch(s) if copy else run)
                for u, s, label, run, copy in leaves[b0:b0 + lanes]]
        failed.update(_finish_runs([run for *_, run in part
                                    if run.samples_done < run.n_samples]))
        share = (time.perf_counter() - t2) / max(len(part), 1)
        for u, s, label, run in part:
            status, metrics = "ok", None
            try:
                if id(run) in failed:
                    raise failed[id(run)]
                metrics = score(run)
                if extra is not None:
                    metrics = {**metrics, **extra(run)}
                if trials[u.trial].keep_runs:
                    kept[u.trial][_key(s), label] = run
                if on_finished is not None:
                    on_finished(u.trial, _key(s), label, run)
            except SimulationError as exc:     # ControllerError too: this run's own
                status, metrics = f"{type(exc).__name__}: {exc}", None
            results[u.trial][_key(s), label] = _row(label, metrics, status,
                                                    share + fork_wall + share_trunk[id(u)])
        del part


def run_controllers(params: ParameterSet, scenario, protocol: Protocol, noise: np.ndarray,
                    controllers, settings: SolverSettings = SolverSettings(),
                    keep_runs: bool = False, detector_settings=None, sensor=None,
                    supervisor=None, trunk: ClosedLoopRun | None = None):
    """Every controller on one patient in one scenario: :func:`run_trials` of one
    :class:`Trial`.  Returns ``(rows, runs)``."""
    t = Trial(params, scenario, protocol, noise, controllers, settings, detector_settings,
              sensor, supervisor, keep_runs, trunk)
    return run_trials([t])[0]


def short_protocol(protocol: Protocol, duration_s: float) -> Protocol:
    """``protocol`` shortened to ``duration_s`` (the controller start moved inside it)."""
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise InputError(f"duration: must be > 0 s, got {duration_s}")
    changes = {"duration_s": float(duration_s)}
    if protocol.controller_start_s >= duration_s:
        changes["controller_start_s"] = duration_s / 3.0
    return replace(protocol, **changes)


_WARMUP_PROTOCOL = Protocol(duration_s=1.5, controller_start_s=0.5, scenario_onset_s=1.0)


def _warmup_trial(params: ParameterSet, preload: str | None) -> Trial:
    return Trial(params, "baseline", _WARMUP_PROTOCOL, np.zeros(300), ["mfac", "pid"],
                 preload=preload)


#: Cold compilation of the kernels :func:`warm_kernels` loads, on this project's 2-core
#: machine (``benchmarks/fixed_cost.py``); numba then keeps them in its on-disk cache.
COMPILE_ESTIMATE = "1-3 min"


def warm_kernels(stream=sys.stderr, params: ParameterSet | None = None,
                 preload: str | None = None) -> bool:
    """Load the simulation kernels of ``params``' blocks (its circulation model and pump;
    default the ``paper`` preset's) with ``preload`` (default the LV-pressure detector) in
    this process, compiling them on the first run on this machine with one line on
    ``stream``; returns True if it compiled.

    Both kernels of the combination: the batches' (two controllers in lanes) and a run
    alone's (:meth:`ClosedLoopRun.advance`).  Called in the parent before worker processes
    are forked, so that the workers inherit the loaded machine code instead of loading it
    each, or, on a cold cache, each compiling the same kernel at the same time.
    """
    params = ParameterSet.preset("paper") if params is None else params
    line = f"vadlab: compiling simulation kernels (first run only, about {COMPILE_ESTIMATE})"
    with compile_notice(line, stream) as notice:
        run_trials([_warmup_trial(params, preload)])
        Simulation(params, "baseline", protocol=_WARMUP_PROTOCOL, noise=np.zeros(300),
                   preload=preload or DEFAULT_PRELOAD).new_run(None).advance()
    return notice.printed


__all__ = ["COMPILE_ESTIMATE", "Trial", "common_prefix_length", "controller_items",
           "controller_object", "finish", "run_controllers", "run_trials", "score",
           "short_protocol", "start", "warm_kernels"]

"""The cohort study in one call: patients x scenarios x controllers -> results and report.

:func:`run_study` checks the study up front (:func:`check_study`), locks and opens the folder
(:class:`~vadlab.workflows.study.store.ResultStore`), plans the chunks, skips those already on
disk (resume), runs the rest locally or on Dask, writes each as it finishes, then assembles
``results.parquet`` and ``timing.csv``.  Progress is reported per run from the first second.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
import queue
import shlex
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from vadlab.control.registry import check_name
from vadlab.engine.layout import LANES
from vadlab.engine.simulation import SolverSettings, scenario_inputs
from vadlab.errors import InputError
from vadlab.experiments.execution import check_workers, run_jobs
from vadlab.experiments.guard import check_controller
from vadlab.experiments.progress import Progress
from vadlab.experiments.sizing import BATCH_RUNS, check_run_memory
from vadlab.experiments.trial import warm_kernels
from vadlab.io import check_memory
from vadlab.model.parameters import nominal_patient
from vadlab.scenarios.scenario import PAPER_SCENARIOS, Scenario
from vadlab.workflows.study.config import StudyConfig
from vadlab.workflows.study.runner import (
    StudyInputs,
    read_study_inputs,
    run_chunk,
    study_controllers,
)
from vadlab.workflows.study.store import ROW_BYTES, ResultStore, chunk_key

#: The paper's Fig. 4 shows patient 45 in the transition from rest to exercise.
TRACE_SCENARIO = "rest-exercise"
TRACE_PATIENT = 45


def trace_target(config: StudyConfig) -> tuple[str, int]:
    """Scenario and patient drawn in the Fig. 4-style figure."""
    scenario = TRACE_SCENARIO if TRACE_SCENARIO in config.scenarios else config.scenarios[0]
    return scenario, min(TRACE_PATIENT, config.patients - 1)


def plan_jobs(config: StudyConfig, objects: dict | None = None,
              inputs: StudyInputs | None = None) -> list[dict]:
    """All chunks of the study, in a fixed order (``objects``: controllers given as Python
    objects; ``inputs``: what the study read from its input files -- both sent with every
    job, so no worker reads a file again)."""
    cfg = config.as_dict()
    sets = (inputs or read_study_inputs(config)).patient_sets
    trace_scenario, trace_patient = trace_target(config)
    jobs = []
    for scenario in config.scenarios:
        for first in range(0, config.patients, config.chunk_patients):
            patients = list(range(first, min(first + config.chunk_patients, config.patients)))
            jobs.append({"key": chunk_key(scenario, first), "config": cfg, "scenario": scenario,
                         "patients": patients, "objects": objects or {},
                         "patient_sets": sets,
                         "trace_patient": trace_patient if scenario == trace_scenario else None})
    return jobs


def job_cost(config: StudyConfig, job: dict) -> float:
    """Relative cost of a chunk: patients x integrator substeps of the scenario at the nominal
    parameters.  Chunks are submitted most expensive first, so that the last to finish
    are short ones and no worker idles long at the end (longest-processing-time order)."""
    return len(job["patients"]) * _scenario_substeps(config.preset, config.pump,
                                                     job["scenario"],
                                                     config.protocol.duration_s)


@functools.lru_cache(maxsize=64)
def _scenario_substeps(preset: str, pump, scenario: str, duration_s: float) -> int:
    settings = SolverSettings()
    params = nominal_patient(preset, pump)
    n = int(round(duration_s * settings.fs))
    try:
        inputs = scenario_inputs(params, scenario, n, settings, 0.0)
    except InputError:
        return settings.substeps
    return settings.substeps_for(params, inputs)


def sort_results(df: pd.DataFrame, config: StudyConfig) -> pd.DataFrame:
    """Rows in (scenario, patient, controller) order of the configuration."""
    if df.empty:
        return df
    s_order = {s: i for i, s in enumerate(config.scenarios)}
    c_order = {c: i for i, c in enumerate(config.controllers)}
    df = df.assign(_s=df["scenario"].map(s_order), _c=df["controller"].map(c_order))
    return (df.sort_values(["_s", "patient", "_c"]).drop(columns=["_s", "_c"])
            .reset_index(drop=True))


def local_processes(workers: int | None, scheduler: str | None) -> int:
    """Processes of this machine a run holds memory in (``workers``, all cores if None; one,
    this one, with a Dask ``scheduler``)."""
    return 1 if scheduler else check_workers(workers)


def check_study(config: StudyConfig, objects: dict | None = None,
                inputs: StudyInputs | None = None, processes: int = 1) -> StudyInputs:
    """Refuse up front, before any folder is made, a study that cannot run, would run and
    silently produce nothing, or cannot fit in memory (each a one-line
    :class:`InputError`); returns what it read from the input files (read once).

    Checked: the preset, every controller (built, or the object given: its ``rate``,
    ``update`` and ``reset``; a plug-in named like a built-in), every scenario (it changes
    something, and the patient-parameter lists cover it), the memory of the result rows and
    of the runs a worker holds at once.
    """
    if not isinstance(config, StudyConfig):
        raise InputError(f"config: expected a StudyConfig, got {type(config).__name__}")
    rows = config.patients * len(config.scenarios) * len(config.controllers)
    check_memory(rows * ROW_BYTES, "patients",
                 f"{rows:.3g} result rows of ~{ROW_BYTES} bytes: {config.patients} patients x "
                 f"{len(config.scenarios)} scenarios x {len(config.controllers)} controllers")
    check_run_memory(config.protocol.duration_s, "duration", runs=BATCH_RUNS * processes)
    patient = config.nominal_patient()
    for s in config.scenarios:               # a scenario the model cannot express: one line
        Scenario.load(s).check_model(patient.model)
    config.protocol.for_pump(patient)         # speeds given must fit the pump's range
    objects = objects or {}
    for label in config.controllers:
        if label not in objects:
            check_name(label)                 # a plug-in named like the label, too
            check_name(config.controller_preset(label))
    for label, ctrl in study_controllers(config, objects, guarded=False).items():
        check_controller(ctrl, label)
    for name in config.scenarios:
        if not Scenario.load(name).changes:
            raise InputError(f"scenarios: {name!r} changes nothing, so the controllers would "
                             "have no change to respond to; choose scenarios with a change")
    inputs = inputs or read_study_inputs(config)
    for name in config.scenarios:
        inputs.patient_sets.for_scenario(name)
    return inputs


@dataclass
class StudyRun:
    """What :func:`run_study` produced: the collected results, their folder and the timing."""

    config: StudyConfig
    store: ResultStore
    results: pd.DataFrame
    timing: dict
    paths: dict


#: Queue of per-patient progress reports, inherited by forked local workers (None in Dask
#: workers and spawned processes, which then report per chunk only).
_REPORTS = None


def run_chunk_reporting(job: dict) -> dict:
    """:func:`run_chunk`, :data:`LANES` patients at a time (the patients whose runs share
    the vector lanes), reporting each finished group's runs to the parent (the last one is
    reported by the chunk's own result).  Same rows as ``run_chunk(job)``: patients are
    independent."""
    reports = _REPORTS
    if reports is None or len(job["patients"]) <= LANES:
        return run_chunk(job)
    rows, trace, wall = [], None, 0.0
    patients = list(job["patients"])
    for g0 in range(0, len(patients), LANES):
        res = run_chunk({**job, "patients": patients[g0:g0 + LANES]})
        rows.extend(res["rows"])
        trace = res["trace"] if res["trace"] is not None else trace
        wall += res["wall_s"]
        if g0 + LANES < len(patients):
            reports.put((job["key"], len(res["rows"])))
    return {"scenario": job["scenario"], "patients": list(job["patients"]), "rows": rows,
            "trace": trace, "wall_s": wall}


class _RunCounter:
    """Turns per-patient reports and per-chunk results into progress, never counting a run
    twice (a report may arrive after its chunk's result)."""

    def __init__(self, progress: Progress, runs_per_key: dict):
        self.progress = progress
        self.left = dict(runs_per_key)
        self.lock = threading.Lock()

    def report(self, key: str, runs: int) -> None:
        with self.lock:
            n = min(runs, self.left.get(key, 0))
            self.left[key] = self.left.get(key, 0) - n
        if n:
            self.progress.update(n)

    def finished(self, key: str) -> None:
        self.report(key, self.left.get(key, 0))


def _iter_jobs(todo, workers, scheduler, progress, runs_per_key):
    """``run_jobs`` over the chunks, with per-patient progress from forked local workers."""
    global _REPORTS
    counter = _RunCounter(progress, runs_per_key)
    use_queue = not scheduler and "fork" in mp.get_all_start_methods()
    reports = mp.get_context("fork").Queue() if use_queue else None
    stop = threading.Event()

    def read():
        while not stop.is_set():
            try:
                key, runs = reports.get(timeout=0.2)
            except queue.Empty:
                continue
            except (EOFError, OSError):
                return
            counter.report(key, runs)

    reader = threading.Thread(target=read, daemon=True, name="vadlab-reports")
    if reports is not None:
        _REPORTS = reports
        reader.start()
    try:
        # the kernels were loaded (and timed) by _run before the workers start: no second warm-up
        for i, res in run_jobs(run_chunk_reporting, todo, workers=workers, scheduler=scheduler,
                               warm=False):
            yield i, res
            counter.finished(todo[i]["key"])
    finally:
        _REPORTS = None
        stop.set()
        if reports is not None:
            reader.join(timeout=5)
            reports.close()
            reports.cancel_join_thread()


def run_study(config: StudyConfig, out: str | Path, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, progress_stream=None,
              objects: dict | None = None, inputs: StudyInputs | None = None) -> StudyRun:
    """Run (or resume, or grow) a study and write its outputs to ``out``.

    ``objects`` holds the controllers given as Python objects (label -> object; the labels
    are in ``config.controllers`` and ``config.custom_controllers``).  ``inputs``: what was
    read from the input files (:func:`~vadlab.workflows.study.runner.read_study_inputs`;
    read here if not given, once).  Everything is checked (:func:`check_study`) before
    ``out`` is made; ``out`` is locked while the study runs.

    Returns
    -------
    StudyRun
        Results, store, timing and the paths written (the report is written by
        :func:`vadlab.report.study_report.write_study_report`).
    """
    inputs = check_study(config, objects, inputs, local_processes(workers, scheduler))
    stream = progress_stream or sys.stderr
    store = ResultStore.open(out, config, resume,
                             log=lambda msg: print(f"vadlab: {msg}", file=stream, flush=True),
                             inputs=inputs.files)
    try:
        return _run(config, store, workers, scheduler, stream, objects, inputs)
    finally:
        store.close()


def _run(config, store, workers, scheduler, stream, objects, inputs) -> StudyRun:
    jobs = plan_jobs(config, objects, inputs)
    done = store.done_keys(jobs)
    trace_scenario, trace_patient = trace_target(config)
    if not store.trace_is(trace_scenario, trace_patient):
        done -= {j["key"] for j in jobs if j["trace_patient"] is not None
                 and trace_patient in j["patients"]}
    # most expensive chunks first, so the pool ends evenly (longest-processing-time order)
    todo = sorted((j for j in jobs if j["key"] not in done),
                  key=lambda j: -job_cost(config, j))
    n_ctl = len(config.controllers)
    runs_per_key = {j["key"]: n_ctl * len(j["patients"]) for j in todo}
    n_runs = sum(runs_per_key.values())
    t0 = time.perf_counter()
    kernels = {}
    if todo:
        with Progress(n_runs, "runs", stream=stream) as progress:
            if not scheduler:      # load (or, on a cold cache, compile) them here, timed
                k0 = time.perf_counter()
                compiled = warm_kernels(stream, config.nominal_patient(),
                                        config.preload)
                kernels = {"compile_s": round(time.perf_counter() - k0, 2),
                           "kernels": "compiled" if compiled else "cached"}
            for i, res in _iter_jobs(todo, workers, scheduler, progress, runs_per_key):
                job = todo[i]
                if res["trace"] is not None:
                    store.write_trace(res["trace"], {"scenario": trace_scenario,
                                                     "patient": trace_patient,
                                                     "onset_s": config.protocol.scenario_onset_s})
                store.write_chunk(job["key"], res["rows"], job["patients"])
    wall = time.perf_counter() - t0
    results = sort_results(store.collect([j["key"] for j in jobs]), config)
    paths = {"results": store.write_results(results)}
    if (store.root / "timing.csv").is_file():
        paths["timing"] = store.root / "timing.csv"
    results = results.drop(columns=["wall_s"], errors="ignore")
    timing = {"wall_s": round(wall, 2), "runs_computed": n_runs,
              "runs_total": len(results), "workers": workers, "scheduler": scheduler,
              "simulated_s_per_wall_s": round(n_runs * config.protocol.duration_s / wall, 1)
              if wall > 0 and n_runs else None, **kernels}
    return StudyRun(config=config, store=store, results=results, timing=timing, paths=paths)


def rerun_command(config: StudyConfig, out: str | Path) -> str:
    """The command line that reproduces ``config`` (every option that differs from the
    defaults)."""
    default = StudyConfig()
    parts = ["vadlab", "study", "--patients", str(config.patients)]
    if tuple(config.scenarios) != tuple(PAPER_SCENARIOS):
        parts += ["--scenarios", ",".join(config.scenarios)]
    if tuple(config.controllers) != default.controllers:
        parts += ["--controllers", ",".join(config.controllers)]
    for name in ("pid_gains", "mfac_values", "mfac_update", "mfac_speed_unit", "mfac_estimator",
                 "noise_variance", "preset", "patient_parameters", "cohort", "chunk_patients",
                 "reference"):
        value = getattr(config, name)
        if value != getattr(default, name):
            parts += ["--" + name.replace("_", "-"), str(value)]
    if config.controller_budget_s != default.controller_budget_s:
        parts += ["--controller-budget", f"{config.controller_budget_s:g}"]
    if config.sensor_faults:
        parts += ["--sensor-fault", ",".join(config.sensor_faults)]
    if config.supervisor != default.supervisor:
        parts += ["--supervisor", "on" if config.supervisor else "off"]
    for name, flag in (("update", "--update"), ("pump_dynamics", "--pump-dynamics"),
                       ("duration_s", "--duration")):
        value = getattr(config.protocol, name)
        if value != getattr(default.protocol, name):
            parts += [flag, f"{value:g}" if isinstance(value, float) else str(value)]
    parts += ["--seed", str(config.seed), "--out", str(out)]
    return " ".join(shlex.quote(p) for p in parts)
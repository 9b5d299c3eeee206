"""Command-line entry points of the study: ``vadlab study``, ``tune-pid`` and ``tune-mfac``.

Every option's default is read from :class:`~vadlab.workflows.study.config.StudyConfig`
(never typed twice); an option not given leaves the configuration's default.
"""

from __future__ import annotations

import json
from dataclasses import replace

from vadlab.cli.common import (
    add_block_options,
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
    preset_of,
    print_paper_reading,
    print_written,
)
from vadlab.errors import InputError, show
from vadlab.experiments.execution import connect
from vadlab.io import check_out_name, output_lock
from vadlab.report.export import FORMATS, export_results
from vadlab.report.study_report import significance_notes, write_study_report
from vadlab.model.parameters import nominal_patient
from vadlab.scenarios.scenario import resolve_scenarios, shared_scenarios
from vadlab.sensing.faults import FAULT_KINDS, parse_fault_kinds
from vadlab.workflows import paper
from vadlab.workflows.controller_tuning import (
    check_tuning_out,
    tune_controller,
    tuning_config,
)
from vadlab.workflows.study.config import MFAC_ESTIMATORS, MFAC_SPEED_UNITS, StudyConfig
from vadlab.workflows.study.store import column_dictionary
from vadlab.workflows.study.study import check_study, local_processes, run_study


def _split(text: str) -> tuple[str, ...]:
    return tuple(s.strip() for s in text.split(",") if s.strip())


def parse_on_off(text: str, field: str) -> bool:
    """``on``/``off`` -> bool (a clear error naming ``field`` otherwise)."""
    if text not in ("on", "off"):
        raise InputError(f"{field}: must be 'on' or 'off', got {show(text)}")
    return text == "on"


def model_preset(args, changes: dict) -> None:
    """``--model NAME`` sets the preset (:func:`vadlab.cli.common.preset_of`) and the
    default scenarios (:func:`apply_model`)."""
    if getattr(args, "model", None) is not None:
        apply_model(args.model, changes, StudyConfig())


def apply_model(model: str, changes: dict, default: StudyConfig) -> None:
    """``--model``: the study's nominal patient becomes the model's default preset
    (``--preset`` must then be one of its patients) and, unless ``--scenarios`` is given, the
    default scenarios run as the model can express them (an Rpa step left out, rest-exercise
    without its Rpa change: :func:`~vadlab.scenarios.scenario.shared_scenarios`)."""
    changes["preset"] = preset_of(changes.get("preset"), model, None)
    if "scenarios" not in changes:
        block = nominal_patient(changes["preset"]).model
        changes["scenarios"] = tuple(shared_scenarios(default.scenarios, [block])[0])


def config_from_args(args, command: str = "study") -> StudyConfig:
    """The study configuration: StudyConfig's defaults (the paper's reading with
    ``--paper``), changed by the options given."""
    changes, protocol = {}, {}
    if args.patients is not None:
        changes["patients"] = args.patients
    if args.scenarios is not None:
        changes["scenarios"] = tuple(resolve_scenarios(args.scenarios))
    if args.controllers is not None:
        changes["controllers"] = _split(args.controllers)
    for name in ("pid_gains", "mfac_values", "mfac_update", "mfac_speed_unit", "mfac_estimator",
                 "noise_variance", "seed", "preset", "patient_parameters", "cohort", "reference",
                 "chunk_patients", "pump", "preload"):
        value = getattr(args, name, None)
        if value is not None:
            changes[name] = value
    model_preset(args, changes)
    if args.sensor_fault is not None:
        changes["sensor_faults"] = parse_fault_kinds(args.sensor_fault)
    if args.supervisor is not None:
        changes["supervisor"] = parse_on_off(args.supervisor, "supervisor")
    for name in ("update", "pump_dynamics"):
        if getattr(args, name) is not None:
            protocol[name] = getattr(args, name)
    default = StudyConfig()
    if args.duration is not None:
        check_duration(args.duration, default.protocol)
        protocol["duration_s"] = args.duration
    if getattr(args, "paper", False):    # the options given beside --paper win over it
        default = paper.apply(default, command,
                              given=set(changes) | {f"protocol.{k}" for k in protocol})
    if protocol:
        changes["protocol"] = replace(default.protocol, **protocol)
    if args.controller_budget is not None:
        changes["controller_budget_s"] = args.controller_budget
    return replace(default, **changes) if changes else default


def check_duration(duration: float, protocol) -> None:
    """``--duration`` must leave room for the controller start and the scenario onset (the
    message names the option, not the protocol field it collides with)."""
    if duration <= protocol.controller_start_s:
        raise InputError(f"duration: a run of {duration:g} s ends before the controller "
                         f"starts at {protocol.controller_start_s:g} s; give more than "
                         f"{protocol.scenario_onset_s:g} s (the scenario starts at "
                         f"{protocol.scenario_onset_s:g} s)")
    if duration <= protocol.scenario_onset_s:
        raise InputError(f"duration: a run of {duration:g} s ends before the scenario starts "
                         f"at {protocol.scenario_onset_s:g} s, so no run would see it; give "
                         f"more than {protocol.scenario_onset_s:g} s")


def failed_runs_text(results) -> str:
    """``", 4 failed (myctl 4)"`` for the closing line of a command (empty if none)."""
    if results is None or len(results) == 0 or "status" not in results:
        return ""
    failed = results[results["status"] != "ok"]
    if failed.empty:
        return ""
    per = failed["controller"].astype(str).value_counts(sort=False)
    return (f", {len(failed)} failed ("
            + ", ".join(f"{c} {n}" for c, n in per.items()) + "; see status in the results)")


def cmd_study(args) -> int:
    config = config_from_args(args)
    print_paper_reading(args, "study")
    out = check_out_name(args.out)
    # everything is checked, and the input files read once, before --out is touched
    inputs = check_study(config, processes=local_processes(args.workers, args.scheduler))
    if args.scheduler:
        connect(args.scheduler).close()          # fail fast (exit 2) before touching --out
    with output_lock(out, kind="study"):         # held until the report is written
        run = run_study(config, out, workers=args.workers, scheduler=args.scheduler,
                        resume=args.resume, inputs=inputs)
        paths = {**run.paths, **write_study_report(run),
                 **export_results(run.results, out, args.format,
                                  dictionary=column_dictionary(run.results.columns),
                                  info={"command": "vadlab study", "preset": config.preset,
                                        "seed": config.seed, "patients": config.patients})}
    timing = run.timing
    print_written(f"vadlab study: {timing['runs_total']} runs in {out} "
                  f"({timing['runs_computed']} computed in {timing['wall_s']:.1f} s)"
                  f"{failed_runs_text(run.results)}", paths)
    for note in significance_notes(run.results, run.config):
        print(f"vadlab study: note: {note}")
    return 0


def _cmd_tune(controller: str):
    def run(args) -> int:
        if args.out is not None:
            check_tuning_out(args.out)           # before the tuning, not after it
        changes = {"update": args.update} if args.update else {}
        if args.pump is not None:            # --pump: train on that pump's patients
            changes["pump"] = args.pump
        if args.preset is not None:          # --preset: train on that preset's cohort
            changes["preset"] = args.preset
        result = tune_controller(controller, patients=args.patients, scenario=args.scenario,
                                 seed=args.seed, out=args.out,
                                 max_evaluations=args.max_evaluations,
                                 speed_weight=args.speed_weight,
                                 config=tuning_config(**changes))
        print(json.dumps(result, indent=2))
        return 0
    return run


def add_study_options(p) -> None:
    """The options that make a study configuration (shared by study and robustness)."""
    d = StudyConfig()
    p.add_argument("--paper", action="store_true",
                   help="the paper's reading: its patient reading (preset table-v-fit), printed PID "
                        "gains and MFAC values, protocol, 100 patients per scenario and "
                        "statistics; prints what the paper does not specify and what was "
                        "chosen (options given beside it win)")
    p.add_argument("--patients", type=positive_int, default=None,
                   help=f"virtual patients per scenario (default {d.patients}; paper: 100)")
    p.add_argument("--scenarios", default=None,
                   help="all (the paper's six, default) or a comma-separated list")
    p.add_argument("--controllers", default=None,
                   help=f"comma-separated registry names, plug-ins (entry points "
                        f"vadlab.controllers) or package.module:Class import paths "
                        f"(default {','.join(d.controllers)})")
    p.add_argument("--reference", default=None,
                   help="controller every other one is compared with (Wilcoxon signed-rank "
                        "on paired SAE); default pid if in the study, else the last one")
    p.add_argument("--pid-gains", default=None,
                   help=f"tuned (tuned on the study's preset's cohort: clinical's or "
                        f"table-v-fit's), clinical (tuned on the clinical cohort), paper (the "
                        f"printed gains as parallel-form kp, ki, kd) or "
                        f"paper-ideal (the printed P, I, D in the ideal form P(1 + I/s + Ds)) "
                        f"(default {d.pid_gains})")
    p.add_argument("--mfac-values", default=None,
                   help=f"paper, tuned (on the study's preset's cohort, as --pid-gains) or "
                        f"clinical (tuned on the clinical cohort) (default {d.mfac_values})")
    p.add_argument("--mfac-update", default=None,
                   help=f"per-sample, per-beat or inner:N (default {d.mfac_update})")
    p.add_argument("--mfac-speed-unit", default=None,
                   help=f"the speed unit MFAC works in: {' or '.join(MFAC_SPEED_UNITS)} (the "
                        f"paper does not say; "
                        f"default {d.mfac_speed_unit})")
    p.add_argument("--mfac-estimator", default=None,
                   help=f"when MFAC's estimator (7)-(8) runs: {', '.join(MFAC_ESTIMATORS)} "
                        f"(the at-detection readings only at new LVEDP detections; default "
                        f"{d.mfac_estimator})")
    p.add_argument("--noise-variance", type=non_negative_float, default=None,
                   help=f"sensor noise variance, mmHg^2 (default {d.noise_variance:g})")
    p.add_argument("--seed", type=non_negative_int, default=None,
                   help=f"root seed (default {d.seed})")
    p.add_argument("--preset", default=None,
                   help=f"nominal patient the cohort varies around (default {d.preset})")
    add_block_options(p, preload=True)
    p.add_argument("--cohort", default=None,
                   help=f"accepted (inclusion rule, redraws) or literal (default {d.cohort})")
    p.add_argument("--patient-parameters", default=None,
                   help="paper (Table III, default) or a TOML file written by 'vadlab sensitivity'")
    p.add_argument("--update", default=None,
                   help=f"LVEDP controllers update per-sample or per-beat "
                        f"(default {d.protocol.update})")
    p.add_argument("--pump-dynamics", default=None,
                   help=f"rotor (lag and acceleration limit) or instant "
                        f"(default {d.protocol.pump_dynamics})")
    p.add_argument("--duration", type=positive_float, default=None,
                   help=f"run length, s (default {d.protocol.duration_s:g})")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address tcp://host:port")
    p.add_argument("--resume", action="store_true",
                   help="compute only what is missing in --out (may also add patients)")
    p.add_argument("--sensor-fault", default=None,
                   help=f"sensor fault(s) in every run, comma-separated: {', '.join(FAULT_KINDS)} "
                        "(default none; see docs/faults.md)")
    p.add_argument("--supervisor", default=None, choices=("on", "off"),
                   help="on: the safety supervisor judges the LVEDP stream (default off)")
    p.add_argument("--chunk-patients", type=positive_int, default=None,
                   help=f"patients per unit of work (resume granularity; results do not "
                        f"change; default {d.chunk_patients})")
    p.add_argument("--controller-budget", type=positive_float, default=None, metavar="SECONDS",
                   help=f"time budget of one call of a user controller (Python object, "
                        f"plug-in, import path), s: a call that takes longer is stopped and "
                        f"its run fails, naming the controller (default "
                        f"{d.controller_budget_s:g})")
    p.add_argument("--out", required=True, help="output folder")


def add_format_option(p, what: str = "results") -> None:
    """``--format``: the results also as CSV or a MATLAB .mat file (report/export.py)."""
    p.add_argument("--format", default="parquet", choices=FORMATS,
                   help=f"also write the {what} table as csv or mat (MATLAB, scipy.io.savemat; "
                        f"docs/study.md); Parquet is always written (default parquet: only it)")


def _add_tune_options(p) -> None:
    p.add_argument("--patients", type=positive_int, default=2,
                   help="training patients per scenario (default 2)")
    p.add_argument("--scenarios", "--scenario", dest="scenario", default="all",
                   help="all (default), or a comma-separated list")
    p.add_argument("--seed", type=non_negative_int, default=1001,
                   help="training seed (default 1001, disjoint from the studies' 1)")
    p.add_argument("--max-evaluations", type=positive_int, default=80,
                   help="objective evaluations per search (default 80)")
    p.add_argument("--speed-weight", type=non_negative_float, default=1.0,
                   help="mmHg of SAE charged per rpm of speed total variation (default 1)")
    p.add_argument("--update", default=None, help="per-beat or per-sample (default: the study's)")
    p.add_argument("--pump", default=None,
                   help="the pump the training patients run on (default: the preset's own); "
                        "the tuned entry's provenance names it")
    p.add_argument("--preset", default=None,
                   help=f"nominal patient the training cohort varies around (default "
                        f"{StudyConfig().preset}, the study's); the tuned entry's provenance "
                        f"and command name it")
    p.add_argument("--out", required=True, help="settings TOML to write")


def register(sub) -> None:
    """Add ``study``, ``tune-pid`` and ``tune-mfac`` to the ``vadlab`` command."""
    p = sub.add_parser("study", help="the cohort study: patients x scenarios x controllers, report")
    add_study_options(p)
    add_format_option(p)
    p.set_defaults(func=cmd_study)

    p = sub.add_parser("tune-pid", help="tune PID gains on training patients (the same "
                                        "procedure as tune-mfac)")
    _add_tune_options(p)
    p.set_defaults(func=_cmd_tune("pid"))

    p = sub.add_parser("tune-mfac", help="tune MFAC (lambda, phi0, mu) like tune-pid (beyond the "
                                         "paper)")
    _add_tune_options(p)
    p.set_defaults(func=_cmd_tune("mfac"))

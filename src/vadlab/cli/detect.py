"""Command-line commands of the sensing subsystem: ``detect``, ``detect-eval``, ``tune-detector``.

``vadlab.cli`` imports this module and calls :func:`register`.  Every user error raises
:class:`vadlab.errors.InputError`, which the CLI prints as one line (exit code 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import time
from pathlib import Path

import numpy as np
import pandas as pd

from vadlab.cli.common import (
    add_block_options,
    non_negative_int,
    parse_number,
    positive_float,
    positive_int,
    preset_of,
    print_paper_reading,
)
from vadlab.errors import InputError, show
from vadlab.experiments.execution import check_workers, connect
from vadlab.io import (
    check_out_name,
    output_lock,
    prepare_output_dir,
    save_figure,
    write_csv,
    write_text,
)
from vadlab.model.parameters import nominal_patient
from vadlab.scenarios.scenario import COUNTERPARTS, expresses
from vadlab.sensing.csvio import OUTPUT_COLUMNS
from vadlab.sensing.detector import DetectorSettings, default_detector_settings
from vadlab.workflows import paper
from vadlab.workflows.detect_file import detect_file
from vadlab.workflows.detector_eval import (
    DEFAULT_PRESET,
    PAPER_PROTOCOL,
    TABLE4_COLUMNS,
    _check_preset,
    _check_scenarios,
    check_evaluation_size,
    compare_with_paper,
    evaluate_detector,
    plot_fig3,
)
from vadlab.workflows.detector_tuning import (
    DEFAULT_GRID,
    tune_detector,
    write_detector_toml,
)

__all__ = ["register", "cmd_detect", "cmd_detect_eval", "cmd_tune_detector", "find_gaps"]

_MAX_ABS_MMHG = 1.0e6  # as the detector: |p| > 1e6 mmHg is a dropout
#: Largest sensor-noise variance evaluated (mmHg^2), as for the study: a standard deviation
#: of 10 mmHg already buries the diastolic pressure; far beyond, no beat is detected and
#: every accuracy would be NaN.
MAX_NOISE_VARIANCE = 100.0
#: The first line of a detections file written by ``vadlab detect``.
DETECTIONS_HEADER = ",".join(OUTPUT_COLUMNS)


def _noise_list(text: str) -> list[float]:
    """argparse type of ``--noise``: comma-separated variances (mmHg^2)."""
    parts = [p.strip() for p in text.split(",")]
    if not parts or any(p == "" for p in parts):
        raise argparse.ArgumentTypeError(
            f"expected comma-separated variances (mmHg^2), e.g. 0,1,2,3,4; got {show(text)}")
    out = []
    for p in parts:
        try:
            v = parse_number(p, "noise")
        except InputError:
            raise argparse.ArgumentTypeError(
                f"{p!r} is not a number (expected variances in mmHg^2, e.g. 0,1,2,3,4)") from None
        if not 0 <= v <= MAX_NOISE_VARIANCE:
            raise argparse.ArgumentTypeError(
                f"variances must be finite and >= 0 mmHg^2 and at most {MAX_NOISE_VARIANCE:g} "
                f"(a 10 mmHg standard deviation), got {show(p)}")
        out.append(v)
    if len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"duplicate variance in {text!r}")
    return out


def check_detections_out(out: Path, src: Path) -> None:
    """Refuse an ``--out`` of ``detect`` that is a folder, the input, or an unrelated file."""
    if out.is_dir():
        raise InputError(f"out: {out} is a folder; give a CSV file name")
    try:
        same = out.exists() and src.exists() and out.samefile(src)
    except OSError:
        same = False
    if same:
        raise InputError(f"out: {out} is the input file; choose another output file")
    if out.exists():
        try:
            with open(out, encoding="utf-8") as fh:
                first = fh.readline().strip()
        except (OSError, UnicodeDecodeError):
            first = None
        if first != DETECTIONS_HEADER:
            raise InputError(f"out: {out} exists and is not a detections file written by "
                             "vadlab detect; choose another file name")


def find_gaps(lvp: np.ndarray, time_s: np.ndarray) -> list[tuple[float, float, int]]:
    """Runs of missing samples (NaN, +-inf, |p| > 1e6 mmHg) as the detector sees them.

    Returns
    -------
    list of (start_time_s, duration_s, samples)
        ``duration_s`` is the number of missing samples times the mean time step.
    """
    bad = ~(np.abs(lvp) <= _MAX_ABS_MMHG)
    if not bad.any():
        return []
    dt = float(np.mean(np.diff(time_s))) if time_s.size > 1 else 0.0
    edges = np.diff(np.concatenate(([0], bad.astype(np.int8), [0])))
    starts = np.nonzero(edges == 1)[0]
    stops = np.nonzero(edges == -1)[0]
    return [(float(time_s[a]), (b - a) * dt, int(b - a)) for a, b in zip(starts, stops)]


# --------------------------------------------------------------------------------------
# vadlab detect
# --------------------------------------------------------------------------------------
def cmd_detect(args) -> int:
    """``vadlab detect INPUT.csv --fs 200 --out OUT.csv``."""

    src, out = Path(args.input), check_out_name(args.out)
    check_detections_out(out, src)
    settings = default_detector_settings()
    if args.fs != settings.fs:
        if args.fs <= 2.0 * settings.stop_hz:
            raise InputError(f"fs: must be above {2.0 * settings.stop_hz:g} Hz (twice the filter's "
                             f"{settings.stop_hz:g} Hz stop frequency), got {args.fs:g}")
        settings = settings.replace(fs=args.fs)
    # streamed: the file is read, checked and detected block by block, the detections
    # written as found (atomic: a failed run keeps the old file)
    found = detect_file(src, out, settings)
    gaps = found.gaps
    print(f"{found.beats} beats detected in {found.duration_s:.1f} s of LV pressure "
          f"({found.samples} samples at {args.fs:g} Hz); LVEDP {found.lvedp_mean:.2f} mmHg "
          f"(range {found.lvedp_min:.2f} to {found.lvedp_max:.2f}); wrote {out}")
    if gaps:
        missing = sum(g[2] for g in gaps)
        shown = ", ".join(f"{t:.3f} s ({d:.3f} s)" for t, d, _ in gaps[:5])
        more = f", and {len(gaps) - 5} more" if len(gaps) > 5 else ""
        print(f"{len(gaps)} gap(s) of missing samples (NaN), {missing} samples in all, skipped by the detector: "
              f"at {shown}{more}")
    return 0


def _fmt_list(values) -> str:
    return ",".join(f"{v:g}" for v in values)


def _eval_command(args) -> str:
    """The canonical command line of a detect-eval run (every option spelled out)."""
    return (f"vadlab detect-eval --patients {args.patients} --noise {_fmt_list(args.noise)} --seed {args.seed} "
            f"--scenarios {shlex.quote(args.scenarios)} --duration {args.duration:g} --onset {args.onset:g} "
            + (f"--preset {shlex.quote(args.preset)} " if args.preset != DEFAULT_PRESET else "")
            + ("--include-suction " if args.include_suction else "") + f"--out {shlex.quote(str(args.out))}")


def _tune_command(args) -> str:
    """The canonical command line of a tune-detector run (every option that matters)."""
    return (f"vadlab tune-detector --patients {args.patients} --seed {args.seed} "
            f"--scenarios {shlex.quote(args.scenarios)} --filters {args.filters} --duration {args.duration:g} --write")


# --------------------------------------------------------------------------------------
# vadlab detect-eval
# --------------------------------------------------------------------------------------
def cmd_detect_eval(args) -> int:
    """``vadlab detect-eval --patients N --noise 0,1,2,3,4 --seed S --out DIR``."""
    if getattr(args, "paper", False):     # the options given beside --paper win over it
        given = getattr(args, "given_options", set())
        for name, value in paper.settings("detect-eval").items():
            if name not in given:
                setattr(args, name, ",".join(value) if name == "scenarios" else value)
        print_paper_reading(args, "detect-eval")
    if args.onset >= args.duration:
        raise InputError(f"onset: the scenario would start at {args.onset:g} s, at or after the end "
                         f"of each run (--duration {args.duration:g} s); nothing would change")
    preset = _check_preset(preset_of(args.preset, args.model, DEFAULT_PRESET))
    scenarios = _check_scenarios(None if args.scenarios == "all" else args.scenarios, preset)
    check_evaluation_size(args.duration, 1 if args.scheduler else check_workers(args.workers))
    protocol = PAPER_PROTOCOL.replace(duration_s=args.duration, onset_s=args.onset,
                                      exclude_suction=not args.include_suction)
    settings = default_detector_settings()
    if args.scheduler:
        connect(args.scheduler).close()           # fail fast (exit 2) before touching --out
    with output_lock(check_out_name(args.out), kind="detect-eval") as out:
        return _detect_eval(args, scenarios, protocol, settings, out, preset)


def _detect_eval(args, scenarios, protocol, settings, out, preset) -> int:
    out = prepare_output_dir(out, kind="detect-eval")
    t0 = time.perf_counter()
    table = evaluate_detector(args.patients, scenarios, args.noise, args.seed, settings, args.workers,
                              protocol=protocol, scheduler=args.scheduler, preset=preset,
                              pump=args.pump)
    elapsed = time.perf_counter() - t0
    assert tuple(table.columns[: len(TABLE4_COLUMNS)]) == TABLE4_COLUMNS
    write_csv(table, out / "table4.csv", float_format="%.6g")
    write_csv(compare_with_paper(table), out / "table4_comparison.csv", float_format="%.6g")
    # Fig. 3's scenario, or its counterpart on a model with no pulmonary circulation
    fig_scenario = "rest-exercise" if expresses(nominal_patient(preset).model, "rest-exercise") \
        else COUNTERPARTS["rest-exercise"]
    fig = plot_fig3(seed=args.seed, patient=0, scenario=fig_scenario, variance=2.0, settings=settings,
                    protocol=protocol, preset=preset, pump=args.pump)
    save_figure(fig, out / "fig3_detection.png", dpi=110)
    meta = {
        "command": _eval_command(args),
        "patients_per_scenario": args.patients,
        "scenarios": scenarios,
        "noise_variances": args.noise,
        "seed": args.seed,
        "preset": preset,
        "scheduler": args.scheduler or "",
        "protocol": {**{k: getattr(protocol, k) for k in ("rpm", "duration_s", "onset_s",
                                                          "warmup_s", "tolerance_s",
                                                          "exclude_suction")},
                     # the constant speed actually used: the pump's nominal unless given
                     "rpm": protocol.rpm if protocol.rpm is not None
                     else nominal_patient(preset, args.pump).pump.nominal_speed_rpm,
                     "pump": nominal_patient(preset, args.pump).pump.name},
        "settings": {k: getattr(settings, k) for k in settings.__dataclass_fields__},
        "latency_ms": "internal: detection time (step 7) - LVEDP actual time (step 8); "
                      "onset_latency_ms: detection time - true onset of systole",
        "noise_seed": "vadlab.experiments.noise stream DETECTOR_EVALUATION: noise_sequence(n, variance, "
                      "[seed, scenario_key(scenario), patient, 2]) (all levels share it)",
        "elapsed_s": round(elapsed, 1),
    }
    write_text(out / "detect_eval.json", json.dumps(meta, indent=2) + "\n")
    allrow = table[table["scenario"] == "all"].iloc[0]
    print(f"evaluated {len(scenarios)} scenario(s) x {args.patients} patient(s) x {len(args.noise)} noise level(s) "
          f"in {elapsed:.1f} s")
    print(f"all: accuracy {allrow['accuracy_mmHg_mean']:.2f} +- {allrow['accuracy_mmHg_std']:.2f} mmHg, "
          f"latency {allrow['latency_ms_mean']:.2f} +- {allrow['latency_ms_std']:.2f} ms "
          f"(after the true onset {allrow['onset_latency_ms_mean']:.2f} +- {allrow['onset_latency_ms_std']:.2f} ms), "
          f"{allrow['detection_rate']:.2%} of {int(allrow['beats'])} beats found, "
          f"{allrow['false_rate']:.2%} false detections")
    if allrow["failed_simulations"]:
        print(f"{int(allrow['failed_simulations'])} patient run(s) failed (circulation collapsed) "
              f"and are left out; failed_simulations in table4.csv says where")
    print(f"wrote {out / 'table4.csv'}, {out / 'table4_comparison.csv'} and {out / 'fig3_detection.png'}")
    return 0


# --------------------------------------------------------------------------------------
# vadlab tune-detector
# --------------------------------------------------------------------------------------
def cmd_tune_detector(args) -> int:
    """``vadlab tune-detector --patients N --seed S [--write]``."""


    if args.seed == 1:
        raise InputError("seed: 1 is the evaluation cohort (detect-eval, study); tune on another seed, e.g. 1001")
    scenarios = _check_scenarios(args.scenarios)
    check_evaluation_size(args.duration, check_workers(args.workers))
    protocol = PAPER_PROTOCOL.replace(duration_s=args.duration)
    grid = DEFAULT_GRID
    if args.filters == "current":
        d = DetectorSettings(alpha=1.0, beta=0.4)
        grid = dataclasses.replace(grid, filters=((d.pass_ripple_db, d.stop_atten_db),))
    if not args.out:
        return _tune_detector(args, scenarios, protocol, grid, None)
    with output_lock(check_out_name(args.out), kind="tune-detector") as out:
        return _tune_detector(args, scenarios, protocol, grid, prepare_output_dir(out, "tune-detector"))


def _tune_detector(args, scenarios, protocol, grid, out) -> int:
    t0 = time.perf_counter()
    res = tune_detector(args.patients, args.seed, scenarios, grid, args.workers, protocol)
    elapsed = time.perf_counter() - t0
    cols = ["alpha", "beta", "pass_ripple_db", "stop_atten_db", "filter_order", "accuracy_mmHg_0", "accuracy_mmHg_4",
            "latency_ms_0", "latency_ms_4", "onset_latency_ms_4", "detection_rate_4", "false_rate_4", "objective"]
    cols = [c for c in cols if c in res.table.columns]
    print(f"tuned on {len(scenarios)} scenario(s) x {args.patients} patient(s), seed {args.seed}, "
          f"{grid.size()} candidates, in {elapsed:.1f} s; best 10:")
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(res.table[cols].head(10).to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    b = res.best
    print(f"best: alpha={b.alpha:g} beta={b.beta:g} pass_ripple_db={b.pass_ripple_db:g} "
          f"stop_atten_db={b.stop_atten_db:g} objective={res.objective:.4g}")
    if out is not None:
        write_csv(res.table, out / "tuning_grid.csv", float_format="%.6g")
        print(f"wrote {out / 'tuning_grid.csv'}")
    if args.write:
        command = _tune_command(args)
        path = write_detector_toml(res, command)
        print(f"wrote {path}")
        d = DetectorSettings(alpha=b.alpha, beta=b.beta)
        if (d.pass_ripple_db, d.stop_atten_db) != (b.pass_ripple_db, b.stop_atten_db):
            print(f"NOTE: the tuned filter ({b.pass_ripple_db:g} dB / {b.stop_atten_db:g} dB) differs from the "
                  f"DetectorSettings defaults ({d.pass_ripple_db:g} dB / {d.stop_atten_db:g} dB); set "
                  "pass_ripple_db / stop_atten_db in src/vadlab/sensing/detector.py to match")
    return 0


def register(sub) -> None:
    """Add ``detect``, ``detect-eval`` and ``tune-detector`` to the ``vadlab`` subparsers.

    A bad option value gives a one-line message naming the option, e.g.
    ``argument --noise: 'a' is not a number`` (:mod:`vadlab.cli.common`).
    """
    p = sub.add_parser("detect", help="detect LVEDP beat by beat in an LV pressure CSV (time_s,lvp_mmHg)")
    p.add_argument("input", help="CSV with a header containing time_s and lvp_mmHg (empty or NaN = dropout)")
    p.add_argument("--fs", type=positive_float, default=200.0, help="sampling rate, Hz (default 200)")
    p.add_argument("--out", required=True, help="output CSV: detection_time_s,lvedp_time_s,lvedp_mmHg")
    p.set_defaults(func=cmd_detect)

    p = sub.add_parser("detect-eval", help="evaluate the LVEDP detector on the virtual cohort (paper Table IV, Fig. 3)")
    p.add_argument("--paper", action="store_true",
                   help="the paper's reading of Table IV: 100 patients per scenario of the "
                        "paper's patient reading (preset table-v-fit) at noise variances 0-4 and "
                        "2400 rpm; prints what the paper does not specify and what was chosen "
                        "(options given beside it win)")
    p.add_argument("--patients", type=positive_int, default=100, help="patients per scenario (100)")
    p.add_argument("--noise", type=_noise_list, default=[0.0, 1.0, 2.0, 3.0, 4.0],
                   help="noise variances, mmHg^2 (default 0,1,2,3,4)")
    p.add_argument("--seed", type=non_negative_int, default=1, help="cohort seed (default 1, the study's)")
    p.add_argument("--scenarios", default="all", help="all (default) or a comma-separated list")
    p.add_argument("--workers", type=positive_int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--scheduler", default=None,
                   help="Dask scheduler address tcp://host:port (instead of local workers)")
    add_block_options(p)
    p.add_argument("--preset", default=None,
                   help=f"nominal parameter set of the patients (default {DEFAULT_PRESET}, the "
                        f"study's, or the --model's default preset)")
    p.add_argument("--duration", type=positive_float, default=300.0, help="seconds per run (300)")
    p.add_argument("--onset", type=positive_float, default=150.0, help="scenario onset, s (150)")
    p.add_argument("--include-suction", action="store_true",
                   help="also score beats in which the LV is in suction (default: counted apart, suction_* columns)")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=cmd_detect_eval)

    p = sub.add_parser("tune-detector", help="tune alpha, beta (and the filter's dB spec) on a training cohort")
    p.add_argument("--patients", type=positive_int, default=10, help="training patients per scenario (10)")
    p.add_argument("--seed", type=non_negative_int, default=1001,
                   help="training seed (default 1001; not 1, the evaluation cohort)")
    p.add_argument("--scenarios", default="all", help="all (default) or a comma-separated list")
    p.add_argument("--filters", choices=("grid", "current"), default="grid",
                   help="grid: also search the filter's dB spec (default); current: keep the DetectorSettings filter")
    p.add_argument("--workers", type=positive_int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--duration", type=positive_float, default=300.0, help="seconds per run (300)")
    p.add_argument("--out", default=None, help="optional folder for tuning_grid.csv (every candidate)")
    p.add_argument("--write", action="store_true", help="write alpha, beta and provenance to data/detector.toml")
    p.set_defaults(func=cmd_tune_detector)

"""``vadlab calibrate``: fit the nominal LVAD patient to the paper's own figures."""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path

from vadlab.cli.common import add_model_option, non_negative_int, positive_int, require_model
from vadlab.errors import InputError, show
from vadlab.workflows.calibrate import (
    CALIBRATION_SEED,
    METHOD_DEFAULTS,
    METHODS,
    CalibrationSettings,
    _data_preset_path,
    calibrate,
    check_preset_out,
    write_preset,
)
from vadlab.workflows.calibrate_clinical import (
    ClinicalSpec,
    calibrate_clinical,
    write_clinical_preset,
)
from vadlab.workflows.study.config import StudyConfig


def _bounds(text: str) -> dict:
    out = {}
    for item in text.split(","):
        if not item.strip():
            continue
        try:
            name, rng = item.split("=")
            lo, hi = (float(v) for v in rng.split(":"))
        except ValueError:
            raise InputError(f"bounds: expected NAME=LOW:HIGH[,...], got {show(item)}") from None
        out[name.strip()] = (lo, hi)
    return out


def _start(text: str) -> dict:
    out = {}
    for item in text.split(","):
        if not item.strip():
            continue
        try:
            name, value = item.split("=")
            out[name.strip()] = float(value)
        except ValueError:
            raise InputError(f"start: expected NAME=VALUE[,...], got {show(item)}") from None
    return out


def cmd_clinical(args) -> int:
    """``--method clinical``: the clinical patient (issue 20), written into ``--out`` (a
    copy of the ``clinical`` preset file whose fitted entries are replaced)."""
    spec = ClinicalSpec.load()
    base = _data_preset_path(spec.base_preset)
    out = Path(args.out)
    if out.resolve() != base.resolve():
        out = check_preset_out(args.out)   # before the calibration; written once, after it

    def progress(i, values, j):
        vals = ", ".join(f"{k} {v:.4g}" for k, v in values.items())
        print(f"vadlab calibrate: evaluation {i}: {vals}: {j:+.4f}", file=sys.stderr,
              flush=True)

    # None (not given): the clinical method's own budget (data/clinical/calibration.toml)
    result = calibrate_clinical(spec, max_evaluations=args.max_evaluations,
                                progress=progress)
    command = " ".join(shlex.quote(a) for a in ["vadlab"] + sys.argv[1:])
    path = write_clinical_preset(result, out, command=command, template=base)
    print(json.dumps({"values": result.values, "objective": result.objective,
                      "terms": result.terms, "evaluations": result.evaluations,
                      "wall_s": round(result.wall_s, 1)}, indent=2))
    print(f"wrote {path}")
    return 0


def cmd_calibrate(args) -> int:
    require_model(args, "calibrate", "lim2010", "it fits the lim2010 patient to the paper's "
                  "SAE and LVP figures, which no other model was published against")
    if args.method == "clinical":
        return cmd_clinical(args)
    out = check_preset_out(args.out)       # before the calibration, not after it
    names = tuple(p.strip() for p in (args.parameters or "").split(",") if p.strip())
    bounds = _bounds(args.bounds or "")
    start = _start(args.start or "")
    settings = CalibrationSettings(parameters=names, bounds=bounds, start=start,
                                   base_preset=args.base, seed=args.seed,
                                   patients=args.patients,
                                   max_evaluations=(CalibrationSettings().max_evaluations
                                                    if args.max_evaluations is None
                                                    else args.max_evaluations),
                                   config=StudyConfig(preset=args.base), method=args.method,
                                   generations=args.generations, population=args.population)

    def progress(i, values, j):
        vals = ", ".join(f"{k} {v:.4g}" for k, v in values.items())
        if isinstance(i, str):          # a generation of the global search: its best point
            print(f"vadlab calibrate: global search, {i}: best {vals}", file=sys.stderr,
                  flush=True)
            return
        print(f"vadlab calibrate: evaluation {i}: {vals}: {j:+.4f}", file=sys.stderr,
              flush=True)

    result = calibrate(settings, workers=args.workers, progress=progress)
    command = " ".join(shlex.quote(a) for a in ["vadlab"] + sys.argv[1:])
    path = write_preset(result, out, name=args.name, command=command)
    print(json.dumps({"values": result.values, "objective": result.objective,
                      "residuals": result.residuals, "summary": result.summary,
                      "clinical_checks": {k: v["ok"] for k, v in result.checks.items()},
                      "hemodynamics": result.hemodynamics,
                      "evaluations": len(result.evaluations), "wall_s": round(result.wall_s, 1)},
                     indent=2))
    print(f"wrote {path}")
    return 0


def register(sub) -> None:
    """Add ``calibrate`` to the ``vadlab`` command."""
    d = CalibrationSettings()
    p = sub.add_parser("calibrate", help="fit the nominal LVAD patient to Table V's PID column "
                                         "and Table IV's SNR")
    p.add_argument("--method", default=d.method, choices=METHODS + ("clinical",),
                   help="global (default, reproduces the shipped lvad preset): a differential "
                        "evolution on the nominal patient, then Nelder-Mead on the calibration "
                        "cohort, fitting Table V's PID column and Table IV's SNR; joint: the "
                        "Nelder-Mead stage alone; snr: Eeslvf to Table IV's SNR and Vtotal to "
                        "the centre of 3-15 mmHg, Table V validated (the earlier default); "
                        "clinical: the clinical patient to published clinical haemodynamics "
                        "(data/clinical/calibration.toml; --out may be the clinical preset "
                        "file itself)")
    p.add_argument("--parameters", default=None,
                   help="Table I parameters to fit (default: the method's own; global and "
                        f"joint: {','.join(METHOD_DEFAULTS['global'])}; snr: Eeslvf,Vtotal)")
    p.add_argument("--bounds", default=None,
                   help="NAME=LOW:HIGH for each parameter (default: the method's own, "
                        "docs/model.md)")
    p.add_argument("--start", default=None, help="NAME=VALUE starting values (default: base)")
    p.add_argument("--base", default=d.base_preset, help=f"preset changed (default {d.base_preset})")
    add_model_option(p)
    p.add_argument("--patients", type=positive_int, default=d.patients,
                   help=f"calibration patients per scenario (default {d.patients})")
    p.add_argument("--seed", type=non_negative_int, default=CALIBRATION_SEED,
                   help=f"calibration seed (default {CALIBRATION_SEED}; studies use 1, tuning 1001)")
    p.add_argument("--max-evaluations", type=positive_int, default=None,
                   help=f"objective evaluations (default {d.max_evaluations}; --method "
                        "clinical: its calibration file's)")
    p.add_argument("--generations", type=positive_int, default=d.generations,
                   help=f"global: differential-evolution generations (default {d.generations})")
    p.add_argument("--population", type=positive_int, default=d.population,
                   help=f"global: population per parameter (default {d.population})")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="local worker processes (default all cores)")
    p.add_argument("--name", default="lvad", help="name of the preset written")
    p.add_argument("--out", required=True, help="parameter TOML to write")
    p.set_defaults(func=cmd_calibrate)

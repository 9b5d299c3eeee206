"""``vadlab validate``: the nominal patient (and its cohort) against clinical references.

::

    vadlab validate [--preset clinical] [--model M] [--pump P] [--cohort N]
                    [--scenarios all|NAME[,NAME]] [--cohort-conditions all|on_support]
                    [--seed 1] [--settle 60] [--beats 10] [--bsa 1.9] [--targets LIST]
                    [--json] [--out DIR] [--resume]

Prints every check (model value, reference range with its spread and source, in range or
not, scored or not, target or check) and, for those out of range, the cause; with
``--cohort N`` the cohort's median and IQR per check and the fraction meeting each
right-side criterion.  ``--out`` writes the folder (:mod:`vadlab.workflows.validate`).
Every bad value ends with one line ``vadlab: error: <field>: ...`` and exit code 2, before
anything is simulated or written.
"""

from __future__ import annotations

import json
import math
import shlex
import sys

from vadlab.cli.common import (
    add_block_options,
    non_negative_int,
    number,
    positive_float,
    positive_int,
    preset_of,
    print_written,
)
from vadlab.errors import InputError
from vadlab.model.parameters import DEFAULT_PRESET
from vadlab.io import check_out_name, check_foreign
from vadlab.report.validation import write_validation_figures
from vadlab.scenarios.scenario import resolve_scenarios
from vadlab.workflows.validate import (
    COHORT_CONDITIONS,
    ValidateConfig,
    as_json,
    run_validate,
    validate,
)


def config_from_args(args) -> ValidateConfig:
    targets = tuple(t.strip() for t in (args.targets or "").split(",") if t.strip())
    return ValidateConfig(preset=preset_of(args.preset, args.model, DEFAULT_PRESET), pump=args.pump,
                          cohort=args.cohort, scenarios=tuple(resolve_scenarios(args.scenarios)),
                          seed=args.seed, cohort_conditions=args.cohort_conditions,
                          settle_s=args.settle, beats=args.beats, bsa_m2=args.bsa,
                          targets=targets)


def _fmt(v) -> str:
    return "NaN" if v is None or not math.isfinite(v) else f"{v:.3g}"


def print_text(result) -> None:
    cfg = result.config
    params = cfg.nominal_patient()
    t = result.tally
    print(f"clinical validation of {params.name} ({params.model.name} on {params.pump.name}, "
          f"nominal {params.pump.nominal_speed_rpm:g} rpm; {cfg.settle_s:g} s settled, "
          f"{cfg.beats} beats, BSA {cfg.settings().bsa():g} m^2)")
    print(f"{'':3s} {'check':32s} {'model':>12s}  {'reference range':34s} {'role':10s} source")
    for c in result.checks:
        mark = ("ok " if c.in_range else "OUT") if c.scored else ("(ok)" if c.in_range else "(--)")
        print(f"{mark:4s}{c.name:32s} {_fmt(c.value):>8s} {c.unit:10.10s} {c.range:34.34s} "
              f"{c.role:10s} {c.source} [{c.verified}]")
    print(f"scored checks in range: {t['in_range']} of {t['scored']} (targets "
          f"{t['target_in_range']}/{t['target_scored']}, checks {t['check_in_range']}/"
          f"{t['check_scored']}, unassigned {t['unassigned_in_range']}/{t['unassigned_scored']}); "
          f"{t['unscored']} printed only ((ok)/(--): not verified at the source, or a duplicate)")
    outs = [c for c in result.checks if not c.in_range]
    if outs:
        print("out of range:")
        for c in outs:
            print(f"  {c.name}: {c.cause}")
    if result.cohort_summary is not None:
        rs = result.right_side
        print(f"cohort: {cfg.cohort} patients x {len(cfg.scenarios)} scenarios at the controller "
              f"start ({rs['patients_measured']} measured; conditions {cfg.cohort_conditions})")
        print(f"  right side: RAP < PA diastolic {_pct(rs.get('sup_rap_below_pad'))}, PA systolic "
              f"in range {_pct(rs.get('sup_pa_systolic'))}, both "
              f"{_pct(rs.get('every_right_side_criterion'))} (PA systolic: the check's range)")
        print(f"  inclusion rule's right side ({rs.get('rule_right_side')}): RAP < PA "
              f"diastolic {_pct(rs.get('rule_rap_below_pad'))}, PA systolic in the rule's "
              f"range {_pct(rs.get('rule_pa_systolic'))}, both "
              f"{_pct(rs.get('rule_every_right_side_criterion'))}; largest RAP - PA diastolic "
              f"{rs.get('max_rap_minus_pad_mmHg', float('nan')):.2f} mmHg")
        for x in rs.get("not_measured", []):
            print(f"  not measured: {x}")
        print(f"  {'check':32s} {'median':>9s} {'IQR':>21s} {'in range':>9s}")
        for r in result.cohort_summary.itertuples():
            print(f"  {r.check:32s} {_fmt(r.median):>9s} {_fmt(r.q1):>10s} to {_fmt(r.q3):<7s} "
                  f"{_pct(r.fraction_in_range):>9s}")


def _pct(x) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:.0f} %"


def cmd_validate(args) -> int:
    config = config_from_args(args)
    if args.resume and not args.out:
        raise InputError("resume: needs --out (the folder to resume)")
    if args.out:
        out = check_out_name(args.out)
        check_foreign(out, "validate")                      # before anything is simulated
        command = " ".join(shlex.quote(a) for a in ["vadlab"] + sys.argv[1:])
        result = run_validate(config, out, resume=args.resume,
                              figures=lambda r, root: write_validation_figures(r, root, command))
    else:
        result = validate(config)
    if args.json:
        print(json.dumps(as_json(result), indent=2))
    else:
        print_text(result)
    if args.out and not args.json:
        print_written(f"vadlab validate: {result.wall_s:.1f} s; wrote {args.out}",
                      {k: str(v) for k, v in result.paths.items()})
    return 0


def register(sub) -> None:
    """Add ``validate`` to the ``vadlab`` command."""
    p = sub.add_parser("validate", help="the nominal patient (and its cohort) against published "
                                        "clinical haemodynamics (catheter, ramp, exercise, tilt)",
                       description="Every clinical check of data/clinical/references.toml: "
                                   "model value, reference range with spread and source, in "
                                   "range or not, with the cause when not (docs/validation.md).")
    p.add_argument("--preset", default=None,
                   help="nominal patient (default clinical, the study's)")
    add_block_options(p)
    p.add_argument("--cohort", type=non_negative_int, default=0,
                   help="also the study's accepted cohort: N patients per scenario at the "
                        "controller start (default 0: the nominal patient only)")
    p.add_argument("--scenarios", default="all",
                   help="the scenarios whose cohorts are measured: all (the six of Table II) or "
                        "a comma-separated list")
    p.add_argument("--cohort-conditions", default="all", choices=COHORT_CONDITIONS,
                   help="all (every condition per patient, ~2-5 s each) or on_support (only "
                        "the values at the controller start)")
    p.add_argument("--seed", type=non_negative_int, default=1, help="the study's seed (default 1)")
    p.add_argument("--settle", type=positive_float, default=60.0,
                   help="seconds simulated before averaging, per condition (default 60)")
    p.add_argument("--beats", type=number(integer=True, minimum=2), default=10,
                   help="beats averaged (default 10)")
    p.add_argument("--bsa", type=positive_float, default=None,
                   help="body surface area of the cardiac index, m^2 (default: the reference "
                        "file's, 1.9)")
    p.add_argument("--targets", default=None,
                   help="comma-separated references that were calibration targets (the others "
                        "become out-of-sample checks; default: the file's roles)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--out", default=None, help="write the folder (checks, figures, page)")
    p.add_argument("--resume", action="store_true",
                   help="rerun into a folder that holds this validation (same options)")
    p.set_defaults(func=cmd_validate)


__all__ = ["cmd_validate", "config_from_args", "print_text", "register"]

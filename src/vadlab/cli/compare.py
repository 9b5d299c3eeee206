"""Command-line entry point of the controller benchmark: ``vadlab compare``.

::

    vadlab compare [--controllers all|NAME,...] [--scenarios challenge|all|NAME,...]
                   [--patients 20] [--sensors all|implant|pump-only] [--preset clinical]
                   [--model lim2010|simaan2009|lim2010,simaan2009]
                   [--gains rule|preset] [--seed 1] [--noise-variance 0]
                   [--workers N] [--scheduler ADDRESS] [--resume] [--chunk-patients 1]
                   --out DIR

Every bad value (unknown controller or scenario, a controller that needs a signal the
sensor set cannot give ...) ends with one line ``vadlab: error: <field>: ...`` and exit code
2, before anything is simulated or written.
"""

from __future__ import annotations

from vadlab.cli.common import (
    non_negative_float,
    non_negative_int,
    positive_float,
    print_written,
)
from vadlab.cli.study import failed_runs_text
from vadlab.errors import InputError, show
from vadlab.experiments.execution import connect
from vadlab.experiments.guard import DEFAULT_CALL_BUDGET_S
from vadlab.io import check_out_name, output_lock
from vadlab.circulation import MODELS
from vadlab.model.parameters import DEFAULT_PRESET, ParameterSet, preset_for_model
from vadlab.report.compare import write_compare_report
from vadlab.report.cross_model import write_cross_model_report
from vadlab.report.export import FORMATS, export_results
from vadlab.scenarios.protocol import Protocol
from vadlab.scenarios.scenario import resolve_scenarios, shared_scenarios

#: The benchmark's nominal patient without --model or --preset.
from vadlab.workflows.compare import (
    DEFAULT_WEIGHTS,
    SENSOR_SETS,
    check_compare,
    describe_weights,
    make_config,
    parse_weights,
    run_compare,
)
from vadlab.workflows.study.store import column_dictionary
from vadlab.workflows.study.study import local_processes


def _positive_int(text, field: str) -> int:
    try:
        value = int(str(text).strip())
    except (TypeError, ValueError):
        raise InputError(f"{field}: must be a positive integer, got {show(text)}") from None
    if value < 1:
        raise InputError(f"{field}: must be a positive integer, got {value}")
    return value


def _models(args) -> list[str]:
    """The circulation models of ``--model`` (none: the preset's)."""
    if args.model is None:
        return []
    names = [m.strip() for m in str(args.model).split(",") if m.strip()]
    if not names or len(set(names)) != len(names):
        raise InputError(f"model: expected distinct circulation model names, got "
                         f"{show(args.model)}")
    for m in names:
        MODELS.get(m)                           # one line for an unknown model
    return names


def _config(args, preset: str, scenarios, pump: str | None = None):
    protocol = Protocol(update=args.update) if args.update else Protocol()
    return make_config(patients=_positive_int(args.patients, "patients"),
                       scenarios=scenarios, controllers=args.controllers,
                       sensors=args.sensors, preset=preset, seed=args.seed,
                       noise_variance=args.noise_variance, gains=args.gains,
                       protocol=protocol,
                       chunk_patients=_positive_int(args.chunk_patients, "chunk-patients"),
                       controller_budget_s=args.controller_budget, pump=pump)


def cmd_compare(args) -> int:
    workers = None if args.workers is None else _positive_int(args.workers, "workers")
    if args.gains not in ("rule", "preset"):
        raise InputError(f"gains: must be 'rule' or 'preset', got {show(args.gains)}")
    models = _models(args)
    if len(models) > 1:
        return _cmd_cross_model(args, models, workers)
    preset = preset_for_model(models[0] if models else None, args.preset, DEFAULT_PRESET)
    config = _config(args, preset, args.scenarios,
                     None if args.pump in (None, "own") else args.pump)
    weights = parse_weights(args.weights) if args.weights else DEFAULT_WEIGHTS
    out = check_out_name(args.out)
    check_compare(config, processes=local_processes(workers, args.scheduler))
    if args.scheduler:
        connect(args.scheduler).close()          # fail fast (exit 2) before touching --out
    with output_lock(out, kind="compare"):       # held until the report is written
        run = run_compare(config, out, workers=workers, scheduler=args.scheduler,
                          resume=args.resume, weights=weights)
        paths = {**run.paths, **write_compare_report(run)}
        if args.format == "mat":          # compare writes results.csv anyway
            paths.update(export_results(run.results, out, "mat",
                                        dictionary=column_dictionary(run.results.columns),
                                        info={"command": "vadlab compare",
                                              "preset": config.preset, "seed": config.seed}))
            paths.update(export_results(run.leaderboard, out, "mat", stem="leaderboard",
                                        info={"command": "vadlab compare"}))
    t = run.timing
    print_written(f"vadlab compare: {t['runs_total']} runs in {out} "
                  f"({t['runs_computed']} computed in {t['wall_s']:.1f} s)"
                  f"{failed_runs_text(run.results)}", paths)
    print(f"overall rank rewards {describe_weights(run.weights)}; constant speed is the "
          f"reference row (leaderboard.csv, report.html)")
    return 0


def _cmd_cross_model(args, models, workers) -> int:
    """``--model a,b``: the benchmark on each model's nominal patient (``DIR/<model>/``), on
    the scenarios every model expresses, then the cross-model tables (``DIR/cross_model*``)."""
    if args.preset is not None:
        raise InputError("preset: with several --model each runs on its own nominal patient; "
                         "leave --preset out")
    blocks = [MODELS.get(m) for m in models]
    kept, mapped = shared_scenarios(resolve_scenarios(args.scenarios), blocks)
    if not kept:
        raise InputError(f"scenarios: none of {args.scenarios!r} can run on every model of "
                         f"--model {args.model}")
    for name, alt in mapped.items():
        print(f"vadlab compare: {name} " + (f"runs as {alt} (without its Rpa change) on every "
                                            f"model" if alt else "is left out: not every model "
                                            "can express it"))
    presets = {m: preset_for_model(m, None, DEFAULT_PRESET) for m in models}
    # one pump for every model (the first model's nominal patient's unless --pump names
    # one; "own": each its own), so that only the circulation model changes
    pump = ParameterSet.preset(presets[models[0]]).pump.name if args.pump is None \
        else (None if args.pump == "own" else args.pump)
    print(f"vadlab compare: every model's patients on "
          + (f"the {pump} pump" if pump else "their own pump"))
    configs = {m: _config(args, presets[m], kept, pump) for m in models}
    weights = parse_weights(args.weights) if args.weights else DEFAULT_WEIGHTS
    out = check_out_name(args.out)
    for config in configs.values():
        check_compare(config, processes=local_processes(workers, args.scheduler))
    if args.scheduler:
        connect(args.scheduler).close()
    runs, paths = {}, {}
    with output_lock(out, kind="compare"):
        for m, config in configs.items():
            run = run_compare(config, out / m, workers=workers, scheduler=args.scheduler,
                              resume=args.resume, weights=weights)
            paths.update({f"{m}:{k}": v for k, v in {**run.paths,
                                                     **write_compare_report(run)}.items()})
            runs[m] = run
        paths.update(write_cross_model_report(runs, out, mapped))
    total = sum(r.timing["runs_total"] for r in runs.values())
    print_written(f"vadlab compare: {total} runs on {', '.join(models)} in {out}", paths)
    return 0


def register(sub) -> None:
    """Add ``compare`` to the ``vadlab`` command."""
    p = sub.add_parser("compare", help="benchmark of the field's controllers: controllers x "
                       "challenge scenarios x patients -> leaderboard and report")
    p.add_argument("--controllers", default="all",
                   help="all (every benchmark controller the sensor set serves) or a "
                        "comma-separated list of registry names")
    p.add_argument("--scenarios", default="challenge",
                   help="challenge (default), all (the paper's six) or a comma-separated list; "
                        "baseline (no change) may join them as the reference in which no "
                        "controller should move, not alone")
    p.add_argument("--patients", default="20", help="patients (patient 0 is the nominal one)")
    p.add_argument("--sensors", default="all", choices=None,
                   help=f"sensor set: {', '.join(SENSOR_SETS)} (default all)")
    p.add_argument("--preset", default=None, help="parameter preset of the nominal patient "
                   "(default clinical, the study's, or the --model's nominal patient)")
    p.add_argument("--model", default=None,
                   help="circulation model(s): one name runs the benchmark on that model's "
                        "nominal patient; several, comma-separated (lim2010,simaan2009), run it "
                        "on each on the scenarios all of them express and write the "
                        "cross-model report (Kendall's tau, verdicts that hold or flip)")
    p.add_argument("--pump", default=None,
                   help="the pump every patient wears (a pump name, or own: the preset's); "
                        "default: the preset's, and with several --model the first model's "
                        "nominal patient's, so that only the circulation model changes")
    p.add_argument("--gains", default="rule",
                   help="rule (identify on the nominal patient, default) or preset "
                        "(controllers.toml)")
    p.add_argument("--seed", type=non_negative_int, default=1, help="root seed (default 1)")
    p.add_argument("--noise-variance", type=non_negative_float, default=0.0,
                   help="sensor noise variance, mmHg^2 (default 0)")
    p.add_argument("--update", default=None,
                   help="rate of MFAC/PID: per-sample (default) or per-beat")
    p.add_argument("--workers", default=None, help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address tcp://host:port")
    p.add_argument("--resume", action="store_true", help="compute only what is missing in --out")
    p.add_argument("--chunk-patients", default="1",
                   help="patients per unit of work (resume granularity; results do not change)")
    p.add_argument("--controller-budget", type=positive_float, default=DEFAULT_CALL_BUDGET_S,
                   metavar="SECONDS",
                   help="time budget of one call of a user controller (plug-in, import "
                        "path), s: a call that takes longer is stopped and its run fails, "
                        f"naming the controller (default {DEFAULT_CALL_BUDGET_S:g})")
    p.add_argument("--weights", default=None,
                   help="weights of the overall score, objective=weight pairs: safety, "
                        "preload, flow (exercise scenarios), effort (default "
                        + ",".join(f"{k}={v:g}" for k, v in DEFAULT_WEIGHTS.items())
                        + "; they change the ranking, not the runs)")
    p.add_argument("--format", default="parquet", choices=FORMATS,
                   help="results.parquet and results.csv are always written; mat adds "
                        "results.mat and leaderboard.mat (MATLAB, scipy.io.savemat)")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=cmd_compare)

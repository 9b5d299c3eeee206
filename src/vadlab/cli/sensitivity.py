"""Command-line entry point of the sensitivity analysis: ``vadlab sensitivity``.

::

    vadlab sensitivity --scenario all|NAME[,NAME] --method oat|morris|sobol
                       [--samples N] [--perturbation 0.2] [--parameters LIST]
                       [--levels 4] [--no-second-order] [--seed 1]
                       [--workers N] [--scheduler ADDRESS] [--pid-gains tuned|clinical|paper|paper-ideal]
                       [--preset clinical] [--protocol FILE] --out DIR

Every bad value ends with one line ``vadlab: error: <field>: ...`` and exit code 2, before
anything is simulated or written.
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

from vadlab.cli.common import (
    add_block_options,
    non_negative_int,
    number,
    positive_int,
    preset_of,
    print_paper_reading,
    print_written,
    require_model,
)
from vadlab.errors import InputError
from vadlab.model.parameters import DEFAULT_PRESET
from vadlab.experiments.execution import connect
from vadlab.io import check_out_name, output_lock
from vadlab.report.sensitivity_section import run_sensitivity
from vadlab.scenarios.protocol import Protocol
from vadlab.scenarios.scenario import resolve_scenarios
from vadlab.workflows import paper
from vadlab.workflows.sensitivity.options import (
    METHODS,
    SensitivityOptions,
    check_sensitivity_size,
)


def load_protocol(path: str | None):
    """The protocol of the runs: the paper's, or the fields given in a TOML file.

    Parameters
    ----------
    path : str or None
        A TOML file of :class:`~vadlab.scenarios.protocol.Protocol` fields (a top-level
        table, or a ``[protocol]`` table); None for the paper's protocol.

    Returns
    -------
    Protocol

    Raises
    ------
    InputError
        If the file is missing, not TOML, or has unknown or invalid fields.
    """
    if path is None:
        return Protocol()
    try:
        doc = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(f"protocol: file {path} not found") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"protocol: cannot read {path} ({exc})") from None
    if "protocol" in doc and isinstance(doc["protocol"], dict):
        doc = doc["protocol"]
    return Protocol.from_dict(doc)


def options_from_args(args):
    """Validate the command-line options into :class:`SensitivityOptions`.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options of ``vadlab sensitivity``.

    Returns
    -------
    SensitivityOptions

    Raises
    ------
    InputError
        On any invalid value (unknown method, scenario or parameter, perturbation outside
        (0, 1), a sample count the method cannot use ...).
    """
    require_model(args, "sensitivity", "lim2010", "its parameter list is Table I's and its "
                  "claim check the paper's Table III")
    method = args.method.strip().lower()
    if method not in METHODS:
        raise InputError(f"method: unknown method {args.method!r} "
                         f"(choose from {', '.join(METHODS)})")
    kwargs = dict(method=method, scenarios=tuple(resolve_scenarios(args.scenario)),
                  parameters=args.parameters, perturbation=args.perturbation,
                  samples=args.samples, num_levels=args.levels,
                  second_order=not args.no_second_order, seed=args.seed,
                  pid_gains=args.pid_gains, preset=preset_of(args.preset, args.model, DEFAULT_PRESET),
                  pump=args.pump, protocol=load_protocol(args.protocol))
    if getattr(args, "paper", False):     # the options given beside --paper win over it
        given = getattr(args, "given_options", set())
        for name, value in paper.settings("sensitivity").items():
            if _DESTS.get(name, name) not in given:
                kwargs[name] = tuple(value) if isinstance(value, list) else value
    return SensitivityOptions(**kwargs)


#: SensitivityOptions field -> the option's dest, where they differ
_DESTS = {"scenarios": "scenario"}


def cmd_sensitivity(args) -> int:
    """Run ``vadlab sensitivity`` (see the module docstring).

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options.

    Returns
    -------
    int
        Exit code 0.
    """
    options = options_from_args(args)
    print_paper_reading(args, "sensitivity")
    workers = args.workers
    out = check_out_name(args.out)
    check_sensitivity_size(options, workers, args.scheduler)     # before --out is touched
    if args.scheduler:
        connect(args.scheduler).close()           # fail fast (exit 2) before touching --out
    where = f"Dask {args.scheduler}" if args.scheduler else f"{workers or 'all'} local workers"
    print(f"vadlab sensitivity: {options.method}, {options.n_runs()} runs "
          f"({len(options.parameters)} parameters x {len(options.scenarios)} scenarios) "
          f"on {where}", file=sys.stderr)
    with output_lock(out, kind="sensitivity"):
        paths = run_sensitivity(options, out, workers=workers, scheduler=args.scheduler,
                                argv=sys.argv)
    wall = paths.pop("wall_s")
    runs = paths.pop("runs_total")
    print_written(f"vadlab sensitivity: {runs} runs in {wall:.1f} s; wrote {args.out}", paths)
    return 0


def register(sub) -> None:
    """Add ``sensitivity`` to the ``vadlab`` command.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-command registry of the ``vadlab`` parser.
    """
    p = sub.add_parser(
        "sensitivity", help="parameter sensitivity of PID tracking (OAT eq. 10, Morris, Sobol)",
        description="Sensitivity of the SAE of eq. (9) under PID to the 43 parameters of "
                    "Table I, per scenario: one-at-a-time +/-20 % (the paper's method, "
                    "significant when |S+| + |S-| >= 0.45), Morris screening or Sobol "
                    "indices over the same box.")
    p.add_argument("--scenario", "--scenarios", dest="scenario", default="all",
                   help="all (the six of Table II) or a comma-separated list")
    p.add_argument("--paper", action="store_true",
                   help="the paper's reading: OAT +/-20 %% of the 43 Table I parameters in the "
                        "six scenarios under the PID with the printed gains, on the paper's "
                        "patient reading (preset table-v-fit); prints what the paper does not "
                        "specify and what was chosen (options given beside it win)")
    p.add_argument("--method", default="oat", help="oat (default), morris or sobol")
    p.add_argument("--samples", default=None,
                   help="Morris: trajectories (>= 2, default 10); Sobol: base samples N, a "
                        "power of 2 (default 64; runs N(2D+2) per scenario)")
    p.add_argument("--perturbation", default="0.2",
                   help="relative perturbation / half-width of the box, in (0, 1) (default 0.2)")
    p.add_argument("--parameters", default=None,
                   help="comma-separated Table I names (default: all 43)")
    p.add_argument("--levels", type=number(integer=True), default=4,
                   help="Morris grid levels (even, default 4)")
    p.add_argument("--no-second-order", action="store_true",
                   help="Sobol: skip second-order indices (N(D+2) runs instead of N(2D+2))")
    p.add_argument("--seed", type=non_negative_int, default=1, help="seed of the Morris / Sobol sample")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address tcp://host:port")
    p.add_argument("--pid-gains", default="tuned",
                   help="tuned (default), clinical, paper or paper-ideal (see vadlab study --help)")
    p.add_argument("--preset", default=None,
                   help="nominal parameter preset (default clinical, the study's)")
    add_block_options(p)
    p.add_argument("--protocol", default=None,
                   help="TOML file of protocol fields (default: the paper's protocol)")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=cmd_sensitivity)


__all__ = ["cmd_sensitivity", "load_protocol", "options_from_args", "register"]

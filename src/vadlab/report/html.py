"""The study report: one self-contained HTML page rendered from jinja2 templates.

:func:`write_report` turns the study's tables into plain view data (every number already
formatted by :mod:`vadlab.report.formatting`) and renders
``vadlab/report/templates/study_report.html.j2`` with autoescaping on: every string that
comes from the inputs (scenario and controller names, error messages, configuration
values, section titles) is escaped by jinja2.  Only ``extra_sections`` fragments are
inserted as given -- they are HTML by contract and must be self-contained too; build them
with :func:`html_table` / :func:`render_fragment` rather than by hand.

The page has no external resource: CSS is inline and the figures are base64 PNG
(``data:`` URIs), so it can be mailed or archived on its own.

:func:`load_paper_results` reads ``vadlab/data/paper_results.toml``: the paper's SAE
mean ± std, TABLE V p-values, congestion counts and TABLE IV, each block with the
section or table it was copied from.
"""

from __future__ import annotations

import base64
import datetime
import os
import platform
import shlex
import socket
import subprocess
import sys
import tomllib
from collections.abc import Mapping, Sequence
from importlib import metadata, resources
from pathlib import Path

import jinja2
import numpy as np
import pandas as pd
import tomli_w
from markupsafe import Markup

from vadlab._version import BUILD_COMMIT
from vadlab.errors import InputError
from vadlab.experiments.execution import default_workers
from vadlab.io import write_error, write_text
from vadlab.model.parameters import nominal_patient
from vadlab.report import figures
from vadlab.report import formatting as fmt
from vadlab.workflows.statistics import (
    ALL_SCENARIOS,
    ordered_scenarios,
    significance_warning,
    summary_table,
    wilcoxon_table,
)

__all__ = ["collect_provenance", "html_table", "load_paper_results", "render_fragment",
           "timing_sentences", "write_report"]

_PAPER_FILE = "paper_results.toml"

_ENV = jinja2.Environment(
    loader=jinja2.PackageLoader("vadlab.report", "templates"),
    autoescape=True,                 # every {{ value }} is escaped unless marked safe
    undefined=jinja2.StrictUndefined,  # a typo in a template is an error, not a blank
    trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)


def load_paper_results() -> dict:
    """The paper's published results, as cited package data.

    Returns
    -------
    dict
        The parsed ``vadlab/data/paper_results.toml``: ``meta``, ``scenarios`` (labels,
        conditions of TABLE II, ``order``), ``sae`` (per scenario ``mfac``/``pid``
        ``mean``/``std``, §III.C), ``sae_overall`` (600 runs), ``wilcoxon``
        (``p_value`` and ``better`` per scenario, TABLE V), ``congestion`` (§III.C) and
        ``table_iv`` (LVEDP detection per scenario and noise variance).  Each block has a
        ``source`` string.

    Raises
    ------
    InputError
        If the data file is missing or not valid TOML (a broken installation).
    """
    try:
        text = resources.files("vadlab").joinpath("data").joinpath(_PAPER_FILE).read_text(
            encoding="utf-8")
        return tomllib.loads(text)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"paper_results: cannot read vadlab/data/{_PAPER_FILE} ({exc})") from None


# --------------------------------------------------------------------------- fragments
def render_fragment(template: str, **context) -> Markup:
    """Render a template of ``vadlab/report/templates`` to an HTML fragment (escaped)."""
    return Markup(_ENV.get_template(template).render(**context))


def _cell(text, cls: str = "", title: str = "", rowspan: int = 1, sub: str = "") -> dict:
    return {"text": "" if text is None else str(text), "cls": cls, "title": title,
            "rowspan": rowspan, "sub": sub}


def _as_cell(value, numeric: bool) -> dict:
    if isinstance(value, dict):
        return value
    if numeric and fmt.is_finite(value):
        return _cell(fmt.num(value), "num")
    return _cell(value, "num" if numeric else "")


def _table(columns: Sequence[dict], rows: Sequence[dict], groups: Sequence[dict] = (),
           cls: str = "") -> dict:
    return {"columns": list(columns), "rows": list(rows), "groups": list(groups), "cls": cls}


def _col(label: str, numeric: bool = True, unit: str = "") -> dict:
    return {"label": label, "unit": unit, "cls": "num" if numeric else ""}


def html_table(columns: Sequence[str], rows: Sequence[Sequence], numeric: Sequence[bool] | None = None,
               caption: str = "") -> Markup:
    """An HTML table in the report's style, for ``extra_sections`` fragments.

    Parameters
    ----------
    columns : sequence of str
        Column headings (escaped).
    rows : sequence of sequences
        Cell values: numbers are formatted with :func:`vadlab.report.formatting.num`,
        everything else is escaped text.
    numeric : sequence of bool, optional
        Which columns are right-aligned numbers (default: a column is numeric when every
        value in it is a number).
    caption : str
        A note printed under the table.

    Returns
    -------
    markupsafe.Markup
        The fragment (safe to insert into the report).
    """
    rows = [list(r) for r in rows]
    if numeric is None:
        numeric = [bool(rows) and all(isinstance(r[i], (int, float, np.number))
                                      and not isinstance(r[i], bool) for r in rows)
                   for i in range(len(columns))]
    table = _table([_col(c, n) for c, n in zip(columns, numeric)],
                   [{"cls": "", "cells": [_as_cell(v, n) for v, n in zip(r, numeric)]}
                    for r in rows])
    return render_fragment("fragments/table.html.j2", table=table, caption=caption)


# --------------------------------------------------------------------------- provenance
def _git_commit(folder: Path) -> str:
    """``<sha> [with uncommitted changes]`` when ``folder`` is tracked by git, else ``""``."""
    def git(*args):
        return subprocess.run(["git", "-C", str(folder), *args], capture_output=True,
                              text=True, timeout=5, check=False)
    try:
        # the package file must be tracked: a venv inside a checkout is not "from a checkout"
        if git("ls-files", "--error-unmatch", "__init__.py").returncode != 0:
            return ""
        sha = git("rev-parse", "HEAD")
        if sha.returncode != 0:
            return ""
        dirty = git("status", "--porcelain", "--untracked-files=no").stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return sha.stdout.strip() + (" (with uncommitted changes)" if dirty else "")


def built_commit(commit: str | None = BUILD_COMMIT) -> str:
    """The commit an installed package was built from (recorded by setuptools-scm at build
    time), as the report names it; ``""`` when it was built without git."""
    return f"{commit} (recorded when the installed package was built)" if commit else ""


def _command_line(argv: Sequence[str]) -> str:
    if not argv:
        return ""
    prog = os.path.basename(argv[0])
    if prog == "__main__.py":
        prog = "python -m vadlab"
    elif prog in ("", "-", "-c"):
        return "a Python session (not the vadlab command)"
    return " ".join([prog] + [shlex.quote(a) for a in argv[1:]])


def collect_provenance(version: str) -> dict:
    """Where and when the report was made: date, host, versions, git commit, command line.

    Reads the git commit with ``git rev-parse HEAD`` when vadlab runs from a git checkout
    (an editable install); an installed package names the commit it was built from.

    Returns
    -------
    dict
        ``date``, ``host``, ``platform``, ``python``, ``vadlab``, ``libraries``,
        ``git_commit`` and ``command`` (all strings).
    """
    libs = []
    for name in ("numpy", "numba", "scipy", "pandas"):
        try:
            libs.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            pass
    commit = _git_commit(Path(__file__).resolve().parent.parent) or built_commit()
    return {
        "date": datetime.datetime.now().astimezone().isoformat(sep=" ", timespec="seconds"),
        "host": f"{socket.gethostname()} ({os.cpu_count()} cores)",
        "platform": platform.platform(),
        "python": platform.python_version(),
        "vadlab": str(version),
        "libraries": ", ".join(libs),
        "git_commit": commit or "unknown (built without git, e.g. from an sdist)",
        "command": _command_line(sys.argv),
    }


# --------------------------------------------------------------------------- labels
def _scenario_cell(paper: Mapping, scenario: str, rowspan: int = 1) -> dict:
    if scenario == ALL_SCENARIOS:
        return _cell("All scenarios", "l strong", rowspan=rowspan, sub="pooled")
    label = figures.scenario_label(scenario, one_line=True)
    condition = paper.get("scenarios", {}).get(scenario, {})
    title = condition.get("condition", "") if isinstance(condition, Mapping) else ""
    return _cell(label, "l", title=title, rowspan=rowspan,
                 sub=scenario if label != scenario else "")


def _controller_name(name: str, config: Mapping | None) -> str:
    """``pid`` is the tuned or the paper's gain set, depending on the study."""
    if name == "pid" and config and config.get("pid_gains"):
        return f"pid ({config['pid_gains']} gains)"
    return name


# --------------------------------------------------------------------------- Table V
def _pair(wdf: pd.DataFrame) -> tuple[str, str]:
    a, b = wdf.attrs.get("a"), wdf.attrs.get("b")
    if a and b:
        return str(a), str(b)
    names = [c[: -len("_sae_mean")] for c in wdf.columns if str(c).endswith("_sae_mean")]
    if len(names) < 2:
        raise InputError("wilcoxon_df: needs two '<controller>_sae_mean' columns")
    return names[0], names[1]


def _check_comparison(wdf, field: str) -> pd.DataFrame:
    if not isinstance(wdf, pd.DataFrame) or "scenario" not in wdf.columns:
        raise InputError(f"{field}: expected the DataFrame of wilcoxon_table()")
    _pair(wdf)
    return wdf


def _verdict(better: str, a: str, b: str) -> str:
    return better if better in (a, b) else "neither"


def _comparison_view(wdf: pd.DataFrame, paper: Mapping, config: Mapping | None,
                    with_paper: bool) -> dict:
    """View data of one Table V: scenario rows, ours (and the paper's beneath, if asked)."""
    a, b = _pair(wdf)
    alpha = float(wdf.attrs.get("alpha", 0.05))
    pw = paper.get("wilcoxon", {})
    n_paper = paper.get("meta", {}).get("patients_per_scenario")
    columns = [_col("Scenario", False)] + ([_col("Source", False)] if with_paper else []) + [
               _col("Pairs"),
               _col(f"{_controller_name(a, config)}", unit="mmHg"),
               _col(f"{_controller_name(b, config)}", unit="mmHg"),
               _col(f"Median {a} − {b}", unit="mmHg"),
               _col("Wilcoxon p"), _col("Rank-biserial r"), _col("Lower SAE", False)]
    groups = [{"label": "", "span": 3 if with_paper else 2},
              {"label": "SAE, mean ± std", "span": 2}, {"label": "", "span": 1},
              {"label": f"Paired test (α = {alpha:g})", "span": 3}]
    rows, disagreements = [], 0
    for _, r in wdf.iterrows():
        s = str(r["scenario"])
        is_all = s == ALL_SCENARIOS
        p = r.get("p_value")
        p_cls = "num sig" if fmt.is_finite(p) and float(p) < alpha else "num"
        ours_better = _verdict(str(r.get("better", "none")), a, b)
        theirs = None
        if with_paper:
            paper_better = pw.get("better", {}).get(s)
            if paper_better is not None:
                theirs = {"mfac": a, "pid": b}.get(paper_better, "neither")
        better_cls = ""
        if theirs is not None and theirs != ours_better:
            better_cls, disagreements = "diff", disagreements + 1
        cls = "all" if is_all else ""
        rowspan = 2 if with_paper else 1
        rows.append({"cls": cls, "cells": [
            _scenario_cell(paper, s, rowspan)] + ([_cell("ours", "l src")] if with_paper else []) + [
            _cell(fmt.count(r.get("n")), "num"),
            _cell(fmt.mean_std(r.get(f"{a}_sae_mean"), r.get(f"{a}_sae_std")), "num"),
            _cell(fmt.mean_std(r.get(f"{b}_sae_mean"), r.get(f"{b}_sae_std")), "num"),
            _cell(fmt.num(r.get("median_difference")), "num"),
            _cell(fmt.p_value(p), p_cls),
            _cell(fmt.signed(r.get("effect_size_rank_biserial")), "num"),
            _cell(ours_better, better_cls)]})
        if with_paper:
            block = paper.get("sae_overall", {}) if is_all else paper.get("sae", {}).get(s, {})

            def paper_sae(key, block=block):
                try:
                    return fmt.mean_std(block[key]["mean"], block[key]["std"])
                except (KeyError, TypeError):
                    return fmt.MISSING
            n = block.get("n_runs") if is_all else (n_paper if block else None)
            pp = pw.get("p_value", {}).get(s)
            rows.append({"cls": f"paper {cls}".strip(), "cells": [
                _cell("paper", "l src"), _cell(fmt.count(n), "num"),
                _cell(paper_sae("mfac"), "num"), _cell(paper_sae("pid"), "num"),
                _cell(fmt.MISSING, "num"),
                _cell(fmt.p_value(pp) if pp is not None else fmt.MISSING, "num"),
                _cell(fmt.MISSING, "num"),
                _cell(theirs if theirs is not None else fmt.MISSING)]})
    notes = [
        f"Paired by patient over the runs that finished for both {a} and {b}; two-sided "
        f"Wilcoxon signed-rank test of the SAE, eq. (9) (scipy.stats.wilcoxon, zero "
        f"differences dropped); std with ddof = 1.",
        f"Median {a} − {b} < 0 and rank-biserial r > 0 both mean that {a} has the lower SAE; "
        f"“Lower SAE” names the controller with the lower SAE when p < {alpha:g}, "
        f"else neither.",
    ]
    warning = significance_warning(wdf, alpha)
    if warning:
        notes.insert(0, warning)
    if with_paper:
        notes.append(
            f"Paper rows: the paper's MFAC in the {a} column and its PID in the {b} column "
            f"(its PID gains were tuned on the authors' own Simulink model). Sources: "
            + "; ".join(str(paper.get(k, {}).get("source", "")).rstrip(". ")
                        for k in ("wilcoxon", "sae")) + ". Scenario directions follow "
            "TABLE II (the Fig. 5 caption swaps them).")
        if disagreements:
            notes.append(f"Red: our verdict differs from the paper's ({disagreements} "
                         f"row(s)).")
    return {"a": a, "b": b, "title": f"{a} vs {b}",
            "table": _table(columns, rows, groups, cls="table-v"), "notes": notes,
            "with_paper": with_paper}


def _safety_view(results: pd.DataFrame, controllers: Sequence[str], paper: Mapping,
                 with_paper: bool) -> dict | None:
    need = {"scenario", "controller", "congestion_events", "suction_events"}
    if not need <= set(results.columns) or not controllers:
        return None
    frame = results.copy()
    frame["scenario"] = frame["scenario"].astype(str)
    frame["controller"] = frame["controller"].astype(str)
    ok = (frame["status"].astype(str).str.strip().str.lower().eq("ok")
          if "status" in frame.columns else pd.Series(True, index=frame.index))
    scen = ordered_scenarios(frame["scenario"].unique())
    pcong = paper.get("congestion", {})
    columns = [_col("Scenario", False)]
    groups = [{"label": "", "span": 1}]
    for c in controllers:
        columns += [_col("congestion"), _col("suction"), _col("failed")]
        groups.append({"label": c, "span": 3})
    if with_paper:
        columns += [_col("MFAC"), _col("PID")]
        groups.append({"label": "paper: congestion", "span": 2})
    rows = []
    for s in scen + [ALL_SCENARIOS]:
        sub = frame if s == ALL_SCENARIOS else frame[frame["scenario"] == s]
        cells = [_scenario_cell(paper, s)]
        for c in controllers:
            mine = sub[sub["controller"] == c]
            good = mine[ok.loc[mine.index]]
            cong = pd.to_numeric(good["congestion_events"], errors="coerce").fillna(0)
            suct = pd.to_numeric(good["suction_events"], errors="coerce").fillna(0)
            n_fail = int((~ok.loc[mine.index]).sum())
            cells += [_cell(f"{int((cong > 0).sum())} / {len(good)}", "num"),
                      _cell(f"{int((suct > 0).sum())} / {len(good)}", "num"),
                      _cell(fmt.count(n_fail), "num warn" if n_fail else "num")]
        if with_paper:
            block = pcong.get(s) if s != ALL_SCENARIOS else None
            if isinstance(block, Mapping):
                runs = fmt.count(block.get("runs"))
                cells += [_cell(f"{fmt.count(block.get('mfac_runs'))} / {runs}", "num"),
                          _cell(f"{fmt.count(block.get('pid_runs'))} / {runs}", "num")]
            else:
                cells += [_cell("not reported", "num muted"), _cell("not reported", "num muted")]
        rows.append({"cls": "all" if s == ALL_SCENARIOS else "", "cells": cells})
    notes = ["Runs with at least one congestion episode (measured LVEDP above 15 mmHg) or "
             "suction episode, out of the runs that finished; failed runs are listed under "
             "Failures."]
    if with_paper:
        notes.append("Paper: " + str(pcong.get("source", "")).rstrip(".") + ".")
    return {"table": _table(columns, rows, groups), "notes": notes}


# --------------------------------------------------------------------------- summary
_TRACKING = (("sae_mmHg", "SAE", "mmHg", 1.0), ("mae_mmHg", "MAE", "mmHg", 1.0),
             ("time_in_range_fraction", "LVEDP in 3–15 mmHg", "% of time", 100.0),
             ("setpoint_mmHg", "set point", "mmHg", 1.0),
             ("lvedp_at_start_mmHg", "LVEDP at controller start", "mmHg", 1.0))
_PUMP = (("speed_min_rpm", "min speed", "rpm", 1.0), ("speed_max_rpm", "max speed", "rpm", 1.0),
         ("mean_pump_flow_l_min", "mean pump flow", "L/min", 1.0),
         ("map_mmHg", "mean arterial pressure", "mmHg", 1.0),
         ("congestion_events", "congestion episodes", "per run", 1.0),
         ("suction_events", "suction episodes", "per run", 1.0))


def _summary_views(results: pd.DataFrame, controllers: Sequence[str], paper: Mapping,
                   config: Mapping | None) -> list[dict]:
    if not {"scenario", "controller"} <= set(results.columns) or results.empty:
        return []
    views = []
    for title, spec, with_runs in (("Tracking", _TRACKING, True),
                                   ("Pump and circulation", _PUMP, False)):
        spec = [m for m in spec if m[0] in results.columns]
        if not spec:
            continue
        table = summary_table(results, metrics=[m for m, *_ in spec])
        order = {c: i for i, c in enumerate(controllers)}
        columns = [_col("Scenario", False), _col("Controller", False)]
        if with_runs:
            columns.append(_col("finished"))
        columns += [_col(label, unit=unit) for _, label, unit, _ in spec]
        rows = []
        for s, block in table.groupby("scenario", sort=False):
            block = block.sort_values("controller", key=lambda c: c.map(order).fillna(len(order)))
            for k, (_, r) in enumerate(block.iterrows()):
                cells = [_scenario_cell(paper, str(s), len(block))] if k == 0 else []
                cells.append(_cell(_controller_name(str(r["controller"]), config), "l"))
                if with_runs:
                    cells.append(_cell(f"{int(r['ok_runs'])} / {int(r['runs'])}", "num"))
                for m, _, _, scale in spec:
                    mean, std = r[f"{m}_mean"], r[f"{m}_std"]
                    cells.append(_cell(fmt.mean_std(mean * scale if fmt.is_finite(mean) else mean,
                                                    std * scale if fmt.is_finite(std) else std),
                                       "num"))
                rows.append({"cls": "first" if k == 0 else "", "cells": cells})
        views.append({"title": title, "table": _table(columns, rows)})
    return views


def _failure_rows(results: pd.DataFrame, failures) -> list[dict]:
    if failures is None:
        if "status" not in results.columns:
            return []
        bad = results[~results["status"].astype(str).str.strip().str.lower().eq("ok")]
        return [{"scenario": r.get("scenario", ""), "patient": r.get("patient", ""),
                 "controller": r.get("controller", ""), "error": r.get("status", "")}
                for _, r in bad.iterrows()]
    if isinstance(failures, pd.DataFrame):
        items = failures.to_dict("records")
    elif isinstance(failures, Mapping):
        raise InputError("failures: expected a DataFrame or a list of mappings, got a mapping")
    else:
        items = list(failures)
    out = []
    for k, item in enumerate(items):
        if not isinstance(item, Mapping):
            raise InputError(f"failures[{k}]: expected a mapping with scenario, patient, "
                             f"controller, error")
        out.append({"scenario": item.get("scenario", ""), "patient": item.get("patient", ""),
                    "controller": item.get("controller", ""),
                    "error": item.get("error", item.get("status", item.get("message", "")))})
    return out


def _summary_sentences(results: pd.DataFrame, comparisons: Sequence[dict], paper: Mapping,
                       n_failed: int) -> list[str]:
    scen = (results["scenario"].astype(str).nunique() if "scenario" in results.columns else 0)
    patients = results["patient"].nunique() if "patient" in results.columns else 0
    ctrls = (results["controller"].astype(str).unique().tolist()
             if "controller" in results.columns else [])
    out = [f"{fmt.count(len(results))} runs: {scen} scenario(s) × {patients} patient(s) × "
           f"{len(ctrls)} controller(s) ({', '.join(map(str, ctrls))}); "
           f"{n_failed} run(s) failed."]
    pb = paper.get("wilcoxon", {}).get("better", {})
    order = paper.get("scenarios", {}).get("order", [])
    for comp in comparisons:
        wdf, a, b = comp["df"], comp["a"], comp["b"]
        rows = wdf[wdf["scenario"].astype(str) != ALL_SCENARIOS]
        pooled = wdf[wdf["scenario"].astype(str) == ALL_SCENARIOS]
        pooled = pooled.iloc[0] if len(pooled) else pd.Series(dtype=object)
        better_a = [str(s) for s, v in zip(rows["scenario"], rows["better"]) if v == a]
        better_b = [str(s) for s, v in zip(rows["scenario"], rows["better"]) if v == b]
        text = (f"{a} vs {b}: pooled SAE {fmt.mean_std(pooled.get(f'{a}_sae_mean'), pooled.get(f'{a}_sae_std'))} "
                f"vs {fmt.mean_std(pooled.get(f'{b}_sae_mean'), pooled.get(f'{b}_sae_std'))} mmHg; "
                f"{a} had the significantly lower SAE in {len(better_a)} of {len(rows)} "
                f"scenario(s)" + (f" ({', '.join(better_a)})" if better_a else "")
                + f", {b} in {len(better_b)}" + (f" ({', '.join(better_b)})" if better_b else "")
                + ".")
        warning = significance_warning(wdf)
        if warning:
            text += f" {warning}"
        if comp["with_paper"]:
            ov = paper.get("sae_overall", {})
            paper_mfac = [s for s in order if pb.get(s) == "mfac"]
            try:
                text += (f" The paper (600 runs): MFAC {fmt.mean_std(ov['mfac']['mean'], ov['mfac']['std'])}"
                         f" vs PID {fmt.mean_std(ov['pid']['mean'], ov['pid']['std'])} mmHg, MFAC"
                         f" better in {len(paper_mfac)} of {len(order)} ({', '.join(paper_mfac)}).")
            except (KeyError, TypeError):
                pass
        out.append(text)
    return out


# --------------------------------------------------------------------------- timing
def timing_sentences(timing: Mapping | None, duration_s: float | None = None) -> list[str]:
    """The study's run time in words.

    ``timing`` keys read (all optional): ``wall_s``, ``runs_computed``, ``runs_total``,
    ``workers`` (None: one per core), ``scheduler`` (a Dask address),
    ``simulated_s_per_wall_s``, ``compile_s`` (seconds spent compiling or loading the
    kernels before the first run, when measured) and ``kernels`` (``"compiled"`` when
    numba compiled them in this run -- a cold cache -- or ``"cached"``).
    """
    if not timing:
        return ["No timing was recorded."]
    t = dict(timing)
    wall = t.get("wall_s")
    computed, total = t.get("runs_computed"), t.get("runs_total")
    out = []
    if t.get("scheduler"):
        where = f"on the Dask cluster at {t['scheduler']}"
    else:
        workers = t.get("workers")
        if workers is None:
            n = default_workers()
            where = f"in {n} local worker process{'es' if n != 1 else ''} (one per core, the default)"
        else:
            n = int(workers)
            where = f"in {n} local worker process{'es' if n != 1 else ''} (--workers {n})"
    if computed == 0:
        out.append(f"Nothing was computed in this session: all {fmt.count(total)} runs were "
                   f"already in the folder (resumed).")
    elif fmt.is_finite(wall):
        resumed = (f" (the other {fmt.count(total - computed)} of {fmt.count(total)} were "
                   f"already in the folder)" if fmt.is_finite(total) and fmt.is_finite(computed)
                   and total > computed else "")
        out.append(f"{fmt.count(computed)} run(s) were computed {where} in "
                   f"{fmt.duration(wall)} of wall-clock time{resumed}.")
        rate = t.get("simulated_s_per_wall_s")
        if not fmt.is_finite(rate) and fmt.is_finite(duration_s) and wall and computed:
            rate = computed * duration_s / wall
        if fmt.is_finite(rate):
            per = ""
            if not t.get("scheduler"):
                per = f", {fmt.num(rate / n)} per worker"
            out.append(f"That is {fmt.num(rate)} simulated seconds per wall-clock second in "
                       f"total{per}" + (f" ({fmt.num(duration_s)} s simulated per run)"
                                       if fmt.is_finite(duration_s) else "") + ".")
    compile_s, kernels = t.get("compile_s"), t.get("kernels")
    if fmt.is_finite(compile_s):
        state = {"compiled": "numba compiled them (first run on this machine, a cold cache)",
                 "cached": "they were loaded from numba's on-disk cache (a warm run)"}.get(
            str(kernels), "")
        out.append(f"Preparing the simulation kernels took {fmt.duration(compile_s)}"
                   + (f": {state}" if state else "")
                   + "; the time above " + ("includes" if t.get("compile_included", True)
                                           else "excludes") + " it.")
    elif kernels == "cached":
        out.append("The kernels were loaded from numba's on-disk cache (a warm run): the "
                   "time above is simulation only.")
    elif kernels == "compiled":
        out.append("numba compiled the kernels during this run (a cold cache): the time "
                   "above includes compilation; later runs load them from the cache.")
    else:
        out.append("Whether numba compiled the kernels during this run was not recorded: "
                   "on the first run on a machine (a cold cache) the time above includes "
                   "compiling them, a minute or more; later runs load them from the on-disk "
                   "cache in about a second.")
    return out


# --------------------------------------------------------------------------- config
def _plain(value):
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value if v is not None]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (str, int, float, bool)):
        return value
    return str(value)


def _unset(value, path: str = "") -> list[str]:
    found = []
    if isinstance(value, Mapping):
        for k, v in value.items():
            here = f"{path}.{k}" if path else str(k)
            found += [here] if v is None else _unset(v, here)
    return found


def _config_text(config: Mapping) -> str:
    text = tomli_w.dumps(_plain(config))
    unset = _unset(config)
    if unset:
        text += "\n# not set (defaults apply): " + ", ".join(unset) + "\n"
    return text


def _patient_pump(config) -> str:
    """``"preset lvad, on the heartmate3 pump (operating range 3000-9000 rpm)"``: the
    nominal patient and the pump the study ran on ("" when the configuration has none)."""
    preset = config.get("preset") if isinstance(config, dict) else None
    if not isinstance(preset, str):
        return ""
    try:
        patient = nominal_patient(preset, config.get("pump"))
    except InputError:
        return f"preset {preset}"
    return f"preset {preset}, on {patient.pump.describe_range()}; {baseline_text(patient)}"


#: The baseline inputs of the paper's patient (Table I), from which Table II's changes start.
_PAPER_BASELINE = {"Rpa": 100.0, "Rsa": 1300.0, "heart_rate": 60.0}


def baseline_text(patient) -> str:
    """Where the scenarios' absolute targets start from on ``patient``: ``"the scenarios
    start from Rpa 369, Rsa 1264 dyn·s·cm⁻⁵, HR 79 bpm (the paper's patient: 100, 1300,
    60)"``; the inputs its circulation model does not have are left out."""
    base = patient.model.baseline_inputs(patient)
    parts = [f"{k} {base[k]:.0f}" for k in ("Rpa", "Rsa") if k in base]
    text = ", ".join(parts) + (" dyn·s·cm⁻⁵" if parts else "")
    if "heart_rate" in base:
        reflex = dict(patient).get("baroreflex", 0.0) > 0.5
        text += ((", " if text else "") + f"HR {base['heart_rate']:.0f} bpm" if not reflex
                 else (" and " if text else "")
                 + f"a heart-rate input of {base['heart_rate']:.0f} bpm, which the "
                   f"baroreflex acts on")
    if not text:
        return ""
    same = all(k in base and round(base[k]) == round(v) for k, v in _PAPER_BASELINE.items())
    return (f"the scenarios start from {text}"
            + ("" if same else "; the paper's patient from Rpa 100, Rsa 1300, HR 60"))


def _find_seeds(config, path: str = "") -> list[tuple[str, object]]:
    found = []
    if isinstance(config, Mapping):
        for key, value in config.items():
            here = f"{path}.{key}" if path else str(key)
            if str(key).lower() == "seed" or str(key).lower().endswith("_seed"):
                if not isinstance(value, Mapping):
                    found.append((here, value))
                    continue
            found.extend(_find_seeds(value, here))
    return found


# --------------------------------------------------------------------------- figures
def _figure(png: bytes, alt: str, caption: str) -> dict:
    data = base64.b64encode(png).decode("ascii")
    return {"src": f"data:image/png;base64,{data}", "alt": alt, "caption": caption}


def _figures(results, trace, trace_info, controllers, primary, paper,
             rendered: Mapping | None = None) -> tuple[list, list]:
    rendered = rendered or {}

    def png(key, draw):
        # a figure the caller already drew (and wrote to a file) is not drawn again
        return rendered[key] if key in rendered else figures.figure_png_bytes(draw())

    views, missing = [], []
    if trace is not None:
        info = dict(trace_info or {})
        views.append(_figure(
            png("fig4", lambda: figures.fig4_trace(trace, info)), "Fig. 4 style trace",
            f"Fig. 4 style: measured and desired LVEDP (top) and pump speed (bottom) of "
            f"patient {info.get('patient', '?')} in scenario {info.get('scenario', '?')} "
            f"under each controller (one shared past until the controller starts)."))
    else:
        missing.append("No trace was recorded, so there is no Fig. 4 style figure.")
    if controllers and {"scenario", "controller", "sae_mmHg"} <= set(results.columns):
        views.append(_figure(
            png("fig5", lambda: figures.fig5_boxplots(results, controllers=controllers)),
            "Fig. 5 style SAE box plots",
            "Fig. 5 style: SAE per scenario and controller on a log axis (the scenarios "
            "span two orders of magnitude); box: quartiles, line: median, whiskers: "
            "1.5 IQR, '+': outliers. The paper's Fig. 5 uses a linear axis."))
    else:
        missing.append("No SAE results, so there is no Fig. 5 style figure.")
    if primary is not None:
        a, b = primary["a"], primary["b"]
        views.append(_figure(
            figures.figure_png_bytes(figures.paper_comparison_figure(primary["df"], paper,
                                                                     a=a, b=b)),
            "SAE ours vs paper",
            f"Mean SAE per scenario, ours ({a}, {b}) beside the paper's (MFAC, PID), on a "
            f"log axis; whiskers reach mean + 1 std (upwards only: a sum of absolute errors "
            f"cannot be negative, and mean − std is below zero where the distribution is "
            f"skewed). Our medians and quartiles are in the box plots above."))
    return views, missing


# --------------------------------------------------------------------------- entry point
def write_report(path: str | os.PathLike, results: pd.DataFrame,
                 wilcoxon_df: pd.DataFrame | None, config: Mapping | None, version: str,
                 rerun_command: str, trace: pd.DataFrame | None = None,
                 trace_info: Mapping | None = None,
                 extra_sections: Sequence[tuple[str, str]] | None = None,
                 timing: Mapping | None = None, failures=None,
                 comparisons: Sequence[pd.DataFrame] | None = None,
                 provenance: Mapping | None = None,
                 figure_png: Mapping[str, bytes] | None = None) -> Path:
    """Write the study report as one self-contained HTML page.

    Parameters
    ----------
    path : path-like
        The ``.html`` file to write (its folder is created if needed; written to a
        temporary name and renamed into place).
    results : pandas.DataFrame
        The study results, one row per (scenario, patient, controller); see
        :func:`vadlab.workflows.statistics.wilcoxon_table`.
    wilcoxon_df : pandas.DataFrame or None
        The comparison shown beside the paper's TABLE V (its first controller against the
        paper's MFAC, its second against the paper's PID): output of
        :func:`~vadlab.workflows.statistics.wilcoxon_table`.  ``None`` computes it for
        ``mfac`` vs ``pid`` when both ran, and otherwise shows no paper comparison.
    config : mapping or None
        The resolved study configuration (nested dicts of plain values), shown as TOML;
        keys named ``seed`` (or ending ``_seed``) are listed separately.
    version : str
        vadlab version that produced the results.
    rerun_command : str
        The command that reproduces the study.
    trace : pandas.DataFrame, optional
        One patient's time course for the Fig. 4 style figure
        (see :func:`vadlab.report.figures.fig4_trace`).
    trace_info : mapping, optional
        ``scenario``, ``patient`` (and ``onset_s``) of ``trace``.
    extra_sections : sequence of (str, str), optional
        ``(title, html_fragment)`` pairs appended as sections; the title is escaped, the
        fragment is inserted verbatim and must not reference external resources (see
        :func:`html_table`).
    timing : mapping, optional
        Run statistics, told in words (see :func:`timing_sentences` for the keys).
    failures : pandas.DataFrame or sequence of mappings, optional
        Failed runs (``scenario``, ``patient``, ``controller``, ``error``); default: the
        rows of ``results`` whose ``status`` is not ``"ok"``, with the status as error.
    comparisons : sequence of pandas.DataFrame, optional
        Further :func:`~vadlab.workflows.statistics.wilcoxon_table` outputs (e.g. every
        controller against the study's reference controller), each shown as its own
        table without paper rows.
    provenance : mapping, optional
        Date, host, versions, git commit and command line (default:
        :func:`collect_provenance` now).
    figure_png : mapping, optional
        PNG bytes of figures already drawn for ``results`` and ``trace`` (``"fig4"``: the
        trace, ``"fig5"``: the box plots), embedded as they are instead of drawn again.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    InputError
        If an input has the wrong type or the file cannot be written (the message names
        the field).
    """
    if not isinstance(results, pd.DataFrame):
        raise InputError(f"results: expected a pandas DataFrame, got {type(results).__name__}")
    if config is not None and not isinstance(config, Mapping):
        raise InputError(f"config: expected a mapping, got {type(config).__name__}")
    if timing is not None and not isinstance(timing, Mapping):
        raise InputError(f"timing: expected a mapping, got {type(timing).__name__}")
    extra = list(extra_sections or [])
    for k, item in enumerate(extra):
        if not (isinstance(item, (tuple, list)) and len(item) == 2):
            raise InputError(f"extra_sections[{k}]: expected a (title, html_fragment) pair")
    out = Path(path)
    if out.is_dir():
        raise InputError(f"path: {out} is a folder; give the .html file to write")

    paper = load_paper_results()
    present = (results["controller"].astype(str).unique().tolist()
               if "controller" in results.columns else [])
    if wilcoxon_df is None and {"mfac", "pid"} <= set(present) and "sae_mmHg" in results.columns:
        wilcoxon_df = wilcoxon_table(results)
    comps = []
    if wilcoxon_df is not None:
        comps.append({"df": _check_comparison(wilcoxon_df, "wilcoxon_df"), "with_paper": True})
    for k, wdf in enumerate(comparisons or []):
        comps.append({"df": _check_comparison(wdf, f"comparisons[{k}]"), "with_paper": False})
    for comp in comps:
        comp["a"], comp["b"] = _pair(comp["df"])
        comp["view"] = _comparison_view(comp["df"], paper, config, comp["with_paper"])
    primary = comps[0] if comps and comps[0]["with_paper"] else None

    head = [c for comp in comps for c in (comp["a"], comp["b"])]
    controllers = list(dict.fromkeys([c for c in head if c in present]
                                     + [c for c in present if c not in head]))
    if config and config.get("controllers"):
        listed = [str(c) for c in config["controllers"] if str(c) in present]
        controllers = listed + [c for c in controllers if c not in listed]
    fail_rows = _failure_rows(results, failures)
    fig_views, fig_missing = _figures(results, trace, trace_info, controllers, primary, paper,
                                      figure_png)
    seeds = _find_seeds(config or {})
    duration = (config or {}).get("protocol", {}).get("duration_s") if config else None
    context = {
        "citation": paper.get("meta", {}).get("citation", "the paper"),
        "version": version,
        "summary": _summary_sentences(results, comps, paper, len(fail_rows)),
        "comparisons": [c["view"] for c in comps],
        # the controller every further comparison is made against (the study's reference)
        "reference": next((c["b"] for c in comps if not c["with_paper"]), None),
        "safety": _safety_view(results, controllers, paper, primary is not None),
        "summaries": _summary_views(results, controllers, paper, config),
        "figures": fig_views,
        "figures_missing": fig_missing,
        "failures": fail_rows,
        "n_runs": len(results),
        "rerun_command": rerun_command,
        "seeds": ", ".join(str(v) if k == "seed" else f"{k} = {v}" for k, v in seeds),
        "timing": timing_sentences(timing, duration),
        "provenance": dict(provenance) if provenance is not None else collect_provenance(version),
        "config_text": _config_text(config) if config else "",
        "extra_sections": [(str(t), Markup(str(f))) for t, f in extra],
        "patient_pump": _patient_pump(config or {}),
    }
    text = _ENV.get_template("study_report.html.j2").render(**context)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error(out.parent, exc) from None
    return write_text(out, text)

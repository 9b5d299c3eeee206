"""Figures of the report: the paper's Fig. 4 and Fig. 5, and our SAE against the paper's.

Every function returns a :class:`matplotlib.figure.Figure` built without ``pyplot``
(no global figure registry, nothing to close, safe in worker threads) on the Agg
backend; :func:`save_figure` writes it as PNG.  Missing controllers or scenarios are
left out of a figure (or shown as "no data"), never an error, so a partial study can
still be reported.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

from vadlab.control.registry import styles
from vadlab.errors import InputError
from vadlab.io import write_bytes, write_error
from vadlab.workflows.statistics import ALL_SCENARIOS, SCENARIO_ORDER, ordered_scenarios

__all__ = [
    "DPI",
    "SCENARIO_LABELS",
    "SCENARIO_TEXT",
    "scenario_label",
    "FIG5_PANELS",
    "controller_style",
    "fig4_trace",
    "fig5_boxplots",
    "paper_comparison_figure",
    "save_figure",
    "save_png",
    "figure_png_bytes",
]

#: Resolution of saved PNGs.
DPI = 110

#: Scenario names with their condition and units (TABLE II; directions as TABLE II):
#: (name, change).  Resistances in dyn·s·cm⁻⁵ as the paper gives them.  The scenarios set
#: absolute values, so only the value they go *to* is the same for every patient: the paper's
#: patient starts from Rpa 100, Rsa 1300, HR 60, the clinical one from Rpa 369, Rsa 1264,
#: HR 79 (the report says which, :func:`vadlab.report.html.baseline_text`).
SCENARIO_TEXT = {
    "rpa-increase": ("Rpa increase", "to 500 dyn·s·cm⁻⁵"),
    "rpa-decrease": ("Rpa decrease", "to 40 dyn·s·cm⁻⁵"),
    "rsa-increase": ("Rsa increase", "to 2600 dyn·s·cm⁻⁵"),
    "rsa-decrease": ("Rsa decrease", "to 600 dyn·s·cm⁻⁵"),
    "rest-exercise": ("Rest to exercise", "HR to 80 bpm, Rpa↓, Rsa↓, +500 mL"),
    "postural": ("Postural change", "−300 mL to a reservoir"),
}

#: Axis labels of the paper's scenarios: name over the change, with units.
SCENARIO_LABELS = {k: f"{name}\n{change}" for k, (name, change) in SCENARIO_TEXT.items()}


def scenario_label(scenario: str, one_line: bool = False) -> str:
    """A scenario's name with its change and units (``"Rpa increase, to 500 dyn·s·cm⁻⁵"``);
    other scenarios keep their own name."""
    if scenario not in SCENARIO_TEXT:
        return str(scenario)
    name, change = SCENARIO_TEXT[scenario]
    return f"{name}, {change}" if one_line else f"{name}\n{change}"


#: Panels of Fig. 5: (a) the Rsa pair, (b) the Rpa pair, (c) rest-exercise and postural.
FIG5_PANELS = (
    ("(a) Rsa changes", ("rsa-increase", "rsa-decrease")),
    ("(b) Rpa changes", ("rpa-increase", "rpa-decrease")),
    ("(c) Rest to exercise and postural change", ("rest-exercise", "postural")),
)

# the styles of the controllers table (Fig. 4 of the paper: MFAC solid red, PID dash-dot
# blue); those controllers come first in the figures, in the table's order
_STYLES = styles()
_EXTRA_COLORS = ("tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:olive", "tab:cyan")


def _new_figure(**kwargs):
    # the object-oriented API needs no backend (and touches no global pyplot state)
    return Figure(**kwargs)


def controller_style(name: str, index: int = 0) -> dict:
    """Line style of a controller in the report's figures.

    Parameters
    ----------
    name : str
        Controller name (those with a ``style`` in the controllers table as drawn there:
        ``"mfac"`` solid red, ``"pid"`` dash-dot blue as in the paper's Fig. 4; others get
        further colours).
    index : int
        Position of the controller among the plotted ones, to pick a colour for others.

    Returns
    -------
    dict
        ``color``, ``linestyle`` and ``label`` keyword arguments for ``Axes.plot``.
    """
    if name in _STYLES:
        return dict(_STYLES[name])
    # solid: a dashed line on a fast-varying signal reads as noise
    return {"color": _EXTRA_COLORS[index % len(_EXTRA_COLORS)], "linestyle": "-",
            "label": str(name)}


def _controllers_in(names, preferred: Sequence[str] = tuple(_STYLES)) -> list[str]:
    present = [str(n) for n in pd.unique(pd.Series(list(names), dtype=object))]
    head = [c for c in preferred if c in present]
    return head + sorted(set(present) - set(head))


def _label(scenario: str) -> str:
    # the resistance units on a line of their own: two neighbouring boxes' labels collide
    # at Fig. 5's width otherwise ("to 2600 dyn·s·cm⁻⁵to 600 ...")
    # (and rest to exercise's four changes on two lines)
    return (scenario_label(scenario).replace(" dyn·s·cm⁻⁵", "\ndyn·s·cm⁻⁵")
            .replace("bpm, ", "bpm,\n"))


def _no_data(ax, text: str = "no data") -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center",
            color="0.4", fontsize=11)
    ax.set_xticks([])
    ax.set_yticks([])


_TRACE_COLUMNS = ("time_s", "controller", "lvedp_measured_mmHg", "lvedp_target_mmHg",
                  "speed_rpm")


def fig4_trace(trace: pd.DataFrame, trace_info: Mapping | None = None):
    """Fig. 4 style time course of one patient under each controller.

    Parameters
    ----------
    trace : pandas.DataFrame
        Long format, one row per sample and controller: ``time_s``, ``controller``,
        ``lvedp_measured_mmHg``, ``lvedp_target_mmHg``, ``speed_rpm`` (``lvp_mmHg`` may
        be present and is not drawn).  NaN samples (e.g. before the first detected
        beat) leave gaps.
    trace_info : mapping, optional
        ``scenario`` and ``patient`` for the title; ``onset_s`` (the time the scenario
        starts) is marked by a vertical line when given.

    Returns
    -------
    matplotlib.figure.Figure
        Top axes: measured LVEDP per controller and the desired LVEDP (one dashed black
        line, or one per controller when their targets differ); bottom axes: pump speed
        per controller.  An empty trace gives a figure saying "no trace data".

    Raises
    ------
    InputError
        If ``trace`` is not a DataFrame or lacks a column.
    """
    if not isinstance(trace, pd.DataFrame):
        raise InputError(f"trace: expected a pandas DataFrame, got {type(trace).__name__}")
    info = dict(trace_info or {})
    missing = [c for c in _TRACE_COLUMNS if c not in trace.columns]
    if missing:
        raise InputError(f"trace: missing column(s) {', '.join(missing)}")
    fig = _new_figure(figsize=(9.0, 6.0))
    ax_p, ax_s = fig.subplots(2, 1, sharex=True)
    title = "Fig. 4 style trace"
    if info.get("scenario") is not None:
        title += f": {scenario_label(str(info['scenario']), one_line=True)}"
    patient = info.get("patient")
    if isinstance(patient, str) and not patient.isdigit():
        title += f", {patient}"          # a named parameter set, e.g. "paper preset"
    elif patient is not None:
        title += f", patient {patient}"
    fig.suptitle(title)
    if trace.empty:
        _no_data(ax_p, "no trace data")
        _no_data(ax_s, "no trace data")
        return fig

    controllers = _controllers_in(trace["controller"].astype(str))
    parts = {name: trace[trace["controller"].astype(str) == name].sort_values("time_s")
             for name in controllers}
    # the runs share their past up to the controller start: drawn once, in grey, not in
    # the colour of whichever controller is drawn on top
    shared = _shared_samples(list(parts.values()))
    if shared > 1:
        first = next(iter(parts.values())).iloc[:shared]
        t = first["time_s"].to_numpy(float)
        ax_p.plot(t, first["lvedp_measured_mmHg"].to_numpy(float), color="0.45", lw=1.4,
                  label="all controllers (same run before the controller start)")
        ax_s.plot(t, first["speed_rpm"].to_numpy(float), color="0.45", lw=1.4,
                  label="constant speed (before the controller start)")
    targets = {}
    for i, name in enumerate(controllers):
        part = parts[name]
        t = part["time_s"].to_numpy(float)
        style = controller_style(name, i)
        z = 2 + len(controllers) - i  # the first controller (mfac) is drawn on top
        own = slice(max(shared - 1, 0), None)      # joined to the shared stretch
        ax_p.plot(t[own], part["lvedp_measured_mmHg"].to_numpy(float)[own], lw=1.4, zorder=z,
                  **style)
        ax_s.plot(t[own], part["speed_rpm"].to_numpy(float)[own], lw=1.4, zorder=z, **style)
        targets[name] = (t, part["lvedp_target_mmHg"].to_numpy(float))
    arrays = list(targets.values())
    same = all(len(x[0]) == len(arrays[0][0])
               and np.allclose(x[0], arrays[0][0], equal_nan=True)
               and np.allclose(x[1], arrays[0][1], equal_nan=True) for x in arrays)
    if same:
        t, y = arrays[0]
        ax_p.plot(t, y, color="black", linestyle="--", lw=1.1, label="desired LVEDP",
                  zorder=3 + len(controllers))
    else:
        for name, (t, y) in targets.items():
            ax_p.plot(t, y, color="black", linestyle="--", lw=0.9, alpha=0.7,
                      label=f"desired LVEDP ({controller_style(name)['label']})")
    onset = info.get("onset_s")
    if onset is not None and np.isfinite(float(onset)):
        for ax in (ax_p, ax_s):
            ax.axvline(float(onset), color="0.35", linestyle=":", lw=1.0)
        # above the frame: inside it the traces run through the label
        ax_p.annotate("scenario onset", xy=(float(onset), 1.0), xycoords=("data", "axes fraction"),
                      xytext=(0, 2), textcoords="offset points", fontsize=8, color="0.35",
                      ha="center", va="bottom", annotation_clip=False)
    ax_p.set_ylabel("Measured LVEDP (mmHg)")
    ax_s.set_ylabel("Pump speed (rpm)")
    ax_s.set_xlabel("Time (s)")
    ax_p.legend(loc="best", fontsize=8)
    ax_s.legend(loc="best", fontsize=8)
    for ax in (ax_p, ax_s):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def _shared_samples(parts: Sequence[pd.DataFrame]) -> int:
    """How many leading samples every controller's trace has in common (0 for one
    controller, or traces on different time grids)."""
    if len(parts) < 2:
        return 0
    n = min(len(p) for p in parts)
    base = parts[0].iloc[:n]
    t0 = base["time_s"].to_numpy(float)
    same = np.ones(n, dtype=bool)
    for p in parts[1:]:
        p = p.iloc[:n]
        if not np.array_equal(p["time_s"].to_numpy(float), t0):
            return 0
        for col in ("speed_rpm", "lvedp_measured_mmHg"):
            a, b = base[col].to_numpy(float), p[col].to_numpy(float)
            same &= (a == b) | (np.isnan(a) & np.isnan(b))
    return int(n if same.all() else np.argmin(same))


def _sae_values(results: pd.DataFrame, scenario: str, controller: str) -> np.ndarray:
    sel = (results["scenario"].astype(str) == scenario) & (results["controller"].astype(str) == controller)
    if "status" in results.columns:
        sel &= results["status"].astype(str).str.strip().str.lower().eq("ok")
    v = pd.to_numeric(results.loc[sel, "sae_mmHg"], errors="coerce").to_numpy(float)
    return v[np.isfinite(v)]


def fig5_boxplots(results: pd.DataFrame, controllers: Sequence[str] = ("mfac", "pid")):
    """Fig. 5 style box plots of the SAE per scenario and controller.

    Parameters
    ----------
    results : pandas.DataFrame
        Study results with ``scenario``, ``controller``, ``sae_mmHg`` (and ``status``:
        only ok runs are drawn).
    controllers : sequence of str
        Controllers to draw side by side within each scenario, in this order.  Those
        without data are shown as empty slots.

    Returns
    -------
    matplotlib.figure.Figure
        Panels as in the paper -- (a) Rsa increase/decrease, (b) Rpa increase/decrease,
        (c) rest to exercise and postural change -- plus (d) for any other scenarios;
        panels with no data are dropped.  Boxes span the quartiles (blue), the median is
        a red line, whiskers reach the most extreme points within 1.5 IQR, outliers are
        '+'.

    Raises
    ------
    InputError
        If ``results`` is not a DataFrame or lacks a column, or ``controllers`` is empty.
    """
    if not isinstance(results, pd.DataFrame):
        raise InputError(f"results: expected a pandas DataFrame, got {type(results).__name__}")
    missing = [c for c in ("scenario", "controller", "sae_mmHg") if c not in results.columns]
    if missing:
        raise InputError(f"results: missing column(s) {', '.join(missing)}")
    controllers = [str(c) for c in controllers]
    if not controllers:
        raise InputError("controllers: give at least one controller")
    present = set(results["scenario"].astype(str))
    panels = [(title, [s for s in names if s in present]) for title, names in FIG5_PANELS]
    others = [s for s in ordered_scenarios(present) if s not in SCENARIO_ORDER]
    if others:
        panels.append(("(d) Other scenarios", others))
    panels = [(t, names) for t, names in panels
              if any(_sae_values(results, s, c).size for s in names for c in controllers)]
    if not panels:
        fig = _new_figure(figsize=(6.0, 3.5))
        ax = fig.subplots()
        _no_data(ax, "no SAE results to plot")
        fig.suptitle("Fig. 5 style SAE box plots")
        return fig

    # at most ~10.5 in wide: the report shows figures at their natural size (no shrinking)
    width = sum(max(2.4, 0.9 * len(n) * len(controllers)) for _, n in panels)
    fig = _new_figure(figsize=(max(7.0, min(width + 1.5, 10.5)), 5.0))
    # one SAE axis for every panel: boxes of different panels compare at a glance
    axes = np.atleast_1d(fig.subplots(1, len(panels), sharey=True,
                                      gridspec_kw={"width_ratios": [max(1, len(n)) for _, n in panels]}))
    k = len(controllers)
    offsets = (np.arange(k) - (k - 1) / 2.0) * (0.8 / k)
    every = np.concatenate([_sae_values(results, s, c) for _, names in panels for s in names
                            for c in controllers])
    # SAE spans two orders of magnitude across scenarios and controllers: a log axis keeps
    # every box readable (a sum of absolute errors is > 0; a zero falls back to linear)
    log = bool(every.size) and float(every.min()) > 0
    for ax, (title, names) in zip(axes, panels):
        for j, scenario in enumerate(names):
            for i, controller in enumerate(controllers):
                values = _sae_values(results, scenario, controller)
                if values.size == 0:
                    continue
                color = controller_style(controller, i)["color"]
                ax.boxplot([values], positions=[j + offsets[i]], widths=0.7 / k, whis=1.5,
                           sym="+", manage_ticks=False, patch_artist=True,
                           boxprops={"edgecolor": color, "facecolor": to_rgba(color, 0.15)},
                           whiskerprops={"color": color, "linestyle": "--"},
                           capprops={"color": color},
                           medianprops={"color": "black", "linewidth": 1.8},
                           flierprops={"marker": "+", "markeredgecolor": color})
        ticks, labels = [], []
        for j, scenario in enumerate(names):
            for i, controller in enumerate(controllers):
                ticks.append(j + offsets[i])
                labels.append(controller_style(controller, i)["label"])
        ax.set_xticks(ticks)
        ax.set_xticklabels(labels, fontsize=8, rotation=0 if k <= 2 else 60,
                           ha="center" if k <= 2 else "right")
        ax.set_xlim(-0.6, len(names) - 0.4)
        for j, scenario in enumerate(names):
            ax.text(j, -0.13 if k <= 2 else -0.30, _label(scenario),
                    transform=ax.get_xaxis_transform(), ha="center", va="top", fontsize=8)
        ax.set_title(title, fontsize=10)
        if log:
            ax.set_yscale("log")
        ax.grid(True, axis="y", which="major", alpha=0.35)
        ax.grid(True, axis="y", which="minor", alpha=0.12)
    axes[0].set_ylabel("SAE, eq. (9) (mmHg" + (", log scale)" if log else ")"))
    fig.suptitle("SAE per scenario and controller (Fig. 5 style)")
    fig.tight_layout()
    fig.subplots_adjust(bottom=0.28 if k <= 2 else 0.36)
    return fig


def _infer_pair(wilcoxon_df: pd.DataFrame) -> tuple[str, str]:
    a = wilcoxon_df.attrs.get("a")
    b = wilcoxon_df.attrs.get("b")
    if a and b:
        return str(a), str(b)
    names = [c[: -len("_sae_mean")] for c in wilcoxon_df.columns if str(c).endswith("_sae_mean")]
    if len(names) < 2:
        raise InputError("wilcoxon_df: needs two '<controller>_sae_mean' columns")
    return names[0], names[1]


def paper_comparison_figure(wilcoxon_df: pd.DataFrame, paper: Mapping, a: str | None = None,
                            b: str | None = None, log_scale: bool = True):
    """Our mean SAE beside the paper's, per scenario and controller.

    The paper gives only mean ± std, and for skewed scenarios its mean − std is below
    zero -- impossible for a sum of absolute errors.  So the figure draws each mean as a
    marker with a whisker up to mean + 1 std only, never below zero, on a log axis.

    Parameters
    ----------
    wilcoxon_df : pandas.DataFrame
        Output of :func:`vadlab.workflows.statistics.wilcoxon_table`.
    paper : mapping
        The paper's results (:func:`vadlab.report.load_paper_results`); its ``sae``
        block gives MFAC and PID mean ± std per scenario.
    a, b : str, optional
        The controllers of ``wilcoxon_df`` compared against the paper's MFAC and PID
        respectively (default: the pair recorded in ``wilcoxon_df.attrs``, else the
        first two ``*_sae_mean`` columns).
    log_scale : bool
        Log-scaled SAE axis (default; the scenarios span two orders of magnitude).

    Returns
    -------
    matplotlib.figure.Figure
        Four markers per scenario -- ours and the paper's for each controller (filled:
        ours, open: paper) -- one group per scenario in either source, and the pooled
        ``all`` row beside the paper's 600-run values.  Missing values are left out.

    Raises
    ------
    InputError
        If ``wilcoxon_df`` is not a DataFrame or has no ``scenario`` column / controller
        columns, or ``paper`` has no ``sae`` block.
    """
    if not isinstance(wilcoxon_df, pd.DataFrame):
        raise InputError(f"wilcoxon_df: expected a pandas DataFrame, got {type(wilcoxon_df).__name__}")
    if "scenario" not in wilcoxon_df.columns:
        raise InputError("wilcoxon_df: missing column scenario")
    if not isinstance(paper, Mapping) or "sae" not in paper:
        raise InputError("paper: missing the 'sae' block")
    if a is None or b is None:
        ia, ib = _infer_pair(wilcoxon_df)
        a, b = a or ia, b or ib
    paper_sae = paper["sae"]
    overall = paper.get("sae_overall", {})
    ours = wilcoxon_df.set_index(wilcoxon_df["scenario"].astype(str))
    scen = [s for s in ordered_scenarios(set(ours.index) | {k for k, v in paper_sae.items()
                                                           if isinstance(v, Mapping)})
            if s != ALL_SCENARIOS]
    scen.append(ALL_SCENARIOS)

    def our(s, ctrl, stat):
        col = f"{ctrl}_sae_{stat}"
        if s in ours.index and col in ours.columns:
            v = ours.loc[s, col]
            v = v.iloc[0] if isinstance(v, pd.Series) else v
            return float(v) if v is not None and np.isfinite(float(v)) else math.nan
        return math.nan

    def theirs(s, key, stat):
        block = overall if s == ALL_SCENARIOS else paper_sae.get(s, {})
        try:
            return float(block[key][stat])
        except (KeyError, TypeError, ValueError):
            return math.nan

    la, lb = controller_style(a)["label"], controller_style(b, 1)["label"]
    series = [
        (f"ours: {la}", "tab:red", True, [(our(s, a, "mean"), our(s, a, "std")) for s in scen]),
        ("paper: MFAC", "tab:red", False, [(theirs(s, "mfac", "mean"), theirs(s, "mfac", "std")) for s in scen]),
        (f"ours: {lb}", "tab:blue", True, [(our(s, b, "mean"), our(s, b, "std")) for s in scen]),
        ("paper: PID", "tab:blue", False, [(theirs(s, "pid", "mean"), theirs(s, "pid", "std")) for s in scen]),
    ]
    fig = _new_figure(figsize=(min(10.5, max(8.0, 1.35 * len(scen) + 2.0)), 4.8))
    ax = fig.subplots()
    x = np.arange(len(scen), dtype=float)
    w = 0.18
    for i, (label, color, filled, vals) in enumerate(series):
        means = np.array([v[0] for v in vals], dtype=float)
        stds = np.array([v[1] for v in vals], dtype=float)
        pos = x + (i - 1.5) * w
        ok = np.isfinite(means) & (means > 0 if log_scale else np.isfinite(means))
        if not ok.any():
            continue
        up = np.where(np.isfinite(stds), stds, 0.0)
        # whisker to mean + 1 std only: mean - std may be negative, which no SAE can be
        ax.errorbar(pos[ok], means[ok], yerr=[np.zeros(int(ok.sum())), up[ok]], fmt="none",
                    ecolor=color, elinewidth=1.0, capsize=3, alpha=0.8)
        ax.plot(pos[ok], means[ok], linestyle="none", marker="o" if filled else "s",
                markersize=7, markeredgecolor=color, markeredgewidth=1.5,
                markerfacecolor=color if filled else "white", label=label, zorder=3)
    for xi in x[:-1]:
        ax.axvline(xi + 0.5, color="0.85", lw=0.8)
    ax.set_xticks(x)
    ax.set_xticklabels([_label(s) if s != ALL_SCENARIOS else "All scenarios\n(pooled)"
                        for s in scen], fontsize=8)
    ax.set_xlim(-0.5, len(scen) - 0.5)
    if log_scale:
        ax.set_yscale("log")
    ax.set_ylabel("SAE, eq. (9) (mmHg" + (", log scale)" if log_scale else ")"))
    ax.set_title("Mean SAE (whisker: + 1 std): this reproduction vs Fetanat et al. (§III.C)",
                 fontsize=10)
    ax.legend(fontsize=8, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.2),
              frameon=False)
    ax.grid(True, axis="y", which="major", alpha=0.35)
    ax.grid(True, axis="y", which="minor", alpha=0.12)
    fig.tight_layout()
    return fig


def figure_png_bytes(fig, dpi: int = DPI) -> bytes:
    """Render a figure to PNG bytes.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    dpi : int
        Resolution (default :data:`DPI`).

    Returns
    -------
    bytes
        The PNG file content.
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def save_figure(fig, path: str | os.PathLike, dpi: int = DPI) -> Path:
    """Write a figure as a PNG file.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : path-like
        Destination; the parent folder is created if needed.
    dpi : int
        Resolution (default :data:`DPI`, about 110).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    InputError
        If the file cannot be written.
    """
    return save_png(figure_png_bytes(fig, dpi=dpi), path)


def save_png(data: bytes, path: str | os.PathLike) -> Path:
    """Write PNG bytes (:func:`figure_png_bytes`) to ``path``, atomically; the parent folder
    is created if needed.  Lets a figure drawn once go both to a file and into a report.

    Raises
    ------
    InputError
        If the file cannot be written.
    """
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error(out.parent, exc) from None
    return write_bytes(out, data)   # atomic, unique temporary name

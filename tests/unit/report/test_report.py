"""The HTML report, its figures and the paper's cited numbers."""

import math
import re

import numpy as np
import pandas as pd
import pytest
from markupsafe import escape

from vadlab.errors import InputError
from vadlab.report import (
    fig4_trace,
    fig5_boxplots,
    load_paper_results,
    paper_comparison_figure,
    save_figure,
    write_report,
)
from vadlab.report import formatting as fmt
from vadlab.report.html import (
    _git_commit,
    built_commit,
    collect_provenance,
    html_table,
    timing_sentences,
)
from vadlab.workflows.statistics import SCENARIO_ORDER, wilcoxon_table

BAD_ERROR = 'SimulationError: V_lv < 0 & "diverged" <script>alert(1)</script>'


def make_results(n=8, seed=3, controllers=("mfac", "pid"), scenarios=SCENARIO_ORDER):
    rng = np.random.default_rng(seed)
    rows = []
    for s_i, scenario in enumerate(scenarios):
        for patient in range(n):
            base = rng.uniform(2000, 9000)
            for controller in controllers:
                sae = base * (1.0 if controller == "mfac" else 1.3) + rng.normal(0, 50)
                rows.append({"scenario": scenario, "patient": patient, "controller": controller,
                             "sae_mmHg": sae, "mae_mmHg": sae / 1500, "time_in_range_fraction": 0.9,
                             "congestion_events": int(patient == 0 and controller == "pid"),
                             "suction_events": 0, "speed_min_rpm": 1900.0, "speed_max_rpm": 2900.0,
                             "mean_pump_flow_l_min": 4.2, "map_mmHg": 88.0, "setpoint_mmHg": 7.5,
                             "simulated_s": 400.0, "status": "ok", "param_Vtotal": 5000.0})
    df = pd.DataFrame(rows)
    bad = (df.scenario == "postural") & (df.patient == 2) & (df.controller == "pid")
    df.loc[bad, "status"] = BAD_ERROR
    df.loc[bad, ["sae_mmHg", "mae_mmHg", "congestion_events"]] = np.nan
    return df


def make_trace(controllers=("mfac", "pid")):
    t = np.arange(0.0, 60.0, 0.5)
    parts = []
    for i, c in enumerate(controllers):
        parts.append(pd.DataFrame({
            "time_s": t, "controller": c,
            "lvedp_measured_mmHg": 8 + np.sin(t / (5 + i)), "lvedp_target_mmHg": np.full_like(t, 8.2),
            "speed_rpm": 2400 + 50 * np.cos(t / 7), "lvp_mmHg": 60 + 40 * np.sin(t)}))
    return pd.concat(parts, ignore_index=True)


CONFIG = {"seed": 12345, "patients": 8, "scenarios": list(SCENARIO_ORDER),
          "protocol": {"settle_s": 100.0, "update": "beat", "notes": "a < b"},
          "controllers": {"pid": {"kp": 133.09, "ki": 17.17, "kd": 10.21}}}
RERUN = "vadlab study --patients 8 --seed 12345 --out results/study"


# --------------------------------------------------------------------------- paper data
def test_paper_results_are_complete_and_consistent():
    paper = load_paper_results()
    for block in ("sae", "sae_overall", "wilcoxon", "congestion", "table_iv", "scenarios"):
        assert paper[block]["source"], block
    assert paper["sae"]["rpa-decrease"]["mfac"] == {"mean": 3989.48, "std": 700.84}
    assert paper["sae"]["postural"]["pid"] == {"mean": 3330.475, "std": 428.37}
    assert paper["wilcoxon"]["p_value"]["rest-exercise"] == pytest.approx(9.9469e-28)
    assert paper["congestion"]["rest-exercise"]["pid_runs"] == 3
    assert paper["congestion"]["rest-exercise"]["mfac_runs"] == 0
    assert "2600" in paper["scenarios"]["rsa-increase"]["condition"]
    assert "500" in paper["scenarios"]["rpa-increase"]["condition"]
    for scenario in SCENARIO_ORDER:
        p = paper["wilcoxon"]["p_value"][scenario]
        assert (paper["wilcoxon"]["better"][scenario] == "mfac") == (p < 0.05)
        t4 = paper["table_iv"][scenario]
        assert t4["noise_variance"] == [0, 1, 2, 3, 4]
        for key in ("snr_mean", "accuracy_mean_mmHg", "accuracy_std_mmHg", "latency_mean_ms",
                    "latency_std_ms"):
            assert len(t4[key]) == 5, (scenario, key)
        assert math.isnan(t4["snr_mean"][0])
    # The overall 600-run values follow from the per-scenario ones (100 runs each) --
    # the std only with ddof = 1, the convention vadlab uses.
    for c in ("mfac", "pid"):
        m = np.array([paper["sae"][s][c]["mean"] for s in SCENARIO_ORDER])
        sd = np.array([paper["sae"][s][c]["std"] for s in SCENARIO_ORDER])
        grand = m.mean()
        pooled = math.sqrt((99 * (sd ** 2).sum() + 100 * ((m - grand) ** 2).sum()) / 599)
        assert grand == pytest.approx(paper["sae_overall"][c]["mean"], abs=0.01)
        assert pooled == pytest.approx(paper["sae_overall"][c]["std"], abs=0.02)


# --------------------------------------------------------------------------- report
NB = "\u202f"  # the narrow no-break space between thousands


def _write(tmp_path, **kw):
    results = make_results()
    args = dict(results=results, wilcoxon_df=wilcoxon_table(results), config=CONFIG,
                version="0.1.0", rerun_command=RERUN, trace=make_trace(),
                trace_info={"scenario": "rest-exercise", "patient": 3, "onset_s": 25.0},
                timing={"wall_s": 12.5, "runs_computed": len(results), "runs_total": len(results),
                        "workers": 4, "scheduler": None, "simulated_s_per_wall_s": 3840.0})
    args.update(kw)
    path = write_report(tmp_path / "report.html", **args)
    return path, path.read_text(encoding="utf-8"), args


def test_report_is_one_self_contained_file(tmp_path):
    path, text, args = _write(tmp_path, extra_sections=[("Sensitivity <analysis>", "<p>S_j table</p>")])
    assert path == tmp_path / "report.html"
    assert [p.name for p in tmp_path.iterdir()] == ["report.html"]
    assert text.count('<img src="data:image/png;base64,') == 3
    # the paper's numbers, with the report's significant figures
    for s in (f"18{NB}814 ± 29{NB}346", f"24{NB}794 ± 28{NB}380", ">0.95<", "1.7 × 10⁻⁶",
              f"3{NB}989 ± 701", f"3{NB}330 ± 428"):
        assert s in text, s
    # our numbers
    wil = args["wilcoxon_df"].set_index("scenario")
    allrow = wil.loc["all"]
    assert fmt.mean_std(allrow["mfac_sae_mean"], allrow["mfac_sae_std"]) in text
    assert fmt.mean_std(wil.loc["rsa-increase", "pid_sae_mean"],
                        wil.loc["rsa-increase", "pid_sae_std"]) in text
    assert fmt.p_value(wil.loc["rpa-increase", "p_value"]) in text
    # no number in the old formats: no e-notation, no two decimals on large values
    assert not re.search(r"\d\.\d+e[-+]?\d", text)
    assert not re.search(r"\d{4,}\.\d\d\b", text.split("<pre>")[0])
    # failures, rerun command, config, seed, version, timing in words, extra section
    assert "postural" in text and "Failures" in text
    assert str(escape(BAD_ERROR)) in text
    assert RERUN in text
    assert "12345" in text and "settle_s = 100.0" in text and "0.1.0" in text
    assert "in 4 local worker processes (--workers 4) in 12.5 s" in text
    assert "3" + NB + "840 simulated seconds per wall-clock second" in text
    assert "None" not in text and "wall_s" not in text
    assert "Sensitivity &lt;analysis&gt;" in text and "<p>S_j table</p>" in text
    # provenance
    for label in ("date", "host", "git commit", "command line", "vadlab"):
        assert f"<dt>{label}</dt>" in text
    # no external resources (in-page anchors only)
    assert "http://" not in text and "https://" not in text
    links = re.findall(r"""\b(?:src|href)\s*=\s*["']?([^"'\s>]*)""", text)
    assert all(v.startswith(("data:image/png;base64,", "#")) for v in links)
    assert sum(v.startswith("data:") for v in links) == 3
    assert "<script" not in text and "<link" not in text


def test_report_escapes_error_messages(tmp_path):
    _, text, _ = _write(tmp_path)
    assert "<script>alert(1)</script>" not in text
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text
    assert "a &lt; b" in text  # a configuration value


def test_report_escapes_controller_names_and_titles(tmp_path):
    results = make_results(controllers=("mfac", "pid", "<b>x</b>"))
    _, text, _ = _write(tmp_path, results=results,
                        comparisons=[wilcoxon_table(results, a="<b>x</b>", b="pid")])
    assert "<b>x</b>" not in text
    assert "&lt;b&gt;x&lt;/b&gt; vs pid" in text


def test_report_compares_every_controller_with_the_reference(tmp_path):
    results = make_results(controllers=("mfac", "pid", "mfac_tuned", "constant"))
    comparisons = [wilcoxon_table(results, a=c, b="pid") for c in ("mfac_tuned", "constant")]
    _, text, _ = _write(tmp_path, results=results, comparisons=comparisons)
    assert "mfac vs pid, beside the paper" in text
    assert "mfac_tuned vs pid</h3>" in text and "constant vs pid</h3>" in text
    assert "reference controller, <b>pid</b>" in text
    # the paper's rows only in the first table
    first, rest = text.split("mfac_tuned vs pid</h3>", 1)
    assert 'class="paper' in first and 'class="paper' not in rest.split("<h2")[0]
    # each controller in the congestion table and the box plots
    safety = text.split('id="safety"')[1].split("<h2")[0]
    for c in ("mfac", "pid", "mfac_tuned", "constant"):
        assert f">{c}</th>" in safety
    with pytest.raises(InputError, match=r"comparisons\[0\]"):
        write_report(tmp_path / "r.html", results, None, {}, "0", "cmd", comparisons=[{}])


def test_report_with_explicit_failures_and_no_failures(tmp_path):
    failures = [{"scenario": "rsa-decrease", "patient": 7, "controller": "mfac",
                 "error": "solver: step < 1e-9"}]
    _, text, _ = _write(tmp_path, failures=failures)
    assert "rsa-decrease" in text and "solver: step &lt; 1e-9" in text
    clean = make_results()
    clean["status"] = "ok"
    clean = clean.fillna(1000.0)
    _, text, _ = _write(tmp_path, results=clean, wilcoxon_df=wilcoxon_table(clean), trace=None,
                        timing=None)
    assert "No failures" in text
    assert "no Fig. 4" in text
    assert "No timing was recorded." in text


def test_report_without_a_comparison(tmp_path):
    only = make_results(controllers=("mfac",))
    path, text, _ = _write(tmp_path, results=only, wilcoxon_df=None, trace=make_trace(("mfac",)))
    assert path.is_file()
    assert "No controller comparison" in text
    assert text.count("data:image/png;base64,") == 2


def test_report_input_errors(tmp_path):
    with pytest.raises(InputError, match="results"):
        write_report(tmp_path / "r.html", [1, 2], None, {}, "0", "cmd")
    with pytest.raises(InputError, match="path"):
        write_report(tmp_path, make_results(), None, {}, "0", "cmd")
    with pytest.raises(InputError, match="extra_sections"):
        write_report(tmp_path / "r.html", make_results(), None, {}, "0", "cmd",
                     extra_sections=["just a string"])
    with pytest.raises(InputError, match="wilcoxon_df"):
        write_report(tmp_path / "r.html", make_results(), pd.DataFrame({"x": [1]}), {}, "0", "cmd")


def test_html_table_fragment_escapes_and_formats():
    frag = str(html_table(["name", "SAE (mmHg)"], [["<i>a</i>", 161014.27], ["b", 1.9073e-06]],
                          caption="x < y"))
    assert "&lt;i&gt;a&lt;/i&gt;" in frag and "x &lt; y" in frag
    assert f">161{NB}014<" in frag and "1.9 × 10⁻⁶" in frag
    assert frag.count('class="num"') == 3  # the heading and two cells


def test_timing_in_words():
    words = " ".join(timing_sentences({"wall_s": 252.0, "runs_computed": 72, "runs_total": 96,
                                       "workers": None, "scheduler": None,
                                       "simulated_s_per_wall_s": 85.7}, 300.0))
    assert "one per core, the default" in words and "None" not in words
    assert "4 min 12 s" in words and "the other 24 of 96 were already in the folder" in words
    assert "85.7 simulated seconds per wall-clock second" in words
    assert "not recorded" in words  # compilation unknown: say so
    words = " ".join(timing_sentences({"wall_s": 40.0, "runs_computed": 4, "runs_total": 4,
                                       "workers": 2, "compile_s": 35.1, "kernels": "compiled"}))
    assert "Preparing the simulation kernels took 35.1 s" in words and "cold cache" in words
    words = " ".join(timing_sentences({"wall_s": 2.1, "runs_computed": 4, "kernels": "cached",
                                       "scheduler": "tcp://10.0.0.1:8786"}))
    assert "Dask cluster at tcp://10.0.0.1:8786" in words and "warm run" in words
    assert "Nothing was computed" in timing_sentences({"runs_computed": 0, "runs_total": 8})[0]


def test_provenance(tmp_path, monkeypatch):
    prov = collect_provenance("9.9")
    assert prov["vadlab"] == "9.9"
    assert re.match(r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d", prov["date"])
    assert prov["host"] and prov["platform"] and prov["python"]
    assert re.match(r"[0-9a-f]{40}", prov["git_commit"]) or "recorded when" in prov["git_commit"]
    assert _git_commit(tmp_path) == ""  # not a checkout
    # an installed package names the commit setuptools-scm recorded at its build
    assert built_commit("0f5e506") == "0f5e506 (recorded when the installed package was built)"
    assert built_commit(None) == ""
    monkeypatch.setattr("sys.argv", ["/usr/bin/vadlab", "study", "--out", "a b"])
    assert collect_provenance("0")["command"] == "vadlab study --out 'a b'"


# --------------------------------------------------------------------------- formatting
@pytest.mark.parametrize("value, text", [
    (161014.27, f"161{NB}014"), (1200, f"1{NB}200"), (999.96, f"1{NB}000"), (12.345, "12.3"),
    (0.045678, "0.0457"), (1.9073e-06, "1.9 × 10⁻⁶"), (-2.5, "−2.50"), (0.0, "0"),
    (float("nan"), "–"), (None, "–"), (True, "–"), (3.0, "3")])
def test_numbers(value, text):
    assert fmt.num(value) == text


def test_p_values_counts_durations():
    assert fmt.p_value(0.9542) == "0.95" and fmt.p_value(0.0198) == "0.020"
    assert fmt.p_value(9.9469e-28) == "9.9 × 10⁻²⁸" and fmt.p_value(0.0) == "< 10⁻³⁰⁰"
    assert fmt.p_value(float("nan")) == "n/a"
    assert fmt.mean_std(80270.31, 23575.38) == f"80{NB}270 ± 23{NB}575"
    assert fmt.mean_std(2.345, float("nan")) == "2.35"
    # every run held 1 800 rpm: the std is round-off, not "± 2.3 × 10⁻¹³"
    assert fmt.mean_std(1800.0, 2.3e-13) == f"1{NB}800 ± 0"
    assert fmt.mean_std(1800.0, 0.3) == f"1{NB}800 ± 0.300"
    assert fmt.signed(-1.0) == "−1.00" and fmt.count(float("inf")) == "–"
    assert fmt.duration(0.84) == "0.840 s" and fmt.duration(3725) == "1 h 02 min"


# --------------------------------------------------------------------------- figures
def test_fig4_variants(tmp_path):
    fig = fig4_trace(make_trace(), {"scenario": "rest-exercise", "patient": 45, "onset_s": 20.0})
    top, bottom = fig.axes
    assert len(top.get_lines()) >= 3 and len(bottom.get_lines()) >= 2
    assert fig4_trace(make_trace(("pid",)), {}).axes
    assert fig4_trace(make_trace(("mfac", "constant")), None).axes
    assert fig4_trace(make_trace().iloc[:0], {"scenario": "postural"}).axes
    different = make_trace()
    different.loc[different.controller == "pid", "lvedp_target_mmHg"] = 9.0
    assert fig4_trace(different, {}).axes
    out = save_figure(fig, tmp_path / "sub" / "fig4.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(InputError, match="speed_rpm"):
        fig4_trace(make_trace().drop(columns="speed_rpm"), {})


def test_fig5_variants():
    results = make_results()
    fig = fig5_boxplots(results)
    assert len(fig.axes) == 3
    partial = make_results(scenarios=("postural", "custom-tilt"), controllers=("mfac",))
    fig = fig5_boxplots(partial, controllers=("mfac", "pid", "constant"))
    assert len(fig.axes) == 2  # (c) and (d) other scenarios
    failed = results.assign(status="crashed")
    assert len(fig5_boxplots(failed).axes) == 1  # "no SAE results"
    assert fig5_boxplots(results.iloc[:0]).axes
    with pytest.raises(InputError, match="sae_mmHg"):
        fig5_boxplots(results.drop(columns="sae_mmHg"))


def test_paper_comparison_figure_partial():
    paper = load_paper_results()
    results = make_results(scenarios=("rsa-increase", "custom"))
    fig = paper_comparison_figure(wilcoxon_table(results), paper)
    assert fig.axes
    custom = make_results(controllers=("mfac", "pid-paper"))
    assert paper_comparison_figure(wilcoxon_table(custom, b="pid-paper"), paper, log_scale=True).axes
    with pytest.raises(InputError, match="paper"):
        paper_comparison_figure(wilcoxon_table(results), {})


def test_fig5_is_on_a_log_axis_with_units():
    fig = fig5_boxplots(make_results(controllers=("mfac", "pid", "mfac_tuned")),
                        controllers=("mfac", "pid", "mfac_tuned"))
    assert all(ax.get_yscale() == "log" for ax in fig.axes)
    assert "mmHg" in fig.axes[0].get_ylabel()
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert "Rpa increase\nto 500\ndyn·s·cm⁻⁵" in texts
    # rest to exercise changes four things, not only the heart rate
    assert "Rest to exercise\nHR to 80 bpm,\nRpa↓, Rsa↓, +500 mL" in texts
    # one SAE axis for every panel
    limits = {ax.get_ylim() for ax in fig.axes}
    assert len(limits) == 1 and len(fig.axes) == 3
    zero = make_results()
    zero.loc[0, "sae_mmHg"] = 0.0  # a perfect run: no log axis possible, fall back to linear
    assert fig5_boxplots(zero).axes[0].get_yscale() == "linear"


def test_paper_comparison_never_draws_below_zero():
    paper = load_paper_results()
    results = make_results()
    # a skewed sample: std far above the mean, so mean - std < 0 (as in the paper's rows)
    results.loc[results.controller == "pid", "sae_mmHg"] *= np.where(
        np.arange((results.controller == "pid").sum()) % 8 == 0, 40.0, 0.2)
    fig = paper_comparison_figure(wilcoxon_table(results), paper)
    ax = fig.axes[0]
    assert ax.get_yscale() == "log" and "mmHg" in ax.get_ylabel()
    segments = [seg for coll in ax.collections for seg in coll.get_segments()]
    assert segments
    for seg in segments:  # each whisker goes from the mean upwards, never below it
        (x0, y0), (x1, y1) = seg
        assert min(y0, y1) > 0
    markers = [line for line in ax.get_lines() if not line.get_label().startswith("_")]
    assert [m.get_label() for m in markers] == ["ours: MFAC", "paper: MFAC", "ours: PID",
                                                 "paper: PID"]
    means = {round(float(x), 6): float(y) for line in markers
             for x, y in zip(line.get_xdata(), line.get_ydata())}
    for seg in segments:
        (x0, y0), (_, y1) = seg
        assert min(y0, y1) == pytest.approx(means[round(float(x0), 6)])
    assert any("dyn·s·cm⁻⁵" in t.get_text() for t in ax.get_xticklabels())


def test_fig4_draws_the_shared_stretch_once_in_grey():
    t = np.arange(0.0, 10.0, 0.5)
    rows = []
    for name, slope in (("mfac", 10.0), ("pid", -10.0)):
        speed = np.where(t < 5.0, 2400.0, 2400.0 + slope * (t - 5.0))
        rows.append(pd.DataFrame({"time_s": t, "controller": name, "speed_rpm": speed,
                                  "lvedp_measured_mmHg": 8.0 + 0.0 * t,
                                  "lvedp_target_mmHg": 8.2 + 0.0 * t}))
    fig = fig4_trace(pd.concat(rows, ignore_index=True), {"scenario": "postural"})
    ax_s = fig.axes[1]
    shared = [ln for ln in ax_s.lines if ln.get_label().startswith("constant speed")]
    assert len(shared) == 1 and shared[0].get_color() == "0.45"
    assert shared[0].get_xdata().max() == pytest.approx(5.0)        # up to the split
    mfac = next(ln for ln in ax_s.lines if ln.get_label() == "MFAC")
    assert mfac.get_xdata().min() == pytest.approx(5.0)             # not over the shared part


def test_the_report_says_where_the_scenarios_absolute_targets_start():
    from vadlab.model.parameters import ParameterSet
    from vadlab.report.html import baseline_text

    clinical = baseline_text(ParameterSet.preset("clinical"))
    # Table II's targets are absolute: on the clinical patient Rpa 500 is x1.36, not x5
    assert "Rpa 369" in clinical and "baroreflex" in clinical
    assert "the paper's patient from Rpa 100, Rsa 1300, HR 60" in clinical
    paper = baseline_text(ParameterSet.preset("table-v-fit"))
    assert paper == "the scenarios start from Rpa 100, Rsa 1300 dyn·s·cm⁻⁵, HR 60 bpm"

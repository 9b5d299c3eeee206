"""Sensitivity analysis: eq. (10), the 0.45 rule, SALib wrappers, Table III comparison."""

import math

import numpy as np
import pandas as pd
import pytest

from vadlab.errors import InputError
from vadlab.model.parameters import TABLE1_NAMES
from vadlab.workflows import sensitivity as sa


def toy(factors):
    """F = theta1**2 * theta2 with nominal theta1 = theta2 = 1 (factors are values)."""
    return factors.get("t1", 1.0) ** 2 * factors.get("t2", 1.0)


# --- eq. (10) --------------------------------------------------------------------------

def test_coefficient_exact_finite_difference_values():
    df = sa.one_at_a_time(toy, ["t1", "t2"], perturbation=0.2)
    t1, t2 = df.set_index("parameter").loc["t1"], df.set_index("parameter").loc["t2"]
    # t1: (1.44 - 1)/0.2 = 2.2 and (0.64 - 1)/(-0.2) = 1.8; t2 is linear: 1 and 1
    assert t1.s_plus == pytest.approx(2.2, abs=1e-12)
    assert t1.s_minus == pytest.approx(1.8, abs=1e-12)
    assert t1.s_sum == pytest.approx(4.0, abs=1e-12)
    assert t2.s_plus == pytest.approx(1.0, abs=1e-12)
    assert t2.s_minus == pytest.approx(1.0, abs=1e-12)
    assert t1["rank"] == 1 and t2["rank"] == 2


def test_coefficient_tends_to_elasticity_for_small_perturbations():
    df = sa.one_at_a_time(toy, ["t1", "t2"], perturbation=1e-6).set_index("parameter")
    assert df.loc["t1", "s_plus"] == pytest.approx(2.0, rel=1e-5)
    assert df.loc["t1", "s_minus"] == pytest.approx(2.0, rel=1e-5)
    assert df.loc["t2", "s_plus"] == pytest.approx(1.0, rel=1e-5)


def test_coefficient_uses_theta_over_f0_scaling():
    # theta0 = 4, F0 = 10, theta = 5, F = 12: (4/10) * (2/1) = 0.8
    assert sa.sensitivity_coefficient(10.0, 12.0, 4.0, 5.0) == pytest.approx(0.8)
    arr = sa.sensitivity_coefficient(10.0, np.array([12.0, 8.0]), 4.0, np.array([5.0, 3.0]))
    np.testing.assert_allclose(arr, [0.8, 0.8])


def test_coefficient_undefined_cases_are_nan():
    assert math.isnan(sa.sensitivity_coefficient(0.0, 1.0, 1.0, 1.2))
    assert math.isnan(sa.sensitivity_coefficient(1.0, np.nan, 1.0, 1.2))
    assert math.isnan(sa.sensitivity_coefficient(1.0, 1.1, 1.0, 1.0))


# --- the significance rule ---------------------------------------------------------------

def test_threshold_is_inclusive_and_nan_is_not_significant():
    assert sa.SIGNIFICANCE_THRESHOLD == 0.45
    assert sa.is_significant(0.45)
    assert not sa.is_significant(0.4499)
    assert not sa.is_significant(np.nan)
    np.testing.assert_array_equal(sa.is_significant(np.array([0.1, 0.45, 3.0, np.nan])),
                                  [False, True, True, False])


def test_absolute_sum_keeps_a_parameter_at_an_optimum():
    # F has its minimum at nominal in p: both directions worsen SAE by 20 %
    def f(k):
        return 1.0 + 5.0 * (k.get("p", 1.0) - 1.0) ** 2 + 0.1 * (k.get("q", 1.0) - 1.0)
    df = sa.one_at_a_time(f, ["p", "q"]).set_index("parameter")
    assert df.loc["p", "s_plus"] == pytest.approx(1.0)
    assert df.loc["p", "s_minus"] == pytest.approx(-1.0)
    assert df.loc["p", "s_sum"] == pytest.approx(2.0)
    assert df.loc["p", "significant"]
    assert df.loc["p", "s_sum_signed"] == pytest.approx(0.0, abs=1e-12)
    assert not df.loc["p", "significant_signed"]
    assert not df.loc["q", "significant"]           # 0.1 + 0.1 < 0.45


def test_oat_frame_column_order_and_failures():
    df = sa.oat_frame(100.0, [120.0, np.nan], [80.0, 90.0], ["a", "b"], 0.2, "s",
                      status_plus=["ok", "SimulationError: x"], status_minus=["ok", "ok"])
    assert tuple(df.columns[:6]) == sa.OAT_COLUMNS
    assert df.loc[1, "status"] == "SimulationError: x"
    assert math.isnan(df.loc[1, "s_sum"]) and not df.loc[1, "significant"]
    assert df.loc[1, "rank"] == 2


# --- validation ------------------------------------------------------------------------

@pytest.mark.parametrize("value", [0, 1, -0.1, 1.5, "abc", float("nan"), True])
def test_perturbation_outside_open_unit_interval_is_rejected(value):
    with pytest.raises(InputError, match="perturbation"):
        sa.check_perturbation(value)


def test_parameters_validation():
    assert sa.check_parameters(None) == TABLE1_NAMES
    assert sa.check_parameters("all") == TABLE1_NAMES
    assert sa.check_parameters("Vtotal,Eeslvf") == ("Eeslvf", "Vtotal")   # Table I order
    with pytest.raises(InputError, match="unknown parameter 'Vtotl'.*Vtotal"):
        sa.check_parameters("Vtotl")
    with pytest.raises(InputError, match="unknown parameter 'Rsa'"):
        sa.check_parameters(["Rsa"])                  # a completion, not in Table I
    with pytest.raises(InputError, match="twice"):
        sa.check_parameters("Esv,Esv")
    with pytest.raises(InputError, match="empty"):
        sa.check_parameters([])


def test_sample_count_rules():
    assert sa.check_samples("oat", None) is None
    assert sa.check_samples("morris", None) == 10
    assert sa.check_samples("sobol", None) == 64
    assert sa.check_samples("sobol", "128") == 128
    assert sa.check_samples("morris", 2) == 2
    with pytest.raises(InputError, match="power of 2.*try 64 or 128"):
        sa.check_samples("sobol", 100)
    with pytest.raises(InputError, match="positive"):
        sa.check_samples("sobol", 0)
    with pytest.raises(InputError, match="positive"):
        sa.check_samples("sobol", -8)
    with pytest.raises(InputError, match="at least 2 trajectories"):
        sa.check_samples("morris", 1)
    with pytest.raises(InputError, match="integer"):
        sa.check_samples("morris", "ten")
    with pytest.raises(InputError, match="no sample count"):
        sa.check_samples("oat", 5)


def test_options_validation_and_run_counts():
    o = sa.SensitivityOptions()
    assert o.n_runs() == (43 * 2 + 1) * 6 == 522
    m = sa.SensitivityOptions(method="morris", scenarios=("postural",))
    assert m.samples == 10 and m.n_runs() == 10 * 44 + 1
    s = sa.SensitivityOptions(method="sobol", scenarios=("postural",), samples=64)
    assert s.n_runs() == 64 * (2 * 43 + 2) + 1
    assert s.with_changes(second_order=False).n_runs() == 64 * 45 + 1
    with pytest.raises(InputError, match="method"):
        sa.SensitivityOptions(method="fast")
    with pytest.raises(InputError, match="scenario"):
        sa.SensitivityOptions(scenarios=("nope",))
    with pytest.raises(InputError, match="even"):
        sa.SensitivityOptions(method="morris", num_levels=3)
    with pytest.raises(InputError, match="pid-gains"):
        sa.SensitivityOptions(pid_gains="fancy")
    d = o.as_dict()
    assert "samples" not in d and d["sum"] == "absolute" and d["runs"] == 522


def test_jobs_hold_about_fifteen_runs():
    o = sa.SensitivityOptions()
    sets = sa.oat_factor_sets(o.parameters, 0.2)
    assert len(sets) == 87 and sets[0] == {} and sets[1] == {"Eeslvf": 1.2}
    jobs = sa.plan_jobs(o.study_config(), sets)
    assert len(jobs) == 29
    assert all(len(j["sets"]) * len(j["scenarios"]) == 18 for j in jobs)
    assert [i for j in jobs for i, _ in j["sets"]] == list(range(87))
    one = sa.plan_jobs(o.study_config(), sets, scenarios=["postural"])
    assert len(one[0]["sets"]) == 15


def test_common_prefix_length():
    a = np.zeros((10, 3))
    b = a.copy()
    b[7, 1] = 1.0
    c = a.copy()
    c[4:, 2] = 2.0
    assert sa.common_prefix_length([a, b]) == 7
    assert sa.common_prefix_length([a, b, c]) == 4
    assert sa.common_prefix_length([a, a.copy()]) == 10


def test_scenario_inputs_share_everything_before_the_onset(paper_params):
    from vadlab.engine.simulation import SolverSettings, scenario_inputs
    from vadlab.scenarios.scenario import PAPER_SCENARIOS
    inputs = [scenario_inputs(paper_params, s, 40000, SolverSettings(), 150.0)
              for s in PAPER_SCENARIOS]
    assert sa.common_prefix_length(inputs) == 30000          # 150 s at 200 Hz


# --- SALib wrappers on analytic functions ------------------------------------------------

def ishigami(X, a=7.0, b=0.1):
    return np.sin(X[:, 0]) + a * np.sin(X[:, 1]) ** 2 + b * X[:, 2] ** 4 * np.sin(X[:, 0])


def test_morris_on_a_linear_function_is_exact():
    def linear(X):
        return np.column_stack([1.0 * X[:, 0] - 2.0 * X[:, 1], 3.0 * X[:, 2]])
    df = sa.morris_indices(["x1", "x2", "x3"], linear, [(0, 1)] * 3, trajectories=6,
                           num_levels=4, seed=3, outputs=["first", "second"])
    first = df[df.scenario == "first"].set_index("parameter")
    second = df[df.scenario == "second"].set_index("parameter")
    np.testing.assert_allclose(first["mu"], [1.0, -2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(first["mu_star"], [1.0, 2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(first["sigma"], 0.0, atol=1e-12)
    np.testing.assert_allclose(second["mu_star"], [0.0, 0.0, 3.0], atol=1e-12)
    assert (df["trajectories_used"] == 6).all()


def test_morris_ranks_ishigami_inputs():
    df = sa.morris_indices(["x1", "x2", "x3"], ishigami, [(-np.pi, np.pi)] * 3,
                           trajectories=50, seed=1).set_index("parameter")
    # x3 acts only through its interaction with x1 (S1 = 0): Morris still sees it, with
    # effects of both signs (|mu| << mu*) and a large spread (sigma > mu*)
    x3 = df.loc["x3"]
    assert x3["mu_star"] > 3.0
    assert abs(x3["mu"]) < 0.5 * x3["mu_star"]
    assert x3["sigma"] > x3["mu_star"]
    assert df.loc["x1", "mu_star"] > x3["mu_star"] and df.loc["x2", "mu_star"] > x3["mu_star"]


def test_morris_leaves_out_failed_trajectories():
    def flaky(X):
        y = X[:, 0] * 2.0 + X[:, 1]
        y[1] = np.nan                                   # trajectory 0 fails
        return y
    df = sa.morris_indices(["a", "b"], flaky, [(0, 1)] * 2, trajectories=4, seed=0)
    assert (df["trajectories_used"] == 3).all()
    np.testing.assert_allclose(df["mu_star"], [2.0, 1.0], atol=1e-12)


def test_sobol_on_ishigami_matches_analytic_indices():
    first, second = sa.sobol_indices(["x1", "x2", "x3"], ishigami, [(-np.pi, np.pi)] * 3,
                                     samples=2048, second_order=True, seed=2)
    first = first.set_index("parameter")
    np.testing.assert_allclose(first["S1"], [0.3139, 0.4424, 0.0], atol=0.05)
    np.testing.assert_allclose(first["ST"], [0.5576, 0.4424, 0.2437], atol=0.05)
    assert (first["ST_conf"] > 0).all() and (first["S1_conf"] > 0).all()
    s13 = second.set_index(["parameter_i", "parameter_j"]).loc[("x1", "x3"), "S2"]
    assert s13 == pytest.approx(0.2437, abs=0.08)
    assert len(second) == 3


def test_sobol_leaves_out_the_blocks_of_failed_runs():
    """A failed run removes its base sample's block of the design; the indices rest on the
    complete blocks, still close to the analytic Ishigami values, and say how many."""
    def flaky(X):
        y = ishigami(X)
        y[::97] = np.nan                               # about 1 % of the runs fail
        return y
    first, second = sa.sobol_indices(["x1", "x2", "x3"], flaky, [(-np.pi, np.pi)] * 3,
                                     samples=2048, second_order=True, seed=2)
    n_runs = 2048 * (2 * 3 + 2)
    failed = len(range(0, n_runs, 97))
    assert (first["failed_runs"] == failed).all()
    used = int(first["base_samples_used"].iloc[0])
    assert 2048 - failed <= used < 2048
    first = first.set_index("parameter")
    np.testing.assert_allclose(first["S1"], [0.3139, 0.4424, 0.0], atol=0.05)
    np.testing.assert_allclose(first["ST"], [0.5576, 0.4424, 0.2437], atol=0.05)
    assert len(second) == 3 and np.isfinite(second["S2"]).all()


def test_sobol_without_second_order_and_salib_errors():
    first, second = sa.sobol_indices(["x1", "x2", "x3"], ishigami, [(-np.pi, np.pi)] * 3,
                                     samples=256, second_order=False)
    assert second.empty and len(first) == 3
    with pytest.raises(InputError, match="power of 2"):
        sa.sobol_indices(["a", "b"], ishigami, [(0, 1)] * 2, samples=100)
    with pytest.raises(InputError, match="SALib refused"):
        sa.morris_indices(["a", "b"], lambda X: X[:, 0], [(1, 0), (0, 1)], trajectories=2)


# --- Table III and the section III.B claim -----------------------------------------------

def _fake_table():
    rows = []
    values = {"s1": {"Vtotal": 5.0, "Esa": 0.5, "Tc": 2.0, "Rsv": 0.1},
              "s2": {"Vtotal": 0.2, "Esa": 0.1, "Tc": 0.1, "Rsv": 0.1}}
    for s, vals in values.items():
        for p, v in vals.items():
            rows.append({"scenario": s, "parameter": p, "s_sum": v,
                         "significant": v >= 0.45})
    return pd.DataFrame(rows)


def test_comparison_with_table3():
    t3 = {"s1": ("Esa", "Rsv", "Vtotal", "Vupu"), "s2": ("Vtotal",)}
    comp = sa.compare_with_table3(_fake_table(), t3).set_index("scenario")
    assert comp.loc["s1", "found"] == "Esa Vtotal"
    assert comp.loc["s1", "added"] == "Tc"
    assert comp.loc["s1", "missed"] == "Rsv"            # Vupu was not analysed
    assert comp.loc["s1", "recall"] == pytest.approx(2 / 3)
    assert comp.loc["s1", "precision"] == pytest.approx(2 / 3)
    assert comp.loc["s2", "n_ours"] == 0 and comp.loc["s2", "missed"] == "Vtotal"
    assert math.isnan(comp.loc["s2", "precision"])
    assert "top_k_common" not in comp.columns                  # no rank column
    ranked = _fake_table()
    ranked["rank"] = ranked.groupby("scenario")["s_sum"].rank(ascending=False, method="min")
    comp = sa.compare_with_table3(ranked, t3).set_index("scenario")
    assert comp.loc["s1", "top_k_common"] == 2                 # top 3: Vtotal, Tc, Esa
    assert comp.loc["s2", "top_k_common"] == 1 and comp.loc["s2", "top_k_share"] == 1.0


def test_claim_check_ranks_the_six():
    t3 = {"s1": ("Vtotal",), "s2": ()}
    check = sa.claim_check(_fake_table(), "s_sum", table3=t3)
    assert set(check["parameter"]) == {"Vtotal", "Rsv"}   # the others were not analysed
    row = check[(check.scenario == "s1") & (check.parameter == "Vtotal")].iloc[0]
    assert row["rank"] == 1 and row["significant"] and row["in_table3"] and row["in_top6"]
    summary = sa.claim_summary(check).set_index("scenario")
    assert summary.loc["s1", "significant"] == 1
    assert summary.loc["s1", "not_significant"] == "Rsv"


def test_paper_table3_is_the_shipped_data():
    t3 = sa.paper_table3()
    assert set(t3) == {"rpa-increase", "rpa-decrease", "rsa-increase", "rsa-decrease",
                       "rest-exercise", "postural"}
    assert t3["rsa-increase"] == ("Esa", "Vusv", "Vtotal", "lambda_rvf")
    assert len(t3["rsa-decrease"]) == 17 and len(t3["rpa-increase"]) == 13


def test_patient_parameters_file_round_trips(tmp_path):
    from vadlab.cohort.patients import PatientParameterSets
    lists = sa.patient_parameter_lists(_fake_table())
    assert lists == {"s1": ["Esa", "Tc", "Vtotal"], "s2": []}
    path = sa.write_patient_parameters(tmp_path / "patient_parameters.toml", lists, 0.15,
                                       "unit test")
    sets = PatientParameterSets.from_toml(path)
    assert sets.for_scenario("s1") == ("Esa", "Tc", "Vtotal")
    assert sets.for_scenario("s2") == ()
    assert sets.spread == 0.15 and sets.source == "unit test"
    assert "no parameter reached" in path.read_text().lower()

"""``vadlab sensitivity``: bad input (exit 2) and tiny real analyses on a short protocol."""

import tomllib

import numpy as np
import pandas as pd
import pytest

from vadlab.cli import main
from vadlab.scenarios.protocol import Protocol
from vadlab.workflows import sensitivity as sa

SHORT = Protocol(controller_start_s=20.0, scenario_onset_s=30.0, duration_s=45.0)


@pytest.fixture()
def short_protocol(tmp_path):
    path = tmp_path / "protocol.toml"
    path.write_text("controller_start_s = 20.0\nscenario_onset_s = 30.0\nduration_s = 45.0\n")
    return str(path)


@pytest.mark.parametrize("argv, message", [
    (["--method", "fast"], "method: unknown method 'fast'"),
    (["--parameters", "Vtotal,Foo"], "parameters: unknown parameter 'Foo'"),
    (["--perturbation", "0"], "perturbation: must be in (0, 1)"),
    (["--perturbation", "1.0"], "perturbation: must be in (0, 1)"),
    (["--perturbation", "-0.2"], "perturbation: must be in (0, 1)"),
    (["--perturbation", "twenty"], "perturbation: must be a number"),
    (["--method", "sobol", "--samples", "100"], "samples: Sobol N must be a power of 2"),
    (["--method", "sobol", "--samples", "0"], "samples: Sobol needs a positive"),
    (["--method", "sobol", "--samples", "-4"], "samples: Sobol needs a positive"),
    (["--method", "morris", "--samples", "1"], "samples: Morris needs at least 2"),
    (["--method", "morris", "--levels", "5"], "levels: Morris num_levels must be an even"),
    (["--method", "oat", "--samples", "10"], "samples: --method oat takes no sample count"),
    (["--scenario", "rpa-sideways"], "scenarios: unknown scenario 'rpa-sideways'"),
    (["--pid-gains", "best"], "pid-gains: must be one of tuned, paper, paper-ideal, clinical, got 'best'"),
    (["--workers", "0"], "workers: must be a positive integer"),
    (["--protocol", "/nonexistent/protocol.toml"], "protocol: file"),
    (["--scheduler", "localhost:8786"], "scheduler: expected an address like tcp://"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    code = main(["sensitivity", *argv, "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1
    assert err.startswith("vadlab: error: ")
    assert message in err
    assert not out.exists()                        # nothing written before validation


def test_bad_protocol_field_is_rejected(tmp_path, capsys):
    path = tmp_path / "p.toml"
    path.write_text("duration_s = 40.0\ncontroller_start_s = 50.0\n")
    assert main(["sensitivity", "--protocol", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "protocol.controller_start_s" in capsys.readouterr().err


def test_foreign_output_folder_is_refused(tmp_path, capsys, short_protocol):
    out = tmp_path / "data"
    out.mkdir()
    (out / "precious.txt").write_text("x")
    code = main(["sensitivity", "--scenario", "postural", "--parameters", "Vtotal",
                 "--protocol", short_protocol, "--workers", "1", "--out", str(out)])
    assert code == 2 and "not written by vadlab" in capsys.readouterr().err


def test_branched_runs_equal_separate_runs():
    options = sa.SensitivityOptions(scenarios=("rpa-increase", "rest-exercise", "postural"),
                                    parameters=("Vtotal",), protocol=SHORT)
    config = options.study_config()
    from vadlab.model.parameters import ParameterSet
    params = ParameterSet.preset("paper").scaled({"Vtotal": 0.9})
    branched = sa.simulate_scenarios(config, params, options.scenarios)
    separate = sa.simulate_scenarios_separately(config, params, options.scenarios)
    assert [r["status"] for r in branched] == ["ok"] * 3
    assert [r["sae_mmHg"] for r in branched] == [r["sae_mmHg"] for r in separate]
    assert len({r["sae_mmHg"] for r in branched}) == 3     # the scenarios do differ


def test_tiny_oat_via_cli(tmp_path, capsys, short_protocol):
    from vadlab.cohort.patients import PatientParameterSets
    out = tmp_path / "oat"
    code = main(["sensitivity", "--scenario", "rsa-increase", "--method", "oat",
                 "--parameters", "Vtotal,Rav", "--protocol", short_protocol,
                 "--workers", "1", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    df = pd.read_csv(out / "sensitivity.csv")
    assert list(df.columns[:6]) == list(sa.OAT_COLUMNS)
    assert list(df["parameter"]) == ["Rav", "Vtotal"] and set(df["scenario"]) == {"rsa-increase"}
    assert (df["status"] == "ok").all()
    assert np.isfinite(df[["s_plus", "s_minus", "s_sum"]].to_numpy()).all()
    assert (df["s_sum"] >= df["s_sum_signed"].abs() - 1e-12).all()
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 5
    # eq. (10) from the raw runs
    f0 = runs.loc[runs["parameter"].isna(), "sae_mmHg"].item()
    fp = runs.loc[(runs["parameter"] == "Vtotal") & (runs["factor"] > 1), "sae_mmHg"].item()
    s_plus = df.set_index("parameter").loc["Vtotal", "s_plus"]
    assert s_plus == pytest.approx((fp - f0) / f0 / 0.2)
    sets = PatientParameterSets.from_toml(out / "patient_parameters.toml")
    expected = tuple(df.loc[df["significant"], "parameter"])
    assert sets.for_scenario("rsa-increase") == tuple(
        p for p in ("Rav", "Vtotal") if p in expected)          # Table I order
    assert sets.spread == 0.2
    html = (out / "sensitivity.html").read_text()
    assert "data:image/png;base64," in html and "Table III" in html
    assert "http://" not in html and "https://" not in html    # self-contained
    assert (out / "heatmap.png").stat().st_size > 1000
    comparison = pd.read_csv(out / "comparison.csv")
    assert comparison.loc[0, "n_paper"] == 1                   # Table III: Vtotal of those two
    config = tomllib.loads((out / "config.toml").read_text())
    assert config["sensitivity"]["method"] == "oat"
    assert config["study"]["protocol"]["duration_s"] == 45.0
    assert config["study"]["controllers"] == ["pid"]
    # a second run into the same folder is allowed (it is ours)
    assert main(["sensitivity", "--scenario", "rsa-increase", "--parameters", "Rav",
                 "--protocol", short_protocol, "--workers", "1", "--out", str(out)]) == 0


def test_results_are_objects_not_module_state():
    """Two analyses in one process keep their own evaluations (no shared module lists)."""
    a = sa.run_oat(sa.SensitivityOptions(scenarios=("postural",), parameters=("Vtotal",),
                                         protocol=SHORT), workers=1, progress=False)
    b = sa.run_oat(sa.SensitivityOptions(scenarios=("postural", "rsa-increase"),
                                         parameters=("Rav",), protocol=SHORT),
                   workers=1, progress=False)
    assert a.evaluation.sae.shape == (3, 1) and b.evaluation.sae.shape == (3, 2)
    assert a.evaluation.scenarios == ("postural",)
    assert a.method == "oat" and a.second_order is None
    assert a.pid_gains == sa.pid_gains_of(a.options.study_config())
    assert a.nominal_sae["postural"] == pytest.approx(b.nominal_sae["postural"])
    assert a.table.loc[0, "sae_nominal"] == a.nominal_sae["postural"]
    assert not hasattr(sa, "LAST_PID_GAINS") and not hasattr(sa, "LAST_JOB_CPU_S")


def test_tiny_morris_and_sobol(tmp_path, short_protocol):
    base = ["sensitivity", "--scenario", "postural,rpa-decrease", "--parameters",
            "Vtotal,Rav", "--protocol", short_protocol, "--workers", "2"]
    assert main([*base, "--method", "morris", "--samples", "2", "--out",
                 str(tmp_path / "m")]) == 0
    m = pd.read_csv(tmp_path / "m" / "morris.csv")
    assert list(m.columns[:9]) == list(sa.MORRIS_COLUMNS)
    assert len(m) == 4 and (m["trajectories_used"] == 2).all()
    assert len(pd.read_parquet(tmp_path / "m" / "runs.parquet")) == 2 * 3
    vt = m[m.parameter == "Vtotal"].set_index("scenario")
    assert (vt["mu_star"] > m[m.parameter == "Rav"].set_index("scenario")["mu_star"]).all()
    np.testing.assert_allclose(vt["s_equiv"], vt["mu_star"] / (0.2 * vt["sae_nominal"]))
    np.testing.assert_allclose(vt["mu_star_rel"], 1.0)          # the largest in each
    assert vt["significant"].all()
    assert (tmp_path / "m" / "patient_parameters.toml").exists()

    assert main([*base, "--method", "sobol", "--samples", "2", "--no-second-order",
                 "--out", str(tmp_path / "s")]) == 0
    s = pd.read_csv(tmp_path / "s" / "sobol.csv")
    assert list(s.columns[:7]) == list(sa.SOBOL_COLUMNS)
    assert len(pd.read_parquet(tmp_path / "s" / "runs.parquet")) == 2 * (2 + 2)


# --- the same analysis on a real Dask cluster (fixture `dask_cluster` in tests/conftest.py)

def test_morris_on_dask_equals_local(dask_cluster):
    options = sa.SensitivityOptions(method="morris", scenarios=("rsa-decrease", "postural"),
                                    parameters=("Esv", "Vusv", "Rav"), samples=2,
                                    protocol=SHORT)
    local = sa.run_morris(options, workers=1, progress=False)
    remote = sa.run_morris(options, scheduler=dask_cluster, progress=False)
    pd.testing.assert_frame_equal(local.table, remote.table)
    pd.testing.assert_frame_equal(local.runs, remote.runs)
    assert len(local.runs) == 2 * 4
    np.testing.assert_array_equal(local.evaluation.sae, remote.evaluation.sae)
    assert local.evaluation.pid_gains == remote.evaluation.pid_gains
    assert len(local.evaluation.pid_gains) == 1 and local.evaluation.jobs >= 1

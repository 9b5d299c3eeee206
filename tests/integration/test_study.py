"""The cohort study: determinism across workers, resume after SIGKILL, outputs, bad input."""

import base64
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from vadlab.cli import main
from vadlab.report.study_report import write_study_report
from vadlab.workflows.study.config import StudyConfig
from vadlab.workflows.study.study import run_study

SMALL = StudyConfig(patients=3, scenarios=("rsa-decrease", "postural"), chunk_patients=1)


def _results(path):
    # wall times live in timing.csv, so results.parquet compares whole
    return pd.read_parquet(Path(path) / "results.parquet")


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "w1"
    write_study_report(run_study(SMALL, out, workers=1, progress_stream=open(os.devnull, "w")))
    return out


def test_outputs_and_columns(one_worker):
    df = _results(one_worker)
    assert len(df) == 3 * 2 * 2
    for col in ("scenario", "patient", "controller", "sae_mmHg", "congestion_events",
                "suction_events", "simulated_s", "status", "param_Vtotal"):
        assert col in df.columns
    assert (df["status"] == "ok").all()
    assert (df["simulated_s"] == SMALL.protocol.duration_s).all()
    assert (df["sae_mmHg"] > 0).all()
    for name in ("wilcoxon.csv", "summary.csv", "report.html", "config.toml",
                 "fig5_sae_boxplots.png", "fig4_trace.png"):
        assert (one_worker / name).is_file(), name
    wil = pd.read_csv(one_worker / "wilcoxon.csv")
    assert list(wil.columns[:9]) == ["scenario", "n", "p_value", "p_signed_rank", "p_rank_sum",
                                     "mfac_sae_mean", "mfac_sae_std", "pid_sae_mean",
                                     "pid_sae_std"]
    html = (one_worker / "report.html").read_text()
    assert "data:image/png;base64," in html and "18\u202f814 ± 29\u202f346" in html


def test_report_embeds_the_figure_files_it_wrote(one_worker):
    # each figure is drawn once: the report's Fig. 4 and Fig. 5 are the PNG files' bytes
    html = (one_worker / "report.html").read_text()
    embedded = [base64.b64decode(m) for m in re.findall(r'data:image/png;base64,([^"]+)"', html)]
    for name in ("fig4_trace.png", "fig5_sae_boxplots.png"):
        assert (one_worker / name).read_bytes() in embedded, name
    assert len(embedded) == 3          # plus the comparison with the paper, drawn for the page


def test_same_seed_same_numbers_for_one_or_two_workers(one_worker, tmp_path):
    run_study(SMALL, tmp_path / "w2", workers=2, progress_stream=open(os.devnull, "w"))
    pd.testing.assert_frame_equal(_results(one_worker), _results(tmp_path / "w2"))


def test_patients_do_not_depend_on_cohort_size(one_worker, tmp_path):
    bigger = SMALL.with_changes(patients=4, scenarios=("postural",))
    run_study(bigger, tmp_path / "big", workers=1,
              progress_stream=open(os.devnull, "w"))
    a = _results(one_worker)
    b = _results(tmp_path / "big")
    a = a[a.scenario == "postural"].reset_index(drop=True)
    b = b[b.patient < 3].reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b)


def test_sigkill_then_resume_equals_uninterrupted(one_worker, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "vadlab", "study", "--patients", "3",
           "--scenarios", "rsa-decrease,postural", "--workers", "1", "--chunk-patients", "1",
           "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    parts = out / "parts"
    deadline = time.time() + 120
    while time.time() < deadline:
        if parts.is_dir() and len(list(parts.glob("*__*.parquet"))) >= 2:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    n_done = len(list(parts.glob("*__*.parquet")))
    assert 2 <= n_done < 6, "the kill should land mid-run"
    assert not (out / "results.parquet").exists()
    rc = main(["study", "--patients", "3", "--scenarios", "rsa-decrease,postural",
               "--workers", "1", "--chunk-patients", "1", "--resume", "--out", str(out)])
    assert rc == 0
    pd.testing.assert_frame_equal(_results(one_worker), _results(out))


def test_resume_against_a_different_configuration_is_refused(one_worker, capsys):
    before = (one_worker / "results.parquet").read_bytes()
    rc = main(["study", "--patients", "3", "--scenarios", "rsa-decrease,postural", "--seed", "2",
               "--chunk-patients", "1", "--resume", "--out", str(one_worker)])
    err = capsys.readouterr().err
    assert rc == 2 and "configuration differs" in err and err.count("\n") == 1
    assert (one_worker / "results.parquet").read_bytes() == before


def test_existing_study_is_not_overwritten_without_resume(one_worker, capsys):
    rc = main(["study", "--patients", "3", "--scenarios", "rsa-decrease,postural",
               "--chunk-patients", "1", "--out", str(one_worker)])
    assert rc == 2 and "--resume" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--scenarios", "nope"], "unknown scenario 'nope'"),
    (["--controllers", "mfac,fuzzy"], "unknown controller 'fuzzy'"),
    (["--patients", "0"], "patients: must be a positive integer"),
    (["--patients", "many"], "patients: must be a positive integer"),
    (["--pid-gains", "best"], "pid-gains"),
    (["--noise-variance", "-1"], "noise-variance"),
    (["--scheduler", "tcp://127.0.0.1:9"], "scheduler: cannot reach"),
    (["--update", "sometimes"], "protocol.update"),
])
def test_bad_input_one_line_exit_2(tmp_path, capsys, args, message):
    out = tmp_path / "o"
    rc = main(["study", "--out", str(out), *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists() or not (out / "results.parquet").exists()


def test_foreign_out_folder_is_refused_and_kept(tmp_path, capsys):
    foreign = tmp_path / "thesis"
    foreign.mkdir()
    (foreign / "chapter1.tex").write_text("precious")
    rc = main(["study", "--patients", "1", "--scenarios", "postural", "--out", str(foreign)])
    assert rc == 2 and "not written by vadlab" in capsys.readouterr().err
    assert sorted(p.name for p in foreign.iterdir()) == ["chapter1.tex"]
    assert (foreign / "chapter1.tex").read_text() == "precious"
    rc = main(["study", "--patients", "1", "--scenarios", "postural", "--resume",
               "--out", str(foreign)])
    assert rc == 2
    assert sorted(p.name for p in foreign.iterdir()) == ["chapter1.tex"]

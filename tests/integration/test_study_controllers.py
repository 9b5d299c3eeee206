"""User controllers in the study: import paths, installed plug-ins, N controllers vs a reference."""

import sys
import textwrap
import tomllib

import pandas as pd
import pytest

from vadlab.cli import main
from vadlab.control import load_controller_presets, registry
from vadlab.report.study_report import safe_name

#: the shipped tuned PID gains (controllers.toml), written into the user's module below
_TUNED = load_controller_presets()["pid"]

USER_MODULE = textwrap.dedent('''
    """Controllers written as a user would, in a module of their own."""
    import math


    class PythonPID:
        """The built-in PID law (tuned gains, back-calculation anti-windup) in Python."""

        rate = "sample"

        def __init__(self, kp=KP, ki=KI, kd=KD, tf=0.01):
            self.kp, self.ki, self.kd, self.tf = kp, ki, kd, tf

        def reset(self, context):
            self.dt = context.update_interval_s
            self.lo, self.hi = 1800.0, 3000.0
            self.u0 = context.speed_rpm
            ti = self.kp / self.ki
            self.aw = -math.expm1(-self.dt / math.sqrt(ti * self.kd / self.kp))
            self.k = 0

        def update(self, obs):
            y, r = -obs.lvedp_mmHg, -obs.setpoint_mmHg
            if not (math.isfinite(y) and math.isfinite(r)):
                return obs.speed_command_rpm
            e = r - y
            p = self.kp * e
            if self.k == 0:
                d, i = 0.0, self.u0 - p
            else:
                d = self.tf / (self.tf + self.dt) * self.d - self.kd / (self.tf + self.dt) * (y - self.y)
                i = self.i
            v = p + i + d
            u = min(max(v, self.lo), self.hi)
            self.i = i + self.ki * self.dt * e + self.aw * (u - v)
            self.y, self.d, self.k = y, d, self.k + 1
            return u


    class PropLVEDP:
        """Speed proportional to the LVEDP error, once per detection."""

        rate = "detection"

        def reset(self, context):
            self.u0 = context.speed_rpm

        def update(self, obs):
            return self.u0 + 80.0 * (obs.lvedp_mmHg - obs.setpoint_mmHg)
''').replace("KP", repr(_TUNED["kp"])).replace("KI", repr(_TUNED["ki"])).replace("KD", repr(_TUNED["kd"]))


@pytest.fixture()
def user_module(tmp_path, monkeypatch):
    """``usercontrollers`` importable from a folder on sys.path (as a user's package is)."""
    folder = tmp_path / "site"
    folder.mkdir()
    (folder / "usercontrollers.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.delitem(sys.modules, "usercontrollers", raising=False)
    return folder


@pytest.fixture()
def installed_plugin(user_module):
    """A fake installed distribution whose entry point names a controller
    (``[vadlab.controllers] prop-lvedp = usercontrollers:PropLVEDP``)."""
    info = user_module / "vadlab_fake_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: vadlab-fake-plugin\n"
                                   "Version: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[vadlab.controllers]\nprop-lvedp = usercontrollers:PropLVEDP\n"
        "broken = usercontrollers:DoesNotExist\n")
    return user_module


def test_cli_study_with_an_import_path_and_three_controllers(user_module, tmp_path, capsys):
    out = tmp_path / "study"
    user = "usercontrollers:PythonPID"
    # table-v-fit: the patient whose tuned PID (registry "pid") the user's twin copies
    code = main(["study", "--preset", "table-v-fit", "--patients", "3", "--scenarios",
                 "postural", "--controllers", f"mfac,pid,{user}", "--reference", "mfac",
                 "--workers", "1", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    df = pd.read_parquet(out / "results.parquet")
    assert sorted(set(df["controller"])) == sorted(["mfac", "pid", user])
    assert (df["status"] == "ok").all() and len(df) == 3 * 3
    sae = df.pivot(index="patient", columns="controller", values="sae_mmHg")
    # the user's Python twin of the built-in PID gives the built-in's SAE on every patient
    pd.testing.assert_series_equal(sae[user], sae["pid"], check_names=False, rtol=1e-9)
    assert not sae["mfac"].equals(sae["pid"])
    # pairwise Wilcoxon tests against the named reference
    vs_pid = pd.read_csv(out / "wilcoxon_pid_vs_mfac.csv")
    vs_user = pd.read_csv(out / f"wilcoxon_{safe_name(user)}_vs_mfac.csv")
    assert vs_pid.loc[0, "n"] == 3
    assert vs_user["p_value"].tolist() == pytest.approx(vs_pid["p_value"].tolist())
    assert not (out / "wilcoxon_mfac_vs_mfac.csv").exists()
    config = tomllib.loads((out / "config.toml").read_text())
    assert config["study"]["reference"] == "mfac"
    html = (out / "report.html").read_text()
    assert f"{user} vs mfac" in html and "pid vs mfac" in html
    assert "--reference mfac" in html                     # the rerun command keeps it


def test_reference_must_be_one_of_the_controllers(tmp_path, capsys):
    code = main(["study", "--controllers", "mfac,pid", "--reference", "constant",
                 "--out", str(tmp_path / "s")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "reference: 'constant' is not one of the controllers" in err
    assert not (tmp_path / "s").exists()


def test_an_installed_plugin_is_a_controller_name(installed_plugin, tmp_path, capsys):
    assert "prop-lvedp" in registry.plugin_names()
    assert "prop-lvedp" in registry.available()
    ctrl = registry.create("prop-lvedp")
    assert type(ctrl).__name__ == "PropLVEDP" and ctrl.name == "prop-lvedp"
    out = tmp_path / "study"
    code = main(["study", "--patients", "2", "--scenarios", "postural", "--controllers",
                 "prop-lvedp,usercontrollers:PropLVEDP,pid", "--workers", "1",
                 "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    df = pd.read_parquet(out / "results.parquet")
    assert (df["status"] == "ok").all()
    sae = df.pivot(index="patient", columns="controller", values="sae_mmHg")
    # the entry point loads the same class as its import path: same numbers
    pd.testing.assert_series_equal(sae["prop-lvedp"], sae["usercontrollers:PropLVEDP"],
                                   check_names=False, check_exact=True)
    assert (out / "wilcoxon_prop-lvedp_vs_pid.csv").is_file()     # default reference: pid


def test_a_broken_plugin_is_one_line(installed_plugin, tmp_path, capsys):
    code = main(["study", "--controllers", "broken,pid", "--out", str(tmp_path / "s")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "plug-in 'broken' failed to load" in err


def test_an_unknown_import_path_is_one_line(user_module, tmp_path, capsys):
    code = main(["study", "--controllers", "mfac,usercontrollers:Nope",
                 "--out", str(tmp_path / "s")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "has no attribute 'Nope'" in err

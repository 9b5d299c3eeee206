"""PID and MFAC tuned by the same procedure (paper section II.E, issue #9)."""

import numpy as np
import pytest

from vadlab.cli import main
from vadlab.control import load_controller_presets, make_controller
from vadlab.control.protocol import ControllerContext
from vadlab.workflows.controller_tuning import tune_controller


@pytest.mark.parametrize("controller", ["pid", "mfac"])
def test_tuning_improves_on_the_paper_values_and_writes_a_preset(tmp_path, controller):
    out = tmp_path / "tuned.toml"
    res = tune_controller(controller, patients=1, scenario="rest-exercise", seed=1001,
                          out=out, max_evaluations=8, max_extensions=0)
    assert res["evaluations"] >= 8
    # the search never returns worse than where it started (the paper's values)
    assert res["training"]["objective"] <= res["paper_training"]["objective"]
    assert res["training"]["objective"] == pytest.approx(
        res["training"]["sae_mmHg"] + res["training"]["speed_variation_rpm"])
    presets = load_controller_presets(out)
    (name, entry), = presets.items()
    assert name == ("pid" if controller == "pid" else "mfac-tuned")   # the entry it tunes
    assert "vadlab tune-" in entry["provenance"] and "--seed 1001" in entry["provenance"]
    assert "--max-evaluations 8 " in entry["provenance"]  # the command reproduces the run
    assert "speed total variation" in entry["provenance"]
    assert not {"u0", "u_min", "u_max"} & set(entry)     # the loop's, not the tuning's
    ctrl = make_controller(name, dt=0.005,
                           **{k: v for k, v in entry.items() if k not in ("kind", "provenance")})
    ctrl.reset(ControllerContext(fs=200.0, speed_rpm=2400.0, speed_min_rpm=1800.0,
                                 speed_max_rpm=3000.0, setpoint_mmHg=7.0, heart_period_s=1.0,
                                 update_interval_s=0.005))
    assert ctrl.step(8.0, 7.0) >= 2400.0   # LVEDP above target: speed up (direction -1)


def test_shipped_tuned_presets_record_their_command():
    presets = load_controller_presets()
    for name in ("pid", "mfac-tuned", "pid-clinical", "mfac-clinical"):
        assert "Command: vadlab tune-" in presets[name]["provenance"]
    for name in ("pid-clinical", "mfac-clinical"):      # tuned on the clinical cohort
        assert "preset clinical" in presets[name]["provenance"]
        assert "--preset clinical " in presets[name]["provenance"]


def test_tune_pid_bad_input(tmp_path, capsys):
    assert main(["tune-pid", "--patients", "0", "--out", str(tmp_path / "g.toml")]) == 2
    assert "patients" in capsys.readouterr().err
    assert main(["tune-pid", "--scenario", "nope", "--out", str(tmp_path / "g.toml")]) == 2
    assert "unknown scenario" in capsys.readouterr().err


def test_a_bound_the_optimum_sits_on_is_moved_out(monkeypatch):
    """When the best point lies on a bound the search widens it and goes on."""
    from vadlab.workflows import controller_tuning as ct

    class FakeTraining:
        runs = [None]
        config = ct.StudyConfig()
        protocol = config.protocol

        def __init__(self, *a, **k):
            pass

        def cost(self, controller, speed_weight, **values):
            # minimum far above the kp bound of 10^3.5
            j = (np.log10(values["kp"]) - 4.2) ** 2 + np.log10(values["ki"]) ** 2 \
                + np.log10(values["kd"]) ** 2
            return {"sae_mmHg": j, "speed_variation_rpm": 0.0, "objective": j}

    monkeypatch.setattr(ct, "TrainingSet", FakeTraining)
    res = ct.tune_controller("pid", patients=1, scenario="postural", max_evaluations=200)
    assert res["bound_extensions"] >= 1 and res["log10_bounds"]["kp"][1] >= 4.5
    assert res["kp"] == pytest.approx(10 ** 4.2, rel=0.1)
    assert res["bounds_active"] == []


def test_the_recorded_command_names_a_preset_other_than_the_studys():
    from vadlab.model.parameters import nominal_patient
    from vadlab.workflows.controller_tuning import _preset_option

    own = nominal_patient("table-v-fit").pump.name
    assert _preset_option({"preset": "table-v-fit", "pump": own}) == "--preset table-v-fit "
    # the study's default patient (clinical) on its own pump: nothing to name
    assert _preset_option({"preset": "clinical",
                           "pump": nominal_patient("clinical").pump.name}) == ""
    other = "heartmate3" if own != "heartmate3" else "ventrassist"
    assert _preset_option({"preset": "table-v-fit", "pump": other}) == \
        f"--preset table-v-fit --pump {other} "


def test_tune_pid_takes_the_preset_it_trains_on(tmp_path, capsys):
    assert main(["tune-pid", "--preset", "no-such-patient", "--out",
                 str(tmp_path / "g.toml")]) == 2
    assert "no-such-patient" in capsys.readouterr().err

"""``tuned`` means the tuning of the study's own patient (controllers.toml's ``tuned_on``),
and the default patient is ``clinical`` (issue 20)."""

import pytest

from vadlab.control.registry import settings_of, tuned_alias
from vadlab.errors import InputError
from vadlab.model.parameters import DEFAULT_PRESET
from vadlab.workflows.compare import CompareConfig, tuned_settings
from vadlab.workflows.study.config import StudyConfig


def test_the_default_study_runs_the_pid_tuned_on_the_default_patient():
    assert DEFAULT_PRESET == "clinical" and StudyConfig().preset == "clinical"
    assert StudyConfig().controller_preset("pid") == "pid-clinical"
    assert StudyConfig().controller_preset("mfac") == "mfac"          # the paper's values
    assert StudyConfig(mfac_values="tuned").controller_preset("mfac") == "mfac-clinical"


@pytest.mark.parametrize("preset", ["table-v-fit", "lvad"])
def test_table_v_fit_and_its_old_name_run_their_own_tuning(preset):
    config = StudyConfig(preset=preset)
    assert config.controller_preset("pid") == "pid"
    assert StudyConfig(preset=preset, mfac_values="tuned").controller_preset("mfac") == \
        "mfac-tuned"


def test_a_preset_without_a_tuning_of_its_own_and_named_gains_are_unchanged():
    assert StudyConfig(preset="hf").controller_preset("pid") == "pid"
    assert StudyConfig(pid_gains="paper").controller_preset("pid") == "pid-paper"
    assert StudyConfig(preset="table-v-fit", pid_gains="clinical").controller_preset("pid") \
        == "pid-clinical"
    assert tuned_alias("pid_gains", "paper", "clinical") == "pid-paper"
    with pytest.raises(InputError, match="pid-gains"):
        StudyConfig(pid_gains="nosuch")


def test_the_benchmark_runs_its_pid_with_the_tuning_of_its_patient():
    assert tuned_settings(CompareConfig()) == {"pid": settings_of("pid-clinical")}
    assert tuned_settings(CompareConfig(preset="table-v-fit")) == {}
    assert tuned_settings(CompareConfig(controllers=("constant", "mfac"))) == {}

"""``--paper``: the paper's reading in one switch, from one data file shared by the commands'
printout and docs/assumptions.md."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from vadlab.model.parameters import ParameterSet

import vadlab as vl
from vadlab.cli.main import build_parser
from vadlab.cli.common import explicit_options
from vadlab.cli.sensitivity import options_from_args
from vadlab.cli.study import config_from_args, print_paper_reading
from vadlab.errors import InputError
from vadlab.workflows import paper
from vadlab.workflows.study.config import StudyConfig

DOCS = Path(__file__).resolve().parents[2] / "docs"


def _parse(argv):
    args = build_parser().parse_args(argv)
    if getattr(args, "paper", False):
        args.given_options = explicit_options(build_parser(), argv)
    return args


def test_docs_assumptions_table_is_the_data_files():
    spec = importlib.util.spec_from_file_location("make_assumptions",
                                                  DOCS / "make_assumptions.py")
    make = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make)
    page = (DOCS / "assumptions.md").read_text(encoding="utf-8")
    assert make.updated(page) == page, "run python docs/make_assumptions.py"
    assert paper.markdown_table() in page


def test_study_paper_sets_the_printed_values_and_keeps_the_given_options():
    config = config_from_args(_parse(["study", "--paper", "--out", "x"]))
    assert config.pid_gains == "paper" and config.mfac_values == "paper"
    assert config.patients == 100 and config.preset == "table-v-fit" and config.seed == 1
    assert config.controllers == ("mfac", "pid") and config.cohort == "accepted"
    assert config.protocol.duration_s == 250.0
    # the paper's 2400 rpm and 1800-3000 rpm are its pump's: the preset's VentrAssist gives them
    speeds = config.protocol.for_pump(ParameterSet.preset(config.preset))
    assert (speeds.initial_speed_rpm, speeds.speed_min_rpm, speeds.speed_max_rpm) == (
        2400.0, 1800.0, 3000.0)
    # options given beside --paper win over it
    config = config_from_args(_parse(["study", "--paper", "--patients", "3", "--pid-gains",
                                      "tuned", "--duration", "300", "--out", "x"]))
    assert (config.patients, config.pid_gains, config.protocol.duration_s) == (3, "tuned", 300)
    assert config.mfac_values == "paper"
    # without --paper nothing changes
    assert config_from_args(_parse(["study", "--out", "x"])) == StudyConfig()


def test_sensitivity_paper_runs_the_printed_pid_unless_told_otherwise():
    assert options_from_args(_parse(["sensitivity", "--paper", "--out", "x"])).pid_gains == "paper"
    given = _parse(["sensitivity", "--paper", "--pid-gains", "tuned", "--out", "x"])
    assert "pid_gains" in given.given_options
    assert options_from_args(given).pid_gains == "tuned"       # given equal to the default
    assert options_from_args(_parse(["sensitivity", "--out", "x"])).pid_gains == "tuned"


def test_every_setting_is_a_field_of_its_command():
    for command in ("study", "robustness"):
        config = paper.apply(StudyConfig(), command)
        assert isinstance(config, StudyConfig)
    names = set(options_from_args(_parse(["sensitivity", "--out", "x"])).__dataclass_fields__)
    assert set(paper.settings("sensitivity")) <= names
    dests = set(vars(_parse(["detect-eval", "--out", "x"])))
    assert set(paper.settings("detect-eval")) <= dests
    with pytest.raises(InputError, match="--paper is for study"):
        paper.settings("compare")


def test_the_printout_lists_every_unstated_choice_with_its_value():
    text = "\n".join(paper.unstated_lines("study"))
    rows = paper.unstated("study")
    assert rows and all(not r.stated for r in rows)
    assert f"does not specify {len(rows)} things" in text
    for r in rows:
        assert f"- {r.topic} (" in text
    assert "run length (--duration): 250 s" in text
    assert "nominal patient (--preset): table-v-fit" in text
    assert not any(r.topic == "PID gains" for r in rows)       # printed by the paper


def test_an_option_given_beside_paper_is_printed_as_given_not_as_the_reading():
    text = "\n".join(paper.unstated_lines("study", given={"preset"}))
    assert "nominal patient (--preset): as given on the command line" in text
    assert "run length (--duration): 250 s" in text            # the others unchanged



def test_study_paper_with_a_preset_prints_the_preset_as_given(capsys):
    argv = ["study", "--paper", "--preset", "clinical", "--out", "x"]
    parser = build_parser()
    args = parser.parse_args(argv)
    args.given_options = explicit_options(parser, argv)
    print_paper_reading(args, "study")
    out = capsys.readouterr().out
    assert "nominal patient (--preset): as given on the command line" in out
    assert "nominal patient (--preset): lvad" not in out


def test_the_api_study_paper_with_a_preset_prints_the_preset_as_given():
    study = vl.Study(paper=True, preset="clinical", patients=4)
    text = "\n".join(paper.unstated_lines("study", given=study._given))
    assert "nominal patient (--preset): as given on the command line" in text


def test_api_study_paper():
    study = vl.Study(paper=True, patients=4)
    assert study.config.pid_gains == "paper" and study.config.patients == 4
    assert study.config.controllers == ("mfac", "pid")
    assert vl.Study(paper=True, pid_gains="tuned").config.pid_gains == "tuned"
    assert vl.Study().config == StudyConfig()
    with pytest.raises(InputError, match="paper: must be True or False"):
        vl.Study(paper="yes")

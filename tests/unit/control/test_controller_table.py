"""One table of controllers (vadlab/data/controllers.toml): one name per controller from the
command line to the kernel, every other view of the controllers derived from it, and no speed
in the controllers' code or data (the pump's range comes through the loop)."""

import ast
import re
import tomllib
from pathlib import Path

import pytest

from vadlab.control import kernels as K
from vadlab.control import presets, registry
from vadlab.control.controllers import MFAC_FORMS
from vadlab.errors import InputError
from vadlab.pumps import PUMPS
from vadlab.report import figures
from vadlab.workflows import controller_tuning as tuning
from vadlab.workflows.study import config as study_config

SRC = Path(presets.__file__).resolve().parents[1]

#: The names users type and results files hold: they must not change.
NAMES = ("constant", "mfac", "pid", "pid-paper", "pid-paper-ideal", "mfac-pfdl", "mfac-ffdl",
         "mfac-tuned", "starling-preload", "starling-ir", "starling-linear", "pulsatility",
         "dp-aorta-atrium", "dp-pump", "lap", "suction-avoiding", "pid-clinical",
         "mfac-clinical")


def test_the_table_is_keyed_by_the_registry_names():
    assert set(registry.BUILT_IN) == set(NAMES)
    assert set(presets.load_controller_presets()) == set(NAMES)
    for name in NAMES:
        c = registry.create(name)
        assert c.name == name and type(c) is presets.CLASSES[presets.entry(name)["kind"]]


def test_kinds_are_the_kernel_constants_own_names():
    """The table's kind of a controller, its class's kernel kind and the KIND_* constant
    are one spelling (kernels.KIND_NAMES, derived from the constants)."""
    constants = {**vars(K), **vars(K._field)}
    for value, name in K.KIND_NAMES.items():
        assert constants["KIND_" + name.upper()] == value
    assert set(presets.CLASSES) == set(K.KIND_NAMES.values())
    for kind, cls in presets.CLASSES.items():
        assert K.KIND_NAMES[cls.kernel_kind] == kind
    for name in NAMES:
        c = registry.create(name)
        assert K.KIND_NAMES[c.kind] == presets.entry(name)["kind"]
    assert K.KIND_NAMES[K.KIND_MFAC_PFDL] == presets.entry("mfac-pfdl")["kind"] == "mfac_pfdl"


def test_every_other_view_is_derived_from_the_table():
    table = presets.load_controller_presets()
    assert registry.BENCHMARK_CONTROLLERS == (
        "constant", "mfac", "pid", "starling-preload", "starling-ir", "starling-linear",
        "pulsatility", "dp-aorta-atrium", "dp-pump", "lap", "suction-avoiding")
    assert registry.BENCHMARK_CONTROLLERS == tuple(n for n, e in table.items() if e.get("benchmark"))
    assert study_config.PID_GAIN_SETS == {"tuned": "pid", "paper": "pid-paper",
                                          "paper-ideal": "pid-paper-ideal",
                                          "clinical": "pid-clinical"}
    assert study_config.MFAC_VALUE_SETS == {"paper": "mfac", "tuned": "mfac-tuned",
                                            "clinical": "mfac-clinical"}
    assert set(study_config.MFAC_KINDS) == {"mfac", "mfac-pfdl", "mfac-ffdl", "mfac-tuned",
                                            "mfac-clinical"}
    assert all(type(registry.create(n)) in MFAC_FORMS for n in study_config.MFAC_KINDS)
    assert figures.controller_style("mfac") == {"color": "tab:red", "linestyle": "-",
                                                "label": "MFAC"}
    assert figures.controller_style("pid")["linestyle"] == "-."
    assert tuning.PAPER_GAINS == (133.09, 17.17, 10.21)
    pid, mfac = tuning.TUNABLE["pid"], tuning.TUNABLE["mfac"]
    assert (pid["preset"], pid["registry"], pid["settings"]) == ("pid", "pid-paper",
                                                                  ("kp", "ki", "kd"))
    assert pid["fixed"] == {"kind": "pid", "direction": -1, "derivative_filter_tau": 0.01,
                            "antiwindup": "back-calculation"}
    assert (mfac["preset"], mfac["registry"]) == ("mfac-tuned", "mfac")
    assert mfac["paper"] == {"lam": 0.1, "phi0": 0.001, "mu": 0.1}
    assert mfac["log_bounds"] == ((-5.0, 2.0), (-3.5, 1.0), (-5.0, 2.0))


def _string_constants(path):
    """The string constants of a module's code (docstrings left out)."""
    tree = ast.parse(path.read_text())
    docstrings = {id(node.body[0].value) for node in ast.walk(tree)
                  if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef))
                  and node.body and isinstance(node.body[0], ast.Expr)
                  and isinstance(node.body[0].value, ast.Constant)}
    return {node.value for node in ast.walk(tree) if isinstance(node, ast.Constant)
            and isinstance(node.value, str) and id(node) not in docstrings}


def test_no_other_table_of_controller_names_in_the_code():
    """The readers of the table hold no controller name of their own (a name other than the
    study's labels "mfac" and "pid" in their code would be a second table), nor an old one."""
    former = {e["formerly"] for e in presets.load_controller_presets().values()
              if "formerly" in e}
    for rel in ("control/registry.py", "control/presets.py", "workflows/study/config.py",
                "workflows/study/runner.py", "workflows/controller_tuning.py",
                "report/figures.py", "report/study_report.py",
                "workflows/sensitivity/options.py", "api.py"):
        strings = _string_constants(SRC / rel)
        assert not (strings & (set(NAMES) - {"mfac", "pid", "constant"})), rel
        assert not (strings & (former - set(NAMES))), rel


def test_no_speed_in_the_controllers_code_or_data():
    """The speed range and the nominal speed are the pump's; a controller gets them from
    the loop.  No rpm value of a pump in the controllers' code, their table, the tuning or
    the controller benchmark (the tests and the pumps' own files hold them)."""
    rpm = {f"{v:g}" for p in PUMPS.names() for v in (PUMPS.get(p).speed_min_rpm,
                                                    PUMPS.get(p).nominal_speed_rpm,
                                                    PUMPS.get(p).speed_max_rpm)}
    literal = re.compile(r"(?<![\w.])(" + "|".join(sorted(rpm)) + r")(\.0*)?(?![\w.])")
    files = [*sorted((SRC / "control").rglob("*.py")), SRC / "data" / "controllers.toml",
             SRC / "workflows" / "controller_tuning.py", SRC / "workflows" / "bench.py",
             SRC / "api.py"]
    found = [f"{f.relative_to(SRC)}:{i}: {line.strip()}" for f in files
             for i, line in enumerate(f.read_text().splitlines(), 1) if literal.search(line)]
    assert found == []


def test_a_tuned_file_of_an_older_vadlab_is_read_under_todays_name(tmp_path):
    old = tmp_path / "pid_tuned.toml"
    old.write_text('[pid_tuned]\nkind = "pid"\nprovenance = "vadlab tune-pid on 2026-12-16: '
                   'Nelder-Mead"\nkp = 86.0\nki = 416.0\nkd = 0.45\nu0 = 2400.0\n'
                   'u_min = 1800.0\nu_max = 3000.0\ndirection = -1\n')
    (name, entry), = presets.load_controller_presets(old).items()
    assert name == "pid" and entry["kp"] == 86.0
    # what it fixed is kept as given: such a file runs as it did
    c = presets.make_controller(name, 0.005, **presets.settings(entry))
    assert (c.u, c.settings["u_max"]) == (2400.0, 3000.0)
    assert tuning.check_tuning_out(old) == old          # tune-pid may overwrite it
    both = tmp_path / "both.toml"
    both.write_text(old.read_text() + old.read_text().replace("[pid_tuned]", "[pid]"))
    with pytest.raises(InputError, match=r"\[pid_tuned\] and \[pid\] are the same controller"):
        presets.load_controller_presets(both)


@pytest.mark.parametrize("text, field", [
    ('[x]\nkind = "pid"\nprovenance = "a"\nbenchmark = "yes"\n', r"\[x\]\.benchmark"),
    ('[x]\nkind = "pid"\nprovenance = "a"\nstyle = { color = "red" }\n', r"\[x\]\.style"),
    ('[x]\nkind = "pid"\nprovenance = "a"\npid_gains = "p"\n[y]\nkind = "pid"\n'
     'provenance = "a"\npid_gains = "p"\n', r"\[y\]\.pid_gains"),
    ('[x]\nkind = "pid"\nprovenance = "a"\n[x.tuning]\ncommand = "tune-pid"\nstart = "x"\n'
     'settings = ["kp"]\nlog10_bounds = [[1.0, 0.0]]\nmethod = "m"\n', r"\[x\.tuning\]\.log10"),
    ('[x]\nkind = "pid"\nprovenance = "a"\n[x.tuning]\ncommand = "tune-pid"\nstart = "mfac"\n'
     'settings = ["kp"]\nlog10_bounds = [[0.0, 1.0]]\nmethod = "m"\n', r"\[x\.tuning\]\.start"),
])
def test_a_malformed_attribute_is_one_line_naming_it(tmp_path, text, field):
    f = tmp_path / "c.toml"
    f.write_text(text)
    with pytest.raises(InputError, match=field) as err:
        presets.load_controller_presets(f)
    assert "\n" not in str(err.value)


def test_the_packaged_table_reads_as_toml_in_its_order():
    text = (SRC / "data" / "controllers.toml").read_text()
    assert tuple(tomllib.loads(text)) == registry.BUILT_IN

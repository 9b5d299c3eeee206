"""The block registries: built-ins by name, plug-ins by entry point, one-line errors that
name the block and what is wrong (unknown name, a plug-in that fails to load, not a block)."""

from __future__ import annotations

from importlib import metadata

import pytest

from vadlab.blocks.base import Pump
from vadlab.cli import main
from vadlab.circulation import MODELS
from vadlab.errors import InputError
from vadlab.preload import PRELOAD_SOURCES
import vadlab.pumps as PUMPS_PACKAGE
from vadlab.pumps import PUMPS


class _EntryPoint:
    """A stand-in for an installed entry point."""

    def __init__(self, name, group, target):
        self.name, self.group, self._target = name, group, target

    def load(self):
        if isinstance(self._target, Exception):
            raise self._target
        return self._target


@pytest.fixture
def plugins(monkeypatch):
    """Install fake entry points: ``plugins[group] = [(name, target), ...]``."""
    installed: dict[str, list] = {}
    real = metadata.entry_points

    def entry_points(group=None, **kw):
        if group in installed:
            return [_EntryPoint(n, group, t) for n, t in installed[group]]
        return real(group=group, **kw)

    monkeypatch.setattr(metadata, "entry_points", entry_points)
    for registry in (PUMPS, MODELS, PRELOAD_SOURCES):
        monkeypatch.setattr(registry, "_loaded", {})
    return installed


def test_the_shipped_blocks_are_registered_and_valid():
    assert PUMPS.get("ventrassist").name == "ventrassist"
    assert MODELS.get("lim2010").name == "lim2010"
    assert PRELOAD_SOURCES.get("lvp-detector").name == "lvp-detector"


def test_the_api_lists_the_blocks_without_hiding_their_packages():
    import vadlab as vl
    import vadlab.pumps.ventrassist as ventrassist   # failed while vl.pumps was a function
    assert ventrassist.VentrAssist.name in vl.pump_names() == PUMPS.names()
    assert vl.models() == MODELS.names()
    assert vl.preload_sources() == PRELOAD_SOURCES.names()
    assert vl.pumps is PUMPS_PACKAGE



@pytest.mark.parametrize("registry, kind", [(PUMPS, "pump"), (MODELS, "circulation model"),
                                            (PRELOAD_SOURCES, "preload source")])
def test_an_unknown_name_lists_the_known_ones(registry, kind):
    with pytest.raises(InputError, match=rf"^{kind}: unknown {kind} 'nosuch' \(choose from "):
        registry.get("nosuch")


def test_a_plug_in_that_fails_to_load_is_one_line_naming_it(plugins):
    plugins["vadlab.pumps"] = [("brokenpump", ImportError("No module named 'mypumps'"))]
    with pytest.raises(InputError, match="pump: plug-in 'brokenpump' failed to load "
                                         r"\(ImportError: No module named 'mypumps'\)"):
        PUMPS.get("brokenpump")


def test_a_plug_in_that_is_no_block_of_its_kind_is_refused(plugins):
    plugins["vadlab.pumps"] = [("notapump", dict)]
    with pytest.raises(InputError, match="pump: 'notapump' is not a pump block"):
        PUMPS.get("notapump")


def test_a_plug_in_pump_is_found_by_name(plugins):
    from vadlab.pumps.ventrassist import VentrAssist

    class Renamed(VentrAssist):
        name = "renamed"

    plugins["vadlab.pumps"] = [("renamed", Renamed)]
    assert "renamed" in PUMPS.names()
    assert PUMPS.get("renamed") is Renamed


def test_the_command_line_gives_exit_2_and_one_line(plugins, capsys):
    plugins["vadlab.pumps"] = [("brokenpump", RuntimeError("boom"))]
    assert main(["hemodynamics", "--pump", "nosuch"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pump: unknown pump 'nosuch'" in err
    assert main(["hemodynamics", "--pump", "brokenpump"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "plug-in 'brokenpump' failed to load (RuntimeError: boom)" in err
    assert "Traceback" not in err


def test_a_pump_with_its_speeds_out_of_order_is_refused():
    from vadlab.pumps.ventrassist import VentrAssist

    class Backwards(VentrAssist):      # the VentrAssist's equations, speeds out of order
        name = "backwards"
        speed_min_rpm, nominal_speed_rpm, speed_max_rpm, speed_limit_rpm = 3000, 2400, 1800, 4000

    with pytest.raises(InputError, match="pump 'backwards': needs 0 < speed_min_rpm"):
        PUMPS.get(Backwards)

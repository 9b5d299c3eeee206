"""The one table of controllers (``vadlab/data/controllers.toml``) and the factory.

Each entry is keyed by the controller's one name (``mfac``, ``pid``, ``mfac-pfdl``, ...: the
names the command line, the study, results files, figures and Python use) and carries
everything known about that controller: its algorithm (``kind``, the kernel's kind name),
its settings, its provenance and its attributes (benchmark membership, the study's gain-set
aliases, tuning, figure style; see the file's header).  Everything else -- the registry's
names, the benchmark, the study's PID gain sets and MFAC value sets, the tunable settings,
the figures' styles -- is read from here.
"""

import copy
import inspect
import numbers
import tomllib
from importlib import resources
from pathlib import Path

from vadlab.control import kernels as K
from vadlab.control.controllers import (
    MFAC,
    MFAC_FORMS,
    PID,
    ConstantSpeed,
    MFACFull,
    MFACPartial,
)
from vadlab.control.field import FIELD_CONTROLLERS
from vadlab.errors import InputError

#: The built-in controller classes (one per kernel algorithm).
BUILT_IN_CLASSES = (ConstantSpeed, MFAC, MFACPartial, MFACFull, PID, *FIELD_CONTROLLERS)

CLASSES = {K.KIND_NAMES[cls.kernel_kind]: cls for cls in BUILT_IN_CLASSES}
"""Class of every kind name (``kind`` of an entry), derived from the classes' kernel kinds."""

#: Attributes of an entry that describe it rather than configure the controller.
META_KEYS = ("kind", "provenance", "provisional", "formerly", "benchmark", "pid_gains",
             "mfac_values", "tuned_on", "style", "tuning")
#: The study's aliases: StudyConfig field -> what an entry's value of it names.
ALIAS_KEYS = ("pid_gains", "mfac_values")
_STYLE_KEYS = ("color", "linestyle", "label")
_TUNING_KEYS = ("command", "start", "settings", "log10_bounds", "method")
PACKAGED = "vadlab/data/controllers.toml"

_cache = {}


def _settings_of(cls):
    names = list(inspect.signature(cls.__init__).parameters)[1:]
    if cls is PID:
        names.remove("dt")
    return names


def settings(entry):
    """The settings of a table entry (its constructor arguments, attributes left out)."""
    return {k: v for k, v in entry.items() if k not in META_KEYS}


def _check_entry(where, name, entry):
    if not isinstance(entry, dict):
        raise InputError(f"{where}: [{name}] must be a table")
    kind = entry.get("kind")
    if kind not in CLASSES:
        raise InputError(f"{where}: [{name}].kind must be one of {sorted(CLASSES)}, got {kind!r}")
    if not isinstance(entry.get("provenance"), str) or not entry["provenance"].strip():
        raise InputError(f"{where}: [{name}].provenance is required (where the values come from)")
    allowed = set(_settings_of(CLASSES[kind]))
    for k in entry:
        if k not in allowed and k not in META_KEYS:
            raise InputError(f"{where}: [{name}].{k} is not a setting of kind {kind!r}")
    for k in ("provisional", "benchmark"):
        if k in entry and not isinstance(entry[k], bool):
            raise InputError(f"{where}: [{name}].{k} must be true or false, got {entry[k]!r}")
    for k in ("formerly", "tuned_on", *ALIAS_KEYS):
        if k in entry and (not isinstance(entry[k], str) or not entry[k]):
            raise InputError(f"{where}: [{name}].{k} must be a name, got {entry[k]!r}")
    style = entry.get("style")
    if style is not None and (not isinstance(style, dict) or set(style) != set(_STYLE_KEYS)
                              or not all(isinstance(v, str) for v in style.values())):
        raise InputError(f"{where}: [{name}].style must be a table of strings "
                         f"{', '.join(_STYLE_KEYS)}, got {style!r}")
    if "tuning" in entry:
        _check_tuning(where, name, entry)


def _check_tuning(where, name, entry):
    t = entry["tuning"]
    field = f"{where}: [{name}.tuning]"
    if not isinstance(t, dict) or set(t) != set(_TUNING_KEYS):
        raise InputError(f"{field} must have exactly {', '.join(_TUNING_KEYS)}")
    if not isinstance(t["command"], str) or not t["command"].startswith("tune-"):
        raise InputError(f"{field}.command must be a vadlab tune-... command, got {t['command']!r}")
    names, bounds = t["settings"], t["log10_bounds"]
    allowed = _settings_of(CLASSES[entry["kind"]])
    if not isinstance(names, list) or not names or any(n not in allowed for n in names):
        raise InputError(f"{field}.settings must be settings of kind {entry['kind']!r}, "
                         f"got {names!r}")
    if not isinstance(bounds, list) or len(bounds) != len(names) or not all(
            isinstance(b, list) and len(b) == 2
            and all(isinstance(x, numbers.Real) and not isinstance(x, bool) for x in b)
            and b[0] < b[1] for b in bounds):
        raise InputError(f"{field}.log10_bounds must be one [low, high] (low < high) per "
                         f"setting, got {bounds!r}")


def _check_table(where, data, known=None):
    """Check every entry of ``data``; a tuning may start from an entry of ``data`` or of
    ``known`` (the packaged table, for a file of a few entries)."""
    known = {**(known or {}), **data}
    for name, entry in data.items():
        _check_entry(where, name, entry)
    for alias in ALIAS_KEYS:
        seen = {}
        for name, entry in data.items():
            if alias in entry:
                if entry[alias] in seen:
                    raise InputError(f"{where}: [{name}].{alias} = {entry[alias]!r} is also "
                                     f"[{seen[entry[alias]]}]'s")
                seen[entry[alias]] = name
    for name, entry in data.items():
        start = entry.get("tuning", {}).get("start")
        if start is not None and (start not in known or known[start]["kind"] != entry["kind"]):
            raise InputError(f"{where}: [{name}.tuning].start must name an entry of kind "
                             f"{entry['kind']!r}, got {start!r}")


def _renamed(where, data):
    """A file written before the names were unified: its keys by their entries' names now
    (``formerly``), so a tuned file from an older vadlab is read as today's."""
    out, keys = {}, {}
    for key, entry in data.items():
        name = renamed(key) or key
        if name in out:
            former, now = (key, keys[name]) if name != key else (keys[name], key)
            raise InputError(f"{where}: [{former}] and [{now}] are the same controller "
                             f"({former!r} is its former name)")
        out[name], keys[name] = entry, key
    return out


def _read(text, where):
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{where}: not valid TOML: {exc}") from None


def _packaged():
    if None not in _cache:
        text = resources.files("vadlab").joinpath("data/controllers.toml").read_text(encoding="utf-8")
        data = _read(text, PACKAGED)
        _check_table(PACKAGED, data)
        _cache[None] = data
    return _cache[None]


def load_controller_presets(path=None):
    """Read the table of controllers.

    Parameters
    ----------
    path : str or Path, optional
        A controllers file (e.g. written by ``vadlab tune-pid --out``); default the packaged
        ``vadlab/data/controllers.toml``.  Entries under a former name (``formerly``, e.g.
        ``pid_tuned`` in a file written by an older vadlab) are returned under today's.

    Returns
    -------
    dict
        Controller name → dict of its keys (``kind``, ``provenance``, its attributes and its
        settings), in the file's order.  A fresh deep copy on every call.

    Raises
    ------
    InputError
        If the file is not valid TOML or an entry lacks ``kind``/``provenance``, names an
        unknown kind, an unknown setting or a malformed attribute.
    """
    if path is None:
        return copy.deepcopy(_packaged())
    where = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{where}: cannot read ({exc.strerror or exc})") from None
    data = _renamed(where, _read(text, where))
    _check_table(where, data, known=_packaged())
    return data


def names():
    """Every controller name of the table, in its order."""
    return tuple(_packaged())


def entry(name):
    """The table's entry of ``name`` (a copy), or None for a name not in the table."""
    table = _packaged()
    return copy.deepcopy(table[name]) if name in table else None


def renamed(name):
    """Today's name of a controller formerly called ``name`` (None if there is none)."""
    return {e["formerly"]: n for n, e in _packaged().items() if "formerly" in e}.get(name)


def _unknown(name):
    table = _packaged()
    if renamed(name) is not None:
        return InputError(f"controller: {name!r} is now called {renamed(name)!r}")
    if name in CLASSES:
        of_kind = [n for n, e in table.items() if e["kind"] == name]
        return InputError(f"controller: {name!r} is a kind, not a controller; the controllers "
                          f"of that kind: {', '.join(of_kind)}")
    return InputError(f"controller: unknown controller {name!r}; known: {', '.join(table)}")


def make_controller(name, dt=None, **overrides):
    """Build a controller of the table for the LVAD.

    The entries configure u in rpm, y = LVEDP in mmHg and direction −1; the starting
    command and the limits are left to the loop (the speed at the takeover and the
    protocol's speed range, given at ``reset(context)``) unless overridden.

    Parameters
    ----------
    name : str
        A name of the table (``mfac``, ``pid``, ``pid-paper``, ``mfac-pfdl``, ``constant``,
        ``starling-preload``, ...; :func:`names`).
    dt : float, optional
        Controller sample interval (s) of a PID; None leaves it to the closed loop
        (``reset(context)``).  Ignored by the other kinds.
    **overrides
        Settings replacing the entry's (e.g. ``lam=0.5``; ``u0=...``, ``u_min=...``,
        ``u_max=...`` to run it on its own, outside the loop).

    Returns
    -------
    Controller

    Raises
    ------
    InputError
        Unknown name (a former name or a kind name says which names to use), unknown
        override, or an invalid setting (the message names it).
    """
    table = _packaged()
    if not isinstance(name, str) or name not in table:
        if isinstance(name, str):
            raise _unknown(name)
        raise InputError(f"controller: expected a controller name, got {name!r}")
    e = table[name]
    cls = CLASSES[e["kind"]]
    allowed = _settings_of(cls)
    values = copy.deepcopy(settings(e))
    for k, v in overrides.items():
        if k not in allowed:
            raise InputError(f"{k} is not a setting of {cls.__name__} ({name!r}); settings: {allowed}")
        values[k] = v
    if cls is PID:
        return cls(dt=dt, **values)        # dt None: set by the loop at reset(context)
    return cls(**values)


def is_mfac(name):
    """True for a controller of the table that is one of the MFAC forms."""
    e = _packaged().get(name)
    return e is not None and CLASSES[e["kind"]] in MFAC_FORMS

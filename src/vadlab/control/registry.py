"""The one registry of controllers: the names the command line, the study and Python use.

A controller is named by

* a built-in name: an entry of ``vadlab/data/controllers.toml`` (:data:`BUILT_IN`), the one
  table that also says which controllers form the benchmark, which entries the study's
  ``--pid-gains`` / ``--mfac-values`` select, how an entry is tuned and how it is drawn;
* an installed plug-in: an entry point of the group ``vadlab.controllers`` (the entry
  point's name is the controller's name; it loads a class or a factory).  A plug-in may
  not take a built-in's name: :func:`check_name`, which every workflow calls up front,
  refuses such a name rather than run the built-in in its place;
* an import path ``package.module:attribute`` (a class or factory called without
  arguments, or a controller object).

:func:`create` returns a fresh object of the controller protocol
(:mod:`vadlab.control.protocol`) for any of these.
"""

from __future__ import annotations

import copy
import importlib
import re
from importlib import metadata

from vadlab.control import presets
from vadlab.control.presets import is_mfac, make_controller
from vadlab.errors import InputError, show

#: Built-in controller names: the entries of ``vadlab/data/controllers.toml``, in its order.
BUILT_IN = presets.names()

#: The controllers of the benchmark (``vadlab compare --controllers all``), in display
#: order: the entries marked ``benchmark = true``, in the table's order.
BENCHMARK_CONTROLLERS = tuple(n for n in BUILT_IN if presets.entry(n).get("benchmark", False))

#: The MFAC forms among the built-ins (the study's ``mfac_update`` applies to them).
MFAC_CONTROLLERS = tuple(n for n in BUILT_IN if is_mfac(n))


def aliases(attribute: str) -> dict[str, str]:
    """Value -> controller name of an alias attribute of the table (``pid_gains``:
    ``{"tuned": "pid", "paper": "pid-paper", ...}``), in the table's order."""
    if attribute not in presets.ALIAS_KEYS:
        raise InputError(f"controllers: no alias attribute {attribute!r} (known: "
                         f"{', '.join(presets.ALIAS_KEYS)})")
    return {e[attribute]: n for n in BUILT_IN if attribute in (e := presets.entry(n))}


def tuned_alias(attribute: str, value: str, preset: str) -> str:
    """The controller that alias ``value`` of ``attribute`` runs for a study of ``preset``:
    for ``"tuned"``, the entry of that attribute tuned on ``preset`` (its ``tuned_on``) if
    the table has one, else the entry whose alias is ``"tuned"``; any other value names its
    entry (:func:`aliases`)."""
    table = aliases(attribute)
    if value == "tuned":
        for n in BUILT_IN:
            e = presets.entry(n)
            if attribute in e and e.get("tuned_on") == preset:
                return n
    return table[value]


def styles() -> dict[str, dict]:
    """Controller name -> its line style in the figures (``color``, ``linestyle``,
    ``label``), for the entries that have one, in the table's order."""
    return {n: e["style"] for n in BUILT_IN if "style" in (e := presets.entry(n))}


def settings_of(name: str) -> dict:
    """The settings of built-in ``name`` (its constructor arguments; InputError if it is
    not a built-in)."""
    e = presets.entry(name)
    if e is None:
        raise InputError(f"controller: {name!r} is not a built-in controller (choose from "
                         f"{', '.join(BUILT_IN)})")
    return presets.settings(e)


ENTRY_POINT_GROUP = "vadlab.controllers"

#: Update modes of the LVEDP controllers (the protocol's ``update``) -> the controller rate.
UPDATE_RATES = {"per-sample": "sample", "per-beat": "detection"}

_IMPORT_PATH = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")


def plugin_names() -> list[str]:
    """Names of the controllers installed as ``vadlab.controllers`` entry points."""
    return sorted(ep.name for ep in metadata.entry_points(group=ENTRY_POINT_GROUP))


def available() -> list[str]:
    """Every controller name :func:`create` accepts (built-ins, then plug-ins)."""
    return list(BUILT_IN) + [n for n in plugin_names() if n not in BUILT_IN]


def is_import_path(spec: str) -> bool:
    """True for ``package.module:attribute``."""
    return bool(_IMPORT_PATH.match(spec))


def _load_attribute(path: str):
    module_name, _, attr = path.partition(":")
    try:
        obj = importlib.import_module(module_name)
    except ImportError as exc:
        raise InputError(f"controller: cannot import {module_name!r} ({exc})") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise InputError(f"controller: {module_name!r} has no attribute {attr!r}") from None
    return obj


def _instantiate(obj, label: str):
    """A controller object from a class/factory (called without arguments) or an object."""
    if isinstance(obj, type) or (callable(obj) and not hasattr(obj, "update")):
        try:
            obj = obj()
        except TypeError as exc:
            raise InputError(f"controller: {label} cannot be created without arguments "
                             f"({exc})") from None
    if not callable(getattr(obj, "update", None)) and not hasattr(obj, "kernel_arrays") \
            and getattr(obj, "numba_step", None) is None:
        raise InputError(f"controller: {label} is not a controller (it has no "
                         f"update(observation) method)")
    return obj


def create(name: str, update: str = "per-sample", **overrides):
    """A new controller object for ``name`` (see the module docstring).

    Parameters
    ----------
    name : str
        Built-in name, plug-in name or ``package.module:attribute``.
    update : str
        ``per-sample`` or ``per-beat`` (on each LVEDP detection): the rate of the built-in
        LVEDP controllers (the protocol's ``update``).  Plug-ins keep their own ``rate``.
    **overrides
        Settings replacing a built-in preset's (e.g. ``lam=0.5``); ``inner_updates=N``
        makes MFAC update N times per event (a faster base rate).
    """
    if not isinstance(name, str) or not name:
        raise InputError(f"controller: expected a name, got {show(name)}")
    if update not in UPDATE_RATES:
        raise InputError(f"update: must be one of {', '.join(UPDATE_RATES)}, got {show(update)}")
    inner = overrides.pop("inner_updates", None)
    if name in BUILT_IN:
        ctrl = make_controller(name, **overrides)
        if not getattr(ctrl, "rate_fixed", False):     # the field's controllers run per beat
            ctrl.rate = UPDATE_RATES[update]
    else:
        if overrides:
            raise InputError(f"controller: settings can only be overridden for built-ins, "
                             f"not {name!r}")
        if is_import_path(name):
            ctrl = _instantiate(_load_attribute(name), name)
        else:
            eps = [ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)
                   if ep.name == name]
            if not eps and presets.renamed(name) is not None:
                raise InputError(f"controller: {name!r} is now called {presets.renamed(name)!r}")
            if not eps:
                raise InputError(f"controller: unknown controller {name!r} (choose from "
                                 f"{', '.join(available())}, or give package.module:Class)")
            try:
                target = eps[0].load()
            except Exception as exc:  # a broken plug-in must not crash the command line
                raise InputError(f"controller: plug-in {name!r} failed to load "
                                 f"({type(exc).__name__}: {exc})") from None
            ctrl = _instantiate(target, name)
    if inner is not None:
        if isinstance(inner, bool) or not isinstance(inner, int) or inner < 1:
            raise InputError(f"inner_updates: must be a positive integer, got {show(inner)}")
        ctrl.inner_updates = inner
    try:
        ctrl.name = name
    except AttributeError:
        pass
    return ctrl


def controller_object(spec, protocol=None, name: str | None = None):
    """A fresh controller for one run: a registry name is created (at the protocol's
    ``update`` rate), an object is deep-copied (so one object can serve many runs)."""
    if isinstance(spec, str):
        return create(spec, update=getattr(protocol, "update", "per-sample"))
    ctrl = copy.deepcopy(spec)
    if name is not None and getattr(ctrl, "name", None) is None:
        try:
            ctrl.name = name
        except AttributeError:
            pass
    return ctrl


def check_name(name: str) -> str:
    """``name`` if :func:`create` can build it (import paths are tried), else InputError.

    A built-in name that an installed plug-in also takes is refused: the built-in would
    run, not the plug-in the user installed under that name (rename the entry point).
    """
    if name in BUILT_IN:
        clash = [ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
        if clash:
            raise InputError(f"controllers: {name!r} is a built-in controller and also the "
                             f"name of an installed plug-in ({clash[0].value}); vadlab would "
                             "run the built-in, so rename the plug-in's entry point "
                             f"(group {ENTRY_POINT_GROUP}) to use it")
        return name
    create(name)
    return name


def preset_entry(name: str) -> dict | None:
    """The controllers.toml entry of a built-in name (None for other controllers)."""
    return presets.entry(name)


__all__ = ["BENCHMARK_CONTROLLERS", "BUILT_IN", "ENTRY_POINT_GROUP", "MFAC_CONTROLLERS",
           "UPDATE_RATES", "aliases", "available", "check_name", "controller_object", "create",
           "is_import_path", "plugin_names", "preset_entry", "settings_of", "styles",
           "tuned_alias"]

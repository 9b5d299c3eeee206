"""A simulated patient's parameters: the circulation model's part and the pump's part.

A :class:`ParameterSet` is an immutable mapping from parameter name (the paper's symbol,
e.g. ``"Eeslvf"``) to value.  It belongs to one circulation model (``model``, e.g.
``lim2010``) and one pump (``pump``, e.g. ``ventrassist``): each block declares its own
parameters (:attr:`vadlab.blocks.base.Block.parameters`) and the set holds one value per
declared name, the patient's part and the pump's part side by side (names are unique
across the two).  :meth:`ParameterSet.patient_values` and :meth:`ParameterSet.pump_values`
give the parts; results record the model, the pump and the preset name.

Parameter files (``vadlab/data/parameters/*.toml``) carry ``value``, ``unit`` and
``source`` per entry; the unit must equal the block's, so a value entered in the wrong unit
is caught at load time::

    name = "my-patient"
    inherits = "paper"              # a preset or a file beside this one (optional)
    model = "lim2010"               # the circulation model (default: the parent's)
    [parameters]                    # the circulation model's values
    Eeslvf = { value = 0.72, unit = "mmHg/mL", source = "..." }
    [pump]
    name = "ventrassist"            # the pump (default: the parent's); its defaults fill in
    [pump.parameters]               # values replacing the pump's defaults
    cannula_kR = { value = 0.0141, unit = "mmHg*s^2/mL^2", source = "..." }

(A pump parameter under ``[parameters]`` is accepted too, as files written before the
split had them.)

Presets
-------
``clinical``     the nominal LVAD patient (default): the ``lim2010-reflex`` model calibrated to
                 published clinical haemodynamics (docs/model.md)
``table-v-fit``  the patient fitted to the paper's Table V (the default until vadlab 0.2;
                 ``lvad`` is its old name and still loads it, same values)
``paper``    Fetanat et al. Table I as printed plus the completions
``healthy``  Lim et al. (2010) healthy human set, T = 0.8 s, for validation
``hf``       LV systolic failure patient who depends on the pump (vadlab's choice)
``simaan2009``  the ``simaan2009`` model's published set (Simaan et al. 2009, as in the open
             codes) on its axial pump
``simaan-hf``   its heart-failure patient (Emax lowered; docs/models.md)
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Iterator, Mapping

import numpy as np

from vadlab.blocks.base import ParameterSpec, check_parameter_value
from vadlab.circulation import MODELS
from vadlab.circulation.lim2010 import DYN_S_CM5_PER_MMHG_S_ML, TABLE1_NAMES
from vadlab.errors import InputError
from vadlab.io import read_toml
from vadlab.pumps import PUMPS

PRESETS = ("clinical", "table-v-fit", "paper", "healthy", "hf", "lvad", "simaan2009",
           "simaan-hf")
#: Old names still loaded: the same values under the old name (docs/model.md).
PRESET_ALIASES = {"lvad": "table-v-fit"}


def canonical_preset(name: str) -> str:
    """Today's name of preset ``name`` (``lvad`` -> ``table-v-fit``; others unchanged)."""
    return PRESET_ALIASES.get(name, name)

#: The nominal LVAD patient of every workflow, the API and the command line (issue 20):
#: calibrated to published catheter values, with baroreflex, ventricular interdependence and
#: pressure-based suction (model ``lim2010-reflex``).  ``table-v-fit`` (formerly ``lvad``)
#: is the patient fitted to the paper's Table V, one option away (``--preset table-v-fit``,
#: or ``--paper``).
DEFAULT_PRESET = "clinical"
#: The circulation model of a parameter set built from bare values with no model named
#: (``ParameterSet(values)``): Lim et al.'s, whose names Table I prints.
DEFAULT_MODEL = "lim2010"
DEFAULT_PUMP = "ventrassist"


def _data_dir() -> Path:
    return Path(str(resources.files("vadlab") / "data" / "parameters"))


def _specs(model, pump) -> dict[str, tuple[ParameterSpec, str]]:
    """Name -> (spec, owner) over the model's and the pump's parameters."""
    out = {s.name: (s, "model") for s in model.parameters}
    clash = [s.name for s in pump.parameters if s.name in out]
    if clash:
        raise InputError(f"pump {pump.name!r}: parameter name(s) {', '.join(clash)} also "
                         f"belong to the circulation model {model.name!r}")
    out.update({s.name: (s, "pump") for s in pump.parameters})
    return out


class ParameterSet(Mapping[str, float]):
    """An immutable, validated set of a patient's and its pump's parameter values.

    Parameters
    ----------
    values : mapping of str to float
        One value per parameter of the model and of the pump; pump parameters left out
        take the pump's defaults.
    name : str
        Label of the set (preset name, or e.g. ``"paper+patient 7"``).
    sources : mapping of str to str, optional
        Citation of each value.
    model, pump : str or block class
        The circulation model and the pump (registry names: :data:`vadlab.circulation.MODELS`,
        :data:`vadlab.pumps.PUMPS`).

    Examples
    --------
    >>> p = ParameterSet.preset("paper")
    >>> p["Eeslvf"]
    3.54
    >>> q = p.replace(Vtotal=5000.0)
    """

    def __init__(self, values: Mapping[str, float], name: str = "custom",
                 sources: Mapping[str, str] | None = None, origin: str = "<memory>",
                 model=DEFAULT_MODEL, pump=DEFAULT_PUMP):
        self.model = MODELS.get(model)
        self.pump = PUMPS.get(pump)
        specs = _specs(self.model, self.pump)
        given = dict(values)
        sources = dict(sources or {})
        filled = {k: v for k, v in self.pump.defaults().items() if k not in given}
        given.update(filled)
        default_sources = getattr(self.pump, "default_sources", dict)()
        for key in filled:
            sources.setdefault(key, default_sources.get(key, f"{self.pump.name} default"))
        missing = [n for n in specs if n not in given]
        if missing:
            raise InputError(f"{origin}: missing parameter(s): {', '.join(missing)}")
        clean = {}
        for key, value in given.items():
            entry = specs.get(key)
            if entry is None:
                _refuse_pulse_setting(key, self.pump, origin)
                raise InputError(f"{origin}: parameters.{key}: unknown parameter of the "
                                 f"{self.model.name} model and the {self.pump.name} pump")
            clean[key] = check_parameter_value(entry[0], value, origin)
        self.model.check_values(clean, origin)
        self.pump.check_values(clean, origin)
        self._values = {n: clean[n] for n in specs}
        self._owner = {n: owner for n, (_, owner) in specs.items()}
        self._specs = {n: spec for n, (spec, _) in specs.items()}
        self.name = name
        self.sources = sources

    # Mapping protocol -------------------------------------------------------------
    def __getitem__(self, key: str) -> float:
        return self._values[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __repr__(self) -> str:
        return (f"ParameterSet({self.name!r}, {self.model.name} + {self.pump.name}, "
                f"{len(self)} parameters)")

    # Owners -----------------------------------------------------------------------
    @property
    def model_name(self) -> str:
        return self.model.name

    @property
    def pump_name(self) -> str:
        return self.pump.name

    @property
    def specs(self) -> tuple[ParameterSpec, ...]:
        """Every parameter's spec, the model's then the pump's."""
        return tuple(self._specs.values())

    def owner(self, name: str) -> str:
        """``"model"`` or ``"pump"``: the block the parameter belongs to."""
        try:
            return self._owner[name]
        except KeyError:
            raise InputError(f"parameter: unknown parameter {name!r}") from None

    def patient_values(self) -> dict[str, float]:
        """The circulation model's part."""
        return {n: v for n, v in self._values.items() if self._owner[n] == "model"}

    def pump_values(self) -> dict[str, float]:
        """The pump's part."""
        return {n: v for n, v in self._values.items() if self._owner[n] == "pump"}

    def with_pump(self, pump, values: Mapping[str, float] | None = None) -> "ParameterSet":
        """The same patient on another pump (its default parameters, with ``values`` in
        their place); on its own pump, its pump values with ``values`` in their place."""
        block = PUMPS.get(pump)
        if block is self.pump:
            return self if values is None else self.replace(**dict(values))
        return ParameterSet({**self.patient_values(), **(values or {})}, name=self.name,
                            sources={k: v for k, v in self.sources.items()
                                     if self._owner.get(k) == "model"},
                            model=self.model, pump=block)

    # Construction -----------------------------------------------------------------
    @classmethod
    def preset(cls, name: str) -> "ParameterSet":
        """Load a preset shipped with vadlab (:data:`PRESETS`)."""
        if name not in PRESETS:
            raise InputError(f"preset: unknown preset {name!r} (choose from {', '.join(PRESETS)})")
        if name in PRESET_ALIASES:
            # the old name loads the same values under the name it was asked by, so saved
            # configurations and scripts keep meaning the same patient (docs/model.md)
            return cls.from_toml(_data_dir() / f"{canonical_preset(name)}.toml").replace(name=name)
        return cls.from_toml(_data_dir() / f"{name}.toml")

    @classmethod
    def from_toml(cls, path: str | Path, _chain: tuple = ()) -> "ParameterSet":
        """Load a parameter file; ``inherits = "preset"`` (or a file beside it) fills the
        values it omits (see the module docstring for the layout)."""
        path = Path(path)
        doc = read_toml(path, "parameter file", {"name", "description", "inherits", "model",
                                                 "parameters", "pump", "calibration"})
        values: dict[str, float] = {}
        sources: dict[str, str] = {}
        model, pump = DEFAULT_MODEL, DEFAULT_PUMP
        parent = doc.get("inherits")
        if parent is not None:
            if not isinstance(parent, str) or not parent:
                raise InputError(f"{path.name}: inherits must be a preset name or a file name, "
                                 f"got {parent!r}")
            chain = _chain + (path.resolve(),)
            if parent not in PRESETS and (path.parent / parent).resolve() in chain:
                raise InputError(f"{path.name}: inherits {parent!r}, which inherits back "
                                 "(a loop); inherit from a preset or another file")
            base = cls.preset(parent) if parent in PRESETS \
                else cls.from_toml(path.parent / parent, chain)
            model, pump = base.model, base.pump
            values.update(base._values)
            sources.update(base.sources)
        if "model" in doc:
            model = MODELS.get(_name(doc["model"], f"{path.name}: model"))
        pump_doc = doc.get("pump", {})
        if not isinstance(pump_doc, dict):
            raise InputError(f"{path.name}: [pump] must be a table")
        extra = set(pump_doc) - {"name", "parameters"}
        if extra:
            raise InputError(f"{path.name}: pump: unknown key(s) {', '.join(sorted(extra))}")
        if "name" in pump_doc:
            new_pump = PUMPS.get(_name(pump_doc["name"], f"{path.name}: pump.name"))
            if new_pump is not PUMPS.get(pump):
                # another pump: the parent's pump values do not carry over
                old = {s.name for s in PUMPS.get(pump).parameters}
                values = {k: v for k, v in values.items() if k not in old}
                sources = {k: v for k, v in sources.items() if k not in old}
            pump = new_pump
        model, pump = MODELS.get(model), PUMPS.get(pump)
        specs = _specs(model, pump)
        tables = [(doc.get("parameters", {}), "parameters", None),
                  (pump_doc.get("parameters", {}), "pump.parameters", "pump")]
        for entries, where, owner in tables:
            if not isinstance(entries, dict):
                raise InputError(f"{path}: [{where}] must be a table")
            for key, entry in entries.items():
                field = f"{path.name}: {where}.{key}"
                if key not in specs:
                    _refuse_pulse_setting(key, pump, f"{path.name}: {where}")
                if key not in specs or (owner == "pump" and specs[key][1] != "pump"):
                    raise InputError(f"{field}: unknown parameter of the "
                                     f"{'pump ' + pump.name if owner else model.name + ' model'}")
                spec = specs[key][0]
                if isinstance(entry, dict):
                    bad = set(entry) - {"value", "unit", "source", "note"}
                    if bad:
                        raise InputError(f"{field}: unknown key(s) {', '.join(sorted(bad))}")
                    if "value" not in entry:
                        raise InputError(f"{field}: missing 'value'")
                    unit = entry.get("unit")
                    if unit is not None and unit != spec.unit:
                        raise InputError(f"{field}: unit {unit!r} is not the expected "
                                         f"{spec.unit!r}")
                    value = entry["value"]
                    sources[key] = entry.get("source", "")
                else:
                    value = entry
                values[key] = check_parameter_value(spec, value, path.name)
        return cls(values, name=doc.get("name", path.stem), sources=sources, origin=path.name,
                   model=model, pump=pump)

    def replace(self, name: str | None = None, **changes: float) -> "ParameterSet":
        """A copy with some values changed (names are validated)."""
        for key in changes:
            if key not in self._values:
                _refuse_pulse_setting(key, self.pump, "parameter")
                raise InputError(f"parameter: unknown parameter {key!r}")
        values = dict(self._values)
        values.update(changes)
        return ParameterSet(values, name=name or self.name, sources=self.sources,
                            model=self.model, pump=self.pump)

    def scaled(self, factors: Mapping[str, float], name: str | None = None) -> "ParameterSet":
        """A copy with ``value * factor`` for each named parameter."""
        # an unknown name gets a placeholder value; replace() rejects it by name
        return self.replace(name=name, **{k: self._values.get(k, 0.0) * f
                                          for k, f in factors.items()})

    def to_array(self) -> np.ndarray:
        """Values in declaration order (the model's, then the pump's)."""
        return np.array(list(self._values.values()), dtype=np.float64)

    def as_dict(self) -> dict[str, float]:
        """Plain ``{name: value}`` copy."""
        return dict(self._values)

    def unit(self, name: str) -> str:
        """Unit of parameter ``name``."""
        try:
            return self._specs[name].unit
        except KeyError:
            raise InputError(f"parameter: unknown parameter {name!r}") from None

    def describe_blocks(self) -> dict[str, str]:
        """``{"model": ..., "pump": ...}``: what results record of the set's owners."""
        return {"model": self.model.name, "pump": self.pump.name}


def _refuse_pulse_setting(key: str, pump, origin: str) -> None:
    """A one-line InputError for an artificial-pulse setting (``pulse_*``) on a pump that
    has no artificial pulse, naming the pump, its range and the pumps that have one."""
    if not key.startswith("pulse_") or getattr(pump, "artificial_pulse", False):
        return
    having = [n for n in PUMPS.names() if getattr(PUMPS.get(n), "artificial_pulse", False)]
    raise InputError(f"{origin}: {key}: {pump.describe_range()} has no artificial pulse "
                     f"(pumps with one: {', '.join(having) or 'none'})")


def nominal_patient(preset: str, pump: str | None = None, model: str | None = None
                    ) -> ParameterSet:
    """The nominal patient of a workflow: preset ``preset`` on ``pump`` (None: the preset's
    own pump, with its values), checked against ``model`` (None: the preset's model)."""
    params = ParameterSet.preset(preset)
    if model is not None and MODELS.get(model) is not params.model:
        raise InputError(f"model: preset {preset!r} is a patient of the {params.model.name} "
                         f"model, not of {MODELS.get(model).name} (give a preset of that "
                         f"model, e.g. {MODELS.get(model).default_preset!r})")
    return params if pump is None else params.with_pump(pump)


def _name(value, field: str) -> str:
    if not isinstance(value, str) or not value:
        raise InputError(f"{field}: must be a name, got {value!r}")
    return value


def default_specs() -> tuple[ParameterSpec, ...]:
    """The parameters of the default model and pump (``lim2010`` + ``ventrassist``)."""
    return tuple(s for s, _ in _specs(MODELS.get(DEFAULT_MODEL),
                                      PUMPS.get(DEFAULT_PUMP)).values())


#: The parameters of the default model and pump, in declaration order.
PARAMETER_SPECS: tuple[ParameterSpec, ...] = default_specs()

def preset_for_model(model: str | None, preset: str | None, default: str) -> str:
    """The preset a workflow starts from given a circulation ``model`` and a ``preset``
    (the Python API's counterpart of ``vadlab.cli.common.preset_of``).

    No model: ``preset`` (``default`` if None).  A model and no preset: the model's default
    preset (its block's ``default_preset``, its nominal patient).  Both: ``preset``, which
    must be a patient of that model (:func:`nominal_patient`'s one line otherwise).
    """
    if model is None:
        return default if preset is None else preset
    block = MODELS.get(_name(model, "model"))
    if preset is None:
        if not block.default_preset:
            raise InputError(f"model: the circulation model {block.name!r} names no default "
                             f"preset; give a preset of it")
        preset = block.default_preset
    nominal_patient(preset, model=block)
    return preset


__all__ = ["nominal_patient", "DEFAULT_MODEL", "DEFAULT_PRESET", "DEFAULT_PUMP",
           "DYN_S_CM5_PER_MMHG_S_ML", "PARAMETER_SPECS", "PRESET_ALIASES", "PRESETS", "ParameterSet",
           "ParameterSpec", "TABLE1_NAMES", "canonical_preset", "default_specs", "preset_for_model"]

r"""What every built-in pump shares: its two states (the flow through its cannulae and the
rotor speed), the rotor's drive law, the layout of its kernel parameter array, and a block
class that reads its default values from ``data/pumps/<name>.toml``.

(R1) *Drive*: the rotor follows the speed command :math:`\omega^*` as a first-order lag with
an acceleration limit,

.. math:: \frac{d\omega}{dt} = \operatorname{clip}\left(\frac{\omega^* - \omega}{\tau_r},
          -a_{max}, a_{max}\right),

with ``pump_dynamics = "rotor"`` (``rotor_tau`` = :math:`\tau_r`, ``rotor_accel_max`` =
:math:`a_{max}`); with ``"instant"`` the derivative is 0 and the engine sets the speed to the
command each sample.  Each pump's docstring says where its :math:`\tau_r` and
:math:`a_{max}` come from.

The kernel parameter array of a pump is its parameters in the order declared
(:class:`Par`, one index each) followed by its derived constants (:class:`Dv`); the rotor's
derived constants are :data:`ROTOR_DERIVED`: ``ROTOR_ON`` (1.0: the rotor follows (R1); the
engine's ``ROTOR_ON`` index), ``INV_TAU_ROTOR`` (1/s) and ``ACCEL_MAX`` (rad/s^2).
"""

from __future__ import annotations

from enum import IntEnum
from importlib import resources
from pathlib import Path
from typing import ClassVar, Mapping, Sequence

import numpy as np

from vadlab._jit import LANES, jit_inline
from vadlab.blocks.base import PUMP_DYNAMICS, ParameterSpec, Pump, StateSpec
from vadlab.blocks.signals import RPM_TO_RAD_S
from vadlab.errors import InputError
from vadlab.io import read_toml

#: The drive's parameters, (R1).
ROTOR_PARAMETER_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec("rotor_tau", "s", "Pump drive: time constant of the rotor speed response"),
    ParameterSpec("rotor_accel_max", "rpm/s", "Pump drive: largest rotor acceleration"),
)
#: The drive's derived constants (names in :class:`Dv`), in this order.
ROTOR_DERIVED = ("ROTOR_ON", "INV_TAU_ROTOR", "ACCEL_MAX")


class St(IntEnum):
    """The states of every built-in pump."""

    Q_PUMP = 0       # mL/s
    OMEGA = 1        # rotor speed, rad/s (follows the command through (R1))


N_STATES = 2
FLOW = int(St.Q_PUMP)
SPEED = int(St.OMEGA)
STATE_SPECS = (StateSpec("q_pump_state_ml_s", "mL/s", "pump flow"),
               StateSpec("omega_rotor_rad_s", "rad/s", "rotor speed"))


def kernel_layout(parameter_specs: Sequence[ParameterSpec], derived: Sequence[str],
                  module: str) -> tuple[type[IntEnum], type[IntEnum], int]:
    """``(Par, Dv, N_KERNEL_PARAMS)`` of a pump's kernel parameter array: ``Par`` the index
    of each parameter (its name upper-cased), ``Dv`` that of each derived constant after
    them, in the order given; ``module`` is the pump module's ``__name__`` (the enums'
    home)."""
    n = len(parameter_specs)
    par = IntEnum("Par", [(s.name.upper(), i) for i, s in enumerate(parameter_specs)],
                  module=module)
    dv = IntEnum("Dv", [(name, n + i) for i, name in enumerate(derived)], module=module)
    return par, dv, n + len(derived)


@jit_inline
def rotor_acceleration(omega_command, omega, inv_tau, accel_max):
    """The rotor's acceleration (rad/s^2) of drive law (R1) at speed ``omega`` towards
    ``omega_command`` (rad/s)."""
    acc = (omega_command - omega) * inv_tau
    return accel_max if acc > accel_max else (-accel_max if acc < -accel_max else acc)


@jit_inline
def omega_derivative_lane(W, p, U, j, omega, rotor_on_row, inv_tau_row, accel_max_row):
    """Lane ``j``'s d(omega)/dt, eq. (R1): the parameters at ``p = P * LANES + j``, the
    command at row ``U`` and the rows of the drive's derived constants; 0 with the instant
    drive; branch-free (vectorises)."""
    L = LANES
    acc = rotor_acceleration(W[U * L + j], omega, W[p + inv_tau_row * L],
                             W[p + accel_max_row * L])
    return acc if W[p + rotor_on_row * L] > 0.5 else 0.0


@jit_inline
def flow_lane(W, xo, j):
    """Lane ``j``'s pump flow (mL/s), states at rows ``xo``."""
    return W[(xo + St.Q_PUMP) * LANES + j]


@jit_inline
def speed_command(p, P, rpm, t):
    """The rotor's speed command (rad/s) for ``rpm``: the set speed itself (a pump without a
    speed modulation)."""
    return rpm * RPM_TO_RAD_S


def rotor_kernel_values(values: Mapping[str, float], dynamics: str
                        ) -> tuple[float, float, float]:
    """The drive's derived constants ``(ROTOR_ON, INV_TAU_ROTOR, ACCEL_MAX)`` for
    ``pump_dynamics`` ``dynamics`` (one-line InputError for an unknown one)."""
    if dynamics not in PUMP_DYNAMICS:
        raise InputError(f"pump_dynamics: must be one of {', '.join(PUMP_DYNAMICS)}, "
                         f"got {dynamics!r}")
    return (1.0 if dynamics == "rotor" else 0.0, 1.0 / values["rotor_tau"],
            values["rotor_accel_max"] * RPM_TO_RAD_S)


class RotorPump(Pump):
    """A built-in pump: the states :data:`STATE_SPECS`, drive law (R1), the kernel layout of
    :func:`kernel_layout` (``derived``: its ``Dv``) and default values with their sources in
    ``data/pumps/<data_file>``.  A subclass writes ``kernel_parameters`` (starting from
    :meth:`kernel_row`) and ``fastest_rate``."""

    states = STATE_SPECS
    #: the data file: its name in ``vadlab/data/pumps``, or an absolute path (a pump of
    #: another package)
    data_file: ClassVar[str] = ""
    #: the tables the data file may hold
    data_file_keys: ClassVar[frozenset[str]] = frozenset({"name", "description", "parameters"})
    #: the derived constants' indices (the module's ``Dv``)
    derived: ClassVar[type[IntEnum]]

    @classmethod
    def data_path(cls) -> Path:
        path = Path(cls.data_file)
        if path.is_absolute():
            return path
        return Path(str(resources.files("vadlab") / "data" / "pumps" / cls.data_file))

    @classmethod
    def _doc(cls) -> dict:
        return read_toml(cls.data_path(), "pump file", set(cls.data_file_keys))

    @classmethod
    def defaults(cls) -> dict[str, float]:
        return {k: (v["value"] if isinstance(v, dict) else v)
                for k, v in cls._doc()["parameters"].items()}

    @classmethod
    def default_sources(cls) -> dict[str, str]:
        return {k: v.get("source", "") for k, v in cls._doc()["parameters"].items()
                if isinstance(v, dict)}

    @classmethod
    def kernel_row(cls, values: Mapping[str, float], dynamics: str) -> np.ndarray:
        """The kernel parameter array with the parameters and the drive's derived constants
        filled in (the pump's other derived constants are for it to fill)."""
        dv = cls.derived
        rotor = rotor_kernel_values(values, dynamics)
        out = np.empty(len(cls.parameters) + len(dv))
        for i, s in enumerate(cls.parameters):
            out[i] = values[s.name]
        out[dv.ROTOR_ON], out[dv.INV_TAU_ROTOR], out[dv.ACCEL_MAX] = rotor
        return out

    @classmethod
    def initial_state(cls, values: Mapping[str, float], rpm: float = 0.0) -> np.ndarray:
        """No flow, the rotor at ``rpm``."""
        x = np.zeros(N_STATES)
        x[St.OMEGA] = rpm * RPM_TO_RAD_S
        return x


__all__ = ["FLOW", "N_STATES", "ROTOR_DERIVED", "ROTOR_PARAMETER_SPECS", "RotorPump", "SPEED",
           "STATE_SPECS", "St", "flow_lane", "kernel_layout", "omega_derivative_lane",
           "rotor_acceleration", "rotor_kernel_values", "speed_command"]

r"""A pump whose head is an H-Q surface fitted to its published curves, with cannulae, the
drive of :mod:`vadlab.pumps.rotor` and the motor of :mod:`vadlab.pumps.motor`: the
equations and kernels the HeartMate II and HeartMate 3 blocks share (each of their files
adds its data, and the HeartMate 3's its artificial pulse).

Equations
---------
(S1) *Head*: the surface (H) of :mod:`vadlab.pumps.head_surface`,

.. math:: H = k_0\,\omega^2 + k_1\,Q\,\omega + k_2\,Q^2 + k_3\,Q^3/\omega
          \quad (\omega \text{ in krpm}, Q \text{ in L/min}),

its coefficients ``hq_k0`` ... ``hq_k3`` fitted (``scipy.optimize.least_squares``) to the
points of the data file's ``[published_hq]`` table.

(S2) *Cannulae and flow*, :math:`Q_p` in mL/s, :math:`R_c` the cannulae's resistance,
:math:`L` the cannulae's and the pump's inertance, :math:`R_{in}` the circulation model's
resistance in series with the inlet (suction):

.. math:: L\,\frac{dQ_p}{dt} = H - (P_{out} - P_{in}) - (R_c + R_{in})\,Q_p ,

and :math:`dQ_p/dt = -Q_p` (decay) with the pump out of the circuit.

(S3) *Drive*: eq. (R1) of :mod:`vadlab.pumps.rotor`.  (S4) *Motor and the device's
signals*: eqs. (M1)-(M5) of :mod:`vadlab.pumps.motor`.

A pump of this kind is its parameters (:func:`surface_pump_parameters`), the layout and
kernels bound to them (four lines: :func:`vadlab.pumps.rotor.kernel_layout` with
:data:`SURFACE_DERIVED`, :func:`surface_kernels`, :func:`vadlab.pumps.motor.motor_taps_for`)
and a :class:`SurfacePump` subclass naming its data file (``heartmate2.py``).
"""

from __future__ import annotations

from typing import ClassVar, Mapping

import numpy as np

from vadlab._jit import LANES, jit_inline
from vadlab.blocks.base import ParameterSpec
from vadlab.pumps.head_surface import (
    head_surface,
    kernel_coefficients,
    largest_head_slope,
    published_points,
)
from vadlab.pumps.motor import (
    MOTOR_DERIVED,
    MOTOR_PARAMETER_SPECS,
    check_motor_values,
    motor_kernel_values,
)
from vadlab.pumps.rotor import (
    ROTOR_DERIVED,
    ROTOR_PARAMETER_SPECS,
    RotorPump,
    St,
    omega_derivative_lane,
)

#: The head surface's and the cannulae's parameters, (S1)-(S2).
SURFACE_PARAMETER_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec("hq_k0", "mmHg/krpm^2", "Head surface (H): omega^2 term"),
    ParameterSpec("hq_k1", "mmHg/(L/min*krpm)", "Head surface (H): Q*omega term", positive=False),
    ParameterSpec("hq_k2", "mmHg/(L/min)^2", "Head surface (H): Q^2 term", positive=False),
    ParameterSpec("hq_k3", "mmHg*krpm/(L/min)^3", "Head surface (H): Q^3/omega term",
                  positive=False),
    ParameterSpec("cannula_resistance", "mmHg*s/mL", "Inflow plus outflow cannula resistance"),
    ParameterSpec("pump_inertance", "mmHg*s^2/mL", "Cannulae plus pump inertance"),
)

#: The derived constants of a surface pump (its ``Dv``), in this order: 1/L of (S2), the
#: drive's, the coefficients of (H) for omega in rad/s and Q in mL/s (``C0``-``C3``) with
#: the speed below which Q^3/omega is held (``OMEGA_FLOOR``), and the motor's.
SURFACE_DERIVED = (("INV_LPUMP",) + ROTOR_DERIVED + ("C0", "C1", "C2", "C3", "OMEGA_FLOOR")
                   + MOTOR_DERIVED)


def surface_pump_parameters(own: tuple[ParameterSpec, ...] = ()) -> tuple[ParameterSpec, ...]:
    """A surface pump's parameters in kernel order: (S1)-(S2), the drive's, the pump's
    ``own`` (say an artificial pulse's), the motor's."""
    return SURFACE_PARAMETER_SPECS + ROTOR_PARAMETER_SPECS + own + MOTOR_PARAMETER_SPECS


def surface_kernels(Par, Dv):
    """``(head, rhs_lane)`` of the kernel contract for a surface pump's layout (``Par``
    with :data:`SURFACE_PARAMETER_SPECS`, ``Dv`` with :data:`SURFACE_DERIVED`)."""
    c0, c1, c2, c3, floor = (int(Dv.C0), int(Dv.C1), int(Dv.C2), int(Dv.C3),
                             int(Dv.OMEGA_FLOOR))
    resistance, inv_inertance = int(Par.CANNULA_RESISTANCE), int(Dv.INV_LPUMP)
    rotor_on, inv_tau, accel_max = int(Dv.ROTOR_ON), int(Dv.INV_TAU_ROTOR), int(Dv.ACCEL_MAX)
    q_row, omega_row = int(St.Q_PUMP), int(St.OMEGA)

    @jit_inline
    def head(p, P, omega, q_ml_s):
        """Pressure rise (mmHg) at speed ``omega`` (rad/s) and flow (mL/s), eq. (S1)."""
        return head_surface(p[P + c0], p[P + c1], p[P + c2], p[P + c3], p[P + floor],
                            omega, q_ml_s)

    @jit_inline
    def rhs_lane(W, xo, do, j, P, U, p_in, p_out, r_in, pump_on):
        """Derivative of lane ``j``'s pump states, eqs. (S1)-(S3); branch-free."""
        L = LANES
        x = xo * L + j
        p = P * L + j
        q_p = W[x + q_row * L]
        omega = W[x + omega_row * L]
        h = head_surface(W[p + c0 * L], W[p + c1 * L], W[p + c2 * L], W[p + c3 * L],
                         W[p + floor * L], omega, q_p)
        r_total = W[p + resistance * L] + r_in
        dq_p = (h - (p_out - p_in) - r_total * q_p) if pump_on else -q_p
        d_omega = omega_derivative_lane(W, p, U, j, omega, rotor_on, inv_tau, accel_max)
        d = do * L + j
        W[d + q_row * L] = dq_p * W[p + inv_inertance * L]
        W[d + omega_row * L] = d_omega

    return head, rhs_lane


class SurfacePump(RotorPump):
    """A pump of eqs. (S1)-(S4).  A subclass names its ``data_file`` (with its
    ``[published_hq]`` table), ``derived`` (its ``Dv``), ``flow_per_krpm_max`` and the
    usual declarations (``name``, ``parameters``, speed range ...)."""

    data_file_keys = RotorPump.data_file_keys | {"published_hq"}
    #: the published curves' largest flow per krpm (L/min), with a margin: the flows
    #: :meth:`fastest_rate`'s stiffness estimate considers
    flow_per_krpm_max: ClassVar[float] = 0.0

    @classmethod
    def published_hq(cls) -> dict[float, tuple[np.ndarray, np.ndarray]]:
        """The published H-Q points the head surface is fitted to, ``{rpm: (L/min, mmHg)}``."""
        return published_points(cls._doc(), cls.data_path().name)

    @classmethod
    def published_hq_source(cls) -> str:
        return str(cls._doc()["published_hq"].get("source", ""))

    @classmethod
    def head_coefficients(cls, values: Mapping[str, float]) -> tuple[float, ...]:
        """(k0, k1, k2, k3) of eq. (S1) in the data file's units (krpm, L/min, mmHg)."""
        return tuple(float(values[f"hq_k{i}"]) for i in range(4))

    @classmethod
    def check_values(cls, values: Mapping[str, float], origin: str = "<memory>") -> None:
        check_motor_values(values, origin, cls.name)

    @classmethod
    def kernel_parameters(cls, values: Mapping[str, float], dynamics: str = "instant"
                          ) -> np.ndarray:
        dv = cls.derived
        out = cls.kernel_row(values, dynamics)
        out[dv.INV_LPUMP] = 1.0 / values["pump_inertance"]
        (out[dv.C0], out[dv.C1], out[dv.C2], out[dv.C3], out[dv.OMEGA_FLOOR]) = \
            kernel_coefficients(*cls.head_coefficients(values))
        out[dv.FRICTION], out[dv.FRICTION_SET], out[dv.FLOW_ESTIMATE_MAX] = \
            motor_kernel_values(values)
        return out

    @classmethod
    def fastest_rate(cls, values: Mapping[str, float], inlet_resistance_max: float = 0.0
                     ) -> float:
        """The cannula flow mode with the inlet's largest resistance and the head's steepest
        fall with flow over the pump's envelope: (R_in + R_c - dH/dQ) / L."""
        slope = largest_head_slope(cls.head_coefficients(values), cls.flow_per_krpm_max,
                                   cls.speed_limit_rpm)
        return (inlet_resistance_max + values["cannula_resistance"] + slope) \
            / values["pump_inertance"]


__all__ = ["SURFACE_DERIVED", "SURFACE_PARAMETER_SPECS", "SurfacePump", "surface_kernels",
           "surface_pump_parameters"]

r"""``ventrassist``: the VentrAssist centrifugal LVAD with its cannulae and drive (the paper's
pump; Lim et al. 2007 head fit, Lim et al. 2010 hydraulics).

Governing equations
-------------------
(1) *Head* (L07 fit), speed :math:`\omega` in rad/s, flow :math:`Q` in L/min inside the fit:

.. math:: \Delta P_{pump} = e + f\,Q_{L/min}^3 + g\,\omega^2

(2) *Cannulae and flow* (L10), :math:`Q_p` in mL/s, inlet pressure :math:`P_{in}` (the LV),
outlet pressure :math:`P_{out}` (the aorta), :math:`R_{in}` the circulation model's
resistance in series with the inlet (suction):

.. math:: (L_{in}+L_{out})\,\frac{dQ_p}{dt} = \Delta P_{pump} - (P_{out} - P_{in})
          - (k_R |Q_p| + R_{in})\,Q_p ,

and :math:`dQ_p/dt = -Q_p` (decay) with the pump out of the circuit.

(3) *Drive* (L07: a PI speed loop drives the motor; ``pump_dynamics = "rotor"``): the rotor
speed follows the command :math:`\omega^*` as a first-order lag with an acceleration limit,

.. math:: \frac{d\omega}{dt} = \operatorname{clip}\left(\frac{\omega^* - \omega}{\tau_r},
          \; -a_{max}, \; a_{max}\right),

``rotor_tau`` = :math:`\tau_r`, ``rotor_accel_max`` = :math:`a_{max}` (derived from the
VentrAssist rotor inertia and motor constants of L07, docs/model.md).  With
``pump_dynamics = "instant"`` the speed equals the command over each sample.

(4) *Motor and the device's signals* (:mod:`vadlab.pumps.motor`, eqs. (M1)-(M5)): the
current of the torque that keeps the rotor on (3), :math:`K_t i = J\dot\omega + T_L`, the
electrical power :math:`T_e\omega + R i^2`, and the flow the device would estimate from
them.  :math:`K_t` (= :math:`k_e` = 8.48e-3 V/(rad/s)), :math:`R` = 1.38 ohm and
:math:`J` = 7.74e-6 kg m^2 are L07's; the load torque (M2) is the centrifugal (Euler) form
with constants vadlab chose (``data/pumps/ventrassist.toml`` gives the targets).  These
signals are sampled taps only: nothing of (1)-(3) reads them, so the VentrAssist's flows,
pressures and speeds are those of the pump without a motor model, bit for bit.

Operating range 1800-3000 rpm, 2400 rpm at baseline (the paper, section II.A).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from vadlab._jit import LANES, jit_inline
from vadlab.blocks.base import PUMP_DYNAMICS, ParameterSpec
from vadlab.blocks.signals import ML_S_TO_L_MIN
from vadlab.pumps.motor import (
    MOTOR_DERIVED,
    MOTOR_PARAMETER_SPECS,
    check_motor_values,
    motor_kernel_values,
    motor_taps_for,
)
from vadlab.pumps.rotor import (
    FLOW,
    N_STATES,
    ROTOR_DERIVED,
    ROTOR_PARAMETER_SPECS,
    SPEED,
    RotorPump,
    St,
    flow_lane,
    kernel_layout,
    omega_derivative_lane,
    speed_command,
)

PARAMETER_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec("pump_e", "mmHg", "VentrAssist head fit: constant term", positive=False),
    ParameterSpec("pump_f", "mmHg/(L/min)^3", "VentrAssist head fit: flow term", positive=False),
    ParameterSpec("pump_g", "mmHg/(rad/s)^2", "VentrAssist head fit: speed term"),
    ParameterSpec("cannula_kR", "mmHg*s^2/mL^2", "Cannulae resistance per unit flow"),
    ParameterSpec("pump_inertance", "mmHg*s^2/mL", "Inlet plus outlet cannula inertance"),
) + ROTOR_PARAMETER_SPECS + MOTOR_PARAMETER_SPECS

#: Kernel layout: the parameters, then 1/(L_in + L_out), the drive's and the motor's derived
#: constants (:meth:`VentrAssist.kernel_parameters`).
Par, Dv, N_KERNEL_PARAMS = kernel_layout(
    PARAMETER_SPECS, ("INV_LPUMP",) + ROTOR_DERIVED + MOTOR_DERIVED, __name__)
ROTOR_ON = int(Dv.ROTOR_ON)


@jit_inline
def head_fit(e, f, g, omega, q_ml_s):
    """Pressure rise (mmHg) from the head fit's coefficients, eq. (1)."""
    q = q_ml_s * ML_S_TO_L_MIN
    return e + f * q * q * q + g * omega * omega


@jit_inline
def head(p, P, omega, q_ml_s):
    """Pressure rise (mmHg) at speed ``omega`` (rad/s) and flow (mL/s); parameters at p[P:]."""
    return head_fit(p[P + Par.PUMP_E], p[P + Par.PUMP_F], p[P + Par.PUMP_G], omega, q_ml_s)


@jit_inline
def rhs_lane(W, xo, do, j, P, U, p_in, p_out, r_in, pump_on):
    """Derivative of lane ``j``'s pump states, eqs. (2)-(3); branch-free (vectorises)."""
    L = LANES
    x = xo * L + j
    p = P * L + j
    q_p = W[x + St.Q_PUMP * L]
    omega = W[x + St.OMEGA * L]
    r_total = W[p + Par.CANNULA_KR * L] * abs(q_p) + r_in
    h = head_fit(W[p + Par.PUMP_E * L], W[p + Par.PUMP_F * L], W[p + Par.PUMP_G * L],
                 omega, q_p)
    dq_p = (h - (p_out - p_in) - r_total * q_p) if pump_on else -q_p
    d_omega = omega_derivative_lane(W, p, U, j, omega, Dv.ROTOR_ON, Dv.INV_TAU_ROTOR,
                                    Dv.ACCEL_MAX)
    d = do * L + j
    W[d + St.Q_PUMP * L] = dq_p * W[p + Dv.INV_LPUMP * L]
    W[d + St.OMEGA * L] = d_omega


#: ``(current A, power W, the device's flow estimate mL/s)`` at a sample, eq. (4).
motor_taps = motor_taps_for(Par, Dv)


class VentrAssist(RotorPump):
    """VentrAssist (Ventracor): centrifugal, hydrodynamic bearing; the paper's pump."""

    name = "ventrassist"
    description = "VentrAssist centrifugal LVAD (L07 head fit, L10 cannulae), 1800-3000 rpm"
    citation = ("Lim E et al., EMBC 2007 (pressure-flow-speed fit); Lim E et al., IEEE TBME "
                "57(2):254-266, 2010 (cannulae); Fetanat et al. section II.A (speed range)")
    parameters = PARAMETER_SPECS
    provides = ("pump_flow", "pump_head", "speed", "motor_current", "motor_power",
                "pump_flow_estimate")
    speed_min_rpm = 1800.0
    speed_max_rpm = 3000.0
    nominal_speed_rpm = 2400.0
    speed_limit_rpm = 6000.0
    data_file = "ventrassist.toml"
    derived = Dv

    @classmethod
    def kernel_parameters(cls, values: Mapping[str, float], dynamics: str = "instant"
                          ) -> np.ndarray:
        out = cls.kernel_row(values, dynamics)
        out[Dv.INV_LPUMP] = 1.0 / values["pump_inertance"]
        out[Dv.FRICTION], out[Dv.FRICTION_SET], out[Dv.FLOW_ESTIMATE_MAX] = \
            motor_kernel_values(values)
        return out

    @classmethod
    def check_values(cls, values: Mapping[str, float], origin: str = "<memory>") -> None:
        check_motor_values(values, origin, cls.name)

    @classmethod
    def fastest_rate(cls, values: Mapping[str, float], inlet_resistance_max: float = 0.0
                     ) -> float:
        """The cannula flow mode at 400 mL/s with the inlet's largest resistance: R/L."""
        return (inlet_resistance_max + values["cannula_kR"] * 400.0) / values["pump_inertance"]


__all__ = ["FLOW", "N_KERNEL_PARAMS", "N_STATES", "PARAMETER_SPECS", "PUMP_DYNAMICS", "Par",
           "ROTOR_ON", "SPEED", "St", "VentrAssist", "flow_lane", "head", "head_fit",
           "motor_taps", "rhs_lane", "speed_command"]

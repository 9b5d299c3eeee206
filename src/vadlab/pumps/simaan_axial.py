r"""``simaan-axial``: the axial-flow LVAD of Simaan et al. 2009 (Choi et al. 1997's pump model)
with its inlet and outlet cannulae.

Sources: **S09** Simaan et al., IEEE TCST 17(1):15-28, 2009, and its pump reference **C97**
Choi S, Boston JR, Thomas D, Antaki JF, "Modeling and identification of an axial flow blood
pump", Proc. ACC 1997 (IEEE Xplore 609538; the head convention H = P_out - P_in); neither
was readable for this work: the equations and values are those of the open codes that cite
S09 (AlaaLab/med-real2sim ``LVAD_experiments/lvad_simulator.py``, glauberrleite/
cardiovascular_models, lfelipev/sp_controller; ``docs/models.md``).

Governing equations
-------------------
(1) *Head* (C97 as used by S09), pressure rise from inlet to outlet, :math:`Q_p` in mL/s and
the speed :math:`\omega` in **rpm** (the unit of S09's :math:`\beta_2`; the kernel converts
to the engine's rad/s once, in :meth:`SimaanAxial.kernel_parameters`):

.. math:: H = \beta_0\,Q_p + \beta_1\,\frac{dQ_p}{dt} + \beta_2\,\omega^2,
          \qquad \beta_0, \beta_1 < 0

(2) *Cannulae and flow* (S09): inlet :math:`R_i, L_i`, outlet :math:`R_o, L_o`, inlet pressure
:math:`P_{in}` (the LV), outlet pressure :math:`P_{out}` (the aorta) and :math:`R_{in}` the
circulation model's resistance in series with the inlet (its suction resistance):

.. math:: (L_i + L_o - \beta_1)\,\frac{dQ_p}{dt} = P_{in} - P_{out}
          - (R_i + R_o + R_{in} - \beta_0)\,Q_p + \beta_2\,\omega^2 ,

and :math:`(L_i + L_o - \beta_1)\,dQ_p/dt = -Q_p` (decay) with the pump out of the circuit.  No diode: the flow
may reverse (a rotary pump at low speed), as in S09.  The recorded head
(``pump_head``) is the quasi-steady part :math:`\beta_0 Q_p + \beta_2 \omega^2`.

(3) *Drive* (vadlab's choice; S09 prescribes the speed, which ``pump_dynamics = "instant"``
reproduces): with ``"rotor"`` the speed follows the command as a first-order lag with an
acceleration limit, as the VentrAssist block does:

.. math:: \frac{d\omega}{dt} = \operatorname{clip}\left(\frac{\omega^* - \omega}{\tau_r},
          -a_{max}, a_{max}\right).

Speeds: the open codes' speed ramp runs 12 000 -> 18 000 rpm (three re-implementations:
``omega = 12000 + 100 t`` over 60 s; S09's own figure was not read).  vadlab's operating
range is 8 000-18 000 rpm with 10 000 rpm at baseline (``docs/models.md``).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from vadlab._jit import LANES, jit_inline
from vadlab.blocks.base import ParameterSpec
from vadlab.blocks.signals import RPM_TO_RAD_S
from vadlab.errors import InputError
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
    ParameterSpec("pump_beta0", "mmHg*s/mL", "Head per unit flow (beta0 < 0)", positive=False),
    ParameterSpec("pump_beta1", "mmHg*s^2/mL", "Head per unit flow acceleration (beta1 < 0)",
                  positive=False),
    ParameterSpec("pump_beta2", "mmHg/rpm^2", "Head per squared speed, speed in rpm"),
    ParameterSpec("cannula_Ri", "mmHg*s/mL", "Inlet cannula resistance"),
    ParameterSpec("cannula_Ro", "mmHg*s/mL", "Outlet cannula resistance"),
    ParameterSpec("cannula_Li", "mmHg*s^2/mL", "Inlet cannula inertance"),
    ParameterSpec("cannula_Lo", "mmHg*s^2/mL", "Outlet cannula inertance"),
) + ROTOR_PARAMETER_SPECS

#: Kernel layout: the parameters, then beta2 per (rad/s)^2, Ri + Ro - beta0 (mmHg*s/mL),
#: 1/(Li + Lo - beta1) and the drive's derived constants
#: (:meth:`SimaanAxial.kernel_parameters`).
Par, Dv, N_KERNEL_PARAMS = kernel_layout(
    PARAMETER_SPECS, ("BETA2_RAD", "R_PUMP", "INV_L_PUMP") + ROTOR_DERIVED, __name__)
ROTOR_ON = int(Dv.ROTOR_ON)

#: (rpm per rad/s)^2: beta2 per rpm^2 times this is beta2 per (rad/s)^2
RPM2_PER_RAD2_S2 = (1.0 / RPM_TO_RAD_S) ** 2


@jit_inline
def head(p, P, omega, q_ml_s):
    """Quasi-steady pressure rise (mmHg) beta0 Q + beta2 omega^2 of eq. (1) at speed
    ``omega`` (rad/s) and flow (mL/s); parameters at p[P:]."""
    return p[P + Par.PUMP_BETA0] * q_ml_s + p[P + Dv.BETA2_RAD] * omega * omega


@jit_inline
def rhs_lane(W, xo, do, j, P, U, p_in, p_out, r_in, pump_on):
    """Derivative of lane ``j``'s pump states, eqs. (1)-(3); branch-free (vectorises)."""
    L = LANES
    x = xo * L + j
    p = P * L + j
    q_p = W[x + St.Q_PUMP * L]
    omega = W[x + St.OMEGA * L]
    drive = (p_in - p_out - (W[p + Dv.R_PUMP * L] + r_in) * q_p
             + W[p + Dv.BETA2_RAD * L] * omega * omega)
    # out of the circuit the flow decays with the cannulae's time constant (as VentrAssist's)
    dq_p = (drive if pump_on else -q_p) * W[p + Dv.INV_L_PUMP * L]
    d_omega = omega_derivative_lane(W, p, U, j, omega, Dv.ROTOR_ON, Dv.INV_TAU_ROTOR,
                                    Dv.ACCEL_MAX)
    d = do * L + j
    W[d + St.Q_PUMP * L] = dq_p
    W[d + St.OMEGA * L] = d_omega


@jit_inline
def motor_taps(p, P, omega, omega_command, q_ml_s):
    """No motor model (S09 prescribes the speed): current, power and the device's flow
    estimate are unknown, so NaN (and left out of :attr:`SimaanAxial.provides`)."""
    return np.nan, np.nan, np.nan


class SimaanAxial(RotorPump):
    """The axial-flow pump of Simaan et al. 2009 (Choi et al. 1997's model) and cannulae."""

    name = "simaan-axial"
    description = ("Simaan et al. 2009 axial-flow LVAD (Choi 1997 head model, inlet and "
                   "outlet cannulae), 8000-18000 rpm")
    citation = ("Simaan MA et al., IEEE TCST 17(1):15-28, 2009; Choi S et al., Proc. ACC "
                "1997 (axial flow blood pump model); values as in AlaaLab/med-real2sim")
    parameters = PARAMETER_SPECS
    provides = ("pump_flow", "pump_head", "speed")
    # vadlab's choices (docs/models.md): the lowest speed at which the nominal patient's mean
    # pump flow exceeds 2.5 L/min, the nominal patient's support at a normal MAP, the end of
    # the open codes' ramp, and a margin above it
    speed_min_rpm = 8000.0
    nominal_speed_rpm = 10000.0
    speed_max_rpm = 18000.0
    speed_limit_rpm = 20000.0
    data_file = "simaan-axial.toml"
    derived = Dv

    @classmethod
    def check_values(cls, values: Mapping[str, float], origin: str = "<memory>") -> None:
        for name in ("pump_beta0", "pump_beta1"):
            v = values.get(name)
            if v is not None and v > 0.0:
                raise InputError(f"{origin}: parameters.{name}: must be <= 0 (C97's sign: "
                                 f"H = beta0 Q + beta1 dQ/dt + beta2 w^2), got {v}")
        li, lo, b1 = (values.get(k) for k in ("cannula_Li", "cannula_Lo", "pump_beta1"))
        if None not in (li, lo, b1) and not li + lo - b1 > 0.0:
            raise InputError(f"{origin}: parameters.cannula_Li: Li + Lo - beta1 must be > 0")

    @classmethod
    def kernel_parameters(cls, values: Mapping[str, float], dynamics: str = "instant"
                          ) -> np.ndarray:
        out = cls.kernel_row(values, dynamics)
        out[Dv.BETA2_RAD] = values["pump_beta2"] * RPM2_PER_RAD2_S2
        out[Dv.R_PUMP] = values["cannula_Ri"] + values["cannula_Ro"] - values["pump_beta0"]
        out[Dv.INV_L_PUMP] = 1.0 / (values["cannula_Li"] + values["cannula_Lo"]
                                    - values["pump_beta1"])
        return out

    @classmethod
    def fastest_rate(cls, values: Mapping[str, float], inlet_resistance_max: float = 0.0
                     ) -> float:
        """The cannula flow mode with the inlet's largest resistance: R/L of eq. (2)."""
        r = values["cannula_Ri"] + values["cannula_Ro"] - values["pump_beta0"]
        inertance = values["cannula_Li"] + values["cannula_Lo"] - values["pump_beta1"]
        return (r + inlet_resistance_max) / inertance


__all__ = ["FLOW", "N_KERNEL_PARAMS", "N_STATES", "PARAMETER_SPECS", "Par", "ROTOR_ON",
           "RPM2_PER_RAD2_S2", "SPEED", "SimaanAxial", "St", "flow_lane", "head", "motor_taps",
           "rhs_lane", "speed_command"]

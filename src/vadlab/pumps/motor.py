r"""The motor of a rotary blood pump and the signals the device itself reports: motor current,
electrical power and the flow it estimates from them (shared by vadlab's built-in pumps:
each binds :func:`motor_taps_for` to its kernel layout in one line).

Equations (numbered M1-M5 throughout vadlab; ``docs/pumps.md``)
----------------------------------------------------------------
(M1) *Blood viscosity* from the haematocrit :math:`H` (%):

.. math:: \mu(H) = \mu_p\, e^{k_\mu H / 100},\qquad \mu_p = 1.2\ \mathrm{mPa\,s},\quad
          k_\mu = \ln(3.5 / 1.2) / 0.45,

i.e. plasma at :math:`H = 0` and the 3.5 mPa s commonly assumed for whole blood at 45 %
(Fluids 2017;2(1):10, doi 10.3390/fluids2010010, "a nominal viscosity typically of
3.5 cP").  The exponential between those two anchors is an assumption (vadlab's; a
high-shear form, blood in a pump being sheared far above the aggregation range).

(M2) *Load torque* of the impeller (N m) at flow :math:`Q` (mL/s) and speed :math:`\omega`
(rad/s):

.. math:: T_L = b\,\frac{\mu(H)}{\mu(H_{ref})}\,\omega + c_{w3}\,\omega^3
          + (c_{qw2}\,\omega^2 + c_{qw}\,\omega)\,Q + c_{qq}\,Q^2 .

The first term is the fluid friction of the rotor's gaps (it scales with the viscosity:
this is why a device needs the patient's haematocrit); the rest is the hydraulic torque.
An axial pump uses Choi's form :math:`c_{w3}\omega^3 + c_{qw2} Q \omega^2` (Choi et al.
1997, as coded by Simaan et al. 2009); a centrifugal pump the Euler form
:math:`c_{qw} Q \omega + c_{qq} Q^2` with :math:`c_{qq} < 0` (the torque of a
backward-bladed impeller, :math:`\rho Q r_2 c_{u2}`, peaks and falls at high flow: the
current-flow map is then two-valued, as published for the HeartMate 3).

(M3) *Drive torque and current*: the torque the drive supplies keeps the rotor on the
trajectory of the pump's drive law (inverse dynamics of its eq. (3), rotor inertia
:math:`J`), and the motor current follows from the torque constant :math:`K_t`:

.. math:: T_e = J\,\dot\omega + T_L,\qquad i = T_e / K_t .

(M4) *Electrical power* of a brushless DC motor at steady current
(:math:`V = R\,i + K_e\,\omega`, :math:`K_e = K_t` in SI units):

.. math:: P = V\,i = T_e\,\omega + R\,i^2 .

(M5) *The device's flow estimate*: the flow on the rising branch of the *steady* map (M2)
-- no inertial term, the viscosity of the haematocrit entered in the device,
:math:`H_{set}` -- that gives the measured torque :math:`K_t i` at the measured speed:

.. math:: c_{qq}\,\hat Q^2 + \beta\,\hat Q + (T_0 - K_t i) = 0,\quad
          \beta = c_{qw2}\,\omega^2 + c_{qw}\,\omega,\quad
          T_0 = b\,\tfrac{\mu(H_{set})}{\mu(H_{ref})}\,\omega + c_{w3}\,\omega^3,

.. math:: \hat Q = \frac{2\,(K_t i - T_0)}{\beta + \sqrt{\beta^2 + 4\,c_{qq}\,(K_t i - T_0)}},

0 when :math:`K_t i < T_0`, the turning flow :math:`Q^* = -\beta / (2 c_{qq})` when the
torque lies above the map's peak (the square root's argument is negative), and at most the
display's :math:`\hat Q_{max}`.  Its error against the true flow is not put in: it arises
from the rotor's acceleration (the artificial pulse, speed changes), a haematocrit setting
that is not the patient's, and flows beyond :math:`Q^*` where one current means two flows.
"""

from __future__ import annotations

import math

import numpy as np

from vadlab._jit import jit_inline
from vadlab.blocks.base import ParameterSpec
from vadlab.errors import InputError
from vadlab.pumps.rotor import rotor_acceleration

#: Plasma viscosity (mPa s) and the exponent of (M1).
PLASMA_VISCOSITY_MPA_S = 1.2
VISCOSITY_EXPONENT = math.log(3.5 / PLASMA_VISCOSITY_MPA_S) / 0.45


def viscosity(hematocrit_percent: float) -> float:
    """Blood viscosity (mPa s) at a haematocrit (%), eq. (M1)."""
    return PLASMA_VISCOSITY_MPA_S * math.exp(VISCOSITY_EXPONENT * hematocrit_percent / 100.0)


def friction_at(b_ref: float, hematocrit: float, reference_hematocrit: float) -> float:
    """The gap-friction coefficient of (M2) at ``hematocrit`` (%) from its value ``b_ref``
    at ``reference_hematocrit``."""
    return b_ref * viscosity(hematocrit) / viscosity(reference_hematocrit)


@jit_inline
def load_torque(omega, q, friction, c_w3, c_qw2, c_qw, c_qq):
    """Load torque (N m) at speed ``omega`` (rad/s) and flow ``q`` (mL/s), eq. (M2)."""
    return (friction * omega + c_w3 * omega * omega * omega
            + (c_qw2 * omega * omega + c_qw * omega) * q + c_qq * q * q)


@jit_inline
def drive_current_power(torque, omega, kt, resistance):
    """``(current A, power W)`` of the drive torque ``torque`` (N m) at ``omega``, (M3)-(M4)."""
    current = torque / kt
    return current, torque * omega + resistance * current * current


@jit_inline
def estimated_flow(torque, omega, friction_set, c_w3, c_qw2, c_qw, c_qq, q_max):
    """The device's flow estimate (mL/s) from the measured torque ``kt * i`` (N m) and speed
    (rad/s), eq. (M5)."""
    t0 = friction_set * omega + c_w3 * omega * omega * omega
    beta = c_qw2 * omega * omega + c_qw * omega
    excess = torque - t0
    if excess <= 0.0 or beta <= 0.0:
        return 0.0
    disc = beta * beta + 4.0 * c_qq * excess
    if disc < 0.0:
        q = -beta / (2.0 * c_qq)         # above the map's peak: the turning flow
    else:
        q = 2.0 * excess / (beta + np.sqrt(disc))
    return q if q < q_max else q_max


__all__ = ["PLASMA_VISCOSITY_MPA_S", "VISCOSITY_EXPONENT", "drive_current_power",
           "estimated_flow", "friction_at", "load_torque", "viscosity"]


# --- the parameters every built-in pump's motor declares -------------------------------
#: The motor's parameters (appended to a pump's own; ``docs/pumps.md`` gives each value's
#: source per pump).
MOTOR_PARAMETER_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec("motor_kt", "N*m/A", "Motor torque constant (= back-EMF constant in SI), (M3)"),
    ParameterSpec("motor_resistance", "ohm", "Motor winding resistance, (M4)"),
    ParameterSpec("rotor_inertia", "kg*m^2", "Rotor moment of inertia J, (M3)"),
    ParameterSpec("friction_b", "N*m*s/rad",
                  "Gap-friction torque per rad/s at the reference haematocrit, (M2)",
                  positive=False),
    ParameterSpec("torque_w3", "N*m*s^3/rad^3", "Load torque: omega^3 term, (M2)", positive=False),
    ParameterSpec("torque_qw2", "N*m*s^3/(mL*rad^2)", "Load torque: Q*omega^2 term, (M2)",
                  positive=False),
    ParameterSpec("torque_qw", "N*m*s^2/(mL*rad)", "Load torque: Q*omega term, (M2)",
                  positive=False),
    ParameterSpec("torque_qq", "N*m*s^2/mL^2", "Load torque: Q^2 term, (M2)", positive=False),
    ParameterSpec("blood_hematocrit", "%", "The patient's haematocrit (sets the blood's "
                                           "viscosity, (M1))"),
    ParameterSpec("estimator_hematocrit", "%", "The haematocrit entered in the device: the "
                                               "viscosity its flow estimate assumes, (M5)"),
    ParameterSpec("reference_hematocrit", "%", "The haematocrit at which friction_b holds"),
    ParameterSpec("estimator_flow_max", "L/min", "Largest flow the device reports, (M5)"),
)

#: The motor's derived constants (names in a pump's ``Dv``), in the order
#: :func:`motor_kernel_values` gives them: the gap friction of (M2) at the patient's
#: haematocrit, at the device's setting, and the largest flow the device reports (mL/s).
MOTOR_DERIVED = ("FRICTION", "FRICTION_SET", "FLOW_ESTIMATE_MAX")

#: Haematocrits (%) the motor model accepts.
HEMATOCRIT_RANGE = (10.0, 70.0)


def check_motor_values(values, origin: str, pump: str) -> None:
    """One-line InputError for a motor value no blood or motor has."""
    lo, hi = HEMATOCRIT_RANGE
    for key in ("blood_hematocrit", "estimator_hematocrit", "reference_hematocrit"):
        if not lo <= values[key] <= hi:
            raise InputError(f"{origin}: parameters.{key}: {values[key]:g} % is not a "
                             f"haematocrit of blood ({lo:g}-{hi:g} %) (pump {pump})")


def motor_kernel_values(values) -> tuple[float, float, float]:
    """``(friction at the patient's haematocrit, friction at the device's setting, largest
    reported flow in mL/s)``: the motor's derived kernel constants."""
    ref = values["reference_hematocrit"]
    return (friction_at(values["friction_b"], values["blood_hematocrit"], ref),
            friction_at(values["friction_b"], values["estimator_hematocrit"], ref),
            values["estimator_flow_max"] / 0.06)


def motor_taps_for(Par, Dv):
    """A pump's ``motor_taps(p, P, omega, omega_command, q_ml_s)`` -- ``(current A, power W,
    the device's flow estimate mL/s)`` at rotor speed ``omega``, the command it is driven
    towards (rad/s) and the flow ``q_ml_s``, eqs. (M2)-(M5) -- for its kernel layout:
    ``Par`` holding :data:`MOTOR_PARAMETER_SPECS`, ``Dv`` the drive's derived constants
    (:data:`vadlab.pumps.rotor.ROTOR_DERIVED`) and :data:`MOTOR_DERIVED`.  The torque is
    that of the rotor's acceleration under its drive law (R1) plus the load (M2)."""
    rotor_on, inv_tau, accel_max = int(Dv.ROTOR_ON), int(Dv.INV_TAU_ROTOR), int(Dv.ACCEL_MAX)
    inertia, kt, resistance = int(Par.ROTOR_INERTIA), int(Par.MOTOR_KT), int(Par.MOTOR_RESISTANCE)
    w3, qw2, qw, qq = (int(Par.TORQUE_W3), int(Par.TORQUE_QW2), int(Par.TORQUE_QW),
                       int(Par.TORQUE_QQ))
    friction, friction_set, flow_max = (int(Dv.FRICTION), int(Dv.FRICTION_SET),
                                        int(Dv.FLOW_ESTIMATE_MAX))

    @jit_inline
    def motor_taps(p, P, omega, omega_command, q_ml_s):
        """``(current A, power W, the device's flow estimate mL/s)``, eqs. (M2)-(M5)."""
        acc = 0.0
        if p[P + rotor_on] > 0.5:            # the acceleration of drive law (R1)
            acc = rotor_acceleration(omega_command, omega, p[P + inv_tau], p[P + accel_max])
        c_w3, c_qw2, c_qw, c_qq = p[P + w3], p[P + qw2], p[P + qw], p[P + qq]
        torque = p[P + inertia] * acc + load_torque(omega, q_ml_s, p[P + friction],
                                                    c_w3, c_qw2, c_qw, c_qq)
        current, power = drive_current_power(torque, omega, p[P + kt], p[P + resistance])
        q_estimate = estimated_flow(torque, omega, p[P + friction_set], c_w3, c_qw2, c_qw,
                                    c_qq, p[P + flow_max])
        return current, power, q_estimate

    return motor_taps


__all__ += ["HEMATOCRIT_RANGE", "MOTOR_DERIVED", "MOTOR_PARAMETER_SPECS", "check_motor_values",
            "motor_kernel_values", "motor_taps_for"]

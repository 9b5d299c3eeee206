r"""``heartmate3``: the HeartMate 3 (Abbott), a centrifugal LVAD with a magnetically levitated
rotor, its cannulae, drive, motor and artificial pulse.

Governing equations
-------------------
Eqs. (1)-(3) and (5) are (S1)-(S4) of :mod:`vadlab.pumps.surface_pump`, whose kernels this
file binds; it adds the artificial pulse (4) and holds the pump's data.

(1) *Head*: the surface (H) of :mod:`vadlab.pumps.head_surface`,

.. math:: H = k_0\,\omega^2 + k_1\,Q\,\omega + k_2\,Q^2 + k_3\,Q^3/\omega
          \quad (\omega \text{ in krpm}, Q \text{ in L/min}),

fitted (``scipy.optimize.least_squares``) to the 37 points digitised from the HeartMate 3
H-Q curves at 3000-9000 rpm in the open model of Bonnemain et al. (repository
matthiaszeller/VAD-0D-DNN, ``notebooks/N1-HQ-curve-HMIII.ipynb``; the points are in
``data/pumps/heartmate3.toml`` with their source; that they are the IFU's Figure 1.3 is
not verified).  RMSE 2.85 mmHg over all points (per speed: ``docs/pumps.md``).

(2) *Cannulae and flow*, :math:`Q_p` in mL/s:

.. math:: L\,\frac{dQ_p}{dt} = H - (P_{out} - P_{in}) - (R_c + R_{in})\,Q_p ,

:math:`R_c`, :math:`L`: the inflow and outflow cannulae of the Simaan et al. axial-pump
model (:math:`R_i = R_o` = 0.0677 mmHg s/mL, :math:`L_i = L_o` = 0.0127 mmHg s^2/mL, plus
the pump's own 0.027 mmHg s^2/mL; code of Simaan et al. 2008 in AlaaLab/med-real2sim):
the HeartMate 3's own values are not published, so these are an assumption.

(3) *Drive*: the rotor follows the command as a first-order lag with an acceleration limit
(the form of the VentrAssist block),

.. math:: \frac{d\omega}{dt} = \operatorname{clip}\left(\frac{\omega^* - \omega}{\tau_r},
          -a_{max}, a_{max}\right),

with :math:`\tau_r` = 20 ms and :math:`a_{max}` = 40 000 rpm/s (assumptions: fast enough to
follow the artificial pulse's 4000 rpm step within its 0.2 s, as the rotor followed
1500 <-> 5500 rpm steps at 60 bpm in a sheep, Artif Organs 2006;30(8):638-42).

(4) *Artificial pulse* (the speed command :math:`\omega^*` for a set speed
:math:`n_{set}` at time :math:`t`; phase :math:`\phi = t \bmod T_p`):

.. math:: n^* = n_{set} - \Delta_{down} \;(\phi < t_{down}),\quad
          n_{set} + \Delta_{up} \;(t_{down} \le \phi < t_{down} + t_{up}),\quad
          n_{set} \text{ otherwise},

only while ``pulse_on`` = 1 and :math:`n_{set} \ge` ``pulse_min_speed_rpm``.
:math:`T_p` = 2.0 s and the 4000 rpm threshold are the manufacturer's ("Starting at
4,000 rpm, the HeartMate 3 LVAD has an artificial pulse that is activated every 2
seconds", Abbott, HeartMate 3 LVAD Pump Parameter Overview); the depth (2000 rpm down,
2000 rpm up) and durations (0.15 s = 7.5 % of the period down, then 0.20 s = 10 % up) are
from the open Modelica model ``VAD2`` (matthiaszeller/VAD-0D-DNN,
``modelica/original/Mathcard.mo``), not from a manufacturer's or clinical source.  The
schedule starts at t = 0 (the Modelica model's first dip comes at 2 s).

(5) *Motor and the device's signals*: eqs. (M1)-(M5) of :mod:`vadlab.pumps.motor` with the
Euler (centrifugal) load torque; the flow estimate inverts the current at the measured
speed with the viscosity of the device's haematocrit setting ("Flow is an estimate that is
derived from a calculation of fixed speed, power and the patient's hematocrit value",
Abbott; the estimate follows the torque-generating current with r^2 > 0.99 and the
current-flow map is two-valued, Sci Rep 2025, doi 10.1038/s41598-025-03743-9).  The motor
constants are not published: vadlab's assumptions (``data/pumps/heartmate3.toml``).

Operating range 3000-9000 rpm (Abbott); 5400 rpm as the typical set speed (vadlab's
choice within the 5300 +/- 260 rpm at discharge of Bansal et al., J Card Surg 2022,
doi 10.1111/jocs.16452).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from vadlab._jit import jit, jit_inline
from vadlab.blocks.base import ParameterSpec
from vadlab.blocks.signals import RPM_TO_RAD_S
from vadlab.errors import InputError
from vadlab.pumps.motor import motor_taps_for
from vadlab.pumps.rotor import FLOW, N_STATES, SPEED, St, flow_lane, kernel_layout
from vadlab.pumps.surface_pump import (
    SURFACE_DERIVED,
    SurfacePump,
    surface_kernels,
    surface_pump_parameters,
)

PARAMETER_SPECS = surface_pump_parameters((
    ParameterSpec("pulse_on", "1", "Artificial pulse: 1 on, 0 off", positive=False),
    ParameterSpec("pulse_period_s", "s", "Artificial pulse: period"),
    ParameterSpec("pulse_down_s", "s", "Artificial pulse: duration of the speed dip"),
    ParameterSpec("pulse_up_s", "s", "Artificial pulse: duration of the speed rise after it"),
    ParameterSpec("pulse_depth_rpm", "rpm", "Artificial pulse: speed dip below the set speed"),
    ParameterSpec("pulse_rise_rpm", "rpm", "Artificial pulse: speed rise above the set speed"),
    ParameterSpec("pulse_min_speed_rpm", "rpm",
                  "Artificial pulse: the lowest set speed at which it runs"),
))
Par, Dv, N_KERNEL_PARAMS = kernel_layout(PARAMETER_SPECS, SURFACE_DERIVED, __name__)
ROTOR_ON = int(Dv.ROTOR_ON)
#: the kernels of eqs. (1)-(3) and (5), bound to this layout
head, rhs_lane = surface_kernels(Par, Dv)
motor_taps = motor_taps_for(Par, Dv)

#: Tolerance (s) of the pulse's phase boundaries: a sample time ``k / fs`` that lands on a
#: boundary up to rounding is on its later side.
_PHASE_EPS = 1e-9


@jit_inline
def pulse_rpm(rpm, t, on, period, down, up, depth, rise, min_speed):
    """The artificial pulse's speed (rpm) for set speed ``rpm`` at time ``t`` (s), eq. (4)."""
    if on < 0.5 or rpm < min_speed:
        return rpm
    phase = t - period * np.floor(t / period)
    if phase < down - _PHASE_EPS:
        return rpm - depth
    if phase < down + up - _PHASE_EPS:
        return rpm + rise
    return rpm


@jit
def pulse_rpm_at(rpm, t, on, period, down, up, depth, rise, min_speed):
    """:func:`pulse_rpm` callable from Python (figures, tests)."""
    return pulse_rpm(rpm, t, on, period, down, up, depth, rise, min_speed)


@jit_inline
def speed_command(p, P, rpm, t):
    """The rotor's speed command (rad/s) for set speed ``rpm`` at time ``t``: the artificial
    pulse, eq. (4)."""
    return pulse_rpm(rpm, t, p[P + Par.PULSE_ON], p[P + Par.PULSE_PERIOD_S],
                     p[P + Par.PULSE_DOWN_S], p[P + Par.PULSE_UP_S], p[P + Par.PULSE_DEPTH_RPM],
                     p[P + Par.PULSE_RISE_RPM], p[P + Par.PULSE_MIN_SPEED_RPM]) * RPM_TO_RAD_S


class HeartMate3(SurfacePump):
    """HeartMate 3 (Abbott): centrifugal, magnetically levitated, with an artificial pulse."""

    name = "heartmate3"
    description = ("HeartMate 3 centrifugal LVAD (H-Q surface fitted to the digitised curves, "
                   "artificial pulse), 3000-9000 rpm")
    citation = ("H-Q points and artificial pulse: Bonnemain et al.'s open model "
                "(matthiaszeller/VAD-0D-DNN, Mathcard.mo VAD2, N1-HQ-curve-HMIII.ipynb); speed "
                "range, pulse threshold and period, PI, flow estimate: Abbott, HeartMate 3 LVAD "
                "Pump Parameter Overview; cannulae: Simaan et al. 2008/2009; typical speed: "
                "Bansal et al., J Card Surg 2022")
    parameters = PARAMETER_SPECS
    provides = ("pump_flow", "pump_head", "speed", "motor_current", "motor_power",
                "pump_flow_estimate")
    artificial_pulse = True
    speed_min_rpm = 3000.0
    speed_max_rpm = 9000.0
    nominal_speed_rpm = 5400.0
    # the artificial pulse's top at the highest set speed (9000 + 2000 rpm)
    speed_limit_rpm = 11000.0
    data_file = "heartmate3.toml"
    derived = Dv
    # the published curves' largest flow per krpm (11 L/min at 9 krpm, 7.4 at 6), with a
    # margin
    flow_per_krpm_max = 1.9

    @classmethod
    def check_values(cls, values: Mapping[str, float], origin: str = "<memory>") -> None:
        super().check_values(values, origin)
        if values["pulse_on"] not in (0.0, 1.0):
            raise InputError(f"{origin}: parameters.pulse_on: must be 1 (on) or 0 (off) for "
                             f"the {cls.name} pump's artificial pulse, got "
                             f"{values['pulse_on']:g}")
        if values["pulse_down_s"] + values["pulse_up_s"] >= values["pulse_period_s"]:
            raise InputError(f"{origin}: parameters.pulse_down_s + pulse_up_s must be shorter "
                             f"than pulse_period_s ({values['pulse_period_s']:g} s)")

    @classmethod
    def pulse_schedule(cls, values: Mapping[str, float], rpm: float):
        """``(period_s, (step times within the period, s))`` of the speed steps at set
        speed ``rpm`` (None when the pulse is off or the speed below its threshold)."""
        if values["pulse_on"] < 0.5 or rpm < values["pulse_min_speed_rpm"]:
            return None
        down, up = values["pulse_down_s"], values["pulse_up_s"]
        return float(values["pulse_period_s"]), (0.0, float(down), float(down + up))


__all__ = ["FLOW", "HeartMate3", "N_KERNEL_PARAMS", "N_STATES", "PARAMETER_SPECS", "Par",
           "ROTOR_ON", "SPEED", "St", "flow_lane", "head", "motor_taps", "pulse_rpm",
           "pulse_rpm_at", "rhs_lane", "speed_command"]

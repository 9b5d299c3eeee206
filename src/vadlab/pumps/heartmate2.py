r"""``heartmate2``: the HeartMate II (Thoratec, now Abbott), an axial-flow LVAD, with its
cannulae, drive and motor.

Governing equations
-------------------
Eqs. (1)-(4) are (S1)-(S4) of :mod:`vadlab.pumps.surface_pump`, whose kernels this file binds;
it holds the pump's data and where each number comes from.

(1) *Head*: the surface (H) of :mod:`vadlab.pumps.head_surface`,

.. math:: H = k_0\,\omega^2 + k_1\,Q\,\omega + k_2\,Q^2 + k_3\,Q^3/\omega
          \quad (\omega \text{ in krpm}, Q \text{ in L/min}),

fitted (``scipy.optimize.least_squares``) to points implied by the open Modelica model
``VAD`` (matthiaszeller/VAD-0D-DNN, ``modelica/original/Mathcard.mo``; its README names
it the HeartMate II; where its coefficients come from is not stated), which gives the flow
as a quadratic of the pressure rise at 8000, 9000 and 10 000 rpm with a flow cap: six
points per speed, evenly spaced in pressure from the cap to zero flow (the range where the
quadratics hold; ``data/pumps/heartmate2.toml``).  RMSE 1.19 mmHg over all points.

(2) *Cannulae and flow*, :math:`Q_p` in mL/s:

.. math:: L\,\frac{dQ_p}{dt} = H - (P_{out} - P_{in}) - (R_c + R_{in})\,Q_p ,

:math:`R_c`, :math:`L`: the inflow and outflow cannulae and the pump inertance of the
Simaan et al. axial-pump model (code of Simaan et al. 2008 in AlaaLab/med-real2sim).

(3) *Drive*: the rotor follows the command as a first-order lag with an acceleration limit
(the form of the VentrAssist block; :math:`\tau_r` = 20 ms, :math:`a_{max}` =
20 000 rpm/s: assumptions).

(4) *Motor and the device's signals*: eqs. (M1)-(M5) of :mod:`vadlab.pumps.motor` with the
load torque of Choi et al. 1997 as coded by Simaan et al. 2009 (lfelipev/sp_controller),
:math:`J\dot\omega = T_e - B\omega - (a_0\omega^3 + a_1 Q\omega^2)`, J = 0.916e-6 kg m^2,
B = 0.66e-6, a0 = 0.738e-12, a1 = 0.198e-10 (SI, Q in mL/s): a generic axial pump, not a
validated HeartMate II (an assumption).  The device estimates the flow from its power ("an
estimated value based on pump power", HeartMate II LVAS manual): with (M4) power and current
are one-to-one at a given speed, and (M5) inverts the current.  The motor constants
:math:`K_t`, :math:`R` are not published (vadlab's assumptions).

Operating range 6000-15 000 rpm; 9400 rpm as the typical set speed (vadlab's choice within
8600-9800 rpm; "clinical pump speed (typically 9000 r.p.m.)", Noor et al., Eur J Heart Fail
2012;14(6):613-20).  No artificial pulse.
"""

from __future__ import annotations

from vadlab.pumps.motor import motor_taps_for
from vadlab.pumps.rotor import FLOW, N_STATES, SPEED, St, flow_lane, kernel_layout, speed_command
from vadlab.pumps.surface_pump import (
    SURFACE_DERIVED,
    SurfacePump,
    surface_kernels,
    surface_pump_parameters,
)

PARAMETER_SPECS = surface_pump_parameters()
Par, Dv, N_KERNEL_PARAMS = kernel_layout(PARAMETER_SPECS, SURFACE_DERIVED, __name__)
ROTOR_ON = int(Dv.ROTOR_ON)
#: the kernels of eqs. (1)-(3) and (4), bound to this layout
head, rhs_lane = surface_kernels(Par, Dv)
motor_taps = motor_taps_for(Par, Dv)


class HeartMate2(SurfacePump):
    """HeartMate II (Thoratec/Abbott): axial flow, no artificial pulse."""

    name = "heartmate2"
    description = ("HeartMate II axial LVAD (H-Q surface fitted to the open model's curves, "
                   "Choi's rotor torque), 6000-15000 rpm")
    citation = ("H-Q: the open Modelica model VAD (matthiaszeller/VAD-0D-DNN, Mathcard.mo); "
                "rotor and cannulae: Choi et al. 1997 and Simaan et al. 2008/2009 as coded in "
                "lfelipev/sp_controller and AlaaLab/med-real2sim; PI and flow estimate: "
                "HeartMate II LVAS manual; typical speed: Noor et al., Eur J Heart Fail 2012")
    parameters = PARAMETER_SPECS
    provides = ("pump_flow", "pump_head", "speed", "motor_current", "motor_power",
                "pump_flow_estimate")
    speed_min_rpm = 6000.0
    speed_max_rpm = 15000.0
    nominal_speed_rpm = 9400.0
    speed_limit_rpm = 15000.0
    data_file = "heartmate2.toml"
    derived = Dv
    # the points' largest flow per krpm (about 0.8 L/min at 10 krpm), with a margin
    flow_per_krpm_max = 1.5


__all__ = ["FLOW", "HeartMate2", "N_KERNEL_PARAMS", "N_STATES", "PARAMETER_SPECS", "Par",
           "ROTOR_ON", "SPEED", "St", "flow_lane", "head", "motor_taps", "rhs_lane",
           "speed_command"]

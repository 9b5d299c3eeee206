r"""``lim2010-reflex``: the Lim et al. 2010 model with three switchable parts the field uses
-- a carotid baroreflex, ventricular interdependence and a pressure-triggered suction law.

Why a subclass block and not switches inside ``lim2010``
--------------------------------------------------------
``lim2010`` is the paper's plant: every golden number, ``--paper`` and the Table V
reproduction run on it.  The three parts need a state (the septal volume's warm start), a
memory of a few thousand floats (the reflex's filters and delay line) and extra work in
the right-hand side; inside ``lim2010`` every paper run would carry them, and a change of
the compiled arithmetic could move the paper's bits.  As a block that subclasses
``lim2010`` (it reuses ``lim2010``'s kernels wherever nothing changes, and keeps
``lim2010``'s parameter, state, input and scratch layouts as the leading part of its own,
so those kernels read its arrays unchanged) the paper's model stays exactly what it was,
and with its switches off this model gives ``lim2010``'s numbers bit for bit
(``tests/unit/model/test_lim2010_reflex.py``).  Its right-hand side is ``lim2010``'s
circuit (:func:`vadlab.circulation.lim2010.circuit_lane`: flows, balances, suction
relaxation, reservoir) and pressures (:func:`vadlab.circulation.lim2010.atria_and_vessels`)
with this model's ventricles, venous unstressed volume, suction target and pulmonary branch
put in: equations (1)-(7) are written once, in ``lim2010``.

Governing equations
-------------------
Equations (1)-(7) are ``lim2010``'s (:mod:`vadlab.circulation.lim2010`).  Each switch is a
parameter of the preset file (1 on, 0 off):

``interdependence`` -- (8)-(10) replace the ventricles' pressures of (2);
``suction_pressure`` -- (11) replaces the volume-triggered suction target of (6);
``baroreflex`` -- (12)-(16) set, once per 200 Hz sample, the heart period, the LV and RV
end-systolic elastances, the systemic resistance ``Rsa`` and the systemic venous unstressed
volume ``Vusv`` that (1)-(3) use;
``pulmonary_implicit`` -- a solver switch, not physiology: (17) takes the pulmonary
inertial branch of (4) over the integrator step.

(8) *Septum and free walls* (Smith, Chase, Nokes, Shaw & Wake 2004, Med Eng Phys
26:131-139, their eqs. 9-17): the septum's volume :math:`V_{spt}` shifts volume between the
ventricles' free walls, :math:`V_{lvf} = V_{lv} - V_{spt}`, :math:`V_{rvf} = V_{rv} +
V_{spt}`; each free wall and the septum obey the elastance law of (2) without the
surrounding pressure,

.. math:: P_x = e\,E_{es,x}(V_x - V_{d,x}) + (1 - e)\,P_{0,x}(e^{\lambda_x (V_x - V_{0,x})} - 1),
          \quad x \in \{lvf, rvf, spt\},

with the ventricular activation :math:`e` of (3), and the septum balances the free walls:

.. math:: r(V_{spt}) = P_{spt}(V_{spt}) - P_{lvf}(V_{lv} - V_{spt}) + P_{rvf}(V_{rv} + V_{spt}) = 0.

(9) *Pericardium* (Smith et al. 2004): :math:`P_{pcd} = P_{0,pcd}(e^{\lambda_{pcd}(V_{lv} +
V_{rv} - V_{0,pcd})} - 1)`, and the ventricles' pressures are

.. math:: P_{lv} = P_{lvf} + P_{pcd} + P_{thor}, \qquad P_{rv} = P_{rvf} + P_{pcd} + P_{thor}.

(10) *Solving (8)*: one Newton step :math:`\delta = -r/r'` from a warm start
:math:`\hat V_{spt}` (a state), with :math:`r' = P'_{spt} + P'_{lvf} + P'_{rvf} > 0`, and the
free-wall pressures carried to :math:`\hat V_{spt} + \delta` by their slopes (exact for the
linear systolic part); the warm start follows the solution,
:math:`d\hat V_{spt}/dt = k_{spt}(\hat V_{spt} + \delta - \hat V_{spt})` with
:math:`k_{spt}` = 1000 1/s.  A function of the state alone, so a patient's bits do not
depend on its batch; the residual after the step is checked against a fully converged
solve in the tests.  With the switch off, :math:`V_{spt} = P_{pcd} = 0` and (2) holds.

(11) *Pressure-triggered suction* (the law of Simaan, Ferreira, Chen, Antaki & Galati
2009, IEEE Trans Control Syst Technol 17(1):15-28, as coded in open implementations of
their model, applied to the LV's transmural pressure): the inlet's suction resistance
relaxes (time constant ``suction_tau``, as in (6)) towards

.. math:: R_{suc,\infty} = \min\left(\alpha\,(\bar x - P_{tm}),\ R_{max}\right) \text{ if }
          P_{tm} < \bar x, \text{ else } 0, \qquad P_{tm} = P_{lv} - P_{thor},

:math:`\alpha` = ``suction_alpha`` (3.5 mmHg s/mL per mmHg), :math:`\bar x` =
``suction_p_threshold`` (1 mmHg).  Simaan's model has no intrathoracic pressure, so his
:math:`P_{lv}` is both the absolute and the transmural pressure; here the collapse of the
inlet is driven by the pressure across the LV wall: the inlet collapses when the LV
pressure nears the pressure around the heart (``Pthor``), whatever the volume at which that
happens, so its onset moves with the patient's filling.  A beat is a suction beat when the
suction resistance exceeded ``suction_flag_r`` during it.

(12) *Carotid afferent* (Ursino 1998, Am J Physiol 275:H1733): the sensed pressure
:math:`P_{cs}` (the aortic pressure of (1)) through a lead-lag filter and a sigmoid,

.. math:: \tau_p \frac{d\tilde P}{dt} = P_{cs} + \tau_z \frac{dP_{cs}}{dt} - \tilde P,
          \qquad f_{cs} = \frac{f_{min} + f_{max}\,e^{(\tilde P - P_n)/k_a}}
                               {1 + e^{(\tilde P - P_n)/k_a}},

integrated without the derivative as :math:`\tilde P = z + (\tau_z/\tau_p) P_{cs}`,
:math:`\tau_p\,dz/dt = (1 - \tau_z/\tau_p) P_{cs} - z`.

(13) *Efferents* (Ursino 1998): sympathetic
:math:`f_{es} = f_{es,\infty} + (f_{es,0} - f_{es,\infty})\,e^{-k_{es} f_{cs}}`, vagal
:math:`f_{ev} = (f_{ev,0} + f_{ev,\infty} e^{(f_{cs} - f_{cs,0})/k_{ev}}) /
(1 + e^{(f_{cs} - f_{cs,0})/k_{ev}})`.

(14) *Effector activities* (Ursino 1998), with pure delays :math:`D_\theta` (a delay line of
the efferent firing in the model's memory, one entry per sample, read with linear
interpolation) and first-order dynamics:

.. math:: \sigma_\theta(t) = \ln\left(\max(f_{es}(t - D_\theta) - f_{es,min}, 0) + 1\right),
          \quad \tau_\theta\,\frac{dy_\theta}{dt} = \sigma_\theta - y_\theta
          \quad (\theta = E, R, V, T_s);\qquad
          \tau_{T_v}\,\frac{dy_{T_v}}{dt} = f_{ev}(t - D_{T_v}) - y_{T_v}.

The LV and RV elastances share Ursino's delay and time constant (2 s, 8 s), and so do the
splanchnic and extrasplanchnic resistances (2 s, 6 s) and unstressed volumes (5 s, 20 s):
one activity each.  Advanced once per sample, exactly for the held input (the reflex is
slow: its fastest time constant is 1.5 s).

(15) *Ursino's effectors*, with the reflex gain :math:`g` (``baro_gain``; 1 = Ursino's, 0 =
open loop) scaling the activities' departure from their values :math:`y^*` at the set
point (:math:`\tilde P = P_n`): :math:`\bar y = y^* + g\,(y - y^*)`, and

.. math::
    E(\bar y) = E_0 + G_E\,\bar y_E,\qquad
    R(\bar y) = \frac{(R_{sp,0} + G_{sp}\bar y_R)(R_{ep,0} + G_{ep}\bar y_R)}
                     {R_{sp,0} + G_{sp}\bar y_R + R_{ep,0} + G_{ep}\bar y_R},\qquad
    V_u(\bar y) = V_{u,sv,0} + V_{u,ev,0} + (G_{sv} + G_{ev})\,\bar y_V,\qquad
    T(\bar y) = T_0 + G_{T_s}\bar y_{T_s} + G_{T_v}\bar y_{T_v}

(splanchnic and extrasplanchnic beds in parallel, as in Ursino's circuit).

(16) *The patient's parameters at the set point*: the reflex scales each of the patient's
own values as Ursino's effector scales his own from the set point,

.. math:: E_{es,lvf}' = E_{es,lvf}\frac{E_{lv}(\bar y)}{E_{lv}(y^*)},\ \
          E_{es,rvf}' = E_{es,rvf}\frac{E_{rv}(\bar y)}{E_{rv}(y^*)},\ \
          R_{sa}' = R_{sa}\frac{R(\bar y)}{R(y^*)},\ \
          V_{usv}' = V_{usv}\frac{V_u(\bar y)}{V_u(y^*)},\ \
          T' = T\,\frac{T(\bar y)}{T(y^*)}

(:math:`T` the scenario's heart period; :math:`T'` bounded by ``baro_period_min`` and
``baro_period_max``).  A patient whose sensed pressure sits at :math:`P_n` has exactly its
preset's values; ``baro_pn`` is its baroreflex set point.

(17) *The pulmonary inertial branch over the step* (numerical).  The branch's mode,
:math:`-R_{pa}/L_{pa}` (3600 1/s at the ``clinical`` patient's Rpa of 0.277 mmHg s/mL), is
outside the explicit integrator's stability region at the 1 ms step; taken explicitly it
makes the engine refine the step (8 substeps instead of 5: 1.6 times the cost of a run).
With the switch on, the flow's rate is that of backward Euler on its resistive term with
the pressure difference carried to the end of the step by its rate (linearly implicit, as
``simaan2009`` takes its aortic valve; ``h`` the step, ``S_STEP``):

.. math:: \dot Q_{pa} = \frac{P_{pa} - P_{pu} - R_{pa} Q_{pa} + h\,(\dot P_{pa} - \dot P_{pu})}
                            {L_{pa} + h R_{pa}},\qquad
          \dot P_{pa} = E_{pa}(Q_{pv} - Q_{pa}),\quad \dot P_{pu} = E_{pu}(Q_{pa} - Q_{pu}).

At :math:`h = 0` it is (4); :math:`h` times its rate stays below 1 at any step (stable), its
equilibria are (4)'s, and on the slow manifold it lags the quasi-steady flow
:math:`\Delta P/R_{pa}` by (4)'s own :math:`L_{pa}/R_{pa}` to first order (the
:math:`h\dot P` term puts back what :math:`hR_{pa}` adds to the inertance), so the
difference from (4) is of the order of :math:`h L_{pa}/R_{pa}` times the flow's second
derivative; ``tests/integration/test_convergence.py`` bounds it against a solve_ivp
reference.  Off, the branch is (4) exactly (lim2010's bits).

State vector: ``lim2010``'s fourteen states, then the septal volume's warm start (mL).
Memory (:mod:`vadlab.blocks.kernel_defaults`): the afferent filter, the five activities,
the delay line's write position, the run's constants of (12)-(14) (the exact steps' decays
:math:`e^{-\Delta t/\tau}` and the delays in whole samples and a fraction, made at a run's
first sample and kept with the sample rate and parameters they were made from: a state
carried to another rate or patient makes them anew), and the delay lines of the sympathetic
and vagal firing.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Mapping

import numpy as np

from vadlab._jit import LANES, exp, jit_inline
from vadlab.blocks.base import ParameterSpec, StateSpec
from vadlab.circulation import lim2010 as base
from vadlab.circulation.lim2010 import (  # noqa: F401  (kernels reused unchanged)
    IN_HEART_PERIOD,
    N_ACT,
    N_TAPS,
    N_VOLUMES,
    TAP_P_AO,
    TAP_P_LA,
    TAP_P_LV,
    V_LV,
    Ac,
    Dv,
    In,
    Lim2010,
    Par,
    St,
    activations,
    activations_lane,
    atria_and_vessels,
    circuit_lane,
    record,
    store_taps,
    suction_law,
)
from vadlab.errors import InputError

#: The warm start of the septal volume follows the solution of (8) at this rate (1/s).
SEPTUM_TRACKING_RATE = 1000.0
#: Capacity of each delay line (samples): 10 s at 200 Hz.
HISTORY = 2048

_SWITCHES = ("baroreflex", "interdependence", "suction_pressure", "pulmonary_implicit")

_OWN = [
    ParameterSpec("baroreflex", "1", "Switch: Ursino 1998 carotid baroreflex on (1) or off (0)",
                  positive=False),
    ParameterSpec("interdependence", "1",
                  "Switch: septum and pericardium (Smith et al. 2004) on (1) or off (0)",
                  positive=False),
    ParameterSpec("suction_pressure", "1",
                  "Switch: pressure-triggered suction (1) or lim2010's volume law (0)",
                  positive=False),
    ParameterSpec("pulmonary_implicit", "1",
                  "Solver switch: the pulmonary inertial branch taken linearly implicitly "
                  "over the integrator step (1) or explicitly as in lim2010 (0)",
                  positive=False),
    # septum and pericardium (8)-(9)
    ParameterSpec("Eesspt", "mmHg/mL", "Septum end-systolic elastance"),
    ParameterSpec("Vdspt", "mL", "Septum end-systolic volume at zero pressure", positive=False),
    ParameterSpec("P0spt", "mmHg", "Septum end-diastolic stiffness scaling term"),
    ParameterSpec("lambda_spt", "1/mL", "Septum end-diastolic stiffness coefficient"),
    ParameterSpec("V0spt", "mL", "Septum end-diastolic volume at zero pressure",
                  positive=False),
    ParameterSpec("P0pcd", "mmHg", "Pericardium stiffness scaling term"),
    ParameterSpec("lambda_pcd", "1/mL", "Pericardium stiffness coefficient"),
    ParameterSpec("V0pcd", "mL", "Pericardium: ventricular volume at zero pericardial pressure"),
    # pressure-triggered suction (11)
    ParameterSpec("suction_alpha", "s/mL",
                  "Suction resistance per mmHg of LV pressure below the threshold"),
    ParameterSpec("suction_p_threshold", "mmHg",
                  "Suction threshold on the LV transmural pressure (LV minus intrathoracic)", positive=False),
    ParameterSpec("suction_flag_r", "mmHg*s/mL",
                  "Suction resistance above which a beat counts as a suction beat"),
    # baroreflex (12)-(16)
    ParameterSpec("baro_gain", "1", "Baroreflex gain (1: Ursino's; 0: open loop)",
                  positive=False),
    ParameterSpec("baro_pn", "mmHg", "Baroreflex set point (carotid sigmoid centre)"),
    ParameterSpec("baro_ka", "mmHg", "Carotid sigmoid slope parameter"),
    ParameterSpec("baro_tau_p", "s", "Afferent lead-lag filter: pole time constant"),
    ParameterSpec("baro_tau_z", "s", "Afferent lead-lag filter: zero time constant"),
    ParameterSpec("baro_fmin", "1/s", "Afferent firing: lower saturation"),
    ParameterSpec("baro_fmax", "1/s", "Afferent firing: upper saturation"),
    ParameterSpec("baro_fes_inf", "1/s", "Sympathetic firing at high afferent activity"),
    ParameterSpec("baro_fes0", "1/s", "Sympathetic firing at zero afferent activity"),
    ParameterSpec("baro_fes_min", "1/s", "Sympathetic threshold of the effectors"),
    ParameterSpec("baro_kes", "s", "Sympathetic response to afferent firing"),
    ParameterSpec("baro_fev0", "1/s", "Vagal firing at zero afferent activity"),
    ParameterSpec("baro_fev_inf", "1/s", "Vagal firing at high afferent activity"),
    ParameterSpec("baro_fcs0", "1/s", "Vagal sigmoid centre"),
    ParameterSpec("baro_kev", "1/s", "Vagal sigmoid slope parameter"),
    ParameterSpec("baro_g_elv", "mmHg/mL", "Gain of the LV end-systolic elastance"),
    ParameterSpec("baro_elv0", "mmHg/mL", "Ursino's basal LV end-systolic elastance"),
    ParameterSpec("baro_g_erv", "mmHg/mL", "Gain of the RV end-systolic elastance"),
    ParameterSpec("baro_erv0", "mmHg/mL", "Ursino's basal RV end-systolic elastance"),
    ParameterSpec("baro_d_e", "s", "Delay of the elastance effectors"),
    ParameterSpec("baro_tau_e", "s", "Time constant of the elastance effectors"),
    ParameterSpec("baro_g_rsp", "mmHg*s/mL", "Gain of the splanchnic peripheral resistance"),
    ParameterSpec("baro_rsp0", "mmHg*s/mL", "Ursino's basal splanchnic peripheral resistance"),
    ParameterSpec("baro_g_rep", "mmHg*s/mL", "Gain of the extrasplanchnic peripheral resistance"),
    ParameterSpec("baro_rep0", "mmHg*s/mL", "Ursino's basal extrasplanchnic peripheral resistance"),
    ParameterSpec("baro_d_r", "s", "Delay of the resistance effectors"),
    ParameterSpec("baro_tau_r", "s", "Time constant of the resistance effectors"),
    ParameterSpec("baro_g_vusv", "mL", "Gain of the splanchnic venous unstressed volume",
                  positive=False),
    ParameterSpec("baro_vusv0", "mL", "Ursino's basal splanchnic venous unstressed volume"),
    ParameterSpec("baro_g_vuev", "mL", "Gain of the extrasplanchnic venous unstressed volume",
                  positive=False),
    ParameterSpec("baro_vuev0", "mL", "Ursino's basal extrasplanchnic venous unstressed volume"),
    ParameterSpec("baro_d_v", "s", "Delay of the unstressed-volume effectors"),
    ParameterSpec("baro_tau_v", "s", "Time constant of the unstressed-volume effectors"),
    ParameterSpec("baro_g_ts", "s", "Gain of the sympathetic heart-period term",
                  positive=False),
    ParameterSpec("baro_d_ts", "s", "Delay of the sympathetic heart-period term"),
    ParameterSpec("baro_tau_ts", "s", "Time constant of the sympathetic heart-period term"),
    ParameterSpec("baro_g_tv", "s^2", "Gain of the vagal heart-period term"),
    ParameterSpec("baro_d_tv", "s", "Delay of the vagal heart-period term"),
    ParameterSpec("baro_tau_tv", "s", "Time constant of the vagal heart-period term"),
    ParameterSpec("baro_t0", "s", "Ursino's heart period without autonomic activity"),
    ParameterSpec("baro_period_min", "s", "Shortest heart period the reflex may set"),
    ParameterSpec("baro_period_max", "s", "Longest heart period the reflex may set"),
]

#: The model's parameters: lim2010's, then its own (the kernel array keeps lim2010's
#: layout, derived constants included, as its leading part).
PARAMETER_SPECS: tuple[ParameterSpec, ...] = tuple(base.PARAMETER_SPECS) + tuple(_OWN)
TABLE1_NAMES = base.TABLE1_NAMES

_B = base.N_KERNEL_PARAMS          # where this model's own parameters start
Q = IntEnum("Q", [(s.name.upper(), _B + i) for i, s in enumerate(_OWN)])
_N_OWN = len(_OWN)


class Dr(IntEnum):
    """Derived constants of (8)-(16) after the model's own parameters."""

    TZP = _B + _N_OWN            # tau_z / tau_p
    SIGMA_REF = _B + _N_OWN + 1  # sympathetic activity at the set point, y*
    FEV_REF = _B + _N_OWN + 2    # vagal firing at the set point
    ELV_REF = _B + _N_OWN + 3    # Ursino's effectors at the set point (15)
    ERV_REF = _B + _N_OWN + 4
    R_REF = _B + _N_OWN + 5
    VU_REF = _B + _N_OWN + 6
    T_REF = _B + _N_OWN + 7


N_KERNEL_PARAMS = _B + _N_OWN + 8


class St2(IntEnum):
    """The state this model adds after lim2010's."""

    V_SPT = base.N_STATES        # warm start of the septal volume (mL)


N_STATES = base.N_STATES + 1


class Ac2(IntEnum):
    """The scratch rows this model adds after lim2010's."""

    STEP = base.N_SCRATCH            # the integrator step h (s), written by the loop
    INV_L_PA_STEP = base.N_SCRATCH + 1  # 1 / (Lpa + h Rpa) of the sample, (17)


N_SCRATCH = base.N_SCRATCH + 2
#: the scratch row where the loop writes each lane's integrator step (the kernel contract)
S_STEP = int(Ac2.STEP)


class In2(IntEnum):
    """The inputs this model adds after lim2010's (the reflex's effectors, (16))."""

    EES_LV_REFLEX = base.N_INPUTS      # factor on the LV end-systolic elastance
    EES_RV_REFLEX = base.N_INPUTS + 1  # factor on the RV end-systolic elastance
    VUSV_SHIFT = base.N_INPUTS + 2     # change of the systemic venous unstressed volume (mL)


N_INPUTS = base.N_INPUTS + 3


class Mem(IntEnum):
    """The memory (offsets from its start in the run's state vector)."""

    Z = 0           # afferent filter (12), mmHg
    Y_E = 1         # activities (14)
    Y_R = 2
    Y_V = 3
    Y_TS = 4
    Y_TV = 5        # vagal: firing (1/s)
    WRITE = 6       # delay lines' next write position
    KEY_FS = 7      # the run's constants below: the sample rate they hold for (0: none yet),
    KEY = 8         # ... and the parameters they were made from (the order of _CONSTANT_SOURCES)
    DECAY = 8 + 11  # exp(-(1/fs)/tau) of the afferent filter (12) and the five activities (14)
    LAG = 8 + 17    # the five delays (14) in whole samples (E, R, V, Ts, Tv) ...
    FRAC = 8 + 22   # ... and their fractions of a sample
    FES = 8 + 27    # HISTORY samples of sympathetic firing
    FEV = 8 + 27 + HISTORY  # HISTORY samples of vagal firing


N_MEMORY = 8 + 27 + 2 * HISTORY


# --- (8)-(10): the ventricles with septum and pericardium ---------------------------------

@jit_inline
def ventricles(v_lv, v_rv, hint, ev, ees_l, vd_l, p0_l, lam_l, v0_l, ees_r, vd_r, p0_r,
               lam_r, v0_r, ees_s, vd_s, p0_s, lam_s, v0_s, p0_p, lam_p, v0_p, pth, on):
    """``(p_lv, p_rv, v_spt)``: LV and RV pressures (mmHg) and the septal volume (mL).

    ``on``: (8)-(10) from the warm start ``hint``; off: lim2010's (2) exactly (the same
    operations, so the same bits).
    """
    vs = hint if on else 0.0
    vlf = v_lv - vs
    vrf = v_rv + vs
    a_l = ev * ees_l
    b_l = (1.0 - ev) * p0_l
    x_l = exp(lam_l * (vlf - v0_l))
    p_l = a_l * (vlf - vd_l) + b_l * (x_l - 1.0)
    a_r = ev * ees_r
    b_r = (1.0 - ev) * p0_r
    x_r = exp(lam_r * (vrf - v0_r))
    p_r = a_r * (vrf - vd_r) + b_r * (x_r - 1.0)
    a_s = ev * ees_s
    b_s = (1.0 - ev) * p0_s
    x_s = exp(lam_s * (vs - v0_s))
    p_s = a_s * (vs - vd_s) + b_s * (x_s - 1.0)
    dp_l = a_l + b_l * lam_l * x_l
    dp_r = a_r + b_r * lam_r * x_r
    dp_s = a_s + b_s * lam_s * x_s
    delta = -(p_s - p_l + p_r) / (dp_s + dp_l + dp_r)
    p_pcd = p0_p * (exp(lam_p * (v_lv + v_rv - v0_p)) - 1.0)
    p_lv_on = (p_l - dp_l * delta) + p_pcd + pth
    p_rv_on = (p_r + dp_r * delta) + p_pcd + pth
    p_lv = p_lv_on if on else p_l + pth
    p_rv = p_rv_on if on else p_r + pth
    v_spt = vs + delta if on else 0.0
    return p_lv, p_rv, v_spt


@jit_inline
def ventricles_lane(W, xo, ev, j, P, U):
    """(8)-(10) for lane ``j`` (state at rows ``xo``, ventricular activation ``ev``)."""
    L = LANES
    x = xo * L + j
    p = P * L + j
    u = U * L + j
    return ventricles(
        W[x + St.V_LV * L], W[x + St.V_RV * L], W[x + St2.V_SPT * L], ev,
        W[p + Par.EESLVF * L] * (1.0 + W[u + In.EES_LV_CHANGE * L]) * W[u + In2.EES_LV_REFLEX * L],
        W[p + Par.VDLVF * L], W[p + Par.P0LVF * L], W[p + Par.LAMBDA_LVF * L],
        W[p + Par.V0LVF * L],
        W[p + Par.EESRVF * L] * W[u + In2.EES_RV_REFLEX * L], W[p + Par.VDRVF * L],
        W[p + Par.P0RVF * L], W[p + Par.LAMBDA_RVF * L], W[p + Par.V0RVF * L],
        W[p + Q.EESSPT * L], W[p + Q.VDSPT * L], W[p + Q.P0SPT * L], W[p + Q.LAMBDA_SPT * L],
        W[p + Q.V0SPT * L], W[p + Q.P0PCD * L], W[p + Q.LAMBDA_PCD * L], W[p + Q.V0PCD * L],
        W[p + Par.PTHOR * L], W[p + Q.INTERDEPENDENCE * L] > 0.5)


@jit_inline
def ventricles_scalar(x, p, u, ev):
    """(8)-(10) for one patient's arrays (state ``x``, kernel parameters ``p``, inputs ``u``)."""
    return ventricles(
        x[St.V_LV], x[St.V_RV], x[St2.V_SPT], ev,
        p[Par.EESLVF] * (1.0 + u[In.EES_LV_CHANGE]) * u[In2.EES_LV_REFLEX], p[Par.VDLVF],
        p[Par.P0LVF], p[Par.LAMBDA_LVF], p[Par.V0LVF],
        p[Par.EESRVF] * u[In2.EES_RV_REFLEX], p[Par.VDRVF], p[Par.P0RVF], p[Par.LAMBDA_RVF],
        p[Par.V0RVF], p[Q.EESSPT], p[Q.VDSPT], p[Q.P0SPT], p[Q.LAMBDA_SPT], p[Q.V0SPT],
        p[Q.P0PCD], p[Q.LAMBDA_PCD], p[Q.V0PCD], p[Par.PTHOR], p[Q.INTERDEPENDENCE] > 0.5)


@jit_inline
def pressure_suction_target(p_tm, alpha, threshold, rmax):
    """(11): the suction resistance the inlet relaxes towards at the LV's transmural
    pressure ``p_tm`` (LV pressure minus intrathoracic pressure)."""
    r = alpha * (threshold - p_tm)
    r = r if r < rmax else rmax
    return r if p_tm < threshold else 0.0


# --- the lanes ----------------------------------------------------------------------------

@jit_inline
def stage_prepare_lanes(W, xo, n, P, S):
    """lim2010's volume-law suction target (6) for the lanes that use it (the exponential
    evaluated only when one of them is below its threshold)."""
    L = LANES
    below = 0.0
    for j in range(n):
        volume_law = W[(P + Q.SUCTION_PRESSURE) * L + j] < 0.5
        under = W[(P + Dv.V_TH) * L + j] - W[(xo + St.V_LV) * L + j] > 0.0
        below += 1.0 if (volume_law & under) else 0.0
    if below > 0.0:
        for j in range(n):
            p = P * L + j
            W[(S + Ac.SUC_TARGET) * L + j] = suction_law(
                W[p + Dv.V_TH * L] - W[(xo + St.V_LV) * L + j], W[p + Par.SUCTION_KS1 * L],
                W[p + Par.SUCTION_KS2 * L], W[p + Par.SUCTION_RMAX * L])
    else:
        for j in range(n):
            W[(S + Ac.SUC_TARGET) * L + j] = 0.0


@jit_inline
def begin_sample_lane(W, j, P, U, S):
    """lim2010's per-sample constants, then the pulmonary branch's 1 / (Lpa + h Rpa) of (17)
    (Rpa is held over the sample, the step ``h`` over the run)."""
    base.begin_sample_lane(W, j, P, U, S)
    L = LANES
    W[(S + Ac2.INV_L_PA_STEP) * L + j] = 1.0 / (
        W[(P + Par.LPA) * L + j] + W[(S + Ac2.STEP) * L + j] * W[(U + In.RPA) * L + j])


@jit_inline
def lane_pressures(W, xo, ao, j, P, U):
    """lim2010's ten compartment pressures of lane ``j`` (state at rows ``xo``, activation
    (ev, ea) at rows ``ao``, ``ao + 1``) with this model's ventricles (8)-(10) and systemic
    venous unstressed volume (16), then the septal volume of (10): the one copy that
    :func:`rhs_lane` and :func:`sample_taps_lane` read."""
    L = LANES
    p = P * L + j
    p_la, p_ao, p_sa, p_sv, p_vc, p_ra, p_pa, p_pu = atria_and_vessels(
        W, xo * L + j, W, p, L, W[(ao + 1) * L + j], W[p + Par.PTHOR * L],
        W[p + Par.VUSV * L] + W[(U + In2.VUSV_SHIFT) * L + j])
    p_lv, p_rv, v_spt = ventricles_lane(W, xo, W[ao * L + j], j, P, U)
    return p_la, p_lv, p_ao, p_sa, p_sv, p_vc, p_ra, p_rv, p_pa, p_pu, v_spt


@jit_inline
def rhs_lane(W, xo, ao, do, j, P, U, S, q_p, pump_on):
    """Time derivative of lane ``j``'s states, eqs. (1)-(11) and (17) (the reflex's
    effectors are in the held inputs); returns the pump's (inlet pressure, outlet pressure,
    inlet resistance).  lim2010's circuit (:func:`vadlab.circulation.lim2010.circuit_lane`)
    with this model's ventricles, venous unstressed volume, suction target and pulmonary
    branch.  Branch-free, like lim2010's."""
    L = LANES
    x = xo * L + j
    p = P * L + j
    u = U * L + j
    d = do * L + j
    pth = W[p + Par.PTHOR * L]
    p_la, p_lv, p_ao, p_sa, p_sv, p_vc, p_ra, p_rv, p_pa, p_pu, v_spt = lane_pressures(
        W, xo, ao, j, P, U)
    r_pressure = pressure_suction_target(p_lv - pth, W[p + Q.SUCTION_ALPHA * L],
                                         W[p + Q.SUCTION_P_THRESHOLD * L],
                                         W[p + Par.SUCTION_RMAX * L])
    r_target = (r_pressure if W[p + Q.SUCTION_PRESSURE * L] > 0.5
                else W[(S + Ac.SUC_TARGET) * L + j])
    q_pv, q_pu, r_suc = circuit_lane(W, x, p, u, d, p_la, p_lv, p_ao, p_sa, p_sv, p_vc, p_ra,
                                     p_rv, p_pa, p_pu, q_p, r_target, pump_on)
    # (17): the pulmonary inertial flow, linearly implicit over the step
    q_pa = W[x + St.Q_PA * L]
    rate_dp = W[p + Par.EPA * L] * (q_pv - q_pa) - W[p + Par.EPU * L] * (q_pa - q_pu)
    implicit = (p_pa - p_pu - W[u + In.RPA * L] * q_pa + W[(S + Ac2.STEP) * L + j] * rate_dp
                ) * W[(S + Ac2.INV_L_PA_STEP) * L + j]
    W[d + St.Q_PA * L] = (implicit if W[p + Q.PULMONARY_IMPLICIT * L] > 0.5
                          else W[d + St.Q_PA * L])
    W[d + St2.V_SPT * L] = SEPTUM_TRACKING_RATE * (v_spt - W[x + St2.V_SPT * L]) \
        if W[p + Q.INTERDEPENDENCE * L] > 0.5 else 0.0
    return p_lv, p_ao, r_suc


@jit_inline
def sample_taps_lane(W, xo, ao, j, P, U, T):
    """The ten compartment pressures of lane ``j`` into rows ``T`` (lim2010's order)."""
    p_la, p_lv, p_ao, p_sa, p_sv, p_vc, p_ra, p_rv, p_pa, p_pu, _ = lane_pressures(
        W, xo, ao, j, P, U)
    store_taps(W, T * LANES + j, LANES, p_la, p_lv, p_ao, p_sa, p_sv, p_vc, p_ra, p_rv, p_pa,
               p_pu)


@jit_inline
def in_suction_lane(W, xo, j, P):
    """True while lane ``j``'s inlet is in suction: below lim2010's volume threshold (6),
    or (11) its suction resistance above ``suction_flag_r``."""
    L = LANES
    by_volume = W[(xo + St.V_LV) * L + j] < W[(P + Dv.V_TH) * L + j]
    by_pressure = W[(xo + St.R_SUC) * L + j] > W[(P + Q.SUCTION_FLAG_R) * L + j]
    return by_pressure if W[(P + Q.SUCTION_PRESSURE) * L + j] > 0.5 else by_volume


@jit_inline
def lv_pressure_lane(W, xo, ao, j, P, U):
    """LV pressure of lane ``j`` (state at rows ``xo``, activation at rows ``ao``)."""
    p_lv, _, _ = ventricles_lane(W, xo, W[ao * LANES + j], j, P, U)
    return p_lv


@jit_inline
def lv_pressure(x, p, u, act):
    """LV pressure (mmHg) of state ``x`` with activation ``act``, (8)-(10)."""
    p_lv, _, _ = ventricles_scalar(x, p, u, act[0])
    return p_lv


# --- the reflex: the model's memory (12)-(16) ----------------------------------------------

#: The parameters the memory's per-run constants are made from, in the order of ``Mem.KEY``:
#: the time constants of the afferent filter and of the activities E, R, V, Ts, Tv (their
#: decays, ``Mem.DECAY``), then the delays of E, R, V, Ts, Tv (``Mem.LAG``, ``Mem.FRAC``).
_TIME_CONSTANTS = tuple(int(q) for q in (Q.BARO_TAU_P, Q.BARO_TAU_E, Q.BARO_TAU_R,
                                         Q.BARO_TAU_V, Q.BARO_TAU_TS, Q.BARO_TAU_TV))
_DELAY_PARAMETERS = tuple(int(q) for q in (Q.BARO_D_E, Q.BARO_D_R, Q.BARO_D_V, Q.BARO_D_TS,
                                           Q.BARO_D_TV))
_CONSTANT_SOURCES = _TIME_CONSTANTS + _DELAY_PARAMETERS


@jit_inline
def _constants_hold(x, m, p, fs):
    """True when the memory's per-run constants were made at sample rate ``fs`` from this
    patient's parameters (a state carried to another rate or patient makes them anew)."""
    same = x[m + Mem.KEY_FS] == fs
    for i in range(len(_CONSTANT_SOURCES)):
        same = same & (x[m + Mem.KEY + i] == p[_CONSTANT_SOURCES[i]])
    return same


@jit_inline
def _make_constants(x, m, p, fs):
    """The run's constants of (12)-(14) at sample rate ``fs``: each exact step's decay
    exp(-dt/tau) and each delay in whole samples and a fraction of one (the same operations
    as at every sample before, so the same bits), with the key they hold for."""
    dt = 1.0 / fs
    for i in range(len(_TIME_CONSTANTS)):
        x[m + Mem.DECAY + i] = np.exp(-dt / p[_TIME_CONSTANTS[i]])
    for i in range(len(_DELAY_PARAMETERS)):
        delay_samples = p[_DELAY_PARAMETERS[i]] * fs
        whole = int(np.floor(delay_samples))
        x[m + Mem.LAG + i] = float(whole)
        x[m + Mem.FRAC + i] = delay_samples - whole
    for i in range(len(_CONSTANT_SOURCES)):
        x[m + Mem.KEY + i] = p[_CONSTANT_SOURCES[i]]
    x[m + Mem.KEY_FS] = fs


@jit_inline
def _delayed(x, m, start, write, i):
    """The delay line at ``start`` read delay ``i`` (``Mem.LAG``, ``Mem.FRAC``) before the
    newest entry (at ``write``), interpolated linearly."""
    i0 = int(x[m + Mem.LAG + i])
    frac = x[m + Mem.FRAC + i]
    a = x[start + (write - i0) % HISTORY]
    b = x[start + (write - i0 - 1) % HISTORY]
    return a + frac * (b - a)


@jit_inline
def _resistance(p, y):
    """(15): Ursino's splanchnic and extrasplanchnic peripheral resistances in parallel."""
    r_sp = p[Q.BARO_RSP0] + p[Q.BARO_G_RSP] * y
    r_ep = p[Q.BARO_REP0] + p[Q.BARO_G_REP] * y
    return r_sp * r_ep / (r_sp + r_ep)


@jit_inline
def apply_memory(x, m, p, u):
    """(15)-(16): the reflex's heart period, elastances, Rsa and Vusv into the held inputs."""
    if p[Q.BAROREFLEX] > 0.5:
        g = p[Q.BARO_GAIN]
        s_ref = p[Dr.SIGMA_REF]
        y_e = s_ref + g * (x[m + Mem.Y_E] - s_ref)
        y_r = s_ref + g * (x[m + Mem.Y_R] - s_ref)
        y_v = s_ref + g * (x[m + Mem.Y_V] - s_ref)
        y_ts = s_ref + g * (x[m + Mem.Y_TS] - s_ref)
        y_tv = p[Dr.FEV_REF] + g * (x[m + Mem.Y_TV] - p[Dr.FEV_REF])
        u[In2.EES_LV_REFLEX] = (p[Q.BARO_ELV0] + p[Q.BARO_G_ELV] * y_e) / p[Dr.ELV_REF]
        u[In2.EES_RV_REFLEX] = (p[Q.BARO_ERV0] + p[Q.BARO_G_ERV] * y_e) / p[Dr.ERV_REF]
        u[In.RSA] = u[In.RSA] * (_resistance(p, y_r) / p[Dr.R_REF])
        vu = (p[Q.BARO_VUSV0] + p[Q.BARO_VUEV0]
              + (p[Q.BARO_G_VUSV] + p[Q.BARO_G_VUEV]) * y_v)
        u[In2.VUSV_SHIFT] = p[Par.VUSV] * (vu / p[Dr.VU_REF] - 1.0)
        t_reflex = p[Q.BARO_T0] + p[Q.BARO_G_TS] * y_ts + p[Q.BARO_G_TV] * y_tv
        period = u[In.HEART_PERIOD] * (t_reflex / p[Dr.T_REF])
        period = period if period > p[Q.BARO_PERIOD_MIN] else p[Q.BARO_PERIOD_MIN]
        period = period if period < p[Q.BARO_PERIOD_MAX] else p[Q.BARO_PERIOD_MAX]
        u[In.HEART_PERIOD] = period


@jit_inline
def _firing(p, p_tilde):
    """(12)-(13): afferent, sympathetic and vagal firing at the filtered pressure."""
    ea = np.exp(min((p_tilde - p[Q.BARO_PN]) / p[Q.BARO_KA], 50.0))
    fcs = (p[Q.BARO_FMIN] + p[Q.BARO_FMAX] * ea) / (1.0 + ea)
    fes = p[Q.BARO_FES_INF] + (p[Q.BARO_FES0] - p[Q.BARO_FES_INF]) * np.exp(-p[Q.BARO_KES] * fcs)
    ev = np.exp(min((fcs - p[Q.BARO_FCS0]) / p[Q.BARO_KEV], 50.0))
    fev = (p[Q.BARO_FEV0] + p[Q.BARO_FEV_INF] * ev) / (1.0 + ev)
    return fes, fev


@jit_inline
def _relax(y, target, decay):
    """One exact step of tau dy/dt = target - y over dt with the target held (``decay`` =
    exp(-dt/tau))."""
    return decay * y + (1.0 - decay) * target


@jit_inline
def advance_memory(x, m, p, u, fs):
    """(12)-(14) over one sample period, from the state ``x`` at its end."""
    if p[Q.BAROREFLEX] > 0.5:
        if not _constants_hold(x, m, p, fs):
            _make_constants(x, m, p, fs)
        decay = m + Mem.DECAY
        p_cs = p[Par.EAO] * (x[St.V_AO] - p[Par.VUAO]) + p[Par.PTHOR]
        r = p[Dr.TZP]
        z = _relax(x[m + Mem.Z], (1.0 - r) * p_cs, x[decay])
        x[m + Mem.Z] = z
        fes, fev = _firing(p, z + r * p_cs)
        w = int(x[m + Mem.WRITE])
        x[m + Mem.FES + w] = fes
        x[m + Mem.FEV + w] = fev
        fes_min = p[Q.BARO_FES_MIN]
        f_e = _delayed(x, m, m + Mem.FES, w, 0)
        f_r = _delayed(x, m, m + Mem.FES, w, 1)
        f_v = _delayed(x, m, m + Mem.FES, w, 2)
        f_ts = _delayed(x, m, m + Mem.FES, w, 3)
        f_tv = _delayed(x, m, m + Mem.FEV, w, 4)
        x[m + Mem.Y_E] = _relax(x[m + Mem.Y_E], np.log(max(f_e - fes_min, 0.0) + 1.0),
                                x[decay + 1])
        x[m + Mem.Y_R] = _relax(x[m + Mem.Y_R], np.log(max(f_r - fes_min, 0.0) + 1.0),
                                x[decay + 2])
        x[m + Mem.Y_V] = _relax(x[m + Mem.Y_V], np.log(max(f_v - fes_min, 0.0) + 1.0),
                                x[decay + 3])
        x[m + Mem.Y_TS] = _relax(x[m + Mem.Y_TS], np.log(max(f_ts - fes_min, 0.0) + 1.0),
                                 x[decay + 4])
        x[m + Mem.Y_TV] = _relax(x[m + Mem.Y_TV], f_tv, x[decay + 5])
        x[m + Mem.WRITE] = float((w + 1) % HISTORY)


# --- Python-side versions (derived constants, the starting memory) -----------------------

def firing(values: Mapping[str, float], p_tilde: float) -> tuple[float, float]:
    """(12)-(13) in Python: sympathetic and vagal firing (1/s) at filtered pressure
    ``p_tilde`` (mmHg)."""
    v = values
    ea = np.exp((p_tilde - v["baro_pn"]) / v["baro_ka"])
    fcs = (v["baro_fmin"] + v["baro_fmax"] * ea) / (1.0 + ea)
    fes = v["baro_fes_inf"] + (v["baro_fes0"] - v["baro_fes_inf"]) * np.exp(-v["baro_kes"] * fcs)
    ev = np.exp((fcs - v["baro_fcs0"]) / v["baro_kev"])
    fev = (v["baro_fev0"] + v["baro_fev_inf"] * ev) / (1.0 + ev)
    return float(fes), float(fev)


def set_point_activities(values: Mapping[str, float]) -> tuple[float, float]:
    """``(y*, fev*)``: the sympathetic activity (14) and the vagal firing at the set point."""
    fes, fev = firing(values, values["baro_pn"])
    return float(np.log(max(fes - values["baro_fes_min"], 0.0) + 1.0)), fev


def effectors(values: Mapping[str, float], y_e: float, y_r: float, y_v: float, y_ts: float,
              y_tv: float) -> dict[str, float]:
    """(15) in Python: Ursino's elastances, resistance, unstressed volume and heart period."""
    v = values
    r_sp = v["baro_rsp0"] + v["baro_g_rsp"] * y_r
    r_ep = v["baro_rep0"] + v["baro_g_rep"] * y_r
    return {"elv": v["baro_elv0"] + v["baro_g_elv"] * y_e,
            "erv": v["baro_erv0"] + v["baro_g_erv"] * y_e,
            "r": r_sp * r_ep / (r_sp + r_ep),
            "vu": v["baro_vusv0"] + v["baro_vuev0"] + (v["baro_g_vusv"] + v["baro_g_vuev"]) * y_v,
            "t": v["baro_t0"] + v["baro_g_ts"] * y_ts + v["baro_g_tv"] * y_tv}


_DELAYS = ("baro_d_e", "baro_d_r", "baro_d_v", "baro_d_ts", "baro_d_tv")


class Lim2010Reflex(Lim2010):
    """lim2010 plus a carotid baroreflex (Ursino 1998), septum and pericardium (Smith et
    al. 2004) and pressure-triggered suction (Simaan et al. 2009), each switched by a
    parameter (module docstring: why a subclass, the equations (8)-(16))."""

    name = "lim2010-reflex"
    description = ("Lim et al. 2010 model with switchable Ursino 1998 baroreflex, Smith 2004 "
                   "septum and pericardium, and pressure-triggered suction (Simaan 2009)")
    citation = (Lim2010.citation + "; Ursino M. Interaction between carotid baroregulation and "
                "the pulsating heart: a mathematical model. Am J Physiol 275:H1733-H1747, "
                "1998; Smith BW, Chase JG, Nokes RI, Shaw GM, Wake G. Minimal haemodynamic "
                "system model including ventricular interaction and valve dynamics. Med Eng "
                "Phys 26:131-139, 2004; Simaan MA, Ferreira A, Chen S, Antaki JF, Galati DG. "
                "A dynamical state space representation and performance analysis of a "
                "feedback-controlled rotary left ventricular assist device. IEEE Trans "
                "Control Syst Technol 17(1):15-28, 2009 (suction law)")
    parameters = PARAMETER_SPECS
    states = Lim2010.states + (StateSpec("v_septum_ml", "mL", "septal volume (warm start)"),)
    inputs = Lim2010.inputs + ("lv_elastance_reflex", "rv_elastance_reflex",
                               "vusv_reflex_shift")
    default_preset = "clinical"
    cohort_variation = "clinical"

    @classmethod
    def check_values(cls, values: Mapping[str, float], origin: str = "<memory>") -> None:
        super().check_values(values, origin)
        for name in _SWITCHES:
            v = values.get(name)
            if v is not None and v not in (0.0, 1.0):
                raise InputError(f"{origin}: parameters.{name}: a switch is 0 (off) or 1 (on), "
                                 f"got {v:g}")
        lo, hi = values.get("baro_period_min"), values.get("baro_period_max")
        if lo is not None and hi is not None and not lo < hi:
            raise InputError(f"{origin}: parameters.baro_period_min: must be below "
                             f"baro_period_max ({lo:g} >= {hi:g})")

    @classmethod
    def kernel_parameters(cls, values: Mapping[str, float]) -> np.ndarray:
        out = np.empty(N_KERNEL_PARAMS)
        out[:_B] = Lim2010.kernel_parameters(values)
        for s in _OWN:
            out[Q[s.name.upper()]] = values[s.name]
        g = values.__getitem__
        out[Dr.TZP] = g("baro_tau_z") / g("baro_tau_p")
        y_ref, fev_ref = set_point_activities(values)
        ref = effectors(values, y_ref, y_ref, y_ref, y_ref, fev_ref)
        out[Dr.SIGMA_REF] = y_ref
        out[Dr.FEV_REF] = fev_ref
        out[Dr.ELV_REF] = ref["elv"]
        out[Dr.ERV_REF] = ref["erv"]
        out[Dr.R_REF] = ref["r"]
        out[Dr.VU_REF] = ref["vu"]
        out[Dr.T_REF] = ref["t"]
        return out

    @classmethod
    def initial_state(cls, values: Mapping[str, float]) -> np.ndarray:
        x = np.zeros(N_STATES)
        x[:base.N_STATES] = Lim2010.initial_state(values)
        x[St2.V_SPT] = values["Vdspt"] if values["interdependence"] > 0.5 else 0.0
        return x

    @classmethod
    def initial_memory(cls, values: Mapping[str, float]) -> np.ndarray:
        """The reflex at rest at its set point: sensed pressure ``baro_pn``, every activity
        and the delay lines at their set-point values (the patient's own parameters hold)."""
        mem = np.zeros(N_MEMORY)
        fes, fev = firing(values, values["baro_pn"])
        y_ref, _ = set_point_activities(values)
        mem[Mem.Z] = (1.0 - values["baro_tau_z"] / values["baro_tau_p"]) * values["baro_pn"]
        mem[Mem.Y_E:Mem.Y_TS + 1] = y_ref
        mem[Mem.Y_TV] = fev
        mem[Mem.FES:Mem.FES + HISTORY] = fes
        mem[Mem.FEV:Mem.FEV + HISTORY] = fev
        return mem

    @classmethod
    def baseline_inputs(cls, values: Mapping[str, float]) -> dict[str, float]:
        return Lim2010.baseline_inputs(values)

    @classmethod
    def longest_heart_period(cls, values: Mapping[str, float]) -> float:
        """With the reflex on, the longest beat it may set (``baro_period_max``)."""
        t = cls.heart_period(values)
        return max(t, values["baro_period_max"]) if values["baroreflex"] > 0.5 else t

    @classmethod
    def input_columns(cls, series: Mapping[str, np.ndarray]) -> np.ndarray:
        """lim2010's columns, then the reflex's effectors at their neutral values (1, 1, 0
        mL: the loop's :func:`apply_memory` fills them while the reflex is on)."""
        head = Lim2010.input_columns(series)
        out = np.zeros((head.shape[0], N_INPUTS))
        out[:, :base.N_INPUTS] = head
        out[:, In2.EES_LV_REFLEX] = 1.0
        out[:, In2.EES_RV_REFLEX] = 1.0
        return out

    @classmethod
    def fastest_rate(cls, values: Mapping[str, float], inputs: np.ndarray) -> float:
        """lim2010's inertial modes and the septum's warm start (10); with
        ``pulmonary_implicit`` on, not the pulmonary mode: (17) keeps it inside the
        integrator's stability region at any step (h times its rate stays below 1)."""
        aortic, pulmonary = Lim2010.inertial_rates(values, inputs[:, :base.N_INPUTS])
        rate = aortic if values["pulmonary_implicit"] > 0.5 else max(aortic, pulmonary)
        return max(rate, SEPTUM_TRACKING_RATE) if values["interdependence"] > 0.5 else rate

    @classmethod
    def check_timing(cls, values: Mapping[str, float], inputs: np.ndarray, fs: float) -> None:
        """lim2010's checks, and with the reflex on: systole fits in the shortest beat the
        reflex may set, and each delay fits in the delay line at ``fs``."""
        Lim2010.check_timing(values, inputs[:, :base.N_INPUTS], fs)
        if values["baroreflex"] < 0.5:
            return
        t_min = values["baro_period_min"]
        t_sys = values["Tsys0"] - values["ksys"] / t_min
        if not 0.0 < t_sys < t_min:
            raise InputError(f"baro_period_min: a {t_min:g} s beat has a systole of "
                             f"{t_sys:.3f} s that does not fit in it (Tsys = Tsys0 - ksys/T)")
        if values["atrial_systole"] >= t_min or values["atrial_lead"] >= t_min:
            raise InputError("baro_period_min: must exceed atrial_systole and atrial_lead")
        if fs is not None:
            for name in _DELAYS:
                if values[name] * fs > HISTORY - 2:
                    raise InputError(f"{name}: {values[name]:g} s at {fs:g} Hz needs "
                                     f"{values[name] * fs:.0f} samples of history; the "
                                     f"{cls.name} model keeps {HISTORY - 2}")


__all__ = ["HISTORY", "Lim2010Reflex", "Mem", "N_MEMORY", "PARAMETER_SPECS",
           "SEPTUM_TRACKING_RATE", "effectors", "firing", "set_point_activities",
           "ventricles"]

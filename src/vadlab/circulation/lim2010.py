r"""``lim2010``: the Lim et al. heart-circulation model (IEEE TBME 57(2):254-266, 2010).

Governing equations
-------------------
Ten compartments, in circuit order (L10 = Lim et al. 2010)::

    la -(Rmt, valve)-> lv -(Rav, valve)-> ao -(Rao, Lao)-> sa -(Rsa)-> sv -(Rsv)-> vc
       -(Rra)-> ra -(Rtc, valve)-> rv -(Rpv, valve)-> pa -(Rpa, Lpa)-> pu -(Rla)-> la
    lv -(pump: inlet port)  ...  (pump: outlet port)-> ao                         (LVAD)

(1) *Vessels* (ao, sa, sv, vc, pa, pu):  :math:`P = E\,(V - V_u) + P_e`, with
:math:`P_e = P_{thor}` for ao, vc, pa, pu (inside the closed chest) and 0 for sa, sv.

(2) *Heart chambers* (la, lv, ra, rv), time-varying elastance with an exponential
end-diastolic relation:

.. math:: P = e(t)\,E_{es}(V - V_d) + (1 - e(t))\,P_0\,(e^{\lambda (V - V_0)} - 1) + P_{thor}

The LV's :math:`E_{es}` is multiplied by :math:`1 + \Delta_{E}(t)`, the scenario input
``lv_contractility`` (0 unless a scenario changes the LV contractility); the suction
threshold (6) keeps the patient's own :math:`E_{es,lvf}` (it marks a volume, not a state of
contraction).

(3) *Activation* (L10 citing Ursino 1998): with heart period :math:`T`,
:math:`T_{sys} = T_{sys0} - k_{sys}/T` and :math:`u` the time since the onset of systole,

.. math::
    e = \tfrac12\left[1 - \cos\left(\frac{\pi u}{k_r T_{sys}}\right)\right],\ u < k_r T_{sys};\quad
    e = \tfrac12\left[1 + \cos\left(\frac{\pi (u - k_r T_{sys})}{(1-k_r) T_{sys}}\right)\right],\
    k_r T_{sys} \le u < T_{sys};\quad e = 0 \text{ otherwise.}

The atria use the same shape with systole ``atrial_systole`` starting ``atrial_lead``
before the ventricles.  The beat phase is integrated by the engine (phase-continuous under
heart-rate changes); ventricular systole starts when the phase wraps.

(4) *Flows*: resistive links :math:`Q = \Delta P / R`; valves are ideal diodes
(:math:`Q = \Delta P/R` if :math:`\Delta P > 0`, else 0); inertial links (ao->sa, pa->pu):
:math:`L\,dQ/dt = P_{up} - P_{down} - R Q`.

(5) *Volume balances*: each compartment's :math:`dV/dt` is its inflow minus its outflow; the
pump's flow :math:`Q_p` (a state of the pump block) leaves the LV and enters the aorta.  The
pump block sees the LV pressure (inlet port), the aortic pressure (outlet port) and the
suction resistance :math:`R_{suc}` of (6) in series with its inlet.

(6) *Suction* (L10 volume-triggered form): the suction resistance relaxes with time
constant ``suction_tau`` towards

.. math:: R_{suc,\infty} = k_{s1}\,(e^{k_{s2}(V_{th} - V_{lv})} - 1) \text{ if } V_{lv} < V_{th},
          \text{ else } 0, \qquad V_{th} = V_{d,lvf} + \text{margin}/E_{es,lvf},

bounded by ``suction_rmax`` (keeps the explicit integrator stable; the bound is reached
only in deep suction).  With the pump out of the circuit it relaxes to 0.

(7) *Reservoir*: the scenarios move volume between the right atrium and an external
reservoir at a prescribed rate :math:`q_{res}` (mL/s): :math:`dV_{ra}/dt \mathrel{+}= q_{res}`,
:math:`dV_{res}/dt = -q_{res}`; the sum of the ten volumes, the reservoir and the pump's
volume (none) is conserved.

State vector (:class:`St`): ten volumes (mL), the two inertial flows (mL/s), the suction
resistance (mmHg*s/mL), the reservoir volume (mL).
"""

from __future__ import annotations

from enum import IntEnum
from typing import Mapping

import numpy as np

from vadlab._jit import LANES, exp, jit_inline, sin_cos_quadrant
from vadlab.blocks.base import CirculationModel, ParameterSpec, StateSpec
from vadlab.blocks.signals import Ch
from vadlab.errors import InputError

#: 1 mmHg*s/mL expressed in dyn*s*cm^-5 (1 mmHg = 133.322 Pa; 1 dyn*s*cm^-5 = 1e5 Pa*s/m^3).
DYN_S_CM5_PER_MMHG_S_ML = 1333.22

_T1 = [
    ("Eeslvf", "mmHg/mL", "LV end-systolic elastance"),
    ("Eesrvf", "mmHg/mL", "RV end-systolic elastance"),
    ("Eao", "mmHg/mL", "Aortic elastance"),
    ("Eesla", "mmHg/mL", "LA end-systolic elastance"),
    ("Eesra", "mmHg/mL", "RA end-systolic elastance"),
    ("Epa", "mmHg/mL", "Pulmonary arterial elastance"),
    ("Epu", "mmHg/mL", "Pulmonary vein elastance"),
    ("Esa", "mmHg/mL", "Systemic arterial elastance"),
    ("Esv", "mmHg/mL", "Systemic vein elastance"),
    ("Evc", "mmHg/mL", "Vena cava elastance"),
    ("Rao", "mmHg*s/mL", "Aortic resistance"),
    ("Rra", "mmHg*s/mL", "Right atrium (vena cava to RA) resistance"),
    ("Rpv", "mmHg*s/mL", "Pulmonary valve resistance"),
    ("Rsv", "mmHg*s/mL", "Systemic venous resistance"),
    ("Tc", "s", "Heart period at rest (the paper's heart rate coefficient)"),
    ("Tsys0", "s", "Maximum systolic duration"),
    ("V0la", "mL", "LA end-diastolic volume at zero pressure"),
    ("V0lvf", "mL", "LV end-diastolic volume at zero pressure"),
    ("V0ra", "mL", "RA end-diastolic volume at zero pressure"),
    ("V0rvf", "mL", "RV end-diastolic volume at zero pressure"),
    ("Vdla", "mL", "LA end-systolic volume at zero pressure"),
    ("Vdlvf", "mL", "LV end-systolic volume at zero pressure"),
    ("Vdra", "mL", "RA end-systolic volume at zero pressure"),
    ("Vdrvf", "mL", "RV end-systolic volume at zero pressure"),
    ("Rmt", "mmHg*s/mL", "Mitral valve resistance"),
    ("Rav", "mmHg*s/mL", "Aortic valve resistance"),
    ("Vuao", "mL", "Aortic unstressed volume"),
    ("Vupa", "mL", "Pulmonary arterial unstressed volume"),
    ("Vupu", "mL", "Pulmonary vein unstressed volume"),
    ("Vusa", "mL", "Systemic arterial unstressed volume"),
    ("Vusv", "mL", "Systemic vein unstressed volume"),
    ("Vuvc", "mL", "Vena cava unstressed volume"),
    ("P0la", "mmHg", "LA end-diastolic stiffness scaling term"),
    ("P0lvf", "mmHg", "LV end-diastolic stiffness scaling term"),
    ("P0ra", "mmHg", "RA end-diastolic stiffness scaling term"),
    ("P0rvf", "mmHg", "RV end-diastolic stiffness scaling term"),
    ("Vtotal", "mL", "Total blood volume"),
    ("lambda_la", "1/mL", "LA end-diastolic stiffness coefficient"),
    ("lambda_lvf", "1/mL", "LV end-diastolic stiffness coefficient"),
    ("lambda_ra", "1/mL", "RA end-diastolic stiffness coefficient"),
    ("lambda_rvf", "1/mL", "RV end-diastolic stiffness coefficient"),
    ("Lao", "mmHg*s^2/mL", "Aortic inertance"),
    ("Lpa", "mmHg*s^2/mL", "Pulmonary arterial inertance"),
]

_COMPLETIONS = [
    ParameterSpec("Rsa", "mmHg*s/mL", "Systemic arterial (peripheral) resistance"),
    ParameterSpec("Rpa", "mmHg*s/mL", "Pulmonary arterial (peripheral) resistance"),
    ParameterSpec("Rtc", "mmHg*s/mL", "Tricuspid valve resistance"),
    ParameterSpec("Rla", "mmHg*s/mL", "Pulmonary vein to LA resistance"),
    ParameterSpec("ksys", "s^2", "Systole shortening with heart rate: Tsys = Tsys0 - ksys/T"),
    ParameterSpec("kr", "1", "Fraction of systole spent rising to peak activation"),
    ParameterSpec("atrial_systole", "s", "Duration of atrial systole"),
    ParameterSpec("atrial_lead", "s", "Atrial onset ahead of ventricular onset"),
    ParameterSpec("Pthor", "mmHg", "Intrathoracic pressure", positive=False),
    ParameterSpec("suction_ks1", "mmHg*s/mL", "Suction resistance scale"),
    ParameterSpec("suction_ks2", "1/mL", "Suction resistance exponent"),
    ParameterSpec("suction_margin", "mmHg", "Suction threshold: Vth = Vdlvf + margin/Eeslvf"),
    ParameterSpec("suction_tau", "s", "Suction resistance time constant"),
    ParameterSpec("suction_rmax", "mmHg*s/mL", "Upper bound of the suction resistance"),
]

#: The model's parameters, in the order of its kernel parameter array.
PARAMETER_SPECS: tuple[ParameterSpec, ...] = tuple(
    [ParameterSpec(n, u, d, True, i + 1) for i, (n, u, d) in enumerate(_T1)] + _COMPLETIONS
)

#: Names of the 43 parameters of the paper's Table I, in table order.
TABLE1_NAMES: tuple[str, ...] = tuple(s.name for s in PARAMETER_SPECS if s.table1 is not None)

N_PARAMS = len(PARAMETER_SPECS)

#: Integer index of each parameter in the kernel parameter array (numba reads IntEnum
#: members as compile-time constants).
Par = IntEnum("Par", [(s.name.upper(), i) for i, s in enumerate(PARAMETER_SPECS)])


class St(IntEnum):
    """Indices of the model's state vector."""

    V_LA = 0
    V_LV = 1
    V_AO = 2
    V_SA = 3
    V_SV = 4
    V_VC = 5
    V_RA = 6
    V_RV = 7
    V_PA = 8
    V_PU = 9
    Q_AO = 10
    Q_PA = 11
    R_SUC = 12
    V_RES = 13


N_STATES = 14
N_VOLUMES = 10                       # the leading states that are volumes (kept >= 0)
COMPARTMENTS = ("la", "lv", "ao", "sa", "sv", "vc", "ra", "rv", "pa", "pu")


class In(IntEnum):
    """Indices of the model's inputs, held over one sample period."""

    HEART_PERIOD = 0   # s
    RSA = 1            # mmHg*s/mL
    RPA = 2            # mmHg*s/mL
    Q_RESERVOIR = 3    # mL/s into the right atrium (negative: withdrawal)
    G_SA = 4           # 1/RSA, filled per sample (the kernels multiply, never divide)
    EES_LV_CHANGE = 5  # relative change of the LV end-systolic elastance (0: the patient's own)


N_INPUTS = 6
IN_HEART_PERIOD = int(In.HEART_PERIOD)


class Dv(IntEnum):
    """Derived constants appended to the parameter array by :meth:`Lim2010.kernel_parameters`.

    Reciprocals are precomputed because the right-hand side is evaluated ~8000 times per
    simulated second and a division costs several multiplications.
    """

    G_MT = N_PARAMS
    G_AV = N_PARAMS + 1
    G_SV = N_PARAMS + 2
    G_RA = N_PARAMS + 3
    G_TC = N_PARAMS + 4
    G_PV = N_PARAMS + 5
    G_LA = N_PARAMS + 6
    INV_LAO = N_PARAMS + 7
    INV_LPA = N_PARAMS + 8
    INV_TAU_SUC = N_PARAMS + 9
    V_TH = N_PARAMS + 10


N_KERNEL_PARAMS = N_PARAMS + 11


class Ac(IntEnum):
    """Scratch rows of one sample: the activation constants (the heart period is held over
    a sample, so systole duration, rise time and the angular factors are computed once per
    sample instead of at every stage), then the quasi-steady suction resistance of the
    stage state."""

    T_SYS_V = 0
    T_RISE_V = 1
    K_RISE_V = 2
    K_FALL_V = 3
    T_SYS_A = 4
    T_RISE_A = 5
    K_RISE_A = 6
    K_FALL_A = 7
    SUC_TARGET = 8


N_SCRATCH = 9
N_ACT = 2                             # ventricular and atrial activation
#: the ten compartment pressures at the sample instant, in COMPARTMENTS order
N_TAPS = 10
V_LV = int(St.V_LV)
TAP_P_LA = 0
TAP_P_LV = 1
TAP_P_AO = 2

_HALF_PI = 0.5 * np.pi


# --- activation (3) -------------------------------------------------------------------

@jit_inline
def systole_duration(p, heart_period):
    """Ventricular systole duration Tsys = Tsys0 - ksys/T (L10 / Ursino 1998)."""
    return p[Par.TSYS0] - p[Par.KSYS] / heart_period


@jit_inline
def activation_constants(t_sys, kr):
    """``(t_rise, k_rise, k_fall)`` of a systole of ``t_sys`` s: rise time kr * Tsys and the
    angular factors (pi/2)/t_rise and (pi/2)/(Tsys - t_rise) of :func:`activation_shape`."""
    t_rise = kr * t_sys
    return t_rise, _HALF_PI / t_rise, _HALF_PI / (t_sys - t_rise)


@jit_inline
def activation_shape(u, t_sys, t_rise, k_rise, k_fall):
    """Activation e(u) in [0, 1] at time ``u`` after the onset of systole.

    Eq. (3)'s 0.5 (1 - cos(pi u / t_rise)) and 0.5 (1 + cos(pi (u - t_rise) / (Tsys - t_rise)))
    written as sin^2(k_rise u) and cos^2(k_fall (u - t_rise)): the same function, one
    polynomial on [0, pi/2], no branch (vectorises).
    """
    rising = u < t_rise
    phi = k_rise * u if rising else k_fall * (u - t_rise)
    s = sin_cos_quadrant(phi, not rising)
    inside = (u >= 0.0) & (u < t_sys)
    return s * s if inside else 0.0


@jit_inline
def activation(u, t_sys, kr):
    """Elastance activation e(u) in [0, 1] at time ``u`` after the onset of systole."""
    t_rise, k_rise, k_fall = activation_constants(t_sys, kr)
    return activation_shape(u, t_sys, t_rise, k_rise, k_fall)


@jit_inline
def atrial_time(u, lead, heart_period):
    """Time since the onset of atrial systole, ``lead`` s before the ventricles'."""
    ua = u + lead
    return ua - heart_period if ua >= heart_period else ua


@jit_inline
def ventricular_atrial(p, phase, heart_period):
    """``(ev, ea)``: ventricular and atrial activation at beat ``phase`` (in beats, [0, 1)).

    Phase 0 is the onset of ventricular systole; the atria contract ``atrial_lead`` seconds
    earlier, i.e. at the end of the previous beat.  Same operations as
    :func:`activations_lane`, hence the same bits.
    """
    u = phase * heart_period
    t_sys = systole_duration(p, heart_period)
    t_rise, k_rise, k_fall = activation_constants(t_sys, p[Par.KR])
    ev = activation_shape(u, t_sys, t_rise, k_rise, k_fall)
    t_sys_a = p[Par.ATRIAL_SYSTOLE]
    t_rise_a, k_rise_a, k_fall_a = activation_constants(t_sys_a, p[Par.KR])
    ua = atrial_time(u, p[Par.ATRIAL_LEAD], heart_period)
    ea = activation_shape(ua, t_sys_a, t_rise_a, k_rise_a, k_fall_a)
    return ev, ea


@jit_inline
def activations(p, phase, heart_period, act):
    """``act[0:2]`` = (ev, ea) at beat ``phase`` (the scalar form of the kernel contract)."""
    ev, ea = ventricular_atrial(p, phase, heart_period)
    act[0] = ev
    act[1] = ea


# --- constitutive laws (1), (2), (6): scalars shared by the lanes and per-sample code ---

@jit_inline
def chamber_pressure(v, e, ees, vd, p0, lam, v0, pe):
    """Time-varying elastance chamber pressure (mmHg), eq. (2)."""
    return e * ees * (v - vd) + (1.0 - e) * p0 * (exp(lam * (v - v0)) - 1.0) + pe


@jit_inline
def suction_law(dv, ks1, ks2, rmax):
    """Quasi-steady suction resistance ``dv`` mL below the threshold (0 above it), eq. (6)."""
    a = ks2 * dv
    a = a if a < 50.0 else 50.0
    r = ks1 * (exp(a) - 1.0)
    r = r if r < rmax else rmax
    return r if dv > 0.0 else 0.0


@jit_inline
def suction_target(p, v_lv):
    """Quasi-steady suction resistance for LV volume ``v_lv``."""
    return suction_law(p[Dv.V_TH] - v_lv, p[Par.SUCTION_KS1], p[Par.SUCTION_KS2],
                       p[Par.SUCTION_RMAX])


@jit_inline
def atria_and_vessels(xs, x, ps, p, n, ea, pth, vusv):
    """``(p_la, p_ao, p_sa, p_sv, p_vc, p_ra, p_pa, p_pu)``: the pressures (mmHg) of the
    eight compartments other than the ventricles, eqs. (1)-(2).

    Reads state ``i`` at ``xs[x + i * n]`` and parameter ``k`` at ``ps[p + k * n]``: one
    patient's arrays (``n`` = 1) or lane ``j`` of the lane buffer (``xs`` = ``ps`` = W,
    ``x`` = xo * LANES + j, ``p`` = P * LANES + j, ``n`` = LANES).  ``vusv`` is the systemic
    venous unstressed volume (a model may move it).  Shared by every kernel that needs these
    pressures, here and in the models built on this one.
    """
    p_la = chamber_pressure(xs[x + St.V_LA * n], ea, ps[p + Par.EESLA * n],
                            ps[p + Par.VDLA * n], ps[p + Par.P0LA * n],
                            ps[p + Par.LAMBDA_LA * n], ps[p + Par.V0LA * n], pth)
    p_ao = ps[p + Par.EAO * n] * (xs[x + St.V_AO * n] - ps[p + Par.VUAO * n]) + pth
    p_sa = ps[p + Par.ESA * n] * (xs[x + St.V_SA * n] - ps[p + Par.VUSA * n])
    p_sv = ps[p + Par.ESV * n] * (xs[x + St.V_SV * n] - vusv)
    p_vc = ps[p + Par.EVC * n] * (xs[x + St.V_VC * n] - ps[p + Par.VUVC * n]) + pth
    p_ra = chamber_pressure(xs[x + St.V_RA * n], ea, ps[p + Par.EESRA * n],
                            ps[p + Par.VDRA * n], ps[p + Par.P0RA * n],
                            ps[p + Par.LAMBDA_RA * n], ps[p + Par.V0RA * n], pth)
    p_pa = ps[p + Par.EPA * n] * (xs[x + St.V_PA * n] - ps[p + Par.VUPA * n]) + pth
    p_pu = ps[p + Par.EPU * n] * (xs[x + St.V_PU * n] - ps[p + Par.VUPU * n]) + pth
    return p_la, p_ao, p_sa, p_sv, p_vc, p_ra, p_pa, p_pu


@jit_inline
def ventricle_pressures(xs, x, ps, p, n, ev, pth, ees_lv):
    """``(p_lv, p_rv)``: the ventricles' pressures (mmHg) of eq. (2), LV end-systolic
    elastance ``ees_lv``; arrays and offsets as :func:`atria_and_vessels`."""
    p_lv = chamber_pressure(xs[x + St.V_LV * n], ev, ees_lv, ps[p + Par.VDLVF * n],
                            ps[p + Par.P0LVF * n], ps[p + Par.LAMBDA_LVF * n],
                            ps[p + Par.V0LVF * n], pth)
    p_rv = chamber_pressure(xs[x + St.V_RV * n], ev, ps[p + Par.EESRVF * n],
                            ps[p + Par.VDRVF * n], ps[p + Par.P0RVF * n],
                            ps[p + Par.LAMBDA_RVF * n], ps[p + Par.V0RVF * n], pth)
    return p_lv, p_rv


@jit_inline
def store_taps(out, o, n, p_la, p_lv, p_ao, p_sa, p_sv, p_vc, p_ra, p_rv, p_pa, p_pu):
    """The ten compartment pressures into ``out[o + i * n]``, in :data:`COMPARTMENTS` order
    (the model's taps)."""
    out[o] = p_la
    out[o + n] = p_lv
    out[o + 2 * n] = p_ao
    out[o + 3 * n] = p_sa
    out[o + 4 * n] = p_sv
    out[o + 5 * n] = p_vc
    out[o + 6 * n] = p_ra
    out[o + 7 * n] = p_rv
    out[o + 8 * n] = p_pa
    out[o + 9 * n] = p_pu


@jit_inline
def pressures(x, p, ev, ea, out, ees_lv_change=0.0):
    """Fill ``out[0:10]`` with the compartment pressures (mmHg) of state ``x``, eqs. (1)-(2).

    ``ees_lv_change`` is the input ``In.EES_LV_CHANGE`` (LV contractility scenarios).
    """
    pth = p[Par.PTHOR]
    p_la, p_ao, p_sa, p_sv, p_vc, p_ra, p_pa, p_pu = atria_and_vessels(
        x, 0, p, 0, 1, ea, pth, p[Par.VUSV])
    p_lv, p_rv = ventricle_pressures(x, 0, p, 0, 1, ev, pth,
                                     p[Par.EESLVF] * (1.0 + ees_lv_change))
    store_taps(out, 0, 1, p_la, p_lv, p_ao, p_sa, p_sv, p_vc, p_ra, p_rv, p_pa, p_pu)


@jit_inline
def lv_pressure(x, p, u, act):
    """LV pressure (mmHg) of state ``x`` with activation ``act``, eq. (2)."""
    return chamber_pressure(x[St.V_LV], act[0], p[Par.EESLVF] * (1.0 + u[In.EES_LV_CHANGE]),
                            p[Par.VDLVF], p[Par.P0LVF], p[Par.LAMBDA_LVF], p[Par.V0LVF],
                            p[Par.PTHOR])


@jit_inline
def valve(dp, g):
    """Ideal diode valve of conductance ``g``: forward flow only."""
    return dp * g if dp > 0.0 else 0.0


# --- the lanes: the kernel contract of a circulation model ------------------------------
# (W: the lane buffer, row r of lane j at W[r * LANES + j]; P, U, S: first rows of the
# model's parameters, inputs and scratch in it)


@jit_inline
def begin_sample_lane(W, j, P, U, S):
    """1/Rsa and the activation constants (:class:`Ac`) of lane ``j``'s sample."""
    L = LANES
    u = U * L + j
    W[u + In.G_SA * L] = 1.0 / W[u + In.RSA * L]
    period = W[u + In.HEART_PERIOD * L]
    kr = W[(P + Par.KR) * L + j]
    t_sys = W[(P + Par.TSYS0) * L + j] - W[(P + Par.KSYS) * L + j] / period
    t_rise, k_rise, k_fall = activation_constants(t_sys, kr)
    W[(S + Ac.T_SYS_V) * L + j] = t_sys
    W[(S + Ac.T_RISE_V) * L + j] = t_rise
    W[(S + Ac.K_RISE_V) * L + j] = k_rise
    W[(S + Ac.K_FALL_V) * L + j] = k_fall
    t_sys_a = W[(P + Par.ATRIAL_SYSTOLE) * L + j]
    t_rise_a, k_rise_a, k_fall_a = activation_constants(t_sys_a, kr)
    W[(S + Ac.T_SYS_A) * L + j] = t_sys_a
    W[(S + Ac.T_RISE_A) * L + j] = t_rise_a
    W[(S + Ac.K_RISE_A) * L + j] = k_rise_a
    W[(S + Ac.K_FALL_A) * L + j] = k_fall_a


@jit_inline
def activations_lane(W, phase, j, row, P, U, S):
    """(ev, ea) of lane ``j`` at beat ``phase`` into rows ``row``, ``row + 1``."""
    L = LANES
    period = W[(U + In.HEART_PERIOD) * L + j]
    u = phase * period
    c = S * L + j
    W[row * L + j] = activation_shape(
        u, W[c + Ac.T_SYS_V * L], W[c + Ac.T_RISE_V * L],
        W[c + Ac.K_RISE_V * L], W[c + Ac.K_FALL_V * L])
    ua = atrial_time(u, W[(P + Par.ATRIAL_LEAD) * L + j], period)
    W[(row + 1) * L + j] = activation_shape(
        ua, W[c + Ac.T_SYS_A * L], W[c + Ac.T_RISE_A * L],
        W[c + Ac.K_RISE_A * L], W[c + Ac.K_FALL_A * L])


@jit_inline
def stage_prepare_lanes(W, xo, n, P, S):
    """The suction target (6) of lanes ``0 .. n-1`` for the LV volume at rows ``xo``.

    The suction law's exponential is evaluated only when some lane is below its threshold
    (rare): otherwise every target is 0, as :func:`suction_law` gives above the threshold.
    """
    L = LANES
    below = 0.0
    for j in range(n):
        below += 1.0 if W[(P + Dv.V_TH) * L + j] - W[(xo + St.V_LV) * L + j] > 0.0 else 0.0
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
def circuit_lane(W, x, p, u, d, p_la, p_lv, p_ao, p_sa, p_sv, p_vc, p_ra, p_rv, p_pa, p_pu,
                 q_p, r_target, pump_on):
    """The flows (4), the volume balances (5), the suction resistance's relaxation (6) and
    the reservoir (7) of one lane from its ten compartment pressures: the derivatives of
    lim2010's fourteen states into ``W[d + i * LANES]`` (``x``, ``p``, ``u``: the lane's
    offsets of its state, parameter and input rows).  ``r_target`` is the suction
    resistance the inlet relaxes towards.  Returns ``(q_pv, q_pu, r_suc)``: the pulmonary
    valve's and the pulmonary veins' flows and the suction resistance.

    Shared by :func:`rhs_lane` and the right-hand sides of the models built on this one, so
    that these equations are written once.  Branch-free (selects).
    """
    L = LANES
    q_mt = valve(p_la - p_lv, W[p + Dv.G_MT * L])
    q_av = valve(p_lv - p_ao, W[p + Dv.G_AV * L])
    q_sa = (p_sa - p_sv) * W[u + In.G_SA * L]
    q_sv = (p_sv - p_vc) * W[p + Dv.G_SV * L]
    q_vc = (p_vc - p_ra) * W[p + Dv.G_RA * L]
    q_tc = valve(p_ra - p_rv, W[p + Dv.G_TC * L])
    q_pv = valve(p_rv - p_pa, W[p + Dv.G_PV * L])
    q_pu = (p_pu - p_la) * W[p + Dv.G_LA * L]
    q_ao = W[x + St.Q_AO * L]
    q_pa = W[x + St.Q_PA * L]
    r_suc = W[x + St.R_SUC * L]
    q_res = W[u + In.Q_RESERVOIR * L]
    dr_suc = (r_target - r_suc) if pump_on else -r_suc

    W[d + St.V_LA * L] = q_pu - q_mt
    W[d + St.V_LV * L] = q_mt - q_av - q_p
    W[d + St.V_AO * L] = q_av + q_p - q_ao
    W[d + St.V_SA * L] = q_ao - q_sa
    W[d + St.V_SV * L] = q_sa - q_sv
    W[d + St.V_VC * L] = q_sv - q_vc
    W[d + St.V_RA * L] = q_vc - q_tc + q_res
    W[d + St.V_RV * L] = q_tc - q_pv
    W[d + St.V_PA * L] = q_pv - q_pa
    W[d + St.V_PU * L] = q_pa - q_pu
    W[d + St.Q_AO * L] = (p_ao - p_sa - W[p + Par.RAO * L] * q_ao) * W[p + Dv.INV_LAO * L]
    W[d + St.Q_PA * L] = (p_pa - p_pu - W[u + In.RPA * L] * q_pa) * W[p + Dv.INV_LPA * L]
    W[d + St.R_SUC * L] = dr_suc * W[p + Dv.INV_TAU_SUC * L]
    W[d + St.V_RES * L] = -q_res
    return q_pv, q_pu, r_suc


@jit_inline
def lane_pressures(W, xo, ao, j, P, U):
    """``(p_la, p_lv, p_ao, p_sa, p_sv, p_vc, p_ra, p_rv, p_pa, p_pu)``: the ten compartment
    pressures (mmHg, :data:`COMPARTMENTS` order) of lane ``j``, eqs. (1)-(2), from the state
    at rows ``xo`` and the activation (ev, ea) at rows ``ao``, ``ao + 1``.  The one copy that
    :func:`rhs_lane` and :func:`sample_taps_lane` read."""
    L = LANES
    x = xo * L + j
    p = P * L + j
    pth = W[p + Par.PTHOR * L]
    p_la, p_ao, p_sa, p_sv, p_vc, p_ra, p_pa, p_pu = atria_and_vessels(
        W, x, W, p, L, W[(ao + 1) * L + j], pth, W[p + Par.VUSV * L])
    p_lv, p_rv = ventricle_pressures(
        W, x, W, p, L, W[ao * L + j], pth,
        W[p + Par.EESLVF * L] * (1.0 + W[(U + In.EES_LV_CHANGE) * L + j]))
    return p_la, p_lv, p_ao, p_sa, p_sv, p_vc, p_ra, p_rv, p_pa, p_pu


@jit_inline
def rhs_lane(W, xo, ao, do, j, P, U, S, q_p, pump_on):
    """Time derivative of lane ``j``'s model states, eqs. (1)-(7); returns the pump's
    ``(inlet pressure, outlet pressure, inlet resistance)``: LV and aortic pressure and
    the suction resistance.

    Reads the state at rows ``xo``, the activation (ev, ea) at rows ``ao``, ``ao + 1``, the
    suction target of the same state (:func:`stage_prepare_lanes`); writes the derivative
    to rows ``do``.  Branch-free (selects), so a loop of it over the lanes vectorises.
    """
    L = LANES
    p_la, p_lv, p_ao, p_sa, p_sv, p_vc, p_ra, p_rv, p_pa, p_pu = lane_pressures(
        W, xo, ao, j, P, U)
    _, _, r_suc = circuit_lane(W, xo * L + j, P * L + j, U * L + j, do * L + j, p_la, p_lv,
                               p_ao, p_sa, p_sv, p_vc, p_ra, p_rv, p_pa, p_pu, q_p,
                               W[(S + Ac.SUC_TARGET) * L + j], pump_on)
    return p_lv, p_ao, r_suc


@jit_inline
def sample_taps_lane(W, xo, ao, j, P, U, T):
    """The ten compartment pressures of lane ``j`` (state at rows ``xo``, activation at rows
    ``ao``) into rows ``T`` (the order of :func:`pressures`)."""
    p_la, p_lv, p_ao, p_sa, p_sv, p_vc, p_ra, p_rv, p_pa, p_pu = lane_pressures(
        W, xo, ao, j, P, U)
    store_taps(W, T * LANES + j, LANES, p_la, p_lv, p_ao, p_sa, p_sv, p_vc, p_ra, p_rv, p_pa,
               p_pu)


@jit_inline
def in_suction_lane(W, xo, j, P):
    """True while lane ``j``'s LV volume is below the suction threshold (6)."""
    L = LANES
    return W[(xo + St.V_LV) * L + j] < W[(P + Dv.V_TH) * L + j]


@jit_inline
def lv_pressure_lane(W, xo, ao, j, P, U):
    """LV pressure of lane ``j`` (state at rows ``xo``, activation at rows ``ao``)."""
    L = LANES
    p = P * L + j
    return chamber_pressure(W[(xo + St.V_LV) * L + j], W[ao * L + j],
                            W[p + Par.EESLVF * L] * (1.0 + W[(U + In.EES_LV_CHANGE) * L + j]),
                            W[p + Par.VDLVF * L], W[p + Par.P0LVF * L],
                            W[p + Par.LAMBDA_LVF * L], W[p + Par.V0LVF * L],
                            W[p + Par.PTHOR * L])


@jit_inline
def record(rec, k, x, p, u, prs):
    """The model's channels of sample ``k`` from the taps ``prs`` (:func:`pressures` order)."""
    rec[k, Ch.LVP] = prs[1]
    dp = prs[1] - prs[2]
    rec[k, Ch.Q_AV] = dp / p[Par.RAV] if dp > 0.0 else 0.0
    rec[k, Ch.P_AO] = prs[2]
    rec[k, Ch.P_LA] = prs[0]
    rec[k, Ch.V_LV] = x[St.V_LV]
    rec[k, Ch.R_SUC] = x[St.R_SUC]
    rec[k, Ch.HEART_RATE] = 60.0 / u[In.HEART_PERIOD]
    rec[k, Ch.RSA] = u[In.RSA]
    rec[k, Ch.RPA] = u[In.RPA]
    rec[k, Ch.V_RESERVOIR] = x[St.V_RES]
    rec[k, Ch.P_RA] = prs[6]
    rec[k, Ch.P_PA] = prs[8]
    rec[k, Ch.P_SA] = prs[3]


# --- the block --------------------------------------------------------------------------

#: Scenario inputs the model expresses and the input column each drives.
SCENARIO_INPUTS = ("heart_rate", "Rsa", "Rpa", "volume", "lv_contractility")


class Lim2010(CirculationModel):
    """Lim et al. 2010: ten compartments, time-varying elastance chambers, volume-triggered
    suction (the paper's plant)."""

    name = "lim2010"
    description = ("Lim et al. 2010 heart-circulation model: 4 time-varying elastance "
                   "chambers, 6 vessels, 2 inertances, volume-triggered suction")
    citation = ("Lim E, Dokos S, Cloherty SL, Salamonsen RF, Mason DG, Reizes JA, Lovell NH. "
                "Parameter-optimized model of cardiovascular-rotary blood pump interactions. "
                "IEEE Trans Biomed Eng 57(2):254-266, 2010")
    parameters = PARAMETER_SPECS
    states = tuple(StateSpec(f"v_{c}_ml", "mL", f"{c} volume") for c in COMPARTMENTS) + (
        StateSpec("q_ao_sa_ml_s", "mL/s", "aortic inertial flow"),
        StateSpec("q_pa_pu_ml_s", "mL/s", "pulmonary inertial flow"),
        StateSpec("r_suction_state_mmHg_s_ml", "mmHg*s/mL", "suction resistance"),
        StateSpec("v_reservoir_state_ml", "mL", "external reservoir volume"))
    inputs = ("heart_period", "Rsa", "Rpa", "reservoir_flow", "G_sa", "lv_elastance_change")
    scenario_inputs = SCENARIO_INPUTS
    default_preset = "lvad"
    cohort_variation = "table3"                # the paper's Table III
    healthy_preset = "healthy"
    provides = ("lvp", "p_la", "p_ao", "p_sa", "p_ra", "p_pa", "v_lv", "q_aortic_valve",
                "r_suction", "heart_rate", "rsa", "rpa", "v_reservoir", "beat_onset")

    @classmethod
    def check_values(cls, values: Mapping[str, float], origin: str = "<memory>") -> None:
        kr = values.get("kr")
        if kr is not None and not kr < 1.0:
            raise InputError(f"{origin}: parameters.kr: must be in (0, 1), got {kr}")

    @classmethod
    def kernel_parameters(cls, values: Mapping[str, float]) -> np.ndarray:
        out = np.empty(N_KERNEL_PARAMS)
        for s in PARAMETER_SPECS:
            out[Par[s.name.upper()]] = values[s.name]
        g = values.__getitem__
        out[Dv.G_MT] = 1.0 / g("Rmt")
        out[Dv.G_AV] = 1.0 / g("Rav")
        out[Dv.G_SV] = 1.0 / g("Rsv")
        out[Dv.G_RA] = 1.0 / g("Rra")
        out[Dv.G_TC] = 1.0 / g("Rtc")
        out[Dv.G_PV] = 1.0 / g("Rpv")
        out[Dv.G_LA] = 1.0 / g("Rla")
        out[Dv.INV_LAO] = 1.0 / g("Lao")
        out[Dv.INV_LPA] = 1.0 / g("Lpa")
        out[Dv.INV_TAU_SUC] = 1.0 / g("suction_tau")
        out[Dv.V_TH] = g("Vdlvf") + g("suction_margin") / g("Eeslvf")
        return out

    @classmethod
    def initial_state(cls, values: Mapping[str, float]) -> np.ndarray:
        """A plausible starting state that holds exactly ``Vtotal`` mL of blood.

        Vessels start at typical mean pressures, chambers at mid-cycle volumes; the systemic
        veins (the largest compliance) take whatever remains of Vtotal.  The first ~60 s of
        a simulation settle the circulation from here.
        """
        p = values
        pth = p["Pthor"]
        x = np.zeros(N_STATES)
        x[St.V_LA] = p["V0la"] + 40.0
        x[St.V_LV] = p["V0lvf"] + 70.0
        x[St.V_RA] = p["V0ra"] + 40.0
        x[St.V_RV] = p["V0rvf"] + 70.0
        x[St.V_AO] = p["Vuao"] + (90.0 - pth) / p["Eao"]
        x[St.V_SA] = p["Vusa"] + 85.0 / p["Esa"]
        x[St.V_VC] = p["Vuvc"] + (5.0 - pth) / p["Evc"]
        x[St.V_PA] = p["Vupa"] + (15.0 - pth) / p["Epa"]
        x[St.V_PU] = p["Vupu"] + (8.0 - pth) / p["Epu"]
        others = x[:N_VOLUMES].sum()
        x[St.V_SV] = p["Vtotal"] - others
        x[St.Q_AO] = 80.0
        x[St.Q_PA] = 80.0
        return x

    @classmethod
    def heart_period(cls, values: Mapping[str, float]) -> float:
        return float(values["Tc"])

    @classmethod
    def baseline_inputs(cls, values: Mapping[str, float]) -> dict[str, float]:
        """Heart rate (bpm), Rsa and Rpa (dyn*s/cm^5, as Table II prints them), the volume
        moved (mL) and the LV contractility (fraction of the patient's own)."""
        return {"heart_rate": 60.0 / values["Tc"],
                "Rsa": values["Rsa"] * DYN_S_CM5_PER_MMHG_S_ML,
                "Rpa": values["Rpa"] * DYN_S_CM5_PER_MMHG_S_ML,
                "volume": 0.0, "lv_contractility": 1.0}

    @classmethod
    def input_columns(cls, series: Mapping[str, np.ndarray]) -> np.ndarray:
        """Input columns (:class:`In`) from the scenario-input series (``volume`` as the
        flow over each sample, mL/s; the others as values at the sample instants)."""
        hr = series["heart_rate"]
        out = np.zeros((hr.shape[0], N_INPUTS))
        out[:, In.HEART_PERIOD] = 60.0 / hr
        out[:, In.RSA] = series["Rsa"] / DYN_S_CM5_PER_MMHG_S_ML
        out[:, In.RPA] = series["Rpa"] / DYN_S_CM5_PER_MMHG_S_ML
        out[:, In.Q_RESERVOIR] = series["volume"]
        out[:, In.EES_LV_CHANGE] = series["lv_contractility"] - 1.0
        return out

    @classmethod
    def inertial_rates(cls, values: Mapping[str, float], inputs: np.ndarray
                       ) -> tuple[float, float]:
        """``(aortic, pulmonary)``: the inertial modes' rates R/L (1/s) of (4), the
        pulmonary one at the largest Rpa of the run."""
        return (values["Rao"] / values["Lao"],
                float(inputs[:, In.RPA].max()) / values["Lpa"])

    @classmethod
    def fastest_rate(cls, values: Mapping[str, float], inputs: np.ndarray) -> float:
        """The aortic and pulmonary inertial modes (:meth:`inertial_rates`)."""
        return max(cls.inertial_rates(values, inputs))

    @classmethod
    def inlet_resistance_max(cls, values: Mapping[str, float]) -> float:
        """The largest resistance the model puts in series with the pump inlet (suction)."""
        return float(values["suction_rmax"])

    @classmethod
    def check_timing(cls, values: Mapping[str, float], inputs: np.ndarray, fs: float) -> None:
        """Reject heart periods for which systole does not fit in the beat, or shorter than
        the sample period ``1/fs`` (the engine records at most one beat onset per sample)."""
        periods = inputs[:, In.HEART_PERIOD]
        t_min = float(periods.min())
        if fs is not None and not t_min * fs > 1.0:
            raise InputError(f"heart_rate: {60.0 / t_min:.1f} bpm is a beat shorter than the "
                             f"{1.0 / fs:.4f} s sample period")
        t_sys = values["Tsys0"] - values["ksys"] / t_min
        if not (0.0 < t_sys < t_min):
            raise InputError(
                f"heart_rate: {60.0 / t_min:.1f} bpm gives a systole of {t_sys:.3f} s that "
                f"does not fit in the {t_min:.3f} s beat (Tsys = Tsys0 - ksys/T)")
        if values["atrial_systole"] >= t_min or values["atrial_lead"] >= t_min:
            raise InputError("atrial_systole/atrial_lead: must be shorter than the heart period")


__all__ = ["COMPARTMENTS", "DYN_S_CM5_PER_MMHG_S_ML", "Dv", "In", "Lim2010", "N_PARAMS",
           "PARAMETER_SPECS", "Par", "St", "TABLE1_NAMES", "chamber_pressure", "pressures",
           "ventricular_atrial"]

"""``vadlab pump PUMP``: a pump block as its data and figures.

Prints the pump's range, its H-Q fit against the published points (coefficients, RMSE per
published speed), its motor's current and power at the nominal speed and its artificial
pulse, and writes to ``--out``:

* ``hq.png`` -- the H-Q family of the pump's head relation with the published points over
  it (for a pump that ships them);
* ``motor.png`` -- steady motor current and electrical power against flow at several speeds,
  and the device's flow estimate against the true flow (where one current means two flows);
* ``pulse.png`` -- the artificial pulse: the speed command and the rotor's speed over three
  periods at the set speed (pumps with a pulse);
* ``hq_fit.csv`` -- the fit error per published speed.

With ``--check`` it also runs the pump against the clinic (:mod:`vadlab.workflows.pump_validation`,
:mod:`vadlab.workflows.pulse_detection`; checks, not fits) and writes:

* ``operating_point.csv`` -- the operating point on the nominal LVAD patient at the set speed
  beside the published clinical ranges;
* ``flow_estimate.csv``, ``flow_estimate_patients.csv`` -- the device's flow estimate against
  the true flow on ``--patients`` virtual patients (RMSE, r beside the published ones);
* ``pulse_detection.csv`` -- (pumps with an artificial pulse) detect-eval with the pulse on
  and off, the plain and the pulse-aware detector, ``--detector-patients`` per scenario.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from vadlab.blocks.signals import RPM_TO_RAD_S
from vadlab.cli.common import finite_float, positive_int
from vadlab.errors import InputError
from vadlab.io import check_out_name, output_lock, prepare_output_dir, write_csv
from vadlab.model.parameters import DEFAULT_PRESET
from vadlab.pumps import PUMPS
from vadlab.pumps.head_surface import fit_errors
from vadlab.pumps.motor import drive_current_power, estimated_flow, load_torque, motor_kernel_values
from vadlab.report.figures import save_figure
from vadlab.workflows.pulse_detection import evaluate_pulse
from vadlab.workflows.pump_validation import (
    CohortSettings,
    clinical_table,
    flow_estimate_cohort,
    operating_point,
)

#: Flows (L/min) the motor curves span.
FLOW_SPAN_L_MIN = 12.0


def published(block) -> dict:
    """The pump's published H-Q points (``{}`` for a pump that ships none)."""
    return block.published_hq() if hasattr(block, "published_hq") else {}


def head_curve(block, values, rpm: float, q_l_min: np.ndarray) -> np.ndarray:
    """The pump's head (mmHg) at ``rpm`` over flows ``q_l_min``: its own compiled ``head``."""
    kernel = block.kernel_module().head
    p = block.kernel_parameters(values, "instant")
    omega = rpm * RPM_TO_RAD_S
    return np.array([kernel(p, 0, omega, q / 0.06) for q in np.asarray(q_l_min, dtype=float)])


def head_family(block, values, speeds) -> Figure:
    """The pump's H-Q family at ``speeds`` (rpm) with the published points over it."""
    points = published(block)
    errors = fit_errors(block.head_coefficients(values), points) if points else {}
    fig = Figure(figsize=(7.5, 5.0), layout="constrained")
    ax = fig.subplots()
    every = sorted(set(speeds) | set(points))
    colours = {rpm: f"C{i % 10}" for i, rpm in enumerate(every)}
    q_top = max([float(q.max()) for q, _ in points.values()] or [8.0]) * 1.1
    for rpm in every:
        q = np.linspace(0.0, q_top, 200)
        h = head_curve(block, values, rpm, q)
        keep = h >= 0.0
        label = f"{rpm:.0f} rpm"
        if rpm in errors:
            label += f" (RMSE {errors[rpm][0]:.1f} mmHg)"
        ax.plot(q[keep], h[keep], color=colours[rpm], lw=1.4, label=label)
        if rpm in points:
            ax.plot(*points[rpm], "o", ms=5, mfc="white", color=colours[rpm])
    ax.set_xlabel("flow (L/min)")
    ax.set_ylabel("pressure head (mmHg)")
    ax.set_xlim(0.0, q_top)
    ax.set_ylim(bottom=0.0)
    if points:
        ax.plot([], [], "o", ms=5, mfc="white", color="0.3", label="published points")
        ax.set_title(f"{block.name}: H-Q surface fitted to the published points "
                     f"(RMSE {errors['all'][0]:.2f} mmHg over all)", fontsize=10)
        ax.text(0.01, 0.01, f"points: {block.published_hq_source()}", transform=ax.transAxes,
                fontsize=6, color="0.35", va="bottom")
    else:
        ax.set_title(f"{block.name}: H-Q relation of the block ({block.citation})",
                     fontsize=8)
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3)
    return fig


def steady_motor(values, rpm: float, q_l_min: np.ndarray):
    """Steady current (A), power (W) and the device's estimate (L/min) at ``rpm`` for true
    flows ``q_l_min`` (eqs. (M2)-(M5), no acceleration)."""
    friction, friction_set, q_max = motor_kernel_values(values)
    omega = rpm * RPM_TO_RAD_S
    c = (values["torque_w3"], values["torque_qw2"], values["torque_qw"], values["torque_qq"])
    current, power, estimate = [], [], []
    for q in np.asarray(q_l_min, dtype=float) / 0.06:
        torque = load_torque(omega, q, friction, *c)
        i, p = drive_current_power(torque, omega, values["motor_kt"], values["motor_resistance"])
        current.append(i)
        power.append(p)
        estimate.append(estimated_flow(torque, omega, friction_set, *c, q_max) * 0.06)
    return np.array(current), np.array(power), np.array(estimate)


def motor_figure(block, values, speeds) -> Figure:
    fig = Figure(figsize=(11.0, 3.8), layout="constrained")
    ax = fig.subplots(1, 3)
    q = np.linspace(0.0, FLOW_SPAN_L_MIN, 241)
    for i, rpm in enumerate(speeds):
        cur, pw, est = steady_motor(values, rpm, q)
        # only the flows the pump can give at this speed (head >= 0: forward pressure rise)
        can = head_curve(block, values, rpm, q) >= 0.0
        ax[0].plot(q[can], cur[can], color=f"C{i}", label=f"{rpm:.0f} rpm")
        ax[1].plot(q[can], pw[can], color=f"C{i}")
        ax[2].plot(q[can], est[can], color=f"C{i}")
    ax[2].plot(q, q, "--", color="0.5", lw=0.8, label="estimate = true flow")
    ax[0].set_ylabel("motor current (A)")
    ax[1].set_ylabel("electrical power (W)")
    ax[2].set_ylabel("the device's flow estimate (L/min)")
    for a in ax:
        a.set_xlabel("true pump flow (L/min)")
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7)
    ax[2].legend(fontsize=7, loc="upper left")
    ax[0].set_title("current (steady, eq. M3)", fontsize=9)
    ax[1].set_title("power (eq. M4)", fontsize=9)
    ax[2].set_title("flow estimate (eq. M5): folds back past the\ncurrent's peak (one current, "
                    "two flows)", fontsize=9)

    fig.suptitle(f"{block.name}: motor (haematocrit {values['blood_hematocrit']:g} %, "
                 f"device set to {values['estimator_hematocrit']:g} %); each curve ends where "
                 f"the head reaches 0 mmHg", fontsize=10)
    return fig


def pulse_trace(block, values, rpm: float, periods: int = 3, fs: float = 1000.0):
    """``(t, command rpm, rotor rpm)`` of the artificial pulse at set speed ``rpm``: the
    command of the pump's own compiled ``speed_command`` and the rotor following it through
    its drive law (eq. (3): first-order lag and acceleration limit, integrated at ``fs``)."""
    kernel = block.kernel_module().speed_command
    p = block.kernel_parameters(values, "rotor")
    t = np.arange(0.0, periods * values["pulse_period_s"], 1.0 / fs)
    cmd = np.array([kernel(p, 0, rpm, ti) / RPM_TO_RAD_S for ti in t])
    rotor = np.empty_like(cmd)
    n, tau, amax = rpm, values["rotor_tau"], values["rotor_accel_max"]
    for i, c in enumerate(cmd):
        rotor[i] = n
        n += float(np.clip((c - n) / tau, -amax, amax)) / fs
    return t, cmd, rotor


def pulse_figure(block, values, rpm: float) -> Figure:
    t, cmd, rotor = pulse_trace(block, values, rpm)
    fig = Figure(figsize=(9.0, 3.6), layout="constrained")
    ax = fig.subplots()
    ax.plot(t, cmd, color="0.5", lw=1.0, drawstyle="steps-post", label="speed command")
    ax.plot(t, rotor, color="C3", lw=1.4, label="rotor (drive lag and acceleration limit)")
    ax.axhline(rpm, color="0.7", lw=0.6, ls=":")
    down, up, period = values["pulse_down_s"], values["pulse_up_s"], values["pulse_period_s"]
    ax.set_xlabel("time (s)")
    ax.set_ylabel("speed (rpm)")
    ax.set_title(f"{block.name}: artificial pulse at {rpm:.0f} rpm -- every {period:g} s, "
                 f"-{values['pulse_depth_rpm']:.0f} rpm for {down:g} s then "
                 f"+{values['pulse_rise_rpm']:.0f} rpm for {up:g} s", fontsize=9)
    ax.legend(fontsize=7, loc="lower right", bbox_to_anchor=(1.0, 0.07))
    ax.grid(alpha=0.3)
    ax.text(0.01, 0.02, "period and 4000 rpm threshold: Abbott; depth and widths: the open "
                        "Modelica model VAD2 (not confirmed by the manufacturer)",
            transform=ax.transAxes, fontsize=7, color="0.35")
    return fig


def _speeds(block, text: str | None) -> list[float]:
    if text is None:
        return sorted(published(block)) or [block.speed_min_rpm, block.nominal_speed_rpm,
                                            block.speed_max_rpm]
    out = []
    for part in text.split(","):
        try:
            rpm = float(part)
        except ValueError:
            raise InputError(f"speeds: {part.strip()!r} is not a speed in rpm") from None
        out.append(block.check_operating_speed(rpm, "speeds"))
    return out


def cmd_pump(args) -> int:
    block = PUMPS.get(args.pump)
    values = block.defaults()
    if args.pulse is not None:
        if not block.artificial_pulse:
            raise InputError(f"pulse: {block.describe_range()} has no artificial pulse")
        values["pulse_on"] = 1.0 if args.pulse == "on" else 0.0
    rpm = block.nominal_speed_rpm if args.rpm is None else \
        block.check_operating_speed(args.rpm, "rpm")
    speeds = _speeds(block, args.speeds)
    out = check_out_name(args.out)
    points = published(block)
    print(f"{block.name}: {block.description}")
    print(f"  operating range {block.speed_min_rpm:g}-{block.speed_max_rpm:g} rpm, nominal "
          f"{block.nominal_speed_rpm:g} rpm (physical limit {block.speed_limit_rpm:g} rpm)")
    errors = {}
    if points:
        k = block.head_coefficients(values)
        errors = fit_errors(k, points)
        print("  H-Q surface (H): H = k0 w^2 + k1 Q w + k2 Q^2 + k3 Q^3/w (w krpm, Q L/min): "
              + ", ".join(f"k{i} = {c:.6g}" for i, c in enumerate(k)))
        print("  fit against the published points (the fit's targets):")
        for key, (rmse, worst) in errors.items():
            label = "all" if key == "all" else f"{key:.0f} rpm"
            print(f"    {label:>10s}  RMSE {rmse:5.2f} mmHg   max |error| {worst:5.2f} mmHg")
    else:
        print(f"  H-Q relation: the block's own ({block.citation}); no published points")
    motor = "motor_kt" in values
    if motor:
        cur, pw, est = steady_motor(values, rpm, np.array([2.0, 4.0, 6.0]))
        print(f"  motor at {rpm:.0f} rpm, 2/4/6 L/min: current "
              + "/".join(f"{c:.3f}" for c in cur) + " A, power "
              + "/".join(f"{p:.2f}" for p in pw) + " W, device estimate "
              + "/".join(f"{e:.2f}" for e in est) + " L/min")
    schedule = block.pulse_schedule(values, rpm)
    if block.artificial_pulse:
        print(f"  artificial pulse: {'on' if values['pulse_on'] > 0.5 else 'off'}; from "
              f"{values['pulse_min_speed_rpm']:g} rpm every {values['pulse_period_s']:g} s: "
              f"-{values['pulse_depth_rpm']:g} rpm for {values['pulse_down_s']:g} s, then "
              f"+{values['pulse_rise_rpm']:g} rpm for {values['pulse_up_s']:g} s"
              + ("" if schedule else f" (not at {rpm:g} rpm)"))
    else:
        print("  artificial pulse: none")
    with output_lock(out, kind="pump"):
        out = prepare_output_dir(out, kind="pump", overwrite=True)
        written = ["hq.png"]
        save_figure(head_family(block, values, speeds), out / "hq.png")
        if errors:
            table = pd.DataFrame([{"speed_rpm": key, "rmse_mmHg": v[0],
                                   "max_error_mmHg": v[1]} for key, v in errors.items()])
            write_csv(table, out / "hq_fit.csv")
            written.append("hq_fit.csv")
        if motor:
            motor_speeds = [block.speed_min_rpm, block.nominal_speed_rpm, block.speed_max_rpm]
            save_figure(motor_figure(block, values, motor_speeds), out / "motor.png")
            written.append("motor.png")
        if block.artificial_pulse:
            save_figure(pulse_figure(block, values, rpm), out / "pulse.png")
            written.append("pulse.png")
        if args.check:
            written += run_checks(block, values, rpm, args, out)
    print(f"wrote {', '.join(written)} to {out}")
    return 0


def run_checks(block, values, rpm: float, args, out) -> list[str]:
    """``--check``: the operating point, the flow estimate on a cohort and (with a pulse)
    the detector with the pulse on and off, each printed and written to ``out``."""
    changes = {"pulse_on": values["pulse_on"]} if block.artificial_pulse else None
    written = []
    table = clinical_table([operating_point(block.name, rpm, pump_parameters=changes)])
    write_csv(table, out / "operating_point.csv", float_format="%.6g")
    written.append("operating_point.csv")
    print(f"  operating point on the {DEFAULT_PRESET} patient at {rpm:g} rpm (a check, not a "
          f"fit):")
    for _, row in table.iterrows():
        lo = "-inf" if pd.isna(row["low"]) else f"{row['low']:g}"
        hi = "inf" if pd.isna(row["high"]) else f"{row['high']:g}"
        print(f"    {row['index']:26s} {row['model']:8.3f}  published {lo}..{hi}  "
              f"{'inside' if row['ok'] else 'OUTSIDE'}")
    if "motor_kt" in values:
        summary, per = flow_estimate_cohort(block.name, CohortSettings(patients=args.patients),
                                            pump_parameters=changes)
        write_csv(pd.DataFrame([summary]), out / "flow_estimate.csv", float_format="%.6g")
        write_csv(per, out / "flow_estimate_patients.csv", float_format="%.6g")
        written += ["flow_estimate.csv", "flow_estimate_patients.csv"]
        print(f"  flow estimate vs true flow, {summary['patients']} patients "
              f"({summary['failed']} failed): RMSE {summary['rmse_l_min']:.3f} L/min, "
              f"r = {summary['r']:.3f} (200 Hz); per beat RMSE "
              f"{summary['beat_rmse_l_min']:.3f} L/min, r = {summary['beat_r']:.3f}; "
              f"published (HeartMate 3) {summary['published_rmse_l_min']} L/min, "
              f"r = {summary['published_r']}")
    if block.artificial_pulse:
        df = evaluate_pulse(patients=args.detector_patients, pump=block.name,
                            workers=args.workers)
        write_csv(df, out / "pulse_detection.csv", float_format="%.6g")
        written.append("pulse_detection.csv")
        every = df[df["noise_variance"].isna()]
        print(f"  detector with the artificial pulse ({args.detector_patients} patients per "
              f"scenario, noise variances 0 and 4, all levels):")
        for row in every.itertuples():
            print(f"    pulse {row.pulse:3s} {row.detector:11s} recall "
                  f"{row.detection_rate:.4f}  false {row.false_detections:.0f}  error "
                  f"{row.accuracy_mmHg_mean:.3f} mmHg")
    return written


def register(sub) -> None:
    """Add ``pump`` to the ``vadlab`` command."""
    p = sub.add_parser("pump", help="a pump block: H-Q fit against the published points, "
                                    "motor current and power, artificial pulse (figures)")
    p.add_argument("pump", help=f"the pump ({', '.join(PUMPS.names())})")
    p.add_argument("--rpm", type=finite_float, default=None,
                   help="set speed of the motor figures' and the pulse's printout and trace "
                        "(default: the pump's nominal speed)")
    p.add_argument("--speeds", default=None,
                   help="comma-separated speeds (rpm) of the H-Q family (default: the "
                        "published speeds)")
    p.add_argument("--pulse", default=None, choices=("on", "off"),
                   help="the artificial pulse on or off (pumps with one; default: the "
                        "pump's own setting)")
    p.add_argument("--check", action="store_true",
                   help="also run the pump against the clinic: its operating point, its flow "
                        "estimate on a cohort and (with an artificial pulse) detect-eval "
                        "with the pulse on and off (minutes)")
    p.add_argument("--patients", type=positive_int, default=12,
                   help="--check: virtual patients of the flow-estimate cohort (default 12)")
    p.add_argument("--detector-patients", type=positive_int, default=2,
                   help="--check: detect-eval patients per scenario (default 2)")
    p.add_argument("--workers", type=positive_int, default=1,
                   help="--check: worker processes of detect-eval (default 1)")
    p.add_argument("--out", required=True, help="output folder for the figures")
    p.set_defaults(func=cmd_pump)


__all__ = ["cmd_pump", "head_family", "motor_figure", "pulse_figure", "pulse_trace",
           "register", "steady_motor"]

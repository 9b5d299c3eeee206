"""The one door to a simulation: :class:`Simulation`.

A simulation is a patient on a pump (:class:`~vadlab.model.parameters.ParameterSet`: the
circulation model's parameters and the pump's), a scenario, a preload source (what gives
the controller its LVEDP), a controller and a protocol::

    sim = Simulation("clinical", "rest-exercise", controller=MFAC(), noise_variance=1.0, seed=3)
    res = sim.run()                       # SimulationResult: named signals, beats, detections

    trunk = sim.start()                   # the run up to the controller start ...
    a, b = trunk.fork(MFAC()), trunk.fork(PID())   # ... continued under two controllers

    Simulation("paper", preload=None, speed_rpm=2600.0, duration_s=60).run()   # open loop

``preload=None`` is an open-loop run: no sensor, no controller, the pump at a prescribed
speed (``speed_rpm``: constant or one value per sample), optionally out of the circuit
(``pump_on=False``) and with the full state recorded (``keep_states``).  Every workflow --
the study, the comparison, the sensitivity analysis, robustness, faults, tuning,
calibration, detect-eval, the Gymnasium environment and the command line -- builds its runs
here; :func:`vadlab.simulate` is this door with the study's defaults.
"""

from __future__ import annotations

import math
from dataclasses import fields, replace

import numpy as np

from vadlab.control.protocol import needed_signals
from vadlab.control.registry import controller_object
from vadlab.engine.assembly import DEFAULT_PRELOAD, check_signals, system_of
from vadlab.engine.closed_loop import ClosedLoopRun
from vadlab.engine.open_loop import allocate, run_open_loop
from vadlab.engine.result import SimulationResult, raise_for_status
from vadlab.engine.spec import (
    STABILITY_MARGIN,
    RunSpec,
    SolverSettings,
    check_speed,
    scenario_inputs,
)
from vadlab.errors import InputError
from vadlab.model.parameters import DEFAULT_PRESET, ParameterSet
from vadlab.preload import PRELOAD_SOURCES
from vadlab.scenarios.protocol import Protocol
from vadlab.scenarios.scenario import Scenario
from vadlab.sensing.sensor import noise_sequence

_PROTOCOL_FIELDS = {f.name for f in fields(Protocol)}
#: Short names accepted for the protocol fields a caller changes most.
_ALIASES = {"onset_s": "scenario_onset_s"}


def _patient(patient) -> ParameterSet:
    if isinstance(patient, ParameterSet):
        return patient
    if isinstance(patient, str):
        return ParameterSet.preset(patient)
    raise InputError(f"patient: expected a ParameterSet or a preset name, got {patient!r}")


class Simulation:
    """One patient, one scenario, one controller under one protocol.

    Parameters
    ----------
    patient : ParameterSet or str
        A patient (and its pump) or a preset name (default ``clinical``, the study's nominal
        LVAD patient: :data:`vadlab.model.parameters.DEFAULT_PRESET`).
    scenario : str or Scenario
        The time-varying inputs (default ``baseline``: no change).
    controller : object or str, optional
        A controller object (copied for each run) or a registry name
        (:mod:`vadlab.control.registry`); constant speed if omitted (closed loop).
    pump : str or block, optional
        Run the patient on this pump instead of its own (its default parameters).
    pump_parameters : mapping, optional
        Values replacing the pump's defaults (``{"pulse_on": 0}``: a HeartMate 3 with its
        artificial pulse off); a name the pump does not have is a one-line error naming it.
    preload : str, block or None
        The preload source (default ``lvp-detector``); None for an open-loop run.
    protocol : Protocol, optional
        Timing, set-point rule, speed limits, pump dynamics (default: the paper's).
        Keyword arguments naming protocol fields (``duration_s=200``, ``onset_s=100``)
        replace single fields.
    noise_variance, seed : float, int
        White sensor noise (mmHg^2) and its seed, unless ``noise`` gives the additive
        signal itself (one value per sample; NaN: dropout).
    sensor : ndarray, optional
        Sensor-fault parameters (:class:`vadlab.sensing.sensor.SensorArrays`).
    supervisor : tuple, optional
        ``(params, state)`` of the safety supervisor (default off).
    detector : DetectorSettings, optional
        Settings of the preload source.
    solver : SolverSettings, optional
        Sample rate and integrator substeps.
    speed_rpm : float or ndarray, optional
        Open loop: the pump speed, constant or one value per sample (default the
        protocol's initial speed).
    pump_on : bool
        Open loop: False removes the pump from the circuit.
    keep_states : bool
        Open loop: also record the full state at every sample.
    x0 : ndarray, optional
        Initial state.
    """

    def __init__(self, patient=DEFAULT_PRESET, scenario="baseline", controller=None, *, pump=None,
                 pump_parameters=None, preload=DEFAULT_PRELOAD, protocol: Protocol | None = None,
                 noise_variance: float = 0.0, seed=0, noise=None, sensor=None,
                 supervisor=None, detector=None, solver: SolverSettings | None = None,
                 speed_rpm=None, pump_on: bool = True, keep_states: bool = False, x0=None,
                 **protocol_changes):
        params = _patient(patient)
        if pump is not None or pump_parameters is not None:
            params = params.with_pump(params.pump if pump is None else pump, pump_parameters)
        if preload is not None:
            PRELOAD_SOURCES.get(preload)
        scenario = Scenario.load(scenario) if isinstance(scenario, str) else scenario
        if not isinstance(scenario, Scenario):
            raise InputError(f"scenario: expected a name or a Scenario, got {scenario!r}")
        scenario.check_model(params.model)
        solver = solver or SolverSettings()
        protocol = self._protocol(protocol, protocol_changes,
                                  open_loop=preload is None).for_pump(params.pump)
        if preload is not None:
            system = system_of(params, preload)       # refuses blocks that do not fit
            check_flow_signal(protocol, system)
            if controller is not None:
                check_controller(controller, system, protocol.pump_flow_signal)
        n = int(round(protocol.duration_s * solver.fs))
        if preload is None:
            if controller is not None:
                raise InputError("controller: an open-loop run (preload=None) has no "
                                 "controller; give speed_rpm instead")
            speed = protocol.initial_speed_rpm if speed_rpm is None else speed_rpm
            speed = np.broadcast_to(np.asarray(speed, dtype=float), (n,)).copy()
            limit = params.pump.speed_limit_rpm
            if not np.all(np.isfinite(speed)) or speed.min() < 0 or speed.max() > limit:
                raise InputError(f"rpm: every value must be in [0, {limit:g}] rpm (the "
                                 f"{params.pump.name} pump's range)")
            noise = None
        else:
            if speed_rpm is not None or keep_states or not pump_on:
                raise InputError("speed_rpm/keep_states/pump_on: only for an open-loop run "
                                 "(preload=None)")
            speed = None
            noise = (noise_sequence(n, noise_variance, seed) if noise is None
                     else np.asarray(noise, dtype=float))
        self.spec = RunSpec(params=params, scenario=scenario, protocol=protocol, solver=solver,
                            preload=preload, noise=noise, detector=detector, sensor=sensor,
                            supervisor=supervisor, speed_rpm=speed, pump_on=bool(pump_on),
                            keep_states=bool(keep_states), x0=x0)
        self.controller = controller
        self.meta = {"noise_variance": noise_variance, "seed": seed,
                     "update": protocol.update}

    @staticmethod
    def _protocol(protocol, changes, open_loop: bool) -> Protocol:
        protocol = protocol or Protocol()
        changes = {_ALIASES.get(k, k): v for k, v in changes.items()}
        unknown = sorted(set(changes) - _PROTOCOL_FIELDS)
        if unknown:
            raise InputError(f"protocol: unknown field(s) {', '.join(unknown)} (known: "
                             f"{', '.join(sorted(_PROTOCOL_FIELDS))})")
        duration = changes.get("duration_s", protocol.duration_s)
        if isinstance(duration, (int, float)) and not isinstance(duration, bool) \
                and not (math.isfinite(duration) and duration > 0):
            raise InputError(f"duration: must be > 0 s, got {duration}")
        if open_loop and "controller_start_s" not in changes:
            changes["controller_start_s"] = 0.0    # no controller: its start is irrelevant
        return replace(protocol, **changes) if changes else protocol

    # ------------------------------------------------------------------ runs
    @property
    def params(self) -> ParameterSet:
        return self.spec.params

    def new_run(self, controller=None) -> ClosedLoopRun:
        """A closed-loop run at t = 0 (to advance, alone or with others)."""
        return ClosedLoopRun(self.spec, controller)

    def start(self) -> ClosedLoopRun:
        """The closed-loop run up to the controller start, ready to be forked (raises
        :class:`~vadlab.errors.SimulationError` if it fails)."""
        trunk = self.new_run(None)
        trunk.advance()
        trunk.check()
        return trunk

    def run(self) -> SimulationResult:
        """Simulate to the end (the closed loop under :attr:`controller`, constant speed if
        it is None; or the open loop)."""
        if not self.spec.closed_loop:
            return _open_loop(self.spec)
        spec = "constant" if self.controller is None else self.controller
        label = spec if isinstance(spec, str) else (getattr(spec, "name", None)
                                                    or type(spec).__name__)
        ctrl = controller_object(spec, self.spec.protocol, label)
        run = self.start().fork(ctrl).advance()
        return run.result(meta={"controller": label, **self.meta})


def check_controller(controller, system, pump_flow_signal: str = "true") -> None:
    """A one-line InputError if ``controller`` (an object or a registry name) reads a signal
    the blocks of ``system`` do not provide."""
    ctrl = controller_object(controller) if isinstance(controller, str) else controller
    name = controller if isinstance(controller, str) else (
        getattr(controller, "name", None) or type(controller).__name__)
    check_signals(needed_signals(ctrl, pump_flow_signal), system, f"controller {name!r}")


def check_flow_signal(protocol: Protocol, system) -> None:
    """A one-line InputError for ``pump_flow_signal = "estimate"`` on a pump that estimates
    no flow."""
    if protocol.pump_flow_signal == "estimate" and \
            "pump_flow_estimate" not in system.pump.provides:
        raise InputError(f"protocol.pump_flow_signal: the {system.pump.name} pump gives no "
                         f"flow estimate (no motor model); use \"true\"")


def _open_loop(spec: RunSpec) -> SimulationResult:
    """The open-loop run of ``spec`` (prescribed speed, no sensor)."""
    params, solver, protocol = spec.params, spec.solver, spec.protocol
    system = system_of(params)
    n = spec.n_samples
    inputs = scenario_inputs(params, spec.scenario, n, solver, protocol.scenario_onset_s,
                             spec.pump_on, system)
    x = system.initial_state(params) if spec.x0 is None else np.array(spec.x0, dtype=float)
    rec, beats, states, status = allocate(n, solver.fs, spec.keep_states, system)
    nb = run_open_loop(system, x, system.kernel_parameters(params), inputs, spec.speed_rpm,
                       solver.fs, solver.substeps_for(params, inputs, system), rec, beats,
                       states, status)
    raise_for_status(status, x, solver.fs, system.state_names, system.n_volumes)
    return SimulationResult(
        fs=solver.fs, channels=rec, beats=beats[:min(nb, beats.shape[0])], final_state=x,
        states=states if spec.keep_states else None, state_names=system.state_names,
        meta={"preset": params.name, **system.names, "scenario": spec.scenario.name,
              "rpm": float(spec.speed_rpm[0]) if spec.pump_on else "off",
              "duration_s": protocol.duration_s, "onset_s": protocol.scenario_onset_s})


__all__ = ["RunSpec", "STABILITY_MARGIN", "Simulation", "SolverSettings", "check_controller",
           "check_flow_signal", "check_speed", "scenario_inputs"]

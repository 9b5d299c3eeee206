"""vadlab: a testbed for physiological control of rotary LVADs.

The user's API is flat (``import vadlab as vl``; see :mod:`vadlab.api`)::

    p = vl.Patient.from_cohort("rest-exercise", 3, seed=1)
    res = vl.simulate(p, "rest-exercise", controller=vl.MFAC())
    res.to_pandas(); res.metrics(); res.plot()
    vl.Study(patients=20, controllers=["mfac", "pid"]).run("out")

The one door to a simulation is :class:`Simulation` (``vl.simulate`` is it with the
study's defaults): a patient on a pump, a scenario, a preload source, a controller and a
protocol.  Layers, each importing only those below it (``docs/architecture.md``):

- blocks -- :mod:`vadlab.circulation` (heart-circulation models: ``lim2010``),
  :mod:`vadlab.pumps` (``ventrassist``), :mod:`vadlab.preload` (``lvp-detector``),
  :mod:`vadlab.control` (the controller protocol, MFAC, PID, the field's controllers,
  safety layer, registry), :mod:`vadlab.blocks` (what a block is, registries, signals),
  :mod:`vadlab.model` (a patient's parameters), :mod:`vadlab.scenarios` (Table II, the
  protocol), :mod:`vadlab.cohort` (virtual patients), :mod:`vadlab.sensing` (sensor,
  LVEDP detector, supervisor);
- :mod:`vadlab.engine` -- the loop generated from the chosen blocks, the integrator,
  results, and the door;
- :mod:`vadlab.experiments` -- the one trial, the noise streams, metrics, execution;
- :mod:`vadlab.workflows` -- study, detector evaluation and tuning, controller tuning,
  sensitivity analysis, statistics, benchmarks;
- :mod:`vadlab.report` -- figures and HTML;
- :mod:`vadlab.api` and :mod:`vadlab.cli` -- this face and the ``vadlab`` command;
- :mod:`vadlab.rl` -- the Gymnasium environment ``vadlab/LVAD-v0``, registered on
  ``import vadlab`` when Gymnasium (``vadlab[rl]``) is installed.
"""

import importlib.util

from vadlab._version import __version__
from vadlab.api import (
    MFAC,
    PID,
    ConstantSpeed,
    ControllerContext,
    Obs,
    Observation,
    Patient,
    Protocol,
    Result,
    Simulation,
    Study,
    StudyResult,
    controllers,
    create,
    models,
    preload_sources,
    presets,
    pump_names,
    scenarios,
    simulate,
)


# Gymnasium's convention for environment packages: importing the package registers its
# environments, so gymnasium.make("vadlab/LVAD-v0") works after `import vadlab`.  Gymnasium
# is an optional extra (vadlab[rl]): without it nothing is registered and nothing fails.
def _gymnasium_installed() -> bool:
    try:
        return importlib.util.find_spec("gymnasium") is not None
    except (ImportError, ValueError):      # a module that refuses to be found
        return False


if _gymnasium_installed():
    import vadlab.rl  # noqa: E402,F401  (registers vadlab/LVAD-v0)

__all__ = ["ConstantSpeed", "ControllerContext", "MFAC", "PID", "Obs", "Observation",
           "Patient", "Protocol", "Result", "Simulation", "Study", "StudyResult",
           "__version__", "controllers", "create", "models", "preload_sources", "presets",
           "pump_names", "scenarios", "simulate"]

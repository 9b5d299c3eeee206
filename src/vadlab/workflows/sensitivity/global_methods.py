"""Global sensitivity of SAE under PID: Morris screening and Sobol indices over the box.

:func:`run_morris` (elementary effects) and :func:`run_sobol` (first- and total-order
indices) explore the same +/-20 % box as OAT, every parameter varying at once.  Morris
costs ``r (D + 1)`` runs for ``r`` trajectories over ``D`` parameters; its parameters are
significant when ``mu_star`` reaches :data:`MORRIS_RELATIVE_THRESHOLD` (10 %) of the
scenario's largest.  Sobol costs ``N (2D + 2)`` runs (``N (D + 2)`` without second-order
indices), i.e. 5632 runs for N = 64 over the 43 parameters: that is what ``--scheduler``
(a Dask cluster) is for; its parameters are significant when ``ST >= 0.05``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from vadlab.workflows.sensitivity.coefficients import is_significant
from vadlab.workflows.sensitivity.design import box_bounds
from vadlab.workflows.sensitivity.evaluation import FactorMatrix, evaluate_factor_sets
from vadlab.workflows.sensitivity.options import SensitivityOptions
from vadlab.workflows.sensitivity.result import SensitivityResult
from vadlab.workflows.sensitivity.salib import morris_indices, sobol_indices

#: Leading columns of ``morris.csv``.
MORRIS_COLUMNS = ("scenario", "parameter", "mu", "mu_star", "sigma", "mu_star_conf",
                  "mu_star_rel", "s_equiv", "significant")


#: Leading columns of ``sobol.csv``.
SOBOL_COLUMNS = ("scenario", "parameter", "S1", "S1_conf", "ST", "ST_conf", "significant")


#: Morris: significant when mu_star reaches this fraction of the scenario's largest mu_star.
MORRIS_RELATIVE_THRESHOLD = 0.1


#: Sobol total-order index from which a parameter is listed in ``patient_parameters.toml``.
SOBOL_ST_THRESHOLD = 0.05


class _ModelObjective:
    """``X`` (factors) -> SAE per scenario, plus the nominal SAE, through
    :func:`~vadlab.workflows.sensitivity.evaluation.evaluate_factor_sets`; keeps the
    evaluation and the table of runs of its (one) call."""

    def __init__(self, options, workers, scheduler, progress):
        self.options, self.workers, self.scheduler = options, workers, scheduler
        self.progress = progress
        self.nominal = None
        self.runs = None
        self.evaluation = None

    def __call__(self, X: np.ndarray) -> np.ndarray:
        names = self.options.parameters
        # row 0 is the nominal set (every factor 1.0); rows, not dicts, for large designs
        sets = FactorMatrix(tuple(names), np.vstack([np.ones((1, len(names))),
                                                     np.asarray(X, dtype=float)]))
        self.evaluation = evaluate_factor_sets(self.options.study_config(), sets,
                                               self.options.scenarios, self.workers,
                                               self.scheduler, progress=self.progress)
        sae, status = self.evaluation.sae, self.evaluation.status
        self.nominal = sae[0]
        runs = pd.DataFrame(X, columns=[f"factor_{n}" for n in names])
        for j, s in enumerate(self.options.scenarios):
            runs[f"sae_{s}"] = sae[1:, j]
            runs[f"status_{s}"] = status[1:, j].astype(str)
        self.runs = runs
        return sae[1:]


def _add_rank(df: pd.DataFrame, value: str) -> pd.DataFrame:
    df["rank"] = (df.groupby("scenario")[value]
                  .rank(ascending=False, method="min", na_option="bottom").astype(int))
    return df


def run_morris(options: SensitivityOptions, workers: int | None = None,
               scheduler: str | None = None, progress: bool = True,
               ) -> SensitivityResult:
    """Morris screening of SAE under PID over the +/-perturbation box, per scenario.

    Besides SALib's ``mu``, ``mu_star``, ``sigma`` and ``mu_star_conf`` (SAE in mmHg per
    unit of the normalised range, SALib's convention), the table has
    ``s_equiv = mu_star / (perturbation * F0)``: SALib divides each output change by the
    step ``delta`` of the unit cube, i.e. by a relative parameter change of
    ``2 * perturbation * delta``, so ``mu_star / (2 * perturbation * F0)`` is the mean
    absolute eq. (10) coefficient and twice it is comparable with the OAT ``s_sum``.

    ``significant`` is *relative*: ``mu_star_rel = mu_star / max(mu_star) >=``
    :data:`MORRIS_RELATIVE_THRESHOLD` (0.1) within the scenario.  The 0.45 rule on
    ``s_equiv`` is not used: ``F0`` is the SAE at the nominal point, which the
    protocol's set-point rule makes a near-optimum (the set point is the LVEDP measured
    at the takeover), so across the +/-20 % box SAE is typically tens of times ``F0``
    and almost every parameter passes 0.45.

    Parameters
    ----------
    options : SensitivityOptions
        ``method="morris"``; ``samples`` = trajectories, ``num_levels``.
    workers, scheduler : optional
        Local processes or a Dask scheduler.
    progress : bool
        Print progress on stderr.

    Returns
    -------
    SensitivityResult
        ``table``: ``morris.csv``, :data:`MORRIS_COLUMNS`, then ``rank``, ``sae_nominal``,
        ``trajectories_used``; ``runs``: every sample, the factors and the SAE / status
        of each scenario.
    """
    objective = _ModelObjective(options, workers, scheduler, progress)
    df = morris_indices(options.parameters, objective, box_bounds(options), options.samples,
                        options.num_levels, options.seed, outputs=options.scenarios)
    f0 = dict(zip(options.scenarios, objective.nominal))
    df["sae_nominal"] = df["scenario"].map(f0)
    with np.errstate(divide="ignore", invalid="ignore"):
        df["s_equiv"] = df["mu_star"] / (options.perturbation * df["sae_nominal"])
    top = df.groupby("scenario")["mu_star"].transform("max")
    with np.errstate(divide="ignore", invalid="ignore"):
        df["mu_star_rel"] = df["mu_star"] / top
    df["significant"] = is_significant(df["mu_star_rel"].to_numpy(), MORRIS_RELATIVE_THRESHOLD)
    df = _add_rank(df, "mu_star")
    cols = list(MORRIS_COLUMNS) + ["rank", "sae_nominal", "trajectories_used"]
    return SensitivityResult(options, df[cols], objective.runs, objective.evaluation)


def run_sobol(options: SensitivityOptions, workers: int | None = None,
              scheduler: str | None = None, progress: bool = True,
              ) -> SensitivityResult:
    """Sobol indices of SAE under PID over the +/-perturbation box, per scenario.

    Cost: ``N (2D + 2)`` runs per scenario with second-order indices (``N (D + 2)``
    without), N = ``options.samples``; e.g. N = 64 over the 43 parameters is 5632
    parameter sets (x 6 scenarios): run it on a Dask cluster (``scheduler``).
    ``significant`` marks total-order indices ``ST >= SOBOL_ST_THRESHOLD`` (0.05).

    Parameters
    ----------
    options : SensitivityOptions
        ``method="sobol"``; ``samples`` = N (a power of 2), ``second_order``.
    workers, scheduler : optional
        Local processes or a Dask scheduler.
    progress : bool
        Print progress on stderr.

    Returns
    -------
    SensitivityResult
        ``table``: ``sobol.csv``, :data:`SOBOL_COLUMNS`, then ``rank`` (by ST),
        ``sae_nominal``, ``failed_runs``, ``base_samples_used`` (the complete blocks of
        the design the indices rest on; :func:`sobol_indices`); ``second_order``: second-order indices
        (``sobol_s2.csv``); ``runs``: every sample, the factors and the SAE / status of
        each scenario.
    """
    objective = _ModelObjective(options, workers, scheduler, progress)
    df, second = sobol_indices(options.parameters, objective, box_bounds(options),
                               options.samples, options.second_order, options.seed,
                               outputs=options.scenarios)
    df["sae_nominal"] = df["scenario"].map(dict(zip(options.scenarios, objective.nominal)))
    df["significant"] = is_significant(df["ST"].to_numpy(), SOBOL_ST_THRESHOLD)
    df = _add_rank(df, "ST")
    cols = list(SOBOL_COLUMNS) + ["rank", "sae_nominal", "failed_runs", "base_samples_used"]
    return SensitivityResult(options, df[cols], objective.runs, objective.evaluation,
                             second_order=second)


__all__ = [
    "MORRIS_COLUMNS", "MORRIS_RELATIVE_THRESHOLD", "SOBOL_COLUMNS", "SOBOL_ST_THRESHOLD",
    "run_morris", "run_sobol",
]

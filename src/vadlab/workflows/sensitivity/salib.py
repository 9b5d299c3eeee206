"""Morris and Sobol indices of any vectorised objective, through SALib.

:func:`morris_indices` (elementary effects) and :func:`sobol_indices` (Saltelli sampling,
first- and total-order indices with bootstrap confidence intervals) take any
``evaluate(X) -> Y`` and turn SALib's errors into :class:`~vadlab.errors.InputError`; they
are tested on analytic functions (linear, Ishigami).  The model's objective is in
:mod:`vadlab.workflows.sensitivity.global_methods`.
"""

from __future__ import annotations

import warnings
from typing import Callable, Sequence

import numpy as np
import pandas as pd
from SALib.analyze import morris as morris_analyze
from SALib.analyze import sobol as sobol_analyze
from SALib.sample import morris as morris_sample
from SALib.sample import sobol as sobol_sample

from vadlab.errors import InputError
from vadlab.workflows.sensitivity.options import check_samples


def _problem(names: Sequence[str], bounds) -> dict:
    names = list(names)
    bounds = [list(map(float, b)) for b in bounds]
    if len(bounds) != len(names):
        raise InputError(f"bounds: {len(bounds)} bounds for {len(names)} parameters")
    return {"num_vars": len(names), "names": names, "bounds": bounds}


def _salib(call, what: str, strict: bool = False):
    """Run a SALib call, turning its exceptions (and, if ``strict``, warnings) into InputError."""
    with warnings.catch_warnings():
        if strict:
            warnings.simplefilter("error", UserWarning)
        else:
            warnings.simplefilter("ignore", RuntimeWarning)
        try:
            return call()
        except (ValueError, RuntimeError, TypeError, ZeroDivisionError, UserWarning) as exc:
            raise InputError(f"{what}: SALib refused the request "
                             f"({' '.join(str(exc).split())})") from None


def _outputs(Y: np.ndarray, outputs) -> tuple[np.ndarray, list[str]]:
    Y = np.asarray(Y, dtype=float)
    if Y.ndim == 1:
        Y = Y[:, None]
    labels = list(outputs) if outputs is not None else [str(i) for i in range(Y.shape[1])]
    if len(labels) != Y.shape[1]:
        raise InputError(f"outputs: {len(labels)} labels for {Y.shape[1]} output columns")
    return Y, labels


def morris_indices(names: Sequence[str], evaluate: Callable[[np.ndarray], np.ndarray],
                   bounds, trajectories: int = 10, num_levels: int = 4, seed: int = 1,
                   outputs: Sequence[str] | None = None,
                   num_resamples: int = 100) -> pd.DataFrame:
    """Morris elementary-effects screening of any vectorised objective (SALib).

    Parameters
    ----------
    names : sequence of str
        Input names.
    evaluate : callable
        ``evaluate(X)`` with ``X`` of shape (n, D) -> ``Y`` of shape (n,) or (n, k).
    bounds : sequence of (low, high)
        Range of each input.
    trajectories : int
        Number of trajectories r (runs: r (D + 1)).
    num_levels : int
        Grid levels p (even).
    seed : int
        Seed of the sample and of the bootstrap.
    outputs : sequence of str, optional
        Labels of the output columns (the ``scenario`` column).
    num_resamples : int
        Bootstrap resamples for ``mu_star_conf``.

    Returns
    -------
    DataFrame
        ``scenario`` (output label), ``parameter``, ``mu``, ``mu_star``, ``sigma``,
        ``mu_star_conf`` (95 %), ``trajectories_used``.  Trajectories with a failed
        (NaN) output are left out of that output's analysis.
    """
    problem = _problem(names, bounds)
    d = problem["num_vars"]
    X = _salib(lambda: morris_sample.sample(problem, int(trajectories), num_levels=num_levels,
                                            seed=seed), "morris", strict=True)
    Y, labels = _outputs(evaluate(X), outputs)
    frames = []
    for j, label in enumerate(labels):
        y = Y[:, j].reshape(-1, d + 1)
        ok = np.all(np.isfinite(y), axis=1)
        xs = X.reshape(-1, d + 1, d)[ok].reshape(-1, d)
        if ok.sum() < 1:
            res = {k: np.full(d, np.nan) for k in ("mu", "mu_star", "sigma", "mu_star_conf")}
        else:
            res = _salib(lambda: morris_analyze.analyze(
                problem, xs, y[ok].ravel(), num_resamples=num_resamples, conf_level=0.95,
                num_levels=num_levels, seed=seed), "morris")
        frames.append(pd.DataFrame({
            "scenario": label, "parameter": list(names),
            "mu": np.asarray(res["mu"], float), "mu_star": np.asarray(res["mu_star"], float),
            "sigma": np.asarray(res["sigma"], float),
            "mu_star_conf": np.asarray(res["mu_star_conf"], float),
            "trajectories_used": int(ok.sum())}))
    return pd.concat(frames, ignore_index=True)


def sobol_indices(names: Sequence[str], evaluate: Callable[[np.ndarray], np.ndarray],
                  bounds, samples: int = 64, second_order: bool = True, seed: int = 1,
                  outputs: Sequence[str] | None = None, num_resamples: int = 100,
                  ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Sobol first- and total-order indices of any vectorised objective (SALib).

    Parameters
    ----------
    names : sequence of str
        Input names.
    evaluate : callable
        ``evaluate(X)`` with ``X`` of shape (n, D) -> ``Y`` of shape (n,) or (n, k).
    bounds : sequence of (low, high)
        Range of each input (uniform).
    samples : int
        Base sample count N, a power of 2 (runs: N (2D + 2), or N (D + 2) without
        second order).
    second_order : bool
        Also compute second-order indices.
    seed : int
        Seed of the scrambled Sobol' sequence and the bootstrap.
    outputs : sequence of str, optional
        Labels of the output columns.
    num_resamples : int
        Bootstrap resamples of the confidence intervals.

    Returns
    -------
    first_total : DataFrame
        ``scenario``, ``parameter``, ``S1``, ``S1_conf``, ``ST``, ``ST_conf`` (95 %),
        ``failed_runs``, ``base_samples_used``.  A failed (NaN) run takes its base
        sample's whole block of the design (2D + 2, or D + 2, runs) out of that output's
        analysis, as a failed trajectory does for Morris: Saltelli's estimators average
        over base samples, so the indices rest on the ``base_samples_used`` complete
        blocks (NaN only if fewer than two are left).
    second : DataFrame
        ``scenario``, ``parameter_i``, ``parameter_j``, ``S2``, ``S2_conf`` (empty
        without ``second_order``).
    """
    check_samples("sobol", samples)
    problem = _problem(names, bounds)
    X = _salib(lambda: sobol_sample.sample(problem, int(samples),
                                           calc_second_order=second_order, seed=seed), "sobol",
               strict=True)
    Y, labels = _outputs(evaluate(X), outputs)
    frames, pairs = [], []
    names = list(names)
    block = 2 * len(names) + 2 if second_order else len(names) + 2
    for j, label in enumerate(labels):
        y = Y[:, j]
        failed = int((~np.isfinite(y)).sum())
        blocks = y.reshape(-1, block)
        ok = np.all(np.isfinite(blocks), axis=1)
        if ok.sum() < 2:
            nan = np.full(len(names), np.nan)
            res = {"S1": nan, "S1_conf": nan, "ST": nan, "ST_conf": nan}
        else:
            kept = blocks[ok].ravel()
            res = _salib(lambda: sobol_analyze.analyze(
                problem, kept, calc_second_order=second_order, num_resamples=num_resamples,
                conf_level=0.95, seed=seed), "sobol")
        frames.append(pd.DataFrame({
            "scenario": label, "parameter": names,
            **{k: np.asarray(res[k], float) for k in ("S1", "S1_conf", "ST", "ST_conf")},
            "failed_runs": failed, "base_samples_used": int(ok.sum())}))
        if second_order and ok.sum() >= 2:
            for a in range(len(names)):
                for b in range(a + 1, len(names)):
                    pairs.append({"scenario": label, "parameter_i": names[a],
                                  "parameter_j": names[b], "S2": float(res["S2"][a, b]),
                                  "S2_conf": float(res["S2_conf"][a, b])})
    second = pd.DataFrame(pairs, columns=["scenario", "parameter_i", "parameter_j", "S2",
                                          "S2_conf"])
    return pd.concat(frames, ignore_index=True), second


__all__ = ["morris_indices", "sobol_indices"]

"""Capture the small reference runs that pin vadlab's numbers (``tests/golden/*.csv``).

Each entry of :data:`RUNS` is one command-line run at a small configuration; its numeric
outputs (every column that is a result of the simulation, not a wall time, a host or a
date) are written with 17 significant digits, so a rerun on changed code that prints the
same CSV gave the same bits.  ``tests/integration/test_golden.py`` reruns them and compares.

The files were captured on the commit before the blocks redesign (issue 19) and are kept as
the reference every later change must reproduce unless it says why not.  They were captured
when ``lvad`` (now ``table-v-fit``) was the default patient; since the default became
``clinical`` (issue 20) each command names that patient (``--preset lvad``; ``faults``:
``--model lim2010``, whose nominal patient it is), so the captured numbers still apply::

    python tests/golden/capture.py            # rewrites tests/golden/*.csv
"""

from __future__ import annotations

import hashlib
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent

#: name -> (command-line arguments after ``vadlab``, {output file: key columns})
RUNS = {
    "study": (["study", "--preset", "lvad", "--patients", "2", "--workers", "1"],
              {"results.parquet": None, "wilcoxon.csv": None}),
    "compare": (["compare", "--preset", "lvad", "--patients", "2", "--workers", "1"],
                {"results.parquet": None, "leaderboard.csv": None}),
    # table4.csv is written to 6 significant digits (the finest detect-eval writes)
    "detect_eval": (["detect-eval", "--preset", "lvad", "--patients", "2", "--noise", "0,4",
                     "--workers", "1"],
                    {"table4.csv": None}),
    "oat": (["sensitivity", "--preset", "lvad", "--method", "oat", "--scenarios",
             "rpa-increase,rest-exercise", "--parameters", "Eeslvf,Eesrvf,Rao,Vtotal", "--workers", "1"],
            {"runs.csv": None, "sensitivity.csv": None}),
    "faults": (["faults", "--model", "lim2010", "--patients", "1", "--scenarios",
                "rpa-increase,postural", "--kinds", "drift,dropout,stuck", "--workers", "1"],
               {"fault_results.parquet": None, "fault_table.csv": None}),
    # waveforms are too long to keep: their normalised text is kept as a SHA-256 digest
    "simulate_open": (["simulate", "--preset", "paper", "--scenario", "postural",
                       "--duration", "120", "--onset", "60"],
                      {"waveforms.parquet": "sha256", "beats.csv": None}),
    "simulate_closed": (["simulate", "--preset", "lvad", "--scenario", "rpa-increase",
                         "--controller", "mfac,pid", "--noise-variance", "4", "--seed", "3"],
                        {"waveforms.parquet": "sha256", "detections.csv": "sha256",
                         "metrics.csv": None}),
}

#: Columns that are not results of the simulation (timing, provenance).
NOT_RESULTS = ("wall_s", "wall", "host", "date", "time_s_wall", "elapsed", "git", "commit",
               "started", "finished", "duration_wall")


def _keep(col: str) -> bool:
    return not any(col == n or col.startswith(n + "_") or col.endswith("_" + n)
                   for n in NOT_RESULTS)


def _read(path: Path) -> pd.DataFrame:
    return pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)


def normalised(df: pd.DataFrame, keys=None) -> pd.DataFrame:
    """The result columns of ``df`` in a fixed column order (rows as written, or sorted by
    ``keys``), every value as text (floats as their shortest exact repr)."""
    df = df[[c for c in df.columns if _keep(c)]].copy()
    if keys:
        df = df.sort_values(list(keys), kind="mergesort").reset_index(drop=True)
    out = {}
    for c in sorted(df.columns):
        s = df[c]
        if pd.api.types.is_float_dtype(s):
            out[c] = [("nan" if not np.isfinite(v) and v != v else repr(float(v)))
                      for v in s.to_numpy()]
        else:
            out[c] = [str(v) for v in s.to_numpy()]
    return pd.DataFrame(out)


def digest(table: pd.DataFrame) -> pd.DataFrame:
    """A one-row table: the SHA-256 of ``table``'s CSV text and its shape."""
    text = table.to_csv(index=False).encode()
    return pd.DataFrame({"sha256": [hashlib.sha256(text).hexdigest()],
                         "rows": [table.shape[0]], "columns": [table.shape[1]]})


def run(name: str, folder: Path, captured: bool = False) -> dict[str, pd.DataFrame]:
    """Run entry ``name`` into ``folder``; its normalised outputs (or their digests) by file
    name.  With ``captured``, a table is cut to the columns of its captured file (a later
    version may add columns; the ones captured must not change) before it is digested."""
    from vadlab.cli import main

    args, files = RUNS[name]
    code = main([*args, "--out", str(folder)])
    if code not in (0, None):
        raise SystemExit(f"{name}: vadlab {' '.join(args)} exited {code}")
    out = {}
    for f, how in files.items():
        table = normalised(_read(folder / f), None)
        if captured and how == "sha256" and columns_path(name, f).is_file():
            keep = columns_path(name, f).read_text().split()
            missing = sorted(set(keep) - set(table.columns))
            if missing:
                raise AssertionError(f"{name}/{f}: captured columns gone: {missing}")
            table = table[keep]
        out[f] = digest(table) if how == "sha256" else table
    return out


def golden_path(name: str, file: str) -> Path:
    return HERE / f"{name}__{Path(file).stem}.csv"


def columns_path(name: str, file: str) -> Path:
    """The columns a digested table was captured with, one per line."""
    return HERE / f"{name}__{Path(file).stem}.columns"


def main(names=None) -> None:
    for name in names or RUNS:
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp) / name
            for file, table in run(name, folder).items():
                table.to_csv(golden_path(name, file), index=False)
                if RUNS[name][1][file] == "sha256":
                    cols = normalised(_read(folder / file)).columns
                    columns_path(name, file).write_text("\n".join(cols) + "\n")
                print(f"{golden_path(name, file).name}: {table.shape[0]} rows x "
                      f"{table.shape[1]} columns")


if __name__ == "__main__":
    main(sys.argv[1:])

"""Where a study's wall time goes: fixed cost (process start, imports, kernels, pool,
collection, figures, report) against the runs themselves.

    python benchmarks/fixed_cost.py                  # default 20-patient study, 2 workers
    python benchmarks/fixed_cost.py --patients 100   # paper size
    python benchmarks/fixed_cost.py --cold           # with an empty numba cache

Runs ``vadlab study`` once as a user would (headline wall time), then the same study through a
driver that times each phase in one process.  "Runs" is the sum of the chunks' own wall times
divided by the workers (what a perfectly balanced pool would need); the fixed cost is the rest.
Warm: the numba cache is filled first.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DRIVER = r"""
import json, sys, time
t0 = time.perf_counter()
import vadlab.cli.main  # everything the command imports
t_import = time.perf_counter()
from vadlab.experiments import execution
from vadlab.experiments.trial import warm_kernels
from vadlab.report.study_report import write_study_report
from vadlab.workflows.study import study as study_mod
from vadlab.workflows.study.config import StudyConfig
marks, chunk_wall = {}, []
run_jobs = study_mod.run_jobs
def timed_run_jobs(*a, **k):
    marks["pool"] = time.perf_counter()
    for i, res in run_jobs(*a, **k):
        marks.setdefault("first", time.perf_counter())
        chunk_wall.append(res["wall_s"])
        yield i, res
    marks["last"] = time.perf_counter()
study_mod.run_jobs = timed_run_jobs
out, patients, workers = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
config = StudyConfig(patients=patients)
warm_t0 = time.perf_counter()
warm_kernels(params=config.nominal_patient(), preload=config.preload)   # the study's blocks
t_warm = time.perf_counter()
run = study_mod.run_study(config, out, workers=workers, progress_stream=open("/dev/null", "w"))
t_collected = time.perf_counter()
write_study_report(run)
t_end = time.perf_counter()
print(json.dumps({
    "import_s": t_import - t0, "kernels_s": t_warm - warm_t0,
    "pool_to_first_result_s": marks["first"] - marks["pool"],
    "first_to_last_result_s": marks["last"] - marks["first"],
    "collect_s": t_collected - marks["last"], "report_s": t_end - t_collected,
    "total_s": t_end - t0, "chunk_wall_sum_s": sum(chunk_wall), "chunks": len(chunk_wall)}))
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patients", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cold", action="store_true", help="empty numba cache first")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    env = dict(os.environ)
    tmp = Path(tempfile.mkdtemp(prefix="vadlab-fixed-"))
    if args.cold:
        env["NUMBA_CACHE_DIR"] = str(tmp / "numba-cache")
    vadlab = [sys.executable, "-m", "vadlab"]
    try:
        if not args.cold:   # warm the cache (and the page cache) with a tiny study
            subprocess.run(vadlab + ["study", "--patients", "1", "--scenarios", "postural",
                                     "--out", str(tmp / "warm")], env=env, check=True,
                           capture_output=True)
        t0 = time.perf_counter()
        subprocess.run(vadlab + ["study", "--patients", str(args.patients), "--workers",
                                 str(args.workers), "--out", str(tmp / "cli")], env=env,
                       check=True, capture_output=True)
        cli_wall = time.perf_counter() - t0
        # largest resident set of any process of that command (workers included)
        peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
        out = subprocess.run([sys.executable, "-c", DRIVER, str(tmp / "driver"),
                              str(args.patients), str(args.workers)], env=env, check=True,
                             capture_output=True, text=True)
        phases = json.loads(out.stdout.strip().splitlines()[-1])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    runs = phases["chunk_wall_sum_s"] / args.workers
    report = {"patients": args.patients, "workers": args.workers, "cold": args.cold,
              "cli_wall_s": round(cli_wall, 2),
              "runs_s_balanced": round(runs, 2),
              "fixed_cost_s": round(cli_wall - runs, 2),
              "peak_rss_mb_largest_process": round(peak_mb, 1),
              "phases": {k: round(v, 3) for k, v in phases.items()},
              "load_average": os.getloadavg()}
    print(f"vadlab study --patients {args.patients} --workers {args.workers}: "
          f"{cli_wall:.1f} s wall ({'cold' if args.cold else 'warm'}); runs {runs:.1f} s on "
          f"{args.workers} workers; fixed cost {cli_wall - runs:.1f} s "
          f"(load average {report['load_average'][0]:.1f}); largest process "
          f"{peak_mb:.0f} MB resident at peak")
    p = phases
    print(f"  driver: import {p['import_s']:.2f} s, kernels {p['kernels_s']:.2f} s, "
          f"pool to first result {p['pool_to_first_result_s']:.2f} s, then runs "
          f"{p['first_to_last_result_s']:.2f} s, collect {p['collect_s']:.2f} s, "
          f"figures and report {p['report_s']:.2f} s; total {p['total_s']:.2f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

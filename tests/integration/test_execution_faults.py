"""Faults of the execution layer (issue #12 items 6 and 9): a killed pool worker, a killed
main process, a Dask cluster that loses every worker."""

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import psutil
import pytest

from vadlab.experiments.execution import ExecutionError, map_jobs, run_jobs


def _kill_once(job):
    """Kills its own worker the first time it runs (a marker file remembers), then succeeds."""
    marker, value = job
    if value == 3 and not os.path.exists(marker):
        Path(marker).write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.05)
    return value * value


def _always_kill(job):
    os.kill(os.getpid(), signal.SIGKILL)


def test_a_killed_worker_is_replaced_and_its_job_retried(tmp_path, capsys):
    marker = str(tmp_path / "killed")
    jobs = [(marker, v) for v in range(8)]
    results = dict(map_jobs(_kill_once, jobs, workers=2))
    assert results == {i: (marker, v)[1] ** 2 for i, (marker, v) in enumerate(jobs)}
    assert os.path.exists(marker)                      # the worker really was killed
    assert "a worker process died; retrying" in capsys.readouterr().err


def test_a_job_that_always_kills_its_worker_ends_in_one_error():
    with pytest.raises(ExecutionError, match=r"worker processes died 3 times"):
        list(map_jobs(_always_kill, [1, 2, 3], workers=2, max_pool_restarts=2))


_ORPHAN_SCRIPT = textwrap.dedent("""
    import os, sys, time
    from vadlab.experiments.execution import map_jobs

    def slow(job):
        # one write(2) of less than PIPE_BUF bytes: the two workers' lines cannot interleave
        # (print may write the text and the newline separately: "workerworker")
        os.write(1, b"worker\\n")
        time.sleep(120)
        return job

    if __name__ == "__main__":
        for _ in map_jobs(slow, list(range(4)), workers=2):
            pass
""")


def test_workers_exit_when_the_main_process_is_killed(tmp_path):
    script = tmp_path / "main.py"
    script.write_text(_ORPHAN_SCRIPT)
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    main = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    workers = []
    try:
        for _ in range(2):                              # both workers are running a job
            assert main.stdout.readline().strip() == "worker"
        workers = psutil.Process(main.pid).children()
        assert len(workers) >= 2
        main.send_signal(signal.SIGKILL)
        main.wait(timeout=10)
        gone, alive = psutil.wait_procs(workers, timeout=10)
        assert not alive, f"orphaned workers: {[p.pid for p in alive]}"
    finally:
        main.kill()
        # only what this test started (a session's Dask cluster runs beside it)
        for p in workers + psutil.Process().children(recursive=True):
            if p.pid not in before:
                try:
                    p.kill()
                except psutil.NoSuchProcess:
                    pass


def test_a_cluster_without_workers_ends_in_one_error_not_a_hang(dask_processes):
    """One scheduler, one worker; the worker is killed while the jobs run."""
    from distributed import Client
    address = dask_processes.scheduler()
    worker = dask_processes.worker(address, nanny=False)
    with Client(address, timeout=30) as client:
        client.wait_for_workers(1, timeout=90)

    def slow(job):
        time.sleep(60)
        return job

    killer = threading.Timer(5.0, worker.kill)      # every worker dies mid-run
    killer.start()
    # the error names the jobs still undone: the run ended before any 60 s job finished
    with pytest.raises(ExecutionError, match=r"no worker for 3 s; 3 of 3 jobs not done"):
        for _ in run_jobs(slow, [1, 2, 3], scheduler=address, worker_timeout_s=3.0):
            pass
    killer.join()

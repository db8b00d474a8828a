"""Evaluation cells as Ray tasks: ``evaluate.py --ray [ADDRESS]`` (Ray is imported here only, when asked for).

Every job of the run (one batch of cells of one policy member, [`harness.jobs.Job`][]) becomes
one Ray task running [`harness.jobs.run_job`][], the function the serial path runs; the
driver writes each finished cell's file as its task returns ([`harness.cells`][]) and rewrites
``results.json`` and the leaderboards from them, so the files are those of a serial run and a run
stopped at any point continues with ``--resume`` (serially, on Ray or by shards).  A task whose worker
dies is retried up to [`MAX_RETRIES`][] times (Ray's ``max_retries``); a cell is stored once, when its
task's result arrives, so a retried task neither loses nor duplicates a record.

``ADDRESS`` is ``local`` (a Ray started for the run and stopped after it, no dashboard), ``auto`` (the
cluster this machine is part of) or ``ray://HOST:PORT``; if Ray is already initialized in this process
(a test, a notebook) that instance is used.  Every node must have this project installed (as for the
driver) and, with Ray >= 2.59, the cluster's authentication token (``RAY_AUTH_TOKEN_PATH``).  A
``HOST:PORT`` or ``ray://HOST:PORT`` address is first tried with a plain TCP connection of at most
[`common.ray_session.CONNECT_TIMEOUT_S`][] seconds, so an address where nothing listens fails at once with one line
(Ray itself retries such an address for minutes).
"""

from __future__ import annotations

import os
from typing import Any

from common.ray_session import ray_session
from harness.jobs import Job, run_job

#: Retries of a task whose worker process died (a node lost, a kill, an out-of-memory kill).
MAX_RETRIES = 3

#: Test hook: when this environment variable names a file that does not exist, the first task to see it
#: creates the file and kills its own worker process (the retry then runs normally).
KILL_ONCE_ENV = "LF_EVALUATE_KILL_ONCE"


def _task(job: Job) -> list[tuple[dict[str, Any], list[Any]]]:
    marker = os.environ.get(KILL_ONCE_ENV)
    if marker and not os.path.exists(marker):
        with open(marker, "w"):
            pass
        os._exit(1)  # the worker dies mid-run, as a killed process would
    return run_job(job)


def run_on_ray(runner: Any, address: str) -> None:
    """Run every job of ``runner`` (an [`harness.runner.Runner`][]) as Ray tasks; then its figures."""
    with ray_session(address) as ray:
        _run(ray, runner)


def _run(ray: Any, runner: Any) -> None:
    """Submit every job, store each cell as its task returns, rewrite the results after each; then the figures."""
    remote = ray.remote(max_retries=MAX_RETRIES)(_task)
    pending: dict[Any, Any] = {}
    plan = [(suite, policy) for suite in runner.config.suites for policy in runner.config.policies]
    for suite, policy in plan:
        for job in runner.jobs(suite, policy):
            pending[remote.remote(job)] = job
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            job = pending.pop(ref)
            try:
                results = ray.get(ref)
            except ray.exceptions.RayError as err:
                raise ValueError(f"the Ray task of {job.member} on {job.suite.name} failed ({type(err).__name__}, "
                                 f"after up to {MAX_RETRIES} retries); the cells finished so far are written: "
                                 f"--resume continues") from None
            for key, records in results:
                runner.store(key, records)
            runner.write()
    for suite, policy in plan:
        runner.figures(suite, policy)

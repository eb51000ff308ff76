"""Under pytest-xdist (`make test`: `-n auto`), each worker is pinned to one core of those the
run may use, so that the scripts the tests start size their torch threads to that core
(`--update-threads` defaults to the affinity's size): two processes that each use every core
slow each other down far more than twice."""

import os


def pytest_configure(config):
    worker = os.environ.get("PYTEST_XDIST_WORKER")  # gw0, gw1, ...; unset without xdist
    if worker and hasattr(os, "sched_setaffinity"):
        cores = sorted(os.sched_getaffinity(0))
        count = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", len(cores)))
        if count <= len(cores):  # more workers than cores: leave the affinity to the scheduler
            os.sched_setaffinity(0, {cores[int(worker[2:]) % len(cores)]})

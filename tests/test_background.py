"""The short-lived worker threads that overlap grammar masks with the forward pass."""

from __future__ import annotations

import threading
import time

import pytest

from minions.generation.decoding.background import Job


def test_a_job_returns_its_value_and_its_thread_ends() -> None:
    before = threading.active_count()
    job = Job(lambda: sum(range(1000)))
    assert job.result() == 499500
    assert job.result() == 499500  # asking twice is fine
    assert threading.active_count() == before  # nothing outlives the work (fork stays safe)


def test_a_job_raises_what_its_function_raised() -> None:
    def boom() -> int:
        raise KeyError("no mask")

    job = Job(boom)
    with pytest.raises(KeyError, match="no mask"):
        job.result()


def test_a_job_runs_beside_the_caller() -> None:
    started = threading.Event()
    release = threading.Event()

    def wait() -> str:
        started.set()
        release.wait(5)
        return "done"

    job = Job(wait)
    assert started.wait(5)  # it began before result() was asked for
    time.sleep(0.01)
    release.set()
    assert job.result() == "done"

"""The execution layer (physics_bridge.parallel) in this process and on local processes, with
real engines in the jobs. Ray: tests/test_parallel_ray.py and tests/test_parallel_cluster.py."""

from __future__ import annotations

import logging
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from physics_bridge.errors import InvalidArgument, PhysicsBridgeError
from physics_bridge.parallel import Executor, SweepFailed, run_jobs, seed_ranges

from .sweep_jobs import die_always, die_once, empty, settle

ROOT = Path(__file__).resolve().parents[1]
JOBS = [{"robot": "panda", "backend": b, "seed": s} for b in ("mujoco", "pybullet")
        for s in range(3)]
BAD = {"robot": "/nowhere/robot.urdf", "backend": "mujoco", "seed": 9}


@pytest.fixture(scope="module")
def serial_results():
    return run_jobs(settle, JOBS).results


def test_processes_give_the_serial_results_in_job_order(serial_results):
    sweep = run_jobs(settle, JOBS, Executor("processes", workers=2))
    assert sweep.results == serial_results  # bitwise: the same floats, in the same order
    assert [r["seed"] for r in sweep.results] == [j["seed"] for j in JOBS]
    assert len({r.pid for r in sweep.records}) == 2  # both workers took jobs
    assert all(r.code == str(ROOT) for r in sweep.records)  # they ran this checkout's code
    # the seed is the job's: different seeds, different starts, different end states
    assert len({tuple(r["q"]) for r in serial_results}) == len(JOBS)


@pytest.mark.parametrize("kind", ["serial", "processes"])
def test_a_failing_job_is_reported_with_its_job_and_the_others_finish(kind, serial_results):
    jobs = JOBS[:2] + [BAD] + JOBS[2:]
    with pytest.raises(SweepFailed) as info:
        run_jobs(settle, jobs, Executor(kind, workers=2))
    err = info.value
    assert isinstance(err, PhysicsBridgeError)  # exit 2 on the command line, no traceback
    assert len(err.failures) == 1 and err.failures[0].index == 2 and err.failures[0].bad_input
    text = str(err)
    assert text.startswith("1 of 7 jobs failed")
    # the job's description and the loader's own message, as a serial run prints it
    assert "robot=/nowhere/robot.urdf, backend=mujoco, seed=9" in text
    assert "/nowhere/robot.urdf: file not found" in text
    assert err.results[:2] + err.results[3:] == serial_results


@pytest.mark.parametrize("kind", ["serial", "processes"])
def test_fail_fast_stops_at_the_first_failure(kind):
    jobs = [BAD] + JOBS * 2
    t0 = time.perf_counter()
    with pytest.raises(SweepFailed) as info:
        run_jobs(settle, jobs, Executor(kind, workers=2, fail_fast=True))
    err = info.value
    assert err.skipped >= len(jobs) - 3  # at most the other worker's job ran beside it
    assert "--fail-fast" in str(err)
    assert sum(r is not None for r in err.results) <= 2
    assert time.perf_counter() - t0 < 60


def test_similar_failures_are_reported_once_with_their_jobs():
    jobs = [dict(BAD, seed=s) for s in range(5)]
    with pytest.raises(SweepFailed) as info:
        run_jobs(settle, jobs)
    lines = str(info.value).splitlines()
    assert lines[0] == "5 of 5 jobs failed:"
    assert len(lines) == 2 and "and 2 more: /nowhere/robot.urdf: file not found" in lines[1]


def test_a_killed_worker_is_reported_with_its_job_and_retried_once(tmp_path, caplog):
    jobs = [{"i": i, "marker": str(tmp_path / f"m{i}")} for i in range(3)]
    with caplog.at_level(logging.WARNING, logger="physics_bridge.parallel"):
        sweep = run_jobs(die_once, jobs, Executor("processes", workers=2))
    assert sweep.results == [0, 1, 2]
    assert [r.attempts for r in sweep.records] == [2, 2, 2]
    warned = [r.getMessage() for r in caplog.records]
    for job in jobs:
        assert any(f"i={job['i']}, marker={job['marker']}" in m and "worker process died" in m
                   for m in warned)


def test_a_job_that_kills_every_worker_fails_alone_and_the_sweep_ends():
    jobs = [{"i": i, "die": i == 1} for i in range(4)]
    t0 = time.perf_counter()
    with pytest.raises(SweepFailed) as info:
        run_jobs(die_always, jobs, Executor("processes", workers=2))
    err = info.value
    assert time.perf_counter() - t0 < 90  # no hang on the dead worker
    assert [f.index for f in err.failures] == [1] and err.failures[0].worker_died
    assert err.internal and "on each of 2 attempts" in str(err) and "i=1, die=True" in str(err)
    assert err.results == [0, None, 2, 3]


@pytest.mark.parametrize("kind", ["serial", "processes"])
def test_progress_ticks_once_per_job_with_its_weight(kind):
    ticks = []
    jobs = [{"i": i} for i in range(5)]
    run_jobs(empty, jobs, Executor(kind, workers=2), weights=[1, 2, 3, 4, 5], tick=ticks.append)
    assert sorted(ticks) == [1, 2, 3, 4, 5]


def test_jobs_and_results_must_be_plain_data():
    with pytest.raises(InvalidArgument, match="JSON-able"):
        run_jobs(empty, [{"i": np.zeros(3)}])
    with pytest.raises(SweepFailed, match="must be JSON-able"):
        run_jobs(lambda job: np.zeros(3), [{"i": 0}])


def test_seed_ranges_cover_every_seed_once():
    ranges = seed_ranges(100, 23, 10)
    assert ranges == [[100, 10], [110, 10], [120, 3]]
    seeds = [s for first, n in ranges for s in range(first, first + n)]
    assert seeds == list(range(100, 123))


@pytest.mark.parametrize("kwargs,match", [
    ({"kind": "threads"}, "unknown executor 'threads'; valid: serial, processes, ray"),
    ({"kind": "processes", "address": "10.0.0.1:6379"}, "needs --executor ray"),
    ({"kind": "processes", "workers": 0}, "--workers must be a whole number >= 1"),
])
def test_bad_executor_settings_are_refused(kwargs, match):
    with pytest.raises(InvalidArgument, match=match):
        Executor(**kwargs)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_address_fails_in_seconds_naming_it():
    pytest.importorskip("ray")
    address = f"127.0.0.1:{_free_port()}"  # nothing listens there
    t0 = time.perf_counter()
    with pytest.raises(PhysicsBridgeError) as info:
        run_jobs(empty, [{"i": 0}], Executor("ray", address=address))
    assert time.perf_counter() - t0 < 10
    assert f"cannot reach a Ray cluster at {address}" in str(info.value)
    assert "ray start --head" in str(info.value)


def test_without_ray_the_layer_imports_and_ray_asks_for_the_extra():
    # Ray made unimportable in a fresh interpreter, as on an install without the scale extra
    code = ("import sys; sys.modules['ray'] = None\n"
            "from physics_bridge.parallel import Executor, run_jobs\n"
            "from tests.sweep_jobs import empty\n"
            "print(run_jobs(empty, [{'i': 4}]).results)\n"
            "run_jobs(empty, [{'i': 0}], Executor('ray'))\n")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert p.stdout.strip() == "[4]"  # serial works without Ray
    assert "ExecutorError: --executor ray needs Ray, which is not installed here: " \
           'pip install "physics-bridge[scale]"' in p.stderr

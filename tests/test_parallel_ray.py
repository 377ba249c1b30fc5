"""The execution layer on a local Ray cluster (2 CPUs, one for the whole module), with real
engines in the jobs: the same results as serial, failures and dead workers reported with their
jobs. Ray's per-job overhead is measured by bench/sweep_scaling.py (no timed tests)."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import pytest

from physics_bridge.parallel import Executor, SweepFailed, run_jobs

from .sweep_jobs import die_always, die_once, settle

ray = pytest.importorskip("ray")

ROOT = Path(__file__).resolve().parents[1]
RAY = Executor("ray", workers=2)
JOBS = [{"robot": "panda", "backend": b, "seed": s} for b in ("mujoco", "pybullet")
        for s in range(3)]


@pytest.fixture(scope="module", autouse=True)
def cluster():
    from physics_bridge.ray_executor import RaySession

    if ray.is_initialized():
        pytest.skip("this process is already connected to Ray")
    with RaySession(RAY):  # started here, shut down after the module; sweeps reuse it
        yield


def test_ray_gives_the_serial_results_in_job_order_with_this_checkouts_code():
    serial = run_jobs(settle, JOBS).results
    sweep = run_jobs(settle, JOBS, RAY)
    assert sweep.results == serial  # bitwise
    assert {r.code for r in sweep.records} == {str(ROOT)}
    assert len({r.pid for r in sweep.records}) == 2  # both CPUs' workers took jobs
    assert all(len(r.node) == 56 for r in sweep.records)  # Ray's node id, hex


def test_a_failing_job_on_ray_is_reported_with_its_job_and_the_others_finish():
    bad = {"robot": "/nowhere/robot.urdf", "backend": "pybullet", "seed": 1}
    with pytest.raises(SweepFailed) as info:
        run_jobs(settle, [bad] + JOBS[:2], RAY)
    err = info.value
    assert [f.index for f in err.failures] == [0] and err.failures[0].bad_input
    assert "job (robot=/nowhere/robot.urdf, backend=pybullet, seed=1): /nowhere/robot.urdf: " \
           "file not found" in str(err)
    assert err.results[1:] == run_jobs(settle, JOBS[:2]).results


def test_a_killed_ray_worker_is_reported_with_its_job_and_retried_once(tmp_path, caplog):
    jobs = [{"i": 0, "marker": str(tmp_path / "m0")}, {"i": 1, "marker": str(tmp_path / "m1")}]
    (tmp_path / "m1").write_text("already died")  # job 1 runs normally
    with caplog.at_level(logging.WARNING, logger="physics_bridge.parallel"):
        sweep = run_jobs(die_once, jobs, RAY)
    assert sweep.results == [0, 1]
    assert [r.attempts for r in sweep.records] == [2, 1]
    assert any(f"marker={jobs[0]['marker']}" in r.getMessage() and "Ray worker died" in
               r.getMessage() for r in caplog.records)


def test_a_job_that_kills_every_ray_worker_fails_alone_and_the_sweep_ends():
    t0 = time.perf_counter()
    with pytest.raises(SweepFailed) as info:
        run_jobs(die_always, [{"i": i, "die": i == 2} for i in range(4)], RAY)
    assert time.perf_counter() - t0 < 120
    err = info.value
    assert [f.index for f in err.failures] == [2] and err.failures[0].worker_died
    assert err.results == [0, 1, None, 3]

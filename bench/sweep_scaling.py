"""Wall time of one robustness sweep under each executor, Ray's per-job overhead, and a
projection of the speed-up on N nodes.

The sweep is `physics-bridge robustness reach_pybullet --env Reach` (8 tests x 2 engines x
--episodes seeds, 10 seeds a job: 80 jobs at the default 50), run through the same functions
the command uses, under serial, processes and ray (a local cluster the sweep starts, so its
start-up counts) in one run; with --rounds > 1 the executors alternate, and each figure is the
best round. Every executor's result must equal the serial one.

Besides wall time, which a shared machine's load moves, it reports CPU figures: the CPU time
each job used on its worker, and from it an estimate of each executor's wall time on an
otherwise idle machine: the busiest worker's job CPU over the serial jobs' CPU. The estimate
leaves out the executor's start-up (workers, and for Ray the local cluster, whose start-up is
printed on its own).

Ray's per-job overhead is measured on empty jobs on a warm local cluster: the driver's wall
time per job with nothing to run, against the serial executor on the same jobs.

    python bench/sweep_scaling.py [--episodes 50] [--rounds 1] [--workers 2] [--empty 500]
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections import defaultdict

from physics_bridge.parallel import Executor, cpu_count, run_jobs
from training.robustness import TESTS, robustness_job, robustness_jobs, robustness_table

POLICY, ENV, BACKENDS, SEED = "reach_pybullet", "Reach", ("mujoco", "pybullet"), 1_000_000


def empty_job(job: dict) -> int:
    return job["i"]


def sweep(kind: str, workers: int, episodes: int) -> dict:
    """One robustness sweep; its result, wall time and per-job records."""
    from training.policy import resolve

    policy = str(resolve(POLICY))
    jobs = robustness_jobs(policy, ENV, BACKENDS, episodes, SEED, [t.name for t in TESTS])
    t0 = time.perf_counter()
    done = run_jobs(robustness_job, jobs, Executor(kind, workers=workers))
    wall = time.perf_counter() - t0
    result = robustness_table(jobs, done.results, policy, ENV, BACKENDS, episodes, SEED)
    per_worker = defaultdict(float)
    for r in done.records:
        per_worker[r.pid] += r.cpu_seconds
    return {"result": result, "wall": wall, "jobs": len(jobs), "records": done.records,
            "job_wall": sum(r.seconds for r in done.records),
            "job_cpu": sum(r.cpu_seconds for r in done.records),
            "busiest_worker_cpu": max(per_worker.values()), "workers_used": len(per_worker)}


def ray_overhead(workers: int, n: int) -> dict:
    """Driver wall time per empty job on a warm local Ray cluster, minus serial's."""
    from physics_bridge.ray_executor import RaySession

    jobs = [{"i": i} for i in range(n)]
    t0 = time.perf_counter()
    run_jobs(empty_job, jobs)
    serial = (time.perf_counter() - t0) / n
    ray_executor = Executor("ray", workers=workers)
    t0 = time.perf_counter()
    with RaySession(ray_executor):
        start = time.perf_counter() - t0
        run_jobs(empty_job, jobs[:50], ray_executor)  # every worker started and warm
        t0 = time.perf_counter()
        assert run_jobs(empty_job, jobs, ray_executor).results == list(range(n))
        per_job = (time.perf_counter() - t0) / n
    return {"start_s": start, "per_job_s": per_job - serial, "serial_per_job_s": serial}


def projection(jobs: int, job_s: float, overhead_s: float, start_s: float, cpus_per_node: int,
               nodes=(1, 2, 4, 8, 16, 32)) -> list[tuple[int, float, float]]:
    """(nodes, projected wall [s], speed-up over serial): jobs in waves of nodes x CPUs, each
    wave as long as a job, plus the overhead of every job on the driver and the start-up.
    A model from the measured figures, not a measurement."""
    serial = jobs * job_s
    out = []
    for n in nodes:
        waves = math.ceil(jobs / (n * cpus_per_node))
        wall = start_s + jobs * overhead_s + waves * job_s
        out.append((n, wall, serial / wall))
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--workers", type=int, default=cpu_count())
    parser.add_argument("--empty", type=int, default=500, help="empty jobs for the overhead")
    args = parser.parse_args(argv)

    load0 = os.getloadavg()
    best: dict = {}
    for _ in range(args.rounds):
        for kind in ("serial", "processes", "ray"):
            run = sweep(kind, args.workers, args.episodes)
            if kind not in best or run["wall"] < best[kind]["wall"]:
                best[kind] = run
    over = ray_overhead(args.workers, args.empty)
    load1 = os.getloadavg()

    serial = best["serial"]
    for kind, run in best.items():
        if run["result"] != serial["result"]:
            raise SystemExit(f"{kind} gave a different result from serial")
    print(f"robustness sweep: {POLICY} on {ENV}, {len(TESTS)} tests x {len(BACKENDS)} engines x "
          f"{args.episodes} seeds = {serial['jobs']} jobs; {args.workers} workers; "
          f"{os.cpu_count()} cores; load average {load0[0]:.1f} before, {load1[0]:.1f} after; "
          f"best of {args.rounds}; results identical across executors")
    print()
    print("| executor | wall [s] | / serial | jobs' CPU [s] | busiest worker's CPU [s] | "
          "idle-machine estimate / serial |")
    print("|---|---|---|---|---|---|")
    for kind, run in best.items():
        estimate = run["busiest_worker_cpu"] / serial["job_cpu"]
        print(f"| {kind} | {run['wall']:.1f} | {run['wall'] / serial['wall']:.2f} | "
              f"{run['job_cpu']:.1f} | {run['busiest_worker_cpu']:.1f} | {estimate:.2f} |")
    job_s = serial["job_wall"] / serial["jobs"]
    job_cpu = serial["job_cpu"] / serial["jobs"]
    print()
    print(f"typical job (serial): {job_s:.3f} s wall, {job_cpu:.3f} s CPU")
    print()
    print(f"Ray: local cluster start {over['start_s']:.1f} s; per-job overhead on empty jobs "
          f"{1e3 * over['per_job_s']:.2f} ms ({100 * over['per_job_s'] / job_s:.2f}% of a "
          f"typical job's wall, {100 * over['per_job_s'] / job_cpu:.2f}% of its CPU); serial "
          f"{1e6 * over['serial_per_job_s']:.0f} us per empty job")
    print()
    print(f"PROJECTION (a model, not a measurement): {serial['jobs']} and 800 such jobs on N "
          f"nodes of {args.workers} CPUs, from the typical job's CPU time ({job_cpu:.3f} s, as "
          f"on an idle core), the overhead above and a connection of 1 s to a running cluster")
    print()
    print(f"| nodes | {serial['jobs']} jobs: wall [s] | speed-up | 800 jobs: wall [s] | "
          "speed-up |")
    print("|---|---|---|---|---|")
    small = projection(serial["jobs"], job_cpu, over["per_job_s"], 1.0, args.workers)
    large = projection(800, job_cpu, over["per_job_s"], 1.0, args.workers)
    for (n, w80, s80), (_, w800, s800) in zip(small, large):
        print(f"| {n} | {w80:.1f} | {s80:.1f}x | {w800:.1f} | {s800:.1f}x |")


if __name__ == "__main__":
    main()

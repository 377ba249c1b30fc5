"""Run a sweep's independent jobs in this process, on local processes or on a Ray cluster.

Every sweep command (robustness, validate, s2r-benchmark, train --seeds, urdf-fix DIR) is a list
of jobs and one pure job function, handed to `run_jobs`:

- a job is a JSON-able dict: a robot or policy path, seeds and parameters, never an engine or
  any other live object (each worker builds its own engine from the job);
- the job function is a module-level function, importable on every worker, job -> JSON-able
  result. Seeds are written into the jobs, so a job gives the same result on any worker;
- results come back in job order whatever the executor, so the sweep's output is the same.

Executors: `serial` (the default, in this process, exactly as before), `processes` (one worker
process per core, `concurrent.futures`), `ray` (`physics_bridge.ray_executor`: a local cluster
started on demand, `auto`, or a cluster's address). A job that raises is reported with its job
description and the others still run (`fail_fast` stops at the first); a worker that dies is
reported with its job, which is retried once on a fresh worker.
"""

from __future__ import annotations

import concurrent.futures as cf
from concurrent.futures.process import BrokenProcessPool
import json
import logging
import multiprocessing
import os
import socket
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .errors import InvalidArgument, PhysicsBridgeError, describe
from .exit_codes import EXIT_BAD_INPUT, EXIT_INTERNAL, INTERNAL_PREFIX

log = logging.getLogger(__name__)

__all__ = ["EXECUTORS", "Executor", "ExecutorError", "JobFailure", "JobRecord", "Sweep",
           "SweepFailed", "run_jobs", "seed_ranges", "add_executor_arguments",
           "executor_from_args", "SCALE_HINT"]

EXECUTORS = ("serial", "processes", "ray")
SCALE_HINT = 'pip install "physics-bridge[scale]"'
ATTEMPTS = 2  # a job whose worker dies runs once more on a fresh worker, then is reported
SHOWN = 3     # jobs named per distinct failure message


class ExecutorError(PhysicsBridgeError):
    """The executor cannot run: Ray missing, a cluster address that does not answer."""


def cpu_count() -> int:
    """The cores this process may use (the affinity mask, not the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class Executor:
    """Where a sweep's jobs run.

    kind: serial, processes or ray. address (ray only): None starts a local cluster for the
    sweep (or uses RAY_ADDRESS when set), "auto" joins the cluster `ray start` runs on this
    machine, "HOST:PORT" or "ray://HOST:PORT" joins that one. workers: processes, or the CPUs
    of a local Ray cluster (default: every core this process may use). fail_fast: stop at the
    first failing job instead of finishing the others.
    """

    kind: str = "serial"
    address: str | None = None
    workers: int | None = None
    fail_fast: bool = False

    def __post_init__(self):
        if self.kind not in EXECUTORS:
            raise InvalidArgument(f"unknown executor {self.kind!r}; valid: {', '.join(EXECUTORS)}")
        if self.address is not None and self.kind != "ray":
            raise InvalidArgument(f"--address {self.address} is a Ray cluster's address; it needs "
                                  f"--executor ray (got --executor {self.kind})")
        if self.workers is not None and (isinstance(self.workers, bool)
                                         or not isinstance(self.workers, int) or self.workers < 1):
            raise InvalidArgument(f"--workers must be a whole number >= 1, got {self.workers!r}")


@dataclass(frozen=True)
class JobFailure:
    """A job that raised, or whose worker died twice. `bad_input`: the error is one of ours
    (PhysicsBridgeError), whose message tells the user what to change."""

    index: int
    job: str
    error: str
    message: str
    bad_input: bool = False
    worker_died: bool = False
    details: str = field(default="", repr=False)  # the worker's traceback, for -v

    def __str__(self) -> str:
        return f"job {self.job}: {self.message}"


@dataclass(frozen=True)
class JobRecord:
    """Where and how one job ran: attempts (2 after a worker died), its wall and CPU time on
    the worker [s] (the CPU time of the worker process, all its threads), the worker's process
    id and node (hostname, or Ray's node id), and the folder the worker imported
    physics_bridge from."""

    index: int
    job: str
    attempts: int
    seconds: float
    cpu_seconds: float
    pid: int
    node: str
    code: str


@dataclass(frozen=True)
class Sweep:
    """The results in job order, and a record of each job."""

    results: list
    records: list


class SweepFailed(PhysicsBridgeError):
    """Some jobs failed. `results` holds the finished jobs' results (None for the others),
    `failures` every failure, `skipped` the jobs not run after a fail-fast stop."""

    def __init__(self, failures: Sequence[JobFailure], results: list, records: list,
                 skipped: int = 0):
        self.failures, self.results, self.records = list(failures), results, records
        self.skipped = skipped
        head = f"{len(self.failures)} of {len(results)} jobs failed"
        if skipped:
            head += f" ({skipped} not run: stopped at the first failure, --fail-fast)"
        # jobs failing alike (every job of a policy for another env) give one line, not 80
        alike: dict[str, list[str]] = {}
        for f in self.failures:
            alike.setdefault(f.message, []).append(f.job)
        lines = []
        for message, jobs in alike.items():
            more = f" and {len(jobs) - SHOWN} more" if len(jobs) > SHOWN else ""
            lines.append(f"job{'s' if len(jobs) > 1 else ''} {', '.join(jobs[:SHOWN])}{more}: "
                         f"{message}")
        super().__init__(head + ":\n  " + "\n  ".join(lines))

    @property
    def internal(self) -> bool:
        """True when a failure is not bad input: a bug, or a worker that died."""
        return any(not f.bad_input for f in self.failures)

    @property
    def exit_code(self) -> int:
        """2 when every failure is bad input the messages explain, else 3."""
        return EXIT_INTERNAL if self.internal else EXIT_BAD_INPUT


def seed_ranges(first: int, count: int, per_job: int) -> list[list[int]]:
    """[first_seed, n] ranges covering seeds first..first+count-1, per_job seeds each: how
    episodes become jobs. The seeds belong to the job, so results do not depend on workers."""
    if count < 1 or per_job < 1:
        raise InvalidArgument(f"need count >= 1 and per_job >= 1, got {count}, {per_job}")
    return [[first + s, min(per_job, count - s)] for s in range(0, count, per_job)]


def describe_job(job: dict) -> str:
    """A job's one-line description: its scalar fields, as `key=value`."""
    parts = [f"{k}={v}" for k, v in job.items() if isinstance(v, (str, int, float, bool))]
    return "(" + ", ".join(parts) + ")" if parts else json.dumps(job)[:120]


def _json_checked(value, what: str):
    try:
        json.dumps(value)
    except (TypeError, ValueError) as exc:
        raise InvalidArgument(f"{what} must be JSON-able (plain dicts, lists, numbers and "
                              f"strings; no engine or array objects): {exc}") from None
    return value


def code_root() -> str:
    return str(Path(__file__).resolve().parents[1])


def _worker_logging() -> None:
    """Log as the command line does (warnings, to this process's stderr) in a worker process.

    Without a handler, Python writes warnings to whatever sys.stderr is at the time, and a job
    that captures stderr (urdf-fix collects MuJoCo's compile messages so) would take the
    project's own warnings for the engine's: a worker's result would differ from serial's.
    """
    from .cli_logging import configure

    configure()


def attempt(fn: Callable, job: dict) -> dict:
    """Run one job on the worker and describe the outcome in plain, picklable values.

    Exceptions are caught here rather than shipped: ours take structured constructor
    arguments, which pickling drops, and a worker's traceback is text the driver can log.
    """
    _worker_logging()
    t0, cpu0 = time.perf_counter(), time.process_time()
    out = {"pid": os.getpid(), "node": _node_name(), "code": code_root()}
    try:
        out["value"] = _json_checked(fn(job), f"the result of {fn.__name__}")
        out["ok"] = True
    except Exception as exc:  # noqa: BLE001 - every failure becomes a report of its job
        ours = isinstance(exc, PhysicsBridgeError)
        message = (str(exc) if ours else f"{INTERNAL_PREFIX}{type(exc).__name__}: "
                   f"{describe(exc)} (a bug; rerun with -v for the worker's traceback)")
        out.update(ok=False, error=type(exc).__name__, message=message, bad_input=ours,
                   details=traceback.format_exc())
    out["seconds"], out["cpu_seconds"] = time.perf_counter() - t0, time.process_time() - cpu0
    return out


def _node_name() -> str:
    """Ray's node id inside a Ray worker, else the host name."""
    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():
        try:
            return ray.get_runtime_context().get_node_id()
        except Exception:  # noqa: BLE001 - a driver outside a task has no node context
            pass
    return socket.gethostname()


class Outcomes:
    """The executors' shared bookkeeping: attempts become results, records and failures (in
    job order, whatever order they end in), and each ending job ticks the progress bar."""

    def __init__(self, jobs, describe, weights, tick, fail_fast):
        self.jobs, self.describe, self.fail_fast = jobs, describe, fail_fast
        self.weights = weights or [1] * len(jobs)
        self.tick = tick or (lambda n=1: None)
        self.results = [None] * len(jobs)
        self.records: list = [None] * len(jobs)
        self.failures: list[JobFailure] = []
        self.attempts = [0] * len(jobs)

    def started(self, i: int) -> None:
        self.attempts[i] += 1

    def finished(self, i: int, out: dict) -> None:
        desc = self.describe(self.jobs[i])
        self.records[i] = JobRecord(i, desc, self.attempts[i], out["seconds"],
                                    out["cpu_seconds"], out["pid"], out["node"], out["code"])
        if out["ok"]:
            self.results[i] = out["value"]
        else:
            if not out["bad_input"]:
                log.debug("job %s failed on its worker:\n%s", desc, out["details"])
            self.failures.append(JobFailure(i, desc, out["error"], out["message"],
                                            out["bad_input"], details=out["details"]))
        self.tick(self.weights[i])

    def lost(self, i: int, error: str, message: str) -> None:
        """Job i ended without an outcome from its worker (an executor's own error)."""
        self.finished(i, {"ok": False, "error": error, "message": message, "bad_input": False,
                          "details": "", "seconds": 0.0, "cpu_seconds": 0.0, "pid": 0,
                          "node": "", "code": ""})

    def died(self, i: int, how: str) -> bool:
        """A worker died running job i: True when it is to be run again."""
        desc = self.describe(self.jobs[i])
        if self.attempts[i] < ATTEMPTS:
            log.warning("job %s: %s; running it again on a fresh worker", desc, how)
            return True
        self.failures.append(JobFailure(
            i, desc, "WorkerDied", f"{how}, on each of {self.attempts[i]} attempts (a crash in "
            "native code, the out-of-memory killer, or a kill); run this job alone with "
            "--executor serial -v to see it", worker_died=True))
        self.tick(self.weights[i])
        return False

    @property
    def stop(self) -> bool:
        return self.fail_fast and bool(self.failures)

    def sweep(self, skipped: int = 0) -> Sweep:
        if self.failures:
            self.failures.sort(key=lambda f: f.index)
            raise SweepFailed(self.failures, self.results, self.records, skipped)
        return Sweep(self.results, self.records)


def run_jobs(fn: Callable[[dict], object], jobs: Sequence[dict],
             executor: Executor | None = None, *, describe: Callable[[dict], str] | None = None,
             weights: Sequence[int] | None = None, tick: Callable | None = None) -> Sweep:
    """Run fn(job) for every job with `executor` (default serial); results in job order.

    tick(weight) is called in this process as each job ends (weights default to 1), for a
    progress bar. Raises SweepFailed, after the other jobs have finished (or at the first
    failure with fail_fast), when a job raised or its worker died twice.
    """
    executor = executor or Executor()
    jobs = [_json_checked(j, "a job") for j in jobs]
    if weights is not None and len(weights) != len(jobs):
        raise InvalidArgument(f"{len(weights)} weights for {len(jobs)} jobs")
    box = Outcomes(jobs, describe or describe_job, weights, tick, executor.fail_fast)
    if not jobs:
        return box.sweep()
    if executor.kind == "serial":
        return _serial(fn, box)
    if executor.kind == "processes":
        return _processes(fn, box, min(executor.workers or cpu_count(), len(jobs)))
    from .ray_executor import run_on_ray
    return run_on_ray(fn, box, executor)


def _serial(fn, box: Outcomes) -> Sweep:
    for i, job in enumerate(box.jobs):
        box.started(i)
        box.finished(i, attempt(fn, job))
        if box.stop:
            return box.sweep(skipped=len(box.jobs) - i - 1)
    return box.sweep()


class _Slot:
    """One worker process behind a one-process pool: the job a dead worker held is known
    exactly, so it alone is retried (a shared pool fails every job in flight when one dies)."""

    def __init__(self, context):
        self.context = context
        self.pool = cf.ProcessPoolExecutor(max_workers=1, mp_context=context)

    def renew(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
        self.pool = cf.ProcessPoolExecutor(max_workers=1, mp_context=self.context)

    def kill(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
        terminate = getattr(self.pool, "terminate_workers", None)  # Python >= 3.14
        if terminate is not None:
            terminate()
            return
        # before 3.14 the pool's processes are reachable only through its private table
        for process in list((getattr(self.pool, "_processes", None) or {}).values()):
            process.kill()


def _worker_context(fn):
    """Workers forked from a forkserver that has imported the engines and the job's module.

    Not a plain fork: a child of this process would inherit its engines, threads (torch, the
    progress bar) and locks. A forkserver is a fresh, single-threaded process started once
    with this process's sys.path, so the workers run the same code; the imports are paid
    once, not once per worker, and a worker that dies is replaced in milliseconds. (The
    preload list counts only for the process's first forkserver.)
    """
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["physics_bridge.parallel", fn.__module__])
    return context


def _processes(fn, box: Outcomes, n: int) -> Sweep:
    context = _worker_context(fn)
    slots = [_Slot(context) for _ in range(n)]
    queue = list(range(len(box.jobs)))[::-1]
    running: dict = {}  # future -> (job index, slot)
    clean = False
    try:
        free = list(slots)
        while (queue or running) and not box.stop:
            while free and queue:
                i, slot = queue.pop(), free.pop()
                box.started(i)
                running[slot.pool.submit(attempt, fn, box.jobs[i])] = (i, slot)
            done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            for future in done:
                i, slot = running.pop(future)
                try:
                    box.finished(i, future.result())
                except BrokenProcessPool:
                    slot.renew()
                    if box.died(i, "its worker process died"):
                        queue.append(i)
                free.append(slot)
        clean = not running
        return box.sweep(skipped=len(queue) + len(running))
    finally:
        for slot in slots:
            if clean:
                slot.pool.shutdown(wait=True)
            else:
                slot.kill()


# ----- the command-line flags, the same for every sweep command ---------------------------------
def add_executor_arguments(parser) -> None:
    """--executor, --address, --workers and --fail-fast on a sweep command's parser."""
    group = parser.add_argument_group("where the jobs run")
    group.add_argument("--executor", choices=EXECUTORS, default=None,
                       help="serial (default: in this process), processes (one per core) or "
                       "ray (a cluster; see --address)")
    group.add_argument("--address", default=None, metavar="ADDR",
                       help="Ray cluster to join: auto (the one `ray start --head` runs here), "
                       "HOST:PORT or ray://HOST:PORT; omitted, --executor ray starts a local "
                       "one. Implies --executor ray")
    group.add_argument("--workers", type=int, default=None, metavar="N",
                       help="processes (or a local Ray cluster's CPUs); default: every core")
    group.add_argument("--fail-fast", action="store_true",
                       help="stop at the first failing job (default: run the others and report "
                       "every failure)")


def executor_from_args(args) -> Executor:
    """The Executor that a command's parsed --executor/--address/--workers/--fail-fast ask for."""
    kind = args.executor or ("ray" if args.address else "serial")
    executor = Executor(kind, args.address, args.workers, args.fail_fast)
    if kind == "ray":  # a missing Ray is refused before any work, not after the set-up
        from .ray_executor import import_ray
        import_ray()
    return executor

"""A sweep's jobs on Ray: joining or starting the cluster, spreading the jobs over its nodes,
and retrying a job whose worker died. Used through `physics_bridge.parallel.run_jobs`.

Ray is optional (`pip install "physics-bridge[scale]"`) and imported only here, when a sweep
asks for it. Every node of a cluster needs the same physics-bridge install as the machine that
submits the sweep, and the robot and policy files the jobs name at the same paths.
"""

from __future__ import annotations

import logging
import os
import socket
import time

from .parallel import (SCALE_HINT, Executor, ExecutorError, Outcomes, attempt, code_root,
                       cpu_count)

log = logging.getLogger(__name__)

__all__ = ["run_on_ray", "import_ray", "check_reachable", "RaySession"]

CONNECT_TIMEOUT = 3.0  # [s] for the TCP probe of an address before Ray's own client tries it
DEFAULT_PORT = 6379    # `ray start --head`'s GCS port


def import_ray():
    try:
        import ray
    except ModuleNotFoundError:
        raise ExecutorError(f"--executor ray needs Ray, which is not installed here: "
                            f"{SCALE_HINT} (on every node of the cluster too)") from None
    return ray


def check_reachable(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Raise ExecutorError, naming the address, unless something listens at it.

    Ray's client retries an unreachable address for minutes; a TCP connection answers in
    `timeout` seconds.
    """
    hostport = address.split("://", 1)[-1].rstrip("/")
    host, sep, port = hostport.rpartition(":")
    if not sep:
        host, port = hostport, str(DEFAULT_PORT)
    try:
        number = int(port)
    except ValueError:
        raise ExecutorError(f"--address {address!r} is not HOST:PORT (e.g. 10.0.0.5:6379, "
                            "ray://10.0.0.5:10001 or auto)") from None
    t0 = time.monotonic()
    try:
        socket.create_connection((host.strip("[]"), number), timeout=timeout).close()
    except OSError as exc:
        raise ExecutorError(
            f"cannot reach a Ray cluster at {address} ({exc.strerror or exc} after "
            f"{time.monotonic() - t0:.1f} s). Check that `ray start --head` runs on that "
            f"machine, that the address is the one it printed (port {DEFAULT_PORT} unless "
            "--port was given) and that this machine may connect to it; or leave --address "
            "out to run on a local cluster") from None


class RaySession:
    """Connect to the sweep's cluster, or reuse the connection this process already has.

    A local cluster started here, and a connection opened here, are closed on exit; one the
    caller opened (ray.init before the sweep) is left as it was.
    """

    def __init__(self, executor: Executor):
        self.executor, self.owned, self.ray = executor, False, None

    def __enter__(self):
        ray = self.ray = import_ray()
        if ray.is_initialized():
            return ray
        address = self.executor.address or os.environ.get("RAY_ADDRESS") or "local"
        # Ray's own default would join any cluster found on this machine (someone else's on a
        # shared one); "local" always starts a private one, sized to this sweep
        common = {"logging_level": logging.WARNING}
        if address == "local":
            pythonpath = os.pathsep.join(p for p in (code_root(), os.environ.get("PYTHONPATH"))
                                         if p)
            ray.init(address="local", num_cpus=self.executor.workers or cpu_count(),
                     include_dashboard=False,
                     runtime_env={"env_vars": {"PYTHONPATH": pythonpath}}, **common)
        elif address == "auto":
            try:
                ray.init(address="auto", **common)
            except ConnectionError:
                raise ExecutorError(
                    "--address auto found no Ray cluster on this machine (none started with "
                    "`ray start --head`, RAY_ADDRESS unset); start one, pass its HOST:PORT, or "
                    "leave --address out to run on a local cluster") from None
        else:
            check_reachable(address)
            try:
                ray.init(address=address, **common)
            except (ConnectionError, RuntimeError) as exc:
                raise ExecutorError(f"cannot join the Ray cluster at {address}: {exc}") from None
        self.owned = True
        return ray

    def __exit__(self, *exc):
        if self.owned:
            self.ray.shutdown()


def _died_errors(ray) -> tuple:
    e = ray.exceptions
    return (e.WorkerCrashedError, e.NodeDiedError, e.OutOfMemoryError, e.LocalRayletDiedError,
            e.ObjectLostError)


def run_on_ray(fn, box: Outcomes, executor: Executor):
    """Submit every job as one Ray task of 1 CPU, spread over the nodes; collect in any order."""
    with RaySession(executor) as ray:
        cpus = ray.cluster_resources().get("CPU", 0)
        if cpus < 1:
            raise ExecutorError(f"the Ray cluster has {cpus:g} CPUs; jobs need 1 each, so they "
                                "would wait forever. Start its nodes with --num-cpus >= 1")
        # retries are ours (max_retries=0), so that a worker's death is reported with its job
        task = ray.remote(attempt).options(num_cpus=1, max_retries=0,
                                           scheduling_strategy="SPREAD")
        died = _died_errors(ray)
        refs: dict = {}

        def submit(i: int) -> None:
            box.started(i)
            refs[task.remote(fn, box.jobs[i])] = i

        for i in range(len(box.jobs)):
            submit(i)
        try:
            while refs and not box.stop:
                ready, _ = ray.wait(list(refs), num_returns=1, timeout=1.0)
                for ref in ready:
                    i = refs.pop(ref)
                    try:
                        box.finished(i, ray.get(ref))
                    except died as exc:
                        if box.died(i, f"its Ray worker died ({type(exc).__name__})"):
                            submit(i)
                    except ray.exceptions.RayError as exc:
                        box.lost(i, type(exc).__name__, str(exc).strip().splitlines()[0])
            return box.sweep(skipped=len(refs))
        finally:
            for ref in refs:  # fail-fast, or an interrupt: the rest is not wanted
                ray.cancel(ref, force=True)


"""Time `diagnose` on the second plant's logs, measured in one run:
  short    a 20 s, 1 kHz, 7-joint Panda log (friction on every joint and a payload), target
           <= 30 s; diagnosed in this process
  long     a 10-minute, 1 kHz, 7-joint log of the same robot (about 210 MB of CSV with q, dq
           and tau per joint), read and diagnosed by `physics-bridge diagnose` in a child
           process, so that its peak memory is its own; target < 2 min and < 1 GB
Wall and CPU time are both printed, with the load average: on a shared machine the wall time
also counts the others. Ratios are to the targets.

Run: PYTHONPATH=. python bench/diagnose_runtime.py [--backend mujoco|pybullet] [--skip-long]
     [--logs DIR]   (keep the plant logs in DIR and reuse them: the 10-minute one takes minutes)
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sim2real.benchmark import robot_path
from sim2real.diagnose import diagnose
from sim2real.log_io import read_log
from sim2real.mjplant import Planted, PlantSettings, run_plant

FRICTION = [0.54, 0.87, 0.64, 1.27, 0.84, 0.30, 0.56]   # phi1 per joint, as on a real Panda
SHORT_TARGET, LONG_TARGET, LONG_MEMORY = 30.0, 120.0, 1024.0   # [s], [s], [MB]


def _planted():
    out = [Planted("joint_friction", f"panda_joint{i + 1}",
                   params={"phi1": p, "phi2": 40.0, "phi3": 0.01, "viscous": 0.2})
           for i, p in enumerate(FRICTION)]
    return out + [Planted("payload_mass", params={"mass": 1.0, "com": [0.0, 0.01, 0.1]})]


def _timed(fn):
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn()
    return result, time.perf_counter() - wall, time.process_time() - cpu


def _load() -> str:
    return "load average " + ", ".join(f"{x:.1f}" for x in os.getloadavg())


def _plant_log(folder: Path, name: str, duration: float, seed: int, **settings) -> Path:
    """The plant's log, written once into `folder` (reused when it is already there)."""
    path = folder / f"{name}_{duration:g}s_seed{seed}.csv"
    if path.is_file():
        print(f"plant log {path.name}: reused")
        return path
    partial = path.with_suffix(".partial.csv")
    _, wall, _ = _timed(lambda: run_plant(robot_path("panda"), _planted(), PlantSettings(
        duration=duration, **settings), seed=seed, out=partial))
    partial.replace(path)
    print(f"plant log {path.name}: {path.stat().st_size / 1e6:.0f} MB in {wall:.0f} s")
    return path


def _diagnose_in_child(urdf, path: Path, backend: str, out: Path):
    """(wall, CPU, peak RSS [MB], findings) of `physics-bridge diagnose` in a child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    run = subprocess.run([sys.executable, "-c", "import sys; from commands.cli import main; "
                          "sys.exit(main(sys.argv[1:]))", "diagnose", urdf, str(path),
                          "--backend", backend, "--json", str(out)],
                         capture_output=True, text=True, env=dict(os.environ))
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if run.returncode not in (0, 1):
        raise SystemExit(f"diagnose failed ({run.returncode}):\n{run.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, after.ru_maxrss / 1024, json.loads(out.read_text())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--backend", default="mujoco")
    ap.add_argument("--skip-long", action="store_true")
    ap.add_argument("--logs", type=Path, help="keep the plant logs here and reuse them")
    args = ap.parse_args()
    urdf = robot_path("panda")
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.logs or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        path = _plant_log(folder, "short", 20.0, seed=1)
        print(_load())
        d, wall, cpu = _timed(lambda: diagnose(urdf, path, backend=args.backend))
        print(f"diagnose, 20 s log: {wall:.1f} s wall ({wall / SHORT_TARGET:.2f} of the "
              f"{SHORT_TARGET:.0f} s target), {cpu:.1f} s CPU ({cpu / SHORT_TARGET:.2f}); "
              f"{len(d.findings)} findings, gap {d.gap['total']:.3g} -> "
              f"{d.gap['total_after']:.3g} N·m; {_load()}")
        if args.skip_long:
            return
        path = _plant_log(folder, "long", 600.0, seed=2, decimals=6)
        names = [f"panda_joint{i}" for i in range(1, 10)]
        log, wall, cpu = _timed(lambda: read_log(path, names))
        print(f"read only: {len(log)} rows in {wall:.1f} s wall, {cpu:.1f} s CPU")
        del log
        print(_load())
        wall, cpu, peak, result = _diagnose_in_child(urdf, path, args.backend,
                                                     Path(tmp) / "long.json")
        print(f"diagnose (CLI, read included), 10 min log: {wall:.1f} s wall "
              f"({wall / LONG_TARGET:.2f} of the {LONG_TARGET:.0f} s target), {cpu:.1f} s CPU "
              f"({cpu / LONG_TARGET:.2f}), peak memory {peak:.0f} MB ({peak / LONG_MEMORY:.2f} "
              f"of {LONG_MEMORY:.0f} MB); {len(result['findings'])} findings, gap "
              f"{result['gap']['total']:.3g} -> {result['gap']['total_after']:.3g} N·m; "
              f"{_load()}")


if __name__ == "__main__":
    main()

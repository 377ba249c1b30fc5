"""Time `diagnose` on the second plant's logs, measured in one run:
  short    a 20 s, 1 kHz, 7-joint Panda log (friction on every joint and a payload), target
           <= 30 s
  long     a 10-minute, 1 kHz, 7-joint log of the same robot (about 260 MB of CSV with all five
           columns per joint), read and diagnosed, target < 2 min and < 1 GB
Wall and CPU time are both printed: on a shared machine the wall time also counts the others.

Run: PYTHONPATH=. python bench/diagnose_runtime.py [--backend mujoco|pybullet] [--skip-long]
"""

import argparse
import resource
import tempfile
import time
from pathlib import Path

from sim2real.benchmark import robot_path
from sim2real.diagnose import diagnose
from sim2real.log_io import read_log
from sim2real.mjplant import Planted, PlantSettings, run_plant

FRICTION = [0.54, 0.87, 0.64, 1.27, 0.84, 0.30, 0.56]   # phi1 per joint, as on a real Panda


def _planted():
    out = [Planted("joint_friction", f"panda_joint{i + 1}",
                   params={"phi1": p, "phi2": 40.0, "phi3": 0.01, "viscous": 0.2})
           for i, p in enumerate(FRICTION)]
    return out + [Planted("payload_mass", params={"mass": 1.0, "com": [0.0, 0.01, 0.1]})]


def _timed(fn):
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn()
    return result, time.perf_counter() - wall, time.process_time() - cpu


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--backend", default="mujoco")
    ap.add_argument("--skip-long", action="store_true")
    args = ap.parse_args()
    urdf = robot_path("panda")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "short.csv"
        _, wall, _ = _timed(lambda: run_plant(urdf, _planted(), PlantSettings(duration=20.0),
                                              seed=1, out=path))
        print(f"plant log (20 s at 1 kHz, 7 joints): {wall:.1f} s")
        d, wall, cpu = _timed(lambda: diagnose(urdf, path, backend=args.backend))
        print(f"diagnose, 20 s log: {wall:.1f} s wall, {cpu:.1f} s CPU (target <= 30 s); "
              f"{len(d.findings)} findings, gap {d.gap['total']:.3g} -> "
              f"{d.gap['total_after']:.3g} N·m")
        if args.skip_long:
            return
        path = Path(tmp) / "long.csv"
        _, wall, _ = _timed(lambda: run_plant(urdf, _planted(), PlantSettings(
            duration=600.0, decimals=6), seed=2, out=path))
        size = path.stat().st_size / 1e6
        print(f"plant log (10 min at 1 kHz, 7 joints): {size:.0f} MB in {wall:.0f} s")
        names = [f"panda_joint{i}" for i in range(1, 10)]
        log, wall, cpu = _timed(lambda: read_log(path, names))
        print(f"read only: {len(log)} rows in {wall:.1f} s wall, {cpu:.1f} s CPU")
        del log
        d, wall, cpu = _timed(lambda: diagnose(urdf, path, backend=args.backend))
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"diagnose, 10 min log: {wall:.1f} s wall, {cpu:.1f} s CPU, peak memory "
              f"{peak:.0f} MB (targets < 120 s, < 1024 MB); {len(d.findings)} findings")


if __name__ == "__main__":
    main()

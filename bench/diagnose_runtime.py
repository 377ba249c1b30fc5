"""Time `diagnose` on a 20 s, 1 kHz, 7-joint Panda log from the hardware proxy (target <= 60 s).

Run: PYTHONPATH=. python bench/diagnose_runtime.py [--backend mujoco|pybullet]
"""

import argparse
import tempfile
import time
from pathlib import Path

from sim2real.benchmark import robot_path
from sim2real.diagnose import diagnose
from sim2real.proxy import HiddenEffect, run_proxy


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--backend", default="mujoco")
    args = ap.parse_args()
    urdf = robot_path("panda")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "log.csv"
        t0 = time.perf_counter()
        run_proxy(urdf, [HiddenEffect("joint_friction", "panda_joint2",
                                      params={"coulomb": 1.5, "viscous": 0.8})],
                  duration=20.0, seed=1, out=path, backend=args.backend)
        t1 = time.perf_counter()
        d = diagnose(urdf, path, backend=args.backend)
        t2 = time.perf_counter()
    print(f"proxy log (20 s at 1 kHz, 7 joints): {t1 - t0:.1f} s")
    print(f"diagnose: {t2 - t1:.1f} s (target <= 60 s) -> "
          f"{[(f['effect'], f['joint']) for f in d.findings]}")


if __name__ == "__main__":
    main()

"""Benchmark urdf-fix on pybullet_data's Panda: without decomposition, then with --decompose on a
cold cache (a fresh folder) and on the warm cache. Prints wall times measured in this run.

    PYTHONPATH=. python bench/urdf_fix.py [--arm panda|xarm6|iiwa] [--repeat 3]

The Panda's collision meshes are convex, so --decompose has nothing to split there; pass
--arm xarm6 to time CoACD on six non-convex meshes (the cold run takes minutes).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from physics_bridge.robots import ROBOTS  # noqa: E402
from urdf_tools.cli import main  # noqa: E402


def timed(args) -> float:
    start = time.perf_counter()
    with open(os.devnull, "w") as null:
        saved, sys.stdout = sys.stdout, null
        try:
            rc = main(args)
        finally:
            sys.stdout = saved
    elapsed = time.perf_counter() - start
    if rc != 0:
        raise SystemExit(f"urdf-fix exited {rc} on {args}")
    return elapsed


def main_bench() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--arm", choices=sorted(ROBOTS), default="panda")
    parser.add_argument("--repeat", type=int, default=3)
    opts = parser.parse_args()
    src = str(ROBOTS[opts.arm].shipped_path)
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "out")
        first = timed([src, "-o", out])          # includes imports and cold mesh caches
        plain = [timed([src, "-o", out]) for _ in range(opts.repeat)]
        os.environ["PHYSICS_BRIDGE_CACHE"] = str(Path(tmp) / "cache")
        cold = timed([src, "-o", out, "--decompose"])
        warm = [timed([src, "-o", out, "--decompose"]) for _ in range(opts.repeat)]
    print(f"{opts.arm}: urdf-fix end to end, in-process")
    print(f"  first run (imports, cold caches)      {first:6.2f} s")
    print(f"  without --decompose, median of {opts.repeat}     {statistics.median(plain):6.2f} s "
          f"(target <= 3 s)")
    print(f"  --decompose, cold cache               {cold:6.2f} s")
    print(f"  --decompose, warm cache, median of {opts.repeat} {statistics.median(warm):6.2f} s "
          f"(target <= 3 s)")


if __name__ == "__main__":
    main_bench()

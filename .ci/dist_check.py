"""Checks for the wheel job (.ci/wheel): what the wheel and the sdist hold, and whether the demo
gives the same figures from the wheel as from the checkout.

    python .ci/dist_check.py contents REPO WHEEL SDIST
    python .ci/dist_check.py figures CHECKOUT_DEMO_JSON WHEEL_DEMO_JSON
"""

from __future__ import annotations

import json
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

# the code (~0.3 MB zipped) plus the bundled policies (six bundles, 0.95 MB) and profiles; the cap
# catches a mesh, a cache or a training run packaged by mistake, which are tens of MB
MAX_WHEEL_BYTES = 2_000_000


def tracked(repo: Path) -> list[str]:
    out = subprocess.run(["git", "-C", str(repo), "ls-files"], check=True, text=True,
                         capture_output=True).stdout
    return [line for line in out.splitlines() if line]


def contents(repo: Path, wheel: Path, sdist: Path) -> list[str]:
    problems = []
    files = tracked(repo)
    in_wheel = set(zipfile.ZipFile(wheel).namelist())
    packages = {name.split("/")[0] for name in in_wheel if "/" in name
                and not name.split("/")[0].endswith(".dist-info")}
    shipped = [f for f in files if f.split("/")[0] in packages]
    missing = [f for f in shipped if f not in in_wheel]
    problems += [f"wheel lacks {f} (add a package-data pattern in pyproject.toml)"
                 for f in missing]
    size = wheel.stat().st_size
    print(f"wheel {wheel.name}: {size / 1e3:.0f} kB, {len(in_wheel)} files, "
          f"{len(shipped) - len(missing)}/{len(shipped)} tracked package files")
    if size > MAX_WHEEL_BYTES:
        problems.append(f"wheel is {size} bytes, over {MAX_WHEEL_BYTES}")
    with tarfile.open(sdist) as tar:
        root = tar.getnames()[0].split("/")[0]
        in_sdist = {n[len(root) + 1:] for n in tar.getnames()}
    wanted = [f for f in files if f.startswith("tests/") or f in ("README.md", "pyproject.toml")
              or f in shipped]
    problems += [f"sdist lacks {f} (see MANIFEST.in)" for f in wanted if f not in in_sdist]
    print(f"sdist {sdist.name}: {sdist.stat().st_size / 1e3:.0f} kB, "
          f"{sum(f.startswith('tests/') for f in files)} test files, README")
    return problems


# Entries that are not figures: run times (ONNX inference time per step among them) and where
# the files were written or read from.
NOT_FIGURES = ("seconds", "us_per_step", "urdf", "robot", "policy")


def _figures(value, key=""):
    if isinstance(value, dict):
        for k, v in value.items():
            if k not in NOT_FIGURES:
                yield from _figures(v, f"{key}/{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _figures(v, f"{key}[{i}]")
    else:
        yield key, value


def figures(checkout: Path, wheel: Path) -> list[str]:
    a = dict(_figures(json.loads(checkout.read_text())))
    b = dict(_figures(json.loads(wheel.read_text())))
    problems = [f"{k}: checkout {a.get(k)!r}, wheel {b.get(k)!r}"
                for k in sorted(a.keys() | b.keys()) if a.get(k) != b.get(k)]
    print(f"demo figures: {len(a) - len(problems)} of {len(a)} identical between the checkout "
          "and the wheel")
    return problems


def main(argv) -> int:
    if argv[:1] == ["contents"] and len(argv) == 4:
        problems = contents(*map(Path, argv[1:]))
    elif argv[:1] == ["figures"] and len(argv) == 3:
        problems = figures(*map(Path, argv[1:]))
    else:
        print(__doc__, file=sys.stderr)
        return 2
    for p in problems:
        print(f"FAIL {p}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

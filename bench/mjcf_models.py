"""The MJCF models of tests/mjcf_corpus.py through the whole pipeline: conversion, `check`
(the original MJCF in MuJoCo against its URDF twin in PyBullet, with explanations), the round
trip MJCF -> URDF -> MJCF through urdf-fix, and the scripted Reach controller in both engines.
Prints the README's table (markdown) and writes the measurements as JSON.

    PYTHONPATH=. nice -n 10 python bench/mjcf_models.py [--json FILE] [--seeds 30] [NAME ...]
    PYTHONPATH=. python bench/mjcf_models.py --json FILE --table   # the table of a past run
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import physics_bridge as pb  # noqa: E402
from physics_bridge.model.mjcf_twin import converted  # noqa: E402
from tests.mjcf_corpus import BY_NAME, round_trip_gaps  # noqa: E402


def round_trip(path: Path) -> dict:
    """urdf-fix on the MJCF, then its written MJCF against the original, both in MuJoCo."""
    from urdf_tools.cli import main as urdf_fix
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        with contextlib.redirect_stdout(io.StringIO()):
            rc = urdf_fix([str(path), "-o", str(out), "--json"])
        if rc != 0:
            return {"exit": rc}
        report = json.loads((out / "report.json").read_text())
        rms, dyn = round_trip_gaps(path, out / report["outputs"]["mjcf"], duration=5.0)
    return {"exit": rc, "gravity_rel": dyn.gravity, "mass_matrix_rel": dyn.mass_matrix,
            "inverse_dynamics_rel": dyn.inverse_dynamics, "pd_rms_rad": rms}


def measure(name: str, seeds: int) -> dict:
    from commands.check import run_check
    from envs.scripted import run

    path = BY_NAME[name].path()
    row: dict = {"model": name, "path": str(path)}
    started = time.perf_counter()
    try:
        conversion = converted(path)
    except pb.ModelLoadError as exc:
        row["refused"] = str(exc)
        return row
    import mujoco
    m = mujoco.MjModel.from_xml_path(str(path))
    row.update(bodies=m.nbody - 1, links=len(pb.load_robot_model(conversion.urdf).link_names),
               joints=len(conversion.joint_names), convert_s=conversion.seconds,
               features={u.property: sum(1 for v in conversion.unsupported
                                         if v.property == u.property)
                         for u in conversion.unsupported if u.severity == "warning"})
    result = run_check(path)
    row["check"] = {k: result[k] for k in ("measured", "passed", "dt", "ok", "all_passed",
                                           "explained", "diverged", "implicit_joint_dynamics")}
    row["check"]["explanations"] = [e["text"] for e in result["explanations"] if e["explains"]]
    row["check"]["not_explained"] = [e["text"] for e in result["explanations"]
                                     if not e["explains"]]
    row["round_trip"] = round_trip(path)
    row["scripted"] = {}
    for backend in pb.available_backends():
        try:
            row["scripted"][backend] = run("Reach", backend, seeds, seed=0, robot=str(path))
        except pb.PhysicsBridgeError as exc:  # a divergence is a result here
            row["scripted"][backend] = str(exc).split(":")[0]
    row["seconds"] = time.perf_counter() - started
    return row


def _e(x) -> str:
    return "–" if x is None else f"{x:.1e}"


def table(rows: list[dict]) -> str:
    out = ["| model | bodies → links, joints; convert [s] | g / M / ID rel. (PyBullet vs "
           "MuJoCo) | PD RMS [rad] | explained by | round trip g / M / ID, PD | scripted Reach "
           "MuJoCo / PyBullet | features without URDF equivalent (warnings) |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "refused" in r:
            why = r["refused"].replace(r["path"], Path(r["path"]).name)
            out.append(f"| {r['model']} | refused: {why} |" + " |" * 6)
            continue
        c, t, s = r["check"], r["round_trip"], r["scripted"]
        m = c["measured"]
        explained = "; ".join(c["explanations"]) or ("passes" if c["all_passed"] else
                                                     "**not explained**")
        out.append(
            f"| {r['model']} | {r['bodies']} → {r['links']}, {r['joints']}; "
            f"{r['convert_s']:.1f} | "
            f"{_e(m['gravity_rel'])} / {_e(m['mass_matrix_rel'])} / "
            f"{_e(m['inverse_dynamics_rel'])} | {_e(m['pd_rms_rad'])} | {explained} | "
            f"{_e(t.get('gravity_rel'))} / {_e(t.get('mass_matrix_rel'))} / "
            f"{_e(t.get('inverse_dynamics_rel'))}, {_e(t.get('pd_rms_rad'))} | "
            + " / ".join(f"{v:.0%}" if isinstance(v, float) else v for v in s.values()) + " | "
            + ", ".join(f"{k} ×{v}" if v > 1 else k for k, v in r["features"].items()) + " |")
    return "\n".join(out)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("names", nargs="*")
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--json", default="mjcf_models.json")
    parser.add_argument("--table", action="store_true", help="print the table of --json only")
    args = parser.parse_args()
    if args.table:
        rows = {r["model"]: r for r in json.loads(Path(args.json).read_text())}
        print(table([rows[n] for n in BY_NAME if n in rows]))
        return
    out = Path(args.json)
    # rows measured earlier are kept, so that one model can be measured again on its own
    rows = {r["model"]: r for r in json.loads(out.read_text())} if out.is_file() else {}
    for name in args.names or list(BY_NAME):
        rows[name] = measure(name, args.seeds)
        print(json.dumps(rows[name], default=str), file=sys.stderr, flush=True)
        out.write_text(json.dumps(list(rows.values()), indent=1, default=str))
    print(table([rows[n] for n in BY_NAME if n in rows]))


if __name__ == "__main__":
    main()

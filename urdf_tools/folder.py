"""`urdf-fix DIR/ -o OUT/`: every robot description in a folder, one job each, one table.

The robots are the `.urdf` and `.xacro` files under DIR (recursively, in path order); robot
`DIR/a/b.urdf` is written to `OUT/a_b/`, as `urdf-fix DIR/a/b.urdf -o OUT/a_b` would write it.
A robot whose input is bad (a defect only its author can fix, an unreadable file) is a row of
the table with its message, not the end of the sweep; a bug in urdf-fix fails the sweep
(physics_bridge.parallel reports the job). Exit code: 2 when a robot's input was bad, else 1
when a fixed robot still has errors, else 0.
"""

from __future__ import annotations

from pathlib import Path

from physics_bridge.errors import InvalidArgument, PhysicsBridgeError
from physics_bridge.exit_codes import EXIT_BAD_INPUT, EXIT_FINDINGS, EXIT_OK
from physics_bridge.parallel import Executor, run_jobs

__all__ = ["robot_files", "fix_folder", "fix_job", "format_table", "exit_code"]

SUFFIXES = (".urdf", ".xacro")
TIME_FIELDS = ("timings_s",)  # the only fields of a robot's report that record time


def robot_files(folder) -> list[Path]:
    folder = Path(folder)
    files = sorted(p for p in folder.rglob("*") if p.suffix in SUFFIXES and p.is_file())
    if not files:
        raise InvalidArgument(f"{folder}: no robot description (.urdf or .xacro) in this folder "
                              "or below it; give a folder of robots or one URDF file")
    return files


def output_name(folder: Path, path: Path) -> str:
    """OUT's subfolder for a robot: its path below DIR, suffixes dropped, '/' as '_'."""
    rel = path.relative_to(folder)
    stem = rel.name.split(".")[0] or rel.name
    return "_".join([*rel.parent.parts, stem])


def fix_job(job: dict) -> dict:
    """One robot (on any worker): urdf-fix's report of it, or the message of its bad input."""
    from .load import parse_package_args, parse_xacro_args
    from .pipeline import FatalFindings, FixOptions, fix, lint
    from .profiles import load_profile

    row = {"input": job["input"], "outdir": None if job["check"] else job["outdir"]}
    try:
        options = FixOptions(packages=parse_package_args(job["packages"]),
                             xacro_args=parse_xacro_args(job["xacro_args"]),
                             profile=load_profile(job["profile"]) if job["profile"] else None,
                             density=job["density"], decompose=job["decompose"],
                             picture=job["picture"])
        if job["check"]:
            report = lint(job["input"], options)
        else:
            report = fix(job["input"], job["outdir"], options, force=job["force"]).report
    except FatalFindings as exc:
        return dict(row, error=str(exc), report=exc.report.to_dict())
    except (PhysicsBridgeError, OSError) as exc:
        where = f"{exc.filename}: " if isinstance(exc, OSError) and exc.filename else ""
        message = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        return dict(row, error=where + message, report=None)
    return dict(row, error=None, report=report.to_dict())


def fix_folder(folder, outdir, *, check: bool = False, packages=(), xacro_args=(),
               profile: str | None = None, density: float = 1000.0, decompose: bool = False,
               force: bool = False, picture: bool = True, executor: Executor | None = None,
               show_progress: bool = False) -> list[dict]:
    """Fix (or, with check, lint) every robot under `folder`; rows in path order."""
    from physics_bridge.progress import progress

    folder = Path(folder)
    out = Path(outdir) if outdir else Path.cwd() / f"{folder.resolve().name}_fixed"
    files = robot_files(folder)
    jobs = [{"input": str(p), "outdir": str(out / output_name(folder, p)), "check": check,
             "packages": list(packages), "xacro_args": list(xacro_args), "profile": profile,
             "density": density, "decompose": decompose, "force": force, "picture": picture}
            for p in files]
    with progress(len(jobs), "urdf-fix", show_progress) as tick:
        return run_jobs(fix_job, jobs, executor, tick=tick,
                        describe=lambda j: j["input"]).results


def exit_code(rows) -> int:
    if any(r["error"] for r in rows):
        return EXIT_BAD_INPUT
    if any(r["report"]["summary"]["remaining_errors"] for r in rows):
        return EXIT_FINDINGS
    return EXIT_OK


def format_table(rows) -> str:
    """One line per robot: findings, fixes, what remains, where it went (or why it failed)."""
    lines = [f"{'robot':<32} {'findings':>8} {'errors':>6} {'fixed':>5} {'left':>4}  output"]
    for r in rows:
        name = Path(r["input"]).name
        if r["error"]:
            first = r["error"].splitlines()[0]
            lines.append(f"{name:<32} bad input: {first}")
            continue
        s = r["report"]["summary"]
        lines.append(f"{name:<32} {s['findings']:>8} {s.get('error', 0):>6} {s['fixed']:>5} "
                     f"{s['remaining_errors']:>4}  {r['outdir'] or '(--check: not written)'}")
    fixed = sum(1 for r in rows if not r["error"] and not r["report"]["summary"]["remaining_errors"])
    lines.append(f"{len(rows)} robots: {fixed} without errors, "
                 f"{sum(1 for r in rows if r['error'])} bad input, "
                 f"{len(rows) - fixed - sum(1 for r in rows if r['error'])} with errors left")
    return "\n".join(lines)

"""The urdf-fix pipeline as functions: load, check, repair, write URDF + MJCF, validate, report.

`lint` checks only; `fix` runs every stage and writes the output folder. Both raise
`FatalFindings` (a ModelLoadError) when the input has a defect no repair can fix, and
ModelLoadError on unreadable input; the CLI (`urdf_tools.cli`) turns them into exit code 2.
`Report.remaining` lists the errors left after repair (exit code 1); when no repair ran
(`lint`, or fatal findings) that is every error of the input.

An MJCF input is first converted to URDF from its compiled model
(`physics_bridge.model.mjcf_to_urdf`, into a temporary folder); what URDF cannot hold becomes
findings (MJCF_NO_URDF_EQUIVALENT), and elements URDF cannot express are refused
(MjcfConversionError, exit 2). The MJCF is the reference for the robot's physics, so the
inertia judgements (a placeholder tensor, an implausible mass) are reported as warnings, not
repaired, and a link whose geoms collide with nothing keeps no collision: the written URDF and
MJCF move and collide like the input. MJCF has no joint speed limit, so a velocity of 0 (URDF's
"no limit") is a note, not a defect.

The output folder is written through `physics_bridge.outputs.OutputFolder`: built in a
temporary folder, then moved into place file by file; an earlier urdf-fix output is refreshed
(only its own files), any other non-empty folder needs `force`, and inputs are never written.
"""

from __future__ import annotations

import contextlib
import logging
import re
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterator, Mapping

from physics_bridge.errors import ModelLoadError, PhysicsBridgeError
from physics_bridge.model.mjcf_to_urdf import ConversionOptions, MjcfConversion, convert_mjcf
from physics_bridge.model.mjcf_twin import mjcf_files
from physics_bridge.model.source import is_mjcf
from physics_bridge.outputs import OutputFolder

from .checks import CheckResult, Finding, check
from .load import LoadedURDF, load
from .mjcf import to_mjcf, write_urdf
from .profiles import Profile
from .repairs import JUDGED_INERTIA, RepairOptions, repair
from .report import Report, build_report, write_markdown
from .user_paths import naming_user_paths
from .validate import captured_output, validate

log = logging.getLogger(__name__)

__all__ = ["FixOptions", "FixResult", "FatalFindings", "lint", "fix", "safe_name"]


class FatalFindings(ModelLoadError):
    """The input has defects only its author can fix; `report` lists every finding."""

    def __init__(self, path, findings: tuple[Finding, ...], report: Report):
        self.findings, self.report = findings, replace(report, fatal=True)
        super().__init__(path, "; ".join(f.message for f in findings))
        # one line per defect, each naming the file, the line and the element
        self.text = "\n".join(f"{f.where(path)}: {f.message}" for f in findings)

    def __str__(self) -> str:
        return self.text


@dataclass(frozen=True)
class FixOptions:
    """How to read and repair the input. density in [kg/m³] for inertials from geometry."""

    packages: Mapping[str, str] = field(default_factory=dict)
    xacro_args: Mapping[str, str] = field(default_factory=dict)
    profile: Profile | None = None
    density: float = 1000.0
    decompose: bool = False
    progress: bool = False
    picture: bool = True   # draw picture.png (both engines, collision geometry, inertias)
    # for an MJCF input; the converter's dummy links carry 1e-9 kg because the URDF checks and
    # MuJoCo's URDF import (the MJCF is written through it) refuse massless moving links
    mjcf: ConversionOptions = ConversionOptions(dummy_mass=1e-9)

    def __post_init__(self):
        if not (self.density > 0 and self.density < float("inf")):
            raise ModelLoadError("--density", f"{self.density} is not a density",
                                 hint="Pass a value > 0 in kg/m³, e.g. --density 1000")


@dataclass(frozen=True)
class FixResult:
    """What `fix` wrote: the folder, the repaired URDF and MJCF, the report, and the picture
    (None when it was not drawn; report.md says why)."""

    outdir: Path
    urdf: Path
    mjcf: Path
    report: Report
    picture: Path | None = None


def safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name).strip(".") or "robot"


def _convert(path, options: FixOptions, workdir: Path, timings: dict) -> MjcfConversion:
    t0 = time.perf_counter()
    conversion = convert_mjcf(path, workdir, options=options.mjcf)
    timings["convert"] = time.perf_counter() - t0
    return conversion


def _as_reference(findings) -> tuple[Finding, ...]:
    """The URDF checks' findings judged against the MJCF they were converted from: what MuJoCo
    simulates is kept (repairs.KEPT_IN_REFERENCE), and what MJCF cannot state is a note."""
    def judged(f: Finding) -> Finding:
        if f.code in JUDGED_INERTIA:
            return replace(f, severity="warning",
                           message=f"{f.message}; kept: the MJCF simulates with these values")
        if f.code == "COLLISION_MISSING":
            return replace(f, severity="info", message="no geom of this body collides in the "
                           "MJCF (contype and conaffinity 0): kept without <collision>")
        if f.code == "VELOCITY_MISSING":
            return replace(f, severity="info", message="MJCF has no joint speed limit: velocity "
                           "0, URDF's 'no limit'")
        return f
    return tuple(judged(f) for f in findings)


def _inspect(path, options: FixOptions, timings: dict, conversion: MjcfConversion | None = None
             ) -> tuple[LoadedURDF, CheckResult]:
    t0 = time.perf_counter()
    if conversion is not None:
        path = conversion.urdf
    loaded = load(path, packages=options.packages, xacro_args=options.xacro_args)
    timings["load"] = time.perf_counter() - t0
    result = check(loaded)
    if conversion is not None:
        findings = tuple(u.finding() for u in conversion.unsupported)
        result = replace(result, findings=findings + _as_reference(result.findings))
    timings["check"] = time.perf_counter() - t0 - timings["load"]
    return loaded, result


def _conversion_output(conversion: MjcfConversion | None) -> dict:
    if conversion is None:
        return {}
    data = conversion.to_dict()
    return {"converted_from_mjcf": {k: data[k] for k in ("source", "root_link", "link_of_body",
                                                          "summary", "extras")}}


def lint(path, options: FixOptions | None = None) -> Report:
    """Check only; nothing is written (an MJCF is converted in a temporary folder). Raises
    FatalFindings (with the report) on fatal defects."""
    options = options or FixOptions()
    timings: dict = {}
    with tempfile.TemporaryDirectory(prefix="urdf-fix-") as work:
        conversion = _convert(path, options, Path(work), timings) if is_mjcf(path) else None
        loaded, result = _inspect(path, options, timings, conversion)
        source = loaded.path if conversion is None else conversion.source
        report = build_report(safe_name(loaded.name), source, result.findings, (),
                              outputs=_conversion_output(conversion), timings=timings,
                              packages=loaded.resolver.found)
        if result.fatal:
            raise FatalFindings(source, result.fatal, report)
    return report


def _picture(urdf_path: Path, loaded: LoadedURDF, changes, home, folder: Path,
             options: FixOptions, timings: dict):
    """(Picture or None, why not) for the repaired robot, drawn into `folder`. A machine
    without offscreen OpenGL still gets its repair: the reason goes into report.md."""
    if not options.picture:
        return None, "not drawn (--no-picture)"
    from .picture import PICTURE_FILE, draw_picture

    t0 = time.perf_counter()
    try:
        return draw_picture(urdf_path, folder / PICTURE_FILE, loaded.description,
                            [c.to_dict() for c in changes], home), ""
    except PhysicsBridgeError as exc:
        log.warning("no picture of the repaired robot: %s", exc)
        return None, str(exc)
    finally:
        timings["picture"] = time.perf_counter() - t0


@contextlib.contextmanager
def _staging(folder: OutputFolder, name: str, source) -> Iterator[Path]:
    """The folder to build the output in; on any failure it is discarded (the output folder
    stays as it was). Messages from within name the user's files, not the staging folder."""
    tmp = folder.stage()
    try:
        # the staged URDF is the input repaired: what is still wrong is fixed in the input
        with naming_user_paths(files={tmp / f"{name}.urdf": source},
                               folders={tmp: folder.path}):
            yield tmp
    except BaseException:
        folder.discard()
        raise


def fix(path, outdir=None, options: FixOptions | None = None, force: bool = False) -> FixResult:
    """Repair `path` (a URDF, xacro or MJCF file) and write `<robot>.urdf`, `<robot>.xml`,
    `meshes/`, `report.json`, `report.md` and `picture.png` into `outdir` (default
    ./<robot>_fixed/); the input is untouched. `force` allows a non-empty folder that is not
    an earlier urdf-fix output (nothing in it is deleted or replaced: a clash is refused)."""
    options = options or FixOptions()
    if not is_mjcf(path):
        return _fix(path, outdir, options, force, None)
    timings: dict = {}
    with tempfile.TemporaryDirectory(prefix="urdf-fix-") as work:
        conversion = _convert(path, options, Path(work), timings)
        return _fix(path, outdir, options, force, conversion, timings)


def _fix(path, outdir, options: FixOptions, force: bool, conversion: MjcfConversion | None,
         timings: dict | None = None) -> FixResult:
    timings = {} if timings is None else timings
    t0 = time.perf_counter()
    loaded, result = _inspect(path, options, timings, conversion)
    name = safe_name(loaded.name)
    source = loaded.path if conversion is None else conversion.source
    outdir = Path(outdir) if outdir else Path.cwd() / f"{name}_fixed"
    inputs = [loaded.path, *(m.path for m in loaded.meshes if m.exists)]
    if conversion is not None:  # the MJCF's own files, not the converted ones, are the inputs
        inputs = mjcf_files(conversion.source)
    folder = OutputFolder(outdir, "urdf-fix", inputs=inputs, force=force, what="-o")
    if result.fatal:
        raise FatalFindings(source, result.fatal,
                            build_report(name, source, result.findings, (), timings=timings,
                                         packages=loaded.resolver.found))
    t1 = time.perf_counter()
    repaired = repair(loaded, result, RepairOptions(density=options.density,
                                                    profile=options.profile,
                                                    decompose=options.decompose,
                                                    progress=options.progress,
                                                    reference=conversion is not None))
    timings["repair"] = time.perf_counter() - t1
    with _staging(folder, name, source) as tmp:
        t1 = time.perf_counter()
        urdf_path, moves = write_urdf(repaired, tmp, name)
        compile_output: list[str] = []
        try:
            with captured_output(compile_output):
                info = to_mjcf(urdf_path, tmp / f"{name}.xml", repaired.armature)
        except ValueError as exc:  # MuJoCo's compile errors
            raise ModelLoadError(source, f"MuJoCo rejects the repaired model: {exc}",
                                 hint="This defect has no automatic repair; fix it in the "
                                 "input") from None
        timings["write"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        validation = validate(urdf_path, info.path)
        timings["validate"] = time.perf_counter() - t1
        residual = check(load(urdf_path)).findings
        if conversion is not None:
            residual = _as_reference(residual)
        failed = [f for f in validation.findings if f.code == "ENGINE_LOAD_FAILED"]
        if failed:
            # name what is left to fix: the engines' own messages rarely say
            left = [f"{f.element}: {f.message}" for f in residual if f.severity == "error"]
            raise ModelLoadError(source, "the repaired model does not load ("
                                 + "; ".join(f.message for f in failed) + ")"
                                 + ("; it still has " + "; ".join(left) if left else ""),
                                 hint="Fix this defect in the input")
        picture, why_not = _picture(urdf_path, loaded, repaired.changes, info.home, tmp,
                                    options, timings)
        timings["total"] = time.perf_counter() - t0
        outputs = {"urdf": f"{name}.urdf", "mjcf": f"{name}.xml", "meshes": moves,
                   "report_md": "report.md", "picture": picture.path.name if picture else None,
                   "actuators": list(info.actuators), "end_effector_link": info.ee_link,
                   "excluded_pairs": [list(p) for p in info.excluded_pairs],
                   "equalities": info.equalities, "home": list(info.home),
                   **_conversion_output(conversion)}
        compile_findings = tuple(Finding("ENGINE_WARNING", "error", "mujoco-compile",
                                         f"engine warning: {line}", line)
                                 for line in compile_output)
        # what the exit code is about: the errors the written model still has, including a
        # repair refused because its result would have been implausible
        produced = repaired.findings + validation.findings + compile_findings
        remaining = tuple(f for f in residual + produced if f.severity == "error")
        report = build_report(name, source, result.findings + produced, repaired.changes,
                              residual, validation, outputs, timings, loaded.resolver.found,
                              remaining=remaining)
        report.write(tmp / "report.json")
        write_markdown(report, tmp / "report.md", picture, why_not)
        folder.commit(tmp)
    outdir = folder.path
    return FixResult(outdir, outdir / f"{name}.urdf", outdir / f"{name}.xml", report,
                     outdir / picture.path.name if picture else None)

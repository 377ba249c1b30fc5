"""The urdf-fix pipeline as functions: load, check, repair, write URDF + MJCF, validate, report.

`lint` checks only; `fix` runs every stage and writes the output folder. Both raise
`FatalFindings` (a ModelLoadError) when the input has a defect no repair can fix, and
ModelLoadError on unreadable input; the CLI (`urdf_tools.cli`) turns them into exit code 2.

An MJCF input is first converted to URDF from its compiled model
(`physics_bridge.model.mjcf_to_urdf`, into a temporary folder); what URDF cannot hold becomes
findings (MJCF_NO_URDF_EQUIVALENT), and elements URDF cannot express are refused
(MjcfConversionError, exit 2). The MJCF is the reference for the robot's physics, so the
inertia judgements (a placeholder tensor, an implausible mass) are reported, not repaired: the
written URDF and MJCF move like the input.
"""

from __future__ import annotations

import re
import shutil
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping

from physics_bridge.errors import ModelLoadError
from physics_bridge.model.mjcf_to_urdf import ConversionOptions, MjcfConversion, convert_mjcf
from physics_bridge.model.source import is_mjcf

from .checks import CheckResult, Finding, check
from .load import LoadedURDF, load
from .mjcf import to_mjcf, write_urdf
from .profiles import Profile
from .repairs import JUDGED_INERTIA, RepairOptions, repair
from .report import Report, build_report
from .validate import captured_output, validate

__all__ = ["FixOptions", "FixResult", "FatalFindings", "lint", "fix", "safe_name"]


class FatalFindings(ModelLoadError):
    """The input has defects only its author can fix; `report` lists every finding."""

    def __init__(self, path, findings: tuple[Finding, ...], report: Report):
        self.findings, self.report = findings, report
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
    # for an MJCF input; the converter's dummy links carry 1e-9 kg because the URDF checks and
    # MuJoCo's URDF import (the MJCF is written through it) refuse massless moving links
    mjcf: ConversionOptions = ConversionOptions(dummy_mass=1e-9)

    def __post_init__(self):
        if not (self.density > 0 and self.density < float("inf")):
            raise ModelLoadError("--density", f"{self.density} is not a density",
                                 hint="Pass a value > 0 in kg/m³, e.g. --density 1000")


@dataclass(frozen=True)
class FixResult:
    """What `fix` wrote: the folder, the repaired URDF and MJCF, and the report."""

    outdir: Path
    urdf: Path
    mjcf: Path
    report: Report


# a line of this project's own logging (the CLI's format), caught with the engine's output
_OWN_LOG = re.compile(r"(DEBUG|INFO|WARNING|ERROR|CRITICAL) "
                      r"(physics_bridge|urdf_tools|envs|training|sim2real|commands)[.\w]*: ")


def safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name).strip(".") or "robot"


def _convert(path, options: FixOptions, workdir: Path, timings: dict) -> MjcfConversion:
    t0 = time.perf_counter()
    conversion = convert_mjcf(path, workdir, options=options.mjcf)
    timings["convert"] = time.perf_counter() - t0
    return conversion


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
        # MuJoCo simulates the MJCF with these inertials: they are kept, so not errors here
        judged = tuple(replace(f, severity="warning", message=f"{f.message}; kept: the MJCF "
                               "simulates with these values") if f.code in JUDGED_INERTIA
                       else f for f in result.findings)
        result = replace(result, findings=findings + judged)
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


def _replace_dir(tmp: Path, outdir: Path) -> None:
    """Move the finished temp folder into place; an old output is replaced only if it is ours."""
    if outdir.exists():
        if not (outdir / "report.json").is_file():
            raise ModelLoadError(outdir, "output folder exists and is not a urdf-fix output",
                                 hint="Choose another -o OUTDIR or remove it")
        backup = outdir.with_name(outdir.name + f".old-{time.time_ns()}")
        outdir.rename(backup)
        tmp.rename(outdir)
        shutil.rmtree(backup, ignore_errors=True)
    else:
        tmp.rename(outdir)


def fix(path, outdir=None, options: FixOptions | None = None) -> FixResult:
    """Repair `path` (a URDF, xacro or MJCF file) and write `<robot>.urdf`, `<robot>.xml`,
    `meshes/` and `report.json` into `outdir` (default ./<robot>_fixed/), through a temporary
    folder; the input is untouched."""
    options = options or FixOptions()
    if not is_mjcf(path):
        return _fix(path, outdir, options, None)
    timings: dict = {}
    with tempfile.TemporaryDirectory(prefix="urdf-fix-") as work:
        conversion = _convert(path, options, Path(work), timings)
        return _fix(path, outdir, options, conversion, timings)


def _fix(path, outdir, options: FixOptions, conversion: MjcfConversion | None,
         timings: dict | None = None) -> FixResult:
    timings = {} if timings is None else timings
    t0 = time.perf_counter()
    loaded, result = _inspect(path, options, timings, conversion)
    name = safe_name(loaded.name)
    source = loaded.path if conversion is None else conversion.source
    if result.fatal:
        raise FatalFindings(source, result.fatal,
                            build_report(name, source, result.findings, (), timings=timings,
                                         packages=loaded.resolver.found))
    t1 = time.perf_counter()
    repaired = repair(loaded, result, RepairOptions(density=options.density,
                                                    profile=options.profile,
                                                    decompose=options.decompose,
                                                    progress=options.progress,
                                                    keep_inertials=conversion is not None))
    timings["repair"] = time.perf_counter() - t1
    outdir = (Path(outdir) if outdir else Path.cwd() / f"{name}_fixed").resolve()
    if Path(source).is_relative_to(outdir):
        raise ModelLoadError(outdir, "the output folder contains the input",
                             hint="Choose another -o OUTDIR")
    outdir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.tmp", dir=outdir.parent))
    try:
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
        failed = [f for f in validation.findings if f.code == "ENGINE_LOAD_FAILED"]
        if failed:
            raise ModelLoadError(source, "the repaired model does not load: "
                                 + "; ".join(f.message for f in failed),
                                 hint="Fix this defect in the input")
        residual = check(load(urdf_path)).findings
        timings["total"] = time.perf_counter() - t0
        outputs = {"urdf": f"{name}.urdf", "mjcf": f"{name}.xml", "meshes": moves,
                   "actuators": list(info.actuators), "end_effector_link": info.ee_link,
                   "excluded_pairs": [list(p) for p in info.excluded_pairs],
                   "equalities": info.equalities, "home": list(info.home),
                   **_conversion_output(conversion)}
        compile_findings = tuple(Finding("ENGINE_WARNING", "error", "mujoco-compile",
                                         f"engine warning: {line}", line)
                                 for line in compile_output if not _OWN_LOG.match(line))
        report = build_report(name, source,
                              result.findings + validation.findings + compile_findings,
                              repaired.changes, residual, validation, outputs, timings,
                              loaded.resolver.found)
        report.write(tmp / "report.json")
        _replace_dir(tmp, outdir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return FixResult(outdir, outdir / f"{name}.urdf", outdir / f"{name}.xml", report)

"""Report stage: a JSON document with every finding and change, the same as Markdown beside the
picture of the repaired robot, and a terminal summary."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


__all__ = ["Report", "build_report", "print_summary", "summary_line", "write_markdown"]


@dataclass(frozen=True)
class Report:
    robot: str
    input: str
    findings: tuple[dict, ...]
    changes: tuple[dict, ...]
    validation: dict | None = None
    outputs: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    # package name -> {"folder", "rule"}: where each package:// package was found, and how
    packages: dict = field(default_factory=dict)
    # the findings of severity error that the written model still has (exit code 1)
    remaining: tuple[dict, ...] = ()
    # a defect no repair can fix stopped the run (exit 2, not 1)
    fatal: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {"robot": self.robot, "input": self.input, "findings": list(self.findings),
                "changes": list(self.changes), "validation": self.validation,
                "outputs": self.outputs, "timings_s": self.timings,
                "packages": self.packages, "remaining_errors": list(self.remaining),
                "summary": self.summary()}

    def summary(self) -> dict:
        counts = {}
        for f in self.findings:
            counts[f["severity"]] = counts.get(f["severity"], 0) + 1
        fixed = sum(1 for f in self.findings if f.get("fixed"))
        return {"findings": len(self.findings), **counts, "fixed": fixed,
                "changes": len(self.changes), "remaining_errors": len(self.remaining)}

    def write(self, path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        return path


def _key(code: str, element: str) -> tuple[str, str]:
    return code, element.split("/")[0]


def build_report(robot: str, input_path, findings, changes, residual=None, validation=None,
                 outputs=None, timings=None, packages=None, remaining=None) -> Report:
    """Findings get `fixed` (a change addresses them and the re-check no longer reports them).

    `remaining` is the errors the written model still has; None means no repair ran (--check,
    or a defect only the author can fix), so every finding of severity error remains: a CI
    script reading `remaining_errors` must not see a broken file as clean."""
    if remaining is None:
        remaining = tuple(f for f in findings if f.severity == "error")
    changed = {_key(c.code, c.element) for c in changes}
    still = {_key(f.code, f.element) for f in (residual or ())}
    rows = []
    for f in findings:
        row = f.to_dict()
        k = _key(f.code, f.element)
        if residual is not None:
            row["fixed"] = k in changed and k not in still
        rows.append(row)
    return Report(robot, str(input_path), tuple(rows), tuple(c.to_dict() for c in changes),
                  validation.to_dict() if validation is not None else None, outputs or {},
                  timings or {}, {n: loc.to_dict() for n, loc in (packages or {}).items()},
                  tuple(f.to_dict() for f in remaining))


def print_summary(report: Report, console=None, verbose: bool = False) -> None:
    """A readable table of findings (and changes with -v) on the terminal."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table
    console = console or Console(stderr=False, highlight=False)
    colors = {"error": "red", "warning": "yellow", "info": "cyan"}
    table = Table(title=f"urdf-fix: {report.robot}", show_lines=False)
    for col in ("severity", "code", "element", "line", "fixed", "message"):
        table.add_column(col, overflow="fold")
    for f in report.findings:
        if f["severity"] == "info" and not verbose:
            continue
        fixed = f.get("fixed")
        # escaped: rich reads `link[a]` as markup and would print `link`
        table.add_row(f"[{colors[f['severity']]}]{f['severity']}[/]", f["code"],
                      escape(f["element"]), str(f["line"] or ""),
                      "" if fixed is None else ("yes" if fixed else "no"), escape(f["message"]))
    console.print(table)
    for name, where in report.packages.items():
        console.print(escape(f"package://{name} -> {where['folder'] or 'not found'} "
                             f"({where['rule']})"))
    if verbose and report.changes:
        ct = Table(title="changes")
        for col in ("code", "element", "action"):
            ct.add_column(col, overflow="fold")
        for c in report.changes:
            ct.add_row(c["code"], escape(c["element"]), escape(c["action"]))
        console.print(ct)
    console.print(escape(summary_line(report)))


def summary_line(report: Report) -> str:
    """One line: finding counts, what was fixed, the engines' verdict, what remains."""
    s = report.summary()
    line = (f"{report.robot}: {s['findings']} findings ({s.get('error', 0)} errors, "
            f"{s.get('warning', 0)} warnings, {s.get('info', 0)} info), {s['fixed']} fixed, "
            f"{s['changes']} changes")
    v = report.validation
    if v:
        line += (f"; MuJoCo {'ok' if v['mujoco_urdf_ok'] and v['mujoco_mjcf_ok'] else 'FAILED'}, "
                 f"PyBullet {'ok' if v['pybullet_ok'] else 'FAILED'}, "
                 f"{len(v['warnings'])} engine warnings, max mass gap "
                 f"{v['max_mass_error_kg']:.2g} kg, max gravity-torque gap "
                 f"{v['gravity_torque_max_error_Nm']:.2g} N·m")
    if report.remaining:
        n = len(report.remaining)
        line += (f"; {n} error{'s' if n > 1 else ''} remain{'' if n > 1 else 's'} "
                 f"{'(exit 2: fix the input)' if report.fatal else '(exit 1)'}")
    return line


def _value(v) -> str:
    """A change's before/after value, short enough for a table cell."""
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(_value(x) for x in v) + ")"
    if isinstance(v, dict):
        return ", ".join(f"{k} {_value(x)}" for k, x in v.items())
    return str(v)


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def write_markdown(report: Report, path, picture=None, picture_note: str = "") -> Path:
    """report.md: the summary, the picture of the repaired robot (a `urdf_tools.picture.Picture`,
    or None with `picture_note` saying why), the change list and the findings."""
    lines = [f"# urdf-fix: {report.robot}", "", f"Input: `{report.input}`", "",
             summary_line(report), ""]
    if picture is not None:
        lines += [f"![{report.robot} in {' and '.join(picture.backends)}]({picture.path.name})",
                  "", "Rows: " + "; ".join(picture.rows) + ". Each link has one colour in "
                  "every row; the ellipsoids are the uniform solids with the link's mass and "
                  "inertia.", ""]
        if picture.ellipsoids:
            lines += ["| link | ellipsoid semi-axes before [m] | after [m] |", "|---|---|---|"]
            for link, axes in picture.ellipsoids.items():
                before, after = axes.get("before"), axes.get("after")
                none = "none (massless or not physical)"
                lines.append(f"| {link} | {_value(before) if before else none} | "
                             f"{_value(after) if after else none} |")
            lines.append("")
    elif picture_note:
        lines += [f"No picture: {picture_note}", ""]
    lines += [f"## Changes ({len(report.changes)})", ""]
    if report.changes:
        lines += ["| code | element | action | before | after |", "|---|---|---|---|---|"]
        lines += [f"| {c['code']} | {_cell(c['element'])} | {_cell(c['action'])} | "
                  f"{_cell(_value(c['before']))} | {_cell(_value(c['after']))} |"
                  for c in report.changes]
    else:
        lines.append("None.")
    lines += ["", f"## Findings ({len(report.findings)})", "",
              "| severity | code | element | line | fixed | message |", "|---|---|---|---|---|---|"]
    for f in report.findings:
        fixed = f.get("fixed")
        lines.append(f"| {f['severity']} | {f['code']} | {_cell(f['element'])} | "
                     f"{f['line'] or ''} | {'' if fixed is None else ('yes' if fixed else 'no')} "
                     f"| {_cell(f['message'])} |")
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path

"""Markdown or HTML report of a diagnosis, with PNG plots (matplotlib, Agg backend)."""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from .diagnose import PHASES, Diagnosis

PHASE_COLOURS = {"near_torque_limit": "#d62728", "velocity_reversal": "#9467bd",
                 "high_acceleration": "#ff7f0e", "high_speed": "#1f77b4", "static": "#7f7f7f"}


def _plots(d: Diagnosis, folder: Path, stem: str) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = d.series
    t, r, ra, lab, names = s["t"], s["residual"], s["residual_after"], s["labels"], s["names"]
    n = len(names)
    fig, axes = plt.subplots(n, 1, figsize=(10, 1.6 * n + 1), sharex=True, squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        for phase, colour in PHASE_COLOURS.items():
            mask = lab[:, j] == PHASES.index(phase)
            if mask.any():
                ax.fill_between(t, 0, 1, where=mask, color=colour, alpha=0.15, step="mid",
                                transform=ax.get_xaxis_transform(), linewidth=0)
        ax.plot(t, r[:, j], lw=0.8, color="k", label="before")
        ax.plot(t, ra[:, j], lw=0.8, color="tab:green", label="after findings")
        ax.axvline(s["split"], color="k", ls="--", lw=0.7)
        ax.set_ylabel(f"{names[j]}\n[N·m]", fontsize=7)
    axes[0, 0].legend(loc="upper right", fontsize=7)
    handles = [plt.Rectangle((0, 0), 1, 1, color=c, alpha=0.3) for c in PHASE_COLOURS.values()]
    fig.legend(handles, list(PHASE_COLOURS), loc="lower center", ncol=5, fontsize=7)
    axes[-1, 0].set_xlabel("time [s] (dashed: start of the held-out tail)")
    fig.suptitle("torque residual per joint, phases shaded")
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    p1, p2 = (folder / name for name in plot_names(stem))
    fig.savefig(p1, dpi=90, metadata={"Software": SOFTWARE})
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 3))
    x = np.arange(n)
    ax.bar(x - 0.2, [d.gap["per_joint"][k] for k in names], 0.4, label="before")
    ax.bar(x + 0.2, [d.gap["per_joint_after"][k] for k in names], 0.4, label="after")
    ax.set_xticks(x, names, rotation=30, fontsize=7)
    ax.set_ylabel("held-out RMS residual [N·m]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(p2, dpi=90, metadata={"Software": SOFTWARE})
    plt.close(fig)
    return [p1, p2]


def _params(p: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in p.items())


def summary_lines(d: Diagnosis) -> list[str]:
    g = d.gap
    lines = [(f"gap ({g['metric']}): {g['total']:.4g} N·m -> {g['total_after']:.4g} N·m after "
              f"{len(d.findings)} finding(s); unexplained {d.unexplained:.0%}")]
    for w in d.where[:5]:
        lines.append(f"  where: {w['joint']} during {w['phase']}: {w['share']:.0%} of the residual")
    if not d.findings and d.misfit:  # a gap is there, and nothing physical explains it
        lines.append("findings: none that is physical (see the warning on the unexplained gap)")
    elif not d.findings:
        lines.append("findings: none (no unmodelled effect is significant)")
    grouped = {(grp["effect"], j): grp for grp in d.groups for j in grp["joints"]}
    shown, i = set(), 0
    for f in d.findings:
        group = grouped.get((f["effect"], f["joint"]))
        if group is not None and group["label"] in shown:
            continue
        i += 1
        if group is not None:
            shown.add(group["label"])
            members = [x for x in d.findings if x["effect"] == f["effect"]
                       and x["joint"] in group["joints"]]
            lines.append(f"{i}. {group['label']}: " + "; ".join(
                f"{x['joint']}: {_params(x['params'])} ({x['reduction']:.0%} less)"
                for x in members))
            continue
        loc = f["link"] if f["effect"] in ("link_mass_error", "payload_mass") \
            else (f["joint"] or "all joints")
        lines.append(f"{i}. {f['effect']} at {loc}: {_params(f['params'])}; held-out gap "
                     f"{f['gap_before']:.4g} -> {f['gap_after']:.4g} N·m "
                     f"({f['reduction']:.0%} less)")
        for c in f.get("competing", []):
            where = c["link"] or c["joint"] or "all joints"
            lines.append(f"   competing: {c['effect']} at {where}: {_params(c['params'])} "
                         f"({c['reduction']:.0%} less, {c['gain_ratio']:.0%} of the gain)")
    for w in d.warnings:
        lines.append(f"warning: {w}")
    return lines


def plot_names(stem: str) -> tuple[str, str]:
    """The PNGs a report `<stem>.md` (or .html) writes beside itself: residual, gap."""
    return f"{stem}_residual.png", f"{stem}_gap.png"


# the PNG text chunk the plots carry: how a later run knows a plot beside a report is its own
SOFTWARE = "physics-bridge diagnose"


def is_own_plot(path) -> bool:
    """A PNG this module wrote (its Software chunk says so)."""
    from PIL import Image

    try:
        with Image.open(path) as image:
            return image.info.get("Software") == SOFTWARE
    except Exception:  # not an image, or unreadable: not ours either way
        return False


def write_report(d: Diagnosis, path) -> Path:
    """Write `path` (.md or .html) and its PNG plots beside it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plots = _plots(d, path.parent, path.stem)
    lines = summary_lines(d)
    table = ["| # | effect | joint | link | params | gap before | gap after | reduction |",
             "|---|---|---|---|---|---|---|---|"]
    for i, f in enumerate(d.findings, 1):
        table.append(f"| {i} | {f['effect']} | {f['joint']} | {f['link']} | {f['params']} | "
                     f"{f['gap_before']:.4g} | {f['gap_after']:.4g} | {f['reduction']:.0%} |")
    if path.suffix.lower() in (".html", ".htm"):
        body = "".join(f"<li>{html.escape(x)}</li>" for x in lines)
        rows = "".join("<tr>" + "".join(f"<td>{html.escape(c.strip())}</td>"
                                        for c in row.strip("|").split("|")) + "</tr>"
                       for row in table[2:])
        imgs = "".join(f'<p><img src="{p.name}"></p>' for p in plots)
        path.write_text(f"<html><body><h1>Sim-to-real gap diagnosis</h1><ul>{body}</ul>"
                        f"<table border=1><tr><th>#</th><th>effect</th><th>joint</th>"
                        f"<th>link</th><th>params</th><th>before</th><th>after</th>"
                        f"<th>reduction</th></tr>{rows}</table>{imgs}</body></html>")
    else:
        md = ["# Sim-to-real gap diagnosis", "", *[f"- {x.strip()}" for x in lines], "",
              "Phases: near_torque_limit (|tau| within 15% of its peak or 10% of the effort "
              "limit), velocity_reversal, high_acceleration and high_speed (above 60% of the "
              "joint's peak), static (every joint still), cruise (the rest).", "", *table, "",
              *[f"![{p.stem}]({p.name})" for p in plots], ""]
        path.write_text("\n".join(md))
    return path

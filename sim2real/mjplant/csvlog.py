"""The plant's CSV export: `time`, then `<joint>.q`, `.dq`, `.tau`, `.q_des`, `.dq_des`, written
with a fixed number of decimals, as a logging tool exporting to a spreadsheet would."""

from __future__ import annotations

from pathlib import Path

import numpy as np

COLUMNS = ("q", "dq", "tau", "q_des", "dq_des")


def write_csv(path, log: dict, decimals: int = 4, comments=()) -> Path:
    """Write `log` (time (N,), joints, and (N, n) arrays per column kind) to `path`."""
    path = Path(path)
    header, cols, fmts = ["time"], [log["time"]], ["%.6f"]
    for i, joint in enumerate(log["joints"]):
        for kind in COLUMNS:
            header.append(f"{joint}.{kind}")
            cols.append(log[kind][:, i])
            fmts.append(f"%.{decimals}f")
    with path.open("w", newline="") as fh:
        for c in comments:
            fh.write(f"# {c}\n")
        fh.write(",".join(header) + "\n")
        np.savetxt(fh, np.column_stack(cols), delimiter=",", fmt=fmts)
    return path

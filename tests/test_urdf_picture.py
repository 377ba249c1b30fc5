"""urdf-fix's picture.png and report.md: the repaired robot in both engines, its collision
geometry and, for inertia repairs, the inertia ellipsoids before and after."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.conftest import need_two_backends
from urdf_tools.cli import main
from urdf_tools.picture import PANEL

FIX = Path(__file__).parent / "fixtures" / "urdf"
ROW = 22 + PANEL[1]  # a panel's title bar and image [px]


def _rows(image: np.ndarray, n: int) -> list[np.ndarray]:
    """The image panels of the left column, row by row (title bars and gaps cut off)."""
    return [image[k * (ROW + 4) + 22:k * (ROW + 4) + ROW, :PANEL[0]] for k in range(n)]


def test_placeholder_inertia_is_drawn_before_and_after(tmp_path, capsys):
    need_two_backends()
    out = tmp_path / "o"
    assert main([str(FIX / "placeholder_inertia.urdf"), "-o", str(out), "--json"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["outputs"]["picture"] == "picture.png"
    image = np.asarray(Image.open(out / "picture.png").convert("RGB"))
    # three rows (collision, before, after) of two engines
    assert image.shape == (3 * ROW + 2 * 4, 2 * PANEL[0] + 4, 3)
    collision, before, after = _rows(image, 3)
    assert collision.std() > 20

    def strong(panel):  # ellipsoid pixels; the robot behind them is faded to >= 153
        return int((panel.min(axis=2) < 140).sum())

    # link2's 0.1 kg·m² placeholder on 1 kg is a 0.5 m ball, its box a 0.13 m ellipsoid; the
    # before row is framed wider, so compare areas relative to the framing's scale loosely
    assert strong(before) > 3 * strong(after) > 0
    md = (out / "report.md").read_text()
    assert "![" in md and "(picture.png)" in md
    # before: a 0.5 m ball; after: the 0.06 x 0.06 x 0.2 m box's ellipsoid, sqrt(5/12) of it
    row = next(line for line in md.splitlines() if line.startswith("| link2 |"))
    before, after = (np.array([float(v) for v in cell.strip(" ()").split(",")])
                     for cell in row.split("|")[2:4])
    assert before == pytest.approx([0.5] * 3, rel=1e-3)
    assert sorted(after) == pytest.approx(np.sqrt(5 / 12) * np.array([0.06, 0.06, 0.2]),
                                          rel=1e-3)
    for change in report["changes"]:
        assert change["code"] in md


@pytest.mark.parametrize("name", ["no_collision", "mimic", "missing_inertial", "two_roots"])
def test_odd_fixtures_still_get_a_picture_or_a_reason(name, tmp_path, capsys):
    """Robots without collision geometry, with mimic joints or inferred inertials: the repair
    succeeds and report.md either shows the picture or says why there is none."""
    need_two_backends()
    out = tmp_path / "o"
    rc = main([str(FIX / f"{name}.urdf"), "-o", str(out)])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if rc == 2:  # a defect no repair fixes: nothing written
        assert not out.exists()
        return
    assert rc == 0
    md = (out / "report.md").read_text()
    picture = json.loads((out / "report.json").read_text())["outputs"]["picture"]
    if picture:
        assert (out / picture).is_file() and f"({picture})" in md
    else:
        assert "No picture:" in md


def test_no_picture_says_so_and_triangle_before_has_no_ellipsoid(tmp_path, capsys):
    out = tmp_path / "o"
    assert main([str(FIX / "triangle.urdf"), "-o", str(out), "--no-picture"]) == 0
    assert not (out / "picture.png").exists()
    assert "No picture: not drawn (--no-picture)" in (out / "report.md").read_text()
    need_two_backends()
    out2 = tmp_path / "o2"
    assert main([str(FIX / "triangle.urdf"), "-o", str(out2)]) == 0
    md = (out2 / "report.md").read_text()
    # a tensor that breaks A + B >= C has no solid body, hence no "before" ellipsoid
    assert "none (massless or not physical)" in md
    assert json.loads((out2 / "report.json").read_text())["outputs"]["picture"] == "picture.png"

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
    assert "| link2 | (0.5, 0.5, 0.5) |" in md
    for change in report["changes"]:
        assert change["code"] in md


def test_ellipsoid_after_repair_is_the_collision_box():
    need_two_backends()
    from urdf_tools.load import load
    from urdf_tools.pipeline import FixOptions, fix

    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        result = fix(FIX / "placeholder_inertia.urdf", Path(tmp) / "o",
                     FixOptions(picture=False))
        from urdf_tools.picture import draw_picture

        pic = draw_picture(result.urdf, Path(tmp) / "p.png",
                           load(FIX / "placeholder_inertia.urdf").description,
                           result.report.changes)
    axes = pic.ellipsoids["link2"]
    assert np.allclose(axes["before"], [0.5] * 3)
    assert sorted(axes["after"]) == pytest.approx(np.sqrt(5 / 12) * np.array([0.06, 0.06, 0.2]),
                                                  rel=1e-3)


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

"""Inertia tensors: validity tests, the nearest valid tensor, and inertials from geometry.

All tensors are 3x3 in [kg·m²] about the centre of mass, expressed in the inertial frame.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from ..errors import InvalidArgument, ModelLoadError

log = logging.getLogger(__name__)

__all__ = ["Inertial", "principal_moments", "triangle_margin", "is_valid_inertia",
           "nearest_valid_inertia", "geometry_inertial", "load_mesh"]

# Relative slack kept on the triangle inequality after a repair, so that both engines, which
# re-diagonalise the written (rounded) tensor, still see a valid one.
TRIANGLE_SLACK = 1e-4
MIN_MOMENT = 1e-9  # [kg·m²]


@dataclass(frozen=True)
class Inertial:
    """Mass [kg], centre of mass [m] in the link frame, inertia [kg·m²] about the COM, link axes."""

    mass: float
    com: tuple[float, float, float]
    tensor: tuple[tuple[float, float, float], ...]

    def __post_init__(self):
        if not np.isfinite(self.mass) or self.mass < 0:
            raise InvalidArgument(f"mass must be finite and >= 0 kg, got {self.mass}")

    @property
    def matrix(self) -> np.ndarray:
        return np.array(self.tensor, dtype=float)


def principal_moments(tensor) -> np.ndarray:
    """Sorted eigenvalues of the symmetric part of the tensor."""
    t = np.asarray(tensor, dtype=float)
    return np.linalg.eigvalsh(0.5 * (t + t.T))


def is_physical(mass: float, tensor) -> bool:
    """A mass >= 0 and a tensor that is positive semi-definite with principal moments meeting
    the triangle inequality (A + B >= C); both engines mishandle anything else."""
    moments = principal_moments(tensor)
    tol = 1e-9 * max(1e-12, float(np.abs(moments).max()))
    return mass >= 0 and moments[0] >= -tol and moments[0] + moments[1] >= moments[2] - tol


def triangle_margin(moments) -> float:
    """min(A + B - C) over the principal moments; negative means the inequality fails."""
    a, b, c = np.sort(np.asarray(moments, dtype=float))
    return float(a + b - c)


def is_valid_inertia(tensor, rel_tol: float = 0.0) -> bool:
    d = principal_moments(tensor)
    return bool(d[0] > 0 and triangle_margin(d) >= -rel_tol * d.sum())


def nearest_valid_inertia(tensor, slack: float = TRIANGLE_SLACK) -> np.ndarray:
    """The valid tensor closest in Frobenius norm that keeps the principal axes.

    With the eigenvectors fixed, the Frobenius distance is the Euclidean distance between the
    principal moments, so this is a 3-variable least-squares problem under linear constraints:
    d_i >= eps and d_i + d_j >= (1 + slack) d_k. It is not an isotropic average.
    """
    t = np.asarray(tensor, dtype=float)
    t = 0.5 * (t + t.T)
    d, vecs = np.linalg.eigh(t)
    scale = max(float(np.abs(d).max()), MIN_MOMENT)
    x0 = d / scale
    eps = MIN_MOMENT / scale
    k = 1.0 + slack
    cons = [{"type": "ineq", "fun": (lambda x, i=i, j=j, m=m: x[i] + x[j] - k * x[m])}
            for i, j, m in ((0, 1, 2), (0, 2, 1), (1, 2, 0))]
    bounds = [(eps, None)] * 3
    start = np.clip(x0, eps, None)
    if triangle_margin(start) < 0:
        start = np.full(3, max(start.mean(), eps))
    res = minimize(lambda x: float(np.sum((x - x0) ** 2)), start, jac=lambda x: 2 * (x - x0),
                   bounds=bounds, constraints=cons, method="SLSQP",
                   options={"ftol": 1e-14, "maxiter": 200})
    x = res.x if res.success else start
    x = np.clip(x, eps, None)
    fixed = (vecs * (x * scale)) @ vecs.T
    return 0.5 * (fixed + fixed.T)


# ---- inertials from geometry -------------------------------------------------------------

@lru_cache(maxsize=256)
def _load_mesh_cached(path: str, mtime: float):
    import trimesh
    kwargs = {"skip_materials": True} if path.lower().endswith(".obj") else {}
    mesh = trimesh.load(path, force="mesh", process=True, **kwargs)
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ModelLoadError(path, "the mesh holds no triangles",
                             hint="Re-export the mesh as STL or OBJ")
    return mesh


def load_mesh(path):
    """trimesh.Trimesh for a file, cached on (path, mtime)."""
    p = Path(path)
    return _load_mesh_cached(str(p), p.stat().st_mtime)


def _solid(mesh):
    """The mesh if it encloses a volume, else its convex hull (trimesh's volume is meaningless
    on an open surface)."""
    if mesh.is_volume and mesh.volume > 0:
        return mesh
    return mesh.convex_hull


def _primitive(kind: str, size) -> "object":
    import trimesh
    if kind == "box":
        return trimesh.creation.box(extents=size)
    if kind == "cylinder":
        radius, length = size
        return trimesh.creation.cylinder(radius=radius, height=length, sections=48)
    if kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=3, radius=size[0])
    raise InvalidArgument(f"unknown primitive {kind!r}; expected box, cylinder or sphere")


def geometry_solids(parts):
    """parts: iterable of (kind, data, 4x4 transform) with kind in mesh/box/cylinder/sphere; data
    is (path, scale) for meshes and the size tuple otherwise. Returns trimesh solids in the link
    frame."""
    solids = []
    for kind, data, transform in parts:
        if kind == "mesh":
            path, scale = data
            mesh = _solid(load_mesh(path)).copy()
            mesh.apply_scale(np.asarray(scale, dtype=float))
            if mesh.volume < 0:
                mesh.invert()
        else:
            mesh = _primitive(kind, data)
        mesh.apply_transform(transform)
        solids.append(mesh)
    return solids


def geometry_inertial(solids, mass: float | None = None, density: float = 1000.0) -> Inertial:
    """Inertial of the union of solids (overlaps counted twice), at `mass` if given, else at
    `density` [kg/m³]. Inertia is about the COM, in the link axes."""
    volumes = np.array([s.volume for s in solids])
    total = float(volumes.sum())
    if total <= 0:
        raise InvalidArgument("the geometry encloses no volume, so it gives no inertia")
    coms = np.array([s.center_mass for s in solids])
    com = (coms * volumes[:, None]).sum(0) / total
    tensor = np.zeros((3, 3))
    for s, v, c in zip(solids, volumes, coms):
        # trimesh's moment_inertia is about the part's own COM at density 1.
        r = c - com
        tensor += s.moment_inertia + v * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
    m = float(mass) if mass is not None else density * total
    tensor *= m / total
    return Inertial(m, tuple(float(x) for x in com), tuple(map(tuple, tensor.tolist())))

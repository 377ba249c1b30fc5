"""Validate stage: load the outputs in raw MuJoCo and raw PyBullet and compare the two.

Both engines print warnings on stdout from C code (PyBullet's "Bad inertia tensor properties")
or through Python warnings (MuJoCo's obj decoder); both are captured at the file-descriptor
level and any warning is a finding. Python's own log records are not engine output: while the
descriptors are captured, logging handlers write to the real terminal instead. Per-link mass, COM and principal moments are compared, and
so are gravity torques at sample poses: PyBullet's inverse dynamics at zero velocity and
acceleration against MuJoCo's bias force at zero velocity.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .checks import Finding

log = logging.getLogger(__name__)

__all__ = ["Validation", "LinkComparison", "validate", "captured_output"]

GRAVITY = (0.0, 0.0, -9.81)
MASS_TOL = 1e-6          # [kg] + relative
COM_TOL = 1e-5           # [m]
INERTIA_RTOL = 1e-4      # relative, on sorted principal moments
TORQUE_TOL = 1e-4        # [N·m] + the same relative
# PyBullet's dynamics queries take at most this many degrees of freedom and return wrong values
# beyond (the same limit as physics_bridge.backends.pybullet_.MAX_DOF, measured there)
PYBULLET_MAX_DOF = 128


@dataclass(frozen=True)
class LinkComparison:
    link: str
    mass_mujoco: float
    mass_pybullet: float
    com_error: float           # [m]
    inertia_error: float       # relative, max over sorted principal moments

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Validation:
    """What the engines made of the outputs. `findings` lists failures and mismatches."""

    mujoco_urdf_ok: bool
    mujoco_mjcf_ok: bool
    pybullet_ok: bool
    warnings: tuple[str, ...]
    links: tuple[LinkComparison, ...]
    gravity_torque_max_error: float       # [N·m] over all poses and joints
    poses: int
    findings: tuple[Finding, ...] = field(default=())

    @property
    def ok(self) -> bool:
        return not self.findings

    def to_dict(self) -> dict:
        return {"mujoco_urdf_ok": self.mujoco_urdf_ok, "mujoco_mjcf_ok": self.mujoco_mjcf_ok,
                "pybullet_ok": self.pybullet_ok, "warnings": list(self.warnings),
                "max_mass_error_kg": max((abs(c.mass_mujoco - c.mass_pybullet)
                                          for c in self.links), default=0.0),
                "max_com_error_m": max((c.com_error for c in self.links), default=0.0),
                "max_inertia_rel_error": max((c.inertia_error for c in self.links), default=0.0),
                "gravity_torque_max_error_Nm": self.gravity_torque_max_error,
                "poses": self.poses, "links": [c.to_dict() for c in self.links],
                "findings": [f.to_dict() for f in self.findings]}


def _terminal_log_handlers(saved: dict[int, int]) -> list:
    """Point the logging handlers that write to fd 1 or 2 at the saved originals; returns
    (handler, old stream, new stream) to undo it. Without this, `-v` debug lines (OpenGL's
    loader, our own warnings) written during a capture were reported as engine warnings."""
    loggers = [logging.getLogger(), *(lg for lg in logging.Logger.manager.loggerDict.values()
                                      if isinstance(lg, logging.Logger))]
    moved = []
    streams: dict[int, object] = {}
    for logger in loggers:
        for handler in logger.handlers:
            if type(handler) is not logging.StreamHandler:
                continue
            try:
                fd = handler.stream.fileno()
            except (AttributeError, OSError, ValueError):
                continue
            if fd not in saved:
                continue
            if fd not in streams:
                streams[fd] = os.fdopen(os.dup(saved[fd]), "w", buffering=1)
            moved.append((handler, handler.setStream(streams[fd]), streams[fd]))
    return moved


@contextlib.contextmanager
def captured_output(sink: list):
    """Collect C-level stdout/stderr and Python warnings into `sink` (a list of strings)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    tmp = tempfile.TemporaryFile()
    caught: list = []
    moved = _terminal_log_handlers(saved)
    try:
        for fd in (1, 2):
            os.dup2(tmp.fileno(), fd)
        with warnings.catch_warnings(record=True) as recorded:
            warnings.simplefilter("always")
            try:
                yield
            finally:
                caught.extend(recorded)
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        for handler, old, new in moved:
            handler.setStream(old)
        for stream in {id(new): new for _h, _o, new in moved}.values():
            stream.close()
        tmp.seek(0)
        text = tmp.read().decode(errors="replace")
        tmp.close()
        sink.extend(line for line in text.splitlines() if line.strip()
                    and not line.startswith("pybullet build time"))
        sink.extend(str(w.message) for w in caught)


def _mujoco_load(path: Path, sink: list):
    import mujoco
    with captured_output(sink):
        return mujoco.MjModel.from_xml_path(str(path))


def _pybullet_load(path: Path, sink: list):
    import pybullet as p
    client = p.connect(p.DIRECT)
    try:
        with captured_output(sink):
            body = p.loadURDF(str(path), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                              physicsClientId=client)
    except Exception:
        p.disconnect(client)
        raise
    return p, client, body


def _sample_poses(model, n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    lo = np.where(model.jnt_limited, model.jnt_range[:, 0], -np.pi)
    hi = np.where(model.jnt_limited, model.jnt_range[:, 1], np.pi)
    slide = model.jnt_type == 2
    lo = np.where(slide & ~model.jnt_limited.astype(bool), -0.1, lo)
    hi = np.where(slide & ~model.jnt_limited.astype(bool), 0.1, hi)
    poses = [np.clip(np.zeros(model.njnt), lo, hi)]
    poses += [rng.uniform(lo, hi) for _ in range(n - 1)]
    return poses


def _compare(model, p, client, body, path, n_poses: int):
    import mujoco
    names = {p.getBodyInfo(body, physicsClientId=client)[0].decode(): -1}
    dof_joints = []
    for i in range(p.getNumJoints(body, physicsClientId=client)):
        info = p.getJointInfo(body, i, physicsClientId=client)
        names[info[12].decode()] = i
        if info[2] != p.JOINT_FIXED:
            dof_joints.append((info[1].decode(), i))
    # A fixed base reads as mass 0 in PyBullet; read the root's inertial from a floating copy
    # loaded without shapes (cheap).
    with captured_output([]):
        free_body = p.loadURDF(path,
                               useFixedBase=False, basePosition=[0, 0, 10],
                               flags=p.URDF_USE_INERTIA_FROM_FILE | p.URDF_IGNORE_VISUAL_SHAPES
                               | p.URDF_IGNORE_COLLISION_SHAPES, physicsClientId=client)
    links = []
    for link, index in names.items():
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link)
        if bid < 0:
            continue
        dyn = p.getDynamicsInfo(body if index >= 0 else free_body, index, physicsClientId=client)
        m_pb = float(dyn[0])
        m_mj = float(model.body_mass[bid])
        com_pb = np.array(dyn[3])
        com_mj = model.body_ipos[bid]
        i_pb = np.sort(np.array(dyn[2]))
        i_mj = np.sort(model.body_inertia[bid])
        scale = max(float(i_mj.max()), 1e-12)
        inertia_err = 0.0 if m_mj == 0 and m_pb == 0 else float(np.abs(i_pb - i_mj).max() / scale)
        com_err = 0.0 if m_mj == 0 and m_pb == 0 else float(np.linalg.norm(com_pb - com_mj))
        links.append(LinkComparison(link, m_mj, m_pb, com_err, inertia_err))
    # Gravity torques at sample poses.
    data = mujoco.MjData(model)
    model.opt.gravity[:] = GRAVITY
    p.setGravity(*GRAVITY, physicsClientId=client)
    worst = 0.0
    poses = _sample_poses(model, n_poses)
    for pose in poses:
        data.qpos[:] = 0
        for j in range(model.njnt):
            data.qpos[model.jnt_qposadr[j]] = pose[j]
        data.qvel[:] = 0
        mujoco.mj_forward(model, data)
        q = []
        for name, _i in dof_joints:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            q.append(float(data.qpos[model.jnt_qposadr[jid]]) if jid >= 0 else 0.0)
        if not q:
            break
        tau_pb = p.calculateInverseDynamics(body, q, [0.0] * len(q), [0.0] * len(q),
                                            physicsClientId=client)
        for (name, _i), t_pb in zip(dof_joints, tau_pb):
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                continue
            t_mj = float(data.qfrc_bias[model.jnt_dofadr[jid]])
            worst = max(worst, abs(t_mj - t_pb))
    return tuple(links), worst, len(poses)


def validate(urdf_path, xml_path=None, n_poses: int = 4) -> Validation:
    """Load the fixed URDF (and the MJCF) in both raw engines and compare their dynamics."""
    urdf_path = Path(urdf_path)
    findings: list[Finding] = []
    sink: list[str] = []
    mj_ok = mjcf_ok = pb_ok = False
    model = None
    try:
        model = _mujoco_load(urdf_path, sink)
        mj_ok = True
    except Exception as exc:
        findings.append(Finding("ENGINE_LOAD_FAILED", "error", "mujoco", f"MuJoCo cannot load "
                                f"{urdf_path.name}: {exc}", str(exc)))
    if xml_path is not None:
        try:
            _mujoco_load(Path(xml_path), sink)
            mjcf_ok = True
        except Exception as exc:
            findings.append(Finding("ENGINE_LOAD_FAILED", "error", "mujoco-mjcf", f"MuJoCo cannot "
                                    f"load {Path(xml_path).name}: {exc}", str(exc)))
    links, worst, poses = (), 0.0, 0
    loaded = None
    try:
        loaded = _pybullet_load(urdf_path, sink)
        pb_ok = True
    except Exception as exc:  # pybullet.error, and whatever its loader raises on a bad file
        findings.append(Finding("ENGINE_LOAD_FAILED", "error", "pybullet", f"PyBullet cannot "
                                f"load {urdf_path.name}: {exc}", str(exc)))
    if loaded is not None:
        # outside the except above: a failure here is ours, not a defect of the input
        p, client, body = loaded
        try:
            if model is not None:
                links, worst, poses = _compare(model, p, client, body, str(urdf_path), n_poses)
        finally:
            p.disconnect(client)
    beyond_pybullet = model is not None and model.nv > PYBULLET_MAX_DOF
    if beyond_pybullet:
        findings.append(Finding("ENGINE_LIMIT", "error", "joints", f"the model has {model.nv} "
                                f"degrees of freedom; PyBullet's dynamics queries handle at most "
                                f"{PYBULLET_MAX_DOF} and return wrong values beyond, so its "
                                "gravity torques cannot agree; use MuJoCo for this model",
                                model.nv))
    for line in sink:
        findings.append(Finding("ENGINE_WARNING", "error", "engine", f"engine warning: {line}",
                                line))
    for c in links:
        if abs(c.mass_mujoco - c.mass_pybullet) > MASS_TOL * (1 + c.mass_mujoco):
            findings.append(Finding("ENGINE_MISMATCH", "error", f"link[{c.link}]", f"mass "
                                    f"{c.mass_mujoco} kg in MuJoCo vs {c.mass_pybullet} kg in "
                                    "PyBullet", [c.mass_mujoco, c.mass_pybullet], name=c.link))
        if c.com_error > COM_TOL:
            findings.append(Finding("ENGINE_MISMATCH", "error", f"link[{c.link}]", f"COM differs "
                                    f"by {c.com_error:.3g} m between the engines", c.com_error,
                                    name=c.link))
        if c.inertia_error > INERTIA_RTOL:
            findings.append(Finding("ENGINE_MISMATCH", "error", f"link[{c.link}]", f"principal "
                                    f"moments differ by {c.inertia_error:.3g} (relative)",
                                    c.inertia_error, name=c.link))
    if worst > TORQUE_TOL * 10 and not beyond_pybullet:
        findings.append(Finding("ENGINE_MISMATCH", "error", "joints", f"gravity torques differ "
                                f"by up to {worst:.3g} N·m between the engines", worst))
    return Validation(mj_ok, mjcf_ok, pb_ok, tuple(sink), links, worst, poses, tuple(findings))

"""PyBullet adapter.

Each engine owns one DIRECT physics client, and every call names it, so engines in one process
never share state. The adapter undoes PyBullet's defaults that would make it disagree with the
URDF and with MuJoCo: inertias are taken from the file (`URDF_USE_INERTIA_FROM_FILE`), links
without an `<inertial>` get zero mass instead of 1 kg, the per-joint velocity motors are
switched off, and linear/angular damping is zeroed.

PyBullet's TORQUE_CONTROL lasts one stepSimulation and is not clamped, so this adapter steps in a
Python loop, re-applying the held torque or re-evaluating the PD law (and g(q) when asked) at
every physics step, clipped to the URDF effort.

PyBullet integrates joint damping explicitly (v' = v (1 - h d / M_eff)), which is unstable
whatever the controller once h d / M_eff >= 2, and is far off from 1; MuJoCo's Euler step
integrates it implicitly. On models where some joint reaches 1 at the engine's dt (xArm6/7
wrists, the Z1's gripper at 1 ms, the iiwa's wrist at 2 ms), the adapter integrates damping and
Coulomb friction itself, as MuJoCo does: it solves
(M + hD)(v' - v)/h = tau - b(q, v) - D v + friction, the friction a box constraint
|f_i| <= F_i (projected Gauss-Seidel), and applies the torque that makes PyBullet's own step
land on v'. That costs about three times PyBullet's step, so other models keep PyBullet's
native damping and the friction motor.
"""

from __future__ import annotations

import atexit
import logging
import os
import tempfile
import weakref
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as p

from ..engine import (DIVERGENCE_SPEED, EMULATED, GROUND, NATIVE, UNSUPPORTED, BasePhysicsEngine,
                      Capabilities, Contact, Feature, JointState, Pose)
from ..errors import ModelLoadError
from ..frames import wxyz, xyzw
from ..model import Inertial
from ..model.meshes import PYBULLET_FORMATS, with_readable_meshes
from ..model.urdf import root_link_first, write_inertial

log = logging.getLogger(__name__)

_TOLD_ARMATURE: set = set()  # (model file, joint, armature) already warned about
# PyBullet's dynamics queries (calculateInverseDynamics, calculateMassMatrix, calculateJacobian)
# take at most this many degrees of freedom (MAX_DEGREE_OF_FREEDOM in its shared-memory API) and
# silently return wrong values beyond: on a 140-joint chain gravity torques are off by 3.8 N·m.
MAX_DOF = 128
# h d / M_eff at or above which the adapter integrates damping itself. PyBullet's explicit
# update diverges at 2; already at 1 it removes a joint's whole velocity in one step where the
# implicit step keeps half of it, and the engines part (the iiwa's wrist at the tasks' 2 ms step:
# Reach observations 2.0e-3 apart with the bound at 2, 2e-8 at 1).
EXPLICIT_DAMPING_BOUND = 1.0
STABILITY_POSES = 64        # random poses (plus home) over which the smallest M_eff is taken
FRICTION_SWEEPS = 30        # Gauss-Seidel sweeps of the friction box constraint, at most


def _with_explicit_massless_links(root: ET.Element) -> ET.Element:
    """Give every <link> without an <inertial> an explicit zero one, as MuJoCo treats it;
    PyBullet would otherwise invent 1 kg and a unit inertia."""
    for link in root.findall("link"):
        if link.find("inertial") is None:
            write_inertial(link, 0.0, (0.0, 0.0, 0.0), np.zeros((3, 3)))
    return root


def _with_complete_dynamics(root: ET.Element) -> ET.Element:
    """PyBullet refuses a joint whose <dynamics> has neither damping nor friction ("joint xml is
    not initialized correctly"), as a file carrying only armature has; both are set here from
    the model after the load anyway."""
    for dyn in root.iter("dynamics"):
        if dyn.get("damping") is None and dyn.get("friction") is None:
            dyn.set("damping", "0")
    return root


class PyBulletEngine(BasePhysicsEngine):
    """A robot in PyBullet, behind the shared interface."""

    backend = "pybullet"
    _contacts_stale = True  # see _fresh_contacts
    CAPABILITIES = Capabilities(
        features={
            Feature.INERTIA_FROM_FILE: NATIVE, Feature.JOINT_DAMPING: EMULATED,
            Feature.JOINT_FRICTION: EMULATED, Feature.ARMATURE: UNSUPPORTED,
            Feature.EFFORT_LIMITS: EMULATED, Feature.VELOCITY_LIMITS: UNSUPPORTED,
            Feature.POSITION_LIMITS: NATIVE, Feature.MIMIC_JOINTS: EMULATED,
            Feature.PD_CONTROL: EMULATED, Feature.GRAVITY_COMPENSATION: EMULATED,
            Feature.SELF_COLLISION: NATIVE, Feature.CONTACTS: NATIVE, Feature.RENDERING: NATIVE,
        },
        notes={
            Feature.INERTIA_FROM_FILE: "URDF_USE_INERTIA_FROM_FILE; links without <inertial> "
                                       "get 0 kg",
            Feature.JOINT_DAMPING: "PyBullet's jointDamping, integrated explicitly (unstable from "
                                   "dt d / M_eff = 2, far off from 1); past 1 the adapter "
                                   "integrates damping implicitly, as MuJoCo does",
            Feature.JOINT_FRICTION: "zero-velocity motor with force capped at the Coulomb torque; "
                                    "with implicit damping, a box constraint in the same solve",
            Feature.ARMATURE: "not simulated; a warning is logged when the model has armature",
            Feature.EFFORT_LIMITS: "torques clipped in the shared layer before TORQUE_CONTROL",
            Feature.VELOCITY_LIMITS: "read from the URDF (model.velocity_limits), not enforced",
            Feature.MIMIC_JOINTS: "JOINT_GEAR constraint",
            Feature.PD_CONTROL: "PD law re-evaluated in Python before every stepSimulation",
            Feature.GRAVITY_COMPENSATION: "calculateInverseDynamics at zero velocity, every step",
            Feature.RENDERING: "TinyRenderer (CPU), no OpenGL needed",
        })

    def __init__(self, model, objects, dt, gravity, fixed_base, ground, self_collision):
        # PyBullet's own loadMJCF ignores mesh assets, defaults, classes and most joint
        # properties, so an MJCF robot runs as its URDF twin (converted once, cached)
        if model.format == "mjcf":
            from ..model.mjcf_twin import urdf_twin  # MuJoCo compiles the MJCF
            model = urdf_twin(model)
        super().__init__(model, objects, dt, gravity, fixed_base, ground, self_collision)
        if len(model.joints) > MAX_DOF:
            raise ModelLoadError(model.path, f"the robot has {len(model.joints)} movable joints; "
                                 f"PyBullet's dynamics queries handle at most {MAX_DOF} and "
                                 "return wrong values beyond", hint="Use backend='mujoco'")
        bad = model.invalid_inertias()
        if bad:
            # PyBullet would print a warning and simulate these links with zero inertia.
            raise ModelLoadError(
                model.path, "inertia is not physical (not positive definite or principal "
                "moments break A + B >= C)", f"<link name={bad[0]!r}> <inertial>",
                f"Links {bad}: run `urdf-fix` to project them onto the nearest valid tensor")
        source = model.converted_from or model.path
        for joint in model.joints:
            told = (str(source), joint.name, joint.armature)
            if joint.armature > 0 and told not in _TOLD_ARMATURE:
                # Not silent: the capability table says so and the user is told, per joint
                # (once per process: check and the envs load the same robot many times).
                _TOLD_ARMATURE.add(told)
                log.warning("%s: armature %g on joint %r is not representable in PyBullet "
                            "(not simulated)", source, joint.armature, joint.name)
        self.cid = self._dyn_cid = None
        self.cid = p.connect(p.DIRECT)
        _OPEN.add(self)
        try:
            self._load()
        except Exception:
            self._close()
            raise
        self.reset()

    # ----- construction ---------------------------------------------------------------------
    def _load(self) -> None:
        cid = self.cid
        p.setPhysicsEngineParameter(fixedTimeStep=self.dt, numSubSteps=0, physicsClientId=cid)
        p.setGravity(*self.gravity, physicsClientId=cid)
        flags = p.URDF_USE_INERTIA_FROM_FILE | p.URDF_MAINTAIN_LINK_ORDER
        if self.self_collision:
            flags |= p.URDF_USE_SELF_COLLISION
        self._urdf = _with_complete_dynamics(_with_explicit_massless_links(
            ET.fromstring(self.model.source_text)))
        root_link_first(self._urdf)  # for the main body and the dynamics copy alike
        with_readable_meshes(self._urdf, PYBULLET_FORMATS, self.model.path)
        self._urdf_links = {el.get("name"): el for el in self._urdf.findall("link")}
        body = self._load_urdf(ET.tostring(self._urdf, encoding="unicode"), cid, flags)
        self.body = body
        self._dyn_cid = p.connect(p.DIRECT)
        self._load_dynamics_copy()
        n = p.getNumJoints(body, physicsClientId=cid)
        info = [p.getJointInfo(body, i, physicsClientId=cid) for i in range(n)]
        by_name = {i[1].decode(): i[0] for i in info}
        self._link_index = {i[12].decode(): i[0] for i in info}
        self._link_index[self.model.root_link] = -1
        self._jidx = [by_name[name] for name in self.joint_names]
        movable = [i[0] for i in info if i[2] != p.JOINT_FIXED]
        # PyBullet's dynamics calls take every movable DoF in index order
        self._dof_of_joint = np.array([movable.index(j) for j in self._jidx])
        self._n_dof = len(movable)
        self._dofs_in_order = bool(np.array_equal(self._dof_of_joint, np.arange(self._n_dof)))
        self._zeros_dof = [0.0] * self._n_dof
        p.setJointMotorControlArray(body, movable, p.VELOCITY_CONTROL, forces=[0.0] * len(movable),
                                    physicsClientId=cid)
        for link in range(-1, n):
            p.changeDynamics(body, link, linearDamping=0.0, angularDamping=0.0,
                             lateralFriction=1.0, physicsClientId=cid)
        if self.self_collision:
            for a, b in self.model.self_collision_exclusions():
                p.setCollisionFilterPair(body, body, self._link_index[a], self._link_index[b], 0,
                                         physicsClientId=cid)
        self._damping = self.model.damping.copy()
        self._friction = self.model.friction.copy()
        self._m_eff_min = self._smallest_joint_inertia()
        self._apply_joint_dynamics()
        self._add_mimic_constraints(by_name)
        # the inertial frame of each link, to turn PyBullet's COM frames into link frames
        self._inertial = {}
        for name, idx in self._link_index.items():
            dyn = p.getDynamicsInfo(body, idx, physicsClientId=cid)
            self._inertial[name] = (np.array(dyn[3]), np.array(dyn[4]))
        self._ground = None
        if self.ground:
            plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
            self._ground = p.createMultiBody(0, plane, physicsClientId=cid)
            p.changeDynamics(self._ground, -1, lateralFriction=1.0, physicsClientId=cid)
        self._obj_body = {}
        for obj in self.objects.values():
            self._obj_body[obj.name] = self._add_object(obj)
        self._owner = {self.body: None, self._ground: GROUND}
        self._owner.update({b: name for name, b in self._obj_body.items()})
        self._index_to_link = {v: k for k, v in self._link_index.items()}
        groups = self.model.weld_groups()
        self._welded_to_base = {self._link_index[n] for n in self.model.link_names
                                if groups[n] == groups[self.model.root_link]}
        self._static_bodies = {self._ground} | {self._obj_body[o.name] for o in
                                                self.objects.values() if o.is_static}

    def _load_urdf(self, text: str, cid: int, flags: int) -> int:
        # PyBullet only loads URDF from a file; the mesh paths in the text are absolute.
        fd, tmp = tempfile.mkstemp(suffix=".urdf", prefix=f"{self.model.name}_")
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
            return p.loadURDF(tmp, useFixedBase=self.fixed_base, flags=flags, physicsClientId=cid)
        except p.error as exc:
            # PyBullet's own reason goes to the C++ log only; name what it is known to refuse
            unlimited = [j.name for j in self.model.joints if j.type in ("revolute", "prismatic")
                         and np.isinf(j.lower) and np.isinf(j.upper) and np.isinf(j.effort)]
            hint = (f"{'joints' if len(unlimited) > 1 else 'joint'} {', '.join(unlimited)} "
                    "has no <limit> element, which PyBullet "
                    "requires of a revolute or prismatic joint (MuJoCo does not). Add one "
                    "(lower, upper, effort, velocity), make the joint continuous, or run "
                    f"urdf-fix on the file, which adds one" if unlimited else None)
            raise ModelLoadError(self.model.path, "PyBullet cannot load the URDF: "
                                 f"{str(exc).rstrip('.')}", hint=hint) from None
        finally:
            os.unlink(tmp)

    def _load_dynamics_copy(self) -> None:
        """Load a geometry-free copy of the robot in a second client for dynamics queries.

        PyBullet builds its inverse-dynamics tree (used by calculateInverseDynamics and
        calculateMassMatrix) once per body and never updates it after changeDynamics, so a mass
        change would leave g(q), M(q) and gravity compensation on the old masses. The copy is
        reloaded whenever a mass changes; without meshes that takes about a millisecond.

        calculateInverseDynamics applies gravity in a fixed base's inertial frame, not its link
        frame (a base whose principal axes are rolled by 0.5 rad gives 0.9 N·m of gravity
        torque about a vertical joint; stepSimulation is right), so the copy's fixed base, whose
        inertia moves nothing, gets an inertial at its link frame."""
        copy = ET.fromstring(ET.tostring(self._urdf))
        for link in copy.findall("link"):
            for tag in ("visual", "collision"):
                for elem in link.findall(tag):
                    link.remove(elem)
            if self.fixed_base and link.get("name") == self.model.root_link:
                write_inertial(link, 0.0, (0.0, 0.0, 0.0), np.zeros((3, 3)))
        p.resetSimulation(physicsClientId=self._dyn_cid)
        p.setGravity(*self.gravity, physicsClientId=self._dyn_cid)
        self._dyn_body = self._load_urdf(ET.tostring(copy, encoding="unicode"), self._dyn_cid,
                                         p.URDF_USE_INERTIA_FROM_FILE | p.URDF_MAINTAIN_LINK_ORDER)

    def _smallest_joint_inertia(self) -> np.ndarray:
        """Per joint, the smallest inertia it sees with the others free, 1 / (M^-1)_ii, over
        the home pose and random poses: where explicit damping is closest to instability."""
        rng = np.random.default_rng(0)
        lo = np.where(np.isfinite(self.model.lower), self.model.lower, -np.pi)
        hi = np.where(np.isfinite(self.model.upper), self.model.upper, np.pi)
        poses = [self.model.home, *rng.uniform(lo, hi, size=(STABILITY_POSES, self.n_joints))]
        smallest = np.full(self.n_joints, np.inf)
        for q in poses:
            mass = self._mass_matrix(q)
            # a joint that moves no inertia (a massless link, a converter's dummy) makes M
            # singular: a floor far below any real inertia keeps it invertible and gives that
            # joint an effective inertia of about the floor, i.e. "none"
            floor = 1e-12 * max(float(np.max(np.abs(np.diag(mass)))), 1e-12)
            inv = np.linalg.inv(mass + floor * np.eye(len(mass)))
            smallest = np.minimum(smallest, 1.0 / np.diag(inv))
        return smallest

    @property
    def implicit_joint_dynamics(self) -> bool:
        """True when the adapter, not PyBullet, integrates joint damping and friction."""
        return self._implicit

    def _apply_joint_dynamics(self) -> None:
        """PyBullet's damping and friction motor, or the adapter's implicit step (module doc)."""
        ratio = self.dt * self._damping / self._m_eff_min
        self._implicit = bool(np.any(ratio >= EXPLICIT_DAMPING_BOUND))
        native = not self._implicit
        for k, idx in enumerate(self._jidx):
            p.changeDynamics(self.body, idx, jointDamping=float(self._damping[k]) if native
                             else 0.0, physicsClientId=self.cid)
        # Coulomb friction as a velocity motor held at zero speed whose force is capped at the
        # friction torque: a dry-friction constraint, like MuJoCo's frictionloss.
        p.setJointMotorControlArray(self.body, self._jidx, p.VELOCITY_CONTROL,
                                    targetVelocities=[0.0] * self.n_joints,
                                    forces=list(self._friction) if native
                                    else [0.0] * self.n_joints, physicsClientId=self.cid)

    def _implicit_torque(self, q, dq, tau) -> np.ndarray:
        """The torque that makes PyBullet's explicit step land where an implicit damping and
        friction step would (module doc)."""
        h, d, f = self.dt, self._damping, self._friction
        bias = self._inverse_dynamics(q, dq, np.zeros(self.n_joints))   # C(q, v) v + g(q)
        mass = self._mass_matrix(q)
        inv = np.linalg.inv(mass + h * np.diag(d))
        v = dq + h * inv @ (tau - bias - d * dq)
        rows = np.flatnonzero(f > 0).tolist()
        if rows:
            # Gauss-Seidel on Python floats (numpy scalars cost more than the arithmetic),
            # warm-started from the last step's friction forces: usually one or two sweeps
            w = h * inv
            lam = np.clip(self._friction_warm, -f, f)
            v = v + w @ lam
            cols, diag = w.T.tolist(), np.diag(w).tolist()
            vl, lam_l, fl = v.tolist(), lam.tolist(), f.tolist()
            n = len(vl)
            for _ in range(FRICTION_SWEEPS):
                change = 0.0
                for i in rows:
                    new = min(max(lam_l[i] - vl[i] / diag[i], -fl[i]), fl[i])
                    delta = new - lam_l[i]
                    if delta:
                        col = cols[i]
                        for k in range(n):
                            vl[k] += col[k] * delta
                        lam_l[i] = new
                        change = max(change, abs(delta))
                if change < 1e-12:
                    break
            self._friction_warm = np.array(lam_l)
            v = np.array(vl)
        return bias + mass @ (v - dq) / h

    def _add_mimic_constraints(self, by_name) -> None:
        for joint, idx in zip(self.model.joints, self._jidx):
            if joint.mimic is None:
                continue
            leader, multiplier, offset = joint.mimic
            if leader not in by_name:
                raise ModelLoadError(self.model.path, f"mimic refers to unknown joint {leader!r}",
                                     f"<joint name={joint.name!r}>")
            # JOINT_GEAR holds q_parent + ratio * q_child at relativePositionTarget (measured),
            # so with the follower as parent: q_follower = multiplier * q_leader + offset
            c = p.createConstraint(self.body, idx, self.body, by_name[leader], p.JOINT_GEAR,
                                   [0, 0, 1], [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)
            p.changeConstraint(c, gearRatio=-multiplier, relativePositionTarget=offset,
                               maxForce=1e4, erp=0.2, physicsClientId=self.cid)

    def _add_object(self, obj) -> int:
        cid = self.cid
        if obj.kind == "box":
            shape = {"shapeType": p.GEOM_BOX, "halfExtents": list(obj.half_size())}
        else:
            shape = {"shapeType": p.GEOM_SPHERE, "radius": obj.half_size()[0]}
        col = p.createCollisionShape(physicsClientId=cid, **shape)
        vis = p.createVisualShape(rgbaColor=obj.rgba, physicsClientId=cid, **shape)
        body = p.createMultiBody(obj.mass, col, vis, basePosition=obj.position,
                                 baseOrientation=xyzw(obj.orientation), physicsClientId=cid)
        p.changeDynamics(body, -1, lateralFriction=obj.friction, linearDamping=0.0,
                         angularDamping=0.0, physicsClientId=cid)
        if obj.mass > 0:
            p.changeDynamics(body, -1, localInertiaDiagonal=list(obj.inertia_diagonal()),
                             physicsClientId=cid)
        if not obj.collides_with_robot:
            for link in range(-1, p.getNumJoints(self.body, physicsClientId=cid)):
                p.setCollisionFilterPair(self.body, body, link, -1, 0, physicsClientId=cid)
        return body

    # ----- state ----------------------------------------------------------------------------
    def _current_time(self) -> float:
        return self._time

    def _reset(self, q, dq) -> None:
        cid = self.cid
        # Contact manifolds (and the solver warm starts they carry) survive resetJointState and
        # restoreState, so an episode after one with contacts would not repeat bitwise. Moving
        # the objects far apart and running collision detection drops every manifold.
        for i, b in enumerate(self._obj_body.values()):
            p.resetBasePositionAndOrientation(b, [1e3 + 10.0 * i, 1e3, 1e3], [0, 0, 0, 1],
                                              physicsClientId=cid)
        if self._obj_body:
            p.performCollisionDetection(physicsClientId=cid)
        for idx, qi, dqi in zip(self._jidx, q, dq):
            p.resetJointState(self.body, idx, float(qi), float(dqi), physicsClientId=cid)
        for obj in self.objects.values():
            b = self._obj_body[obj.name]
            p.resetBasePositionAndOrientation(b, obj.position, xyzw(obj.orientation),
                                              physicsClientId=cid)
            p.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        self._time = 0.0
        self._contacts_stale = True
        self._tau = np.zeros(self.n_joints)
        self._friction_warm = np.zeros(self.n_joints)
        self._set_torque(np.zeros(self.n_joints))

    def _read(self) -> tuple[np.ndarray, np.ndarray]:
        states = p.getJointStates(self.body, self._jidx, physicsClientId=self.cid)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def _sync_state(self) -> JointState:
        q, dq = self._read()
        return JointState(self._time, q, dq, self._tau.copy())

    # ----- actuation ------------------------------------------------------------------------
    def _set_torque(self, tau) -> None:
        self._mode = ("torque", tau.copy())

    def _set_pd(self, q_des, dq_des, kp, kd, gravity_compensation) -> None:
        # kp*(q_des - q) + kd*(dq_des - dq) = bias - kp*q - kd*dq, with the bias computed once
        self._mode = ("pd", kp * q_des + kd * dq_des, kp, kd, gravity_compensation)

    def _gravity_at(self, q) -> np.ndarray:
        if self._dofs_in_order:
            full = q.tolist()
        else:
            full = list(self._zeros_dof)
            for k, dof in enumerate(self._dof_of_joint):
                full[dof] = float(q[k])
        g = p.calculateInverseDynamics(self._dyn_body, full, self._zeros_dof, self._zeros_dof,
                                       physicsClientId=self._dyn_cid)
        return np.array(g) if self._dofs_in_order else np.asarray(g)[self._dof_of_joint]

    def _step(self, n: int) -> None:
        # The hot loop: one read, the PD law, one write and one step per physics step. PyBullet
        # clamps joint speeds at 100 rad/s without a word, so a blow-up in the middle of a batch
        # would end in a calm state: the speed read at every step is checked here (the state
        # after the last step is checked by the caller). Torque mode needs no read for the law,
        # so it reads only inside a batch.
        body, cid, idx, lim, neg_lim = self.body, self.cid, self._jidx, self.effort_limit, \
            -self.effort_limit
        mode = self._mode
        torque_mode = mode[0] == "torque"
        implicit = self._implicit
        for k in range(n):
            if torque_mode:
                tau = mode[1]
                if implicit or k:
                    q, dq = self._read()
                    if not np.abs(dq).max() < DIVERGENCE_SPEED:
                        self._check_state(self._time, q, dq)
            else:
                _, bias, kp, kd, gravcomp = mode
                q, dq = self._read()
                if not np.abs(dq).max() < DIVERGENCE_SPEED:
                    self._check_state(self._time, q, dq)
                tau = bias - kp * q - kd * dq
                if gravcomp:
                    tau += self._gravity_at(q)
                tau = np.minimum(np.maximum(tau, neg_lim), lim)
            applied = self._implicit_torque(q, dq, tau) if implicit else tau
            p.setJointMotorControlArray(body, idx, p.TORQUE_CONTROL, forces=applied,
                                        physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)
            self._time += self.dt
        self._tau = np.array(tau, dtype=float)
        if n:
            self._contacts_stale = False  # the step detected them for its state

    # ----- scene queries --------------------------------------------------------------------
    def _com_to_link(self, name, com_pos, com_orn) -> Pose:
        ipos, iorn = self._inertial[name]
        inv_pos, inv_orn = p.invertTransform(ipos, iorn)
        pos, orn = p.multiplyTransforms(com_pos, com_orn, inv_pos, inv_orn)
        return Pose(np.array(pos), wxyz(orn))

    def _link_pose(self, name: str) -> Pose:
        idx = self._link_index[name]
        if idx == -1:  # the base pose PyBullet reports is its COM frame
            pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.cid)
            return self._com_to_link(name, pos, orn)
        state = p.getLinkState(self.body, idx, computeForwardKinematics=1, physicsClientId=self.cid)
        return Pose(np.array(state[4]), wxyz(state[5]))

    def _object_pose(self, name: str) -> Pose:
        pos, orn = p.getBasePositionAndOrientation(self._obj_body[name], physicsClientId=self.cid)
        return Pose(np.array(pos), wxyz(orn))

    def _object_velocity(self, name: str):
        lin, ang = p.getBaseVelocity(self._obj_body[name], physicsClientId=self.cid)
        return np.array(lin), np.array(ang)

    def _set_object_pose(self, name, position, quaternion, linear_velocity) -> None:
        b = self._obj_body[name]
        if quaternion is None:
            quaternion = self._object_pose(name).quaternion
        p.resetBasePositionAndOrientation(b, position.tolist(), xyzw(quaternion),
                                          physicsClientId=self.cid)
        self._contacts_stale = True
        lin = [0, 0, 0] if linear_velocity is None else linear_velocity.tolist()
        p.resetBaseVelocity(b, lin, [0, 0, 0], physicsClientId=self.cid)

    def _static_pair(self, body_a, link_a, body_b, link_b) -> bool:
        """A fixed base's welded links against the ground or a static object."""
        if not self.fixed_base:
            return False
        for robot, link, other in ((body_a, link_a, body_b), (body_b, link_b, body_a)):
            if robot == self.body and other != self.body and link in self._welded_to_base \
                    and other in self._static_bodies:
                return True
        return False

    def _body_name(self, body_id: int, link: int) -> str:
        owner = self._owner.get(body_id)
        return self._index_to_link[link] if owner is None else owner

    def _touching(self, body: str) -> frozenset:
        bid = self._obj_body.get(body)
        if bid is None:  # a link or the ground: from the full list
            return super()._touching(body)
        self._fresh_contacts()
        found = set()
        for c in p.getContactPoints(bodyA=bid, physicsClientId=self.cid):
            if c[8] > 0.0 or self._static_pair(c[1], c[3], c[2], c[4]):
                continue  # as in _contacts
            found.add(self._body_name(c[2], c[4]))
        return frozenset(found)

    def _link_positions(self, names: tuple) -> np.ndarray:
        idx = [self._link_index[n] for n in names]
        if -1 in idx:
            return super()._link_positions(names)
        states = p.getLinkStates(self.body, idx, computeForwardKinematics=1,
                                 physicsClientId=self.cid)
        return np.array([s[4] for s in states])

    def _fresh_contacts(self) -> None:
        """PyBullet's contact points are those of its last step: after a reset or an object
        moved by hand it would report the contacts of the old state (none at a reset that
        placed an object inside the arm, where MuJoCo, which detects on demand, reports it).
        Collision detection is run once for the new state, as MuJoCo's adapter does."""
        if self._contacts_stale:
            p.performCollisionDetection(physicsClientId=self.cid)
            self._contacts_stale = False

    def _contacts(self) -> list[Contact]:
        self._fresh_contacts()
        out = []
        for c in p.getContactPoints(physicsClientId=self.cid):
            if c[8] > 0.0:
                continue  # a point inside the collision margin, not touching (MuJoCo omits it)
            if self._static_pair(c[1], c[3], c[2], c[4]):
                continue  # two things that cannot move (MuJoCo never collides them)
            # PyBullet's normal points from B to A; the interface's from a to b. Lateral
            # friction forces are given as applied to B.
            out.append(Contact(self._body_name(c[1], c[3]), self._body_name(c[2], c[4]),
                               np.array(c[6]), -np.array(c[7]), float(max(c[9], 0.0)),
                               -(c[10] * np.array(c[11]) + c[12] * np.array(c[13]))))
        return out

    # ----- dynamics queries -----------------------------------------------------------------
    def _dofs(self, q) -> list[float]:
        full = list(self._zeros_dof)
        for k, dof in enumerate(self._dof_of_joint):
            full[dof] = float(q[k])
        return full

    def _jacobian(self, link: str, q) -> np.ndarray:
        idx = self._link_index[link]
        if idx == -1:
            return np.zeros((6, self.n_joints))
        # The docs place calculateJacobian's point in the link's COM frame, but PyBullet 3.2.7
        # measures it from the URDF link frame (checked against MuJoCo to 1e-15 in the tests),
        # so the link origin is the zero vector.
        jl, ja = p.calculateJacobian(self._dyn_body, idx, [0.0, 0.0, 0.0], self._dofs(q),
                                     self._zeros_dof, self._zeros_dof,
                                     physicsClientId=self._dyn_cid)
        jac = np.vstack([np.asarray(jl), np.asarray(ja)])
        return jac[:, self._dof_of_joint]

    def _mass_matrix(self, q) -> np.ndarray:
        mm = np.asarray(p.calculateMassMatrix(self._dyn_body, self._dofs(q),
                                              physicsClientId=self._dyn_cid))
        return mm[np.ix_(self._dof_of_joint, self._dof_of_joint)]

    def _gravity_torques(self, q) -> np.ndarray:
        return self._gravity_at(q)

    def _inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        tau = p.calculateInverseDynamics(self._dyn_body, self._dofs(q), self._dofs(dq),
                                         self._dofs(ddq), physicsClientId=self._dyn_cid)
        return np.asarray(tau)[self._dof_of_joint]

    # ----- parameters -----------------------------------------------------------------------
    def _file_inertial(self, link: str) -> Inertial:
        """The inertial of the URDF behind this engine (it follows set_link_mass)."""
        return self._current_inertials.get(link) or Inertial(0.0, (0.0, 0.0, 0.0),
                                                             ((0.0,) * 3,) * 3)

    @property
    def _current_inertials(self) -> dict:
        if not hasattr(self, "_inertials"):
            self._inertials = dict(self.model.inertials)
        return self._inertials

    def _link_inertial(self, link: str) -> Inertial:
        idx = self._link_index[link]
        if idx == -1 and self.fixed_base:
            # PyBullet zeroes a fixed base's mass; report the file's, as MuJoCo does (it has
            # no effect on the motion in either engine)
            return self._file_inertial(link)
        dyn = p.getDynamicsInfo(self.body, idx, physicsClientId=self.cid)
        rot = np.asarray(p.getMatrixFromQuaternion(dyn[4])).reshape(3, 3)
        inertia = rot @ np.diag(dyn[2]) @ rot.T
        return Inertial(float(dyn[0]), tuple(float(v) for v in dyn[3]),
                        tuple(map(tuple, inertia.tolist())))

    def _loaded_inertial(self, link: str) -> tuple[float, np.ndarray, Inertial]:
        """(mass, local inertia diagonal, file inertial) as loaded, read at the link's first
        set_link_mass. Every later setting scales these, never the last setting: a factor on
        the previous value drifts in the last bits over many resets (domain randomisation),
        so an episode would depend on the ones before it."""
        if not hasattr(self, "_loaded_inertials"):
            self._loaded_inertials = {}
        if link not in self._loaded_inertials:
            idx = self._link_index[link]
            dyn = p.getDynamicsInfo(self.body, idx, physicsClientId=self.cid)
            self._loaded_inertials[link] = (self._link_inertial(link).mass, np.asarray(dyn[2]),
                                            self._file_inertial(link))
        return self._loaded_inertials[link]

    def _set_link_mass(self, link: str, mass: float) -> None:
        idx = self._link_index[link]
        loaded_mass, loaded_diagonal, file = self._loaded_inertial(link)
        scale = mass / loaded_mass if loaded_mass > 0 else 1.0
        if not (idx == -1 and self.fixed_base):  # a fixed base is not simulated
            p.changeDynamics(self.body, idx, mass=float(mass),
                             localInertiaDiagonal=list(loaded_diagonal * scale),
                             physicsClientId=self.cid)
        # the same change in the URDF behind the dynamics copy, scaling the inertia with it
        new = Inertial(float(mass), file.com, tuple(map(tuple, (file.matrix * scale).tolist())))
        self._current_inertials[link] = new
        write_inertial(self._urdf_links[link], new.mass, new.com, new.matrix)
        self._load_dynamics_copy()

    def _set_joint_dynamics(self, index: int, damping, friction) -> None:
        if damping is not None:
            self._damping[index] = damping
        if friction is not None:
            self._friction[index] = friction
        self._apply_joint_dynamics()

    def _set_gravity(self, gravity) -> None:
        p.setGravity(*gravity, physicsClientId=self.cid)
        p.setGravity(*gravity, physicsClientId=self._dyn_cid)

    def _set_friction(self, body: str, friction: float) -> None:
        if body in self._link_index:
            p.changeDynamics(self.body, self._link_index[body], lateralFriction=friction,
                             physicsClientId=self.cid)
        elif body == GROUND:
            if self._ground is not None:
                p.changeDynamics(self._ground, -1, lateralFriction=friction,
                                 physicsClientId=self.cid)
        else:
            p.changeDynamics(self._obj_body[body], -1, lateralFriction=friction,
                             physicsClientId=self.cid)

    def _render(self, width, height, eye, target, fovy) -> np.ndarray:
        rgba, _ = self._camera_image(width, height, eye, target, fovy)
        return rgba[:, :, :3].copy()

    def _robot_mask(self, width, height, eye, target, fovy) -> np.ndarray:
        _, seg = self._camera_image(width, height, eye, target, fovy)
        return seg == self.body

    def _camera_image(self, width, height, eye, target, fovy):
        view = p.computeViewMatrix(list(eye), list(target), [0, 0, 1], physicsClientId=self.cid)
        proj = p.computeProjectionMatrixFOV(fovy, width / height, 0.01, 20.0,
                                            physicsClientId=self.cid)
        _, _, rgba, _, seg = p.getCameraImage(width, height, view, proj,
                                              renderer=p.ER_TINY_RENDERER,
                                              physicsClientId=self.cid)
        return (np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4),
                np.asarray(seg, dtype=np.int64).reshape(height, width))

    def _close(self) -> None:
        for attr in ("cid", "_dyn_cid"):
            cid = getattr(self, attr, None)
            if cid is not None:
                try:
                    p.disconnect(cid)
                except p.error:
                    pass
                setattr(self, attr, None)

    def __del__(self):
        # an engine left open until the interpreter exits may be collected after this module's
        # globals are cleared (`p` is then None); the physics server ends with the process
        if p is not None:
            self.close()


# Engines still open when the interpreter exits are closed while pybullet is whole: collected
# later, during module teardown, they would disconnect through a half-destroyed module (a test
# process once died with a segmentation fault after its last test; this removes one candidate)
_OPEN: "weakref.WeakSet[PyBulletEngine]" = weakref.WeakSet()


@atexit.register
def _close_open_engines() -> None:
    for engine in list(_OPEN):
        try:
            engine.close()
        except Exception:  # exiting: a failed disconnect must not hide the real exit status
            pass


ENGINE_CLASS = PyBulletEngine

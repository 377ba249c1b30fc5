"""MuJoCo adapter.

The URDF goes through MuJoCo's own importer with fixed links kept (`fusestatic="false"`), visuals
kept and paths left absolute, then the spec is completed with what the importer leaves out: one
actuator per joint, the URDF joint dynamics, ground, objects and contact filtering.

Actuation is a MuJoCo `general` actuator per joint whose gain and bias are rewritten when the
control mode changes: force = ctrl + bias1*q + bias2*dq. Torque mode sets the bias to zero and
ctrl = tau; PD mode sets ctrl = kp*q_des + kd*dq_des, bias1 = -kp, bias2 = -kd, which is exactly
kp*(q_des - q) + kd*(dq_des - dq) evaluated inside every mj_step. Gravity compensation is MuJoCo's
body `gravcomp` routed through the actuators (`actuatorgravcomp`), so the joint's actuator force
range (the URDF effort) clamps PD + g(q) together, as the shared interface specifies.
"""

from __future__ import annotations

import re
import warnings

import mujoco
import numpy as np

from ..engine import (NATIVE, UNSUPPORTED, BasePhysicsEngine, Capabilities, Contact,
                      JointState, Pose)
from ..errors import CapabilityMissing, InvalidArgument, ModelLoadError
from ..objects import Box, SceneObject, Sphere

GROUND = "ground"

# Collision bit masks. Robot geoms are type 1 and collide with type 2 (world, objects); objects
# and the ground are type 2 and collide with both. Self-collision adds bit 1 to the robot's
# affinity; MuJoCo then still skips parent-child pairs, as PyBullet does.
_ROBOT_TYPE, _WORLD_TYPE = 1, 2

# MuJoCo's joint limits are soft constraints; a time constant of 5 ms (default 20 ms) keeps the
# penetration past a limit to a few mrad, close to PyBullet's hard limits, while staying above
# the 2*dt that MuJoCo needs for stability at the default dt.
_LIMIT_TIMECONST = 0.005


def _urdf_for_mujoco(text: str) -> str:
    """Inject the compiler flags that keep fixed links, visuals and absolute mesh paths. They
    only take effect inside the URDF; set on the spec after parsing they are ignored."""
    flags = ('<mujoco><compiler discardvisual="false" fusestatic="false" strippath="false" '
             'balanceinertia="false"/></mujoco>')
    text = re.sub(r"<mujoco\b.*?</mujoco>", "", text, flags=re.S)
    return re.sub(r"(<robot\b[^>]*?)(/?)>", lambda m: m.group(1) + ">" + flags
                  if not m.group(2) else m.group(0), text, count=1)


_INSTABILITY_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                         mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADCTRL)
_INSTABILITY_INDEX = np.array([int(w) for w in _INSTABILITY_WARNINGS])


def _fast_index(idx: np.ndarray):
    """A slice when the indices are contiguous: slicing MuJoCo's arrays costs far less than
    fancy indexing, and the control path indexes them on every call."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


class MujocoEngine(BasePhysicsEngine):
    """A robot in MuJoCo, behind the shared interface."""

    backend = "mujoco"

    def __init__(self, model, objects, dt, gravity, fixed_base, ground, self_collision):
        super().__init__(model, objects, dt, gravity, fixed_base, ground, self_collision)
        self._spec = self._build_spec()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # texture-coordinate notes from the OBJ decoder
                self.m = self._spec.compile()
        except ValueError as exc:
            hint = "Run `urdf-fix --check` on the file to see what to repair"
            raise ModelLoadError(model.path, f"MuJoCo rejected the model: {exc}", hint=hint) from None
        self.d = mujoco.MjData(self.m)
        self._scratch = mujoco.MjData(self.m)
        self._index_model()
        self._kinematics_stale = True
        self._forward_stale = True
        self._renderer, self._renderer_size = None, None
        self.reset()

    # ----- construction ---------------------------------------------------------------------
    def _build_spec(self) -> mujoco.MjSpec:
        model = self.model
        try:
            if model.format == "mjcf":
                spec = mujoco.MjSpec.from_file(str(model.path))
            else:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    spec = mujoco.MjSpec.from_string(_urdf_for_mujoco(model.source_text))
        except ValueError as exc:
            raise ModelLoadError(model.path, f"MuJoCo cannot parse the model: {exc}") from None
        if model.format == "mjcf":
            for act in list(spec.actuators):  # the interface drives every joint itself
                spec.delete(act)
        spec.option.timestep = self.dt
        spec.option.gravity = self.gravity
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
        spec.visual.global_.offwidth = 2048
        spec.visual.global_.offheight = 2048

        robot_bodies = [b for b in spec.bodies if b.name in model.link_names]
        for body in robot_bodies:
            body.gravcomp = 1.0  # switched on and off at run time through m.body_gravcomp
        if not self.fixed_base:
            root = next(b for b in robot_bodies if b.name == model.root_link)
            root.add_freejoint(name="__base_free")
        affinity = _WORLD_TYPE | (_ROBOT_TYPE if self.self_collision else 0)
        if self.self_collision:
            self._exclude_adjacent_pairs(spec)
        for body in robot_bodies:
            for geom in body.geoms:
                if geom.contype or geom.conaffinity:  # collision geom (visuals are 0/0)
                    geom.contype, geom.conaffinity = _ROBOT_TYPE, affinity
                    geom.friction = [1.0, 0.005, 0.0001]
        for joint in model.joints:
            js = spec.joint(joint.name)
            if js is None:
                raise ModelLoadError(model.path, "joint missing after MuJoCo import",
                                     f"<joint name={joint.name!r}>")
            js.damping = [joint.damping, 0.0, 0.0] if np.ndim(js.damping) else joint.damping
            js.frictionloss = joint.friction
            # a stiffer friction constraint than MuJoCo's default 20 ms sticks like PyBullet's
            # zero-velocity motor does
            js.solref_friction = [max(_LIMIT_TIMECONST, 2 * self.dt), 1.0]
            js.armature = joint.armature
            js.actgravcomp = True
            if np.isfinite(joint.effort):
                js.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
                js.actfrcrange = [-joint.effort, joint.effort]
            else:
                js.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
            if np.isfinite(joint.lower) and np.isfinite(joint.upper):
                js.limited = mujoco.mjtLimited.mjLIMITED_TRUE
                js.range = [joint.lower, joint.upper]
                js.solref_limit = [max(_LIMIT_TIMECONST, 2 * self.dt), 1.0]
            act = spec.add_actuator()
            act.name = f"act_{joint.name}"
            act.target = joint.name
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            act.gainprm = np.eye(1, 10).ravel()
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        if self.ground:
            plane = spec.worldbody.add_geom()
            plane.name = GROUND
            plane.type = mujoco.mjtGeom.mjGEOM_PLANE
            plane.size = [0, 0, 1]
            plane.contype, plane.conaffinity = _WORLD_TYPE, _ROBOT_TYPE | _WORLD_TYPE
            plane.friction = [1.0, 0.005, 0.0001]
            plane.rgba = [0.75, 0.78, 0.82, 1.0]
            light = spec.worldbody.add_light()
            light.pos = [0.0, 0.0, 3.0]
            light.dir = [0.0, 0.0, -1.0]
        for obj in self.objects.values():
            self._add_object(spec, obj)
        return spec

    def _exclude_adjacent_pairs(self, spec) -> None:
        """MuJoCo skips parent-child contacts except when the parent is welded to the world
        (the iiwa's base and first link would then touch for ever); exclude the link groups on
        either side of every movable joint explicitly, as the PyBullet adapter does."""
        groups = self.model.weld_groups()
        members: dict[str, list[str]] = {}
        for link, group in groups.items():
            members.setdefault(group, []).append(link)
        for joint in self.model.joints:
            for a in members[groups[joint.parent]]:
                for b in members[groups[joint.child]]:
                    exclude = spec.add_exclude()
                    exclude.bodyname1, exclude.bodyname2 = a, b

    def _add_object(self, spec, obj: SceneObject) -> None:
        body = spec.worldbody.add_body()
        body.name = obj.name
        body.pos = obj.position
        body.quat = obj.orientation
        if obj.is_static:
            body.mocap = True  # moved kinematically through set_object_pose
        else:
            body.add_freejoint(name=f"{obj.name}__free")
            body.mass = obj.mass
            body.inertia = obj.inertia_diagonal()
            # set explicitly: the spec otherwise leaves the COM at the body's world position
            body.ipos = [0.0, 0.0, 0.0]
            body.iquat = [1.0, 0.0, 0.0, 0.0]
            body.explicitinertial = True
        geom = body.add_geom()
        geom.name = obj.name
        if isinstance(obj, Box):
            geom.type = mujoco.mjtGeom.mjGEOM_BOX
            geom.size = np.asarray(obj.size) / 2
        elif isinstance(obj, Sphere):
            geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
            geom.size = [obj.radius, 0, 0]
        else:
            raise InvalidArgument(f"object {obj.name!r}: unsupported shape {type(obj).__name__}")
        geom.rgba = obj.rgba
        geom.friction = [obj.friction, 0.005, 0.0001]
        geom.contype = _WORLD_TYPE
        geom.conaffinity = (_ROBOT_TYPE if obj.collides_with_robot else 0) | _WORLD_TYPE
        if obj.is_static:
            geom.mass = 0.0

    def _index_model(self) -> None:
        m = self.m
        jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.joint_names]
        self._qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self._dadr = np.array([m.jnt_dofadr[j] for j in jids])
        self._act = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"act_{n}")
                              for n in self.joint_names])
        self._body = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in self.link_names}
        self._robot_bodies = np.array(sorted(self._body.values()))
        self._q_ix, self._d_ix = _fast_index(self._qadr), _fast_index(self._dadr)
        self._act_ix, self._bodies_ix = _fast_index(self._act), _fast_index(self._robot_bodies)
        self._gravcomp_on = None
        self._obj_body = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in self.objects}
        self._obj_qadr = {}
        for name, bid in self._obj_body.items():
            if m.body_jntnum[bid]:
                j = m.body_jntadr[bid]
                self._obj_qadr[name] = (m.jnt_qposadr[j], m.jnt_dofadr[j])
            else:
                self._obj_qadr[name] = (None, m.body_mocapid[bid])
        self._geom_owner = {}
        for g in range(m.ngeom):
            bid = m.geom_bodyid[g]
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, bid)
            self._geom_owner[g] = GROUND if bid == 0 else name
        self._initial_qpos = self.d.qpos.copy()
        self._initial_mocap = (self.d.mocap_pos.copy(), self.d.mocap_quat.copy())
        self._jac = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        self._full_m = np.zeros((m.nv, m.nv))
        self._rne_out = np.zeros(m.nv)
        self._f6 = np.zeros(6)

    @property
    def capabilities(self) -> Capabilities:
        return Capabilities(
            features={
                "inertia_from_file": NATIVE, "joint_damping": NATIVE, "joint_friction": NATIVE,
                "armature": NATIVE, "effort_limits": NATIVE, "velocity_limits": UNSUPPORTED,
                "position_limits": NATIVE, "mimic_joints": NATIVE, "pd_control": NATIVE,
                "gravity_compensation": NATIVE, "self_collision": NATIVE, "contacts": NATIVE,
                "rendering": NATIVE,
            },
            notes={
                "position_limits": "soft constraint (solref 5 ms): a few mrad of overshoot",
                "velocity_limits": "read from the URDF (model.velocity_limits), not enforced",
                "pd_control": "affine actuator evaluated inside mj_step",
                "gravity_compensation": "body gravcomp through the actuators, clamped to effort",
                "armature": "reflected inertia added to the joint's diagonal of M",
                "mimic_joints": "joint equality constraint",
                "rendering": "mujoco.Renderer; needs an offscreen OpenGL (MUJOCO_GL=egl|osmesa)",
            })

    # ----- state ----------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.d.time)

    def _reset(self, q, dq) -> None:
        mujoco.mj_resetData(self.m, self.d)
        self.d.qpos[:] = self._initial_qpos
        self.d.mocap_pos[:], self.d.mocap_quat[:] = self._initial_mocap
        self.d.qpos[self._qadr] = q
        self.d.qvel[self._dadr] = dq
        self._set_torque(np.zeros(self.n_joints))
        mujoco.mj_forward(self.m, self.d)
        self.d.qfrc_actuator[:] = 0.0  # nothing has been applied yet
        self._kinematics_stale = self._forward_stale = False

    def sync_state(self) -> JointState:
        d = self.d
        return JointState(float(d.time), d.qpos[self._q_ix].copy(), d.qvel[self._d_ix].copy(),
                          d.qfrc_actuator[self._d_ix].copy())

    # ----- actuation ------------------------------------------------------------------------
    def _set_torque(self, tau) -> None:
        self.m.actuator_biasprm[self._act_ix, 1:3] = 0.0
        self._set_gravcomp(False)
        self.d.ctrl[self._act_ix] = tau

    def _set_pd(self, q_des, dq_des, kp, kd, gravity_compensation) -> None:
        bias = self.m.actuator_biasprm[self._act_ix]
        bias[:, 1] = -kp
        bias[:, 2] = -kd
        self.m.actuator_biasprm[self._act_ix] = bias
        self._set_gravcomp(gravity_compensation)
        self.d.ctrl[self._act_ix] = kp * q_des + kd * dq_des

    def _set_gravcomp(self, on: bool) -> None:
        if on != self._gravcomp_on:
            self.m.body_gravcomp[self._bodies_ix] = 1.0 if on else 0.0
            self._gravcomp_on = on

    def _step(self, n: int) -> None:
        warnings = self.d.warning
        before = warnings.number[_INSTABILITY_INDEX]
        mujoco.mj_step(self.m, self.d, nstep=n)
        self._kinematics_stale = self._forward_stale = True
        # On NaN or huge values MuJoCo logs a warning and silently resets the state to qpos0;
        # that reset must surface as divergence, not pass for a valid state.
        changed = warnings.number[_INSTABILITY_INDEX] != before
        if changed.any():
            w = _INSTABILITY_WARNINGS[int(np.flatnonzero(changed)[0])]
            self._raise_unstable(w, int(warnings[w].lastinfo))

    def _raise_unstable(self, warning, info: int) -> None:
        from ..errors import SimulationDiverged

        if warning == mujoco.mjtWarning.mjWARN_BADCTRL:
            index = np.flatnonzero(self._act == info)
        else:  # BADQACC/BADQVEL report a dof, BADQPOS a qpos address
            index = np.flatnonzero((self._dadr if warning != mujoco.mjtWarning.mjWARN_BADQPOS
                                    else self._qadr) == info)
        joint = self.joint_names[int(index[0])] if index.size else f"index {info}"
        raise SimulationDiverged(self.time, joint, float("nan"), self.backend)

    # ----- scene queries --------------------------------------------------------------------
    def _ensure_forward(self) -> None:
        # mj_step leaves poses and contacts at the state before its last integration; bring
        # them to the current state without touching the state itself.
        if self._forward_stale:
            mujoco.mj_forward(self.m, self.d)
            self._forward_stale = self._kinematics_stale = False

    def _ensure_kinematics(self) -> None:
        if self._kinematics_stale:
            mujoco.mj_kinematics(self.m, self.d)
            self._kinematics_stale = False

    def link_pose(self, name: str) -> Pose:
        bid = self._link_id(name, self._body)
        self._ensure_kinematics()
        return Pose(self.d.xpos[bid].copy(), self.d.xquat[bid].copy())

    def object_pose(self, name: str) -> Pose:
        bid = self._object_id(name, self._obj_body)
        self._ensure_kinematics()
        return Pose(self.d.xpos[bid].copy(), self.d.xquat[bid].copy())

    def object_velocity(self, name: str):
        qadr, dadr = self._object_id(name, self._obj_qadr)
        if qadr is None:
            return np.zeros(3), np.zeros(3)
        # A free joint's qvel holds the linear velocity in the world frame and the angular
        # velocity in the body frame.
        lin = self.d.qvel[dadr:dadr + 3].copy()
        self._ensure_kinematics()
        rot = self.d.xmat[self._obj_body[name]].reshape(3, 3)
        return lin, rot @ self.d.qvel[dadr + 3:dadr + 6]

    def set_object_pose(self, name, position, quaternion=None, linear_velocity=None) -> None:
        qadr, dadr = self._object_id(name, self._obj_qadr)
        pos = np.asarray(position, dtype=float).reshape(3)
        quat = None if quaternion is None else np.asarray(quaternion, float).reshape(4)
        if qadr is None:
            self.d.mocap_pos[dadr] = pos
            if quat is not None:
                self.d.mocap_quat[dadr] = quat / np.linalg.norm(quat)
        else:
            self.d.qpos[qadr:qadr + 3] = pos
            if quat is not None:
                self.d.qpos[qadr + 3:qadr + 7] = quat / np.linalg.norm(quat)
            self.d.qvel[dadr:dadr + 6] = 0.0
            if linear_velocity is not None:
                self.d.qvel[dadr:dadr + 3] = np.asarray(linear_velocity, float).reshape(3)
        self._kinematics_stale = self._forward_stale = True

    def contact_forces(self, body: str | None = None) -> list[Contact]:
        if body is not None and body not in self._body and body not in self._obj_body \
                and body != GROUND:
            from ..errors import UnknownNameError
            raise UnknownNameError("body", body, [*self.link_names, *self.objects, GROUND])
        self._ensure_forward()
        ncon = self.d.ncon
        if ncon == 0:
            return []
        # read the contact arrays once; indexing d.contact[i] per contact is slow
        con = self.d.contact
        geoms, frames, positions = con.geom, con.frame.reshape(-1, 3, 3), con.pos
        owner = self._geom_owner
        out = []
        for i in range(ncon):
            a, b = owner[geoms[i, 0]], owner[geoms[i, 1]]
            if body is not None and body != a and body != b:
                continue
            mujoco.mj_contactForce(self.m, self.d, i, self._f6)
            frame = frames[i]
            normal = frame[0].copy()
            # the force geom1 exerts on geom2, in the world frame
            friction = self._f6[1] * frame[1] + self._f6[2] * frame[2]
            if body is not None and b == body and a != body:
                a, b, normal, friction = b, a, -normal, -friction
            out.append(Contact(a, b, positions[i].copy(), normal,
                               float(max(self._f6[0], 0.0)), friction))
        return out

    # ----- dynamics queries -----------------------------------------------------------------
    def _scratch_at(self, q, dq=None) -> mujoco.MjData:
        s = self._scratch
        s.qpos[:] = self.d.qpos
        s.qvel[:] = 0.0
        s.qpos[self._qadr] = self.sync_state().q if q is None else self._joint_vector(q, "q")
        if dq is not None:
            s.qvel[self._dadr] = dq
        return s

    def jacobian(self, link: str, q=None) -> np.ndarray:
        bid = self._link_id(link, self._body)
        s = self._scratch_at(q)
        mujoco.mj_kinematics(self.m, s)
        mujoco.mj_comPos(self.m, s)
        jp, jr = self._jac
        mujoco.mj_jacBody(self.m, s, jp, jr, bid)
        return np.vstack([jp[:, self._dadr], jr[:, self._dadr]])

    def mass_matrix(self, q=None) -> np.ndarray:
        s = self._scratch_at(q)
        mujoco.mj_kinematics(self.m, s)
        mujoco.mj_comPos(self.m, s)
        mujoco.mj_crb(self.m, s)
        mujoco.mj_fullM(self.m, s, self._full_m)
        # MuJoCo adds armature to M's diagonal; the interface's M is the rigid-body one
        full = self._full_m[np.ix_(self._dadr, self._dadr)].copy()
        return full - np.diag(self.m.dof_armature[self._dadr])

    def _rne(self, q, dq, ddq) -> np.ndarray:
        s = self._scratch_at(q, dq)
        s.qacc[:] = 0.0
        if ddq is not None:
            s.qacc[self._dadr] = ddq
        mujoco.mj_kinematics(self.m, s)
        mujoco.mj_comPos(self.m, s)
        mujoco.mj_crb(self.m, s)
        mujoco.mj_comVel(self.m, s)
        mujoco.mj_rne(self.m, s, 1 if ddq is not None else 0, self._rne_out)
        tau = self._rne_out[self._dadr].copy()
        if ddq is not None:  # mj_rne's M includes armature; remove it (rigid body only)
            tau -= self.m.dof_armature[self._dadr] * ddq
        return tau

    def gravity_torques(self, q=None) -> np.ndarray:
        return self._rne(q, None, None)

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        return self._rne(self._joint_vector(q, "q"), self._joint_vector(dq, "dq"),
                         self._joint_vector(ddq, "ddq"))

    # ----- parameters -----------------------------------------------------------------------
    def link_inertial(self, link: str):
        bid = self._link_id(link, self._body)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, self.m.body_iquat[bid])
        rot = rot.reshape(3, 3)
        inertia = rot @ np.diag(self.m.body_inertia[bid]) @ rot.T
        return float(self.m.body_mass[bid]), self.m.body_ipos[bid].copy(), inertia

    def link_mass(self, link: str) -> float:
        return float(self.m.body_mass[self._link_id(link, self._body)])

    def set_link_mass(self, link: str, mass: float) -> None:
        bid = self._link_id(link, self._body)
        if not (np.isfinite(mass) and mass > 0):
            raise InvalidArgument(f"link {link!r}: mass must be > 0 kg, got {mass}")
        # scale the inertia with the mass so the radius of gyration is kept
        old = self.m.body_mass[bid]
        if old > 0:
            self.m.body_inertia[bid] *= mass / old
        self.m.body_mass[bid] = mass
        # Refresh the mass-dependent constants (body_subtreemass...). mj_setConst runs the model
        # at qpos0 in the data it is given, so it gets the scratch data, not the live state; it
        # also recounts gravcomp bodies, so they must be switched on while it runs.
        self.m.body_gravcomp[self._robot_bodies] = 1.0
        mujoco.mj_setConst(self.m, self._scratch)
        on, self._gravcomp_on = self._gravcomp_on, None
        self._set_gravcomp(bool(on))

    def set_joint_dynamics(self, joint: str, damping=None, friction=None) -> None:
        dof = self._dadr[self._joint_id(joint)]
        if damping is not None:
            self.m.dof_damping[dof] = float(damping)
        if friction is not None:
            self.m.dof_frictionloss[dof] = float(friction)

    def set_gravity(self, gravity) -> None:
        self.gravity = np.asarray(gravity, dtype=float).reshape(3)
        self.m.opt.gravity[:] = self.gravity

    def set_friction(self, body: str, friction: float) -> None:
        bid = self._body.get(body, self._obj_body.get(body))
        if bid is None:
            from ..errors import UnknownNameError
            raise UnknownNameError("body", body, [*self.link_names, *self.objects])
        geoms = np.flatnonzero(self.m.geom_bodyid == bid)
        self.m.geom_friction[geoms, 0] = float(friction)

    def _render(self, width, height, eye, target, fovy) -> np.ndarray:
        self._ensure_forward()
        if self._renderer is None or self._renderer_size != (width, height):
            try:
                self._renderer = mujoco.Renderer(self.m, height, width)
            except Exception as exc:  # GL context creation fails in many backend-specific ways
                raise CapabilityMissing(
                    f"MuJoCo offscreen rendering needs OpenGL ({exc}). Install Mesa "
                    "(apt-get install libegl1 libgl1-mesa-dri) and set MUJOCO_GL=egl, or "
                    "install libosmesa6 and set MUJOCO_GL=osmesa") from None
            self._renderer_size = (width, height)
        offset = eye - target
        cam = mujoco.MjvCamera()
        cam.lookat[:] = target
        cam.distance = float(np.linalg.norm(offset))
        cam.azimuth = float(np.degrees(np.arctan2(offset[1], offset[0]))) + 180.0
        cam.elevation = -float(np.degrees(np.arcsin(offset[2] / cam.distance)))
        self.m.vis.global_.fovy = fovy
        self._renderer.update_scene(self.d, camera=cam)
        return self._renderer.render().copy()

    def close(self) -> None:
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
        self._renderer = None
        self.m = self.d = self._scratch = None


ENGINE_CLASS = MujocoEngine

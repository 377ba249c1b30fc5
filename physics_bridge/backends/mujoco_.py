"""MuJoCo adapter.

The URDF goes through MuJoCo's own importer with fixed links kept, visuals kept and paths left
absolute, then the spec is completed by the rules of `model.mujoco_spec` (joint dynamics,
limits, effort, one actuator per joint, collision filtering), which are also the rules of the
MJCF that `urdf-fix` writes; ground and objects are added here.

Actuation is a MuJoCo `general` actuator per joint whose gain and bias are rewritten when the
control mode changes: force = ctrl + bias1*q + bias2*dq. Torque mode sets the bias to zero and
ctrl = tau; PD mode sets ctrl = kp*q_des + kd*dq_des, bias1 = -kp, bias2 = -kd, which is exactly
kp*(q_des - q) + kd*(dq_des - dq) evaluated inside every mj_step. Gravity compensation is MuJoCo's
body `gravcomp` routed through the actuators (`actuatorgravcomp`), so the joint's actuator force
range (the URDF effort) clamps PD + g(q) together, as the shared interface specifies.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from ..engine import (GROUND, NATIVE, UNSUPPORTED, BasePhysicsEngine, Capabilities, Contact,
                      Feature, JointState, Pose)
from ..errors import CapabilityMissing, ModelLoadError, SimulationDiverged
from ..model import Inertial
from ..model.meshes import MUJOCO_FORMATS, with_readable_meshes
from ..mujoco_messages import route_to_logging
from ..model.mujoco_spec import (DEFAULT_FRICTION, actuator_name, add_torque_actuators,
                                 apply_joint_properties, exclude_self_collision_pairs,
                                 urdf_for_mujoco)
from ..objects import SceneObject

route_to_logging()  # not MuJoCo's stdout and MUJOCO_LOG.TXT: steps raise SimulationDiverged

# Collision bit masks. Robot geoms are type 1 and collide with type 2 (world, objects); objects
# and the ground are type 2 and collide with both. Self-collision adds bit 1 to the robot's
# affinity; the link pairs the interface never lets touch are excluded explicitly.
_ROBOT_TYPE, _WORLD_TYPE = 1, 2

_INSTABILITY_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                         mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADCTRL)
_INSTABILITY_INDEX = np.array([int(w) for w in _INSTABILITY_WARNINGS])

_GEOM_TYPES = {"box": mujoco.mjtGeom.mjGEOM_BOX, "sphere": mujoco.mjtGeom.mjGEOM_SPHERE}

_new_tuple = tuple.__new__
_UNIT_GAIN = object()  # gainprm holds 1: the actuators are torque motors

# what a batch saves before it runs, to replay it step by step when it went unstable
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def _fast_index(idx: np.ndarray):
    """A slice when the indices are contiguous: slicing MuJoCo's arrays costs far less than
    fancy indexing, and the control path indexes them on every call."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


class MujocoEngine(BasePhysicsEngine):
    """A robot in MuJoCo, behind the shared interface."""

    backend = "mujoco"
    CAPABILITIES = Capabilities(
        features={
            Feature.INERTIA_FROM_FILE: NATIVE, Feature.JOINT_DAMPING: NATIVE,
            Feature.JOINT_FRICTION: NATIVE, Feature.ARMATURE: NATIVE,
            Feature.EFFORT_LIMITS: NATIVE, Feature.VELOCITY_LIMITS: UNSUPPORTED,
            Feature.POSITION_LIMITS: NATIVE, Feature.MIMIC_JOINTS: NATIVE,
            Feature.PD_CONTROL: NATIVE, Feature.GRAVITY_COMPENSATION: NATIVE,
            Feature.SELF_COLLISION: NATIVE, Feature.CONTACTS: NATIVE, Feature.RENDERING: NATIVE,
        },
        notes={
            Feature.POSITION_LIMITS: "soft constraint (solref 5 ms): a few mrad of overshoot",
            Feature.VELOCITY_LIMITS: "read from the URDF (model.velocity_limits), not enforced",
            Feature.PD_CONTROL: "affine actuator evaluated inside mj_step",
            Feature.GRAVITY_COMPENSATION: "body gravcomp through the actuators, clamped to effort",
            Feature.ARMATURE: "reflected inertia added to the joint's diagonal of M",
            Feature.MIMIC_JOINTS: "joint equality constraint",
            Feature.RENDERING: "mujoco.Renderer; needs an offscreen OpenGL (MUJOCO_GL=egl|osmesa)",
        })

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
        # set_link_mass scales the inertia from the compiled values, never from the last
        # setting: a factor applied to the previous one drifts in the last bits over many
        # resets (domain randomisation), so an episode would depend on the ones before it
        self._loaded_mass = self.m.body_mass.copy()
        self._loaded_inertia = self.m.body_inertia.copy()
        self._index_model()
        self._kinematics_stale = True
        self._forward_stale = True
        self._collision_stale = True
        self._renderer, self._renderer_size = None, None
        self.reset()

    # ----- construction ---------------------------------------------------------------------
    def _build_spec(self) -> mujoco.MjSpec:
        model = self.model
        try:
            if model.format == "mjcf":
                spec = mujoco.MjSpec.from_file(str(model.path))
            else:
                urdf = ET.fromstring(model.source_text)
                with_readable_meshes(urdf, MUJOCO_FORMATS, model.path)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    spec = mujoco.MjSpec.from_string(
                        urdf_for_mujoco(ET.tostring(urdf, encoding="unicode")))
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
        # MuJoCo's default 4096² shadow map dominates a frame on a software renderer (Mesa
        # llvmpipe under EGL); 1024² keeps the shadows and made a 480x360 frame 1.7x faster here.
        spec.visual.quality.shadowsize = 1024

        robot_bodies = [b for b in spec.bodies if b.name in model.link_names]
        for body in robot_bodies:
            body.gravcomp = 1.0  # switched on and off at run time through m.body_gravcomp
        if not self.fixed_base:
            root = next(b for b in robot_bodies if b.name == model.root_link)
            root.add_freejoint(name="__base_free")
        affinity = _WORLD_TYPE | (_ROBOT_TYPE if self.self_collision else 0)
        if self.self_collision:
            exclude_self_collision_pairs(spec, model)
        for body in robot_bodies:
            for geom in body.geoms:
                if geom.contype or geom.conaffinity:  # collision geom (visuals are 0/0)
                    geom.contype, geom.conaffinity = _ROBOT_TYPE, affinity
                    geom.friction = DEFAULT_FRICTION
        apply_joint_properties(spec, model, self.dt)
        for joint in model.joints:
            spec.joint(joint.name).actgravcomp = True
        # every joint, mimic followers included: the PD law drives them all
        add_torque_actuators(spec, model, joints=model.joints, limit_ctrl=False)
        if self.ground:
            plane = spec.worldbody.add_geom()
            plane.name = GROUND
            plane.type = mujoco.mjtGeom.mjGEOM_PLANE
            plane.size = [0, 0, 1]
            plane.contype, plane.conaffinity = _WORLD_TYPE, _ROBOT_TYPE | _WORLD_TYPE
            plane.friction = DEFAULT_FRICTION
            plane.rgba = [0.75, 0.78, 0.82, 1.0]
            light = spec.worldbody.add_light()
            light.pos = [0.0, 0.0, 3.0]
            light.dir = [0.0, 0.0, -1.0]
        for obj in self.objects.values():
            self._add_object(spec, obj)
        return spec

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
        geom.type = _GEOM_TYPES[obj.kind]
        geom.size = list(obj.half_size()) + [0.0] * (3 - len(obj.half_size()))
        geom.rgba = obj.rgba
        geom.friction = [obj.friction, *DEFAULT_FRICTION[1:]]
        geom.contype = _WORLD_TYPE
        geom.conaffinity = (_ROBOT_TYPE if obj.collides_with_robot else 0) | _WORLD_TYPE
        if obj.is_static:
            geom.mass = 0.0

    def _index_model(self) -> None:
        m = self.m
        jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.joint_names]
        self._qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self._dadr = np.array([m.jnt_dofadr[j] for j in jids])
        self._act = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator_name(n))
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
        # the owner of each geom as a plain list: a per-step contact check reads a handful of
        # contacts, for which list indexing costs a fraction of numpy's fancy indexing
        self._geom_owner = []
        for g in range(m.ngeom):
            bid = int(m.geom_bodyid[g])
            self._geom_owner.append(
                GROUND if bid == 0 else mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, bid))
        self._link_ids: dict = {}
        self._initial_qpos = self.d.qpos.copy()
        self._initial_mocap = (self.d.mocap_pos.copy(), self.d.mocap_quat.copy())
        self._jac = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        self._full_m = np.zeros((m.nv, m.nv))
        self._rne_out = np.zeros(m.nv)
        self._f6 = np.zeros(6)
        self._saved = np.zeros(mujoco.mj_stateSize(m, _STATE))
        self._hold_views()

    def _hold_views(self) -> None:
        """Views of the MjData/MjModel arrays the per-call path reads and writes.

        MuJoCo's Python arrays are views of the memory of m and d: they stay valid, and see
        every change, for as long as m and d live (neither is ever reallocated; mj_resetData
        and mj_setConst write in place), so they are taken once here instead of being rebuilt
        from pybind attribute lookups on every call. Only a contiguous joint set has views (a
        slice); otherwise the indexed reads and writes of the general path are used."""
        m, d = self.m, self.d
        self._warning_count = d.warning.number  # one counter per mjtWarning
        self._xpos, self._xquat = d.xpos, d.xquat
        self._views = all(isinstance(ix, slice) for ix in (self._q_ix, self._d_ix, self._act_ix))
        if self._views:
            self._q_view, self._dq_view = d.qpos[self._q_ix], d.qvel[self._d_ix]
            self._tau_view, self._ctrl_view = d.qfrc_actuator[self._d_ix], d.ctrl[self._act_ix]
            bias = m.actuator_biasprm[self._act_ix]
            self._bias_q, self._bias_dq = bias[:, 1], bias[:, 2]
            self._gain_view = m.actuator_gainprm[self._act_ix, 0]
        self._pd_terms = np.empty(self.n_joints), np.empty(self.n_joints)
        # the gain arrays whose negatives biasprm holds now; None once anything else wrote it
        self._bias_gains = None
        # what gainprm holds: _UNIT_GAIN (1, a torque motor), or the kp array of a servo
        self._gain_now = _UNIT_GAIN

    # ----- state ----------------------------------------------------------------------------
    def _current_time(self) -> float:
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
        self._kinematics_stale = self._forward_stale = self._collision_stale = False

    def _sync_state(self) -> JointState:
        d = self.d
        if self._views:
            # tuple.__new__ builds the same NamedTuple without its Python-level __new__ (a
            # third of the cost of this read at 1 kHz)
            return _new_tuple(JointState, (d.time, self._q_view.copy(), self._dq_view.copy(),
                                           self._tau_view.copy()))
        return JointState(float(d.time), d.qpos[self._q_ix].copy(), d.qvel[self._d_ix].copy(),
                          d.qfrc_actuator[self._d_ix].copy())

    # ----- actuation ------------------------------------------------------------------------
    def _set_torque(self, tau) -> None:
        self.m.actuator_biasprm[self._act_ix, 1:3] = 0.0
        self._bias_gains = None
        self._unit_gain()
        self._set_gravcomp(False)
        self.d.ctrl[self._act_ix] = tau

    def _set_pd(self, q_des, dq_des, kp, kd, gravity_compensation) -> None:
        if not self._views:
            bias = self.m.actuator_biasprm[self._act_ix]
            bias[:, 1] = -kp
            bias[:, 2] = -kd
            self.m.actuator_biasprm[self._act_ix] = bias
            self._set_gravcomp(gravity_compensation)
            self.d.ctrl[self._act_ix] = kp * q_des + kd * dq_des
            return
        # The same forces as above, into held arrays. biasprm is written only here and in
        # _set_torque, so when kp and kd are the very arrays of the last call, biasprm still
        # holds their negatives: the base class hands over the same read-only arrays for the
        # same gains (its gain check remembers them), and any other gain array is a new object
        # (held here, so its identity cannot be reused by another array).
        last = self._bias_gains
        if last is None or last[0] is not kp or last[1] is not kd:
            np.negative(kp, out=self._bias_q)
            np.negative(kd, out=self._bias_dq)
            self._bias_gains = (kp, kd)
        if gravity_compensation is not self._gravcomp_on:  # a bool, or None when unknown
            self._set_gravcomp(gravity_compensation)
        if dq_des is self._zeros:
            # Without dq_des the motor works as a position servo: gain kp, ctrl q_des, so the
            # force kp*q_des + bias needs no arithmetic here. It is the torque motor's force
            # bit for bit: there ctrl = kp*q_des + kd*0 differs from kp*q_des only by turning
            # -0.0 into +0.0, and the affine bias MuJoCo adds is never -0.0 (it includes
            # biasprm[0] = +0.0), so both sums give +0.0 there; tests/test_fast_path.py checks
            # the forces bit for bit on states, targets and gains with exact zeros and -0.0.
            if self._gain_now is not kp:
                self._gain_view[:] = kp
                self._gain_now = kp
            self._ctrl_view[:] = q_des
            return
        self._unit_gain()
        p_term, d_term = self._pd_terms
        np.multiply(kp, q_des, out=p_term)
        np.multiply(kd, dq_des, out=d_term)
        np.add(p_term, d_term, out=self._ctrl_view)

    def _unit_gain(self) -> None:
        """gainprm back to 1: ctrl is the whole command (a torque, or kp*q_des + kd*dq_des)."""
        if self._gain_now is not _UNIT_GAIN:
            self.m.actuator_gainprm[self._act_ix, 0] = 1.0
            self._gain_now = _UNIT_GAIN

    def _set_gravcomp(self, on: bool) -> None:
        if on != self._gravcomp_on:
            self.m.body_gravcomp[self._bodies_ix] = 1.0 if on else 0.0
            self._gravcomp_on = on

    def _step(self, n: int) -> None:
        m, d = self.m, self.d
        count = self._warning_count
        before = count.tolist()  # all the counters: a list copy costs less than an index
        start = d.time
        if n > 1:  # kept to replay the batch if it fails (1-2 µs, against 6 µs per step)
            mujoco.mj_getState(m, d, self._saved, _STATE)
        mujoco.mj_step(m, d, n)  # positional: pybind parses keywords more slowly
        self._kinematics_stale = self._forward_stale = self._collision_stale = True
        # On NaN or huge values MuJoCo logs a warning, resets the state to qpos0 and time to 0,
        # and carries on with the batch: that reset must surface as divergence, at the time of
        # the first bad step (the end time would say t=1 for a blow-up at t=0 in step(500)).
        if count.tolist() != before:
            changed = count[_INSTABILITY_INDEX] != np.array(before)[_INSTABILITY_INDEX]
            if changed.any():
                raise (self._replay(n) if n > 1 else None) or self._unstable(changed,
                                                                            float(start))

    def _first_failure(self, n: int, exc):
        # the batch ran in C: find its first bad step by running it again one step at a time
        return (self._replay(n) if n > 1 else None) or exc

    def _replay(self, n: int):
        """Run the last batch again from its saved start, checking every step; the divergence
        at the first bad one, or None if the replay does not fail."""
        m, d = self.m, self.d
        mujoco.mj_setState(m, d, self._saved, _STATE)
        self._kinematics_stale = self._forward_stale = self._collision_stale = True
        warnings = d.warning
        for _ in range(n):
            start = float(d.time)
            before = warnings.number[_INSTABILITY_INDEX]
            mujoco.mj_step(m, d)
            changed = warnings.number[_INSTABILITY_INDEX] != before
            if changed.any():
                return self._unstable(changed, start)
            try:
                self._check_state(float(d.time), d.qpos[self._q_ix], d.qvel[self._d_ix])
            except SimulationDiverged as exc:
                return exc
        return None

    def _unstable(self, changed: np.ndarray, time: float) -> SimulationDiverged:
        """The divergence MuJoCo's instability warnings report, at `time`."""
        warning = _INSTABILITY_WARNINGS[int(np.flatnonzero(changed)[0])]
        info = int(self.d.warning[warning].lastinfo)
        if warning == mujoco.mjtWarning.mjWARN_BADCTRL:
            index = np.flatnonzero(self._act == info)
        else:  # BADQACC/BADQVEL report a dof, BADQPOS a qpos address
            index = np.flatnonzero((self._dadr if warning != mujoco.mjtWarning.mjWARN_BADQPOS
                                    else self._qadr) == info)
        if index.size:
            joint = self.joint_names[int(index[0])]
        else:  # the free joint of an object: name the object
            qpos = warning == mujoco.mjtWarning.mjWARN_BADQPOS
            joint = next((f"object {name}" for name, (qadr, dadr) in self._obj_qadr.items()
                          if qadr is not None
                          and 0 <= info - (qadr if qpos else dadr) < (7 if qpos else 6)),
                         f"index {info}")
        return SimulationDiverged(time, joint, float("nan"), self.backend)

    # ----- scene queries --------------------------------------------------------------------
    def _ensure_forward(self) -> None:
        # mj_step leaves poses and contacts at the state before its last integration; bring
        # them to the current state without touching the state itself.
        if self._forward_stale:
            mujoco.mj_forward(self.m, self.d)
            self._forward_stale = self._kinematics_stale = self._collision_stale = False

    def _ensure_kinematics(self) -> None:
        if self._kinematics_stale:
            mujoco.mj_kinematics(self.m, self.d)
            self._kinematics_stale = False

    def _ensure_collisions(self) -> None:
        # The contact set depends on the positions alone: kinematics plus collision detection
        # find the same contacts as mj_forward (checked over Pick's grasps) at a third of
        # its cost. It overwrites d.contact; the next full query runs mj_forward again.
        if self._collision_stale:
            self._ensure_kinematics()
            mujoco.mj_collision(self.m, self.d)
            self._collision_stale = False

    def _touching(self, body: str) -> frozenset:
        self._ensure_collisions()
        n = self.d.ncon
        if n == 0:
            return frozenset()
        owner, found = self._geom_owner, set()
        for g1, g2 in self.d.contact.geom[:n].tolist():
            a, b = owner[g1], owner[g2]
            if a == body:
                found.add(b)
            if b == body:
                found.add(a)
        return frozenset(found)

    def _link_positions(self, names: tuple) -> np.ndarray:
        ids = self._link_ids.get(names)
        if ids is None:
            ids = self._link_ids[names] = np.array([self._body[n] for n in names], dtype=int)
        self._ensure_kinematics()
        return self.d.xpos[ids]

    def _link_pose(self, name: str) -> Pose:
        bid = self._body[name]
        if self._kinematics_stale:
            self._ensure_kinematics()
        return Pose(self._xpos[bid].copy(), self._xquat[bid].copy())

    def _object_pose(self, name: str) -> Pose:
        bid = self._obj_body[name]
        self._ensure_kinematics()
        return Pose(self.d.xpos[bid].copy(), self.d.xquat[bid].copy())

    def _object_velocity(self, name: str):
        qadr, dadr = self._obj_qadr[name]
        if qadr is None:
            return np.zeros(3), np.zeros(3)
        # A free joint's qvel holds the linear velocity in the world frame and the angular
        # velocity in the body frame.
        lin = self.d.qvel[dadr:dadr + 3].copy()
        self._ensure_kinematics()
        rot = self.d.xmat[self._obj_body[name]].reshape(3, 3)
        return lin, rot @ self.d.qvel[dadr + 3:dadr + 6]

    def _set_object_pose(self, name, position, quaternion, linear_velocity) -> None:
        qadr, dadr = self._obj_qadr[name]
        if qadr is None:
            self.d.mocap_pos[dadr] = position
            if quaternion is not None:
                self.d.mocap_quat[dadr] = quaternion
        else:
            self.d.qpos[qadr:qadr + 3] = position
            if quaternion is not None:
                self.d.qpos[qadr + 3:qadr + 7] = quaternion
            self.d.qvel[dadr:dadr + 6] = 0.0
            if linear_velocity is not None:
                self.d.qvel[dadr:dadr + 3] = linear_velocity
        self._kinematics_stale = self._forward_stale = self._collision_stale = True

    def _contacts(self) -> list[Contact]:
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
            mujoco.mj_contactForce(self.m, self.d, i, self._f6)
            frame = frames[i]
            # the force geom1 exerts on geom2, in the world frame
            friction = self._f6[1] * frame[1] + self._f6[2] * frame[2]
            out.append(Contact(owner[geoms[i, 0]], owner[geoms[i, 1]], positions[i].copy(),
                               frame[0].copy(), float(max(self._f6[0], 0.0)), friction))
        return out

    # ----- dynamics queries -----------------------------------------------------------------
    def _scratch_at(self, q, dq=None) -> mujoco.MjData:
        s = self._scratch
        s.qpos[:] = self.d.qpos
        s.qvel[:] = 0.0
        s.qpos[self._qadr] = q
        if dq is not None:
            s.qvel[self._dadr] = dq
        return s

    def _jacobian(self, link: str, q) -> np.ndarray:
        bid = self._body[link]
        s = self._scratch_at(q)
        mujoco.mj_kinematics(self.m, s)
        mujoco.mj_comPos(self.m, s)
        jp, jr = self._jac
        mujoco.mj_jacBody(self.m, s, jp, jr, bid)
        return np.vstack([jp[:, self._dadr], jr[:, self._dadr]])

    def _mass_matrix(self, q) -> np.ndarray:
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
        # mj_rne works on the bodies alone: armature (which mj_crb adds to M) is not in it
        mujoco.mj_rne(self.m, s, 1 if ddq is not None else 0, self._rne_out)
        return self._rne_out[self._dadr].copy()

    def _gravity_torques(self, q) -> np.ndarray:
        return self._rne(q, None, None)

    def _inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        return self._rne(q, dq, ddq)

    # ----- parameters -----------------------------------------------------------------------
    def _link_inertial(self, link: str) -> Inertial:
        bid = self._body[link]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, self.m.body_iquat[bid])
        rot = rot.reshape(3, 3)
        inertia = rot @ np.diag(self.m.body_inertia[bid]) @ rot.T
        return Inertial(float(self.m.body_mass[bid]), tuple(self.m.body_ipos[bid].tolist()),
                        tuple(map(tuple, inertia.tolist())))

    def link_mass(self, link: str) -> float:
        self._check_name(link, self._links, "link")
        return float(self.m.body_mass[self._body[link]])

    def _set_link_mass(self, link: str, mass: float) -> None:
        bid = self._body[link]
        # scale the loaded inertia with the mass so the radius of gyration is kept
        loaded = self._loaded_mass[bid]
        if loaded > 0:
            self.m.body_inertia[bid] = self._loaded_inertia[bid] * (mass / loaded)
        self.m.body_mass[bid] = mass
        # Refresh the mass-dependent constants (body_subtreemass...). mj_setConst runs the model
        # at qpos0 in the data it is given, so it gets the scratch data, not the live state; it
        # also recounts gravcomp bodies, so they must be switched on while it runs.
        self.m.body_gravcomp[self._robot_bodies] = 1.0
        mujoco.mj_setConst(self.m, self._scratch)
        on, self._gravcomp_on = self._gravcomp_on, None
        self._set_gravcomp(bool(on))

    def _set_joint_dynamics(self, index: int, damping, friction) -> None:
        dof = self._dadr[index]
        if damping is not None:
            self.m.dof_damping[dof] = damping
        if friction is not None:
            self.m.dof_frictionloss[dof] = friction

    def _set_gravity(self, gravity) -> None:
        self.m.opt.gravity[:] = gravity

    def _set_friction(self, body: str, friction: float) -> None:
        if body == GROUND:
            geoms = np.flatnonzero(self.m.geom_bodyid == 0)
        else:
            bid = self._body.get(body, self._obj_body.get(body))
            geoms = np.flatnonzero(self.m.geom_bodyid == bid)
        self.m.geom_friction[geoms, 0] = friction

    def _render(self, width, height, eye, target, fovy) -> np.ndarray:
        return self._draw(width, height, eye, target, fovy).copy()

    def _robot_mask(self, width, height, eye, target, fovy) -> np.ndarray:
        self._renderer_for(width, height).enable_segmentation_rendering()
        try:
            seg = self._draw(width, height, eye, target, fovy)
        finally:
            self._renderer.disable_segmentation_rendering()
        ids, types = seg[:, :, 0], seg[:, :, 1]
        robot_geom = np.isin(self.m.geom_bodyid, self._robot_bodies)
        geom = (types == int(mujoco.mjtObj.mjOBJ_GEOM)) & (ids >= 0)
        return geom & robot_geom[np.where(geom, ids, 0)]

    def _renderer_for(self, width, height) -> mujoco.Renderer:
        if self._renderer is None or self._renderer_size != (width, height):
            if self._renderer is not None:
                self._renderer.close()
            # the offscreen buffer is allocated at the model's offwidth x offheight: at the
            # spec's 2048² a software renderer took 0.6-2 s to make the context, at the
            # image's own size 0.2-0.3 s (rendering options only; no effect on the physics)
            self.m.vis.global_.offwidth, self.m.vis.global_.offheight = width, height
            try:
                self._renderer = mujoco.Renderer(self.m, height, width)
            except Exception as exc:  # GL context creation fails in many backend-specific ways
                raise CapabilityMissing(
                    f"MuJoCo offscreen rendering needs OpenGL ({exc}). Install Mesa "
                    "(apt-get install libegl1 libgl1-mesa-dri) and set MUJOCO_GL=egl, or "
                    "install libosmesa6 and set MUJOCO_GL=osmesa") from None
            self._renderer_size = (width, height)
        return self._renderer

    def _draw(self, width, height, eye, target, fovy) -> np.ndarray:
        self._ensure_forward()
        renderer = self._renderer_for(width, height)
        offset = eye - target
        cam = mujoco.MjvCamera()
        cam.lookat[:] = target
        cam.distance = float(np.linalg.norm(offset))
        cam.azimuth = float(np.degrees(np.arctan2(offset[1], offset[0]))) + 180.0
        cam.elevation = -float(np.degrees(np.arcsin(offset[2] / cam.distance)))
        self.m.vis.global_.fovy = fovy
        renderer.update_scene(self.d, camera=cam)
        return renderer.render()

    def _close(self) -> None:
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
        self._renderer = None
        self.m = self.d = self._scratch = None


ENGINE_CLASS = MujocoEngine

"""MJCF robot -> URDF plus meshes, built from the compiled MjModel.

Working from `mujoco.MjModel` rather than from the XML means that defaults, classes,
`childclass`, includes, `<frame>`, `<replicate>`, the compiler settings (angle units,
`eulerseq`, `meshdir`, `autolimits`, `inertiafromgeom`, mesh scale and re-centring) and
`fromto` placements are already resolved when the converter sees them.

The written URDF, exactly:

- every MJCF body is a link of the same name whose frame is the MuJoCo body frame; its inertial
  is `<origin xyz=body_ipos rpy=rpy(body_iquat)>` with the principal moments `body_inertia`
  (zero products, so PyBullet does not re-diagonalise), floats written with no digit lost;
- the root is the robot's one top-level body when it hangs from the world without a joint, at
  the world origin, with its principal axes along its frame (or no mass), and the world holds
  no geometry (as robosuite's Panda does); otherwise a massless link `world` (MuJoCo's importer maps it onto its worldbody; PyBullet loads it as the
  fixed base);
- links are written parents first (MuJoCo's depth-first body order), which PyBullet's
  URDF_MAINTAIN_LINK_ORDER needs;
- a body with one hinge at its origin, or one slide, gets one URDF joint whose origin is the
  body pose in its parent; a hinge off the body origin, and every joint but the last of a body
  with several, gets a massless link `<body>__<joint>` carrying it, with the offsets composed in
  MuJoCo's order: Trans(p_i) Rot(a_i, q_i) Trans(-p_i);
- a joint's `ref` (qpos0) is folded into its origin (a rotation by -ref about the axis, or a
  translation by -ref along it), so URDF q equals MuJoCo qpos and limits carry over unchanged;
- limited hinges are revolute, unlimited ones continuous; slides are prismatic (unlimited: at
  +-1e9 m, recorded); damping and frictionloss are `<dynamics damping friction>`, armature is
  `<dynamics armature>` (this project's extension); effort follows `mjcf.joint_effort` (0, the
  URDF idiom for "no limit", where it gives none); velocity is 0 (MJCF has no speed limit);
- a body without a joint hangs on a fixed joint `<parent>__to__<body>`; sites, on request, are
  massless links on fixed joints;
- a linear joint equality is a `<mimic multiplier offset>` (refs included in the offset);
- geoms: `mjcf_geometry`.

Refused, naming the file and element and what to do (unless `drop` lets the converter weld or
drop them, with a record): free joints (a floating base), ball joints, tendons, plugins, flex,
equalities other than a linear joint coupling, and robots with no geom at all.
Everything URDF cannot hold is recorded (`mjcf_unsupported`).
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from ..errors import InvalidArgument, MjcfConversionError
from ..frames import matrix_rpy, rpy_matrix
from .mjcf import ARM_JOINTS, WORLD, body_name, compile_mjcf, joint_couplings, joint_effort, \
    joint_name, model_name
from .mjcf_geometry import CAPSULE_MODES, GeometryWriter, fmt, quat_matrix, transform, vec
from .mjcf_unsupported import Unsupported, dynamics_records, joint_records, model_records
from .mujoco_spec import URDF_COMPILER

__all__ = ["ConversionOptions", "MjcfConversion", "convert_mjcf", "convert_compiled",
           "DROPPABLE", "UNLIMITED_SLIDE"]

DROPPABLE = frozenset({"tendon", "equality", "plugin", "ball", "free"})
UNLIMITED_SLIDE = 1e9  # [m] the limits of a prismatic joint that MJCF leaves unlimited
_J = mujoco.mjtJoint
_OBJ = mujoco.mjtObj


@dataclass(frozen=True)
class ConversionOptions:
    """drop: kinds converted by welding ("free", "ball") or dropping ("tendon", "equality",
    "plugin") with a record instead of a refusal. capsule: see `mjcf_geometry`. sites: write each
    site as a massless link on a fixed joint. visual_groups: geom groups drawn as <visual>
    (MuJoCo's viewer shows 0, 1, 2). dummy_mass [kg]: mass of the dummy links that carry a
    joint; 0 is exact, and MuJoCo's own URDF import refuses a massless link that carries a joint
    followed by another (urdf-fix refuses any massless moving link), which 1e-9 kg satisfies at
    a ~1e-9 relative cost."""

    drop: frozenset = frozenset()
    capsule: str = "primitives"
    sites: bool = True
    visual_groups: tuple = (0, 1, 2)
    dummy_mass: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "drop", frozenset(self.drop))
        object.__setattr__(self, "visual_groups", tuple(int(g) for g in self.visual_groups))
        unknown = self.drop - DROPPABLE
        if unknown:
            raise InvalidArgument(f"drop: unknown kinds {sorted(unknown)}; valid: "
                                  f"{', '.join(sorted(DROPPABLE))}")
        if self.capsule not in CAPSULE_MODES:
            raise InvalidArgument(f"capsule must be one of {CAPSULE_MODES}, got "
                                  f"{self.capsule!r}")
        if not (0.0 <= self.dummy_mass < 1e-3):
            raise InvalidArgument(f"dummy_mass must be in [0, 1e-3) kg, got {self.dummy_mass}")

    def key(self) -> str:
        """The options as text, for cache keys."""
        return (f"drop={sorted(self.drop)} capsule={self.capsule} sites={self.sites} "
                f"groups={self.visual_groups} dummy={self.dummy_mass!r}")


@dataclass(frozen=True)
class MjcfConversion:
    """What the conversion wrote and what URDF could not hold. `joint_names` are the movable
    URDF joints in MuJoCo's joint order (PyBullet's too); `link_of_body` maps each MuJoCo body
    to its URDF link (the same name, `world` aside); `extras` keeps the values URDF has no place
    for (`mjcf_unsupported`)."""

    source: Path
    urdf: Path
    meshes: tuple[Path, ...]
    joint_names: tuple[str, ...]
    link_of_body: dict
    root_link: str
    unsupported: tuple[Unsupported, ...]
    extras: dict = field(repr=False)
    seconds: float = 0.0

    def summary(self) -> dict[str, int]:
        """How many records of each property."""
        out: dict[str, int] = {}
        for u in self.unsupported:
            out[u.property] = out.get(u.property, 0) + 1
        return out

    def to_dict(self) -> dict:
        return {"source": str(self.source), "urdf": self.urdf.name,
                "meshes": [p.name for p in self.meshes], "joints": list(self.joint_names),
                "root_link": self.root_link, "link_of_body": dict(self.link_of_body),
                "unsupported": [u.to_dict() for u in self.unsupported],
                "summary": self.summary(), "extras": self.extras, "seconds": self.seconds}


def _origin(parent: ET.Element, t: np.ndarray) -> None:
    rpy = matrix_rpy(t[:3, :3])
    error = float(np.abs(rpy_matrix(rpy) - t[:3, :3]).max())
    if error > 1e-12:  # matrix_rpy is exact to ~1e-16; anything else is a bug, not input
        raise RuntimeError(f"roll-pitch-yaw round trip off by {error:.1e}")
    ET.SubElement(parent, "origin", {"xyz": vec(t[:3, 3]), "rpy": vec(rpy)})


class _Converter:
    """One conversion: walks the compiled model body by body and builds the URDF tree."""

    def __init__(self, m: mujoco.MjModel, source: Path, out: Path, name: str,
                 options: ConversionOptions, mesh_inertia: dict[str, str]):
        self.m, self.source, self.out, self.name = m, source, out, name
        self.options = options
        self.unsupported: list[Unsupported] = []
        self.extras: dict = {"armature": {}, "stiffness": {}, "effort": {}, "joint_ref": {},
                             "actuators": [], "gravcomp": {}, "geom_contact": {},
                             "exclude_pairs": [], "mimic": {}, "dummy_links": [],
                             "site_links": {}, "keyframes": {}, "option": {},
                             "welded_joints": [], "mesh_inertia": {}}
        self.geometry = GeometryWriter(m, out, _origin, self.note, options.capsule,
                                       options.visual_groups, mesh_inertia)
        self.couplings = joint_couplings(m)
        self.links: set[str] = set()
        self.joints: set[str] = set()
        self.movable: list[str] = []
        self.link_of: dict[int, str] = {}

    def note(self, prop: str, element: str, action: str, severity: str = "info") -> None:
        self.unsupported.append(Unsupported(prop, element, action, severity))

    def refuse(self, element: str, message: str, hint: str) -> None:
        raise MjcfConversionError(self.source, message, element, hint)

    # ----- whole-model refusals, before anything is written ---------------------------------
    def check(self) -> None:
        m, drop = self.m, self.options.drop
        dropped = (("tendon", _OBJ.mjOBJ_TENDON, m.ntendon, "URDF has no tendons (spatial or "
                    "fixed)", "Remove the tendon and what uses it (actuators, equalities)"),
                   ("plugin", _OBJ.mjOBJ_PLUGIN, m.nplugin, "engine plugins have no URDF "
                    "equivalent", "Remove the <plugin> and its <instance>"))
        for kind, obj, count, message, what_to_do in dropped:
            for i in range(count):
                el = f"{kind} '{mujoco.mj_id2name(m, obj, i) or f'{kind}{i}'}'"
                if kind not in drop:
                    self.refuse(el, message, f"{what_to_do}, or convert the rest without it "
                                f"(urdf-fix --drop {kind})")
                self.note(kind, el, f"dropped (--drop {kind})", "warning")
        if m.nflex:
            self.refuse("flex", "deformable <flex>/<flexcomp> bodies have no URDF equivalent",
                        "Remove them from the robot file")
        for j in range(m.njnt):
            kind = int(m.jnt_type[j])
            body = body_name(m, int(m.jnt_bodyid[j]))
            el = f"joint '{joint_name(m, j)}'"
            if kind == _J.mjJNT_FREE and "free" not in drop:
                self.refuse(f"{el} (free joint of body '{body}')",
                            "a floating base cannot be written in URDF",
                            "Remove the <freejoint> to weld the base to the world (then load "
                            "it with a fixed base), or let the converter weld it at its MJCF "
                            "pose (urdf-fix --drop free)")
            if kind == _J.mjJNT_BALL and "ball" not in drop:
                self.refuse(f"{el} (ball joint of body '{body}')",
                            "URDF has no ball joint, and three hinges are not equivalent (other "
                            "state, singular at gimbal lock)",
                            "Replace it by hinges in the MJCF, or weld it (urdf-fix --drop "
                            "ball)")
        if not any(m.geom_bodyid[g] != 0 for g in range(m.ngeom)):
            sites = [mujoco.mj_id2name(m, _OBJ.mjOBJ_SITE, s) or f"site{s}"
                     for s in range(m.nsite)]
            what = f"only sites {sites[:5]}" if sites else "no geom and no site"
            self.refuse(f"worldbody ({m.nbody - 1} bodies)", f"the robot has no geom ({what}): "
                        "nothing to draw or collide, and no geometry for its inertia",
                        "Add visual and collision geoms to the bodies before converting")
        for e in range(m.neq):
            name = mujoco.mj_id2name(m, _OBJ.mjOBJ_EQUALITY, e) or f"equality{e}"
            el = f"equality '{name}'"
            follower = next((f for f, c in self.couplings.items() if c[3] == e), None)
            if follower is not None:
                leader, multiplier, offset, _ = self.couplings[follower]
                self.note("equality softness", el, f"written as <mimic> of "
                          f"'{joint_name(m, leader)}' (multiplier {multiplier:g}, offset "
                          f"{offset:g}); its solref {m.eq_solref[e].tolist()} is lost (hard in "
                          "PyBullet's JOINT_GEAR constraint)")
                if not m.eq_active0[e]:
                    self.note("equality active", el, "inactive at start in the MJCF; <mimic> "
                              "is always active", "warning")
                continue
            kinds = {int(mujoco.mjtEq.mjEQ_CONNECT): "a connect (closed loop)",
                     int(mujoco.mjtEq.mjEQ_WELD): "a weld (closed loop)",
                     int(mujoco.mjtEq.mjEQ_TENDON): "a tendon equality",
                     int(mujoco.mjtEq.mjEQ_JOINT): "a polynomial coupling or single-joint lock"}
            message = f"{kinds.get(int(m.eq_type[e]), 'this equality')} has no URDF equivalent"
            if "equality" not in drop:
                self.refuse(el, message, "Remove it, or convert without it (urdf-fix --drop "
                            "equality)")
            self.note("equality", el, f"{message}: dropped (--drop equality)", "warning")

    # ----- links and joints -----------------------------------------------------------------
    def new_link(self, robot: ET.Element, name: str, b: int | None,
                 dummy: bool = False) -> tuple[ET.Element, str]:
        """A link: body links keep the body name, other links (dummies, sites) avoid clashes."""
        if b is None:
            name = self._unique(name, self.links | self.reserved_links, "link")
        self.links.add(name)
        link = ET.SubElement(robot, "link", {"name": name})
        inertial = ET.SubElement(link, "inertial")
        m = self.m
        if b is None or b == 0:
            _origin(inertial, np.eye(4))
            mass, moments = 0.0, np.zeros(3)
            if dummy and self.options.dummy_mass > 0:
                mass = self.options.dummy_mass
                moments = np.full(3, mass * 1e-4)
        else:
            _origin(inertial, transform(quat_matrix(m.body_iquat[b]), m.body_ipos[b]))
            mass, moments = float(m.body_mass[b]), m.body_inertia[b]
        ET.SubElement(inertial, "mass", {"value": fmt(mass)})
        ixx, iyy, izz = (fmt(x) for x in moments)
        ET.SubElement(inertial, "inertia", {"ixx": ixx, "ixy": "0", "ixz": "0", "iyy": iyy,
                                            "iyz": "0", "izz": izz})
        return link, name

    def _unique(self, name: str, used: set[str], kind: str) -> str:
        if name not in used:
            return name
        i = 2
        while f"{name}_{i}" in used:
            i += 1
        self.note("name", f"{kind} '{name}'", f"the name is taken; written as '{name}_{i}'")
        return f"{name}_{i}"

    def new_joint(self, robot, name, kind, parent, child, t, j: int | None = None):
        """A URDF joint: MuJoCo joints keep their names, fixed joints avoid clashes."""
        if j is None:
            name = self._unique(name, self.joints | self.reserved_joints, "joint")
        self.joints.add(name)
        el = ET.SubElement(robot, "joint", {"name": name, "type": kind})
        _origin(el, t)
        ET.SubElement(el, "parent", {"link": parent})
        ET.SubElement(el, "child", {"link": child})
        if j is None:
            return
        m = self.m
        ET.SubElement(el, "axis", {"xyz": vec(m.jnt_axis[j])})
        effort, rule = joint_effort(m, j)
        self.extras["effort"][name] = {"value": effort if np.isfinite(effort) else None,
                                       "rule": rule}
        if not np.isfinite(effort):
            self.note("effort", f"joint '{name}'", f"no bound ({rule}): written as 0, which "
                      "physics_bridge reads as no limit")
            effort = 0.0
        limit = {"effort": fmt(effort), "velocity": "0"}
        if kind != "continuous":
            lower, upper = (m.jnt_range[j] if m.jnt_limited[j]
                            else (-UNLIMITED_SLIDE, UNLIMITED_SLIDE))
            limit.update(lower=fmt(lower), upper=fmt(upper))
            if not m.jnt_limited[j]:
                self.note("unlimited slide", f"joint '{name}'", f"written as prismatic with "
                          f"limits ±{UNLIMITED_SLIDE:g} m (a URDF prismatic joint needs limits)")
        ET.SubElement(el, "limit", limit)
        d = int(m.jnt_dofadr[j])
        dynamics = {"damping": fmt(m.dof_damping[d]), "friction": fmt(m.dof_frictionloss[d])}
        if m.dof_armature[d] > 0:
            dynamics["armature"] = fmt(m.dof_armature[d])
        ET.SubElement(el, "dynamics", dynamics)
        if j in self.couplings:
            leader, multiplier, offset, _ = self.couplings[j]
            self.extras["mimic"][name] = (joint_name(m, leader), multiplier, offset)
            ET.SubElement(el, "mimic", {"joint": joint_name(m, leader),
                                        "multiplier": fmt(multiplier), "offset": fmt(offset)})
        joint_records(m, j, name, self.note, self.extras)
        self.movable.append(name)

    def add_body(self, robot: ET.Element, b: int) -> None:
        m = self.m
        bname = body_name(m, b)
        parent_body = int(m.body_parentid[b])
        if parent_body == 0 and self.root_body == b:  # the URDF root itself
            link, lname = self.new_link(robot, bname, b)
            self._finish_body(robot, b, link, lname)
            return
        parent = self.link_of[parent_body]
        pose = transform(quat_matrix(m.body_quat[b]), m.body_pos[b])
        keep = []
        for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
            if int(m.jnt_type[j]) in ARM_JOINTS:
                keep.append(j)
                continue
            kind = "free" if int(m.jnt_type[j]) == _J.mjJNT_FREE else "ball"
            self.note(f"{kind} joint", f"joint '{joint_name(m, j)}'", f"welded at its MJCF pose "
                      f"(--drop {kind})", "warning")
            self.extras["welded_joints"].append(joint_name(m, j))
        current, t = parent, pose
        for k, j in enumerate(keep):
            jname = joint_name(m, j)
            hinge = int(m.jnt_type[j]) == _J.mjJNT_HINGE
            axis = np.asarray(m.jnt_axis[j], dtype=float)
            ref = float(m.qpos0[m.jnt_qposadr[j]])
            p = np.array(m.jnt_pos[j], dtype=float) if hinge else np.zeros(3)
            if ref != 0.0:
                self.extras["joint_ref"][jname] = ref
            # MuJoCo moves the body by Rot(a, q - ref) about the joint's pos: Trans(p), then the
            # constant Rot(a, -ref), then URDF's Rot(a, q), then Trans(-p) into the next frame
            fold = transform(_axis_rotation(axis, -ref)) if hinge else transform(pos=-ref * axis)
            t = t @ transform(pos=p) @ fold
            last = k == len(keep) - 1
            if last and not np.any(p):
                child = bname
            else:
                carries_next = not last
                _, child = self.new_link(robot, f"{bname}__{jname}", None, dummy=True)
                self.extras["dummy_links"].append(child)
                if carries_next and self.options.dummy_mass == 0:
                    self.note("multi-joint body", f"body '{bname}'", f"massless link '{child}' "
                              f"carries joint '{jname}' and the next: exact in PyBullet, but "
                              "MuJoCo's own URDF import refuses a massless moving link (convert "
                              "with dummy_mass=1e-9 for a URDF that both import)", "warning")
                elif carries_next:
                    self.note("multi-joint body", f"body '{bname}'", f"link '{child}' carries "
                              f"joint '{jname}' and the next with {self.options.dummy_mass:g} "
                              "kg, which MuJoCo's URDF import needs on a moving link")
            kind = ("revolute" if m.jnt_limited[j] else "continuous") if hinge else "prismatic"
            self.new_joint(robot, jname, kind, current, child, t, j)
            if child == bname:
                link, lname = self.new_link(robot, bname, b)
                break
            current, t = child, transform(pos=-p)
        else:  # no joint, or the last joint sits off the body origin: a fixed offset back
            self.new_joint(robot, f"{current}__to__{bname}", "fixed", current, bname, t)
            link, lname = self.new_link(robot, bname, b)
        self._finish_body(robot, b, link, lname)

    def _finish_body(self, robot, b: int, link: ET.Element, lname: str) -> None:
        m = self.m
        self.link_of[b] = lname
        self.geometry.add_geoms(link, b)
        if m.body_gravcomp[b] != 0:
            self.extras["gravcomp"][lname] = float(m.body_gravcomp[b])
            self.note("gravcomp", f"body '{lname}'", f"{m.body_gravcomp[b]:g} kept in "
                      "extras['gravcomp']; URDF has no gravity compensation")
        if m.body_mocapid[b] >= 0:
            self.note("mocap", f"body '{lname}'", "written as a fixed link; mocap driving is "
                      "lost")
        self.add_sites(robot, b, lname)

    def add_sites(self, robot: ET.Element, b: int, lname: str) -> None:
        if not self.options.sites:
            return
        m = self.m
        for s in range(m.nsite):
            if m.site_bodyid[s] != b:
                continue
            sname = mujoco.mj_id2name(m, _OBJ.mjOBJ_SITE, s) or f"site{s}"
            _, child = self.new_link(robot, sname, None)
            self.new_joint(robot, f"{lname}__to__{child}", "fixed", lname, child,
                           transform(quat_matrix(m.site_quat[s]), m.site_pos[s]))
            self.extras["site_links"][sname] = child

    def _root_body(self) -> int | None:
        """The top-level body that can be the URDF root (module doc), or None for `world`."""
        m = self.m
        top = [b for b in range(1, m.nbody) if m.body_parentid[b] == 0]
        world_geoms = any(m.geom_bodyid[g] == 0 and int(m.geom_type[g]) != mujoco.mjtGeom.
                          mjGEOM_PLANE for g in range(m.ngeom))
        world_sites = self.options.sites and any(m.site_bodyid[s] == 0 for s in range(m.nsite))
        if len(top) != 1 or world_geoms or world_sites:
            return None
        b = top[0]
        identity = np.allclose(m.body_pos[b], 0.0, atol=0) and \
            np.allclose(m.body_quat[b], [1, 0, 0, 0], atol=0)
        # PyBullet applies gravity in a fixed base's inertial frame when computing inverse
        # dynamics (xArm7's base: g(q) off by 2x, M(q) exact), so a root whose principal axes
        # are turned stays a child of `world`
        axes = m.body_mass[b] == 0 or np.allclose(m.body_iquat[b], [1, 0, 0, 0], atol=0)
        return b if m.body_jntnum[b] == 0 and identity and axes else None

    def run(self) -> MjcfConversion:
        started = time.perf_counter()
        m = self.m
        self.check()
        self.out.mkdir(parents=True, exist_ok=True)
        robot = ET.Element("robot", {"name": self.name})
        compiler = ET.SubElement(robot, "mujoco")
        ET.SubElement(compiler, "compiler", URDF_COMPILER)
        self.reserved_links = {body_name(m, b) for b in range(m.nbody)}
        self.reserved_joints = {joint_name(m, j) for j in range(m.njnt)}
        self.root_body = self._root_body()
        if self.root_body is None:
            world, root = self.new_link(robot, WORLD, 0)
            self.link_of[0] = root
            self.geometry.add_geoms(world, 0)
            self.add_sites(robot, 0, root)
        for b in range(1, m.nbody):
            self.add_body(robot, b)
        if self.root_body is not None:
            root = self.link_of[self.root_body]
            self.link_of[0] = root  # a link beside the root hangs from it: there is no world
        for g in range(m.ngeom):
            if m.geom_bodyid[g] == 0 and self.root_body is not None:
                self.note("geom type", self.geometry.geom_label(g), "dropped: URDF has no "
                          "infinite plane")
        model_records(m, self.movable, lambda n: mujoco.mj_name2id(m, _OBJ.mjOBJ_JOINT, n),
                      self.note, self.extras, self.geometry.contact)
        self.extras["mesh_inertia"] = dict(self.geometry.mesh_modes)
        dynamics_records(m, self.note, self.extras)
        ET.indent(robot, space="  ")
        urdf = self.out / f"{self.name}.urdf"
        urdf.write_text('<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n")
        link_of_body = {body_name(m, b): name for b, name in self.link_of.items() if b != 0
                        or self.root_body is None}
        return MjcfConversion(self.source, urdf, tuple(sorted(set(self.geometry.meshes.values()))),
                              tuple(self.movable), link_of_body, root, tuple(self.unsupported),
                              self.extras, time.perf_counter() - started)


def _axis_rotation(axis, angle: float) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, dtype=float), float(angle))
    return quat_matrix(q)


def _safe_name(name: str) -> str:
    import re
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name).strip(".") or "robot"


def convert_compiled(m: mujoco.MjModel, out_dir, source="<model>", name: str | None = None,
                     options: ConversionOptions | None = None,
                     mesh_inertia: dict[str, str] | None = None) -> MjcfConversion:
    """Convert an already compiled MjModel (from an edited MjSpec, say). mesh_inertia: MJCF mesh
    name -> inertia mode ('shell', 'exact', 'legacy') where not the default, which MjModel does
    not keep (`convert_mjcf` reads it from the MjSpec)."""
    source = Path(source)
    return _Converter(m, source, Path(out_dir), _safe_name(name or source.stem),
                      options or ConversionOptions(), dict(mesh_inertia or {})).run()


def _mesh_inertia_modes(path: Path) -> dict[str, str]:
    """Per-mesh inertia modes that differ from the default; a compile-time setting."""
    spec = mujoco.MjSpec.from_file(str(path))
    default = mujoco.MjSpec().add_mesh().inertia
    return {mesh.name: mesh.inertia.name.replace("mjMESH_INERTIA_", "").lower()
            for mesh in spec.meshes if mesh.inertia != default}


def convert_mjcf(path, out_dir, name: str | None = None,
                 options: ConversionOptions | None = None) -> MjcfConversion:
    """Compile the MJCF at `path` and write `<out_dir>/<name>.urdf` and `meshes/*.obj`.

    Raises MjcfConversionError (a ModelLoadError) for what URDF cannot express (module doc) and
    ModelLoadError when MuJoCo cannot compile the file; both name the file and the element.
    Nothing is written before every refusal has been checked; the input is only read."""
    path = Path(path)
    m = compile_mjcf(path)
    return convert_compiled(m, out_dir, path, name or model_name(m) or path.stem, options,
                            _mesh_inertia_modes(path))

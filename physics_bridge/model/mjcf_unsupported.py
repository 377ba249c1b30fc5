"""What an MJCF model holds that URDF cannot, and what the converter did with each property.

Every such property becomes one `Unsupported` record (the property, the element, what was done)
and, where a later stage can use the value, an entry in the conversion's `extras`:

- joint armature: `<dynamics armature>`, this project's URDF extension (its reader and MuJoCo
  backend apply it; PyBullet cannot simulate it, and says so per joint). A joint whose armature
  dwarfs its rigid inertia gets a second record: without it the joint is much lighter.
- joint frictionloss: `<dynamics friction>`; MuJoCo's is a soft dry-friction constraint,
  PyBullet's an emulation (a capped zero-velocity motor).
- joint damping where explicit integration (PyBullet's) diverges at 1 ms: recorded with the
  largest stable step; the PyBullet adapter then integrates damping implicitly.
- springs (stiffness, springref), MuJoCo 4 polynomial springs and dampers, gravcomp, limit and
  friction solref/solimp, actuators (gains, bias, dynamics, gear), contact parameters (condim,
  solref, solimp, margin, priority, bit masks), contact exclusions and pairs, cameras, lights,
  sensors, textures, keyframes and options: kept in `extras` or dropped, and recorded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from .findings import Finding

__all__ = ["Unsupported", "joint_records", "model_records", "dynamics_records",
           "ARMATURE_DOMINATES", "IMPLICIT_DAMPING_DT"]

ARMATURE_DOMINATES = 10.0   # armature / rigid inertia at qpos0 above which the joint is recorded
IMPLICIT_DAMPING_DT = 2e-3  # [s] explicit damping unstable below this step: recorded
_DEFAULT_SOLREF = (0.02, 1.0)
_DEFAULT_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
_OBJ = mujoco.mjtObj


@dataclass(frozen=True)
class Unsupported:
    """An MJCF property with no URDF equivalent: what it is, where, and what was done with it.
    `severity` is "warning" where the converted robot moves differently in some engine."""

    property: str
    element: str
    action: str
    severity: str = "info"

    def to_dict(self) -> dict:
        return {"property": self.property, "element": self.element, "action": self.action,
                "severity": self.severity}

    def finding(self) -> Finding:
        """The record as a urdf-fix finding."""
        return Finding("MJCF_NO_URDF_EQUIVALENT", self.severity, self.element,
                       f"{self.property}: {self.action}", self.property)


def _name(m, obj, i: int, prefix: str) -> str:
    return mujoco.mj_id2name(m, obj, i) or f"{prefix}{i}"


def joint_records(m: mujoco.MjModel, j: int, name: str, note, extras: dict) -> None:
    """Records for one hinge or slide joint written as URDF joint `name`."""
    d = int(m.jnt_dofadr[j])
    el = f"joint '{name}'"
    if m.dof_armature[d] > 0:
        extras["armature"][name] = float(m.dof_armature[d])
        note("armature", el, f"{m.dof_armature[d]:g} written as <dynamics armature> (this "
             "project's extension: MuJoCo applies it, PyBullet cannot simulate it)", "warning")
    if m.dof_frictionloss[d] > 0:
        note("frictionloss", el, f"{m.dof_frictionloss[d]:g} written as <dynamics friction>; "
             "MuJoCo's is a soft dry-friction constraint, PyBullet's a zero-velocity motor "
             "capped at the value (emulated)", "warning")
        if not (np.allclose(m.dof_solref[d], _DEFAULT_SOLREF)
                and np.allclose(m.dof_solimp[d], _DEFAULT_SOLIMP)):
            note("frictionloss solref/solimp", el, "dropped")
    if m.jnt_stiffness[j] != 0:
        ref = float(m.qpos_spring[m.jnt_qposadr[j]])
        extras["stiffness"][name] = (float(m.jnt_stiffness[j]), ref)
        note("stiffness/springref", el, f"k={m.jnt_stiffness[j]:g}, springref={ref:g} kept in "
             "extras['stiffness']; URDF has no joint spring and neither engine gets it from "
             "the URDF", "warning")
    if np.any(m.jnt_stiffnesspoly[j] != 0) or np.any(m.dof_dampingpoly[d] != 0) or \
            m.jnt_springyield[j] != 0:
        note("nonlinear spring/damper (MuJoCo 4)", el, "dropped", "warning")
    if m.jnt_actgravcomp[j]:
        note("actuatorgravcomp", el, "dropped (physics_bridge's PD law adds g(q) itself)")
    if m.jnt_limited[j] and (not (np.allclose(m.jnt_solref[j], _DEFAULT_SOLREF)
                                  and np.allclose(m.jnt_solimp[j], _DEFAULT_SOLIMP))
                             or m.jnt_margin[j] != 0):
        note("joint limit solref/solimp/margin", el, "dropped; URDF limits are hard")


def model_records(m: mujoco.MjModel, movable: list[str], joint_id, note, extras: dict,
                  contact: dict) -> None:
    """Records for what belongs to the whole model: options, actuators, contacts, keyframes,
    cameras, lights, sensors, textures. `joint_id(urdf_name)` is the MuJoCo joint id."""
    extras["option"] = {"timestep": float(m.opt.timestep), "gravity": m.opt.gravity.tolist(),
                        "integrator": mujoco.mjtIntegrator(int(m.opt.integrator)).name,
                        "cone": int(m.opt.cone), "impratio": float(m.opt.impratio)}
    note("option", "option", f"timestep {m.opt.timestep:g} s, "
         f"{extras['option']['integrator']}: kept in extras['option']; URDF has no simulation "
         "options")
    if not np.allclose(m.opt.gravity, [0, 0, -9.81]):
        note("gravity", "option", f"non-standard gravity {m.opt.gravity.tolist()} kept in "
             "extras['option']", "warning")
    for a in range(m.nu):
        name = _name(m, _OBJ.mjOBJ_ACTUATOR, a, "actuator")
        trn = mujoco.mjtTrn(int(m.actuator_trntype[a])).name
        record = {"name": name, "trntype": trn, "gear": m.actuator_gear[a].tolist(),
                  "gaintype": mujoco.mjtGain(int(m.actuator_gaintype[a])).name,
                  "biastype": mujoco.mjtBias(int(m.actuator_biastype[a])).name,
                  "dyntype": mujoco.mjtDyn(int(m.actuator_dyntype[a])).name,
                  "gainprm": m.actuator_gainprm[a, :3].tolist(),
                  "biasprm": m.actuator_biasprm[a, :3].tolist(),
                  "ctrlrange": m.actuator_ctrlrange[a].tolist()
                  if m.actuator_ctrllimited[a] else None,
                  "forcerange": m.actuator_forcerange[a].tolist()
                  if m.actuator_forcelimited[a] else None,
                  "armature": float(m.actuator_armature[a]),
                  "damping": float(m.actuator_damping[a])}
        if trn in ("mjTRN_JOINT", "mjTRN_JOINTINPARENT"):
            record["joint"] = _name(m, _OBJ.mjOBJ_JOINT, int(m.actuator_trnid[a, 0]), "joint")
        extras["actuators"].append(record)
        affine = int(m.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_AFFINE)
        kind = (f"position servo kp={m.actuator_gainprm[a, 0]:g} kv={-m.actuator_biasprm[a, 2]:g}"
                if affine else f"{record['gaintype']} gain {m.actuator_gainprm[a, 0]:g}")
        note("actuator", f"actuator '{name}'", f"{kind}, gear {m.actuator_gear[a, 0]:g}: used "
             "for the effort bound only (physics_bridge drives joints with its own torque or "
             "PD law); kept in extras['actuators']")
        if m.actuator_armature[a] or m.actuator_damping[a]:
            note("actuator armature/damping (MuJoCo 4)", f"actuator '{name}'",
                 "kept in extras['actuators']; not added to the joint", "warning")
        if "joint" not in record:
            note("actuator transmission", f"actuator '{name}'", f"{trn} transmission dropped")
    for i in range(m.nexclude):
        signature = int(m.exclude_signature[i])
        b1, b2 = (signature >> 16) - 1, (signature & 0xFFFF) - 1
        extras["exclude_pairs"].append((_name(m, _OBJ.mjOBJ_BODY, b1, "body"),
                                        _name(m, _OBJ.mjOBJ_BODY, b2, "body")))
    if m.nexclude:
        note("contact exclude", f"contact/exclude ({m.nexclude})", "kept in "
             "extras['exclude_pairs'] (PyBullet: setCollisionFilterPair)")
    if m.npair:
        note("contact pair", f"contact/pair ({m.npair})", "dropped")
    _contact_records(contact, note)
    extras["geom_contact"] = contact
    for k in range(m.nkey):
        name = _name(m, _OBJ.mjOBJ_KEY, k, "key")
        extras["keyframes"][name] = {j: float(m.key_qpos[k][m.jnt_qposadr[joint_id(j)]])
                                     for j in movable}
    for what, n in (("camera", m.ncam), ("light", m.nlight), ("sensor", m.nsensor),
                    ("texture", m.ntex)):
        if n:
            note(what, f"{what} ({n})", "dropped" if what != "texture" else
                 "dropped; each visual keeps one rgba")


def _contact_records(contact: dict, note) -> None:
    if not contact:
        return
    note("geom friction", f"{len(contact)} collision geoms", "sliding friction written as "
         "PyBullet's per-link <contact lateral_friction>; torsional and rolling only where "
         "condim >= 4 / 6; all values kept in extras['geom_contact']")

    def differs(key, default) -> list[str]:
        return sorted(g for g, r in contact.items() if not np.allclose(r[key], default))

    for prop, keys in (("geom condim", [("condim", 3)]),
                       ("geom solref", [("solref", _DEFAULT_SOLREF)]),
                       ("geom solimp", [("solimp", _DEFAULT_SOLIMP)]),
                       ("geom margin/gap", [("margin", 0.0), ("gap", 0.0)]),
                       ("geom priority", [("priority", 0)]),
                       ("geom contype/conaffinity bits", [("contype", 1), ("conaffinity", 1)])):
        geoms = sorted({g for key, default in keys for g in differs(key, default)})
        if geoms:
            note(prop, f"geoms {geoms[:4]}{'...' if len(geoms) > 4 else ''}",
                 f"{len(geoms)} geoms; values kept in extras['geom_contact']")


def dynamics_records(m: mujoco.MjModel, note, extras: dict) -> None:
    """What changes when the URDF is simulated without armature and with explicit joint damping
    (PyBullet), judged at qpos0 on the rigid-body mass matrix."""
    if m.nv == 0:
        return
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    rigid = full - np.diag(m.dof_armature)
    diag = np.maximum(np.diag(rigid), 1e-300)
    for k in range(m.nv):
        armature = float(m.dof_armature[k])
        if armature > ARMATURE_DOMINATES * diag[k]:
            j = int(m.dof_jntid[k])
            name = _name(m, _OBJ.mjOBJ_JOINT, j, "joint")
            unit = "kg" if int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_SLIDE) else "kg·m²"
            note("armature dominates", f"joint '{name}'", f"armature {armature:g} is "
                 f"{armature / diag[k]:.3g}x the rigid inertia {diag[k]:.3g} {unit} at qpos0: "
                 "without it (PyBullet) the joint is a much lighter one; expect a large "
                 "disagreement and retune gains", "warning")
    if np.any(m.dof_damping > 0):
        try:
            rate = float(np.max(np.linalg.eigvals(np.linalg.solve(
                rigid, np.diag(m.dof_damping))).real))
        except np.linalg.LinAlgError:
            rate = float(np.max(m.dof_damping / diag))
        dt_max = 2.0 / rate if rate > 0 else math.inf
        extras["explicit_damping_dt_max"] = dt_max
        if dt_max < IMPLICIT_DAMPING_DT:
            note("damping needs implicit integration", "joint damping", "integrated explicitly "
                 f"and without armature this model diverges for dt > {dt_max:.2g} s at qpos0 "
                 "(MuJoCo's Euler step treats damping implicitly; the PyBullet adapter does "
                 "too on such models)", "warning")

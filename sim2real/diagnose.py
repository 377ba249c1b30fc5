"""Sim-to-real gap diagnosis by inverse-dynamics residuals.

1. Check the log against the model (units, wrap-arounds, dead torque channels).
2. Condition it: resample to a uniform grid, zero-phase low-pass q and tau alike, differentiate
   q twice (logged dq is not trusted), decimate to the analysis grid.
3. Residual r = tau_log(t - d0) - (ID(q, dq, ddq) + the model's own joint damping, friction,
   armature). d0, at most half a sample, aligns the torque with the positions: a drive holds
   each command over the next sample period, and whether the log stamps a command at the start
   of that period or in its middle depends on the logger, not on the robot.
4. Where: share of the squared residual by joint and by phase of motion.
5. Which: forward selection over every (effect, location) hypothesis of the catalogue
   (`search`), with a significance gate whose noise floor comes from the residual itself
   (`significance`). As many findings as pass; the JSON keeps one entry per (effect, joint)
   and the report groups them.
"""

from __future__ import annotations

import dataclasses
import logging
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from physics_bridge import load_robot_model, make_engine
from physics_bridge.drive_profile import find_profile, profile_path
from physics_bridge.errors import InvalidArgument
from . import search
from .effects import INFO, build_candidates
from .effects.base import Context, OwnTerms, weighted_sse
from .effects.delay import shifted
from .effects.joint_torque import beyond_dry_friction, stick_slip
from .log_checks import check_against_model
from .findings_profile import READING_SIDE, profile_from_findings
from .log_io import LogError, TrajectoryLog, read_log
from .profile_apply import applied_torque, link_side, profile_friction, reading_minus_link
from .significance import TORQUE_RESOLUTION, Gate, judge, noise_floor
from .signals import LIGHT_CUTOFF, MAX_RATE, condition, velocity_lag

log = logging.getLogger(__name__)

METRIC = "rms_torque_residual_Nm (held-out tail)"
PHASES = ("near_torque_limit", "velocity_reversal", "high_acceleration", "high_speed", "static",
          "cruise")
UNEXPLAINED_SHARE = 0.2   # a residual above this share of a joint's torque RMS is a misfit
LOG_RATE_PER_ANALYSIS = 10        # a long log's log-rate signals, per analysis-grid sample
MIN_LOG_RATE = 5 * LIGHT_CUTOFF   # [Hz] and at least this
LINK_SIDE_TRIES = 2   # reading-side candidates turned down by the search, judged on the link side
LINK_SIDE_LAGS = (0.005, 0.015, 0.04)   # [s] an elasticity's take-up times tried there


@dataclass(frozen=True)
class Settings:
    """Diagnosis knobs. cutoff [Hz] of the zero-phase filter; rate [Hz] of the analysis grid,
    lowered for long logs so that it holds at most `max_samples`; holdout: fraction of the log
    (its tail) kept for scoring; the significance gate; max_findings (None: as many as are
    significant)."""

    holdout: float = 0.3
    cutoff: float = 8.0
    rate: float = 200.0
    max_samples: int = 12000
    gate: Gate = Gate()
    max_findings: int | None = None

    def __post_init__(self):
        if not 0.05 <= self.holdout <= 0.7:
            raise InvalidArgument(f"holdout must be in [0.05, 0.7], got {self.holdout}")
        if self.max_findings is not None and self.max_findings < 1:
            raise InvalidArgument(f"max_findings must be >= 1 or None, got {self.max_findings}")


@dataclass
class Diagnosis:
    """The result, as in the JSON output, plus arrays for the report."""

    gap: dict
    where: list
    findings: list
    unexplained: float
    warnings: list = field(default_factory=list)
    series: dict = field(default_factory=dict)
    runtime: float = 0.0
    groups: list = field(default_factory=list)
    noise_floor: dict = field(default_factory=dict)
    misfit: bool = False      # a gap no physical effect of the catalogue explains

    def to_json(self) -> dict:
        return {"gap": self.gap, "where": self.where, "findings": self.findings,
                "groups": self.groups, "noise_floor": self.noise_floor,
                "unexplained": self.unexplained, "misfit": self.misfit,
                "warnings": self.warnings}


def _rms(x, mask=None) -> float:
    x = x if mask is None else x[mask]
    return float(np.sqrt(np.mean(x ** 2))) if x.size else 0.0


def phase_labels(ctx_data, tau, effort):
    """(N, n_fitted) phase index into PHASES for every sample and joint."""
    dq, ddq = ctx_data.dq, ctx_data.ddq
    vmax = np.abs(dq).max(axis=0) + 1e-9
    amax = np.abs(ddq).max(axis=0) + 1e-9
    tmax = np.abs(tau).max(axis=0) + 1e-9
    lab = np.full(dq.shape, PHASES.index("cruise"))
    still = (np.abs(dq) < 0.02).all(axis=1)[:, None] & np.ones_like(dq, dtype=bool)
    rules = [
        ("static", still),
        ("high_speed", np.abs(dq) > 0.6 * vmax),
        ("high_acceleration", np.abs(ddq) > 0.6 * amax),
        ("velocity_reversal", (np.abs(dq) < 0.08 * vmax) & ~still),
        ("near_torque_limit", (np.abs(tau) > 0.85 * tmax) | (np.abs(tau) > 0.9 * effort)),
    ]
    for name, mask in rules:  # later rules win
        lab[mask] = PHASES.index(name)
    return lab


def _last_arm_link(robot) -> str:
    revolute = [j for j in robot.joints if j.type in ("revolute", "continuous")]
    return (revolute or list(robot.joints))[-1].child


def analysis_rate(duration: float, settings: Settings) -> float:
    """[Hz] of the analysis grid: `settings.rate`, lowered for long logs so that the grid holds
    at most `settings.max_samples`, never below 2.5x the analysis cut-off."""
    return min(settings.rate, max(2.5 * settings.cutoff, settings.max_samples / duration))


def log_rate(trajectory: TrajectoryLog, settings: Settings) -> float | None:
    """[Hz] the log-rate signals are kept at, or None for the log's own rate (up to
    signals.MAX_RATE). A long log's analysis grid is coarse (20 Hz for 10 minutes); its log-rate
    signals are then averaged down early (bin means, the anti-alias step) to
    LOG_RATE_PER_ANALYSIS x that grid, at least MIN_LOG_RATE (200 Hz for 10 minutes). The
    nonlinear regressors computed there start from signals filtered at signals.LIGHT_CUTOFF,
    which this rate still holds, and end filtered at the 8 Hz cut-off; a 1 kHz copy of a
    10-minute log costs memory and a filter pass over 600,000 samples per trial of every
    nonlinear fit. Logs up to about 2.4 minutes at 1 kHz keep their own rate."""
    wanted = float(round(max(MIN_LOG_RATE, LOG_RATE_PER_ANALYSIS
                             * analysis_rate(trajectory.duration, settings))))
    native = 1.0 / float(np.median(np.diff(trajectory.time)))
    return wanted if 1.2 * wanted < min(native, MAX_RATE) else None


def prepare(model_path, trajectory: TrajectoryLog, backend: str, settings: Settings,
            exclude=(), profile=None, alignment=None):
    """Engine, context and nominal residual for a validated log. The model is its file plus
    the drive profile beside it, if any (or `profile`, which then fixes the delay too). The
    per-joint timing is searched, or taken from `alignment` (an earlier pass's totals) or
    from the profile's joints' `timing`.
    Joints in `exclude` (a dead torque channel) keep their positions in the dynamics but are
    not fitted."""
    robot = load_robot_model(model_path)
    given = profile is not None
    if not given:
        # with the model's joints: a profile for another model would be applied in part
        profile = (find_profile(model_path, robot.joint_names) if Path(model_path).is_file()
                   else None)
    # the profile is applied to the log below, so the engine is the model file's alone
    engine = make_engine(backend, robot, dt=1e-3, ground=False)
    if profile is not None and profile.gravity is not None:
        engine.set_gravity(profile.gravity)
    logged = list(trajectory.joint_names)
    fitted = [n for n in logged if n not in exclude]
    all_idx = [robot.joint_names.index(n) for n in logged]
    idx = [robot.joint_names.index(n) for n in fitted]
    fine = applied_torque(profile, logged, condition(trajectory, settings.cutoff,
                                                     log_rate(trajectory, settings)))
    deflection = reading_minus_link(profile, logged, fine)
    if deflection is not None:
        fine = link_side(fine, deflection)
    rate = analysis_rate(fine.t[-1] - fine.t[0], settings)
    step = max(1, int(round(fine.rate / rate)))
    edge = int(0.25 * fine.rate)  # the zero-phase filter's edge transients
    data = fine.decimate(step, edge, len(fine.t) - edge)
    n = len(data.t)
    Q, DQ, DDQ = (np.zeros((n, len(robot.joint_names))) for _ in range(3))
    Q[:, all_idx], DQ[:, all_idx], DDQ[:, all_idx] = data.q, data.dq, data.ddq
    split = data.t[0] + (1 - settings.holdout) * (data.t[-1] - data.t[0])
    train = data.t < split
    cols = [logged.index(n) for n in fitted]
    data = data.columns(cols)
    scale = np.sqrt(np.mean(data.tau ** 2, axis=0)) + 1e-6
    links = [(robot.joints[i].child, robot.joints[i].name) for i in idx]
    ctx = Context(engine, idx, fitted, data, fine, Q, DQ, DDQ, train,
                  np.ones(len(idx)), scale, links, _last_arm_link(robot), cols)
    effort = robot.effort_limits[idx]
    # an arm without effort limits: its logged peaks stand for the range its channel reads
    span = np.where(np.isfinite(effort) & (effort > 0), effort, np.abs(data.tau).max(axis=0))
    ctx.resolution = TORQUE_RESOLUTION * span
    law, counted = profile_friction(profile, fitted, ctx)
    nominal = (ctx.base_id() + robot.damping[idx] * DQ[:, idx]
               + robot.armature[idx] * DDQ[:, idx] + law)
    coulomb = np.maximum(robot.friction[idx] - counted, 0.0)
    ctx.own = OwnTerms(robot.damping[idx], robot.armature[idx], coulomb, None)
    delay = profile.delay if profile is not None else 0.0
    timed = profile is not None and any(profile.joint(n).timing for n in fitted)
    if alignment is None and timed:  # a written model's per-joint timing, as it was found
        alignment = delay + np.array([profile.joint(n).timing for n in fitted])
    r0 = align(ctx, dry_friction(ctx, coulomb), nominal, delay,
               0.0 if (delay or given or timed) else 0.5 / fine.rate, alignment)
    raw = shifted(fine, data.t, ctx.cache["alignment_per_joint"], ctx.fine_cols) - nominal
    ctx.own = dataclasses.replace(ctx.own, held=raw - r0)
    return robot, engine, ctx, r0


def dry_friction(ctx, coulomb):
    """The model's own dry friction as an engine simulates it (`joint_torque.dry_torque`), as a
    function that completes a residual."""
    if not np.any(coulomb):
        return lambda r: r
    return lambda r: beyond_dry_friction(ctx, r, coulomb)


def align(ctx, finish, nominal, delay, max_shift, fixed=None):
    """Residual with the torque delayed by `delay` (the profile's) plus, per joint, the d0 in
    [0, max_shift] that fits that joint best (or the per-joint totals `fixed`: an earlier
    pass's, or a profile's delay plus its joints' timing); the totals are stored as
    ctx.cache['alignment_per_joint'] and their median as ctx.cache['alignment']. `finish`
    completes a residual (the model's dry friction).

    Per joint, because the sub-sample timing of a log is not one number when the log comes
    from a simulator: its integrator puts the velocity a joint's damping acts on part of a
    step away from the positions, so a damped joint lines up at another shift than a joint
    whose torque is gravity and inertia. One shift for all, on a noise-free iiwa log (damping
    0.5 N·m·s/rad on every joint, 0.25 ms physics steps), lined up the wrists at 0.5 ms and
    left joint 2 three times the residual of its own best shift, which the search then named
    a friction. A shift under half a sample is below any delay the diagnosis reports
    (`effects.delay.MIN_DELAY_SAMPLES`), so no effect can hide in it."""
    def at_shift(total):
        return finish(shifted(ctx.fine, ctx.data.t, total, ctx.fine_cols) - nominal)

    def residual(d0):
        return at_shift(delay + d0)
    # the exact residual at any torque shift, the model's dry friction included: a delay's
    # prediction must go through the friction that holds a stuck joint (`effects.delay`)
    ctx.cache["residual_at_shift"] = at_shift
    ctx.weights = 1.0 / noise_floor(residual(0.0), ctx) ** 2
    n = len(ctx.fine_cols)
    if fixed is not None:
        d0 = np.maximum(np.asarray(fixed, dtype=float), 0.0) - delay  # may be below delay
    elif max_shift > 0:
        d0 = _best_shift_per_joint(residual, ctx.train, max_shift, n)
    else:
        d0 = np.zeros(n)
    ctx.cache["alignment_per_joint"] = delay + d0
    ctx.cache["alignment"] = float(np.median(delay + d0))
    return residual(d0)


def _best_shift_per_joint(residual, train, max_shift: float, n: int,
                          points: int = 21) -> np.ndarray:
    """Per joint, the shift in [0, max_shift] that minimises its residual on the fitted part:
    a joint's residual depends on its own torque's shift only, so one grid of common shifts
    gives every joint's cost curve; each minimum is refined by the parabola through its three
    nearest grid points. A joint no shift improves keeps 0."""
    grid = np.linspace(0.0, max_shift, points)
    cost = np.array([np.sum(residual(g)[train] ** 2, axis=0) for g in grid])  # (points, n)
    out = np.zeros(n)
    step = grid[1] - grid[0]
    for j in range(n):
        k = int(np.argmin(cost[:, j]))
        x = grid[k]
        if 0 < k < points - 1:
            y0, y1, y2 = cost[k - 1:k + 2, j]
            curvature = y0 - 2 * y1 + y2
            if curvature > 0:
                x = grid[k] + 0.5 * (y0 - y2) / curvature * step
        out[j] = float(np.clip(x, 0.0, max_shift)) if cost[k, j] < cost[0, j] else 0.0
    return out


def _round_params(p: dict) -> dict:
    out = {}
    for k, v in p.items():
        if isinstance(v, str):
            out[k] = v
        elif isinstance(v, (list, tuple)):
            out[k] = [round(float(x), 6) for x in v]
        else:
            out[k] = float(f"{v:.6g}") if np.isfinite(v) else None
    return out


def _finding(s, r_final, ctx, test):
    """One JSON entry: the final (backfitted) params and this effect's own share of the gap:
    the held-out RMS on its joints with every other finding modelled, without and with it."""
    aff = s.verdict.affected
    before = _rms((r_final + s.fit.pred)[test][:, aff])
    after = _rms(r_final[test][:, aff])
    c = s.cand
    evidence = (f"removes {s.gain_share:.0%} of the weighted held-out residual, "
                f"{s.verdict.snr:.1f}x the noise floor, consistent over the held-out segments "
                f"(t = {s.verdict.consistency:.1f}); {INFO[c.effect].signature}")
    if s.runner_up is not None:
        evidence += f"; next best other effect {s.runner_up[0]} removes {s.runner_up[1]:.0%}"
    return {
        "effect": c.effect, "joint": c.joint, "link": c.link,
        "params": _round_params(s.fit.params),
        "gap_before": round(before, 5), "gap_after": round(after, 5),
        "reduction": round(float(1 - after / before) if before > 0 else 0.0, 4),
        "snr": round(s.verdict.snr, 2), "consistency": round(s.verdict.consistency, 2),
        "evidence": evidence,
        "joints_affected": [n for n, a in zip(ctx.names, aff) if a],
        "competing": [{"effect": rc.effect, "joint": rc.joint, "link": rc.link,
                       "params": _round_params(rf.params),
                       "reduction": round(rv.reduction, 4), "snr": round(rv.snr, 2),
                       "gain_ratio": round(ratio, 3)} for rc, rf, rv, ratio in s.rivals],
    }


def group_findings(findings: list, joint_order) -> list:
    """Findings of one effect on several joints, as one labelled group each."""
    order = list(joint_order)
    out = []
    for effect in dict.fromkeys(f["effect"] for f in findings):
        items = [f for f in findings if f["effect"] == effect and f["joint"]]
        if len(items) < 2:
            continue
        items.sort(key=lambda f: order.index(f["joint"]))
        joints = [f["joint"] for f in items]
        pos = [order.index(j) for j in joints]
        if pos == list(range(pos[0], pos[0] + len(pos))):
            common = _common_prefix(joints[0], joints[-1])
            where = f"{joints[0]}–{joints[-1][len(common):]}"
        else:
            where = ", ".join(joints)
        out.append({"effect": effect, "joints": joints, "label": f"{effect} on {where}",
                    "params": {f["joint"]: f["params"] for f in items}})
    return out


def _common_prefix(a: str, b: str) -> str:
    """The shared stem of two joint names up to where their indices differ."""
    k = 0
    while k < min(len(a), len(b)) and a[k] == b[k]:
        k += 1
    while k and a[k - 1].isdigit():
        k -= 1
    return a[:k]


SLIDES = 0.1    # a joint sliding on this share of the fitted part ...
NO_SLIDE = 0.02  # ... and on less than this share of the held-out tail is untested there


def _unexcited(ctx, moving) -> list[str]:
    """Warnings for joints the log cannot identify effects on: one that does not move, and one
    that slides on the fitted part but stays (nearly) still on the held-out tail, where every
    candidate is tested. A friction on such a joint is fitted and then judged on a tail that
    cannot show it (the proxy's xArm6 wrist, held by 1.3 N·m, slid on 31% of the fitted part
    and on none of the tail)."""
    out = []
    still = [n for n, m in zip(ctx.names, moving) if not m]
    if still:
        out.append(f"{', '.join(still)} move(s) less than 0.05 rad over the log: effects on "
                   "those joints (friction, armature, a drive's limit, a play) cannot be "
                   "identified; excite them with a larger reference or stiffer gains")
    for j, n in enumerate(ctx.names):
        if not moving[j]:
            continue
        sliding = stick_slip(ctx, j)[1] < 0.5
        fitted, tail = sliding[ctx.train].mean(), sliding[~ctx.train].mean()
        if fitted >= SLIDES and tail < NO_SLIDE:
            out.append(f"{n} slides on {fitted:.0%} of the fitted part of the log and on "
                       f"{tail:.0%} of its held-out tail: an effect acting while it moves "
                       "cannot be tested there; excite it until the end of the log")
    return out


def _opposite_signs(ctx, r0, engine) -> list[str]:
    """Warnings for joints whose logged torque fits the model's with its sign flipped: the
    residual with -tau is less than half the one with tau, on a gap that is above the misfit
    share of the joint's torque. Every joint flipped is an error: what the fit would find
    there (a 40 N·m Coulomb level, a 24 N·m/rad stiffness) only mirrors the sign."""
    as_logged = np.sqrt(np.mean(r0 ** 2, axis=0))
    flipped = np.sqrt(np.mean((r0 - 2.0 * ctx.data.tau) ** 2, axis=0))
    opposite = [n for n, a, b, s in zip(ctx.names, as_logged, flipped, ctx.scale)
                if b < 0.5 * a and a > UNEXPLAINED_SHARE * s]
    if opposite and len(opposite) == len(ctx.names):
        engine.close()
        raise LogError(f"the logged torque has the model's opposite sign on every joint "
                       f"({', '.join(opposite)}): the log's sign convention is not the model's. "
                       "Negate the tau columns (or log the torque the joint applies to the link)")
    return [f"{n}.tau fits the model's torque with its sign flipped (the residual falls from "
            f"{a:.3g} to {b:.3g} N·m): a sign convention or a motor mounted the other way"
            for n, a, b in zip(ctx.names, as_logged, flipped) if n in opposite]


def diagnose_log(model_path, trajectory: TrajectoryLog, backend: str = "mujoco",
                 settings: Settings | None = None, progress=None) -> Diagnosis:
    """Diagnose a validated log against the model at `model_path`."""
    start = _time.perf_counter()
    settings = settings or Settings()
    model = load_robot_model(model_path)
    notes, stuck = check_against_model(trajectory, model)
    warnings = list(trajectory.warnings) + notes
    robot, engine, ctx, r0 = prepare(model_path, trajectory, backend, settings, stuck)
    warnings += _opposite_signs(ctx, r0, engine)
    beside = profile_path(model_path)
    if Path(model_path).is_file() and beside.is_file():  # it changes every figure: say so
        warnings.append(f"the drive profile beside the model is applied ({beside}): "
                        f"{find_profile(model_path).summary()}")
    lag = velocity_lag(trajectory, ctx.fine)
    if lag is not None and lag > 0.002:
        warnings.append(f"logged dq lags the derivative of q by {lag * 1e3:.0f} ms; "
                        "velocities were recomputed from q")
    test = ~ctx.train
    names = ctx.names
    moving = np.ptp(ctx.data.q, axis=0) > 0.05
    if not moving.any():
        engine.close()
        raise LogError("no logged joint moves more than 0.05 rad: the log is not exciting "
                       "enough to identify any effect")
    if np.abs(ctx.data.ddq).max() < 0.2:
        warnings.append("accelerations stay below 0.2 rad/s²: inertial effects (armature, "
                        "payload inertia) cannot be separated")
    warnings += _unexcited(ctx, moving)

    per_joint = {n: _rms(r0[:, j], test) for j, n in enumerate(names)}
    total_before = _rms(r0, test)
    labels = phase_labels(ctx.data, ctx.data.tau, robot.effort_limits[ctx.idx])
    where = []
    energy = r0 ** 2
    tot = energy.sum() + 1e-300
    for j, n in enumerate(names):
        for p, phase in enumerate(PHASES):
            share = float(energy[labels[:, j] == p, j].sum() / tot)
            if share >= 0.03:
                where.append({"joint": n, "phase": phase, "share": round(share, 4)})
    where.sort(key=lambda w: -w["share"])

    cands = build_candidates(ctx)
    rounds = settings.max_findings or (3 * len(names) + 6)
    outcome = search.run(cands, r0, ctx, settings.gate, rounds, progress)
    _judge_on_link_side(model_path, trajectory, backend, settings, stuck, outcome, ctx)
    r, report_ctx = outcome.residual, ctx
    if any(s.cand.effect in READING_SIDE for s in outcome.selected):
        r, report_ctx = _refit_on_link_side(model_path, trajectory, backend, settings, stuck,
                                            outcome, ctx)
    labels_found = {s.cand.label for s in outcome.selected}
    for s in outcome.selected:
        s.rivals = [x for x in s.rivals if x[0].label not in labels_found]
    findings = [_finding(s, r, report_ctx, test) for s in outcome.selected]
    for f in findings:
        for rival in f["competing"]:
            where_ = rival["link"] or rival["joint"] or "all joints"
            warnings.append(f"{f['effect']} at {f['link'] or f['joint'] or 'all joints'} and "
                            f"{rival['effect']} at {where_} explain the same residual "
                            f"(held-out reduction {f['reduction']:.0%} and "
                            f"{rival['reduction']:.0%}); the log cannot tell them apart: "
                            "excite faster or slower motions to separate them")
    total_after = _rms(r, test)
    engine.close()
    if report_ctx is not ctx:
        report_ctx.engine.close()
    gap = {"metric": METRIC, "total": round(total_before, 5),
           "per_joint": {k: round(v, 5) for k, v in per_joint.items()},
           "total_after": round(total_after, 5),
           "per_joint_after": {n: round(_rms(r[:, j], test), 5) for j, n in enumerate(names)},
           "alignment": round(float(ctx.cache.get("alignment", 0.0)), 6),
           "alignment_per_joint": {n: round(float(v), 6) for n, v in zip(
               names, np.broadcast_to(ctx.cache.get("alignment_per_joint", 0.0), len(names)))}}
    floor = {n: round(float(v), 6) for n, v in zip(names, outcome.floor)}
    misfit_joints = [n for j, n in enumerate(names)
                     if gap["per_joint_after"][n] > max(UNEXPLAINED_SHARE * ctx.scale[j], 0.1)]
    if misfit_joints:
        bound = list(dict.fromkeys(  # a label is rejected once per round: named once
            lab for lab, reasons in outcome.rejected if any("bound" in x for x in reasons)))
        hint = (f"; the closest hypotheses ({', '.join(bound[:3])}) need unphysical values"
                if bound else "")
        warnings.append(
            f"no physical effect of the catalogue explains the gap on {', '.join(misfit_joints)}"
            f" (held-out residual up to {max(gap['per_joint_after'][n] for n in misfit_joints):.3g}"
            f" N·m, above {UNEXPLAINED_SHARE:.0%} of the joint's torque){hint}; check the "
            "log's units, signs and joint order, and the model")
    unexplained = total_after / total_before if total_before > 0 else 0.0
    series = {"t": ctx.data.t, "residual": r0, "residual_after": r, "labels": labels,
              "names": names, "split": float(ctx.data.t[ctx.train].max())}
    return Diagnosis(gap, where[:10], findings, round(float(unexplained), 4), warnings, series,
                     _time.perf_counter() - start, group_findings(findings, robot.joint_names),
                     floor, bool(misfit_joints))


def _judge_on_link_side(model_path, trajectory, backend, settings, stuck, outcome, ctx):
    """Reading-side candidates that the search turned down for their SNR or generalisation
    alone (they removed enough), judged again on the link side; each that passes is added to
    `outcome.selected`. On the reading side the findings are fitted at the encoder's positions
    and velocities. An elastic joint's reading runs ahead of its link by the deflection, so a
    friction found there switches at the wrong moments, and what it leaves inflates that
    joint's floor: on a proxy Panda with friction on every joint and its elbow at 3000
    N·m/rad, the elasticity removed 26% at SNR 1.0, while with the deflection known every
    joint's residual fell, the elbow's from 0.087 to 0.014 N·m. Here a candidate is judged by
    what it removes once the log is prepared again with the readings corrected by it and the
    other findings are refitted there: the same gate, on the residual of the same findings."""
    gate = settings.gate
    tries = [(c, f) for c, f, v in outcome.turned_down
             if c.effect in READING_SIDE and not f.bound and v.share >= gate.min_gain
             and v.reduction >= gate.min_reduction][:LINK_SIDE_TRIES]
    if not tries:
        return
    base = None   # the link-side residual of the findings so far, computed when needed
    for cand, fit in tries:
        if any(s.cand.effect in READING_SIDE and s.cand.joint == cand.joint
               for s in outcome.selected):
            continue
        if base is None:
            base = _link_side_residual(model_path, trajectory, backend, settings, stuck,
                                       outcome.selected, ctx, outcome.residual)
        fit, after = _best_on_link_side(model_path, trajectory, backend, settings, stuck,
                                        outcome.selected, ctx, cand, fit)
        trial = search.Selected(cand, fit, None, 0.0)
        seen = dataclasses.replace(fit, pred=base - after)
        verdict = judge(base, seen, ctx, gate)
        log.info("%s judged on the link side: share %.3f reduction %.2f snr %.1f t %.1f%s",
                 cand.label, verdict.share, verdict.reduction, verdict.snr,
                 verdict.consistency, "" if verdict.passed else " rejected")
        if verdict.passed:
            trial.fit, trial.verdict, trial.gain_share = seen, verdict, verdict.share
            outcome.selected.append(trial)
            base = after


def _best_on_link_side(model_path, trajectory, backend, settings, stuck, selected, ctx, cand,
                       fit):
    """(the fit, what it and `selected` leave on the link side). An elasticity's take-up time
    is chosen again there, from LINK_SIDE_LAGS and its own, by the weighted residual on the
    fitted part of the log (the held-out tail stays out of sample): on the reading side, with
    the frictions at the encoder's velocity, the proxy Panda's elbow above took the longest
    searched (80 ms) for its 10 ms, and failed the gate on the link side too (SNR 1.4); at
    10 or 20 ms it passes (SNR 2.1)."""
    lags = [None]
    if cand.effect == "joint_elasticity":
        lags += [lag for lag in LINK_SIDE_LAGS
                 if not np.isclose(lag, fit.params.get("take_up_time", 0.0), rtol=0.2)]
    best = None
    for lag in lags:
        # the state, (take-up time, compliance), warm-starts the link-side refits after it
        tried = fit if lag is None else dataclasses.replace(
            fit, params={**fit.params, "take_up_time": float(lag)},
            state=(float(lag), fit.params["compliance"]))
        after = _link_side_residual(model_path, trajectory, backend, settings, stuck,
                                    selected + [search.Selected(cand, tried, None, 0.0)], ctx)
        sse = weighted_sse(after, ctx.weights, ctx.train)
        if best is None or sse < best[0]:
            best = (sse, tried, after)
    return best[1:]


def _link_side_residual(model_path, trajectory, backend, settings, stuck, selected, ctx,
                        residual=None):
    """What `selected` leave with the readings corrected by their reading-side members and
    the others refitted there (a copy: `selected` is not changed). Without reading-side
    members that is `residual`, the search's own, when given."""
    reading = [s for s in selected if s.cand.effect in READING_SIDE]
    if not reading and residual is not None:
        return residual
    ctx2, r0, fresh = _prepared_on_link_side(model_path, trajectory, backend, settings, stuck,
                                             reading, ctx)
    try:
        others = [dataclasses.replace(s, cand=fresh[s.cand.label]) for s in selected
                  if s.cand.effect not in READING_SIDE]
        return search.backfit(others, r0, ctx2) if others else r0
    finally:
        ctx2.engine.close()


def _prepared_on_link_side(model_path, trajectory, backend, settings, stuck, reading, ctx):
    """(context, nominal residual, candidates by label) of the log prepared again with its
    readings corrected by the reading-side findings `reading`, weighted as `ctx`."""
    prelim = [{"effect": s.cand.effect, "joint": s.cand.joint, "link": s.cand.link,
               "params": s.fit.params} for s in reading]
    base = find_profile(model_path) if Path(model_path).is_file() else None
    # the first pass's per-joint timing is passed to prepare as it is, not as a delay
    profile = profile_from_findings(prelim, base, 0.0, effects=READING_SIDE)
    *_, ctx2, r0 = prepare(model_path, trajectory, backend, settings, stuck, profile,
                           ctx.cache.get("alignment_per_joint"))
    ctx2.weights = ctx.weights
    return ctx2, r0, {c.label: c for c in build_candidates(ctx2)}


def _refit_on_link_side(model_path, trajectory, backend, settings, stuck, outcome, ctx,
                        passes: int = 2):
    """With reading-side findings, the others are refitted on the link side: the log is
    prepared again with the readings corrected by those findings, exactly (as a written model
    and its profile will replay it), and the remaining findings refitted there. A payload's
    torque depends on the arm's pose, so fitting it at the readings of an encoder that is
    0.02 rad off leaves a residual as large as the noise floor. The reading-side findings are
    then corrected by what they still explain on that side, and the pass repeated."""
    reading = [s for s in outcome.selected if s.cand.effect in READING_SIDE]
    others = [s for s in outcome.selected if s.cand.effect not in READING_SIDE]
    for k in range(passes):
        ctx2, r0, fresh = _prepared_on_link_side(model_path, trajectory, backend, settings,
                                                 stuck, reading, ctx)
        for s in others:
            s.cand = fresh[s.cand.label]
        r = search.backfit(others, r0, ctx2) if others else r0
        if k == passes - 1:
            return r, ctx2
        ctx2.engine.close()
        for s in reading:  # what each still explains, added to it
            more = fresh[s.cand.label].fit(r, ctx2, s.fit.state or None)
            if more is not None:
                s.fit = _added(s.fit, more)
    return r, ctx2


def _added(fit, more):
    """A reading-side fit corrected by a further fit of the same effect on what is left."""
    params = dict(fit.params)
    for key in ("offset", "width", "compliance"):
        if key in params and key in more.params:
            params[key] = params[key] + more.params[key]
    if params.get("compliance"):
        params["stiffness"] = 1.0 / params["compliance"]
    return dataclasses.replace(fit, params=params, pred=fit.pred + more.pred)


def diagnose(model_path, log_path, backend: str = "mujoco", settings: Settings | None = None,
             progress=None, read_progress=None) -> Diagnosis:
    """Read, validate and diagnose a log file; raises LogError on a log that cannot be used."""
    robot = load_robot_model(model_path)
    trajectory = read_log(log_path, list(robot.joint_names), robot.effort_limits,
                          progress=read_progress)
    try:
        return diagnose_log(model_path, trajectory, backend, settings, progress)
    except LogError as error:
        # the checks against the model (units, limits, a dead torque channel) see the log's
        # arrays, not its file; the message names the file as the reader's own errors do
        text = str(error)
        if str(log_path) in text:
            raise
        raise LogError(f"{log_path}: {text}") from None

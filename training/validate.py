"""Cross-engine validation: the same policy, the same seeds, every engine.

Per engine: success rate with a 95% Wilson interval, mean return, episode length. Between
engines: the paired difference of success rates with a bootstrap 95% interval (episodes are
paired by seed), and open-loop divergence, where the first engine's actions are replayed in the
other from the same seed and the joint and end-effector trajectories are compared.
"""

from __future__ import annotations

import logging
from pathlib import Path
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from physics_bridge import available_backends
from physics_bridge.errors import InvalidArgument
from physics_bridge.parallel import Executor, run_jobs, seed_ranges
from physics_bridge.progress import progress
from . import env_id, make_env

log = logging.getLogger(__name__)

# Validation seeds start here, far from the training seeds (0..n_envs-1 by default), so that
# validation always runs on held-out episodes.
HELD_OUT_SEED = 1_000_000
TRANSFER_GAP = 0.10  # success-rate gap between engines that counts as a transfer failure
DIVERGENCE_EE = 0.01  # [m] end-effector distance that counts as open-loop divergence

Wrapper = Callable  # gymnasium.Env -> gymnasium.Env


@dataclass
class Episode:
    """One episode. actions (T, m); q (T+1, n) joint angles [rad] and ee (T+1, 3) end-effector
    positions [m] when the env exposes a physics_bridge engine, else None."""

    seed: int
    success: bool
    ret: float
    length: int
    actions: np.ndarray
    q: np.ndarray | None = None
    ee: np.ndarray | None = None
    diverged: bool = False  # the physics blew up and the episode was cut (counted as failure)
    # the task's outcome flags (Task.outcome_flags: collided, dropped) at the episode's end
    flags: dict = field(default_factory=dict)
    dt: float = 1.0  # [s] per step, for the jerk
    arm: np.ndarray | None = None  # the arm joints' columns of q (None: every joint)

    @property
    def mean_action_change(self) -> float:
        """Mean |a_t - a_(t-1)| over the episode's steps and action entries."""
        if len(self.actions) < 2:
            return 0.0
        return float(np.abs(np.diff(self.actions, axis=0)).mean())

    @property
    def peak_jerk(self) -> float | None:
        """Largest |d³q/dt³| [rad/s³] of an arm joint, by third differences at the control
        rate; None without a joint record or with fewer than 4 states."""
        if self.q is None or len(self.q) < 4:
            return None
        q = self.q if self.arm is None else self.q[:, self.arm]
        return float(np.abs(np.diff(q, n=3, axis=0)).max() / self.dt ** 3)


@dataclass
class EngineReport:
    """Summary of one engine's episodes."""

    backend: str
    episodes: list = field(repr=False)

    @property
    def successes(self) -> np.ndarray:
        return np.array([e.success for e in self.episodes], dtype=float)

    def summary(self) -> dict:
        s = self.successes
        returns = np.array([e.ret for e in self.episodes])
        lengths = np.array([e.length for e in self.episodes])
        lo, hi = wilson_interval(int(s.sum()), len(s))
        out = {"success_rate": float(s.mean()), "success_ci95": [lo, hi],
               "successes": int(s.sum()), "episodes": len(s),
               "mean_return": float(returns.mean()), "std_return": float(returns.std()),
               "mean_length": float(lengths.mean()), "std_length": float(lengths.std()),
               "diverged_episodes": int(sum(e.diverged for e in self.episodes))}
        flags = sorted({k for e in self.episodes for k in e.flags})
        out["outcomes"] = {}
        for k in flags:
            n = sum(bool(e.flags.get(k)) for e in self.episodes)
            out["outcomes"][k] = {"rate": n / len(s), "ci95": list(wilson_interval(n, len(s))),
                                  "episodes": n}
        jerks = [e.peak_jerk for e in self.episodes if e.peak_jerk is not None]
        out["smoothness"] = {
            "mean_abs_action_change": float(np.mean([e.mean_action_change
                                                     for e in self.episodes])),
            "peak_joint_jerk_median": float(np.median(jerks)) if jerks else None,
            "peak_joint_jerk_max": float(np.max(jerks)) if jerks else None}
        return out


def check_seeds(seed: int, episodes: int) -> None:
    """Episode seeds seed..seed+episodes-1 must be valid reset seeds (whole numbers >= 0)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0 \
            or seed + episodes > 2**63:
        raise InvalidArgument(f"--seed must be a whole number >= 0, got {seed!r}")


def check_per_job(episodes_per_job) -> None:
    if isinstance(episodes_per_job, bool) or not isinstance(episodes_per_job, int) \
            or episodes_per_job < 1:
        raise InvalidArgument(f"--episodes-per-job must be a whole number >= 1, got "
                              f"{episodes_per_job!r}")


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion (well-behaved at 0% and 100%)."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))


def paired_bootstrap_gap(a: np.ndarray, b: np.ndarray, n_boot: int = 10_000,
                         seed: int = 0) -> tuple[float, float, float]:
    """(mean(a) - mean(b), 2.5%, 97.5%) with episodes resampled jointly (paired by seed)."""
    if len(a) != len(b) or len(a) == 0:
        raise InvalidArgument(f"paired samples must have the same non-zero length: {len(a)}, {len(b)}")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(a), size=(n_boot, len(a)))
    gaps = a[idx].mean(axis=1) - b[idx].mean(axis=1)
    lo, hi = np.percentile(gaps, [2.5, 97.5])
    return float(a.mean() - b.mean()), float(lo), float(hi)


# ----- running episodes -----------------------------------------------------------------------
def _engine(env):
    return getattr(env.unwrapped, "engine", None)


def _ee_link(env) -> str | None:
    """The end-effector link name: `env.ee_link`, or the env's robot spec's `ee_link`."""
    u = env.unwrapped
    if isinstance(getattr(u, "ee_link", None), str):
        return u.ee_link
    return getattr(getattr(u, "robot", None), "ee_link", None)


def _probe(env) -> tuple[np.ndarray, np.ndarray] | None:
    engine, link = _engine(env), _ee_link(env)
    if engine is None or link is None:
        return None
    return engine.sync_state().q.copy(), np.asarray(engine.link_pose(link).position, float).copy()


def control_dt(env) -> float:
    """Seconds per env step, from the env's own timing (1 when it has none)."""
    u = env.unwrapped
    for attr in ("control_dt", "dt_control", "dt"):
        value = getattr(u, attr, None)
        if isinstance(value, (int, float)) and value > 0:
            return float(value)
    fps = u.metadata.get("render_fps") if hasattr(u, "metadata") else None
    return 1.0 / fps if fps else 1.0


def run_episode(env, policy, seed: int, actions: np.ndarray | None = None,
                record: bool = False) -> Episode:
    """One episode from `env.reset(seed=seed)`: the policy acts, or `actions` are replayed
    open loop (stopping early if the env ends first). Success is the last step's
    `info["is_success"]`."""
    obs, info = env.reset(seed=int(seed))
    qs, ees, acts = [], [], []
    if record:
        p = _probe(env)
        if p is not None:
            qs.append(p[0])
            ees.append(p[1])
    ret, t, success, done, diverged = 0.0, 0, False, False, False
    horizon = len(actions) if actions is not None else None
    while not done and (horizon is None or t < horizon):
        a = policy.act(obs) if actions is None else actions[t]
        obs, r, terminated, truncated, info = env.step(a)
        acts.append(np.asarray(a, dtype=np.float64))
        ret += float(r)
        t += 1
        done = terminated or truncated
        success = bool(info.get("is_success", False))
        diverged = diverged or bool(info.get("diverged", False))
        if qs and not diverged:
            q, ee = _probe(env)
            qs.append(q)
            ees.append(ee)
    task = getattr(env.unwrapped, "task", None)
    flags = {k: bool(info.get(k, False)) for k in getattr(task, "outcome_flags", ())}
    arm = getattr(env.unwrapped, "arm_index", None)
    return Episode(int(seed), success, ret, t, np.array(acts),
                   np.array(qs) if qs else None, np.array(ees) if ees else None, diverged,
                   flags, control_dt(env), arm)


def evaluate(policy, env: str, backend: str, seeds: Sequence[int], env_kwargs: dict | None = None,
             wrappers: Sequence[Wrapper] = (), record: bool = False,
             progress: Callable | None = None) -> EngineReport:
    """Run `policy` once per seed in `backend`; wrappers are applied innermost first."""
    e = make_env(env, backend, **(env_kwargs or {}))
    for w in wrappers:
        e = w(e)
    try:
        if hasattr(policy, "check_env"):  # before any episode: a policy for another env fails here
            policy.check_env(e)
        episodes = []
        for s in seeds:
            episodes.append(run_episode(e, policy, s, record=record))
            if progress:
                progress()
        return EngineReport(backend, episodes)
    finally:
        e.close()


def _robot_shown(robot) -> str | None:
    """A robot as a report records it: a model file by its absolute path, else as given (a
    bundled name, or None for the env's default arm)."""
    if robot is None or not isinstance(robot, (str, Path)):
        return None if robot is None else str(robot)
    return str(Path(robot).absolute()) if Path(robot).is_file() else str(robot)


def check_policy(policy, env: str, backend: str, env_kwargs: dict | None = None) -> None:
    """Raise PolicyFileError, before any job, when `policy` was not made for `env`."""
    if not hasattr(policy, "check_env"):
        return
    e = make_env(env, backend, **(env_kwargs or {}))
    try:
        policy.check_env(e)
        warn = getattr(policy, "warn_of_another_task", None)  # a caller's own policy may lack it
        if warn is not None:
            warn(e)
    finally:
        e.close()


def replay(reference: EngineReport, env: str, backend: str, env_kwargs: dict | None = None,
           wrappers: Sequence[Wrapper] = (), max_episodes: int | None = None,
           progress: Callable | None = None) -> dict:
    """Replay `reference`'s actions in `backend` from the same seeds, recording the paths.

    Returns {"episodes": the replayed Episodes, or None when the reference has no joint
    record, "dt": control period [s], "joint_names"}; `path_divergence` compares them.
    """
    e = make_env(env, backend, **(env_kwargs or {}))
    for w in wrappers:
        e = w(e)
    out = {"episodes": [], "dt": control_dt(e),
           "joint_names": list(getattr(_engine(e), "joint_names", ()))}
    try:
        for ep in reference.episodes[:max_episodes]:
            if ep.q is None:
                out["episodes"] = None
                break
            out["episodes"].append(run_episode(e, None, ep.seed, actions=ep.actions, record=True))
            if progress:
                progress()
    finally:
        e.close()
    return out


def path_divergence(reference: EngineReport, replayed: dict, backend: str) -> tuple[dict, list]:
    """Compare `reference`'s paths with their replay in `backend` (from `replay`).

    Returns (summary, curves): per-joint RMS of q differences [rad] over all compared steps,
    and per episode the time [s] until the end effectors are more than DIVERGENCE_EE apart
    (None: never); curves holds each episode's end-effector gap [m] per step, for plots.
    """
    if replayed["episodes"] is None:
        return {"available": False,
                "reason": "the env exposes no physics_bridge engine or end-effector link"}, []
    dt = replayed["dt"]
    sq, count, times, max_gap, curves = None, 0, [], [], []
    for ep, rep in zip(reference.episodes, replayed["episodes"]):
        n = min(len(rep.q), len(ep.q))
        dq = rep.q[:n] - ep.q[:n]
        sq = (dq ** 2).sum(axis=0) + (0 if sq is None else sq)
        count += n
        gap = np.linalg.norm(rep.ee[:n] - ep.ee[:n], axis=1)
        curves.append(gap)
        max_gap.append(float(gap.max()))
        over = np.flatnonzero(gap > DIVERGENCE_EE)
        times.append(float(over[0] * dt) if over.size else None)
    diverged = [t for t in times if t is not None]
    sq = np.zeros(0) if sq is None else sq
    names = replayed["joint_names"] or [f"j{i}" for i in range(len(sq))]
    return {
        "available": True, "from": reference.backend, "to": backend, "episodes": len(times),
        "control_dt_s": dt,
        "joint_rms_rad": {n: float(v) for n, v in zip(names, np.sqrt(sq / max(count, 1)))},
        "time_to_1cm_s": times,
        "diverged_fraction": len(diverged) / max(len(times), 1),
        "median_time_to_1cm_s": float(np.median(diverged)) if diverged else None,
        "min_time_to_1cm_s": float(min(diverged)) if diverged else None,
        "max_ee_gap_m": float(max(max_gap)) if max_gap else 0.0,
    }, curves


def open_loop_divergence(reference: EngineReport, env: str, backend: str,
                         env_kwargs: dict | None = None, wrappers: Sequence[Wrapper] = (),
                         max_episodes: int | None = None, progress: Callable | None = None) -> tuple:
    """Replay `reference`'s actions in `backend` and compare the paths (`path_divergence`)."""
    return path_divergence(reference, replay(reference, env, backend, env_kwargs, wrappers,
                                        max_episodes, progress), backend)


# ----- the sweep's jobs: a seed range each, every engine and every replay within the job -------
EPISODES_PER_JOB = 10  # seeds per job of a validate or robustness sweep


def _episode_data(e: Episode) -> dict:
    """An Episode as plain data (floats survive exactly: a job's result is JSON-able)."""
    def arr(a):
        return None if a is None else a.tolist()
    return {"seed": e.seed, "success": bool(e.success), "ret": float(e.ret), "length": e.length,
            "actions": arr(e.actions), "q": arr(e.q), "ee": arr(e.ee),
            "diverged": bool(e.diverged), "flags": {k: bool(v) for k, v in e.flags.items()},
            "dt": float(e.dt), "arm": arr(e.arm)}


def _episode(d: dict) -> Episode:
    def arr(a):
        return None if a is None else np.array(a, dtype=np.float64)
    arm = d.get("arm")
    return Episode(d["seed"], d["success"], d["ret"], d["length"], arr(d["actions"]),
                   arr(d["q"]), arr(d["ee"]), d["diverged"], dict(d.get("flags", {})),
                   float(d.get("dt", 1.0)), None if arm is None else np.array(arm, dtype=int))


def perturbation_names(wrappers: dict | None) -> dict[str, list[str]]:
    """The names of validate's per-engine wrappers: a job carries names, not functions."""
    from .robustness import PERTURBATIONS

    names: dict[str, list[str]] = {}
    for backend, ws in (wrappers or {}).items():
        for w in ws:
            name = w if isinstance(w, str) else getattr(w, "label", None)
            if name not in PERTURBATIONS:
                raise InvalidArgument(f"wrappers for {backend} must be perturbations by name "
                                      f"({', '.join(PERTURBATIONS)}) or robustness.perturbation"
                                      f"(name), so that every worker can build them; got {w!r}")
            names.setdefault(backend, []).append(name)
    return names


def validate_job(job: dict) -> dict:
    """One seed range in every engine, and the first engine's actions replayed in the others."""
    from . import one_torch_thread
    from .policy import load_policy
    from .robustness import perturbation

    pol = load_policy(job["policy"])
    one_torch_thread()
    first, n = job["seeds"]
    backends, env, kwargs = job["backends"], job["env"], job["env_kwargs"]
    wrappers = {b: [perturbation(w) for w in ws] for b, ws in job["perturb"].items()}
    # every engine records its joints (for the jerk); the first one's also for the replay
    reports = [evaluate(pol, env, b, range(first, first + n), kwargs, wrappers.get(b, ()),
                        record=True) for b in backends]
    replays = [replay(reports[0], env, b, kwargs, wrappers.get(b, ()), job["replays"])
               for b in backends[1:]]
    return {"episodes": [[_episode_data(e) for e in r.episodes] for r in reports],
            "replays": [dict(r, episodes=None if r["episodes"] is None else
                             [_episode_data(e) for e in r["episodes"]]) for r in replays]}


def _describe_job(job: dict) -> str:
    first, n = job["seeds"]
    return f"seeds {first}..{first + n - 1} in {', '.join(job['backends'])}"


# ----- the whole comparison -------------------------------------------------------------------
def compare(reports: Sequence[EngineReport], seed: int = 0) -> list[dict]:
    """Differences of every engine from the first one, with the transfer-failure verdict.

    transfer_failure: the bootstrap 95% interval of the success gap lies entirely beyond
    TRANSFER_GAP (the engines differ by more than 10 points, with confidence);
    transfer_warning: the point estimate is beyond TRANSFER_GAP but the interval is not.
    """
    base = reports[0]
    out = []
    for other in reports[1:]:
        gap, lo, hi = paired_bootstrap_gap(base.successes, other.successes, seed=seed)
        sa, sb = base.summary(), other.summary()
        failure = lo > TRANSFER_GAP or hi < -TRANSFER_GAP
        out.append({
            "from": base.backend, "to": other.backend,
            "success_gap": gap, "success_gap_ci95": [lo, hi],
            "return_gap": sa["mean_return"] - sb["mean_return"],
            "length_gap": sa["mean_length"] - sb["mean_length"],
            "transfer_failure": bool(failure),
            "transfer_warning": bool(not failure and abs(gap) > TRANSFER_GAP),
        })
    return out


class ValidationResult(dict):
    """validate()'s JSON-ready result; `curves[k]` holds the open-loop end-effector gaps [m]
    per episode of the k-th replay, for plots (not part of the JSON)."""

    def __init__(self, data: dict, curves: list):
        super().__init__(data)
        self.curves = curves


def validate(policy, env: str, backends: Sequence[str] | None = None,
             episodes: int = 100, seed: int = HELD_OUT_SEED, env_kwargs: dict | None = None,
             wrappers: dict | None = None, divergence_episodes: int | None = None,
             show_progress: bool = False, executor: Executor | None = None,
             episodes_per_job: int = EPISODES_PER_JOB) -> dict:
    """Evaluate `policy` (a Policy or a path) in every backend with seeds seed..seed+episodes-1.

    wrappers maps a backend to a list of gymnasium wrappers applied only there (for example a
    perturbation from `robustness.PERTURBATIONS` to check that a mismatch is caught).
    Returns a JSON-ready dict; `success_rate` maps backend -> rate.

    The episodes run as jobs of `episodes_per_job` seeds on `executor` (default: serially, in
    this process); each job runs its seeds in every engine and replays them, so the result does
    not depend on the executor.
    """
    from .policy import Policy, load_policy

    backends = list(available_backends() if backends is None else backends)
    if not backends:
        raise InvalidArgument("validate needs at least one backend")
    if episodes < 1:
        raise InvalidArgument(f"--episodes must be >= 1, got {episodes}")
    check_per_job(episodes_per_job)
    check_seeds(seed, episodes)
    if divergence_episodes is not None and divergence_episodes < 0:
        raise InvalidArgument(f"--divergence-episodes must be >= 0, got {divergence_episodes}")
    pol = policy if isinstance(policy, Policy) else load_policy(policy)
    wrappers = wrappers or {}
    unknown = set(wrappers) - set(backends)
    if unknown:
        raise InvalidArgument(f"wrappers given for {sorted(unknown)}, not in backends {backends}")
    seeds = list(range(seed, seed + episodes))
    n_div = episodes if divergence_episodes is None else min(divergence_episodes, episodes)
    total = episodes * len(backends) + n_div * (len(backends) - 1)
    check_policy(pol, env, backends[0], env_kwargs)  # a policy for another env fails once, here
    jobs = [{"policy": str(pol.path), "env": env, "backends": backends,
             "env_kwargs": env_kwargs or {}, "perturb": perturbation_names(wrappers),
             "seeds": r, "replays": max(0, min(r[1], n_div - (r[0] - seed)))}
            for r in seed_ranges(seed, episodes, episodes_per_job)]
    weights = [j["seeds"][1] * len(backends) + j["replays"] * (len(backends) - 1) for j in jobs]
    with progress(total, "validating", show_progress) as tick:
        sweep = run_jobs(validate_job, jobs, executor, describe=_describe_job, weights=weights,
                         tick=tick)
    reports = [EngineReport(b, [_episode(d) for res in sweep.results for d in res["episodes"][i]])
               for i, b in enumerate(backends)]
    replays = []
    for k, b in enumerate(backends[1:]):
        parts = [res["replays"][k] for res in sweep.results]
        unavailable = any(p["episodes"] is None for p in parts)
        replayed = dict(parts[0], episodes=None if unavailable else
                        [_episode(d) for p in parts for d in p["episodes"]])
        replays.append(path_divergence(reports[0], replayed, b))
    diffs = compare(reports, seed=seed)
    divergence = [summary for summary, _ in replays]
    from .export import check_onnx

    onnx = check_onnx(pol.path) if getattr(pol, "kind", "") == "torch" else None
    return ValidationResult({
        "env": env_id(env), "policy": str(Path(getattr(pol, "path", policy)).absolute()),
        # the arm the seeds ran on: a file path, made absolute, or a bundled robot's name
        "robot": _robot_shown((env_kwargs or {}).get("robot")), "backends": list(backends),
        "episodes": episodes, "seeds": [seeds[0], seeds[-1]],
        "perturbed": {b: [getattr(w, "label", getattr(w, "__name__", repr(w))) for w in ws]
                      for b, ws in wrappers.items()},
        "success_rate": {r.backend: r.summary()["success_rate"] for r in reports},
        "per_backend": {r.backend: r.summary() for r in reports},
        "differences": diffs,
        "open_loop": divergence,
        "onnx": onnx,
        "transfer_failure": any(d["transfer_failure"] for d in diffs),
        "transfer_failure_rule": (f"paired bootstrap 95% CI of the success-rate gap entirely "
                                  f"beyond ±{100 * TRANSFER_GAP:.0f} points"),
    }, curves=[c for _, c in replays])


def format_report(result: dict) -> str:
    """Human-readable lines for the terminal."""
    lines = [(f"{result['env']}  policy {result['policy']}  seeds "
             f"{result['seeds'][0]}..{result['seeds'][1]}")]
    for b, s in result["per_backend"].items():
        lo, hi = s["success_ci95"]
        pert = result["perturbed"].get(b)
        lines.append(f"  {b:9s} success {100 * s['success_rate']:5.1f}% "
                     f"[{100 * lo:.1f}, {100 * hi:.1f}]  return {s['mean_return']:8.2f}  "
                     f"length {s['mean_length']:5.1f}" + (f"  (perturbed: {', '.join(pert)})"
                                                          if pert else "")
                     + (f"  [{s['diverged_episodes']} episodes cut: simulation diverged]"
                        if s["diverged_episodes"] else ""))
        for name, o in s.get("outcomes", {}).items():
            lines.append(f"  {'':9s} {name} {100 * o['rate']:5.1f}% [{100 * o['ci95'][0]:.1f}, "
                         f"{100 * o['ci95'][1]:.1f}] of episodes")
        sm = s.get("smoothness")
        if sm:
            jerk = sm["peak_joint_jerk_median"]
            lines.append(f"  {'':9s} smoothness: mean |action change| "
                         f"{sm['mean_abs_action_change']:.3f}"
                         + (f", peak joint jerk median {jerk:.0f} rad/s³ (max "
                            f"{sm['peak_joint_jerk_max']:.0f})" if jerk is not None else ""))
    for d in result["differences"]:
        lo, hi = d["success_gap_ci95"]
        verdict = ("TRANSFER FAILURE" if d["transfer_failure"] else
                   "warning: gap > 10 points, interval inconclusive" if d["transfer_warning"]
                   else "ok")
        lines.append(f"  {d['from']} - {d['to']}: success {100 * d['success_gap']:+.1f} points "
                     f"[{100 * lo:+.1f}, {100 * hi:+.1f}]  return {d['return_gap']:+.2f}  "
                     f"length {d['length_gap']:+.1f}  -> {verdict}")
    for o in result["open_loop"]:
        if not o.get("available"):
            lines.append(f"  open loop: {o.get('reason')}")
            continue
        rms = ", ".join(f"{v:.1e}" for v in o["joint_rms_rad"].values())
        med = o["median_time_to_1cm_s"]
        lines.append(f"  open loop {o['from']} -> {o['to']}: joint RMS [rad] {rms}; EE > 1 cm in "
                     f"{100 * o['diverged_fraction']:.0f}% of episodes"
                     + (f" (median {med:.2f} s)" if med is not None else "")
                     + f"; max EE gap {1000 * o['max_ee_gap_m']:.1f} mm")
    onnx = result.get("onnx")
    if onnx:
        lines.append(f"  ONNX: max |onnx - torch| {onnx['max_abs_diff']:.1e} over "
                     f"{onnx['n_checked']} observations "
                     f"({'ok' if onnx['parity_ok'] else 'FAILED'}); "
                     f"{onnx['us_per_step']:.0f} µs per step (batch 1, 1 thread)")
    return "\n".join(lines)


def plot(result: dict, path) -> None:
    """Success per engine with Wilson intervals, and open-loop end-effector gap over time."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    names = list(result["per_backend"])
    rates = [100 * result["per_backend"][b]["success_rate"] for b in names]
    err = np.array([[r - 100 * result["per_backend"][b]["success_ci95"][0],
                     100 * result["per_backend"][b]["success_ci95"][1] - r]
                    for b, r in zip(names, rates)]).T.clip(min=0.0)  # rounding at 0% / 100%
    ax1.bar(names, rates, yerr=err, capsize=6, color=["tab:blue", "tab:orange", "tab:green"][:len(names)])
    ax1.set_ylim(0, 105)
    ax1.set_ylabel("success [%] (95% Wilson CI)")
    ax1.set_title(result["env"])
    for o, curves in zip(result["open_loop"], getattr(result, "curves", [])):
        if not o.get("available"):
            continue
        dt = o["control_dt_s"]
        for c in curves:
            ax2.plot(np.arange(len(c)) * dt, np.maximum(1000 * c, 1e-6), color="tab:gray",
                     alpha=0.3, lw=0.8)
        ax2.axhline(1000 * DIVERGENCE_EE, color="tab:red", ls="--", label="1 cm")
        ax2.set_title(f"open loop: {o['from']} actions replayed in {o['to']}")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("end-effector gap [mm]")
    ax2.set_yscale("log")
    ax2.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

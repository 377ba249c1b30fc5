"""s2r-benchmark: blind check of the diagnosis on logs from two independent plants.

  proxy     the hardware proxy (`proxy.py`): physics_bridge's own engine with hidden effects
  mjplant   the second plant (`mjplant/`): MuJoCo used directly, sharing no code with the
            diagnosis or the proxy, closed-loop on measured signals, with randomised nuisances

Each case draws an arm, a kind (null, single effect, or friction on every joint plus one or two
others), the effects' locations and magnitudes, runs the plant, and diagnoses its log without the
labels. The two plants are scored separately; every rate comes with a 95% Wilson interval and
the mean reduction with a bootstrap interval.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import tempfile
from pathlib import Path

import numpy as np

import physics_bridge as pb
from physics_bridge.errors import InvalidArgument
from . import case_rules
from .arms import ARMS, arm_path
from physics_bridge.parallel import run_jobs
from .diagnose import Settings, diagnose, diagnose_log
from .effects import EFFECT_NAMES, JOINT_LOCAL_EFFECTS
from .log_io import LogError
from .significance import Gate

log = logging.getLogger(__name__)

PLANTS = ("proxy", "mjplant")
# [s] the shortest case log: the reader needs 2 s, and the plants settle and excite first
MIN_CASE_DURATION = 3.0
NULL = "none"
GLOBAL = ("actuation_delay", "payload_mass", "base_tilt")   # located by their name alone


def robot_path(name: str) -> str:
    """Model file of a benchmark arm (the repaired one for the xArm6)."""
    return arm_path(name)


def _location(effect: str, joint, link):
    if effect in GLOBAL:
        return None
    return link if effect == "link_mass_error" else joint


def _kinds(rng, n: int, null_fraction: float, multi_fraction: float) -> list[tuple]:
    """(kind, effect) per case: kinds in a shuffled but exact proportion, and the single-effect
    cases cycling through the catalogue in shuffled rounds, so that every effect is drawn about
    equally often and small runs still hold every kind."""
    n_null = int(round(null_fraction * n))
    n_multi = int(round(multi_fraction * n))
    kinds = ["null"] * n_null + ["multi"] * n_multi + ["single"] * (n - n_null - n_multi)
    rng.shuffle(kinds)
    effects: list = []
    out = []
    for kind in kinds:
        if kind == "single":
            if not effects:
                effects = list(rng.permutation(EFFECT_NAMES))
            out.append((kind, str(effects.pop())))
        else:
            out.append((kind, None))
    return out


def _first_fair(make):
    """make(k) for the experiments k = 0, 1, ... until one gives a fair case (`case_rules`):
    (its result, the draws refused on the experiments given up before it)."""
    for k in range(case_rules.EXPERIMENTS):
        try:
            return make(k), k * 4 * case_rules.REDRAWS
        except case_rules.NoFairCase as exc:
            last = exc
    raise last


def _run_proxy_case(i, robot, kind, effect, rng, case_seed, duration, backend, settings):
    from .cases_proxy import run_case
    from .proxy import MultiSine
    urdf = robot_path(robot)
    model = pb.load_robot_model(urdf)

    def make(k):
        # the first experiment's excitation is seeded by the case alone, as it always was
        excitation = MultiSine.random(model, np.random.default_rng(
            case_seed if k == 0 else [case_seed, k]))
        return run_case(rng, robot, case_seed, kind, excitation, duration, effect, backend)
    (case, traj), refused = _first_fair(make)
    diag = diagnose_log(urdf, traj, backend=backend, settings=settings)
    truth = [(e.name, _location(e.name, e.joint, e.link), e.params) for e in case.effects]
    return truth, diag, {"nuisances": {}, "redraws": refused + case.redraws,
                         "detectability": case.detectability}


def _run_mjplant_case(i, robot, kind, effect, rng, case_seed, duration, backend, settings):
    from .cases_mjplant import run_case
    urdf = robot_path(robot)
    with tempfile.TemporaryDirectory(prefix="s2r_mjplant_") as tmp:
        path = Path(tmp) / "log.csv"
        # another experiment draws its nuisances and excitation settings on from `rng`
        case, refused = _first_fair(
            lambda k: run_case(rng, robot, urdf, case_seed, kind, duration, effect, path))
        diag = diagnose(urdf, path, backend=backend, settings=settings)
    truth = [(p.name, _location(p.name, p.joint, p.link), p.params) for p in case.planted]
    s = case.settings
    nuisances = {"encoder_noise": s.encoder_noise, "velocity_cutoff": s.velocity_cutoff,
                 "torque_noise": s.torque_noise, "jitter": s.jitter, "drop": s.drop,
                 "bandwidth": s.bandwidth, "feedforward": s.feedforward,
                 "harmonics": s.harmonics, "band": s.band}
    return truth, diag, {"nuisances": nuisances, "redraws": refused + case.redraws,
                         "detectability": case.detectability}


def run_benchmark(cases: int = 50, seed: int = 0, robots=ARMS, plant: str = "mjplant",
                  duration: float = 12.0, null_fraction: float = 0.2,
                  multi_fraction: float = 0.15, backend: str = "mujoco",
                  settings: Settings | None = None, progress=None, executor=None) -> dict:
    """Run `cases` blind cases on `plant` and return the scores and the per-case results.
    Case i uses seed `seed * 100003 + i` for its plant; the draws are reproducible. Each case
    is a job on `executor` (physics_bridge.parallel; default serial), so the scores do not
    depend on where the cases ran."""
    if cases < 1:
        raise InvalidArgument(f"--cases must be >= 1, got {cases}")
    if not duration >= MIN_CASE_DURATION or not math.isfinite(duration):
        raise InvalidArgument(f"--duration must be a number of seconds >= "
                              f"{MIN_CASE_DURATION:g} (a case's log; 10-12 s is usual), got "
                              f"{duration}")
    for what, share in (("--null-fraction", null_fraction), ("--multi-fraction", multi_fraction)):
        if not 0.0 <= share <= 1.0:
            raise InvalidArgument(f"{what} must be a share in [0, 1], got {share}")
    if null_fraction + multi_fraction > 1.0:
        raise InvalidArgument(f"--null-fraction and --multi-fraction add up to "
                              f"{null_fraction + multi_fraction:g}; together they are at most 1 "
                              "(the rest are single-effect cases)")
    if not robots:
        raise InvalidArgument(f"--robots names no robot; choose from {', '.join(ARMS)}")
    if plant not in PLANTS:
        raise InvalidArgument(f"unknown plant {plant!r}; choose from {', '.join(PLANTS)}")
    for r in robots:
        if r not in ARMS:
            raise InvalidArgument(f"unknown robot {r!r}; choose from {', '.join(ARMS)}")
    rng = np.random.default_rng(seed)
    kinds = _kinds(rng, cases, null_fraction, multi_fraction)
    settings = dataclasses.asdict(settings or Settings())
    jobs = []
    for i in range(cases):
        kind, effect = kinds[i]
        # each case draws from its own stream (seeded by its seed): it can be rerun alone,
        # on any worker
        jobs.append({"case": i, "plant": plant, "robot": robots[i % len(robots)],
                     "kind": kind, "effect": effect, "seed": seed * 100003 + i,
                     "duration": duration, "backend": backend, "settings": settings})
    # `progress` wraps an iterable (a bar over the cases): one item taken per finished case
    bar = iter(progress(range(cases)) if progress is not None else ())
    sweep = run_jobs(benchmark_case, jobs, executor, tick=lambda n=1: next(bar, None),
                     describe=lambda j: f"{j['plant']} case {j['case']} ({j['robot']}, "
                     f"seed {j['seed']})")
    for _ in bar:  # let the bar finish
        pass
    return score(sweep.results)


def benchmark_case(job: dict) -> dict:
    """One case (on any worker): the plant's log with the case's hidden effects, diagnosed
    blind; a JSON-able result."""
    run_case = _run_proxy_case if job["plant"] == "proxy" else _run_mjplant_case
    i, robot, kind, case_seed = job["case"], job["robot"], job["kind"], job["seed"]
    settings = dict(job["settings"])
    settings = Settings(**{**settings, "gate": Gate(**settings["gate"])})
    try:
        truth, diag, drawn = run_case(i, robot, kind, job["effect"],
                                          np.random.default_rng([case_seed, 0]), case_seed,
                                          job["duration"], job["backend"], settings)
    except LogError as exc:  # kept as a miss: the plant wrote a log the reader refused
        log.error("case %d: %s", i, exc)
        return {"plant": job["plant"], "robot": robot, "kind": "error", "seed": case_seed,
                "truth": [], "truth_params": [], "found": [], "found_params": [],
                "reductions": [None], "warnings": 1, "runtime": 0.0, "nuisances": {},
                "redraws": 0, "detectability": None, "error": str(exc)}
    found = [(f["effect"], _location(f["effect"], f["joint"], f["link"]), f["reduction"])
             for f in diag.findings]
    result = {
        "plant": job["plant"], "robot": robot, "kind": kind, "seed": case_seed,
        "truth": [(e, loc) for e, loc, _ in truth],
        "truth_params": [p for _, _, p in truth],
        "found": [(e, loc) for e, loc, _ in found],
        "found_params": [f["params"] for f in diag.findings],
        "reductions": [red for _, _, red in found],
        "warnings": len(diag.warnings), "runtime": round(diag.runtime, 2),
        **drawn}
    log.info("case %d %s %s: truth %s found %s", i, robot, kind, result["truth"],
             result["found"])
    return _plain(result)


def _plain(value):
    """numpy scalars and arrays as Python numbers and lists (a job's result is JSON-able)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float] | None:
    """95% Wilson score interval of a proportion k/n."""
    if n == 0:
        return None
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (float(max(0.0, mid - half)), float(min(1.0, mid + half)))


def _rate(flags) -> dict:
    flags = list(flags)
    k = int(sum(flags))
    return {"value": k / len(flags) if flags else None, "k": k, "n": len(flags),
            "ci95": wilson(k, len(flags))}


def _mean(values, seed: int = 0) -> dict:
    values = np.asarray(list(values), float)
    if not len(values):
        return {"value": None, "n": 0, "ci95": None}
    rng = np.random.default_rng(seed)
    boot = [rng.choice(values, len(values)).mean() for _ in range(2000)]
    return {"value": float(values.mean()), "n": int(len(values)),
            "ci95": (float(np.quantile(boot, 0.025)), float(np.quantile(boot, 0.975)))}


def score(results: list) -> dict:
    """Top-1 effect and location accuracy (single effect), clean null logs, reductions,
    multi-effect recall and spurious findings, runtime, and the confusion matrix."""
    single = [r for r in results if r["kind"] == "single"]
    nulls = [r for r in results if r["kind"] == "null"]
    multi = [r for r in results if r["kind"] == "multi"]

    def top(r):
        return r["found"][0] if r["found"] else (NULL, None)

    correct = [r for r in single if top(r)[0] == r["truth"][0][0]]
    local = [r for r in single if r["truth"][0][0] in JOINT_LOCAL_EFFECTS
             and r["truth"][0][0] != "link_mass_error"]
    links = [r for r in single if r["truth"][0][0] == "link_mass_error"]
    labels = [NULL, *EFFECT_NAMES]
    confusion = {t: {f: 0 for f in labels} for t in labels}
    for r in single + nulls:
        confusion[r["truth"][0][0] if r["truth"] else NULL][top(r)[0]] += 1

    def spurious(r):
        truth = {tuple(t) for t in r["truth"]}
        return sum(1 for f in r["found"] if tuple(f) not in truth)

    def recalled(r):
        found = {tuple(f) for f in r["found"]}
        return all(tuple(t) in found for t in r["truth"])

    runtimes = [r["runtime"] for r in results if r["kind"] != "error"]
    return {
        "cases": len(results), "single_cases": len(single), "null_cases": len(nulls),
        "multi_cases": len(multi), "failed_cases": sum(r["kind"] == "error" for r in results),
        # draws refused by the generator's fairness rules (`case_rules`) and drawn again
        "redraws": int(sum(r.get("redraws", 0) for r in results)),
        "top1_accuracy": _rate(top(r)[0] == r["truth"][0][0] for r in single),
        "joint_accuracy": _rate(top(r)[1] == r["truth"][0][1] for r in local),
        "link_accuracy": _rate(top(r)[1] == r["truth"][0][1] for r in links),
        "null_clean_rate": _rate(not r["found"] for r in nulls),
        "mean_reduction_correct": _mean(r["reductions"][0] for r in correct),
        "multi_all_found": _rate(recalled(r) for r in multi),
        "multi_at_most_one_spurious": _rate(spurious(r) <= 1 for r in multi),
        "multi_mean_spurious": float(np.mean([spurious(r) for r in multi])) if multi else None,
        "runtime_mean": float(np.mean(runtimes)) if runtimes else None,
        "runtime_max": float(np.max(runtimes)) if runtimes else None,
        "confusion": confusion, "results": results,
    }


def format_scores(s: dict, title: str = "") -> str:
    def rate(m) -> str:
        if m["value"] is None:
            return "n/a"
        lo, hi = m["ci95"]
        k = f"{m['k']}/{m['n']}, " if "k" in m else f"n={m['n']}, "
        return f"{100 * m['value']:.1f}% ({k}95% CI {100 * lo:.1f}-{100 * hi:.1f}%)"

    lines = [title] if title else []
    lines += [
        f"cases: {s['cases']} ({s['single_cases']} single-effect, {s['multi_cases']} "
        f"multi-effect, {s['null_cases']} null, {s['failed_cases']} failed to run; "
        f"{s['redraws']} draws redrawn by the case rules)",
        f"top-1 effect accuracy: {rate(s['top1_accuracy'])}",
        f"joint accuracy (joint-local effects): {rate(s['joint_accuracy'])}",
        f"link accuracy (link_mass_error): {rate(s['link_accuracy'])}",
        f"null logs with no finding: {rate(s['null_clean_rate'])}",
        f"mean held-out reduction, correctly named: {rate(s['mean_reduction_correct'])}",
        f"multi-effect, every planted effect found: {rate(s['multi_all_found'])}",
        f"multi-effect, at most one spurious finding: {rate(s['multi_at_most_one_spurious'])}",
    ]
    if s["runtime_mean"] is not None:
        lines.append(f"diagnosis time per log: mean {s['runtime_mean']:.1f} s, "
                     f"max {s['runtime_max']:.1f} s")
    lines.append("confusion matrix (rows: hidden effect, columns: top finding; single and null):")
    labels = list(s["confusion"])
    lines.append(" " * 18 + " ".join(f"{c[:6]:>6}" for c in labels))
    for t in labels:
        row = s["confusion"][t]
        if sum(row.values()):
            lines.append(f"{t:>18}" + " ".join(f"{row[c]:>6}" for c in labels))
    return "\n".join(lines)

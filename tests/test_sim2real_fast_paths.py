"""The diagnosis's fast paths give what the direct computations give (real MuJoCo engine, a
short log of the second plant): the payload's regrouped basis and its fit on the factored
residual, the block sums of the noise floor's folds, the scalar box QP; a dry friction
refitted from the warm start of another residual fits as well as from scratch; a long log averaged
down early gives the findings of its full rate; and the benchmark prints a progress line per
case when stderr is not a terminal."""

import importlib

import numpy as np
import pytest
from scipy.optimize import least_squares

from commands.cli import main
from physics_bridge import load_robot_model
from sim2real.benchmark import robot_path
from sim2real import diagnose as diagnose_module
from sim2real.diagnose import Settings, build_candidates, diagnose_log, prepare
from sim2real.effects import bodies
from sim2real.effects.base import _box_qp, bounded_search, weighted_sse
from sim2real.log_io import read_log
from sim2real.mjplant import Planted, PlantSettings, run_plant
from sim2real.significance import BLOCKS, FOLDS, RIDGE, _fold_operators, noise_floor

PANDA = robot_path("panda")
X0 = (0.5, 0.0, 0.02, 0.05, 1e-5, 1e-5, 1e-5)   # (m, c, I) a payload fit starts from


@pytest.fixture(scope="module")
def payload_log(tmp_path_factory):
    """Context and nominal residual of a 4 s Panda log with a 1 kg payload."""
    path = tmp_path_factory.mktemp("fast") / "payload.csv"
    run_plant(PANDA, [Planted("payload_mass", params={"mass": 1.0, "com": [0.0, 0.01, 0.1]})],
              PlantSettings(duration=4.0), seed=5, out=path)
    robot = load_robot_model(PANDA)
    trajectory = read_log(path, list(robot.joint_names), robot.effort_limits)
    _, engine, ctx, r0 = prepare(PANDA, trajectory, "mujoco", Settings())
    yield ctx, r0
    engine.close()


def _direct_payload(phi, kin, idx, x):
    """The payload's torque sample by sample, as the effect's docstring writes it."""
    m, com, inertia = x[0], np.asarray(x[1:4]), np.asarray(x[4:7])
    return (m * (phi[:, :, 0] + bodies.payload_rotational(kin, com, idx)
                 + np.einsum("nja,a->nj", phi[:, :, 1:], com))
            + np.einsum("nja,a->nj", kin[4], inertia))


def test_the_payload_basis_reproduces_the_per_sample_payload_torque(payload_log):
    ctx, _ = payload_log
    phi, kin = bodies.payload_phi(ctx)
    basis = bodies.payload_basis(phi, kin, ctx.idx)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = np.concatenate([rng.uniform(0.1, 5.0, 1), rng.uniform(-0.4, 0.4, 3),
                            rng.uniform(0.0, 0.2, 3)])
        direct = _direct_payload(phi, kin, ctx.idx, x)
        np.testing.assert_allclose(basis @ bodies.payload_monomials(x), direct,
                                   rtol=0, atol=1e-12 * np.abs(direct).max())


def test_the_factored_payload_fit_matches_the_fit_on_every_sample(payload_log):
    ctx, r0 = payload_log
    cand = next(c for c in bodies.candidates(ctx) if c.effect == "payload_mass")
    fast = cand.fit(r0, ctx, X0)
    phi, kin = bodies.payload_phi(ctx)
    sw = np.sqrt(ctx.weights)[None, :]
    m = ctx.train
    full = least_squares(
        lambda x: ((r0 - _direct_payload(phi, kin, ctx.idx, x))[m] * sw).ravel(), X0,
        bounds=([0.0] + [-bodies.MAX_COM] * 3 + [0.0] * 3,
                [bodies.MAX_MASS] + [bodies.MAX_COM] * 3 + [bodies.MAX_PAYLOAD_INERTIA] * 3),
        x_scale=[1.0, 0.05, 0.05, 0.05, 1e-3, 1e-3, 1e-3], max_nfev=80)
    assert fast.params["mass"] == pytest.approx(full.x[0], rel=1e-6)
    np.testing.assert_allclose(fast.params["com"], full.x[1:4], rtol=0, atol=1e-7)
    np.testing.assert_allclose(fast.params["inertia"], full.x[4:7], rtol=0, atol=1e-8)
    assert 0.8 < fast.params["mass"] < 1.2   # and it finds the planted kilogram


def test_the_noise_floor_from_block_sums_equals_the_fold_by_fold_fit(payload_log):
    ctx, r0 = payload_log
    operators, _ = _fold_operators(ctx)
    block = np.minimum((np.arange(ctx.n) * BLOCKS) // ctx.n, BLOCKS - 1)
    direct = []
    for j, (a, _) in enumerate(operators):
        sq = 0.0
        for f in range(FOLDS):
            keep = block % FOLDS != f
            gram = a[keep].T @ a[keep]
            gram[np.diag_indices_from(gram)] += RIDGE * np.trace(gram) / len(gram)
            coef = np.linalg.solve(gram, a[keep].T @ r0[keep, j])
            sq += float(((r0[~keep, j] - a[~keep] @ coef) ** 2).sum())
        direct.append(min(np.sqrt(sq / ctx.n), np.sqrt(np.mean(r0[:, j] ** 2))))
    np.testing.assert_allclose(noise_floor(r0, ctx), direct, rtol=1e-9)


def test_a_warm_search_walks_to_a_minimum_far_from_its_start():
    # the minimum at 50 lies 5 neighbourhoods (of 15% of the log range each) from the start
    x = bounded_search(lambda v: (np.log(v) - np.log(50.0)) ** 2, 1e-3, 1e3, warm=0.01,
                       walk=True)
    assert abs(x / 50.0 - 1.0) < 0.01


def test_a_dry_friction_refitted_from_another_residuals_warm_start_fits_as_from_scratch(
        payload_log):
    """A dry friction's level is its nonlinear parameter. Fitted first where the base joint
    carries ten times the friction (3 N·m; another effect's torque had been taken for it),
    then refitted from that warm start on the friction alone (0.3 N·m), it must leave what a
    fit from scratch leaves (within 1%), at the same level (within 2%). Held at its first
    level (as before), it left 3800 times as much."""
    ctx, _ = payload_log
    ctx.weights = np.ones(ctx.data.dq.shape[1])
    cand = next(c for c in build_candidates(ctx) if c.label == "joint_friction@panda_joint1")
    friction = np.zeros((ctx.n, len(ctx.idx)))
    friction[:, 0] = 0.3 * np.tanh(ctx.data.dq[:, 0] / 0.01)
    first = cand.fit(10.0 * friction, ctx)
    assert first.params["form"] == "dry"
    cold, warm = cand.fit(friction, ctx), cand.fit(friction, ctx, first.state)

    def left(fit):
        return weighted_sse(friction - fit.pred, ctx.weights, ctx.train)
    assert cold.params["form"] == warm.params["form"] == "dry"
    assert left(cold) < 0.05 * weighted_sse(friction, ctx.weights, ctx.train)
    assert left(warm) <= 1.01 * left(cold)
    assert abs(warm.params["coulomb"] / cold.params["coulomb"] - 1.0) < 0.02


def _box_qp_general(gram, c, lo, hi):
    """The general path of _box_qp (three parameters and more), reached for one or two by
    padding with decoupled parameters pinned at zero."""
    p, pad = len(c), 3 - len(c)
    g = np.eye(3)
    g[:p, :p] = gram
    zeros = np.zeros(pad)
    theta = _box_qp(g, np.append(c, zeros), np.append(lo, zeros), np.append(hi, zeros))
    return theta[:p]


def test_the_scalar_box_qp_agrees_with_the_general_one():
    rng = np.random.default_rng(3)
    for _ in range(500):
        p = int(rng.integers(1, 3))
        a = rng.normal(size=(6, p))
        gram, c = a.T @ a, rng.normal(size=p)
        lo = np.where(rng.random(p) < 0.6, 0.0, -np.inf)
        hi = np.where(rng.random(p) < 0.3, rng.uniform(0.1, 2.0, p), np.inf)
        fast, general = _box_qp(gram, c, lo, hi), _box_qp_general(gram, c, lo, hi)
        np.testing.assert_allclose(fast, general, rtol=1e-9, atol=1e-12)
        assert np.all(fast >= lo - 1e-12) and np.all(fast <= hi + 1e-12)


def test_the_benchmark_prints_a_line_per_case_off_a_terminal(capsys, monkeypatch):
    # every tick prints (the plain rate limit, one line per 5 s, would hide a short case)
    monkeypatch.setattr(importlib.import_module("physics_bridge.progress"), "PLAIN_INTERVAL", 0.0)
    assert main(["s2r-benchmark", "--plant", "proxy", "--cases", "2", "--duration", "3",
                 "--robots", "panda"]) == 0
    lines = [s for s in capsys.readouterr().err.splitlines() if s.startswith("proxy cases")]
    assert lines == ["proxy cases: 1/2", "proxy cases: 2/2"]


def test_a_long_log_averaged_down_early_gives_the_findings_of_the_full_rate(tmp_path,
                                                                              monkeypatch):
    """A log whose analysis grid is coarse keeps its log-rate signals at 10x that grid. Here
    a 12 s log with a 50 Hz grid (as a 4-minute log would have) is diagnosed at 500 Hz and at
    its own 1 kHz: the same effects, parameters within 5%, the same share of the gap left."""
    path = tmp_path / "friction.csv"
    run_plant(PANDA, [Planted("joint_friction", "panda_joint4",
                              params={"phi1": 2.0, "phi2": 40.0, "phi3": 0.01, "viscous": 0.5}),
                      Planted("payload_mass", params={"mass": 1.5, "com": [0.0, 0.0, 0.08]})],
              PlantSettings(duration=12.0), seed=7, out=path)
    settings = Settings(max_samples=600)
    robot = load_robot_model(PANDA)
    trajectory = read_log(path, list(robot.joint_names), robot.effort_limits)
    assert diagnose_module.log_rate(trajectory, settings) == 500.0
    early = diagnose_log(PANDA, trajectory, settings=settings)
    monkeypatch.setattr(diagnose_module, "LOG_RATE_PER_ANALYSIS", 1e6)   # the log's own rate
    assert diagnose_module.log_rate(trajectory, settings) is None
    full = diagnose_log(PANDA, trajectory, settings=settings)

    def named(d):
        return {(f["effect"], f["joint"]): f["params"] for f in d.findings}
    assert set(named(early)) == set(named(full))
    assert ("joint_friction", "panda_joint4") in named(full)
    assert ("payload_mass", None) in named(full)
    for key, params in named(full).items():
        assert named(early)[key]["coulomb" if key[0] == "joint_friction" else "mass"] == \
            pytest.approx(params["coulomb" if key[0] == "joint_friction" else "mass"], rel=0.05)
    # what is left is near the floor, whose noise the averaging changes a little: compared as
    # the share of the gap left
    assert early.unexplained == pytest.approx(full.unexplained, abs=0.02), \
        (early.gap, full.gap)

"""The per-call quick paths of the engine and the env compute exactly what the general path
and the reference arithmetic compute, and still refuse everything the general path refuses.

The quick paths (engine.py `_joint_vector`, `_gain`, `_check_state`; the MuJoCo adapter's held
views and its remembered biasprm; BridgeEnv's action check) only skip work for inputs whose
result is known; these tests drive both paths with the same random inputs and compare the
results bitwise."""

from __future__ import annotations

import numpy as np
import pytest

import envs
import physics_bridge as pb
from physics_bridge import InvalidArgument, SimulationDiverged
from physics_bridge.engine import DIVERGENCE_SPEED, LIMIT_BREACH

STEPS = 160


def _drive(eng, rng, as_lists: bool):
    """A random sequence of control calls; as_lists passes every argument as a plain list,
    which takes the general path of every check (and never the remembered gains)."""
    n = eng.n_joints
    home = eng.model.home
    gains = np.full(n, 300.0)  # changed in place below: the cache must see it
    states = []

    def arg(x):
        return x.tolist() if as_lists and isinstance(x, np.ndarray) else x
    for k in range(STEPS):
        q_des = np.clip(home + rng.uniform(-0.3, 0.3, n), eng.model.lower, eng.model.upper)
        dq_des = None if k % 3 == 0 else rng.uniform(-0.5, 0.5, n)
        if k % 40 == 20:
            gains[rng.integers(n)] = rng.uniform(50.0, 500.0)  # same array, new values
        kp = 400.0 if k % 4 < 2 else gains
        kd = 40.0 if k % 5 else gains / 10.0
        eng.apply_pd_control(arg(q_des), arg(dq_des), kp=arg(kp), kd=arg(kd),
                             gravity_compensation=bool(k % 7))
        if k % 53 == 52:
            eng.apply_torque(arg(rng.uniform(-3.0, 3.0, n)))
        if k == 90:
            eng.set_link_mass(eng.link_names[3], 1.7)
        if k == 120:
            eng.reset(arg(home), None)
        state = eng.step(1 + k % 3)
        states.append((state, eng.sync_state()))
    return states


def test_quick_path_gives_the_general_paths_trajectory_bitwise(backend, panda):
    runs = []
    for as_lists in (False, True):
        with pb.make_engine(backend, panda.path, dt=0.001, home=panda.home, ground=False) as eng:
            runs.append(_drive(eng, np.random.default_rng(7), as_lists))
    moved = 0.0
    for (fast, fast_sync), (general, general_sync) in zip(*runs):
        for a, b in ((fast, general), (fast_sync, general_sync), (fast, fast_sync)):
            assert a.time == b.time
            for x, y in zip(a[1:], b[1:]):
                assert np.array_equal(x, y)
        moved = max(moved, float(np.abs(fast.dq).max()))
    assert moved > 0.1  # the arm moved: the comparison saw real motion


def test_mujoco_actuators_hold_the_pd_laws_reference_arithmetic(panda):
    if "mujoco" not in pb.available_backends():
        pytest.skip("MuJoCo is not installed")
    with pb.make_engine("mujoco", panda.path, dt=0.001, home=panda.home, ground=False) as eng:
        m, d, act = eng.m, eng.d, eng._act
        robot_bodies = eng._robot_bodies
        rng = np.random.default_rng(3)
        kp = np.full(eng.n_joints, 250.0)
        for k in range(60):
            q_des = panda.home + rng.uniform(-0.2, 0.2, eng.n_joints)
            dq_des = rng.uniform(-1.0, 1.0, eng.n_joints) if k % 2 else None
            if k % 10 == 5:
                kp *= 1.5  # in place: the remembered gains must not be used
            if k % 17 == 16:
                eng.apply_torque(np.ones(eng.n_joints))
                assert np.array_equal(m.actuator_biasprm[act, 1:3], np.zeros((eng.n_joints, 2)))
            if k == 30:
                eng.set_link_mass(eng.link_names[2], 2.5)
            kd = 30.0
            eng.apply_pd_control(q_des, dq_des, kp=kp, kd=kd, gravity_compensation=k % 3 > 0)
            kd_ref = np.full(eng.n_joints, kd)
            if dq_des is None:  # a position servo: gain kp, ctrl q_des
                assert np.array_equal(m.actuator_gainprm[act, 0], kp)
                assert np.array_equal(d.ctrl[act], q_des)
            else:  # a torque motor with the PD command as its ctrl
                assert np.all(m.actuator_gainprm[act, 0] == 1.0)
                assert np.array_equal(d.ctrl[act], kp * q_des + kd_ref * dq_des)
            assert np.array_equal(m.actuator_biasprm[act, 1], -kp)
            assert np.array_equal(m.actuator_biasprm[act, 2], -kd_ref)
            assert np.all(m.body_gravcomp[robot_bodies] == (1.0 if k % 3 > 0 else 0.0))
            eng.step(2)


def test_mujoco_servo_form_gives_the_torque_forms_forces_bitwise(panda):
    """Without dq_des the adapter runs its motors as position servos (gain kp, ctrl q_des);
    their forces must be the torque form's (gain 1, ctrl kp*q_des + kd*0) bit for bit, sign
    of zero included: on states and targets with exact zeros, -0.0 and zero gains."""
    if "mujoco" not in pb.available_backends():
        pytest.skip("MuJoCo is not installed")
    import mujoco
    with pb.make_engine("mujoco", panda.path, dt=0.001, home=panda.home, ground=False) as eng:
        m, d, n = eng.m, eng.d, eng.n_joints
        rng = np.random.default_rng(11)
        inside = np.clip(np.zeros(n), eng.model.lower, eng.model.upper)
        compared = 0
        for k in range(200):
            q = inside if k % 4 == 0 else np.clip(panda.home + rng.uniform(-0.3, 0.3, n),
                                                  eng.model.lower, eng.model.upper)
            dq = np.zeros(n) if k % 3 == 0 else rng.uniform(-1.0, 1.0, n)
            eng.reset(q, dq)
            q_des = np.where(rng.uniform(size=n) < 0.5, -0.0, 0.0) if k % 2 else \
                panda.home + rng.uniform(-0.2, 0.2, n)
            kp = np.where(rng.uniform(size=n) < 0.3, 0.0, rng.uniform(10.0, 500.0, n))
            kd = 0.0 if k % 5 == 0 else float(rng.uniform(1.0, 50.0))
            forces = []
            for dq_des in (None, np.zeros(n)):  # a fresh zeros array takes the torque form
                eng.apply_pd_control(q_des, dq_des, kp=kp, kd=kd)
                mujoco.mj_forward(m, d)
                forces.append(d.qfrc_actuator[eng._dadr].copy())
            servo, torque = forces
            assert np.array_equal(servo, torque)
            assert np.array_equal(np.signbit(servo), np.signbit(torque))
            compared += int(np.count_nonzero(servo == 0.0))
        assert compared > 100  # exact zeros were among the forces compared


def _reference_failure(eng, q, dq):
    """The joint the state check must name, from the interface's definition, or None."""
    n = eng.n_joints
    for i in range(n):
        if not np.isfinite(q[i]) or not abs(dq[i]) < DIVERGENCE_SPEED:
            return eng.joint_names[i]
    for i in range(n):
        if q[i] < eng.model.lower[i] - LIMIT_BREACH or q[i] > eng.model.upper[i] + LIMIT_BREACH:
            return eng.joint_names[i]
    return None


# dq = 1e200 overflows dq.dq in the quick test (numpy warns; the full test then decides); no
# engine gets there: MuJoCo resets a state above 1e10, PyBullet clamps speeds at 100 rad/s
@pytest.mark.filterwarnings("ignore:overflow encountered in dot:RuntimeWarning")
def test_state_check_agrees_with_its_definition_on_random_and_edge_states(backend, panda):
    with pb.make_engine(backend, panda.path, dt=0.001, home=panda.home, ground=False) as eng:
        n = eng.n_joints
        lo, hi = eng.model.lower - LIMIT_BREACH, eng.model.upper + LIMIT_BREACH
        rng = np.random.default_rng(11)
        edges_q = [lambda i: lo[i], lambda i: hi[i], lambda i: np.nextafter(lo[i], -np.inf),
                   lambda i: np.nextafter(hi[i], np.inf), lambda i: np.nan, lambda i: np.inf,
                   lambda i: -np.inf, lambda i: 1e308, lambda i: -1e200]
        edges_dq = [DIVERGENCE_SPEED, -DIVERGENCE_SPEED, np.nextafter(DIVERGENCE_SPEED, 0.0),
                    -np.nextafter(DIVERGENCE_SPEED, 0.0), np.nan, np.inf, 1e200, 1e-320]
        cases = failures = 0
        for trial in range(600):
            q = rng.uniform(lo, hi)
            dq = rng.uniform(-60.0, 60.0, n)
            for _ in range(rng.integers(0, 3)):
                i = int(rng.integers(n))
                if rng.random() < 0.5:
                    q[i] = edges_q[rng.integers(len(edges_q))](i)
                else:
                    dq[i] = edges_dq[rng.integers(len(edges_dq))]
            expected = _reference_failure(eng, q, dq)
            try:
                eng._check_state(0.5, q, dq)
                got = None
            except SimulationDiverged as exc:
                got = exc.joint
            assert got == expected, (q, dq)
            cases += 1
            failures += expected is not None
        assert cases == 600 and 100 < failures < 550  # both outcomes well covered


def test_quick_paths_still_refuse_what_the_general_path_refuses(backend, panda):
    with pb.make_engine(backend, panda.path, dt=0.001, home=panda.home, ground=False) as eng:
        n = eng.n_joints
        q = np.array(panda.home, dtype=float)
        kp = np.full(n, 100.0)
        eng.apply_pd_control(q, kp=kp, kd=10.0)  # remembered from here on
        for bad in (np.nan, np.inf, -np.inf):
            q_bad = q.copy()
            q_bad[4] = bad
            with pytest.raises(InvalidArgument, match="q_des contains NaN or inf"):
                eng.apply_pd_control(q_bad, kp=kp, kd=10.0)
            with pytest.raises(InvalidArgument, match="dq_des contains NaN or inf"):
                eng.apply_pd_control(q, q_bad - q, kp=kp, kd=10.0)
        kp[2] = -1.0  # the remembered array changed in place to an invalid gain
        with pytest.raises(InvalidArgument, match="kp must be a scalar or one value per joint"):
            eng.apply_pd_control(q, kp=kp, kd=10.0)
        with pytest.raises(InvalidArgument, match="kd must be"):
            eng.apply_pd_control(q, kp=100.0, kd=float("nan"))
        with pytest.raises(InvalidArgument, match="kp must be"):
            eng.apply_pd_control(q, kp=np.full(1, 100.0), kd=10.0)  # one value, 9 joints
        with pytest.raises(InvalidArgument, match="one entry per joint"):
            eng.apply_pd_control(q[:-1], kp=100.0, kd=10.0)
        # huge but finite targets are numbers, accepted as the general path accepts them
        assert np.array_equal(eng._joint_vector(np.full(n, 1e308), "q_des"), np.full(n, 1e308))
        # -0.0 is remembered apart from 0.0 (they compare equal), so the actuator gets the
        # sign the caller gave, as the general path does
        eng.apply_pd_control(q, kp=100.0, kd=0.0)
        assert np.signbit(eng._gain(-0.0, "kd")).all()
        assert not np.signbit(eng._gain(0.0, "kd")).any()
        # a gain remembered as a number is not confused with an array of the same bytes
        eng.apply_pd_control(q, kp=np.full(n, 200.0), kd=10.0)
        eng.apply_pd_control(q, kp=200.0, kd=10.0)
        eng.step(1)


def test_env_action_check_clips_huge_finite_actions_and_refuses_nan(backend):
    env = envs.make("Reach", backend=backend).unwrapped
    env.reset(seed=0)
    huge = np.full(env.action_space.shape, 1e308)
    env.step(huge)  # finite: clipped to 1 like any other out-of-range action
    assert np.array_equal(env._last_action, np.ones(env.action_space.shape))
    bad = np.zeros(env.action_space.shape)
    bad[2] = np.nan
    with pytest.raises(InvalidArgument, match="action contains NaN or inf"):
        env.step(bad)
    env.close()

"""Cost of the physics_bridge interface over a hand-written loop on the raw engine.

For each backend, the Panda from pybullet_data tracks a PD target at dt = 1 ms:
  interface  eng.apply_pd_control(...) once, then eng.step(N)
  per-step   eng.apply_pd_control(...) + eng.step() every physics step (a changing target)
  raw        a Python loop on the engine's own API with the same PD law, clip and dt
and, on MuJoCo, a 1 kHz control loop as a controller runs it, against raw `mj_step` plus a
copy of qpos and qvel (what a hand-written loop reads back):
  loop       apply_pd_control(q, kp=400, kd=40, gravity_compensation=True) + step(1) + sync_state()
  step+sync  step(1) + sync_state() alone
All run in the same process, interleaved, best of several repeats, timed in CPU seconds of
this process (on a shared machine the wall clock also counts the time other jobs held the
core); the ratio is what counts, since absolute times move with the machine's load.

    python bench/engine_overhead.py [--steps 5000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import physics_bridge as pb
from physics_bridge.robots import bundled_robot

KP, KD = 400.0, 40.0


def raw_mujoco_loop(eng, q_des, steps: int) -> None:
    import mujoco

    m, d = eng.m, eng.d  # the same compiled model and data the interface uses
    qadr, dadr, act = eng._qadr, eng._dadr, eng._act
    m.actuator_biasprm[act, 1:3] = 0.0  # plain torque actuators, as a raw user would have
    lim = eng.effort_limit
    for _ in range(steps):
        tau = KP * (q_des - d.qpos[qadr]) - KD * d.qvel[dadr]
        d.ctrl[act] = np.clip(tau, -lim, lim)
        mujoco.mj_step(m, d)


def raw_pybullet_loop(client, body, joints, q_des, lim, steps: int) -> None:
    import pybullet as p

    for _ in range(steps):
        states = p.getJointStates(body, joints, physicsClientId=client)
        q = np.array([s[0] for s in states])
        dq = np.array([s[1] for s in states])
        tau = np.clip(KP * (q_des - q) - KD * dq, -lim, lim)
        p.setJointMotorControlArray(body, joints, p.TORQUE_CONTROL, forces=tau,
                                    physicsClientId=client)
        p.stepSimulation(physicsClientId=client)


def raw_pybullet_setup(robot, dt):
    import pybullet as p

    client = p.connect(p.DIRECT)
    p.setPhysicsEngineParameter(fixedTimeStep=dt, physicsClientId=client)
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    body = p.loadURDF(str(robot.path), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                      physicsClientId=client)
    joints = [i for i in range(p.getNumJoints(body, physicsClientId=client))
              if p.getJointInfo(body, i, physicsClientId=client)[2] != p.JOINT_FIXED]
    p.setJointMotorControlArray(body, joints, p.VELOCITY_CONTROL, forces=[0.0] * len(joints),
                                physicsClientId=client)
    for j, q in zip(joints, robot.home):
        p.resetJointState(body, j, q, physicsClientId=client)
    # the same physics as the adapter: the Panda's mimic finger as a gear constraint
    gear = p.createConstraint(body, joints[-2], body, joints[-1], p.JOINT_GEAR, [0, 0, 1],
                              [0, 0, 0], [0, 0, 0], physicsClientId=client)
    p.changeConstraint(gear, gearRatio=-1.0, maxForce=1e4, erp=0.2, physicsClientId=client)
    return client, body, joints


def control_loop_rows(robot, dt: float, n: int, repeats: int) -> None:
    """The 1 kHz loop against raw mj_step + state copy, on MuJoCo, in the same run."""
    import mujoco

    eng = pb.make_engine("mujoco", robot.path, dt=dt, home=robot.home, ground=False)
    q_des = np.array(robot.home) + 0.05
    m, d = eng.m, eng.d

    def raw():
        eng.reset()
        for _ in range(n):
            mujoco.mj_step(m, d)
            d.qpos.copy()
            d.qvel.copy()

    def loop():
        eng.reset()
        for _ in range(n):
            eng.apply_pd_control(q_des, kp=KP, kd=KD, gravity_compensation=True)
            eng.step(1)
            eng.sync_state()

    def step_sync():
        eng.reset()
        eng.apply_pd_control(q_des, kp=KP, kd=KD, gravity_compensation=True)
        for _ in range(n):
            eng.step(1)
            eng.sync_state()

    # interleaved rounds, best of each: the ratio is what the target (<= 2x) is about
    t_raw, t_loop, t_ss = best_of_interleaved((raw, loop, step_sync), repeats)
    us = 1e6 / n
    print(f"\nMuJoCo 1 kHz control loop, {n} steps, best of {repeats}")
    print(f"{'':<34}{'µs/step':>9}{'ratio':>8}")
    print(f"{'raw mj_step + qpos/qvel copy':<34}{t_raw * us:>9.2f}{1.0:>8.2f}")
    print(f"{'pd + step(1) + sync_state()':<34}{t_loop * us:>9.2f}{t_loop / t_raw:>8.2f}")
    print(f"{'step(1) + sync_state()':<34}{t_ss * us:>9.2f}{t_ss / t_raw:>8.2f}")
    eng.close()


def best_of_interleaved(fns, repeats: int) -> list[float]:
    """The best time of each fn over `repeats` rounds that run them one after the other, so
    that a burst of load from other users falls on all of them alike."""
    best = [float("inf")] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            start = time.process_time()
            fn()
            best[i] = min(best[i], time.process_time() - start)
    return best


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    robot = bundled_robot("panda")
    dt, n = 0.001, args.steps
    q_des = np.array(robot.home) + 0.05
    print(f"Panda, dt = {dt * 1e3:g} ms, {n} steps, best of {args.repeats}")
    print(f"{'backend':<10}{'raw µs/step':>13}{'interface':>11}{'ratio':>8}"
          f"{'per-step':>10}{'ratio':>8}")
    for backend in pb.available_backends():
        eng = pb.make_engine(backend, robot.path, dt=dt, home=robot.home, ground=False)

        def interface():
            eng.reset()
            eng.apply_pd_control(q_des, kp=KP, kd=KD)
            eng.step(n)

        def per_step():
            eng.reset()
            for _ in range(n):
                eng.apply_pd_control(q_des, kp=KP, kd=KD)
                eng.step()

        if backend == "mujoco":
            def raw():
                eng.reset()
                raw_mujoco_loop(eng, q_des, n)
        else:
            client, body, joints = raw_pybullet_setup(robot, dt)

            def raw():
                raw_pybullet_loop(client, body, joints, q_des, eng.effort_limit, n)

        t_raw, t_if, t_ps = best_of_interleaved((raw, interface, per_step), args.repeats)
        us = 1e6 / n
        print(f"{backend:<10}{t_raw * us:>13.2f}{t_if * us:>11.2f}{t_if / t_raw:>8.2f}"
              f"{t_ps * us:>10.2f}{t_ps / t_raw:>8.2f}")
        eng.close()
    if "mujoco" in pb.available_backends():
        control_loop_rows(robot, dt, n, args.repeats)


if __name__ == "__main__":
    main()

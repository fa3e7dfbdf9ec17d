#!/usr/bin/env python3
"""Minimal demo: load the panda into MuJoCo through the model module and hold it.

Gravity compensation plus critically damped joint PD from a small offset; prints a
short table.
"""

import argparse
import sys
import time

import mujoco
import numpy as np

from robot_control_py.model import build_mujoco, Dynamics, load_robot, robot_names


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--robot', default='panda', choices=robot_names())
    parser.add_argument('--duration', type=float, default=2.0, help='sim time, s')
    args = parser.parse_args(argv)
    robot = load_robot(args.robot)
    model = build_mujoco(robot)
    data = mujoco.MjData(model)
    dyn = Dynamics(robot)
    q_goal = robot.home
    data.qpos[:] = q_goal + 0.1
    # Independent-joint gains for critical damping at 10 rad/s on each joint's own
    # inertia (seed 001: kp = w^2 J, kd = 2 w J); a fixed kd would be unstable at 1 kHz
    # on the light wrist joints.
    inertia = np.diag(dyn.mass(q_goal))
    w = 10.0
    kp, kd = w ** 2 * inertia, 2.0 * w * inertia
    steps = int(round(args.duration / model.opt.timestep))
    print(f'{robot.name}: {robot.n} joints, timestep {model.opt.timestep * 1e3:.1f} ms, '
          f'{steps} steps, PD + gravity compensation (w = 10 rad/s) from a 0.1 rad offset')
    print(f'{"t [s]":>6} {"|e| [rad]":>10} {"max |tau| [N m]":>16}')
    wall = time.perf_counter()
    for k in range(steps + 1):
        q, dq = data.qpos.copy(), data.qvel.copy()
        tau = kp * (q_goal - q) - kd * dq + dyn.gravity(q)
        data.ctrl[:] = np.clip(tau, -robot.effort_limit, robot.effort_limit)
        if k % (steps // 5) == 0:
            print(f'{data.time:6.2f} {np.linalg.norm(q_goal - q):10.5f} '
                  f'{np.abs(data.ctrl).max():16.3f}')
        mujoco.mj_step(model, data)
    wall = time.perf_counter() - wall
    print(f'{steps / wall:,.0f} steps/s ({args.duration / wall:.1f}x real time)')
    return 0


if __name__ == '__main__':
    sys.exit(main())

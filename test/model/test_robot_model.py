"""The one robot model: Pinocchio and MuJoCo built from the same URDF agree."""

import os

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from robot_control_py import names
from robot_control_py.model import (build_mujoco, Dynamics, example_robot_data_dir,
                                    load_robot, robot_names)


def _random_states(robot, rng, count=20):
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    for _ in range(count):
        yield rng.uniform(lo, hi), rng.uniform(-2.0, 2.0, robot.n)


@pytest.mark.parametrize('name', robot_names())
def test_mass_matrix_and_bias_agree(name):
    robot = load_robot(name)
    m = build_mujoco(robot, surface='table', surface_offset=-5.0)
    d = mujoco.MjData(m)
    dyn = Dynamics(robot)
    rng = np.random.default_rng(7)
    M_mj = np.zeros((m.nv, m.nv))
    for q, dq in _random_states(robot, rng):
        d.qpos[:], d.qvel[:] = q, dq
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M_mj)
        M, h = dyn.mass(q), dyn.nle(q, dq)
        assert np.abs(M_mj - M).max() <= 1e-9 * np.abs(M).max()
        assert np.abs(d.qfrc_bias - h).max() <= 1e-9 * max(np.abs(h).max(), 1.0)


@pytest.mark.parametrize('name', robot_names())
def test_one_second_of_random_torques_runs_clean(name):
    robot = load_robot(name)
    m = build_mujoco(robot, surface='table', surface_offset=0.0)
    d = mujoco.MjData(m)
    d.qpos[:] = robot.home
    rng = np.random.default_rng(3)
    for _ in range(int(round(1.0 / m.opt.timestep))):
        d.ctrl[:] = rng.uniform(-1.0, 1.0, robot.n) * robot.effort_limit
        mujoco.mj_step(m, d)
    assert all(d.warning[i].number == 0 for i in range(len(d.warning)))
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))


@pytest.mark.parametrize('name', robot_names())
def test_limits_sites_and_sensor_come_from_the_urdf(name):
    robot = load_robot(name)
    m = build_mujoco(robot)
    assert m.nu == robot.n == m.nv
    assert [m.actuator(i).name for i in range(m.nu)] == list(robot.joint_names)
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], robot.effort_limit)
    for i, jname in enumerate(robot.joint_names):
        if np.isfinite(robot.lower[i]):
            np.testing.assert_allclose(m.joint(jname).range, [robot.lower[i], robot.upper[i]])
    d = mujoco.MjData(m)
    d.qpos[:] = robot.home
    mujoco.mj_forward(m, d)
    dyn = Dynamics(robot)
    pose = dyn.ee_pose(robot.home)
    np.testing.assert_allclose(d.site(names.EE_SITE).xpos, pose.translation, atol=1e-12)
    np.testing.assert_allclose(d.site(names.EE_SITE).xmat.reshape(3, 3), pose.rotation,
                               atol=1e-12)
    pin.framesForwardKinematics(robot.model, dyn.data, robot.home)
    np.testing.assert_allclose(d.site(names.FT_SITE).xpos,
                               dyn.data.oMf[robot.flange_frame_id].translation, atol=1e-12)
    assert m.sensor(names.FT_FORCE).dim[0] == 3 and m.sensor(names.FT_TORQUE).dim[0] == 3


def test_panda_tool_is_hand_and_fingers():
    robot = load_robot('panda')
    # URDF: hand 0.73 kg, two fingers 0.015 kg each.
    assert robot.tool_inertia().mass == pytest.approx(0.76, abs=1e-12)
    m = build_mujoco(robot)
    total = sum(m.body_mass[1:])
    full = pin.buildModelFromUrdf(os.path.join(example_robot_data_dir(), robot.spec.urdf))
    # Everything but the fixed base link.
    assert total == pytest.approx(sum(i.mass for i in full.inertias[1:]), rel=1e-12)


def test_model_error_scales_inertia_only():
    exact, scaled = load_robot('panda'), load_robot('panda', mass_scale=1.2)
    q = exact.home
    M0, M1 = Dynamics(exact).mass(q), Dynamics(scaled).mass(q)
    np.testing.assert_allclose(M1, 1.2 * M0, rtol=1e-12)
    with pytest.raises(ValueError, match='mass_scale'):
        load_robot('panda', mass_scale=-1.0)
    with pytest.raises(ValueError, match='unknown robot'):
        load_robot('kuka')


def test_table_contact_stops_the_end_effector():
    robot = load_robot('panda')
    dyn = Dynamics(robot)
    z_ee = dyn.ee_pose(robot.home).translation[2]
    m = build_mujoco(robot, surface='table', surface_offset=z_ee - 0.05)
    d = mujoco.MjData(m)
    d.qpos[:] = robot.home
    # Gravity compensation plus a 20 N push down at the EE, for 1 s.
    for _ in range(1000):
        q = d.qpos.copy()
        J = dyn.jacobian(q)
        d.ctrl[:] = dyn.gravity(q) + J.T @ np.array([0, 0, -20.0, 0, 0, 0]) - 2.0 * d.qvel
        mujoco.mj_step(m, d)
    z = d.site(names.EE_SITE).xpos[2]
    # The sphere rests on the table: centre at table height + radius.
    assert z == pytest.approx(z_ee - 0.05 + robot.spec.contact_radius, abs=2e-3)

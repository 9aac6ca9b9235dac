"""Pinocchio and PyBullet load one URDF and must agree on the robot (issue: foundation)."""

import numpy as np
import pybullet
import pytest

from stepmpc.model import SIDES, urdf_text
from stepmpc.sim.body import PybulletBody


@pytest.fixture(scope="module")
def body(robot):
    client = pybullet.connect(pybullet.DIRECT)
    yield PybulletBody(robot, client)
    pybullet.disconnect(client)


def test_urdf_is_byte_identical_across_runs(robot):
    assert urdf_text(robot).encode() == urdf_text(robot).encode()


def test_mass_matches_config_sum_and_pybullet(robot, robot_model, body):
    expected = sum(link.mass for link in robot.links)
    assert robot_model.total_mass == pytest.approx(expected, rel=1e-12)
    assert body.total_mass() == pytest.approx(robot_model.total_mass, rel=1e-6)


def test_joint_order_and_limits(robot, robot_model, body):
    pin_limits = robot_model.joint_limits()
    pb_limits = body.joint_limits()
    assert [j["name"] for j in pin_limits] == [j["name"] for j in pb_limits] == list(robot.actuated_joint_names)
    assert len(pin_limits) == 18
    for a, b in zip(pin_limits, pb_limits):
        assert (a["lower"], a["upper"]) == pytest.approx((b["lower"], b["upper"]), abs=1e-12)
        assert a["effort"] == pytest.approx(b["effort"])
        assert a["velocity"] == pytest.approx(b["velocity"])
    lower = robot_model.model.lowerPositionLimit[7:]
    assert lower == pytest.approx([j["lower"] for j in pin_limits])


def test_rotor_inertia_is_armature(robot, robot_model):
    assert robot_model.model.armature[6:] == pytest.approx([j.rotor_inertia for j in robot.actuated_joints])
    assert not robot_model.model.armature[:6].any()


def test_nominal_stance_com_and_contact(robot_model, body):
    q = robot_model.nominal_configuration
    body.set_state(q[:3], q[3:7], q[7:])
    assert body.com() == pytest.approx(robot_model.com(q), abs=1e-6)
    assert 0.0 < robot_model.com(q)[2] < q[2]  # the CoM stands on the legs, below the torso frame
    points = robot_model.contact_points_in_world(q)
    assert min(p[2] for p in points.values()) == pytest.approx(0.0, abs=1e-12)
    assert body.composite_inertia() == pytest.approx(robot_model.composite_inertia(q), abs=1e-6)


def _random_configuration(robot_model, rng):
    lower = robot_model.model.lowerPositionLimit[7:]
    upper = robot_model.model.upperPositionLimit[7:]
    joints = rng.uniform(lower, upper)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    return robot_model.configuration(joints, rng.uniform(-1, 1, 3), quat)


def test_foot_kinematics_in_random_configurations(robot_model, body):
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = _random_configuration(robot_model, rng)
        body.set_state(q[:3], q[3:7], q[7:])
        pin_points = robot_model.contact_points_in_world(q)
        pb_points = body.contact_points_in_world()
        for key in pin_points:
            assert np.max(np.abs(pin_points[key] - pb_points[key])) < 1e-6, key
        for side in SIDES:
            pin_foot = robot_model.data.oMf[robot_model.model.getFrameId(f"{side}_foot")]
            pos, rot = body.link_frame(f"{side}_foot")
            assert np.max(np.abs(pin_foot.translation - pos)) < 1e-6
            assert np.max(np.abs(pin_foot.rotation - rot)) < 1e-6


def test_line_foot_contact_points_lie_on_foot_x_axis(robot, robot_model):
    q = robot_model.nominal_configuration
    for side in SIDES:
        sole = robot_model.foot_placement(q, side)
        points = robot_model.contact_points_in_world(q)
        for name, length in (("toe", robot.foot.toe_length), ("heel", -robot.foot.heel_length)):
            local = sole.actInv(points[f"{side}_{name}"])
            assert local == pytest.approx([length, 0.0, 0.0], abs=1e-12)


def test_model_command_reports_agreement(capsys):
    from stepmpc.app.cli import main

    assert main(["model"]) == 0
    out = capsys.readouterr().out
    assert "engines agree" in out and "left_ankle_pitch" in out


def test_the_stride_bounds_are_within_the_legs_reach(config, robot_model):
    """The lateral stride bounds (the capture-point policy's and the LMPC's eq. (10)) ask for no
    step wider than a straight leg reaches at the nominal base height, from this robot's model."""
    reach = robot_model.lateral_reach
    assert 0.3 < reach < 1.0  # a leg's length, sideways
    assert config.gait.stride_limit.lateral_max <= reach
    assert config.lmpc.delta_c_max[1] <= reach


def test_the_fore_aft_stride_bounds_are_within_the_legs_reach(config, robot_model):
    """The stride bounds from the stance sole (eq. (10)'s delta_c_max^x, the capture-point
    policy's stride_limit.forward) ask for no step longer than two straight legs span at the
    nominal base height, from this robot's model."""
    forward, backward = robot_model.sagittal_reach()
    assert 0.2 < forward < 0.6 and 0.2 < backward < 0.6  # a leg's length, swung
    assert robot_model.stride_reach == pytest.approx(forward + backward)
    assert config.gait.stride_limit.forward <= robot_model.stride_reach
    assert config.lmpc.delta_c_max[0] <= robot_model.stride_reach


def test_a_climbing_com_shortens_the_legs_reach(robot_model):
    """The vault (README, push recovery): with the base 9 cm above its nominal height a straight
    leg reaches little more than half as far ahead of the CoM; 10 cm below, further."""
    forward, backward = robot_model.sagittal_reach()
    up, down = robot_model.sagittal_reach(0.09), robot_model.sagittal_reach(-0.10)
    assert up[0] < 0.6 * forward and up[1] < 0.6 * backward
    assert down[0] > forward and down[1] > backward

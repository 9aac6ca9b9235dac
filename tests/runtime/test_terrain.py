"""The terrain plane from a foot's pose (Ding et al. 2022, eq. (9), sec. IV-C), and what the
controller does with it: swing landings on the plane, capture-point steps at its height."""

import numpy as np
import pytest

from stepmpc.messages import VelocityCommand
from stepmpc.runtime.controller import Controller
from stepmpc.runtime.gait import GaitPhase
from stepmpc.runtime.swing import landing_rotation, swing_target
from stepmpc.runtime.terrain import FLAT, TerrainEstimator, TerrainPlane, tangent_plane
from stepmpc.runtime.tick import Tick

from test_controller import standing_packet


def rotation(roll=0.0, pitch=0.0, yaw=0.0):
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0])
def test_a_foot_pitched_up_an_8_degree_slope_gives_that_slope(yaw):
    slope = np.radians(8.0)
    plane = tangent_plane(np.array([1.0, 0.5, 0.2]), rotation(pitch=-slope, yaw=yaw))  # toe up: negative pitch
    assert plane.slope_along(yaw) == pytest.approx(slope, abs=1e-12)
    assert plane.height(1.0, 0.5) == pytest.approx(0.2, abs=1e-12)
    ahead = np.array([1.0, 0.5]) + 0.3 * np.array([np.cos(yaw), np.sin(yaw)])
    assert plane.height(*ahead) == pytest.approx(0.2 + 0.3 * np.tan(slope), abs=1e-12)


def test_the_line_foots_free_roll_does_not_tilt_the_plane():
    plane = tangent_plane(np.zeros(3), rotation(roll=0.3, pitch=-0.1))
    assert plane.normal[1] == pytest.approx(0.0, abs=1e-12)
    assert plane.slope_along(0.0) == pytest.approx(0.1, abs=1e-12)


def test_a_vertical_foot_has_no_tangent_plane():
    with pytest.raises(ValueError, match="vertical"):
        tangent_plane(np.zeros(3), rotation(pitch=np.pi / 2))


def test_estimator_measures_each_new_stance_once_after_it_settles():
    estimator = TerrainEstimator(settle_s=0.03)
    sole = {"left": np.array([0.0, 0.1, 0.0]), "right": np.array([0.3, -0.1, 0.042])}
    tilted = {"left": np.eye(3), "right": rotation(pitch=-0.14)}
    both = {"left": True, "right": True}
    assert estimator.update(0.0, both, sole, tilted) == FLAT  # standing feet start on the flat plane
    estimator.update(0.1, {"left": True, "right": False}, sole, tilted)  # right foot swings
    estimator.update(0.30, both, sole, tilted)  # touchdown
    assert estimator.update(0.32, both, sole, tilted) == FLAT  # not settled yet
    plane = estimator.update(0.335, both, sole, tilted)
    assert plane.slope_along(0.0) == pytest.approx(0.14)
    assert len(estimator.history) == 1
    estimator.update(0.5, both, sole, {"left": np.eye(3), "right": np.eye(3)})
    assert len(estimator.history) == 1  # once per stance


def test_a_plane_steeper_than_the_limit_is_not_terrain_and_the_last_one_stays():
    estimator = TerrainEstimator(settle_s=0.0, max_slope=0.5)
    sole = {"left": np.zeros(3), "right": np.array([0.3, -0.1, 0.0])}
    both, left_only = {"left": True, "right": True}, {"left": True, "right": False}
    estimator.update(0.0, left_only, sole, {"left": np.eye(3), "right": np.eye(3)})
    good = estimator.update(0.1, both, sole, {"left": np.eye(3), "right": rotation(pitch=-0.2)})
    assert good.slope_along(0.0) == pytest.approx(0.2)
    estimator.update(0.2, left_only, sole, {"left": np.eye(3), "right": np.eye(3)})
    kept = estimator.update(0.3, both, sole, {"left": np.eye(3), "right": rotation(pitch=-0.7)})  # toe up 40 deg
    assert kept == good and estimator.rejected == 1 and len(estimator.history) == 1
    with pytest.raises(ValueError, match="max_slope"):
        TerrainEstimator(max_slope=2.0)


def uphill(slope: float, through=(0.0, 0.0, 0.0), heading: float = 0.0) -> TerrainPlane:
    """The plane rising by `slope` (rad) along `heading` (rad) through the point `through` (m)."""
    normal = np.array([-np.sin(slope) * np.cos(heading), -np.sin(slope) * np.sin(heading), np.cos(slope)])
    return TerrainPlane(tuple(normal), float(normal @ np.asarray(through)))


@pytest.mark.parametrize("yaw", [0.0, 0.5])
def test_the_swing_foot_lands_with_heel_and_toe_on_a_tilted_plane(config, yaw):
    foot = config.robot.foot
    plane = uphill(np.radians(8.0), heading=0.3)
    landing = np.array([0.3, 0.1, plane.height(0.3, 0.1)])
    target = swing_target(np.zeros(3), landing, yaw, plane, 0.3 - 1e-9, 0.3, 0.07, 0.3)
    np.testing.assert_allclose(target.position, landing, atol=1e-6)
    np.testing.assert_allclose(target.rotation, landing_rotation(yaw, plane))
    along = target.rotation[:, 0]
    for end in (-foot.heel_length, foot.toe_length):  # the line foot lies on the plane
        point = landing + end * along
        assert point[2] == pytest.approx(plane.height(point[0], point[1]), abs=1e-9)
    assert abs(target.rotation[2, 1]) < 1e-12  # the foot's y axis level: no roll
    assert np.arctan2(along[1], along[0]) == pytest.approx(yaw)  # at the planned heading


@pytest.mark.parametrize("landing_z", [0.05, -0.05])
def test_the_swing_apex_clears_the_higher_of_lift_off_and_landing(landing_z):
    lift_off, landing = np.zeros(3), np.array([0.3, 0.0, landing_z])
    heights = [swing_target(lift_off, landing, 0.0, FLAT, t, 0.3, 0.07, 0.3).position[2]
               for t in np.linspace(0.0, 0.3, 301)]
    assert heights[150] == pytest.approx(max(0.0, landing_z) + 0.07, abs=1e-12)  # at mid-swing


def test_the_capture_point_step_is_placed_on_the_estimated_plane(config, robot_model):
    controller = Controller(config, "cp-bounded")
    controller.step(standing_packet(robot_model, 1), VelocityCommand())
    state = controller.state
    plane = uphill(np.radians(8.0), through=state.sole["right"])
    phase = GaitPhase("walk", "right", "left", 0.1, 0.3, {"right": True, "left": False})
    command = VelocityCommand(forward=0.3)
    velocity_heading = np.array([command.forward, command.lateral])
    step, flat = (controller.stepping.plan(Tick(0.002, 0.002, 1.0, state, command, 0.0, terrain), phase,
                                           velocity_heading).target for terrain in (plane, FLAT))
    np.testing.assert_allclose(step[:2], flat[:2])  # the same capture point
    assert step[2] == pytest.approx(plane.height(step[0], step[1]), abs=1e-12)  # at the plane's height
    assert step[2] - flat[2] > 0.005  # ahead of the stance foot: up the slope

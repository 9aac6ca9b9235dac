"""The terrain plane from a foot's pose (Ding et al. 2022, eq. (9), sec. IV-C)."""

import numpy as np
import pytest

from stepmpc.runtime.terrain import FLAT, TerrainEstimator, tangent_plane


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

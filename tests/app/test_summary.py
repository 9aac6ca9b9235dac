"""The session summary's figures on synthetic logs: velocity tracking in the heading frame, the
fall entry, and the recovery after a push (stepmpc.app.summary)."""

import json

import numpy as np
import pytest

from stepmpc.app.summary import fall_of, heading_velocity, recovery, summarize
from stepmpc.config import load_config
from stepmpc.model import RobotModel
from stepmpc.session_log import SessionLog

RATE = 500.0  # Hz


@pytest.fixture(scope="module")
def config():
    return load_config()


def yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) of rotations by `yaw` (rad) about z."""
    return np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], axis=1)


def standing_truth(config, seconds: float) -> dict[str, np.ndarray]:
    """Ground truth of the robot in its nominal stance at the origin, both feet down, for `seconds`."""
    model = RobotModel(config.robot)
    q = model.nominal_configuration
    n = int(round(seconds * RATE))
    return {"seq": np.arange(n), "hw_time": np.arange(n) / RATE, "base_position": np.tile(q[:3], (n, 1)),
            "base_quat_xyzw": np.tile(q[3:7], (n, 1)), "com_position": np.tile(model.com(q), (n, 1)),
            "com_velocity": np.zeros((n, 3)), "joint_position": np.tile(q[7:], (n, 1)), "contact": np.ones((n, 2))}


def log_of(truth, velocity=None, events=(), outcome=None) -> SessionLog:
    n = len(truth["hw_time"])
    velocity = np.zeros((n, 3)) if velocity is None else velocity
    streams = {"truth": truth,
               "velocity": {"forward": velocity[:, 0], "lateral": velocity[:, 1], "yaw_rate": velocity[:, 2]},
               "event": {"time": np.array([t for t, _ in events], float), "text": np.array([x for _, x in events], str)}}
    meta = {"scenario": "synthetic", "seed": 0,
            "outcome": outcome or {"end": "duration", "fallen": False, "fall_time": None, "fall_reason": None}}
    return SessionLog(meta, streams)


def walking(config, seconds: float, velocity_world, yaw) -> dict[str, np.ndarray]:
    truth = standing_truth(config, seconds)
    truth["com_velocity"][:, :2] = velocity_world
    truth["base_quat_xyzw"] = yaw_quat(yaw)
    truth["com_position"][:, :2] = np.cumsum(velocity_world, axis=0) / RATE
    return truth


def test_a_turning_walk_tracks_its_forward_speed_and_yaw_rate(config):
    # A circle at 0.3 m/s and 0.4 rad/s from t = 1 s: 2.3 turns in 12 s, back near where it started.
    time = np.arange(int(13 * RATE)) / RATE
    yaw_rate = np.where(time >= 1.0, 0.4, 0.0)
    yaw = np.cumsum(yaw_rate) / RATE
    speed = np.where(time >= 1.0, 0.3, 0.0)
    truth = walking(config, 13.0, speed[:, None] * np.stack([np.cos(yaw), np.sin(yaw)], axis=1), yaw)
    command = np.stack([speed, np.zeros_like(time), yaw_rate], axis=1)
    summary = summarize(log_of(truth, command), None, "lmpc", 1.0, config)
    tracking = summary["velocity_tracking"]
    assert summary["mean_forward_velocity"] == pytest.approx(0.3, abs=1e-3)
    assert tracking["forward"]["rms_error"] < 1e-3 and abs(tracking["lateral"]["measured"]) < 1e-3
    assert tracking["yaw_rate"]["measured"] == pytest.approx(0.4, abs=1e-3)
    assert tracking["yaw_rate"]["commanded"] == pytest.approx(0.4)
    # From SETTLE_S after the command, less half a stride at the end.
    assert tracking["window_s"] == pytest.approx(13.0 - 3.0 - config.gait.stance_duration, abs=0.01)


def test_walking_sideways_is_lateral_velocity_and_a_lag_is_its_error(config):
    time = np.arange(int(6 * RATE)) / RATE
    commanded = np.where(time >= 1.0, 0.2, 0.0)
    actual = np.where(time >= 1.0, 0.15, 0.0)  # walks at three quarters of the command
    yaw = np.full_like(time, np.pi / 2)  # facing +y: left is -x
    truth = walking(config, 6.0, np.stack([-actual, np.zeros_like(time)], axis=1), yaw)
    command = np.stack([np.zeros_like(time), commanded, np.zeros_like(time)], axis=1)
    tracking = summarize(log_of(truth, command), None, "lmpc", 1.0, config)["velocity_tracking"]
    assert tracking["lateral"]["measured"] == pytest.approx(0.15, abs=1e-6)
    assert tracking["lateral"]["mean_error"] == pytest.approx(-0.05, abs=1e-6)
    assert tracking["lateral"]["rms_error"] == pytest.approx(0.05, abs=1e-6)
    assert abs(tracking["forward"]["measured"]) < 1e-6


def test_the_heading_velocity_averages_out_the_sway_over_a_stride():
    time = np.arange(3000) / RATE
    sway = 0.1 * np.sin(2 * np.pi * time / 0.6)  # lateral sway, one period per 0.6 s stride
    velocity = np.stack([np.full_like(time, 0.5), sway, np.zeros_like(time)], axis=1)
    measured = heading_velocity(time, yaw_quat(np.zeros_like(time)), velocity, 0.6)
    inside = np.isfinite(measured[:, 1])
    assert not inside[:100].any() and inside[200:-200].all()
    assert np.abs(measured[inside, 1]).max() < 2e-3 and np.allclose(measured[inside, 0], 0.5)


def test_a_fall_names_its_kind_and_a_disarm_is_a_fall_at_its_time():
    assert fall_of({"end": "duration", "fallen": False}, {"disarmed_unhealthy": False}) is None
    tilt = fall_of({"end": "fall", "fallen": True, "fall_time": 2.5, "fall_reason": "torso tilt 0.812 rad > 0.8 rad"},
                   None)
    assert tilt == {"time": 2.5, "kind": "tilt", "reason": "torso tilt 0.812 rad > 0.8 rad"}
    height = fall_of({"end": "fall", "fallen": True, "fall_time": 3.0,
                      "fall_reason": "torso height 0.300 m < 0.35 m"}, None)
    assert height["kind"] == "torso_height"
    disarm = fall_of({"end": "interrupted", "fallen": False, "time": 1.4},
                     {"disarmed_unhealthy": True, "disarm_reason": "50 TSC failures in a row", "disarm_time": 1.2})
    assert disarm == {"time": 1.2, "kind": "disarm", "reason": "disarm: 50 TSC failures in a row"}
    # A log from before disarm_time: dated by the last answered packet.
    older = fall_of({"end": "interrupted", "fallen": False}, {"disarmed_unhealthy": True}, np.array([0.0, 0.7]))
    assert older["time"] == 0.7 and older["kind"] == "disarm"
    interrupted = fall_of({"end": "interrupted", "fallen": False, "time": 2.0}, {"disarmed_unhealthy": False})
    assert interrupted["kind"] == "interrupted" and interrupted["time"] == 2.0


def test_the_summary_keeps_survived_and_fall_time_with_the_fall(config):
    truth = standing_truth(config, 1.0)
    outcome = {"end": "interrupted", "fallen": False, "time": 1.0}
    runtime = {"meta": np.array(json.dumps({"disarmed_unhealthy": True, "disarm_reason": "non-finite command",
                                            "disarm_time": 0.5}))}
    summary = summarize(log_of(truth, outcome=outcome), runtime, "lmpc", 1.0, config)
    assert summary["survived"] is False and summary["fall_time"] == 0.5
    assert summary["fall"]["kind"] == "disarm" and "non-finite command" in summary["fall"]["reason"]
    assert "recovery" not in summary  # no push


def test_recovery_counts_the_steps_until_rest_and_the_settle_time(config):
    truth = standing_truth(config, 4.0)
    time = truth["hw_time"]
    truth["com_velocity"][(time >= 1.0) & (time < 2.0), 0] = 0.5  # pushed at 1 s, at rest from 2 s
    truth["contact"][(time >= 1.3) & (time < 1.5), 1] = 0.0  # one step of the right foot
    truth["contact"][(time >= 1.6) & (time < 1.62), 0] = 0.0  # a flicker, no step
    pushes = [(1.0, 0.2)]
    (push,) = recovery(truth, pushes, config.robot)
    assert push["touchdowns"] == 1 and push["steps_to_rest"] == 1
    assert push["settle_time_s"] == pytest.approx(0.8, abs=1.5 / RATE)
    assert push["standing_within_2s"]
    model = RobotModel(config.robot)
    soles = model.contact_points_in_world(model.nominal_configuration)
    width = 0.5 * (soles["left_heel"][1] + soles["left_toe"][1] - soles["right_heel"][1] - soles["right_toe"][1])
    assert push["final_stance_width_m"] == pytest.approx(width, abs=1e-9) and width > 0.1
    assert push["final_stagger_m"] == pytest.approx(0.0, abs=1e-9)
    # Still moving at the end: no rest, no settle time.
    truth["com_velocity"][time >= 3.5, 0] = 0.3
    (moving,) = recovery(truth, pushes, config.robot)
    assert moving["steps_to_rest"] is None and moving["settle_time_s"] is None and not moving["standing_within_2s"]

"""Gait schedule, swing trajectory, capture-point stepping and adaptive frequency, without physics."""

import dataclasses
import math

import numpy as np
import pytest

from stepmpc.model import GRAVITY
from stepmpc.runtime.agf import AdaptiveGaitFrequency
from stepmpc.runtime.gait import STAND, GaitScheduler
from stepmpc.runtime.stepping import capture_point, capture_point_step, clamp_stride
from stepmpc.runtime.swing import swing_target
from stepmpc.runtime.terrain import FLAT


@pytest.fixture
def gait_cfg(config):
    return config.gait


def test_walking_alternates_single_support_without_double_support(gait_cfg):
    gait = GaitScheduler(gait_cfg)
    assert gait.phase().mode == STAND and all(gait.phase().contact.values())
    gait.start_walking("left", k=1.0)
    stances, dt = [], 0.002
    for _ in range(int(2.0 / dt)):
        phase = gait.phase()
        assert sum(phase.contact.values()) == 1  # always exactly one foot in stance
        stances.append(phase.stance)
        gait.advance(dt, 1.0, swing_height=0.05, want_stop=False)  # never lands early: late touchdowns
    changes = [i for i in range(1, len(stances)) if stances[i] != stances[i - 1]]
    assert stances[0] == "right"
    durations = np.diff(changes) * dt
    # Late touchdown: every step runs out its extension, then the feet swap anyway.
    np.testing.assert_allclose(durations, gait_cfg.stance_duration + gait_cfg.late_touchdown_time, atol=2 * dt)


def _step_to_touchdown(gait, dt: float, swing_height: float, blocked: bool) -> float:
    """Advance a walking gait by dt (s) until the next touchdown; the time it took, s."""
    t = 0.0
    while not gait.advance(dt, 1.0, swing_height=swing_height, want_stop=False, blocked=blocked):
        t += dt
    return t


@pytest.mark.parametrize("swing, swing_height, blocked", [
    pytest.param("right", 0.0, False, id="sole-on-the-ground-all-the-time"),
    # A crest above the estimated plane: the sole stays 2 cm up, held above its target.
    pytest.param("left", 0.02, True, id="sole-blocked-above-the-plane"),
])
def test_early_touchdown_ends_the_step_but_not_before_the_early_phase(gait_cfg, swing, swing_height, blocked):
    gait = GaitScheduler(gait_cfg)
    gait.start_walking(swing, k=1.0)
    duration = gait.phase().duration
    dt = 0.002
    t = _step_to_touchdown(gait, dt, swing_height, blocked)
    assert abs(t - gait_cfg.early_touchdown_phase * duration) < 2 * dt  # early, not the late extension
    assert gait.phase().stance == swing  # the feet swapped


def test_a_stop_request_after_a_touchdown_comes_to_stand(gait_cfg):
    gait = GaitScheduler(gait_cfg)
    gait.start_walking("right", k=1.0)
    dt = 0.002
    _step_to_touchdown(gait, dt, swing_height=0.0, blocked=False)
    while not gait.advance(dt, 1.0, swing_height=0.0, want_stop=True):
        pass
    assert gait.phase().mode == STAND


def test_eta_marks_the_stages_holding_touchdowns(gait_cfg):
    gait = GaitScheduler(dataclasses.replace(gait_cfg, stance_duration=0.3))
    assert not gait.eta(10, 0.04).any()  # standing: no step
    gait.start_walking("left", k=1.0)
    gait.advance(0.1, 1.0, swing_height=0.05, want_stop=False)  # 0.2 s to the touchdown, then every 0.3 s
    eta = gait.eta(10, 0.04)
    assert eta.tolist() == [0, 0, 0, 0, 0, 1, 0, 0, 0, 0]  # 0.2 s -> stage 5; 0.5 s is beyond 0.4 s
    eta = gait.eta(15, 0.04)
    assert np.flatnonzero(eta).tolist() == [5, 13]  # 0.5 s lies in (0.48, 0.52]
    assert gait.eta(10, 0.1).sum() == 2  # never more than two steps


def test_swing_goes_from_lift_off_to_landing_clearing_the_height():
    start, end = np.array([0.0, 0.1, 0.0]), np.array([0.3, 0.15, 0.0])
    first = swing_target(start, end, 0.2, FLAT, 0.0, 0.3, 0.07, 0.3)
    np.testing.assert_allclose(first.position, start)
    np.testing.assert_allclose(first.velocity, 0.0, atol=1e-12)
    mid = swing_target(start, end, 0.2, FLAT, 0.15, 0.3, 0.07, 0.3)
    assert abs(mid.position[2] - 0.07) < 1e-12
    last = swing_target(start, end, 0.2, FLAT, 0.3 - 1e-9, 0.3, 0.07, 0.3)
    np.testing.assert_allclose(last.position, end, atol=1e-6)
    np.testing.assert_allclose(last.velocity, 0.0, atol=1e-5)
    assert abs(math.atan2(last.rotation[1, 0], last.rotation[0, 0]) - 0.2) < 1e-12  # landing heading, level
    late = swing_target(start, end, 0.2, FLAT, 0.35, 0.3, 0.07, 0.3)
    assert late.position[2] == pytest.approx(-0.3 * 0.05)  # keeps descending until contact
    # Velocity is the derivative of position (finite differences).
    t, h = 0.1, 1e-6
    numeric = (swing_target(start, end, 0.2, FLAT, t + h, 0.3, 0.07, 0.3).position
               - swing_target(start, end, 0.2, FLAT, t - h, 0.3, 0.07, 0.3).position) / (2 * h)
    np.testing.assert_allclose(swing_target(start, end, 0.2, FLAT, t, 0.3, 0.07, 0.3).velocity, numeric, rtol=1e-5)


def test_capture_point_step_stops_a_lipm_in_one_step_when_unbounded():
    height = 0.58
    omega = math.sqrt(GRAVITY / height)
    com, velocity = np.array([0.0, 0.0, height]), np.array([0.8, 0.0, 0.0])
    stance = np.array([0.0, -0.1, 0.0])
    target = capture_point_step(com, velocity, stance, "left", 0.0, 0.3, np.zeros(2), 0.0, 0.0, None)
    np.testing.assert_allclose(target, capture_point(com, velocity, height))
    assert target[0] == pytest.approx(0.8 / omega)
    # Predicted to touchdown: the capture point diverges from the stance foot as exp(omega t).
    later = capture_point_step(com, velocity, stance, "left", 0.1, 0.3, np.zeros(2), 0.0, 0.0, None)
    np.testing.assert_allclose(later - stance[:2], (target - stance[:2]) * math.exp(omega * 0.1))


def test_bounded_step_is_clamped_to_the_stride_limit(gait_cfg):
    limit = gait_cfg.stride_limit
    np.testing.assert_allclose(clamp_stride(np.array([0.9, 0.05]), "left", limit), [limit.forward, limit.lateral_min])
    np.testing.assert_allclose(clamp_stride(np.array([-0.9, 0.9]), "right", limit), [-limit.forward, -limit.lateral_min])
    np.testing.assert_allclose(clamp_stride(np.array([0.1, -0.9]), "right", limit), [0.1, -limit.lateral_max])
    com, velocity = np.array([0.0, 0.0, 0.58]), np.array([3.0, 0.0, 0.0])  # a hard push
    stance = np.array([0.0, -0.1, 0.0])
    bounded = capture_point_step(com, velocity, stance, "left", 0.0, 0.3, np.zeros(2), 0.0, 0.25, limit)
    assert bounded[0] == pytest.approx(limit.forward)


def test_adaptive_gait_frequency_respects_rate_and_range(gait_cfg):
    cfg = gait_cfg.adaptive_frequency
    agf = AdaptiveGaitFrequency(cfg)
    assert agf.update(0.01, np.zeros(3), np.zeros(3)) == 1.0  # at rest it stays nominal
    k = agf.update(0.01, np.array([100.0, 0, 0]), np.zeros(3))  # a push: K rises at the bounded rate
    assert k == pytest.approx(1.0 + cfg.rate_max * 0.01)
    for _ in range(1000):
        k = agf.update(0.01, np.array([100.0, 0, 0]), np.zeros(3))
    assert k == cfg.k_max
    for _ in range(1000):
        k = agf.update(0.01, np.zeros(3), np.array([0.0, 0.0, 50.0]))  # large momentum: slower steps
    assert k == cfg.k_min
    for _ in range(2000):
        k = agf.update(0.01, np.zeros(3), np.zeros(3))
    assert abs(k - 1.0) < 1e-3  # and back to nominal


def _supervisor_and_state(config, robot_model, com, com_velocity, left, right):
    from stepmpc.runtime.counters import ControllerCounters
    from stepmpc.runtime.estimator import EstimatedState
    from stepmpc.runtime.geometry import StanceGeometry
    from stepmpc.runtime.supervisor import GaitSupervisor

    geometry = StanceGeometry.of(robot_model, config.robot.foot)
    supervisor = GaitSupervisor(config.gait, config.robot.foot, geometry, GaitScheduler(config.gait),
                                ControllerCounters(), lambda: None)
    soles = {"left": np.array(left, float), "right": np.array(right, float)}
    state = EstimatedState(q=np.zeros(25), v=np.zeros(24), rotation=np.eye(3), angular_velocity=np.zeros(3),
                           com=np.array(com, float), com_velocity=np.array(com_velocity, float), sole=soles,
                           sole_rotation={s: np.eye(3) for s in soles}, sole_velocity={s: np.zeros(3) for s in soles})
    return supervisor, geometry, state


def test_capture_timed_step_is_short_when_the_capture_point_runs_beyond_the_stance_foot(config, robot_model):
    # Pushed left while walking: standing on the left foot, the capture point is 9 cm beyond it
    # and runs outward; the right foot cannot follow it without crossing, so it steps at once.
    supervisor, _, state = _supervisor_and_state(config, robot_model, [0.0, 0.18, 0.58], [0.5, 1.17, 0.0],
                                                 [0.0, 0.38, 0.0], [-0.1, -0.13, 0.0])
    assert supervisor.capture_timed_duration("right", state, 0.0, 0.3, 0.12, sagittal=False) == pytest.approx(0.12)
    # Slowly, nearer the foot, the capture point stays inside it and within reach: the full step.
    state.com[1], state.com_velocity[1] = 0.28, 0.1
    assert supervisor.capture_timed_duration("right", state, 0.0, 0.3, 0.12, sagittal=False) == pytest.approx(0.3)


def test_capture_timed_step_is_the_longest_that_keeps_the_step_within_reach(config, robot_model):
    # Pushed left from standing: the left foot steps, the capture point running away from the
    # right foot as exp(omega T); the longest step whose capture-point step stays within lateral_max.
    supervisor, geometry, state = _supervisor_and_state(config, robot_model, [0.0, 0.0, 0.58], [0.0, 0.6, 0.0],
                                                        [0.0, 0.12, 0.0], [0.0, -0.12, 0.0])
    limit = config.gait.stride_limit
    duration = supervisor.capture_timed_duration("left", state, 0.0, 0.2, 0.05)
    omega = math.sqrt(GRAVITY / geometry.com_height)
    xi = capture_point(state.com, state.com_velocity, geometry.com_height)

    def reach(t):
        growth = math.exp(omega * t)
        return (xi[1] - state.sole["right"][1]) * growth + geometry.step_width / (growth + 1.0)

    assert 0.05 < duration < 0.2
    assert reach(duration) <= limit.lateral_max < reach(duration + 0.005)


def test_a_push_recovery_from_standing_is_recovering_for_its_first_steps_only(config, robot_model):
    # gait.recovery_com_height_steps: the reactive step and the stances after its first touchdowns,
    # with no walking command; never while standing or walking on a command.
    from stepmpc.messages import VelocityCommand

    from stepmpc.config import Config

    steps = 3
    config = Config({**config.sections, "gait": dataclasses.replace(config.gait, recovery_com_height_steps=steps)})
    supervisor, _, _ = _supervisor_and_state(config, robot_model, [0.0, 0.0, 0.58], [0.0, 0.0, 0.0],
                                             [0.0, 0.12, 0.0], [0.0, -0.12, 0.0])
    still, walk = VelocityCommand(), VelocityCommand(forward=0.5)
    assert not supervisor.recovering(still)  # standing
    supervisor.gait.start_walking("left", 1.0, 0.2)  # the reactive step
    assert supervisor.recovering(still) and not supervisor.recovering(walk)
    for _ in range(steps - 1):
        supervisor.gait.advance(0.3, 1.0, 0.0, want_stop=False)
    assert supervisor.gait.steps == steps - 1 and supervisor.recovering(still)
    supervisor.gait.advance(0.3, 1.0, 0.0, want_stop=False)
    assert not supervisor.recovering(still)

"""The issue's acceptance criteria, shortened, in lockstep against the emulator (sensor noise and
latency as configured): standing, walking forward, sideways and turning."""

import dataclasses

import numpy as np
import pytest

from stepmpc.config.scenario import load_scenario
from stepmpc.messages import VelocityCommand
from stepmpc.runtime.stepping import STRATEGIES

from runtime_closed_loop import run


def after(t0: float, **velocity):
    return lambda t: VelocityCommand(**velocity) if t >= t0 else VelocityCommand()


# What each stepping strategy is held to (velocities m/s, yaw rate rad/s), measured over the last
# seconds of each run (the capture-point baselines of Ding et al. 2022, sec. IV, and the LMPC).
# The standing forward push each recovers from (N s over 0.2 s): the paper's 28 N s, but 20 N s for
# cp-unbounded, which the paper reports falling at 28 N s by over-reaching; here it survives 28 N s
# on the default model, and falls at 1.8 s with a 1 kg heavier torso.
TOLERANCE = {
    "cp-bounded": {"forward": 0.05, "lateral": 0.02, "drift": 0.05, "yaw_rate": 0.04, "push_Ns": 28.0},
    "cp-unbounded": {"forward": 0.05, "lateral": 0.02, "drift": 0.05, "yaw_rate": 0.04, "push_Ns": 20.0},
    "lmpc": {"forward": 0.05, "lateral": 0.02, "drift": 0.05, "yaw_rate": 0.04, "push_Ns": 28.0},
}
strategies = pytest.mark.parametrize("strategy", STRATEGIES)


@strategies
def test_stands_with_the_torso_at_its_nominal_height(config, robot_model, strategy):
    result = run(config, "stand", 3.0, strategy)
    assert result.fall is None
    nominal = robot_model.nominal_configuration[2]
    assert np.abs(result.base[:, 2] - nominal).max() < 0.02
    assert np.abs(result.base[:, :2]).max() < 0.03  # and it stays where it stood
    assert result.controller.counters.qp_failures == 0
    assert result.controller.counters.touchdowns == 0  # no step needed
    assert np.abs(result.est_com - result.com).max() < 0.01


@strategies
def test_walks_forward_at_the_commanded_half_metre_per_second(config, strategy):
    tolerance = TOLERANCE[strategy]
    result = run(config, "walk", 7.0, strategy)  # the scenario commands 0.5 m/s from t = 1 s
    assert result.fall is None, result.fall
    velocity = result.mean_velocity(4.0, 7.0)
    assert abs(velocity[0] - 0.5) < tolerance["forward"], velocity
    assert abs(velocity[1]) < tolerance["drift"], velocity
    # The estimator (encoders and IMU only) against the emulator's ground truth: leg odometry
    # drifts (a few cm over the 2.7 m walked), its velocity stays close.
    assert np.abs(result.est_com - result.com).max() < 0.1
    assert np.sqrt(np.mean((result.est_com_velocity - result.com_velocity) ** 2)) < 0.05
    counters = result.controller.counters
    assert counters.qp_failures < 0.01 * len(result.time)  # rare, and covered by the fallback
    assert counters.lmpc_failures < 0.02 * max(len(counters.lmpc_solve_us), 1)


@strategies
@pytest.mark.parametrize("lateral", [0.2, -0.2])
def test_walks_sideways(config, strategy, lateral):
    tolerance = TOLERANCE[strategy]
    result = run(config, "stand", 6.0, strategy, command=after(0.5, lateral=lateral))
    assert result.fall is None, result.fall
    velocity = result.mean_velocity(3.0, 6.0)
    assert abs(velocity[1] - lateral) < tolerance["lateral"], velocity
    assert abs(velocity[0]) < tolerance["drift"], velocity


@strategies
def test_turns_on_the_spot(config, strategy):
    result = run(config, "stand", 6.0, strategy, command=after(0.5, yaw_rate=0.4))
    assert result.fall is None, result.fall
    assert abs(result.mean_yaw_rate(3.0, 6.0) - 0.4) < TOLERANCE[strategy]["yaw_rate"]
    assert np.linalg.norm(result.mean_velocity(3.0, 6.0)) < 0.1


@strategies
def test_comes_to_stand_when_the_command_returns_to_zero(config, strategy):
    result = run(config, "stand", 6.0, strategy, command=lambda t: VelocityCommand(forward=0.4) if 0.5 <= t < 2.5
                 else VelocityCommand())
    assert result.fall is None, result.fall
    assert result.controller.counters.touchdowns > 4  # it walked
    assert result.controller.gait.mode == "stand"  # and stands again, both feet down
    assert np.linalg.norm(result.mean_velocity(5.0, 6.0)) < 0.01


@strategies
def test_recovers_from_a_forward_push_by_stepping(config, strategy):
    # Forward for 0.2 s at the top of the torso from t = 1 s (the paper's 140 N, 28 N s), zero command.
    result = run(config, pushed("push", 1.0, TOLERANCE[strategy]["push_Ns"], 0.0), 3.5, strategy)
    assert result.fall is None, result.fall
    assert result.controller.counters.touchdowns >= 2  # it had to step
    assert result.base[:, 0].max() > 0.3  # and was pushed well beyond its feet
    assert result.controller.gait.mode == "stand"  # then comes to rest on both feet
    assert np.linalg.norm(result.mean_velocity(3.0, 3.5)) < 0.02


# The LMPC's own: plans solved on a worker thread, and the standing push after a walk.
def test_lmpc_walks_with_its_plans_solved_beside_the_tick(config):
    # As in realtime sessions (and on the robot): each plan is adopted when its worker-thread solve
    # finishes, a wall-clock-dependent number of ticks after its state.
    result = run(config, "walk", 6.0, strategy="lmpc", lmpc_thread=True)
    assert result.fall is None, result.fall
    velocity = result.mean_velocity(3.0, 6.0)
    assert abs(velocity[0] - 0.5) < 0.05, velocity
    counters = result.controller.counters
    assert len(counters.lmpc_solve_us) > 200 and counters.lmpc_failures < 0.02 * len(counters.lmpc_solve_us)


def test_lmpc_recovers_from_the_papers_push_after_walking_to_a_stop(config):
    """The standing push again, after a short walk (0.5 m/s for 0.6 s) and a stop: walking must
    come to stand in the stance a standing start has. It stopped at the first touchdown at rest,
    the feet 0.10 m staggered, and this push was lost (fell at 5.7 s)."""
    scenario = load_scenario("push")
    scenario = dataclasses.replace(scenario, pushes=(dataclasses.replace(scenario.pushes[0], start=4.1),))
    walk = lambda t: VelocityCommand(forward=0.5) if 1.0 <= t < 1.6 else VelocityCommand()  # noqa: E731
    result = run(config, scenario, 6.5, strategy="lmpc", command=walk)
    assert result.fall is None, result.fall
    assert np.ptp(result.base[result.window(3.5, 4.1), 0]) < 0.01  # it stood still before the push
    assert result.base[:, 0].max() > result.base[result.window(3.5, 4.1), 0].max() + 0.3  # pushed beyond its feet
    # Below the 0.74 m of the lost push's vault. The CoM still rises 0.12 m here (0.645 m peak
    # after the standing push without the walk): noted, not yet explained.
    assert result.com[:, 2].max() < 0.72
    assert result.controller.gait.mode == "stand"


def pushed(scenario: str, start: float, impulse: float, angle_deg: float):
    """`scenario` with its push replaced: `impulse` N s over 0.2 s at `start` s, horizontal,
    `angle_deg` from +x (90: toward +y, left)."""
    base = load_scenario(scenario)
    force = impulse / 0.2
    angle = np.radians(angle_deg)
    push = dataclasses.replace(base.pushes[0], start=start, duration=0.2,
                               force=(force * np.cos(angle), force * np.sin(angle), 0.0))
    return dataclasses.replace(base, pushes=(push,), duration=start + 3.0)


@pytest.mark.parametrize("angle_deg", [90.0, -90.0], ids=["left", "right"])
def test_lmpc_recovers_from_a_20_Ns_sideways_push_standing(config, angle_deg):
    # A sideways capture-point step must land within the legs' reach: the reactive step is timed
    # for it (runtime/supervisor.py); at a fixed 0.2 s step every controller fell at 14 N s.
    # Survived with the TSC's OSQP as configured only: on the left push (seed 0) it fails for four
    # ticks at the push's end (1.186-1.192 s), the previous torques held; with the exact QP
    # solution the robot fell at 2.3-3.0 s (DAQP: seeds 0-3, both sides; OSQP at max_iter 4000:
    # seed 0, both sides) until the walking steps were capture-timed (gait.capture_timed_steps):
    # with them DAQP survives it with no TSC failure on seeds 0-2.
    result = run(config, pushed("push", 1.0, 20.0, angle_deg), 3.2, strategy="lmpc")
    assert result.fall is None, result.fall
    assert not result.stats.disarmed_unhealthy
    assert abs(result.base[:, 1]).max() > 0.2  # pushed beyond its feet
    assert result.controller.gait.mode == "stand"  # and standing again within 2 s of the push's end
    assert np.linalg.norm(result.mean_velocity(3.0, 3.2)) < 0.05


def test_lmpc_recovers_from_a_28_Ns_backward_push_standing(config):
    # The standing backward goal, with the default "plan" linearisation (lmpc.linearisation)
    # and the CoM height capped in the first 3 steps of the recovery (gait.recovery_com_height_cap,
    # _steps; README, push recovery): without the cap the CoM climbed 11 cm onto a straight leg in
    # them and the robot fell (seeds 0-2, either linearisation); with it and "current", too. The
    # CoM still climbs later (0.73 m peak, seed 0): the estimate's height drifts 6 cm on a straight
    # stance leg (README, push recovery).
    assert config.lmpc.linearisation == "plan" and config.gait.recovery_com_height_steps == 3
    result = run(config, pushed("push", 1.0, 28.0, 180.0), 3.2, strategy="lmpc")
    assert result.fall is None, result.fall
    assert not result.stats.disarmed_unhealthy
    assert result.base[:, 0].min() < -0.3  # pushed beyond its feet
    assert result.controller.gait.mode == "stand"  # and standing again within 2 s of the push's end
    assert np.linalg.norm(result.mean_velocity(3.0, 3.2)) < 0.05


def test_lmpc_survives_the_papers_push_while_walking_at_most_moments_of_the_stride(config):
    # 28 N s forward at the top of the torso, walking at 0.5 m/s (the default scenario's command),
    # at the 8 push times the push sweep uses over one stride (6.0-6.525 s), seed 0. Not yet at
    # every moment: in-process lockstep, seeds 0-5, 37 of the 48 cells are survived with either
    # linearisation, and which cells are lost moves with any change of the controller (README,
    # push recovery). This holds the floor: at least 5 of the 8 (measured: 5), each back within
    # 0.1 m/s of the command within 2 s of the push's end.
    survived = 0
    for start in 6.0 + 0.075 * np.arange(8):
        result = run(config, pushed("default", start, 28.0, 0.0), start + 2.9, strategy="lmpc")
        if result.fall is None:
            survived += 1
            assert not result.stats.disarmed_unhealthy
            velocity = result.mean_velocity(start + 2.2, start + 2.9)
            assert abs(velocity[0] - 0.5) < 0.1 and abs(velocity[1]) < 0.1, (start, velocity)
    assert survived >= 5, survived


@pytest.mark.parametrize("angle_deg, start", [(90.0, 6.15), (-90.0, 6.375)], ids=["left", "right"])
def test_lmpc_survives_a_14_Ns_sideways_push_while_walking(config, angle_deg, start):
    # Walking at 0.5 m/s, pushed sideways at the moments of the stride the paper's step timing
    # (gait.capture_timed_steps = false) loses on seed 0: the capture point passes the outer
    # stance foot, the inner foot cannot follow it without crossing, and the lateral velocity grew
    # step after step to a fall. Timed by the capture point, the outer foot steps again at once.
    assert config.gait.capture_timed_steps
    result = run(config, pushed("default", start, 14.0, angle_deg), start + 2.6, strategy="lmpc")
    assert result.fall is None, result.fall
    assert not result.stats.disarmed_unhealthy
    velocity = result.mean_velocity(start + 1.9, start + 2.6)
    assert abs(velocity[0] - 0.5) < 0.15 and abs(velocity[1]) < 0.15, velocity  # back on command within 2 s

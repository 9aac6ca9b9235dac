"""The Controller and the estimator without physics: packets of a robot standing still, faults."""

import dataclasses

import numpy as np
import pytest

from stepmpc.messages import DriveMode, SensorPacket, VelocityCommand
from stepmpc.model import GRAVITY, SIDES
from stepmpc.runtime.controller import STEPPING, Controller
from stepmpc.runtime.estimator import StateEstimator
from stepmpc.runtime.stepping import STRATEGIES


def standing_packet(robot_model, seq: int, rng=None) -> SensorPacket:
    """What the sensors of the robot standing still in its nominal stance read (optional noise)."""
    q = robot_model.nominal_configuration
    noise = (lambda n, s: rng.normal(0.0, s, n)) if rng is not None else (lambda n, s: np.zeros(n))
    return SensorPacket(seq=seq, hw_time=seq * 0.002, drive_mode=int(DriveMode.ARMED),
                        joint_position=q[7:] + noise(robot_model.n_joints, 5e-4),
                        joint_velocity=noise(robot_model.n_joints, 0.02), imu_quat_xyzw=np.array([0, 0, 0, 1.0]),
                        imu_angular_velocity=noise(3, 0.005),
                        imu_linear_acceleration=np.array([0, 0, GRAVITY]) + noise(3, 0.05))


def test_estimator_holds_a_robot_standing_still(robot_model, config):
    estimator = StateEstimator(robot_model, config.estimator)
    rng = np.random.default_rng(0)
    truth = robot_model.com(robot_model.nominal_configuration)
    for seq in range(1000):
        state = estimator.update(standing_packet(robot_model, seq, rng), {s: True for s in SIDES}, 0.002)
    np.testing.assert_allclose(state.com, truth, atol=5e-3)
    assert np.linalg.norm(state.com_velocity) < 0.02
    for side in SIDES:
        np.testing.assert_allclose(state.sole[side], robot_model.foot_placement(robot_model.nominal_configuration,
                                                                                side).translation, atol=5e-3)


def test_a_stale_or_broken_packet_is_not_used(config, robot_model):
    controller = Controller(config)
    first = controller.step(standing_packet(robot_model, 1), VelocityCommand())
    assert first.seq == 1
    assert controller.step(standing_packet(robot_model, 1), VelocityCommand()) is first  # not newer
    broken = standing_packet(robot_model, 2)
    broken.joint_position[3] = np.nan
    assert controller.step(broken, VelocityCommand()) is first
    short = dataclasses.replace(standing_packet(robot_model, 3), imu_angular_velocity=np.zeros(2))
    assert controller.step(short, VelocityCommand()) is first
    assert controller.counters.rejected_packets == 3
    assert controller.step(standing_packet(robot_model, 4), VelocityCommand()).seq == 4


def test_a_failed_qp_sends_the_previous_torques_and_is_counted(config, robot_model, monkeypatch):
    controller = Controller(config)
    good = controller.step(standing_packet(robot_model, 1), VelocityCommand())
    assert np.abs(good.tau_ff).max() > 1.0  # the standing robot needs torque
    solve = controller.tsc.solve

    def failing(q, v, ref):
        result = solve(q, v, ref)
        return dataclasses.replace(result, ok=False, status="maximum iterations reached", tau=np.zeros_like(result.tau))

    monkeypatch.setattr(controller.tsc, "solve", failing)
    fallback = controller.step(standing_packet(robot_model, 2), VelocityCommand())
    np.testing.assert_array_equal(fallback.tau_ff, good.tau_ff)
    assert fallback.seq == 2
    assert controller.counters.qp_failures == 1


def test_a_qp_solved_without_its_torque_rows_is_sent_and_counted(config, robot_model, monkeypatch):
    controller = Controller(config)
    controller.step(standing_packet(robot_model, 1), VelocityCommand())
    solve = controller.tsc.solve
    answers = []

    def relaxed(q, v, ref):
        answers.append(dataclasses.replace(solve(q, v, ref), relaxed=True))
        answers[-1].tau[:] += 1.0
        return answers[-1]

    monkeypatch.setattr(controller.tsc, "solve", relaxed)
    command = controller.step(standing_packet(robot_model, 2), VelocityCommand())
    np.testing.assert_array_equal(command.tau_ff, answers[0].tau)
    assert controller.counters.qp_relaxed == 1 and controller.counters.qp_failures == 0


def test_a_standing_robot_asked_to_walk_shifts_its_weight_first(config, robot_model):
    controller = Controller(config)
    controller.step(standing_packet(robot_model, 1), VelocityCommand())
    centre = controller.stand_com.copy()
    controller.step(standing_packet(robot_model, 2), VelocityCommand(forward=0.5))
    assert controller.gait.mode == "stand"  # no foot lifted while the CoM is between the feet
    right = controller.state.sole["right"]
    assert abs(controller.stand_com[1] - right[1]) < abs(centre[1] - right[1])  # towards the right (stance) foot


def test_unknown_strategy_is_refused(config):
    with pytest.raises(ValueError, match="cp-sideways"):
        Controller(config, "cp-sideways")


def test_every_strategy_name_of_the_command_lines_has_a_stepping_strategy():
    assert sorted(STEPPING) == sorted(STRATEGIES)


def test_the_controller_never_imports_pybullet():
    import subprocess
    import sys

    code = ("import sys, stepmpc.runtime.controller, stepmpc.runtime.planner, stepmpc.runtime.cli; "
            "bad = sorted(m for m in ('pybullet', 'stepmpc.sim', 'stepmpc.sim.emulator') if m in sys.modules); "
            "print(bad); sys.exit(1 if bad else 0)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def _reference_of_a_climbing_plan(config, robot_model, gait, recovering: bool = False):
    """The TSC reference `ReferenceBuilder.walking` (settings `gait`) makes, standing on the left
    foot on flat ground, from a plan whose CoM is 5 cm above the nominal height and climbing
    (0.4 m/s, 3 m/s^2); with that plan sample and the nominal height (m)."""
    from stepmpc.runtime.gait import GaitPhase
    from stepmpc.runtime.geometry import StanceGeometry
    from stepmpc.runtime.planner import PlanSample
    from stepmpc.runtime.references import ReferenceBuilder
    from stepmpc.runtime.strategy import StepPlan
    from stepmpc.runtime.terrain import FLAT
    from stepmpc.runtime.tick import Tick

    geometry = StanceGeometry.of(robot_model, config.robot.foot)
    builder = ReferenceBuilder(robot_model, geometry, gait)
    state = StateEstimator(robot_model, config.estimator).update(standing_packet(robot_model, 1),
                                                                 {s: True for s in SIDES}, 0.0)
    nominal = geometry.com_height_over(FLAT, state.com)
    climbing = PlanSample(com=np.array([0.0, 0.0, nominal + 0.05]), com_velocity=np.array([0.1, 0.0, 0.4]),
                          com_acceleration=np.array([0.5, 0.0, 3.0]), torso_rpy=np.zeros(3),
                          torso_angular_velocity=np.zeros(3), wrench=np.array([0.0, 0.0, 320.0, 0.0, 0.0, 0.0]))
    phase = GaitPhase("walk", "left", "right", 0.1, 0.3, {"left": True, "right": False})
    tick = Tick(0.1, 0.002, 1.0, state, VelocityCommand(), 0.0, FLAT)
    ref = builder.walking(tick, phase, StepPlan(state.sole["right"], climbing), state.sole["right"], recovering)
    return ref, climbing, nominal


@pytest.mark.parametrize("cap", [0.02, 1.0])
def test_the_tscs_com_height_reference_is_the_plans_up_to_the_cap(config, robot_model, cap):
    # gait.com_height_cap: a plan climbing 5 cm above the nominal height (after a push, the vault)
    # is followed up to the cap, and no further up (height, rise rate, upward acceleration).
    gait = dataclasses.replace(config.gait, com_height_cap=cap)
    ref, climbing, nominal = _reference_of_a_climbing_plan(config, robot_model, gait)
    if nominal + 0.05 > nominal + cap:
        assert ref.com_position[2] == pytest.approx(nominal + cap)
        assert ref.com_velocity[2] == 0.0 and ref.com_acceleration[2] == 0.0
    else:
        assert ref.com_position[2] == pytest.approx(nominal + 0.05)
        assert ref.com_velocity[2] == 0.4 and ref.com_acceleration[2] == 3.0
    np.testing.assert_array_equal(ref.com_position[:2], climbing.com[:2])  # the plan's, horizontally
    np.testing.assert_array_equal(ref.com_velocity[:2], climbing.com_velocity[:2])
    np.testing.assert_array_equal(ref.wrench["left"], climbing.wrench)


@pytest.mark.parametrize("recovering", [True, False])
def test_the_recovery_cap_holds_only_while_recovering(config, robot_model, recovering):
    # gait.recovery_com_height_cap (in a push recovery from standing) over com_height_cap (1.0 m:
    # the plan's height): a plan climbing 5 cm is held at the nominal height only while recovering.
    gait = dataclasses.replace(config.gait, com_height_cap=1.0, recovery_com_height_cap=0.0)
    ref, _, nominal = _reference_of_a_climbing_plan(config, robot_model, gait, recovering)
    expected = nominal if recovering else nominal + 0.05
    assert ref.com_position[2] == pytest.approx(expected)
    assert ref.com_velocity[2] == (0.0 if recovering else 0.4)


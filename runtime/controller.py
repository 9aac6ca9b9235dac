"""The controller: a pure function of packets, `step(sensor, command) -> JointCommand`.

Each hardware tick it estimates the state from the sensor packet (`estimator`), advances the gait
(`gait`, with the adaptive frequency of `agf`), plans the swing foot's step (`stepping`: capture
point, bounded or not; or the LMPC), turns the plan into a swing trajectory (`swing`) and
references for the task-space QP (`tsc`), and answers with the QP's torques. No I/O and no clock
in the logic: time is the packets' hardware time (the wall clock only times the QPs for
`counters`). With `lmpc_thread` the LMPC solves on a worker thread (`lmpc_worker`), as on the
robot, and its plan is adopted when it arrives: for realtime runs; without it (the default) the
LMPC solves inside the tick and a run is a deterministic function of its packets. Units SI; world
frame x forward, y left, z up.

Terrain. The controller is not given the terrain: `terrain.TerrainEstimator` takes the tangent
plane under each new stance foot once it has settled (Ding et al. 2022, sec. IV-C), and that plane
is the terrain for what follows: the LMPC's plane of eq. (9) for the new steps, the height of the
capture-point step, the swing foot's landing height and pitch, the swing foot's height above the
ground for touchdown detection, and the CoM height reference (the nominal height above the plane
under the CoM). The torso's reference stays level, as the paper's.

Faults. A packet whose seq is not newer than the last one, or that carries non-finite values or
wrong sizes, is not used: the previous command is returned and `counters.rejected_packets`
counts it. A TSC QP that fails or does not converge is counted (`counters.qp_failures`) and the
previous torques are sent again. An LMPC solve that is not usable is counted
(`counters.lmpc_failures`) and the previous plan is read further along in time.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from stepmpc.config import Config
from stepmpc.messages import JointCommand, SensorPacket, VelocityCommand
from stepmpc.model import GRAVITY, SIDES, RobotModel, yaw_of

from .agf import AdaptiveGaitFrequency
from .counters import ControllerCounters
from .estimator import EstimatedState, StateEstimator
from .gait import STAND, WALK, GaitPhase, GaitScheduler
from .geometry import StanceGeometry
from .lmpc_stepping import LmpcStepping
from .stepping import STRATEGIES, capture_point, heading_matrix
from .strategy import CapturePointStepping, SteppingStrategy, StrategySetup
from .swing import swing_target, yaw_rotation
from .terrain import TerrainEstimator
from .tick import Tick
from .tsc import FootTarget, TaskSpaceController, TscReference, static_wrenches

TURN_RADIUS = 0.3  # m: a yaw-rate command counts as walking when yaw_rate * this exceeds the threshold

# The stepping strategies by name (the names are `stepping.STRATEGIES`, for the command lines).
STEPPING = {"lmpc": LmpcStepping.build, "cp-unbounded": CapturePointStepping.unbounded,
            "cp-bounded": CapturePointStepping.bounded}


class Controller:
    """The walking controller. `config` needs the robot, tsc, estimator and gait sections;
    `strategy` is one of STRATEGIES; `lmpc_library`: the LMPC's shared library (default: the one
    built from the current generated tree, see `stepmpc.lmpc_library`)."""

    def __init__(self, config: Config, strategy: str = "cp-bounded", lmpc_thread: bool = False,
                 lmpc_library: Path | None = None):
        if strategy not in STEPPING:
            raise ValueError(f"unknown stepping strategy {strategy!r} (known: {', '.join(STRATEGIES)})")
        self.strategy = strategy
        self.model = RobotModel(config.robot)
        self.gait_cfg = config.gait
        self.tsc_cfg = config.tsc
        self.estimator = StateEstimator(self.model, config.estimator)
        self.terrain = TerrainEstimator(config.estimator.terrain_settle_time, config.estimator.terrain_max_slope)
        self.gait = GaitScheduler(config.gait)
        self.agf = AdaptiveGaitFrequency(config.gait.adaptive_frequency)
        self.tsc = TaskSpaceController(self.model, config.tsc)
        self.counters = ControllerCounters()
        self.nominal_joints = self.model.nominal_configuration[7:].copy()
        geometry = StanceGeometry.of(self.model, config.robot.foot)
        self.com_height = geometry.com_height
        self.step_width = geometry.step_width
        self.support_centre = geometry.support_centre
        self.stepping: SteppingStrategy = STEPPING[strategy](
            StrategySetup(config, self.model, geometry, self.gait, self.counters, lmpc_thread, lmpc_library))
        self.k = 1.0
        self._data = self.model.model.createData()
        self._last_seq: int | None = None
        self._last_time = 0.0
        self._last_command: JointCommand | None = None
        self._last_tau = np.zeros(self.model.n_joints)
        self.yaw_ref: float | None = None
        self.stand_com: np.ndarray | None = None
        self.velocity_trim = np.zeros(2)  # heading frame, m/s: integral of the stepping's velocity error
        self._touchdowns: list[tuple[float, np.ndarray]] = []  # time and CoM at the last touchdowns
        self.shift_side: str | None = None  # the foot to lift once the stand-to-walk weight shift is done
        self.lift_off: np.ndarray | None = None
        self.step_target: np.ndarray | None = None
        self.swing_target: FootTarget | None = None  # the swing foot's target of the last walking tick
        self.state: EstimatedState | None = None

    def close(self) -> None:
        """Stop the stepping strategy's threads, if any."""
        self.stepping.close()

    # ----------------------------------------------------------------- packets
    def _acceptable(self, sensor: SensorPacket) -> bool:
        if self._last_seq is not None and sensor.seq <= self._last_seq:
            return False
        arrays = (sensor.joint_position, sensor.joint_velocity, sensor.imu_quat_xyzw,
                  sensor.imu_angular_velocity, sensor.imu_linear_acceleration)
        sizes = (self.model.n_joints, self.model.n_joints, 4, 3, 3)
        values = [np.asarray(value) for value in arrays]
        if any(value.shape != (size,) for value, size in zip(values, sizes)):
            return False
        # One finiteness check over all the fields (and the time) rather than one per field.
        if not np.isfinite(np.concatenate(values + [np.array([sensor.hw_time])])).all():
            return False
        return bool(np.linalg.norm(sensor.imu_quat_xyzw) > 0.5)

    def step(self, sensor: SensorPacket, command: VelocityCommand) -> JointCommand:
        """One control tick: the joint command answering `sensor` under velocity `command`."""
        if not self._acceptable(sensor):
            self.counters.rejected_packets += 1
            return self._last_command if self._last_command is not None else self._hold(sensor.seq)
        dt = 0.0 if self._last_seq is None else min(max(sensor.hw_time - self._last_time, 0.0), 0.05)
        self._last_seq, self._last_time = sensor.seq, sensor.hw_time
        phase = self.gait.phase()
        state = self.estimator.update(sensor, phase.contact, dt)
        self.state = state
        self.terrain.update(sensor.hw_time, phase.contact, state.sole, state.sole_rotation)
        if self.yaw_ref is None:
            self.yaw_ref = float(yaw_of(state.rotation))
        self.yaw_ref += command.yaw_rate * dt
        k = self.k = self._gait_frequency(dt, sensor, state)
        tick = Tick(sensor.hw_time, dt, k, state, command, self.yaw_ref, self.terrain.plane)
        phase = self._transitions(dt, k, state, command)
        ref = self._reference(phase, state, command, tick)
        start = time.perf_counter_ns()
        result = self.tsc.solve(state.q, state.v, ref)
        self.counters.tsc_us.append((time.perf_counter_ns() - start) * 1e-3)
        if result.ok:
            self._last_tau = result.tau
            qd_des = state.v[6:] + result.qdd[6:] * dt
        else:
            self.counters.qp_failures += 1
            qd_des = state.v[6:]
        n = self.model.n_joints
        self._last_command = JointCommand(seq=sensor.seq, tau_ff=self._last_tau.copy(), q_des=np.zeros(n),
                                          qd_des=qd_des, kp=np.zeros(n), kd=np.full(n, self.tsc_cfg.joint_kd))
        return self._last_command

    def _hold(self, seq: int) -> JointCommand:
        n = self.model.n_joints
        return JointCommand(seq=seq, tau_ff=np.zeros(n), q_des=np.zeros(n), qd_des=np.zeros(n), kp=np.zeros(n),
                            kd=np.zeros(n))

    # ----------------------------------------------------------------- gait
    def _gait_frequency(self, dt: float, sensor: SensorPacket, state: EstimatedState) -> float:
        """K of eq. (15) from the IMU's acceleration and the centroidal angular momentum."""
        acc = state.rotation @ np.asarray(sensor.imu_linear_acceleration) - np.array([0.0, 0.0, GRAVITY])
        momentum = pin.computeCentroidalMomentum(self.model.model, self._data, state.q, state.v).angular
        return self.agf.update(dt, acc, momentum)

    def _walk_requested(self, command: VelocityCommand) -> bool:
        threshold = self.gait_cfg.walk_speed_threshold
        return max(abs(command.forward), abs(command.lateral), abs(command.yaw_rate) * TURN_RADIUS) > threshold

    def _capture_outside_feet(self, state: EstimatedState) -> str | None:
        """The side to step with if the capture point has left the feet's support (heading
        frame box over both line feet, widened by the margin), else None."""
        foot = self.model.robot.foot
        height = max(state.com[2] - 0.5 * (state.sole["left"][2] + state.sole["right"][2]), 0.2)
        xi = capture_point(state.com, state.com_velocity, height)
        rot = heading_matrix(self.yaw_ref)
        soles = {side: rot.T @ state.sole[side][:2] for side in SIDES}
        local = rot.T @ xi
        margin = self.gait_cfg.capture_margin
        x_lo = min(s[0] for s in soles.values()) - foot.heel_length - margin
        x_hi = max(s[0] for s in soles.values()) + foot.toe_length + margin
        y_lo, y_hi = soles["right"][1] - margin, soles["left"][1] + margin
        if x_lo <= local[0] <= x_hi and y_lo <= local[1] <= y_hi:
            return None
        return "left" if local[1] >= 0.5 * (soles["left"][1] + soles["right"][1]) else "right"

    def _transitions(self, dt: float, k: float, state: EstimatedState, command: VelocityCommand) -> GaitPhase:
        gait = self.gait
        if gait.mode == STAND:
            side = self._capture_outside_feet(state)
            if side is not None:  # pushed: step at once, a short reactive step
                self._start_walking(side, k, reactive=True, state=state)
            elif self._walk_requested(command):
                self._shift_then_walk(command, k, state)
            elif self.shift_side is not None:  # the request went away during the weight shift
                self.shift_side = None
                self.stand_com = None
        else:
            swing = gait.phase().swing
            # Walk-to-stand at a touchdown once standing can hold the robot: no command, and the
            # capture point inside the support of both feet (with the landing foot down); and the
            # feet side by side, as a standing start has them: standing keeps the feet where they
            # landed, and a push from a staggered stance was lost (steps in place until then).
            want_stop = (not self._walk_requested(command)
                         and np.linalg.norm(state.com_velocity[:2]) < self.gait_cfg.rest_speed
                         and self._capture_outside_feet(state) is None
                         and self._stagger(state) <= self.gait_cfg.stop_stagger)
            height = self._height_above_terrain(state.sole[swing])
            if gait.advance(dt, k, height, want_stop, self._blocked(swing, state)):
                self.counters.touchdowns += 1
                self._trim_velocity(state, command)
                if gait.mode == WALK:
                    self.lift_off = state.sole[gait.phase().swing].copy()
                else:
                    self.stand_com = None
        if gait.mode == STAND and self.stand_com is None:
            self.stand_com = self._standing_com(state)
        return gait.phase()

    def _stagger(self, state: EstimatedState) -> float:
        """How far one sole stands ahead of the other along the heading (m)."""
        return abs(float((heading_matrix(self.yaw_ref).T @ (state.sole["left"][:2] - state.sole["right"][:2]))[0]))

    def _blocked(self, swing: str, state: EstimatedState) -> bool:
        """Whether the swing foot is held up: more than touchdown_height above last tick's swing
        target and descending slower than touchdown_stall_speed (a crest above the estimated plane)."""
        if self.swing_target is None:
            return False
        above = state.sole[swing][2] - self.swing_target.position[2]
        return bool(above > self.gait_cfg.touchdown_height
                    and state.sole_velocity[swing][2] > -self.gait_cfg.touchdown_stall_speed)

    def _height_above_terrain(self, point: np.ndarray) -> float:
        """Height (m) of a world point above the estimated terrain plane, along the vertical."""
        return float(point[2] - self.terrain.plane.height(point[0], point[1]))

    def _com_height_reference(self, xy: np.ndarray) -> float:
        """CoM height reference (m, world) over (x, y): the nominal height above the plane."""
        return self.terrain.plane.height(xy[0], xy[1]) + self.com_height

    def _trim_velocity(self, state: EstimatedState, command: VelocityCommand) -> None:
        """At a touchdown: the mean CoM velocity over the stride just ended (two steps, so that the
        sideways sway cancels) against the command, integrated into the stride command (the LIPM's
        stride offsets are only a model of the robot)."""
        self._touchdowns = self._touchdowns[-2:] + [(self._last_time, state.com[:2].copy())]
        if not self._walk_requested(command):  # recovering from a push: the stepping, not a trim
            self.velocity_trim[:] = 0.0
            return
        if len(self._touchdowns) == 3 and self._touchdowns[2][0] > self._touchdowns[0][0]:
            (t0, p0), _, (t1, p1) = self._touchdowns
            mean = heading_matrix(self.yaw_ref).T @ ((p1 - p0) / (t1 - t0))
            error = np.array([command.forward, command.lateral]) - mean
            limit = self.gait_cfg.velocity_trim_max
            self.velocity_trim = np.clip(self.velocity_trim + self.gait_cfg.velocity_trim_gain * error, -limit, limit)

    def _start_walking(self, side: str, k: float, reactive: bool, state: EstimatedState) -> None:
        self._touchdowns = []
        self.velocity_trim[:] = 0.0
        self.stepping.new_walking_sequence()
        self.gait.start_walking(side, k, reactive)
        self.lift_off = state.sole[side].copy()
        self.shift_side = None

    def _periodic_offset(self, k: float) -> float:
        """How far inside the stance foot the capture point sits at lift-off in the periodic
        alternating gait of the nominal width (3D LIPM, point foot): w / (exp(omega T) + 1), m."""
        omega = math.sqrt(GRAVITY / self.com_height)
        return self.step_width / (math.exp(omega * self.gait_cfg.stance_duration / k) + 1.0)

    def _shift_then_walk(self, command: VelocityCommand, k: float, state: EstimatedState) -> None:
        """Stand-to-walk: in double support move the CoM over the first stance foot until the
        capture point reaches the periodic gait's lift-off offset, then lift the other foot."""
        if self.shift_side is None:
            self.shift_side = "right" if command.lateral < 0 else "left"
        stance = "right" if self.shift_side == "left" else "left"
        rot = heading_matrix(self.yaw_ref)
        inward = -1.0 if stance == "left" else 1.0  # from the stance foot toward the middle, heading y
        offset = self._periodic_offset(k)
        target = state.sole[stance][:2] + rot @ np.array([self.support_centre, inward * offset])
        self.stand_com = np.array([target[0], target[1], self._com_height_reference(target)])
        xi = rot.T @ (capture_point(state.com, state.com_velocity, self.com_height) - state.sole[stance][:2])
        if inward * xi[1] <= offset + self.gait_cfg.capture_margin:
            self._start_walking(self.shift_side, k, reactive=False, state=state)
            self.stand_com = None

    def _standing_com(self, state: EstimatedState) -> np.ndarray:
        """CoM target over the middle of both feet's support, at the nominal height above the terrain."""
        mid = 0.5 * (state.sole["left"] + state.sole["right"])
        xy = mid[:2] + heading_matrix(self.yaw_ref) @ np.array([self.support_centre, 0.0])
        return np.array([xy[0], xy[1], self._com_height_reference(xy)])

    # ----------------------------------------------------------------- references
    def _reference(self, phase: GaitPhase, state: EstimatedState, command: VelocityCommand, tick: Tick) -> TscReference:
        mass = self.model.total_mass
        torso = yaw_rotation(self.yaw_ref)
        omega_ref = np.array([0.0, 0.0, command.yaw_rate])
        if phase.mode == STAND:
            return TscReference(contact=phase.contact, com_position=self.stand_com, com_velocity=np.zeros(3),
                                com_acceleration=np.zeros(3), torso_rotation=torso, torso_angular_velocity=omega_ref,
                                joint_positions=self.nominal_joints,
                                wrench=static_wrenches(self.stand_com, state.sole, mass))
        stance = state.sole[phase.stance]
        # Linear inverted pendulum about the stance sole: the only horizontal CoM acceleration a
        # point foot allows; stepping, not the stance leg, regulates the horizontal motion.
        height = self.com_height
        acc = np.zeros(3)
        acc[:2] = GRAVITY / height * (state.com[:2] - stance[:2])
        com_pos = np.array([state.com[0], state.com[1], self._com_height_reference(state.com)])
        com_vel = np.array([state.com_velocity[0], state.com_velocity[1], 0.0])
        wrench = np.concatenate([mass * (acc + np.array([0.0, 0.0, GRAVITY])), np.zeros(3)])
        velocity_heading = np.array([command.forward, command.lateral]) + self.velocity_trim
        plan = self.stepping.plan(tick, phase, velocity_heading)
        self.step_target = plan.target
        sample = plan.sample
        if sample is not None:
            # The plan's CoM and wrench; the torso keeps its level reference: the plan starts from
            # the measured tilt, and tracking it would leave the tilt uncorrected by the TSC.
            com_pos, com_vel, acc, wrench = sample.com, sample.com_velocity, sample.com_acceleration, sample.wrench
        landing_yaw = self.yaw_ref + command.yaw_rate * phase.remaining
        target = self.swing_target = swing_target(self.lift_off, self.step_target, landing_yaw, self.terrain.plane,
                                                  phase.elapsed, phase.duration, self.gait_cfg.swing_height,
                                                  self.gait_cfg.descent_speed)
        return TscReference(contact=phase.contact, com_position=com_pos, com_velocity=com_vel, com_acceleration=acc,
                            torso_rotation=torso, torso_angular_velocity=omega_ref, joint_positions=self.nominal_joints,
                            wrench={phase.stance: wrench}, swing={phase.swing: target})

"""The robot's hardware, emulated in PyBullet: one object, driven one hardware tick at a time.

`Emulator.tick(command)` is what the drivers and sensors of the real robot do in one tick: take
the newest joint command (applied `latency_ticks` after it arrived, saturated at the actuator
limits, or damping when the watchdog has tripped), run the physics for one tick, and report
encoders and IMU with their noise. Ground truth is available separately (`ground_truth()`), never
in the sensor packet. It runs in-process (tests, the runtime's closed-loop tests) or behind the
Zenoh node (`stepmpc.sim.node`).

Timing. Sensor packet n is the state at hw_time n / tick_rate. A command with seq n that
arrives before tick n is simulated (in lockstep: the answer to packet n) is applied during tick
n + latency_ticks, i.e. from packet n + latency_ticks to packet n + latency_ticks + 1. Packet k
reports in `last_command_seq` and `joint_torque` the command and torque applied in the tick that
ended at k. Units SI; world frame x forward, y left, z up; joint vectors in
`RobotConfig.actuated_joint_names` order.

Command acceptance (`receive`). A command names, in its seq, the sensor packet it answers. The
drivers take it only if that packet has been sent (seq not after the newest packet out), is no
older than the watchdog timeout (an older answer would not have kept the watchdog fed), and is
newer than the last command taken; arming forgets the last one taken. Every refusal is counted
by reason in `refusals` ("future", "stale", "repeated", "invalid": the drivers cannot take it).

Faults (`[hardware.faults]`, off by default; `stepmpc.sim.faults`): the latency of each command
jitters, the IMU has a constant bias and scaled noise, the encoders an offset, the torque limits
a derating; `link_faults` is what the node (or the in-process hardware) passes packets and
commands through.
"""

from __future__ import annotations

import bisect
import collections
import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pybullet

from stepmpc.config import Config, ConfigError
from stepmpc.config.scenario import Scenario, load_scenario
from stepmpc.finite import all_finite
from stepmpc.hardware import scenario_velocity
from stepmpc.messages import (DriveMode, GroundTruth, JointCommand, OracleState, SensorPacket,
                              VelocityCommand)
from stepmpc.model import GRAVITY, SIDES, RobotModel

from .body import PybulletBody
from .faults import LatencyJitter, LinkFaults
from .rotor import emulator_robot
from .terrain import load_terrain


def _read_only(values) -> np.ndarray:
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


_GRAVITY_UP = _read_only([0.0, 0.0, GRAVITY])  # m/s^2, world: what an accelerometer at rest reads
_NO_PUSH = (_read_only([0.0, 0.0, 0.0]), -1, _read_only([0.0, 0.0, 0.0]))  # `Emulator._push_now`: no push acts


@dataclass(frozen=True)
class FallInfo:
    time: float  # s
    reason: str  # which threshold was crossed, with the value


def _quat_multiply(a, b) -> np.ndarray:
    """Hamilton product of quaternions xyzw (on Python floats: NumPy scalars cost ten times more
    for the same IEEE products and sums)."""
    ax, ay, az, aw = np.asarray(a, float).tolist()
    bx, by, bz, bw = np.asarray(b, float).tolist()
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def _cross(a, b) -> np.ndarray:
    """Cross product of two 3-vectors (numpy's np.cross costs ~30 us a call; this is per tick),
    on Python floats as `_quat_multiply`."""
    (ax, ay, az), (bx, by, bz) = np.asarray(a, float).tolist(), np.asarray(b, float).tolist()
    return np.array([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx])


def _small_rotation(rotvec: np.ndarray) -> np.ndarray:
    """Quaternion xyzw of a rotation vector, rad."""
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0])
    axis = rotvec / angle
    return np.concatenate([axis * math.sin(angle / 2), [math.cos(angle / 2)]])


class PhysicsState(NamedTuple):
    """PyBullet's state of the robot after a physics step, world frame: the base link frame's
    position (m) and rotation (base -> world), the base inertial frame's position (m) and
    velocity (m/s), the base frame origin's velocity (m/s) and the angular velocity (rad/s), the
    actuated joints' angles (rad) and rates (rad/s). A named tuple: two are made every tick."""

    base_position: np.ndarray
    base_rotation: np.ndarray
    base_com: np.ndarray
    base_com_velocity: np.ndarray
    base_velocity: np.ndarray
    base_angular_velocity: np.ndarray
    q: np.ndarray
    qd: np.ndarray


class Emulator:
    """The hardware emulator. `config` is `stepmpc.config.load_config()` (robot and hardware
    sections); `scenario` a `Scenario` or its name; `seed` fixes every noise source. A context
    manager: `with Emulator(config, "stand") as em:` closes it on leaving the block."""

    def __init__(self, config: Config, scenario: Scenario | str, seed: int = 0, gui: bool = False):
        self.robot = config.robot
        self.hw = config.hardware
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self._velocity_schedule = scenario_velocity(self.scenario)
        self.seed = seed
        links = {link.name for link in self.robot.links}
        for i, push in enumerate(self.scenario.pushes):
            if push.link not in links:
                raise ConfigError(f"scenario {self.scenario.name}", f"push[{i}].link",
                                  f"no link named {push.link!r} in the robot")
        self.model = RobotModel(self.robot)
        self.client = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        self.dt_physics = 1.0 / self.hw.physics_rate
        self.substeps = self.hw.physics_steps_per_tick
        limits = self.model.joint_limits()
        self.effort_limit = np.array([j["effort"] for j in limits])
        faults = self.hw.faults
        if faults.torque_limit_scale != 1.0:
            self.effort_limit = self.effort_limit * faults.torque_limit_scale
        self._negative_effort_limit = -self.effort_limit
        self.imu_noise = self.hw.imu if faults.imu_noise_scale == 1.0 else dataclasses.replace(
            self.hw.imu, **{name: getattr(self.hw.imu, name) * faults.imu_noise_scale
                            for name in ("gyro_std", "gyro_bias_walk", "accel_std", "accel_bias_walk",
                                         "orientation_std", "orientation_bias_walk")})
        self.encoder_offset = self._encoder_offset(faults.encoder_offset)
        self.velocity_limit = np.array([j["velocity"] for j in limits])
        # The standard deviations of each tick's draws, in their order, for one draw each (a
        # Generator call per vector cost some 2 us apiece): the biases' random walk (`_drift_biases`:
        # gyro, accelerometer, orientation), then the sensors' noise (`sensor_packet`: encoder
        # positions if noisy, velocities, gyro, accelerometer, orientation). `rng.normal(0, s, n)` is
        # 0 + s z for n standard normal draws z: `_gaussian` gives the same values in one call.
        imu, enc, n = self.imu_noise, self.hw.encoder, len(limits)
        root_dt = math.sqrt(self.hw.tick_period)
        self._bias_walk_std = np.repeat([imu.gyro_bias_walk * root_dt, imu.accel_bias_walk * root_dt,
                                         imu.orientation_bias_walk * root_dt], 3)
        self._sensor_noise_std = np.concatenate([np.full(n, enc.position_std) if enc.position_std else np.zeros(0),
                                                 np.full(n, enc.velocity_std),
                                                 np.repeat([imu.gyro_std, imu.accel_std, imu.orientation_std], 3)])
        self._build_world()
        self.reset()

    def _encoder_offset(self, offsets: dict[str, float]) -> np.ndarray | None:
        """The measured angles' constant offsets, rad, per actuated joint (None: none)."""
        names = list(self.robot.actuated_joint_names)
        for name in offsets:
            if name not in names:
                raise ConfigError("hardware", f"faults.encoder_offset.{name}",
                                  f"no actuated joint named {name!r} (joints: {', '.join(names)})")
        if not any(offsets.values()):
            return None
        return np.array([offsets.get(name, 0.0) for name in names])

    # ----------------------------------------------------------------- world
    def _build_world(self) -> None:
        c = self.client
        pybullet.resetSimulation(physicsClientId=c)
        pybullet.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=c)
        pybullet.setPhysicsEngineParameter(fixedTimeStep=self.dt_physics, numSubSteps=0,
                                           deterministicOverlappingPairs=1, physicsClientId=c)
        contact = self.hw.contact
        self.ground = load_terrain(self.scenario.terrain, c, contact.lateral_friction, contact.spinning_friction)
        # The rotors ride on their links in PyBullet (see sim/rotor.py); Pinocchio has armature.
        self.body = PybulletBody(emulator_robot(self.robot, self.hw.rotor_inertia), c)
        for index in self.body.link_index.values():
            # No link damping (light links go unstable with it); contact as the ground's.
            pybullet.changeDynamics(self.body.id, index, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                                    lateralFriction=contact.lateral_friction,
                                    spinningFriction=contact.spinning_friction, rollingFriction=0.0,
                                    restitution=0.0, physicsClientId=c)
        self.foot_index = {side: self.body.link_index[f"{side}_foot"] for side in SIDES}
        self.link_masses = np.array([self.body.link_mass(n) for n in self.body.link_index])
        self.link_indices = [i for i in self.body.link_index.values() if i >= 0]

    def _initial_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Base position and quaternion of the nominal stance on the scenario's terrain."""
        init = self.scenario.initial
        q = self.model.nominal_configuration.copy()
        yaw = init.yaw
        q[3:7] = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
        q[0:2] = init.base_xy
        q[2] = 0.0
        points = self.model.contact_points_in_world(q)
        gap = min(p[2] - float(self.scenario.terrain.height(p[0], p[1])) for p in points.values())
        q[2] = -gap + init.height_offset
        return q[:3], q[3:7]

    def reset(self) -> SensorPacket:
        """Back to the scenario's initial state, drives DISARMED (call `arm()`), noise re-seeded.
        Returns sensor packet 0."""
        self.rng = np.random.default_rng(self.seed)
        self.link_faults = LinkFaults(self.hw.faults, self.seed)
        self.latency = LatencyJitter(self.hw.latency_ticks, self.hw.faults.latency_jitter_ticks, self.seed)
        self.superseded_commands = 0  # jitter: commands due after a newer one acted, dropped
        position, quat = self._initial_pose()
        self.body.set_state(position, quat, self.robot.nominal_joint_vector())
        pybullet.resetBaseVelocity(self.body.id, list(self.scenario.initial.base_velocity), [0, 0, 0],
                                   physicsClientId=self.client)
        pybullet.setJointMotorControlArray(self.body.id, self.body.joint_ids, pybullet.VELOCITY_CONTROL,
                                           forces=[0.0] * len(self.body.joint_ids), physicsClientId=self.client)
        self.seq = 0
        self.drive_mode = DriveMode.DISARMED
        self.pending: list[tuple[int, JointCommand]] = []  # (tick it takes effect, command)
        self.active: JointCommand | None = None
        self.last_valid_tick = 0  # tick of the last valid command (or of arming)
        self.last_received_seq = -1
        self.watchdog_trips = 0
        self.refusals: collections.Counter[str] = collections.Counter()  # refused commands by reason
        self.applied_torque = np.zeros(len(self.body.joint_ids))
        self.push_force = np.zeros(3)
        self.push_point = np.zeros(3)
        self.gyro_bias = np.array(self.hw.faults.imu_gyro_bias, dtype=float)
        self.accel_bias = np.array(self.hw.faults.imu_accel_bias, dtype=float)
        self.orientation_bias = np.zeros(3)
        self.fall: FallInfo | None = None
        self._state: PhysicsState | None = None
        self.base_acceleration = np.zeros(3)
        return self.sensor_packet()

    def close(self) -> None:
        if self.client is not None and pybullet.isConnected(self.client):
            pybullet.disconnect(self.client)
        self.client = None

    # `with Emulator(...) as em:` disconnects from PyBullet on leaving the block, also on an error.
    def __enter__(self) -> Emulator:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    # ----------------------------------------------------------------- drivers
    @property
    def time(self) -> float:
        """Hardware time, s."""
        return self.seq * self.hw.tick_period

    @property
    def fallen(self) -> bool:
        return self.fall is not None

    @property
    def acceptance_window(self) -> int:
        """How many ticks old the packet a command answers may be: the watchdog timeout's."""
        return round(self.hw.watchdog_timeout * self.hw.tick_rate)

    def arm(self) -> None:
        """Enable the drives (the explicit re-arm after a watchdog trip); the watchdog restarts,
        and command acceptance forgets the last command taken."""
        self.drive_mode = DriveMode.ARMED
        self.last_valid_tick = self.seq
        self.last_received_seq = -1

    def damp(self) -> None:
        """Trip the watchdog now: the drives damp the joints until re-armed."""
        self.drive_mode = DriveMode.DAMPING
        self.watchdog_trips += 1
        self.active = None
        self.pending.clear()

    def disarm(self) -> None:
        """No torque until the next `arm()`."""
        self.drive_mode = DriveMode.DISARMED
        self.active = None
        self.pending.clear()

    def refusal(self, command: JointCommand, tick: int) -> str | None:
        """Why the drivers would refuse `command` arriving at tick `tick` (module docstring:
        the acceptance rules), or None when they take it."""
        if command.seq > tick:
            return "future"
        if command.seq < tick - self.acceptance_window:
            return "stale"
        if command.seq <= self.last_received_seq:
            return "repeated"
        arrays = (command.tau_ff, command.q_des, command.qd_des, command.kp, command.kd)
        n = len(self.body.joint_ids)
        if any(np.shape(a) != (n,) for a in arrays):
            return "invalid"
        values = np.concatenate(arrays)  # one check of all five (a command arrives every tick)
        if not all_finite(values) or (values[3 * n:] < 0).any():  # the gains kp, kd
            return "invalid"
        return None

    def receive(self, command: JointCommand, tick: int | None = None) -> str | None:
        """A command arrives at hardware tick `tick` (default: the current one; the newest
        sensor packet out is packet `tick`), before the next tick is simulated; it acts from tick
        `tick + latency_ticks`. Returns None when taken, else the reason it was refused (see
        `refusal`; counted in `refusals`)."""
        tick = self.seq if tick is None else tick
        reason = self.refusal(command, tick)
        if reason is not None:
            self.refusals[reason] += 1
            return reason
        self.last_received_seq = command.seq
        self.last_valid_tick = tick
        # In the order they come due (with latency jitter not that of arrival).
        bisect.insort(self.pending, (tick + self.latency.draw(), command), key=lambda due: due[0])
        return None

    def _update_drive(self) -> None:
        """Make the newest command due at this tick active; trip the watchdog on silence."""
        while self.pending and self.pending[0][0] <= self.seq:
            command = self.pending.pop(0)[1]
            if self.active is not None and command.seq < self.active.seq:
                self.superseded_commands += 1  # latency jitter: a newer command already acts
                continue
            self.active = command
        if self.drive_mode == DriveMode.ARMED:
            silence = (self.seq - self.last_valid_tick) * self.hw.tick_period
            if silence > self.hw.watchdog_timeout:
                self.damp()

    def _joint_torque(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """What the drivers apply now (their PD runs at the physics rate), N m, saturated."""
        if self.drive_mode == DriveMode.DAMPING:
            tau = -self.hw.damping_gain * qd
        elif self.drive_mode == DriveMode.DISARMED or self.active is None:
            return np.zeros_like(q)
        else:
            c = self.active
            tau = c.tau_ff + c.kp * (c.q_des - q) + c.kd * (c.qd_des - qd)
        tau = np.minimum(np.maximum(tau, self._negative_effort_limit), self.effort_limit)  # as np.clip
        # At the velocity limit the motor can only brake (back-EMF).
        over = np.abs(qd) >= self.velocity_limit
        if over.any():
            tau = np.where(over & (np.sign(tau) == np.sign(qd)), 0.0, tau)
        return tau

    # ----------------------------------------------------------------- physics
    def _physics_state(self) -> PhysicsState:
        """The robot's state after the latest physics step, read from PyBullet once per step (a
        tick reads it for the drivers, the fall check, the sensors and the ground truth)."""
        if self._state is None:
            c, body = self.client, self.body
            com, quat = pybullet.getBasePositionAndOrientation(body.id, physicsClientId=c)
            v_com, w = pybullet.getBaseVelocity(body.id, physicsClientId=c)
            pos, rot = body.base_frame(com, quat)
            com, v_com, w = np.array(com), np.array(v_com), np.array(w)
            joints = pybullet.getJointStates(body.id, body.joint_ids, physicsClientId=c)
            self._state = PhysicsState(base_position=pos, base_rotation=rot, base_com=com, base_com_velocity=v_com,
                                       base_velocity=v_com + _cross(w, pos - com), base_angular_velocity=w,
                                       q=np.array([j[0] for j in joints]), qd=np.array([j[1] for j in joints]))
        return self._state

    def _step_physics(self) -> None:
        pybullet.stepSimulation(physicsClientId=self.client)
        self._state = None

    def _push_now(self, t: float) -> tuple[np.ndarray, int, np.ndarray]:
        """The push acting at time t (s): force (N, world), link index, point (m, world)."""
        if not self.scenario.pushes:  # twice a tick: no arrays to make
            return _NO_PUSH
        for push in self.scenario.pushes:
            if push.start <= t + 1e-9 < push.start + push.duration - 1e-9:
                pos, rot = self.body.link_frame(push.link)
                return np.array(push.force, float), self.body.link_index[push.link], pos + rot @ np.array(push.point)
        return _NO_PUSH

    def fault_counts(self) -> dict[str, int]:
        """What the injected faults did so far: the link's (`LinkFaults.counts`) and the commands
        superseded under latency jitter."""
        return {**self.link_faults.counts(), "command_superseded": self.superseded_commands}

    def tick(self, command: JointCommand | None = None) -> SensorPacket:
        """One hardware tick: receive `command` (None: nothing arrived), apply the due command,
        step the physics 1 / tick_rate s, return the next sensor packet."""
        if command is not None:
            self.receive(command)
        self._update_drive()
        applied_seq = self.active.seq if (self.active is not None and self.drive_mode == DriveMode.ARMED) else -1
        for step in range(self.substeps):
            state = self._physics_state()
            tau = self._joint_torque(state.q, state.qd)
            pybullet.setJointMotorControlArray(self.body.id, self.body.joint_ids, pybullet.TORQUE_CONTROL,
                                               forces=tau.tolist(), physicsClientId=self.client)
            # External forces last one step: re-applied every physics step.
            t = self.time + step * self.dt_physics
            self.push_force, link, self.push_point = self._push_now(t)
            if self.push_force.any():
                pybullet.applyExternalForce(self.body.id, link, self.push_force.tolist(), self.push_point.tolist(),
                                            pybullet.WORLD_FRAME, physicsClientId=self.client)
            v_before = state.base_velocity
            self._step_physics()
        self.base_acceleration = (self._physics_state().base_velocity - v_before) / self.dt_physics
        self.applied_torque = tau
        self.applied_seq = applied_seq
        self.seq += 1
        self._drift_biases()
        self._check_fall()
        return self.sensor_packet()

    def _check_fall(self) -> None:
        if self.fall is not None:
            return
        state = self._physics_state()
        pos, rot = state.base_position, state.base_rotation
        height = pos[2] - float(self.scenario.terrain.height(pos[0], pos[1]))
        tilt = math.acos(max(-1.0, min(1.0, rot[2, 2])))
        limits = self.scenario.fall
        if height < limits.min_torso_height:
            self.fall = FallInfo(self.time, f"torso height {height:.3f} m < {limits.min_torso_height} m")
        elif tilt > limits.max_tilt:
            self.fall = FallInfo(self.time, f"torso tilt {tilt:.3f} rad > {limits.max_tilt} rad")

    # ----------------------------------------------------------------- sensors
    def _gaussian(self, std: np.ndarray) -> np.ndarray:
        """Zero-mean normal draws of standard deviations `std`: `rng.normal(0.0, std)`'s values
        (0 + std z, z standard normal, in order), without its per-element broadcasting."""
        return self.rng.standard_normal(len(std)) * std + 0.0

    def _drift_biases(self) -> None:
        walk = self._gaussian(self._bias_walk_std)  # gyro, accelerometer, orientation: 3 each
        self.gyro_bias += walk[0:3]
        self.accel_bias += walk[3:6]
        self.orientation_bias += walk[6:9]

    def sensor_packet(self) -> SensorPacket:
        """Encoders and IMU now, with the configured noise (draws from the seeded generator)."""
        enc = self.hw.encoder
        state = self._physics_state()
        q, qd, rot = state.q, state.qd, state.base_rotation
        # One draw for all the noise, in the order of `_sensor_noise_std`.
        noise = self._gaussian(self._sensor_noise_std)
        n = 0 if not enc.position_std else len(q)
        q_meas = q + noise[:n] if n else q.copy()
        if self.encoder_offset is not None:
            q_meas += self.encoder_offset
        if enc.position_resolution > 0.0:
            q_meas = np.round(q_meas / enc.position_resolution) * enc.position_resolution
        gyro_noise, accel_noise, orientation_noise = noise[n + len(qd):].reshape(3, 3)
        qd_meas = qd + noise[n:n + len(qd)]
        quat = np.array(self.body._quat_from_matrix(rot))
        gyro = rot.T @ state.base_angular_velocity + self.gyro_bias + gyro_noise
        specific_force = rot.T @ (self.base_acceleration + _GRAVITY_UP)
        accel = specific_force + self.accel_bias + accel_noise
        error = self.orientation_bias + orientation_noise
        imu_quat = _quat_multiply(quat, _small_rotation(error))
        return SensorPacket(seq=self.seq, hw_time=self.time, drive_mode=int(self.drive_mode),
                            last_command_seq=getattr(self, "applied_seq", -1), joint_position=q_meas,
                            joint_velocity=qd_meas, joint_torque=self.applied_torque.copy(),
                            imu_quat_xyzw=imu_quat, imu_angular_velocity=gyro, imu_linear_acceleration=accel)

    def oracle_state(self) -> OracleState:
        """The base state with the configured Gaussian noise (oracle mode only)."""
        o, rng, gt = self.hw.oracle, self.rng, self.ground_truth()
        quat = _quat_multiply(gt.base_quat_xyzw, _small_rotation(rng.normal(0.0, o.orientation_std, 3)))
        return OracleState(seq=gt.seq, hw_time=gt.hw_time,
                           base_position=gt.base_position + rng.normal(0.0, o.position_std, 3),
                           base_quat_xyzw=quat,
                           base_linear_velocity=gt.base_linear_velocity + rng.normal(0.0, o.velocity_std, 3),
                           base_angular_velocity=gt.base_angular_velocity + rng.normal(0.0, o.angular_velocity_std, 3))

    def velocity_command(self) -> VelocityCommand:
        """The scenario's velocity command for the controller at the current time, holding from
        the current tick (its seq)."""
        return dataclasses.replace(self._velocity_schedule(self.time), seq=self.seq)

    # ----------------------------------------------------------------- ground truth
    def ground_truth(self) -> GroundTruth:
        """The true state now (tools only)."""
        c = self.client
        state = self._physics_state()
        pos, rot = state.base_position, state.base_rotation
        v, w, q, qd = state.base_velocity, state.base_angular_velocity, state.q.copy(), state.qd.copy()
        states = pybullet.getLinkStates(self.body.id, self.link_indices, computeLinkVelocity=1,
                                        physicsClientId=c)
        coms = np.array([state.base_com] + [s[0] for s in states])
        vels = np.array([state.base_com_velocity] + [s[6] for s in states])
        m = self.link_masses
        contact = np.zeros(2)
        wrench = np.zeros((2, 6))
        for i, side in enumerate(SIDES):
            sole = self.body.link_frame(f"{side}_foot")
            sole_point = sole[0] + sole[1] @ self.robot.foot.sole_point()
            for cp in pybullet.getContactPoints(self.body.id, self.ground, self.foot_index[side], -1,
                                                physicsClientId=c):
                # Contact normal points from the ground (B) to the foot (A); forces act on the foot.
                f = (cp[9] * np.array(cp[7]) + cp[10] * np.array(cp[11]) + cp[12] * np.array(cp[13]))
                contact[i] = 1.0
                wrench[i, :3] += f
                wrench[i, 3:] += _cross(np.array(cp[5]) - sole_point, f)
        return GroundTruth(
            seq=self.seq, hw_time=self.time, base_position=pos, base_quat_xyzw=np.array(self.body._quat_from_matrix(rot)),
            base_linear_velocity=v, base_angular_velocity=w, base_linear_acceleration=self.base_acceleration.copy(),
            com_position=m @ coms / m.sum(), com_velocity=m @ vels / m.sum(), joint_position=q, joint_velocity=qd,
            contact=contact, foot_wrench=wrench, push_force=self.push_force.copy(), push_point=self.push_point.copy(),
            imu_gyro_bias=self.gyro_bias.copy(), imu_accel_bias=self.accel_bias.copy(),
            imu_orientation_bias=self.orientation_bias.copy())

"""The controller: a pure function of packets, `step(sensor, command) -> JointCommand`.

Each hardware tick it accepts or rejects the sensor packet, estimates the state (`estimator`) and
the terrain (`terrain`), takes the gait frequency factor K (`agf`), and then delegates: the gait
supervisor (`supervisor`) advances the stand/walk transitions over the gait schedule (`gait`);
walking, the stepping strategy (`strategy`: capture point, bounded or not; `lmpc_stepping`: the
LMPC), chosen once by name at construction, gives the step target and, the LMPC, a plan sample;
the reference builder (`references`) turns these into the task-space QP's references with the
swing trajectory (`swing`), and the QP gives the torques: `tsc` in Python, or the same QP as
generated C (`tsc_generated`), as `[tsc] implementation` says. No I/O and no clock in the logic:
time is the packets' hardware time (the wall clock only times the QPs for `counters`). With
`lmpc_thread` the LMPC solves on a worker thread (`lmpc_worker`), as on the robot, and its plan is
adopted when it arrives: for realtime runs; without it (the default) the LMPC solves inside the
tick and a run is a deterministic function of its packets. Units SI; world frame x forward, y
left, z up.

Terrain. The controller is not given the terrain: `terrain.TerrainEstimator` takes the tangent
plane under each new stance foot once it has settled (Ding et al. 2022, sec. IV-C), and that plane
is the terrain for what follows: the LMPC's plane of eq. (9) for the new steps, the height of the
capture-point step, the swing foot's landing height and pitch, the swing foot's height above the
ground for touchdown detection, and the CoM height reference (the nominal height above the plane
under the CoM). The torso's reference stays level, as the paper's.

Faults. A packet whose seq is not newer than the last one, or that carries non-finite values or
wrong sizes, is not used: the previous command is returned and `counters.rejected_packets`
counts it. A TSC QP that fails or does not converge is solved again without its torque rows
(`tsc.infeasible_fallback`, "relax_torque_limits"; counted in `counters.qp_relaxed`), the
torques clipped to the effort limits; one that still fails, or every one with "hold", is counted
(`counters.qp_failures`) and the previous torques are sent again. An LMPC solve that is not usable is counted
(`counters.lmpc_failures`) and the previous plan is read further along in time.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from stepmpc.config import Config
from stepmpc.finite import all_finite
from stepmpc.messages import JointCommand, SensorPacket, VelocityCommand
from stepmpc.model import RobotModel, yaw_of

from .agf import AdaptiveGaitFrequency
from .counters import ControllerCounters
from .estimator import EstimatedState, StateEstimator
from .gait import STAND, GaitScheduler
from .geometry import StanceGeometry
from .lmpc_stepping import LmpcStepping
from .references import ReferenceBuilder
from .stepping import STRATEGIES
from .strategy import CapturePointStepping, SteppingStrategy, StrategySetup
from .supervisor import GaitSupervisor
from .terrain import TerrainEstimator
from .tick import Tick
from .tsc import TaskSpaceController
from .tsc_generated import GeneratedTsc

# The stepping strategies by name (the names are `stepping.STRATEGIES`, for the command lines).
STEPPING = {"lmpc": LmpcStepping.build, "cp-unbounded": CapturePointStepping.unbounded,
            "cp-bounded": CapturePointStepping.bounded}


class Controller:
    """The walking controller. `config` needs the robot, tsc, estimator and gait sections;
    `strategy` is one of STRATEGIES; `lmpc_library`, `tsc_library`: the generated LMPC's and
    TSC's shared libraries (default: the ones built from the current generated tree, see
    `stepmpc.lmpc_library`; the TSC's is loaded only with `[tsc] implementation = "generated"`)."""

    def __init__(self, config: Config, strategy: str = "cp-bounded", lmpc_thread: bool = False,
                 lmpc_library: Path | None = None, tsc_library: Path | None = None):
        if strategy not in STEPPING:
            raise ValueError(f"unknown stepping strategy {strategy!r} (known: {', '.join(STRATEGIES)})")
        self.strategy = strategy
        self.model = RobotModel(config.robot)
        self.tsc_cfg = config.tsc
        self.estimator = StateEstimator(self.model, config.estimator)
        self.terrain = TerrainEstimator(config.estimator.terrain_settle_time, config.estimator.terrain_max_slope)
        self.gait = GaitScheduler(config.gait)
        self.agf = AdaptiveGaitFrequency(config.gait.adaptive_frequency)
        self.tsc: TaskSpaceController | GeneratedTsc = (
            GeneratedTsc(self.model, config.tsc, tsc_library) if config.tsc.implementation == "generated"
            else TaskSpaceController(self.model, config.tsc))
        self.counters = ControllerCounters()
        geometry = StanceGeometry.of(self.model, config.robot.foot)
        self.stepping: SteppingStrategy = STEPPING[strategy](
            StrategySetup(config, self.model, geometry, self.gait, self.counters, lmpc_thread, lmpc_library))
        self.supervisor = GaitSupervisor(config.gait, config.robot.foot, geometry, self.gait, self.counters,
                                         self.stepping.new_walking_sequence)
        self.references = ReferenceBuilder(self.model, geometry, config.gait)
        self.k = 1.0
        self._last_seq: int | None = None
        self._last_time = 0.0
        self._last_command: JointCommand | None = None
        self._last_tau = np.zeros(self.model.n_joints)
        n = self.model.n_joints
        self._packet_shapes = ((n,), (n,), (4,), (3,), (3,))  # joints, joints, quaternion, IMU rates
        self._zeros = np.zeros(n)  # the command's q_des and kp: torque and damping only
        self._kd = np.full(n, self.tsc_cfg.joint_kd)
        self.yaw_ref: float | None = None  # heading reference, rad from world x: the commanded yaw rate integrated
        self.step_target: np.ndarray | None = None  # the swing sole's landing point of the last walking tick, m
        self.state: EstimatedState | None = None

    @property
    def stand_com(self) -> np.ndarray | None:
        """The standing CoM reference (m, world), None while walking."""
        return self.supervisor.stand_com

    def close(self) -> None:
        """Stop the stepping strategy's threads, if any."""
        self.stepping.close()

    # ----------------------------------------------------------------- packets
    def _acceptable(self, sensor: SensorPacket) -> bool:
        if self._last_seq is not None and sensor.seq <= self._last_seq:
            return False
        values = joints, joint_velocity, quat, rates, acceleration = (
            np.asarray(sensor.joint_position), np.asarray(sensor.joint_velocity), np.asarray(sensor.imu_quat_xyzw),
            np.asarray(sensor.imu_angular_velocity), np.asarray(sensor.imu_linear_acceleration))
        if (joints.shape, joint_velocity.shape, quat.shape, rates.shape, acceleration.shape) != self._packet_shapes:
            return False
        # One finiteness check over all the fields rather than one per field.
        if not (math.isfinite(sensor.hw_time) and all_finite(np.concatenate(values))):
            return False
        return math.sqrt(quat.dot(quat)) > 0.5  # its norm, as np.linalg.norm takes it

    def step(self, sensor: SensorPacket, command: VelocityCommand) -> JointCommand:
        """One control tick: the joint command answering `sensor` under velocity `command`."""
        self.stepping.after_step()  # the last tick's, if its caller did not run it (the estimator's: in update)
        if not self._acceptable(sensor):
            self.counters.rejected_packets += 1
            return self._last_command if self._last_command is not None else self._hold(sensor.seq)
        dt = 0.0 if self._last_seq is None else min(max(sensor.hw_time - self._last_time, 0.0), 0.05)
        self._last_seq, self._last_time = sensor.seq, sensor.hw_time
        contact = self.gait.contact
        state = self.estimator.update(sensor, contact, dt)
        self.state = state
        self.terrain.update(sensor.hw_time, contact, state.sole, state.sole_rotation)
        if self.yaw_ref is None:
            self.yaw_ref = float(yaw_of(state.rotation))
        self.yaw_ref += command.yaw_rate * dt
        k = self.k = self._gait_frequency(dt, state)
        tick = Tick(sensor.hw_time, dt, k, state, command, self.yaw_ref, self.terrain.plane)
        phase = self.supervisor.update(tick, self.references.swing_target)
        if phase.mode == STAND:
            ref = self.references.standing(tick, phase, self.supervisor.stand_com)
        else:
            plan = self.stepping.plan(tick, phase, self.supervisor.stride_velocity(command))
            self.step_target = plan.target
            ref = self.references.walking(tick, phase, plan, self.supervisor.lift_off,
                                          recovering=self.supervisor.recovering(command))
        start = time.perf_counter_ns()
        result = self.tsc.solve(state.q, state.v, ref)
        self.counters.tsc_us.append((time.perf_counter_ns() - start) * 1e-3)
        if result.ok:
            self._last_tau = result.tau
            self.counters.qp_relaxed += result.relaxed
            qd_des = state.v[6:] + result.qdd[6:] * dt
        else:
            self.counters.qp_failures += 1
            qd_des = state.v[6:]
        # A command is a value (the hardware may queue it): its own arrays, copies of the constant ones.
        self._last_command = JointCommand(seq=sensor.seq, tau_ff=self._last_tau.copy(), q_des=self._zeros.copy(),
                                          qd_des=qd_des, kp=self._zeros.copy(), kd=self._kd.copy())
        return self._last_command

    def after_step(self) -> None:
        """The tick's work that its command does not wait for, for the caller to run once the
        command is out (the node does): the LMPC's re-plan on the worker thread (built and handed
        over, `lmpc_stepping`) and the estimator's covariance update. `step` first runs whatever of
        it is left, so calling this is optional and changes no result."""
        self.stepping.after_step()
        self.estimator.complete()

    def _hold(self, seq: int) -> JointCommand:
        n = self.model.n_joints
        return JointCommand(seq=seq, tau_ff=np.zeros(n), q_des=np.zeros(n), qd_des=np.zeros(n), kp=np.zeros(n),
                            kd=np.zeros(n))

    def _gait_frequency(self, dt: float, state: EstimatedState) -> float:
        """K of eq. (15) from the IMU's acceleration (gravity removed) and the centroidal angular
        momentum, both as the estimator has them."""
        return self.agf.update(dt, state.base_acceleration, state.angular_momentum)

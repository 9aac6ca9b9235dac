"""The task-space QP's references for a tick (Ding et al. 2022, eq. (14)): standing or walking.

Standing: the CoM at the supervisor's standing target, at rest, the weight shared by both feet.
Walking: the stepping strategy's plan sample when it has one (CoM, velocity, acceleration and
stance wrench), its height capped at `gait.com_height_cap` (`recovery_com_height_cap` in the
first steps of a push recovery from standing) above the nominal height over the terrain plane, else the
linear inverted pendulum about the stance sole; the swing foot on its trajectory from lift-off
to the step target. The torso's reference stays level at the heading
reference in both. Units SI; world frame x forward, y left, z up.
"""

from __future__ import annotations

import numpy as np

from stepmpc.config.gait import GaitConfig
from stepmpc.model import GRAVITY, RobotModel

from .gait import GaitPhase
from .geometry import StanceGeometry
from .strategy import StepPlan
from .swing import swing_target, yaw_rotation
from .tick import Tick
from .tsc import FootTarget, TscReference, static_wrenches


class ReferenceBuilder:
    """Builds each tick's `TscReference`; keeps the swing foot's target of the last walking tick."""

    def __init__(self, model: RobotModel, geometry: StanceGeometry, gait_cfg: GaitConfig):
        self.mass = model.total_mass  # kg
        self.nominal_joints = model.nominal_configuration[7:].copy()  # rad
        self.geometry = geometry
        self.gait_cfg = gait_cfg
        self.swing_target: FootTarget | None = None  # the swing foot's target of the last walking tick

    def standing(self, tick: Tick, phase: GaitPhase, com: np.ndarray) -> TscReference:
        """Double support holding the CoM at `com` (m, world)."""
        return TscReference(contact=phase.contact, com_position=com, com_velocity=np.zeros(3),
                            com_acceleration=np.zeros(3), torso_rotation=yaw_rotation(tick.yaw_ref),
                            torso_angular_velocity=self._torso_angular_velocity(tick),
                            joint_positions=self.nominal_joints, wrench=static_wrenches(com, tick.state.sole, self.mass))

    def walking(self, tick: Tick, phase: GaitPhase, plan: StepPlan, lift_off: np.ndarray,
                recovering: bool = False) -> TscReference:
        """Single support on phase.stance; the swing foot from `lift_off` (m, world) to plan.target;
        `recovering`: the first steps of a push recovery from standing (`GaitSupervisor.recovering`),
        where the height cap is `recovery_com_height_cap`."""
        state = tick.state
        torso = yaw_rotation(tick.yaw_ref)
        omega_ref = self._torso_angular_velocity(tick)
        sample = plan.sample
        if sample is not None:
            # The plan's CoM and wrench; the torso keeps its level reference: the plan starts from
            # the measured tilt, and tracking it would leave the tilt uncorrected by the TSC.
            com_pos, com_vel, acc, wrench = sample.com, sample.com_velocity, sample.com_acceleration, sample.wrench
            cap = min(self.gait_cfg.com_height_cap, self.gait_cfg.recovery_com_height_cap) if recovering \
                else self.gait_cfg.com_height_cap
            top = self.geometry.com_height_over(tick.plane, state.com) + cap
            if com_pos[2] > top:  # capped: the plan's climb is not followed (config/gait.toml)
                com_pos = np.array([com_pos[0], com_pos[1], top])
                com_vel = np.array([com_vel[0], com_vel[1], min(com_vel[2], 0.0)])
                acc = np.array([acc[0], acc[1], min(acc[2], 0.0)])
        else:
            # Linear inverted pendulum about the stance sole: the only horizontal CoM acceleration a
            # point foot allows; stepping, not the stance leg, regulates the horizontal motion.
            stance = state.sole[phase.stance]
            height = self.geometry.com_height
            acc = np.zeros(3)
            acc[:2] = GRAVITY / height * (state.com[:2] - stance[:2])
            com_pos = np.array([state.com[0], state.com[1], self.geometry.com_height_over(tick.plane, state.com)])
            com_vel = np.array([state.com_velocity[0], state.com_velocity[1], 0.0])
            wrench = np.concatenate([self.mass * (acc + np.array([0.0, 0.0, GRAVITY])), np.zeros(3)])
        landing_yaw = tick.yaw_ref + tick.command.yaw_rate * phase.remaining
        target = self.swing_target = swing_target(lift_off, plan.target, landing_yaw, tick.plane, phase.elapsed,
                                                  phase.duration, self.gait_cfg.swing_height,
                                                  self.gait_cfg.descent_speed)
        return TscReference(contact=phase.contact, com_position=com_pos, com_velocity=com_vel, com_acceleration=acc,
                            torso_rotation=torso, torso_angular_velocity=omega_ref, joint_positions=self.nominal_joints,
                            wrench={phase.stance: wrench}, swing={phase.swing: target})

    @staticmethod
    def _torso_angular_velocity(tick: Tick) -> np.ndarray:
        """The commanded yaw rate about world z, rad/s."""
        return np.array([0.0, 0.0, tick.command.yaw_rate])

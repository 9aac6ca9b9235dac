"""The gait supervisor: when the robot stands, walks or steps to recover, and the stride's trim.

Standing, it holds the CoM over the middle of both feet's support; a velocity command starts
walking after a weight shift over the first stance foot (in double support, until the capture
point reaches the periodic gait's lift-off offset); a capture point outside the feet's support (a
push) starts a short reactive step at once. Walking, it advances the gait schedule to each
touchdown and comes to stand at one when standing can hold the robot; with `capture_timed_steps`
each step is timed, as the reactive step is, by where the capture point runs (a departure from the
paper's stance_duration / K). At each touchdown the mean CoM velocity over the stride just ended
trims the stride's velocity command. Units SI; world frame
x forward, y left, z up; offsets and velocities in the heading frame (the heading reference's yaw).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from stepmpc.config.gait import GaitConfig
from stepmpc.config.robot import Foot
from stepmpc.messages import VelocityCommand
from stepmpc.model import GRAVITY, SIDES

from .counters import ControllerCounters
from .estimator import EstimatedState
from .gait import STAND, WALK, GaitPhase, GaitScheduler
from .geometry import StanceGeometry
from .stepping import capture_point, heading_matrix
from .terrain import TerrainPlane
from .tick import Tick
from .tsc import FootTarget

TURN_RADIUS = 0.3  # m: a yaw-rate command counts as walking when yaw_rate * this exceeds the threshold
REACTIVE_TIMING_STEP = 0.005  # s: the reactive step's durations tried, longest first


class GaitSupervisor:
    """Drives `gait` from the estimate and the command; counts touchdowns in `counters`;
    `on_walking_started` is called when a walking sequence starts from standing."""

    def __init__(self, cfg: GaitConfig, foot: Foot, geometry: StanceGeometry, gait: GaitScheduler,
                 counters: ControllerCounters, on_walking_started: Callable[[], None]):
        self.cfg = cfg
        self.foot = foot
        self.geometry = geometry
        self.gait = gait
        self.counters = counters
        self._on_walking_started = on_walking_started
        self.stand_com: np.ndarray | None = None  # standing CoM reference, m, world
        self.velocity_trim = np.zeros(2)  # heading frame, m/s: integral of the stepping's velocity error
        self._touchdowns: list[tuple[float, np.ndarray]] = []  # time and CoM at the last touchdowns
        self.shift_side: str | None = None  # the foot to lift once the stand-to-walk weight shift is done
        self.lift_off: np.ndarray | None = None  # the swing sole where its swing began, m, world

    def stride_velocity(self, command: VelocityCommand) -> np.ndarray:
        """The (forward, lateral) velocity the stepping is asked for, heading frame, m/s: the
        command plus the trim."""
        return np.array([command.forward, command.lateral]) + self.velocity_trim

    def update(self, tick: Tick, swing_target: FootTarget | None) -> GaitPhase:
        """Advance the transitions by one tick; `swing_target` the swing foot's target of the last
        walking tick (None before the first). Returns the gait phase the tick's references follow."""
        gait, state, command, k = self.gait, tick.state, tick.command, tick.k
        if gait.mode == STAND:
            side = self._capture_outside_feet(state, tick.yaw_ref)
            if side is not None:  # pushed: step at once, a short reactive step
                self._start_walking(side, k, state, self._reactive_step_duration(side, k, state, tick.yaw_ref))
            elif self.walk_requested(command):
                self._shift_then_walk(tick)
            elif self.shift_side is not None:  # the request went away during the weight shift
                self.shift_side = None
                self.stand_com = None
        else:
            swing = gait.swing
            # Walk-to-stand at a touchdown once standing can hold the robot: no command, and the
            # capture point inside the support of both feet (with the landing foot down); and the
            # feet side by side, as a standing start has them: standing keeps the feet where they
            # landed, and a push from a staggered stance was lost (steps in place until then).
            want_stop = (not self.walk_requested(command)
                         and np.linalg.norm(state.com_velocity[:2]) < self.cfg.rest_speed
                         and self._capture_outside_feet(state, tick.yaw_ref) is None
                         and self._stagger(state, tick.yaw_ref) <= self.cfg.stop_stagger)
            height = tick.plane.height_above(state.sole[swing])
            if gait.advance(tick.dt, k, height, want_stop, self._blocked(swing, state, swing_target)):
                self.counters.touchdowns += 1
                self._trim_velocity(tick)
                if gait.mode == WALK:
                    self.lift_off = state.sole[gait.phase().swing].copy()
                    if self.cfg.capture_timed_steps:  # else the paper's stance_duration / K
                        gait.duration = self.capture_timed_duration(
                            gait.phase().swing, state, tick.yaw_ref, gait.duration,
                            min(self.cfg.reactive_step_min_duration, gait.duration), sagittal=False)
                else:
                    self.stand_com = None
        if gait.mode == STAND and self.stand_com is None:
            self.stand_com = self._standing_com(state, tick.yaw_ref, tick.plane)
        return gait.phase()

    def walk_requested(self, command: VelocityCommand) -> bool:
        """Whether `command` asks for motion (else standing, or stepping to recover from a push)."""
        threshold = self.cfg.walk_speed_threshold
        return max(abs(command.forward), abs(command.lateral), abs(command.yaw_rate) * TURN_RADIUS) > threshold

    def recovering(self, command: VelocityCommand) -> bool:
        """Whether the walking step now is one of the first `recovery_com_height_steps` of a push
        recovery from standing (stepping with no walking command), whose CoM height the TSC caps
        at `recovery_com_height_cap` (`references`)."""
        return (self.gait.mode == WALK and self.gait.steps < self.cfg.recovery_com_height_steps
                and not self.walk_requested(command))

    def _capture_outside_feet(self, state: EstimatedState, yaw_ref: float) -> str | None:
        """The side to step with if the capture point has left the feet's support (heading
        frame box over both line feet, widened by the margin), else None."""
        foot = self.foot
        height = max(state.com[2] - 0.5 * (state.sole["left"][2] + state.sole["right"][2]), 0.2)
        xi = capture_point(state.com, state.com_velocity, height)
        rot = heading_matrix(yaw_ref)
        soles = {side: rot.T @ state.sole[side][:2] for side in SIDES}
        local = rot.T @ xi
        margin = self.cfg.capture_margin
        x_lo = min(s[0] for s in soles.values()) - foot.heel_length - margin
        x_hi = max(s[0] for s in soles.values()) + foot.toe_length + margin
        y_lo, y_hi = soles["right"][1] - margin, soles["left"][1] + margin
        if x_lo <= local[0] <= x_hi and y_lo <= local[1] <= y_hi:
            return None
        return "left" if local[1] >= 0.5 * (soles["left"][1] + soles["right"][1]) else "right"

    def _stagger(self, state: EstimatedState, yaw_ref: float) -> float:
        """How far one sole stands ahead of the other along the heading (m)."""
        return abs(float((heading_matrix(yaw_ref).T @ (state.sole["left"][:2] - state.sole["right"][:2]))[0]))

    def _blocked(self, swing: str, state: EstimatedState, swing_target: FootTarget | None) -> bool:
        """Whether the swing foot is held up: more than touchdown_height above last tick's swing
        target and descending slower than touchdown_stall_speed (a crest above the estimated plane)."""
        if swing_target is None:
            return False
        above = state.sole[swing][2] - swing_target.position[2]
        return bool(above > self.cfg.touchdown_height
                    and state.sole_velocity[swing][2] > -self.cfg.touchdown_stall_speed)

    def _trim_velocity(self, tick: Tick) -> None:
        """At a touchdown: the mean CoM velocity over the stride just ended (two steps, so that the
        sideways sway cancels) against the command, integrated into the stride command (the LIPM's
        stride offsets are only a model of the robot)."""
        state, command = tick.state, tick.command
        self._touchdowns = self._touchdowns[-2:] + [(tick.time, state.com[:2].copy())]
        if not self.walk_requested(command):  # recovering from a push: the stepping, not a trim
            self.velocity_trim[:] = 0.0
            return
        if len(self._touchdowns) == 3 and self._touchdowns[2][0] > self._touchdowns[0][0]:
            (t0, p0), _, (t1, p1) = self._touchdowns
            mean_x, mean_y = (heading_matrix(tick.yaw_ref).T @ ((p1 - p0) / (t1 - t0))).tolist()
            # The 2-vectors in Python floats: the same operations as numpy's elementwise ones
            # (error = command - mean, clip(trim + gain error, -limit, limit)), without their
            # wrappers (np.clip's above all) at each touchdown.
            error = (command.forward - mean_x, command.lateral - mean_y)
            if max(abs(error[0]), abs(error[1])) > self.cfg.velocity_trim_error_max:
                return  # a disturbance (a push), not the model error the trim is for
            limit, gain = self.cfg.velocity_trim_max, self.cfg.velocity_trim_gain
            self.velocity_trim = np.array([min(max(trim + gain * e, -limit), limit)
                                           for trim, e in zip(self.velocity_trim.tolist(), error)])

    def _reactive_step_duration(self, swing: str, k: float, state: EstimatedState, yaw_ref: float) -> float:
        """How long the step forced by a push from standing lasts (s): see `capture_timed_duration`,
        between reactive_step_min_duration / K and reactive_step_duration / K."""
        cfg = self.cfg
        return self.capture_timed_duration(swing, state, yaw_ref, cfg.reactive_step_duration / k,
                                           cfg.reactive_step_min_duration / k)

    def capture_timed_duration(self, swing: str, state: EstimatedState, yaw_ref: float,
                               longest: float, shortest: float, sagittal: bool = True) -> float:
        """The longest step duration in [shortest, longest] (s) for which the capture point stays
        catchable, else `shortest`. Standing on the other foot c, the capture point runs away from
        it as xi(T) - c = (xi - c) exp(omega T) (3D LIPM). With d = xi_y - c_y toward the swing
        foot's side (heading frame) and growth g = exp(omega T):
        - the capture-point step, which lands the periodic gait's offset w / (g + 1) beyond it
          sideways (`stepping.capture_point_step`), within reach: d g + w / (g + 1) <= lateral_max,
          and, if `sagittal`, |xi_x - c_x| g <= forward. A longer step needs a longer reach;
        - the capture point not beyond the stance foot's outer edge: d g >= -capture_margin. There
          (a sideways push toward the stance foot) it runs outward where the swing foot cannot
          follow without crossing, and only the next step, of the outer foot again, can catch it:
          the sooner the better.
        Walking steps are timed by the lateral terms only (`capture_timed_steps`): forward, a
        shorter step after a push lost more than it caught (walking pushes of 28 N s)."""
        limit, geometry = self.cfg.stride_limit, self.geometry
        stance = state.sole["right" if swing == "left" else "left"]
        omega = math.sqrt(GRAVITY / geometry.com_height)
        xi = capture_point(state.com, state.com_velocity, geometry.com_height)
        # Python floats from here (numpy's scalars give the same values, each operation slower)
        forward, sideways = (heading_matrix(yaw_ref).T @ (xi - stance[:2])).tolist()  # away from the stance, m
        toward_swing = sideways if swing == "left" else -sideways
        for duration in np.arange(longest, shortest, -REACTIVE_TIMING_STEP).tolist():
            growth = math.exp(omega * duration)
            lateral = toward_swing * growth + geometry.step_width / (growth + 1.0)
            if ((not sagittal or abs(forward) * growth <= limit.forward)
                    and toward_swing * growth >= -self.cfg.capture_margin and lateral <= limit.lateral_max):
                return duration
        return shortest

    def _start_walking(self, side: str, k: float, state: EstimatedState, duration: float | None = None) -> None:
        """Lift `side` now: a step of `duration` s (a reactive step), or of the gait's."""
        self._touchdowns = []
        self.velocity_trim[:] = 0.0
        self._on_walking_started()
        self.gait.start_walking(side, k, duration)
        self.lift_off = state.sole[side].copy()
        self.shift_side = None

    def _periodic_offset(self, k: float) -> float:
        """How far inside the stance foot the capture point sits at lift-off in the periodic
        alternating gait of the nominal width (3D LIPM, point foot): w / (exp(omega T) + 1), m."""
        omega = math.sqrt(GRAVITY / self.geometry.com_height)
        return self.geometry.step_width / (math.exp(omega * self.cfg.stance_duration / k) + 1.0)

    def _shift_then_walk(self, tick: Tick) -> None:
        """Stand-to-walk: in double support move the CoM over the first stance foot until the
        capture point reaches the periodic gait's lift-off offset, then lift the other foot."""
        state, k = tick.state, tick.k
        if self.shift_side is None:
            self.shift_side = "right" if tick.command.lateral < 0 else "left"
        stance = "right" if self.shift_side == "left" else "left"
        rot = heading_matrix(tick.yaw_ref)
        inward = -1.0 if stance == "left" else 1.0  # from the stance foot toward the middle, heading y
        offset = self._periodic_offset(k)
        target = state.sole[stance][:2] + rot @ np.array([self.geometry.support_centre, inward * offset])
        self.stand_com = np.array([target[0], target[1], self.geometry.com_height_over(tick.plane, target)])
        xi = rot.T @ (capture_point(state.com, state.com_velocity, self.geometry.com_height) - state.sole[stance][:2])
        if inward * xi[1] <= offset + self.cfg.capture_margin:
            self._start_walking(self.shift_side, k, state)
            self.stand_com = None

    def _standing_com(self, state: EstimatedState, yaw_ref: float, plane: TerrainPlane) -> np.ndarray:
        """CoM target over the middle of both feet's support, at the nominal height above the terrain."""
        mid = 0.5 * (state.sole["left"] + state.sole["right"])
        xy = mid[:2] + heading_matrix(yaw_ref) @ np.array([self.geometry.support_centre, 0.0])
        return np.array([xy[0], xy[1], self.geometry.com_height_over(plane, xy)])

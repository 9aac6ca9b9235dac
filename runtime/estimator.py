"""State estimation from the control channel only: encoders and the torso IMU.

- Torso orientation and angular velocity: the IMU (its frame is the torso frame).
- Joint velocities: the encoders' velocities through a first-order low-pass filter.
- Base position and velocity: a linear Kalman filter in the world frame, as MIT Cheetah's
  position-velocity estimator: state [p_base, v_base, p_left_sole, p_right_sole] (12), the IMU
  acceleration (rotated into the world, gravity removed) as input, and per stance foot the leg
  kinematics as measurement: p_sole - p_base = R r(q) and 0 = v_base + omega x R r + R J(q) qd
  (the sole point does not move while in stance). A swing foot's position gets a large process
  noise, so it follows the kinematics freely and is caught again once it has settled after its
  touchdown.

Terrain height. The terrain is not known (Ding et al. 2022, sec. IV-C), so there is no measurement
of a stance sole's height: a foot's height is set by the leg kinematics while it swings and while
it settles after its touchdown (`touchdown_settle_time`: it rolls flat and sinks in), and from then
on held by its own filter state (the small stance process noise `stance_foot_std`); the base height
follows from it. (Holding the foot from the first contact on made the height drift by 13 cm over
the 8 m of the wave field; from the settled foot, 1.3 cm.) The only height prior is the start
(`reset`): the standing feet's lowest heel or toe at z = 0. The vertical position is leg odometry,
so its error grows with the distance walked as the horizontal one does; a prior tying every stance
sole to a plane would pull the estimate off any terrain that is not that plane (on the 8 degree
slope, 14 cm per metre).

Units SI; world frame x forward, y left, z up. The estimate is given in Pinocchio's convention
(q, v; see `stepmpc.model`) and as whole-body CoM position and velocity.

Per tick. The filter's state x and covariance P are updated in place, through views bound once
(A x and A P A^T of the prediction are applied to the rows and columns that change), and the
process noise is one vector per pattern of settled feet; the arithmetic is the same, operation
for operation, as the plain formulas', so the estimate is too, to the bit. Matrix products are
written `a.dot(b)`: the same BLAS call as `a @ b`, without the matmul ufunc's dispatch (about a
microsecond a product on these small matrices). The kinematics of the estimated configuration run
once (Pinocchio's CoM pass), and the CoM, the soles and the centroidal momentum are all read from
that pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.linalg import _umath_linalg

from stepmpc.config.estimator import EstimatorConfig
from stepmpc.messages import SensorPacket
from stepmpc.model import GRAVITY, SIDES, RobotModel

from .geometry import matrix3

_WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
N_STATE = 12


@dataclass
class EstimatedState:
    """The robot's state as the controller believes it. World frame, SI.

    q (25) and v (24) in Pinocchio's convention; `rotation` base -> world; `angular_velocity`
    of the torso in the world; `com`, `com_velocity` of the whole body; `sole` the sole point
    {F} position of each foot from the kinematics of the estimated base, `sole_velocity` its
    velocity (m/s, world) and `sole_rotation` its orientation (sole -> world);
    `base_acceleration` the IMU's specific force in the world with gravity removed (m/s^2: the
    torso's linear acceleration, the filter's input) and `angular_momentum` the centroidal
    angular momentum k_G (N m s, world axes, about the CoM)."""

    q: np.ndarray
    v: np.ndarray
    rotation: np.ndarray
    angular_velocity: np.ndarray
    com: np.ndarray
    com_velocity: np.ndarray
    sole: dict[str, np.ndarray]
    sole_rotation: dict[str, np.ndarray]
    sole_velocity: dict[str, np.ndarray]
    base_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_momentum: np.ndarray = field(default_factory=lambda: np.zeros(3))


def quat_to_rotation(quat_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion xyzw (normalised here)."""
    quat = np.asarray(quat_xyzw, float)
    # The norm as np.linalg.norm takes it (sqrt of the dot product); the division and the products
    # below in Python floats, which are the same IEEE operations as numpy's, without its overhead.
    norm = math.sqrt(quat.dot(quat))
    x, y, z, w = (c / norm for c in quat.tolist())
    return matrix3((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                    2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                    2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)))


def rotation_to_quat(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion xyzw of a rotation matrix, by Shoemake's method as Eigen's
    `Quaternion(matrix)` (what `pin.Quaternion(rotation)` runs) has it, operation for operation and
    its trace summed as Eigen sums it, m00 + (m11 + m22): the same bits (checked against Pinocchio
    on 300 000 random rotations and the replayed walks), in Python floats instead of two Pinocchio
    calls a tick."""
    m = rotation.tolist()
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    t = m00 + (m11 + m22)
    if t > 0.0:
        t = math.sqrt(t + 1.0)
        w = 0.5 * t
        t = 0.5 / t
        return (m21 - m12) * t, (m02 - m20) * t, (m10 - m01) * t, w
    # The largest diagonal entry i, then j and k cyclically after it.
    i = 0
    if m11 > m00:
        i = 1
    if m22 > m[i][i]:
        i = 2
    j, k = (i + 1) % 3, (i + 2) % 3
    t = math.sqrt(m[i][i] - m[j][j] - m[k][k] + 1.0)
    xyz = [0.0, 0.0, 0.0]
    xyz[i] = 0.5 * t
    t = 0.5 / t
    w = (m[k][j] - m[j][k]) * t
    xyz[j] = (m[j][i] + m[i][j]) * t
    xyz[k] = (m[k][i] + m[i][k]) * t
    return xyz[0], xyz[1], xyz[2], w


class StateEstimator:
    """Fuses one sensor packet per call into an `EstimatedState` (see module docstring)."""

    def __init__(self, model: RobotModel, cfg: EstimatorConfig):
        self.model = model
        self.cfg = cfg
        self._data = model.model.createData()
        # x and P are only ever written in place: the views below stay theirs.
        self.x = np.zeros(N_STATE)
        self.P = np.eye(N_STATE)
        self.joint_velocity = np.zeros(model.n_joints)
        self.initialised = False
        self.stance_time = {side: np.inf for side in SIDES}  # s since each foot's stance began
        self._soles = [model.feet[side].sole for side in SIDES]
        self._base = self.x[0:6]  # base position and velocity
        self._position_rows, self._velocity_rows = self.P[0:3, :], self.P[3:6, :]
        self._position_cols, self._velocity_cols = self.P[:, 0:3], self.P[:, 3:6]
        self._diagonal = np.einsum("ii->i", self.P)  # a view of P's diagonal
        self._covariance = np.empty((N_STATE, N_STATE))  # (I - K H) P, before symmetrising into P
        # q and v of the leg kinematics: the base at the origin and at rest, the joints filled per tick.
        self._leg_q = model.configuration(np.zeros(model.n_joints))
        self._leg_v = np.zeros(model.nv)
        self._identity = np.eye(N_STATE)
        self._gravity = np.array([0.0, 0.0, GRAVITY])
        self._measurement: dict[tuple[bool, ...], tuple[np.ndarray, np.ndarray]] = {}
        self._process_noise: dict[tuple[bool, ...], np.ndarray] = {}
        self._pending_covariance: tuple[np.ndarray, np.ndarray] | None = None  # (K, H) of the last update

    def _measurement_model(self, velocity_feet: tuple[bool, ...]) -> tuple[np.ndarray, np.ndarray]:
        """H and the measurement noise variances (m^2, (m/s)^2) for the feet that measure the base
        velocity: per foot (SIDES order) the position row block p_sole - p_base, then, for a
        settled stance foot, the velocity block -v_base. Four patterns, built once each."""
        if velocity_feet not in self._measurement:
            cfg = self.cfg
            rows, noise = [], []
            for i, measures_velocity in enumerate(velocity_feet):
                h = np.zeros((3, N_STATE))
                h[:, 6 + 3 * i:9 + 3 * i] = np.eye(3)
                h[:, 0:3] = -np.eye(3)
                rows.append(h)
                noise += [cfg.kinematics_std ** 2] * 3
                if measures_velocity:
                    h = np.zeros((3, N_STATE))
                    h[:, 3:6] = -np.eye(3)
                    rows.append(h)
                    noise += [cfg.velocity_std ** 2] * 3
            self._measurement[velocity_feet] = (np.vstack(rows), np.diag(noise))
        return self._measurement[velocity_feet]

    def _process_noise_rates(self, settled: tuple[bool, ...]) -> np.ndarray:
        """The diagonal process noise per second ((m^2, (m/s)^2) / s) of x: base position, base
        velocity (the acceleration noise), then per foot (SIDES order) the stance foot's small
        noise once it has settled, else the swing foot's large one. Four patterns, built once each."""
        if settled not in self._process_noise:
            cfg = self.cfg
            feet = [(cfg.stance_foot_std if foot_settled else cfg.swing_foot_std) ** 2 for foot_settled in settled]
            self._process_noise[settled] = np.repeat([cfg.position_process_std ** 2, cfg.acceleration_std ** 2, *feet],
                                                     3)
        return self._process_noise[settled]

    def _leg_kinematics(self, joints: np.ndarray, joint_velocity: np.ndarray):
        """Sole points relative to the base, in base axes, per foot in SIDES order: position (m)
        and velocity (m/s) due to the joints."""
        q, v = self._leg_q, self._leg_v
        q[7:] = joints
        v[6:] = joint_velocity
        model, data = self.model.model, self._data
        pin.forwardKinematics(model, data, q, v)
        # Only the two sole frames are read: update those, not every frame of the model.
        return [(pin.updateFramePlacement(model, data, fid).translation.copy(),
                 pin.getFrameVelocity(model, data, fid, _WORLD).linear.copy()) for fid in self._soles]

    def reset(self, packet: SensorPacket) -> None:
        """Start from a standing robot at rest: the world origin under the base (x = y = 0), the
        lowest heel or toe point on the plane z = 0."""
        rot = quat_to_rotation(packet.imu_quat_xyzw)
        q = self.model.configuration(packet.joint_position, base_quat_xyzw=pin.Quaternion(rot).coeffs())
        lowest = min(p[2] for p in self.model.contact_points_in_world(q).values())
        legs = self._leg_kinematics(packet.joint_position, np.zeros(self.model.n_joints))
        base = np.array([0.0, 0.0, -lowest])
        self.x[:] = 0.0
        self.x[0:3] = base
        for i, (position, _) in enumerate(legs):
            self.x[6 + 3 * i:9 + 3 * i] = base + rot @ position
        self.P[...] = np.diag([1e-4] * 3 + [1e-4] * 3 + [1e-4] * 6)
        self.joint_velocity = np.array(packet.joint_velocity, float)
        self.initialised = True

    def update(self, packet: SensorPacket, contact: dict[str, bool], dt: float) -> EstimatedState:
        """Advance the filter by dt (s) with one packet; `contact` says which feet are in stance."""
        if not self.initialised:
            self.reset(packet)
        self.complete()  # the last update's covariance, if the caller has not completed it
        cfg = self.cfg
        stance_time = self.stance_time
        for side in SIDES:
            stance_time[side] = stance_time[side] + dt if contact[side] else 0.0
        rot = quat_to_rotation(packet.imu_quat_xyzw)
        omega_body = np.asarray(packet.imu_angular_velocity, float)
        omega = rot.dot(omega_body)
        alpha = min(1.0, dt * 2.0 * np.pi * cfg.joint_velocity_cutoff)
        self.joint_velocity += alpha * (np.asarray(packet.joint_velocity) - self.joint_velocity)
        joints = np.asarray(packet.joint_position, float)

        # Predict: constant-acceleration model with the IMU's specific force as input,
        # x <- A x + b with A = [[I, dt I], [0, I]] on the base block, identity on the feet.
        # A is applied in place (only the base-position rows and columns change): the same
        # products as A x and A P A^T, without building A.
        acc = rot.dot(np.asarray(packet.imu_linear_acceleration, float)) - self._gravity
        x, p = self.x, self.P
        # The base block in Python floats: p += dt v, p += (dt^2 / 2) a, v += dt a.
        px, py, pz, vx, vy, vz = self._base.tolist()
        ax, ay, az = acc.tolist()
        half_dt2 = 0.5 * dt * dt
        self._base[:] = (px + dt * vx + half_dt2 * ax, py + dt * vy + half_dt2 * ay, pz + dt * vz + half_dt2 * az,
                         vx + dt * ax, vy + dt * ay, vz + dt * az)
        self._position_rows += dt * self._velocity_rows
        self._position_cols += dt * self._velocity_cols
        settled = tuple(contact[side] and stance_time[side] >= cfg.touchdown_settle_time for side in SIDES)
        # A foot that has just touched down still settles (rolls flat, sinks in): it follows the
        # kinematics freely until it has (the swing foot's noise), else each step would hold it
        # where it first touched.
        self._diagonal += self._process_noise_rates(settled) * dt

        # Measure: leg kinematics of every foot (swing feet only loosely), stance-foot velocity.
        # A foot that has just touched down may still slide or settle: only a settled stance
        # foot measures the base velocity.
        legs = self._leg_kinematics(joints, self.joint_velocity)
        h, noise = self._measurement_model(settled)
        values = []
        for (rel, rel_vel), foot_settled in zip(legs, settled):
            rel_w = rot.dot(rel)
            values.append(rel_w)
            if foot_settled:
                values.append(_cross(omega, rel_w) + rot.dot(rel_vel))
        z = np.concatenate(values)
        hp = h.dot(p)
        s = hp.dot(h.T) + noise
        gain = _solve(s, hp).T
        x += gain.dot(z - h.dot(x))
        self._pending_covariance = gain, h  # P's own update waits: `complete`
        return self._state(rot, omega_body, omega, acc, joints)

    def complete(self) -> None:
        """The last update's measurement update of the covariance, P = (I - K H) P (symmetrised),
        if it has not run yet. The estimate of that tick does not need it, only the next tick's
        prediction: the controller runs it once the tick's command is out (`Controller.after_step`),
        and `update` first, if it has not run; the same operations either way."""
        if self._pending_covariance is None:
            return
        (gain, h), self._pending_covariance = self._pending_covariance, None
        p = self.P
        covariance = (self._identity - gain.dot(h)).dot(p, out=self._covariance)
        np.add(covariance, covariance.T, out=p)  # P = (P + P^T) / 2: symmetric against rounding
        p *= 0.5

    def _state(self, rot: np.ndarray, omega_body: np.ndarray, omega: np.ndarray, acc: np.ndarray,
               joints: np.ndarray) -> EstimatedState:
        q = np.concatenate([self.x[0:3], rotation_to_quat(rot), joints])  # `RobotModel.configuration`'s layout
        v = np.concatenate([rot.T.dot(self.x[3:6]), omega_body, self.joint_velocity])
        model, data = self.model.model, self._data
        # One kinematics pass (positions and velocities) for everything below.
        com = pin.centerOfMass(model, data, q, v).copy()
        com_velocity = data.vcom[0].copy()  # before the momentum below writes vcom again
        sole, sole_rotation, sole_velocity = {}, {}, {}
        for side, fid in zip(SIDES, self._soles):
            placement = pin.updateFramePlacement(model, data, fid)
            sole[side] = placement.translation.copy()
            sole_rotation[side] = placement.rotation.copy()
            sole_velocity[side] = pin.getFrameVelocity(model, data, fid, _WORLD).linear.copy()
        momentum = pin.computeCentroidalMomentum(model, data).angular.copy()  # on the pass above
        return EstimatedState(q=q, v=v, rotation=rot, angular_velocity=omega, com=com, com_velocity=com_velocity,
                              sole=sole, sole_rotation=sole_rotation, sole_velocity=sole_velocity,
                              base_acceleration=acc, angular_momentum=momentum)


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 b for a square float64 `a`: the LAPACK dgesv gufunc that np.linalg.solve calls, called
    directly, so the same result to the bit, without the wrapper's type checks and floating-point
    error state (some 15 us a tick with cold caches). The wrapper's one addition, LinAlgError for a
    singular `a`, cannot arise here: the innovation covariance H P H^T + R is positive definite
    (R > 0)."""
    return _umath_linalg.solve(a, b, signature="dd->d")


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors: np.cross's products and differences, in Python floats, without its
    overhead."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])

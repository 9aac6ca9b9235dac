"""Task-space control: the full-body QP that turns planned motion into joint torques.

Ding et al. 2022, sec. III-A, tracks the LMPC's plan with the task-space controller of Wensing and
Orin (2013) on the full-body dynamics, eq. (14):

    H(q) qdd + C(q, qd) = S_a^T tau + J_c(q)^T w.

Decision variable z = [qdd (nv = 24), w_left (6), w_right (6)]: the generalised acceleration and
each foot's contact wrench, force and moment about the sole point {F}, in world axes. The QP, in
the standard form of its solvers (OSQP and DAQP, runtime/tsc_solvers.py)

    minimise  1/2 z^T P z + q^T z   subject to  l <= A z <= u,

has a cost that is the weighted sum of squared task residuals |A_t z - b_t|^2 (CoM acceleration,
torso orientation, swing foot, wrench near the reference, posture, small |qdd|^2), and rows

    floating base   H_b qdd - J_c,b^T w = -C_b                (the unactuated rows of eq. (14))
    torques         -tau_max - C_a <= H_a qdd - J_c,a^T w <= tau_max - C_a
    contact         S_F R^T (J_c qdd + Jdot_c qd + d J_c qd) = 0  per stance foot; the line foot
                    is free to roll about its own x axis, so the roll row is left out
    wrench cone     eq. (12) and (13) in the foot frame, per foot; a swing foot's wrench is 0.

Every matrix has a fixed pattern, its structural non-zeros (`_structure`): the solver
(`[solver] backend` in config/tsc.toml) is set up once and then only updated, each solve
starting from the previous one. Units SI; world frame x forward, y left, z up; q and v in
Pinocchio's convention (see `stepmpc.model`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from stepmpc.config.tsc import TscConfig
from stepmpc.line_foot import CONE_ROWS, CONTACT_ROWS, WRENCH, cone_bounds, line_foot_cone
from stepmpc.model import GRAVITY, SIDES, RobotModel

from .tsc_solvers import DaqpSolver, OsqpSolver, QpStatus, make_solver

_WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass
class FootTarget:
    """Desired motion of a swing foot's sole frame {F}, world frame: position (m), velocity (m/s),
    acceleration (m/s^2) and orientation (rotation matrix sole -> world)."""

    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))


@dataclass
class TscReference:
    """What the TSC tracks this tick; world frame, SI.

    `contact` says which feet are in stance; `swing` holds a target for every foot that is not;
    `wrench` the reference wrench per stance foot (force N, moment N m about its sole point, world
    axes), for example the LMPC's u; `joint_positions` the posture target (rad, 18)."""

    contact: dict[str, bool]
    com_position: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    torso_rotation: np.ndarray  # base -> world
    torso_angular_velocity: np.ndarray  # world, rad/s
    joint_positions: np.ndarray
    wrench: dict[str, np.ndarray]
    swing: dict[str, FootTarget] = field(default_factory=dict)
    torso_angular_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass
class TscResult:
    """The QP's answer: joint torques (N m, 18), qdd (24), wrenches per foot (world axes, about the
    sole point), whether the QP solved (else all three are computed from z = 0 and not to be
    used), the solver's status text and iteration count (`QpStatus`)."""

    tau: np.ndarray
    qdd: np.ndarray
    wrench: dict[str, np.ndarray]
    ok: bool
    status: str
    iterations: int
    relaxed: bool = False  # solved only without the torque rows (`infeasible_fallback`), tau clipped


def static_wrenches(com: np.ndarray, soles: dict[str, np.ndarray], mass: float) -> dict[str, np.ndarray]:
    """The wrenches (world axes, about each sole point) with which the feet hold the robot's
    weight still, CoM at `com` (m, world), both feet standing at `soles` (m, world): the weight
    split by the lever rule across the feet (a line foot takes no roll moment), each foot's pitch
    moment placing its centre of pressure level with the CoM."""
    left, right = soles["left"], soles["right"]
    share = float(np.clip((com[1] - right[1]) / (left[1] - right[1]), 0.0, 1.0))
    wrenches = {}
    for side, fz in (("left", share * mass * GRAVITY), ("right", (1.0 - share) * mass * GRAVITY)):
        wrenches[side] = np.array([0.0, 0.0, fz, 0.0, -(com[0] - soles[side][0]) * fz, 0.0])
    return wrenches


def _rotation_block(rotation: np.ndarray) -> np.ndarray:
    """blockdiag(R^T, R^T): a world-axes wrench or twist into the frame whose axes R holds."""
    block = np.zeros((6, 6))
    block[:3, :3] = block[3:, 3:] = rotation.T
    return block


class TaskSpaceController:
    """The TSC QP (see module docstring) for one robot, set up once and re-solved every tick."""

    def __init__(self, model: RobotModel, cfg: TscConfig):
        self.model = model
        self.cfg = cfg
        self.nv = model.nv
        self.n = self.nv + WRENCH * len(SIDES)
        nj = model.n_joints
        self.rows_base = slice(0, 6)
        self.rows_torque = slice(6, 6 + nj)
        start = 6 + nj
        self.rows_contact = {side: slice(start + 5 * i, start + 5 * (i + 1)) for i, side in enumerate(SIDES)}
        start += 5 * len(SIDES)
        self.rows_cone = {side: slice(start + CONE_ROWS * i, start + CONE_ROWS * (i + 1))
                          for i, side in enumerate(SIDES)}
        self.m = start + CONE_ROWS * len(SIDES)
        self.cols_wrench = {side: slice(self.nv + WRENCH * i, self.nv + WRENCH * (i + 1))
                            for i, side in enumerate(SIDES)}
        foot = model.robot.foot
        self.cone = line_foot_cone(cfg.contact.friction, foot.toe_length, foot.heel_length, cfg.contact.cop_margin)
        self.tau_max = np.array([j.effort_limit for j in model.robot.actuated_joints])
        # The structural non-zeros of A and of P's upper triangle (see `_structure`): OSQP is
        # given the dense buffers' entries on these patterns; DAQP the dense buffers themselves.
        self.a_pattern, self.p_pattern = self._structure()
        self.solver: OsqpSolver | DaqpSolver = make_solver(cfg.solver, self.a_pattern, self.p_pattern)
        self._data = model.model.createData()
        self._zero_v = np.zeros(self.nv)
        self._soles = {side: model.feet[side].sole for side in SIDES}
        # Buffers filled in place every tick. A is in the solver's order (OSQP: column-major, so
        # that its ravel in CSC order is a view; DAQP: row-major, as it reads A); the entries no
        # row ever writes (contact rows x wrench columns, cone rows x qdd and the other foot's
        # wrench) stay the pattern's structural zeros. P's wrench block is the constant diagonal
        # of the wrench weights; its qdd block is rebuilt per tick, both triangles.
        self._a = np.zeros((self.m, self.n), order=self.solver.matrix_order)
        self._lower = np.empty(self.m)
        self._upper = np.empty(self.m)
        self._p = np.zeros((self.n, self.n))
        self._lin = np.zeros(self.n)
        self._wrench_weights = np.repeat([cfg.force_weight, cfg.moment_weight], 3)
        for side in SIDES:
            cols = self.cols_wrench[side]
            self._p[cols, cols] = np.diag(self._wrench_weights)
        self._cone_bounds = {c: cone_bounds(c, cfg.contact.fz_min, cfg.contact.fz_max) for c in (False, True)}
        self._contact_rows = list(CONTACT_ROWS)
        self._torso_jac = np.zeros((3, self.nv))  # the torso task's Jacobian: R in columns 3:6, else 0

    def _structure(self) -> tuple[np.ndarray, np.ndarray]:
        """Boolean masks of the entries of A (m x n) and of P's upper triangle (n x n) that can be
        non-zero, from the kinematic tree: H_ij is zero unless the joint of dof i supports that
        of dof j or the reverse (branch-induced sparsity: a leg does not load the other leg or
        an arm); a sole's Jacobian is zero outside the dofs that support the sole; a foot's cone
        rows read only its own wrench, through blockdiag(R^T, R^T); P's qdd block is full (the
        CoM Jacobian is) and its wrench block diagonal. Leaving the rest out of OSQP's pattern
        leaves the QP as it is and spares its factorisation about 70 % of the entries."""
        model, nv = self.model.model, self.nv
        joint_of_dof = np.empty(nv, dtype=int)
        for j in range(1, model.njoints):
            joint = model.joints[j]
            joint_of_dof[joint.idx_v: joint.idx_v + joint.nv] = j
        moves = np.zeros((model.njoints, nv), dtype=bool)  # moves[j, k]: dof k lies on joint j's path
        for j in range(1, model.njoints):
            moves[j] = np.isin(joint_of_dof, list(model.supports[j]))
        branch = moves[joint_of_dof]
        a = np.zeros((self.m, self.n), dtype=bool)
        a[:nv, :nv] = branch | branch.T  # floating-base and torque rows: H (nv = 6 + n_joints rows)
        both_axes = np.kron(np.eye(2), np.ones((3, 3))) > 0  # blockdiag(R^T, R^T)
        for side in SIDES:
            sole_dofs = moves[model.frames[self.model.feet[side].sole].parentJoint]
            cols = self.cols_wrench[side]
            a[:nv, cols] = sole_dofs[:, None]  # -J_c^T
            a[self.rows_contact[side], :nv] = sole_dofs  # S_F R^T J_c
            a[self.rows_cone[side], cols] = (np.abs(self.cone) @ both_axes) > 0
        p = np.zeros((self.n, self.n), dtype=bool)
        p[:nv, :nv] = np.triu(np.ones((nv, nv), dtype=bool))
        p[nv:, nv:] = np.eye(self.n - nv, dtype=bool)
        return a, p

    def _kinematics(self, q: np.ndarray, v: np.ndarray) -> dict:
        """Everything the QP needs from Pinocchio, one pass: H, C, CoM Jacobian and drift, and per
        foot the sole Jacobian (world axes), its drift acceleration, velocity and pose."""
        model, data = self.model.model, self._data
        pin.computeAllTerms(model, data, q, v)  # H (with armature), C, joint Jacobians, CoM Jacobian
        pin.centerOfMass(model, data, q, v, self._zero_v)  # second-order kinematics with qdd = 0: drifts
        feet = {}
        for side, fid in self._soles.items():
            pose = pin.updateFramePlacement(model, data, fid)  # only the soles' frames are read
            jac = pin.getFrameJacobian(model, data, fid, _WORLD)
            drift = pin.getFrameClassicalAcceleration(model, data, fid, _WORLD).vector
            feet[side] = dict(jac=jac, drift=drift.copy(), twist=jac @ v, pose=pose,
                              to_foot=_rotation_block(pose.rotation))
        return dict(H=data.M, C=data.nle, Jcom=data.Jcom, com=data.com[0].copy(), vcom=data.vcom[0].copy(),
                    com_drift=data.acom[0].copy(), base_rotation=data.oMi[1].rotation.copy(), feet=feet)

    def _constraints(self, kin: dict, v: np.ndarray, contact: dict[str, bool]):
        """A, l and u of the rows (see module docstring), filled into the buffers in place."""
        cfg = self.cfg.contact
        a, lower, upper = self._a, self._lower, self._upper
        H, C = kin["H"], kin["C"]
        a[self.rows_base, : self.nv] = H[:6]
        a[self.rows_torque, : self.nv] = H[6:]
        lower[self.rows_base] = upper[self.rows_base] = -C[:6]
        lower[self.rows_torque] = -self.tau_max - C[6:]
        upper[self.rows_torque] = self.tau_max - C[6:]
        for side in SIDES:
            foot = kin["feet"][side]
            jac, cols, block = foot["jac"], self.cols_wrench[side], foot["to_foot"]
            a[self.rows_base, cols] = -jac[:, :6].T
            a[self.rows_torque, cols] = -jac[:, 6:].T
            to_foot = block[self._contact_rows]
            rows = self.rows_contact[side]
            a[rows, : self.nv] = to_foot @ jac
            if contact[side]:
                lower[rows] = upper[rows] = -to_foot @ (foot["drift"] + cfg.damping * foot["twist"])
            else:
                lower[rows], upper[rows] = -np.inf, np.inf
            rows = self.rows_cone[side]
            a[rows, cols] = self.cone @ block
            lower[rows], upper[rows] = self._cone_bounds[contact[side]]
        return a, lower, upper

    def _cost(self, kin: dict, q: np.ndarray, v: np.ndarray, ref: TscReference):
        """P and q of the weighted least squares over the tasks (Wensing and Orin 2013)."""
        cfg = self.cfg
        nv = self.nv
        p, lin = self._p, self._lin
        pq = p[:nv, :nv]
        pq[...] = 0.0  # the wrench block keeps its constant diagonal
        lin[:] = 0.0

        def task(jac: np.ndarray, target: np.ndarray, weight: float) -> None:
            # weight |jac qdd - target|^2
            pq[...] += weight * jac.T @ jac
            lin[:nv] -= weight * jac.T @ target

        g = cfg.com
        com_acc = (ref.com_acceleration + g.kp * (ref.com_position - kin["com"])
                   + g.kd * (ref.com_velocity - kin["vcom"]))
        task(kin["Jcom"], com_acc - kin["com_drift"], g.weight)

        g = cfg.torso
        rot = kin["base_rotation"]
        omega = rot @ v[3:6]
        err = rot @ pin.log3(rot.T @ ref.torso_rotation)
        alpha = ref.torso_angular_acceleration + g.kp * err + g.kd * (ref.torso_angular_velocity - omega)
        jac = self._torso_jac
        jac[:, 3:6] = rot  # world angular acceleration of the base = R * d(omega_base)/dt
        task(jac, alpha, g.weight)

        g = cfg.swing_foot
        for side, target in ref.swing.items():
            if ref.contact[side]:
                continue
            foot = kin["feet"][side]
            pose, twist, jac = foot["pose"], foot["twist"], foot["jac"]
            linear = (target.acceleration + g.kp * (target.position - pose.translation)
                      + g.kd * (target.velocity - twist[:3]))
            task(jac[:3], linear - foot["drift"][:3], g.weight)
            # Orientation: pitch and yaw only, in the foot frame. A line foot without ankle roll
            # cannot, and need not, choose its roll: the line lands whatever the roll.
            angular = g.kp * (pose.rotation @ pin.log3(pose.rotation.T @ target.rotation)) - g.kd * twist[3:]
            to_foot = pose.rotation.T[1:]
            task(to_foot @ jac[3:], to_foot @ (angular - foot["drift"][3:]), g.weight)

        g = cfg.posture
        joint_acc = g.kp * (ref.joint_positions - q[7:]) - g.kd * v[6:]
        diagonal = np.einsum("ii->i", pq)  # a view: the posture's and regulariser's weight * I
        diagonal[6:] += g.weight
        lin[6:nv] -= g.weight * joint_acc

        diagonal += cfg.qdd_regularisation
        for side in SIDES:
            if ref.contact[side] and side in ref.wrench:  # else the reference is zero: q stays 0
                lin[self.cols_wrench[side]] -= self._wrench_weights * ref.wrench[side]
        return p, lin

    @property
    def last_status(self) -> QpStatus:
        """How the last solve ended, in the solver's terms (`QpStatus`: backend, code, text, ok,
        iterations); code 0 and ok False before the first."""
        return self.solver.status

    def solve(self, q: np.ndarray, v: np.ndarray, ref: TscReference) -> TscResult:
        """Solve the QP for state (q, v) (Pinocchio convention) and the reference; the torques
        are tau = H_a qdd + C_a - J_c,a^T w (the actuated rows of eq. (14)), N m."""
        missing = [side for side in SIDES if not ref.contact[side] and side not in ref.swing]
        if missing:
            raise ValueError(f"no swing target for foot {missing[0]!r}, which is not in contact")
        kin = self._kinematics(q, v)
        a, lower, upper = self._constraints(kin, v, ref.contact)
        p, lin = self._cost(kin, q, v, ref)
        z = self.solver.solve(p, lin, a, lower, upper)
        status = self.solver.status
        relaxed = not status.ok and self.cfg.infeasible_fallback == "relax_torque_limits"
        if relaxed:  # the same QP without its torque rows; the torques are clipped below
            lower[self.rows_torque], upper[self.rows_torque] = -np.inf, np.inf
            z = self.solver.solve(p, lin, a, lower, upper)
            status = self.solver.status
        if not status.ok:
            z = np.zeros(self.n)
        qdd = z[: self.nv]
        wrench = {side: z[self.cols_wrench[side]].copy() for side in SIDES}
        tau = kin["H"][6:] @ qdd + kin["C"][6:]
        for side in SIDES:
            tau -= kin["feet"][side]["jac"][:, 6:].T @ wrench[side]
        return TscResult(tau=np.clip(tau, -self.tau_max, self.tau_max), qdd=qdd.copy(), wrench=wrench, ok=status.ok,
                         status=status.text, iterations=status.iterations, relaxed=relaxed and status.ok)

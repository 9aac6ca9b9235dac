"""The task-space controller's QP data (Ding et al. 2022, sec. III-A; Wensing and Orin 2013) as one
CasADi SX Function, to be emitted as C: the QP that `stepmpc.runtime.tsc.TaskSpaceController`
builds with Pinocchio and numpy (`_constraints`, `_cost`), with the same weights, rows, columns
and order, from the full-body kinematic terms given as inputs.

Full-body dynamics, eq. (14):

    H(q) qdd + C(q, qd) = S_a^T tau + J_c(q)^T w.

Decision variable z = [qdd (nv = 24), w_left (6), w_right (6)] (`stepmpc.tsc_abi`): the
generalised acceleration and each foot's contact wrench, force and moment about the sole point
{F}, in world axes. The QP, in standard form

    minimise  1/2 z^T P z + q^T z   subject to  l <= A z <= u,

has a cost that is the weighted sum of squared task residuals, sum_t w_t/2 |A_t z - b_t|^2, so
that P = sum_t w_t A_t^T A_t and q = -sum_t w_t A_t^T b_t; the tasks, each acceleration the
reference plus kp e + kd e_dot, minus the drift Jdot qd of its Jacobian:
    CoM           Jcom qdd = a_ref + kp (p_ref - p) + kd (v_ref - v) - Jcom_dot qd
    torso         R d(omega_b)/dt = alpha_ref + kp R log3(R^T R_ref) + kd (omega_ref - R omega_b)
    swing foot    per swing foot only: the sole point's linear acceleration as the CoM's, and the
                  pitch and yaw rows of the sole's angular acceleration in its own frame
                  (S_F R_F^T (kp R_F log3(R_F^T R_target) - kd omega_F - drift)); a line foot
                  without ankle roll cannot, and need not, choose its roll
    posture       qdd_a = kp (q_a,ref - q_a) - kd qd_a, weight on the joint rows of qdd only
    wrench        per stance foot only: w = w_ref (force and moment weights)
    regulariser   qdd = 0;
and rows (`stepmpc.tsc_abi.constraint_blocks`)

    floating base   H_b qdd - J_c,b^T w = -C_b                (the unactuated rows of eq. (14))
    torques         -tau_max - C_a <= H_a qdd - J_c,a^T w <= tau_max - C_a
    contact         S_F R^T (J_c qdd + Jdot_c qd + d J_c qd) = 0  per stance foot; the line foot
                    is free to roll about its own x axis, so the roll row is left out; a swing
                    foot's rows are free (+-TSC_INFINITY)
    wrench cone     eq. (12) and (13) in the foot frame, per foot; a swing foot's wrench is 0.

Outputs: P (n x n, full and exactly symmetric: its lower triangle mirrors the upper one), q (n),
A (m x n), l, u (m), all dense (n = 36, m = 58 for 18 joints), and tau_map (n_j x n), tau_offset
(n_j) with tau = tau_map z + tau_offset = H_a qdd + C_a - J_c,a^T w, the actuated rows of eq. (14)
(the caller clips tau to the effort limits, as `TaskSpaceController.solve` does). The linear cost
is named `q_cost`, not `q`: CasADi refuses an output with an input's name, and `q` is the
configuration. Contact switches by the flags of p, through if_else (a flag > 0.5 is stance),
which selects and never multiplies: an unread branch's values (even a NaN) do not leak.

Inputs (`kinematic_terms`): what `TaskSpaceController._kinematics` returns, as another function
(`full_body_terms`) computes them: H (with armature), C, CoM position, velocity, Jacobian and
drift acceleration (all world), the base rotation (base -> world), per sole frame its position,
rotation (sole -> world), Jacobian and classical drift acceleration, both LOCAL_WORLD_ALIGNED
(linear rows first); then q (nq) and v (nv) in Pinocchio's convention and p (`stepmpc.tsc_abi`).
Units SI; world frame x forward, y left, z up.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from stepmpc.config.tsc import TscConfig
from stepmpc.line_foot import CONTACT_ROWS, cone_bounds, line_foot_cone
from stepmpc.model import SIDES, RobotModel
from stepmpc.tsc_abi import BASE_DOFS, constraint_blocks, decision_blocks, parameter_blocks, size

# The value of a free bound. DAQP reads a bound at or beyond +-DAQP_INF = 1e30 as no bound (such a
# side can never become active), and OSQP's OSQP_INFTY is the same 1e30. A finite value keeps IEEE
# infinities out of the generated C and out of the solvers' own arithmetic on bounds (scaling a
# row, shifting by a residual: inf * 0 and inf - inf are NaN).
TSC_INFINITY = 1e30
FUNCTION_NAME = "stepmpc_tsc_casadi_qp_data"
STANCE_THRESHOLD = 0.5  # a contact flag above it is stance (flags are 1.0 stance, 0.0 swing)


def kinematic_terms(nv: int) -> dict[str, tuple[int, int]]:
    """Names and shapes of the full-body terms the QP takes as inputs (module docstring), in
    their order."""
    terms = {"H": (nv, nv), "C": (nv, 1), "com": (3, 1), "vcom": (3, 1), "Jcom": (3, nv),
             "com_drift": (3, 1), "base_rotation": (3, 3)}
    for side in SIDES:
        terms |= {f"{side}_sole_position": (3, 1), f"{side}_sole_rotation": (3, 3),
                  f"{side}_sole_jacobian": (6, nv), f"{side}_sole_drift": (6, 1)}
    return terms


def log3(rotation: ca.SX) -> ca.SX:
    """theta a (3) for the rotation R = exp(theta [a]_x), theta in [0, pi], numerically safe at
    every angle.

    sin(theta) a = vee(R - R^T) / 2 and cos(theta) = (tr R - 1) / 2, so theta = atan2(|sin(theta)
    a|, cos(theta)), accurate everywhere (acos loses half the digits near 0 and near pi). Up to a
    quarter turn (cos >= 0), theta a = theta / |sin(theta) a| * sin(theta) a: atan2 keeps the
    ratio accurate down to the smallest angles; only R = I exactly makes it 0/0, where theta a is
    the vee itself (zero). Beyond a quarter turn sin(theta) shrinks toward pi and rounding blurs
    the direction of vee(R - R^T) (its error is about eps / sin(theta)); there the axis comes
    from the symmetric part instead, (R + R^T)/2 - cos(theta) I = (1 - cos(theta)) a a^T: the
    column k of its largest diagonal entry (at least (1 - cos(theta))/3) is a a_k (1 - cos(theta)),
    normalised by sqrt((1 - cos(theta)) entry_kk) to a sign(a_k), and sin(theta) a_k gives the
    sign. At theta = pi exactly both signs are the same rotation. Within a few ulps of the exact
    log at every angle (tests/codegen/test_tsc_qp_data.py); pin.log3, which the Python TSC calls,
    is up to ~1e-11 rad off some 0.01 rad short of pi (theta / sin(acos(cos theta)))."""
    r = rotation
    sine_axis = 0.5 * ca.vertcat(r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1])
    cosine = 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1)
    sine = ca.norm_2(sine_axis)
    angle = ca.atan2(sine, cosine)
    within_quarter_turn = ca.if_else(sine > 0, angle / sine, 1) * sine_axis
    outer = 0.5 * (r + r.T) - cosine * ca.SX.eye(3)
    axes = []
    for k in range(3):
        unsigned = outer[:, k] / ca.sqrt((1 - cosine) * outer[k, k])
        axes.append(ca.if_else(sine_axis[k] < 0, -unsigned, unsigned))
    first_largest = ca.logic_and(outer[0, 0] >= outer[1, 1], outer[0, 0] >= outer[2, 2])
    axis = ca.if_else(first_largest, axes[0], ca.if_else(outer[1, 1] >= outer[2, 2], axes[1], axes[2]))
    return ca.if_else(cosine >= 0, within_quarter_turn, angle * axis)


def _rotation_block(rotation: ca.SX) -> ca.SX:
    """blockdiag(R^T, R^T): a world-axes wrench or twist into the frame whose axes R holds."""
    return ca.diagcat(rotation.T, rotation.T)


def _switch(stance: ca.SX, when_stance: np.ndarray, when_swing: np.ndarray) -> ca.SX:
    """Constant bounds by contact: an entry equal in both cases stays a constant."""
    return ca.vertcat(*[float(a) if a == b else ca.if_else(stance, float(a), float(b))
                        for a, b in zip(when_stance, when_swing)])


def build_tsc_qp(model: RobotModel, cfg: TscConfig) -> ca.Function:
    """The QP-data function of the module docstring for robot `model` and TSC settings `cfg`:
    (kinematic terms, q, v, p) -> (P, q_cost, A, l, u, tau_map, tau_offset)."""
    nv, nj = model.nv, model.n_joints
    pb, zb, rb = parameter_blocks(nj), decision_blocks(nj), constraint_blocks(nj)
    n, m = size(zb), size(rb)
    terms = {name: ca.SX.sym(name, *shape) for name, shape in kinematic_terms(nv).items()}
    q = ca.SX.sym("q", model.nq)
    v = ca.SX.sym("v", nv)
    p = ca.SX.sym("p", size(pb))

    def par(name: str) -> ca.SX:
        return p[pb[name].slice]

    def rotation_par(name: str) -> ca.SX:
        return ca.reshape(par(name), 3, 3).T  # stored row-major; reshape fills column-major

    stance = {side: par(f"{side}_contact") > STANCE_THRESHOLD for side in SIDES}
    cols = {side: zb[f"{side}_wrench"].slice for side in SIDES}
    rows = {name: block.slice for name, block in rb.items()}
    feet = {}
    for side in SIDES:
        jac = terms[f"{side}_sole_jacobian"]
        feet[side] = dict(jac=jac, drift=terms[f"{side}_sole_drift"], twist=jac @ v,
                          position=terms[f"{side}_sole_position"], rotation=terms[f"{side}_sole_rotation"])

    # Constraints (TaskSpaceController._constraints).
    contact = cfg.contact
    foot = model.robot.foot
    cone = ca.sparsify(ca.DM(line_foot_cone(contact.friction, foot.toe_length, foot.heel_length, contact.cop_margin)))
    tau_max = np.array([j.effort_limit for j in model.robot.actuated_joints])
    h, c = terms["H"], terms["C"]
    a = ca.SX(m, n)
    lower, upper = ca.SX(m, 1), ca.SX(m, 1)
    a[rows["floating_base"], :nv] = h[:BASE_DOFS, :]
    a[rows["torques"], :nv] = h[BASE_DOFS:, :]
    lower[rows["floating_base"]] = upper[rows["floating_base"]] = -c[:BASE_DOFS]
    lower[rows["torques"]] = ca.DM(-tau_max) - c[BASE_DOFS:]
    upper[rows["torques"]] = ca.DM(tau_max) - c[BASE_DOFS:]
    cone_swing = np.clip(cone_bounds(False, contact.fz_min, contact.fz_max), -TSC_INFINITY, TSC_INFINITY)
    cone_stance = np.clip(cone_bounds(True, contact.fz_min, contact.fz_max), -TSC_INFINITY, TSC_INFINITY)
    for side in SIDES:
        f = feet[side]
        jac, block = f["jac"], _rotation_block(f["rotation"])
        a[rows["floating_base"], cols[side]] = -jac[:, :BASE_DOFS].T
        a[rows["torques"], cols[side]] = -jac[:, BASE_DOFS:].T
        to_foot = block[list(CONTACT_ROWS), :]
        contact_rows = rows[f"{side}_contact"]
        a[contact_rows, :nv] = to_foot @ jac
        held = -to_foot @ (f["drift"] + contact.damping * f["twist"])
        lower[contact_rows] = ca.if_else(stance[side], held, -TSC_INFINITY)
        upper[contact_rows] = ca.if_else(stance[side], held, TSC_INFINITY)
        cone_rows = rows[f"{side}_cone"]
        a[cone_rows, cols[side]] = cone @ block
        lower[cone_rows] = _switch(stance[side], cone_stance[0], cone_swing[0])
        upper[cone_rows] = _switch(stance[side], cone_stance[1], cone_swing[1])

    # Cost (TaskSpaceController._cost): the same terms, summed in the same order.
    p_qdd = ca.SX(nv, nv)
    lin = ca.SX(n, 1)

    def task(jac: ca.SX, target: ca.SX, weight: float, active: ca.SX | None = None) -> None:
        # weight |jac qdd - target|^2 (halved in the standard form); an inactive task adds
        # exact zeros (if_else selects: its target, read from p, is not read at all)
        nonlocal p_qdd
        weighted = weight * jac.T
        hessian, gradient = weighted @ jac, weighted @ target
        if active is not None:
            hessian, gradient = ca.if_else(active, hessian, 0), ca.if_else(active, gradient, 0)
        p_qdd = p_qdd + hessian
        lin[:nv] = lin[:nv] - gradient

    g = cfg.com
    com_acc = (par("com_acceleration") + g.kp * (par("com_position") - terms["com"])
               + g.kd * (par("com_velocity") - terms["vcom"]))
    task(terms["Jcom"], com_acc - terms["com_drift"], g.weight)

    g = cfg.torso
    rot = terms["base_rotation"]
    omega = rot @ v[3:6]
    err = rot @ log3(rot.T @ rotation_par("torso_rotation"))
    alpha = par("torso_angular_acceleration") + g.kp * err + g.kd * (par("torso_angular_velocity") - omega)
    torso_jac = ca.SX(3, nv)
    torso_jac[:, 3:6] = rot  # world angular acceleration of the base = R * d(omega_base)/dt
    task(torso_jac, alpha, g.weight)

    g = cfg.swing_foot
    for side in SIDES:
        f = feet[side]
        swing = ca.logic_not(stance[side])
        jac, twist, pose_rotation = f["jac"], f["twist"], f["rotation"]
        linear = (par(f"{side}_swing_acceleration") + g.kp * (par(f"{side}_swing_position") - f["position"])
                  + g.kd * (par(f"{side}_swing_velocity") - twist[:3]))
        task(jac[:3, :], linear - f["drift"][:3], g.weight, swing)
        angular = (g.kp * (pose_rotation @ log3(pose_rotation.T @ rotation_par(f"{side}_swing_rotation")))
                   - g.kd * twist[3:])
        to_foot = pose_rotation.T[1:, :]  # pitch and yaw rows of the foot frame
        task(to_foot @ jac[3:, :], to_foot @ (angular - f["drift"][3:]), g.weight, swing)

    g = cfg.posture
    joint_acc = g.kp * (par("joint_positions") - q[7:]) - g.kd * v[BASE_DOFS:]
    for i in range(BASE_DOFS, nv):
        p_qdd[i, i] = p_qdd[i, i] + g.weight
    lin[BASE_DOFS:nv] = lin[BASE_DOFS:nv] - g.weight * joint_acc
    for i in range(nv):
        p_qdd[i, i] = p_qdd[i, i] + cfg.qdd_regularisation
    wrench_weights = np.repeat([cfg.force_weight, cfg.moment_weight], 3)
    for side in SIDES:
        reference = ca.DM(wrench_weights) * par(f"{side}_reference_wrench")
        lin[cols[side]] = lin[cols[side]] - ca.if_else(stance[side], reference, 0)

    upper_triangle = ca.triu(ca.diagcat(p_qdd, *[ca.DM(np.diag(wrench_weights))] * len(SIDES)))
    p_qp = upper_triangle + ca.triu(upper_triangle, False).T
    tau_map = a[rows["torques"], :]  # the torque rows' own entries: H_a, -J_c,a^T
    inputs = [*terms.values(), q, v, p]
    names = [*terms, "q", "v", "p"]
    outputs = [p_qp, lin, a, lower, upper, tau_map, c[BASE_DOFS:]]
    return ca.Function(FUNCTION_NAME, inputs, [ca.densify(x) for x in outputs], names,
                       ["P", "q_cost", "A", "l", "u", "tau_map", "tau_offset"])

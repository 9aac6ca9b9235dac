"""The LMPC of Ding et al. 2022, sec. II, derived symbolically in CasADi.

The QP, in OSQP's standard form::

    minimise    1/2 z' P z + q' z
    subject to  l <= A z <= u

with decision vector z = [x_1 .. x_N, u~_0 .. u~_{N-1}, delta_c_1, delta_c_2] and the parameter
vector p laid out by `stepmpc.lmpc_abi` (x_t, the stages' linearisation points x_lin, u_lin, x_ref,
eta, Ts, plane, nominal steps, foot yaw, foot lengths). x_0 = x_t is substituted (eq. (1), last line).

Scaled inputs: the QP's input variables are u~_k = S^-1 u_k with S = diag(M g (x3), M g l_s (x3)),
l_s = INPUT_MOMENT_ARM: forces in body weights, moments in body weight times 5 cm. This changes
nothing in the optimum but puts every variable near unit size; OSQP's Ruiz equilibration alone
does not reach that (it is computed once, at setup), and ADMM needs 5x fewer iterations with it
(150 -> 30 median on the synthetic gait at the same accuracy). On top of this, `scaling`
equilibrates the whole QP once at codegen (Ruiz). The C API returns physical units.

Model. State x = [p_c, Theta, p_c_dot, Theta_dot, c] (15), input u = [F, m] (6), both in the
world frame, m about c. SRB dynamics, eq. (3):
    p_c_ddot  = F / M + a_g
    Theta_ddot = I_w(Theta)^-1 ((c - p_c) x F + m),   I_w = R(Theta) ^B I R(Theta)'
(the body inertia rotated to the world; Theta_ddot is identified with the world angular
acceleration, the small-roll/pitch approximation of eq. (3)). M and ^B I come from the robot
model (Pinocchio composite inertia in the nominal stance), never from typed-in numbers.

Discretisation, eqs. (4)-(7), forward Euler about a linearisation point (x_lin_k, u_lin_k) per
stage k = 0..N-1 (a linear time-varying MPC):
    A_k = 1 + Ts df/dx,   B_k = Ts df/du,   d_k = x_lin_k + Ts f(x_lin_k, u_lin_k) - A_k x_lin_k - B_k u_lin_k.
The paper linearises every stage about the current (x_t, u_t); with x_lin_k = x_t, u_lin_k = u_t
this QP is that one, to the last bit (the runtime's `linearisation = "current"`). Why per stage:
the lever term (c - p_c) x F of eq. (3) is bilinear, so about (x_t, u_t) a stage after a step
applies its force with the current foot's lever (c_t - p_c,t) in B_k, and the step itself moves
the angular acceleration only by I^-1 (delta_c x F_t) (through A_c); a force from the new foot to
the CoM, which turns nothing, is predicted to pitch the torso by |delta_c| |F| (30 N m for 0.3 m
at 100 N). The runtime's `"plan"` linearises each stage about the previous plan, with the foot
standing at that stage (runtime/planner.py). Eq. (7) as printed omits the "+ x_lin"; without it
x_{k+1} would not equal x_lin + Ts f at the linearisation point (a test checks this).

Footstep adaptation, eq. (8). eta (N) is the runtime gait schedule, at most two ones. From it,
eta1_k = eta_k prod_{j<k} (1 - eta_j) marks the first step and eta2_k = eta_k - eta1_k the second.
delta_c_1 points from the current step c_t to the first new step and delta_c_2 from c_t to the
second (as eq. (10) requires), so the jump of the state's c at the second step is their difference:
    x_{k+1} = A_k x_k + B_k u_k + d_k + A_c,k (eta1_k delta_c_1 + eta2_k (delta_c_2 - delta_c_1)),
A_c,k being the last three columns of A_k: A_k applied to the state after the jump. The step taken
at stage k carries u_k (the wrench of stage k acts at the new foot), so the linearisation point of
a stage with or after a step should hold the new foot in its c.

Constraints (rows of A, in this order):
  dynamics (15 N), eq. (8), equalities;
  line-foot contact wrench cone (10 N), eq. (12)-(13), in the stance foot's frame {F}: z along the
    terrain normal n, x the foot's heading (cos yaw, sin yaw, 0) projected on the plane. With the
    wrench [f, mu_F] = [R' F, R' m] in {F}:
        0 <= f_z <= F_z^max,  |f_x| <= mu f_z,  |f_y| <= mu f_z,  mu_x = 0,
        -f_z l_t <= mu_y <= f_z l_h,
    and the m_z limits. Derivation (eq. (13)): the wrench is made of a heel force F^h at
    (-l_h, 0, 0) and a toe force F^t at (l_t, 0, 0), so
        f_z = F_z^h + F_z^t,   mu_y = l_h F_z^h - l_t F_z^t,
        f_y = F_y^h + F_y^t,   mu_z = l_t F_y^t - l_h F_y^h.
    Solving, with L = l_h + l_t:
        L F_z^h = mu_y + l_t f_z,    L F_z^t = l_h f_z - mu_y,
        L F_y^h = l_t f_y - mu_z,    L F_y^t = mu_z + l_h f_y,
    and the point friction cones |F_y^h| <= mu F_z^h, |F_y^t| <= mu F_z^t, times L > 0, give four
    linear rows:  |l_t f_y - mu_z| <= mu (mu_y + l_t f_z),  |mu_z + l_h f_y| <= mu (l_h f_z - mu_y).
    (The x friction splits proportionally to F_z, so |f_x| <= mu f_z suffices for it. Each pair
    sums to an m_y bound of eq. (12), which therefore needs no row of its own.) With
    l_h = l_t = 0 these rows force mu_y = mu_z = 0: the point-foot case. The stance foot at stage k
    is the current one before the first step, then the first new step, then the second (yaw per
    step, a runtime parameter; the terrain normal is the plane's);
  leg extension (2 N_le), eq. (11): |r_k^{x,y}| <= r_max^{x,y} + (1 - eta_k) M_b, k = 1..N_le,
    r_k = c_t + eta1_k delta_c_1 + eta2_k delta_c_2 - p_{c,k};
  step size (6), eq. (10): |delta_c_i| <= i delta_c_max per world axis;
  terrain plane (2), eq. (9): n' (c_t + delta_c_i) = b (n, b normalised so that |n| = 1).

Cost (eq. (1)), diagonal weights from config:
    sum_{k=1}^{N-1} |x_k - x_ref_k|^2_Q + |x_N - x_ref_N|^2_{Q_N} + sum_{k=0}^{N-1} |u_k - u_g|^2_R
    + sum_i |c_t + delta_c_i - c_nom_i|^2_W   (e_c, the footstep regulariser of sec. IV-B),
u_g = [0, 0, M g, 0, 0, 0] the wrench that holds the robot's weight.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from stepmpc.config.lmpc import LmpcConfig
from stepmpc.model import GRAVITY
from stepmpc.lmpc_abi import N_INPUT, N_STATE, decision_blocks, parameter_blocks, size

OSQP_INFINITY = 1e30  # OSQP_INFTY: a bound this large is no bound
INPUT_MOMENT_ARM = 0.05  # m, moment scale of the input scaling S (module docstring)


@dataclass(frozen=True)
class RigidBody:
    """Lumped mass (kg) and constant body inertia about the CoM (kg m^2, body axes) of eq. (3),
    and the CoM height above the ground in the nominal stance (m)."""

    mass: float
    inertia: np.ndarray
    com_height: float

    @classmethod
    def from_robot_model(cls, model) -> "RigidBody":
        """From a `stepmpc.model.RobotModel`: composite inertia in the nominal stance."""
        q = model.nominal_configuration
        return cls(model.total_mass, model.composite_inertia(q), float(model.com(q)[2]))


def inverse_3x3(matrix: np.ndarray) -> list[list[float]]:
    """The inverse of a 3x3 matrix by its adjugate, in Python floats. Not np.linalg.inv: LAPACK's
    kernels are chosen by CPU, and their last bits would make the generated C differ between
    machines from the same inputs."""
    m = [[float(v) for v in row] for row in np.asarray(matrix)]
    cof = [[m[(i + 1) % 3][(j + 1) % 3] * m[(i + 2) % 3][(j + 2) % 3]
            - m[(i + 1) % 3][(j + 2) % 3] * m[(i + 2) % 3][(j + 1) % 3] for j in range(3)] for i in range(3)]
    det = sum(m[0][j] * cof[0][j] for j in range(3))
    if det == 0.0:
        raise ValueError("singular body inertia")
    return [[cof[j][i] / det for j in range(3)] for i in range(3)]


def rotation_rpy(theta) -> ca.SX:
    """World-from-body rotation of roll-pitch-yaw angles theta (rad): Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = ca.cos(theta[0]), ca.sin(theta[0])
    cp, sp = ca.cos(theta[1]), ca.sin(theta[1])
    cy, sy = ca.cos(theta[2]), ca.sin(theta[2])
    rx = ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, cr, -sr), ca.horzcat(0, sr, cr))
    ry = ca.vertcat(ca.horzcat(cp, 0, sp), ca.horzcat(0, 1, 0), ca.horzcat(-sp, 0, cp))
    rz = ca.vertcat(ca.horzcat(cy, -sy, 0), ca.horzcat(sy, cy, 0), ca.horzcat(0, 0, 1))
    return rz @ ry @ rx


def srb_dynamics(body: RigidBody) -> ca.Function:
    """f(x, u) of eq. (3): x (15) and u (6) as in the module docstring, xdot (15), SI, world."""
    x = ca.SX.sym("x", N_STATE)
    u = ca.SX.sym("u", N_INPUT)
    p_c, theta, v_c, theta_dot, c = x[0:3], x[3:6], x[6:9], x[9:12], x[12:15]
    force, moment = u[0:3], u[3:6]
    rot = rotation_rpy(theta)
    inertia_world_inv = rot @ ca.DM(inverse_3x3(body.inertia)) @ rot.T
    xdot = ca.vertcat(
        v_c,
        theta_dot,
        force / body.mass + ca.DM([0.0, 0.0, -GRAVITY]),
        inertia_world_inv @ (ca.cross(c - p_c, force) + moment),
        ca.SX.zeros(3),
    )
    return ca.Function("stepmpc_lmpc_casadi_srb_dynamics", [x, u], [xdot], ["x", "u"], ["xdot"])


def srb_discrete(f: ca.Function) -> ca.Function:
    """(A, B, d) of eqs. (4)-(7) at a linearisation point (x_t, u_t) with step ts (s); see the
    module docstring for d."""
    x = ca.SX.sym("x_t", N_STATE)
    u = ca.SX.sym("u_t", N_INPUT)
    ts = ca.SX.sym("ts")
    xdot = f(x, u)
    a = ca.SX.eye(N_STATE) + ts * ca.jacobian(xdot, x)
    b = ts * ca.jacobian(xdot, u)
    d = x + ts * xdot - a @ x - b @ u
    return ca.Function("stepmpc_lmpc_casadi_srb_discrete", [x, u, ts], [ca.densify(a), ca.densify(b), d],
                       ["x_t", "u_t", "ts"], ["A", "B", "d"])


def step_indicators(eta: ca.SX) -> tuple[list, list]:
    """eta1_k (first scheduled step) and eta2_k (second) from the schedule eta, eq. (8)."""
    first, none_before = [], 1
    for k in range(eta.numel()):
        first.append(eta[k] * none_before)
        none_before = none_before * (1 - eta[k])
    return first, [eta[k] - first[k] for k in range(eta.numel())]


def foot_rotation(normal: ca.SX, yaw) -> ca.SX:
    """World-from-foot rotation of {F}: z = unit terrain normal, x = heading (cos yaw, sin yaw, 0)
    projected on the plane, y = z x x."""
    heading = ca.vertcat(ca.cos(yaw), ca.sin(yaw), 0)
    tangent = heading - ca.dot(heading, normal) * normal
    tangent = tangent / ca.norm_2(tangent)
    return ca.horzcat(tangent, ca.cross(normal, tangent), normal)


def cone_rows(u_k: ca.SX, rot: ca.SX, mu: float, fz_max: float, l_heel, l_toe):
    """Rows g, lower, upper of eq. (12)-(13) for one stage's wrench u_k (world) and foot frame rot.

    The m_y bounds of eq. (12), mu_y + l_t f_z >= 0 and l_h f_z - mu_y >= 0, are not rows of their
    own: each is the sum of one pair of heel/toe friction rows below, divided by 2 mu (CONE_ROWS =
    10, not 12; fewer rows make every ADMM iteration cheaper)."""
    f = rot.T @ u_k[0:3]
    m = rot.T @ u_k[3:6]
    inf = OSQP_INFINITY
    rows = [
        (f[2], 0.0, fz_max),
        (f[0] - mu * f[2], -inf, 0.0),
        (f[0] + mu * f[2], 0.0, inf),
        (f[1] - mu * f[2], -inf, 0.0),
        (f[1] + mu * f[2], 0.0, inf),
        (m[0], 0.0, 0.0),
        (mu * (m[1] + l_toe * f[2]) - (l_toe * f[1] - m[2]), 0.0, inf),
        (mu * (m[1] + l_toe * f[2]) + (l_toe * f[1] - m[2]), 0.0, inf),
        (mu * (l_heel * f[2] - m[1]) - (m[2] + l_heel * f[1]), 0.0, inf),
        (mu * (l_heel * f[2] - m[1]) + (m[2] + l_heel * f[1]), 0.0, inf),
    ]
    return rows


CONE_ROWS = 10


@dataclass(frozen=True)
class QpFunctions:
    """The named CasADi Functions emitted to C, and the QP's dimensions."""

    dynamics: ca.Function     # stepmpc_lmpc_casadi_srb_dynamics(x, u) -> xdot
    discrete: ca.Function     # stepmpc_lmpc_casadi_srb_discrete(x_t, u_t, ts) -> A, B, d
    qp_data: ca.Function      # stepmpc_lmpc_casadi_qp_data(p) -> P (upper, CSC), q, A (CSC), l, u
    n_parameters: int
    n_variables: int
    n_constraints: int
    row_blocks: dict          # constraint block name -> (first row, number of rows)
    input_scale: np.ndarray   # S (6): u_k = S u~_k, N and N m per QP unit
    z_scale: np.ndarray       # (n_variables): physical z = z_scale * QP z (S, then any Ruiz scaling)
    cost_scale: float = 1.0   # QP objective = cost_scale * physical objective

    @property
    def p_sparsity(self) -> ca.Sparsity:
        return self.qp_data.sparsity_out("P")

    @property
    def a_sparsity(self) -> ca.Sparsity:
        return self.qp_data.sparsity_out("A")


def build_qp(cfg: LmpcConfig, body: RigidBody) -> QpFunctions:
    """Build the QP of the module docstring for config `cfg` and rigid body `body`."""
    n = cfg.horizon
    pb, zb = parameter_blocks(n), decision_blocks(n)
    p = ca.SX.sym("p", size(pb))
    z = ca.SX.sym("z", size(zb))

    def par(name):
        return p[pb[name].slice]

    x_t, ts = par("x_t"), par("ts")
    x_lin = ca.reshape(par("x_lin"), N_STATE, n)  # column k is stage k's point (row-major (N, 15) block)
    u_lin = ca.reshape(par("u_lin"), N_INPUT, n)
    x_ref = ca.reshape(par("x_ref"), N_STATE, n)  # column k-1 is x_ref_k (row-major (N, 15) block)
    eta = par("eta")
    normal_raw, offset_raw = par("plane_normal"), par("plane_offset")
    normal = normal_raw / ca.norm_2(normal_raw)
    offset = offset_raw / ca.norm_2(normal_raw)
    nominal = ca.reshape(par("nominal_steps"), 3, 2)
    yaw = par("foot_yaw")
    l_heel, l_toe = par("foot_lengths")[0], par("foot_lengths")[1]

    xs = ca.reshape(z[zb["x"].slice], N_STATE, n)
    input_scale = body.mass * GRAVITY * np.array([1.0, 1.0, 1.0] + [INPUT_MOMENT_ARM] * 3)
    us = ca.DM(input_scale) * ca.reshape(z[zb["u"].slice], N_INPUT, n)
    dc1, dc2 = z[zb["delta_c_1"].slice], z[zb["delta_c_2"].slice]

    f = srb_dynamics(body)
    discrete = srb_discrete(f)
    eta1, eta2 = step_indicators(eta)

    rows: list[tuple] = []
    row_blocks: dict[str, tuple[int, int]] = {}

    def add_block(name, block_rows):
        row_blocks[name] = (len(rows), len(block_rows))
        rows.extend(block_rows)

    # Eq. (8): x_{k+1} - A_k x_k - B_k u_k - A_c,k (jump) = d_k, with x_0 = x_t.
    dynamics = []
    for k in range(n):
        a_k, b_k, d_k = discrete(x_lin[:, k], u_lin[:, k], ts)
        x_k = x_t if k == 0 else xs[:, k - 1]
        jump = eta1[k] * dc1 + eta2[k] * (dc2 - dc1)
        residual = xs[:, k] - a_k @ x_k - b_k @ us[:, k] - a_k[:, 12:15] @ jump - d_k
        dynamics += [(residual[i], 0.0, 0.0) for i in range(N_STATE)]
    add_block("dynamics", dynamics)

    # Eq. (12)-(13) in the stance foot's frame; the stance foot changes at each scheduled step.
    cone, after1, after2 = [], 0, 0
    for k in range(n):
        after1, after2 = after1 + eta1[k], after2 + eta2[k]
        yaw_k = yaw[0] + after1 * (yaw[1] - yaw[0]) + after2 * (yaw[2] - yaw[1])
        cone += cone_rows(us[:, k], foot_rotation(normal, yaw_k), cfg.friction, cfg.fz_max, l_heel, l_toe)
    add_block("cone", cone)

    # Eq. (11), k = 1..N_le.
    leg = []
    for k in range(1, cfg.n_leg_extension + 1):
        r_k = x_t[12:15] + eta1[k] * dc1 + eta2[k] * dc2 - xs[0:3, k - 1]
        for axis in range(2):
            bound = cfg.r_max[axis] + (1 - eta[k]) * cfg.big_m
            leg.append((r_k[axis], -bound, bound))
    add_block("leg_extension", leg)

    # Eq. (10).
    dc_max = np.asarray(cfg.delta_c_max)
    add_block("step_size", [(dc[a], -i * dc_max[a], i * dc_max[a])
                            for i, dc in ((1, dc1), (2, dc2)) for a in range(3)])

    # Eq. (9).
    add_block("plane", [(ca.dot(normal, x_t[12:15] + dc), offset, offset) for dc in (dc1, dc2)])

    g = ca.vertcat(*[r[0] for r in rows])
    lower = ca.vertcat(*[r[1] for r in rows])
    upper = ca.vertcat(*[r[2] for r in rows])
    a_qp = ca.jacobian(g, z)
    g0 = ca.substitute(g, z, ca.DM.zeros(z.numel()))
    # A bound at +-OSQP_INFINITY stays there; a finite one moves by the constant part of g.
    is_inf = [abs(float(r[1])) >= OSQP_INFINITY if isinstance(r[1], float) else False for r in rows]
    is_inf_u = [abs(float(r[2])) >= OSQP_INFINITY if isinstance(r[2], float) else False for r in rows]
    l_qp = ca.vertcat(*[lower[i] if is_inf[i] else lower[i] - g0[i] for i in range(len(rows))])
    u_qp = ca.vertcat(*[upper[i] if is_inf_u[i] else upper[i] - g0[i] for i in range(len(rows))])

    # Cost, eq. (1) with diagonal weights; e_c footstep regulariser.
    w = cfg.weights
    u_gravity = ca.DM([0.0, 0.0, body.mass * GRAVITY, 0.0, 0.0, 0.0])
    cost = 0
    for k in range(n):
        weights = w.terminal if k == n - 1 else w.state
        e = xs[:, k] - x_ref[:, k]
        cost += ca.dot(ca.DM(weights) * e, e)
        e_u = us[:, k] - u_gravity
        cost += ca.dot(ca.DM(w.input) * e_u, e_u)
    for i, dc in enumerate((dc1, dc2)):
        e_c = x_t[12:15] + dc - nominal[:, i]
        cost += ca.dot(ca.DM(w.footstep) * e_c, e_c)
    hessian, gradient = ca.hessian(cost, z)
    p_sparsity = ca.Sparsity.diag(z.numel()).unite(ca.triu(hessian).sparsity())
    p_qp = ca.project(ca.triu(hessian), p_sparsity)
    q_qp = ca.substitute(gradient, z, ca.DM.zeros(z.numel()))

    if ca.depends_on(ca.vertcat(*a_qp.nonzeros()), z):
        raise RuntimeError("constraints are not linear in z")
    qp_data = ca.Function("stepmpc_lmpc_casadi_qp_data", [p], [p_qp, q_qp, a_qp, l_qp, u_qp],
                          ["p"], ["P", "q", "A", "l", "u"])
    return QpFunctions(dynamics=f, discrete=discrete, qp_data=qp_data, n_parameters=p.numel(),
                       n_variables=z.numel(), n_constraints=len(rows), row_blocks=row_blocks,
                       input_scale=input_scale,
                       z_scale=np.concatenate([np.ones(zb["x"].size), np.tile(input_scale, n), np.ones(6)]))

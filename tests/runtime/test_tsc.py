"""Task-space controller QP without physics: eq. (14), contact and cone constraints, limits; each
check for both QP solvers (`[solver] backend`), and the two solvers against each other."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from stepmpc.model import GRAVITY, SIDES
from stepmpc.runtime.tsc import (FootTarget, TaskSpaceController, TscReference, cone_bounds, line_foot_cone,
                                 static_wrenches)


BACKENDS = ("osqp", "daqp")


def with_solver(cfg, backend: str, **settings):
    """The TSC configuration `cfg` with QP solver `backend`, its settings replaced by `settings`."""
    solver = dataclasses.replace(cfg.solver, backend=backend)
    own = dataclasses.replace(getattr(solver, backend), **settings)
    return dataclasses.replace(cfg, solver=dataclasses.replace(solver, **{backend: own}))


@pytest.fixture(scope="module", params=BACKENDS)
def backend(request):
    return request.param


@pytest.fixture(scope="module")
def tsc(robot_model, config, backend):
    return TaskSpaceController(robot_model, with_solver(config.tsc, backend))


def standing_reference(robot_model, q, contact, swing=None):
    com = robot_model.com(q)
    if all(contact.values()):
        wrench = static_wrenches(com, {s: robot_model.foot_placement(q, s).translation for s in SIDES},
                                 robot_model.total_mass)
    else:
        wrench = {s: np.array([0, 0, robot_model.total_mass * GRAVITY, 0, 0, 0.0]) for s in SIDES if contact[s]}
    return TscReference(
        contact=contact, com_position=com, com_velocity=np.zeros(3), com_acceleration=np.zeros(3),
        torso_rotation=np.eye(3), torso_angular_velocity=np.zeros(3), joint_positions=q[7:].copy(),
        wrench=wrench, swing=swing or {})


def check_dynamics_and_contacts(robot_model, tsc, q, v, ref, result):
    """Eq. (14) holds, stance feet do not accelerate, wrenches sit in the line-foot cone."""
    model, data = robot_model.model, robot_model.model.createData()
    h = pin.crba(model, data, q)
    h = np.triu(h) + np.triu(h, 1).T
    c = pin.nonLinearEffects(model, data, q, v)
    pin.computeJointJacobians(model, data, q)
    pin.forwardKinematics(model, data, q, v, result.qdd)
    pin.updateFramePlacements(model, data)
    generalised = np.concatenate([np.zeros(6), result.tau])
    foot = robot_model.robot.foot
    cone = line_foot_cone(tsc.cfg.contact.friction, foot.toe_length, foot.heel_length)
    for side in SIDES:
        fid = robot_model.feet[side].sole
        jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        generalised += jac.T @ result.wrench[side]
        rot = data.oMf[fid].rotation
        wrench_foot = np.concatenate([rot.T @ result.wrench[side][:3], rot.T @ result.wrench[side][3:]])
        lower, upper = cone_bounds(ref.contact[side], tsc.cfg.contact.fz_min, tsc.cfg.contact.fz_max)
        scale = max(1.0, wrench_foot[2])
        assert np.all(cone @ wrench_foot <= upper + 1e-3 * scale), side
        assert np.all(cone @ wrench_foot >= lower - 1e-3 * scale), side
        if ref.contact[side]:
            acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            twist = jac @ v
            acc_foot = np.concatenate([rot.T @ acc.linear, rot.T @ acc.angular])
            acc_foot += tsc.cfg.contact.damping * np.concatenate([rot.T @ twist[:3], rot.T @ twist[3:]])
            assert np.abs(acc_foot[[0, 1, 2, 4, 5]]).max() < 1e-2, side  # the damped contact constraint
        else:
            assert np.abs(result.wrench[side]).max() < 1e-3, side
    np.testing.assert_allclose(h @ result.qdd + c, generalised, atol=0.05 * robot_model.total_mass * 1e-2 + 1e-2)
    assert np.all(np.abs(result.tau) <= tsc.tau_max + 1e-9)


def test_line_foot_cone_accepts_heel_toe_forces_inside_friction_and_refuses_others(robot):
    foot = robot.foot
    mu = 0.6
    cone = line_foot_cone(mu, foot.toe_length, foot.heel_length)
    heel = np.array([-foot.heel_length, 0, 0])
    toe = np.array([foot.toe_length, 0, 0])
    rng = np.random.default_rng(0)
    for _ in range(200):
        fz_h, fz_t = rng.uniform(0, 100, 2)
        f_h = np.array([*rng.uniform(-mu, mu, 2) * fz_h / np.sqrt(2), fz_h])
        f_t = np.array([*rng.uniform(-mu, mu, 2) * fz_t / np.sqrt(2), fz_t])
        wrench = np.concatenate([f_h + f_t, np.cross(heel, f_h) + np.cross(toe, f_t)])
        assert np.all(cone[[1, 2, 3, 4, 6, 7, 8, 9, 10, 11]] @ wrench <= 1e-9)
        assert abs(wrench[3]) < 1e-12
    # All the load on the heel, its lateral force beyond friction: some m_z row must refuse it.
    f_h = np.array([0, 0.8 * 100, 100.0])
    f_t = np.array([0, -0.75 * 100, 1.0])
    wrench = np.concatenate([f_h + f_t, np.cross(heel, f_h) + np.cross(toe, f_t)])
    assert np.any(cone @ wrench > 1e-6)



@pytest.mark.parametrize("margin", [0.0, 0.01])
def test_the_cop_margin_keeps_the_centre_of_pressure_that_far_inside_the_toe_and_heel(robot, margin):
    foot = robot.foot
    cone = line_foot_cone(0.6, foot.toe_length, foot.heel_length, cop_margin=margin)
    pitch_rows = cone[[6, 7]]  # the m_y rows: the CoP along the foot, x_cop = -m_y / f_z
    for x_cop, inside in [(foot.toe_length - margin, True), (foot.toe_length - margin + 1e-3, False),
                          (-foot.heel_length + margin, True), (-foot.heel_length + margin - 1e-3, False)]:
        wrench = np.array([0.0, 0.0, 100.0, 0.0, -100.0 * x_cop, 0.0])
        assert bool(np.all(pitch_rows @ wrench <= 1e-9)) == inside, x_cop


@pytest.mark.parametrize("margin", [-0.001, 0.05])
def test_a_cop_margin_outside_the_sole_is_refused(robot, margin):
    with pytest.raises(ValueError, match="cop_margin"):
        line_foot_cone(0.6, robot.foot.toe_length, robot.foot.heel_length, cop_margin=margin)

def test_standing_robot_gets_gravity_compensating_torques(robot_model, tsc):
    q = robot_model.nominal_configuration.copy()
    v = np.zeros(robot_model.nv)
    ref = standing_reference(robot_model, q, {"left": True, "right": True})
    result = tsc.solve(q, v, ref)
    assert result.ok, result.status
    check_dynamics_and_contacts(robot_model, tsc, q, v, ref, result)
    assert np.abs(result.qdd).max() < 1e-2  # static: nothing to accelerate
    total = sum(result.wrench[s][:3] for s in SIDES)
    np.testing.assert_allclose(total, [0, 0, robot_model.total_mass * GRAVITY], atol=0.5)
    # The static wrenches are exactly what the QP chose: nothing to trade against them.
    for side, wrench in ref.wrench.items():
        np.testing.assert_allclose(result.wrench[side][[2, 4]], wrench[[2, 4]], atol=0.5)
    # qdd = 0: eq. (14) reduces to tau = C_a - J_c,a^T w, gravity held by the joints.
    assert np.abs(result.tau).max() > 1.0


def test_single_support_with_a_swing_target_and_a_moving_state(robot_model, tsc):
    rng = np.random.default_rng(1)
    q = robot_model.nominal_configuration.copy()
    q[7:] += rng.normal(0, 0.02, robot_model.n_joints)
    v = rng.normal(0, 0.1, robot_model.nv)
    contact = {"left": True, "right": False}
    right = robot_model.foot_placement(q, "right")
    swing = {"right": FootTarget(position=right.translation + [0.05, 0, 0.05], rotation=np.eye(3))}
    ref = standing_reference(robot_model, q, contact, swing)
    ref.com_position = robot_model.foot_placement(q, "left").translation + [0, 0, 0.58]
    for _ in range(3):  # warm started re-solves keep the same answer
        result = tsc.solve(q, v, ref)
        assert result.ok, result.status
    check_dynamics_and_contacts(robot_model, tsc, q, v, ref, result)


def test_torques_stay_within_limits_when_the_tasks_ask_too_much(robot_model, config, backend):
    # A cone without its normal-force cap, so that the joint torque limits are what binds.
    contact = dataclasses.replace(config.tsc.contact, fz_max=1e4)
    tsc = TaskSpaceController(robot_model, dataclasses.replace(with_solver(config.tsc, backend), contact=contact))
    q = robot_model.nominal_configuration.copy()
    v = np.zeros(robot_model.nv)
    ref = standing_reference(robot_model, q, {"left": True, "right": True})
    ref.com_acceleration = np.array([0.0, 0.0, 500.0])  # ~50 g of push-off: beyond the knees
    result = tsc.solve(q, v, ref)
    assert result.ok, result.status
    assert np.all(np.abs(result.tau) <= tsc.tau_max + 1e-9)
    assert np.max(np.abs(result.tau) / tsc.tau_max) > 0.99  # some joint works at its limit
    check_dynamics_and_contacts(robot_model, tsc, q, v, ref, result)


def test_a_foot_in_the_air_without_target_is_refused(robot_model, tsc):
    q = robot_model.nominal_configuration.copy()
    ref = standing_reference(robot_model, q, {"left": True, "right": False})
    with pytest.raises(ValueError, match="right"):
        tsc.solve(q, np.zeros(robot_model.nv), ref)


def test_pattern_holds_every_nonzero(robot_model, tsc):
    """OSQP gets A and P on their structural non-zeros only: at random states, in stance and in
    swing, every entry outside that pattern is exactly zero (in either solver's buffers)."""
    rng = np.random.default_rng(3)
    a_mask, p_mask = tsc._structure()
    nominal = robot_model.nominal_configuration
    for contact in ({"left": True, "right": True}, {"left": True, "right": False}):
        for _ in range(5):
            q = nominal.copy()
            q[3:7] = pin.Quaternion(pin.exp3(rng.normal(0.0, 0.2, 3))).coeffs()
            q[7:] += rng.normal(0.0, 0.3, robot_model.n_joints)
            v = rng.normal(0.0, 1.0, robot_model.nv)
            swing = {s: FootTarget(position=robot_model.foot_placement(q, s).translation + 0.05)
                     for s in SIDES if not contact[s]}
            ref = standing_reference(robot_model, q, contact, swing)
            kin = tsc._kinematics(q, v)
            a, _, _ = tsc._constraints(kin, v, contact)
            p, _ = tsc._cost(kin, q, v, ref)
            assert np.all(a[~a_mask] == 0.0)
            assert np.all(np.triu(p)[~p_mask] == 0.0)
            assert np.count_nonzero(a[a_mask]) > 0.9 * a_mask.sum()  # the pattern is not loose either


def moving_states(robot_model, count: int):
    """(q, v, reference) at random states near the nominal stance, moving, cycling through double
    support, left stance and right stance (the swing foot 5 cm forward and up as its target)."""
    rng = np.random.default_rng(7)
    cycle = ({"left": True, "right": True}, {"left": True, "right": False}, {"left": False, "right": True})
    for k in range(count):
        q = robot_model.nominal_configuration.copy()
        q[7:] += rng.normal(0.0, 0.03, robot_model.n_joints)
        v = rng.normal(0.0, 0.2, robot_model.nv)
        contact = cycle[k % 3]
        swing = {s: FootTarget(position=robot_model.foot_placement(q, s).translation + [0.05, 0.0, 0.05])
                 for s in SIDES if not contact[s]}
        ref = standing_reference(robot_model, q, contact, swing)
        ref.com_acceleration = rng.normal(0.0, 1.0, 3)
        yield q, v, ref


def test_the_two_solvers_agree_on_the_torques(robot_model, config):
    """DAQP as configured against OSQP converged far below its configured eps (1e-10), one pair of
    controllers carried through contact changes (each solve starting from the previous one):
    the torques agree to 1e-3 N m, against about 6e-3 N m of encoder velocity noise through the
    drivers' damping. OSQP as configured (eps 1e-5) is off by up to a few N m here."""
    daqp = TaskSpaceController(robot_model, with_solver(config.tsc, "daqp"))
    osqp = TaskSpaceController(robot_model, with_solver(config.tsc, "osqp", eps_abs=1e-10, eps_rel=1e-10,
                                                        max_iter=100000))
    for q, v, ref in moving_states(robot_model, 9):
        exact, converged = daqp.solve(q, v, ref), osqp.solve(q, v, ref)
        assert exact.ok and converged.ok, (exact.status, converged.status)
        np.testing.assert_allclose(exact.tau, converged.tau, rtol=0.0, atol=1e-3, err_msg=str(ref.contact))
        for side in SIDES:
            np.testing.assert_allclose(exact.wrench[side], converged.wrench[side], rtol=0.0, atol=1e-2)


def test_last_status_is_the_solvers_own(robot_model, config, backend):
    tsc = TaskSpaceController(robot_model, with_solver(config.tsc, backend))
    assert tsc.last_status.code == 0 and not tsc.last_status.ok  # nothing solved yet
    q, v, ref = next(moving_states(robot_model, 1))
    result = tsc.solve(q, v, ref)
    status = tsc.last_status
    assert status.backend == backend and status.ok and result.ok
    assert (status.code, status.text) == {"osqp": (1, "solved"), "daqp": (1, "optimal")}[backend]
    assert result.status == status.text and result.iterations == status.iterations >= 1


def test_a_daqp_solve_out_of_iterations_fails_and_the_solver_recovers(robot_model, config):
    # This single-support state takes DAQP 16 active-set changes from a cold start; 2 are not enough.
    tsc = TaskSpaceController(robot_model, with_solver(config.tsc, "daqp", max_iter=2))
    _, (q, v, ref), _ = moving_states(robot_model, 3)
    failed = tsc.solve(q, v, ref)
    assert not failed.ok and tsc.last_status.code == -4 and failed.status == "iteration limit"
    # Standing still at the nominal stance takes one: solved, as by a fresh controller.
    q = robot_model.nominal_configuration.copy()
    v = np.zeros(robot_model.nv)
    ref = standing_reference(robot_model, q, {"left": True, "right": True})
    fresh = TaskSpaceController(robot_model, with_solver(config.tsc, "daqp"))
    solved, expected = tsc.solve(q, v, ref), fresh.solve(q, v, ref)
    assert solved.ok and solved.iterations == 1, solved.status
    np.testing.assert_allclose(solved.tau, expected.tau, rtol=0.0, atol=1e-9)

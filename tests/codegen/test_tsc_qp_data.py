"""The TSC's QP data as a CasADi function (codegen/tsc_formulation.py) equals the Python TSC's
own (runtime/tsc.py: `_cost`, `_constraints`, the torques of `solve`) at random states and
references, in double support, left swing, right swing and flight; its log3 is exact to rounding
near zero and near pi; the layout and the packer (core/tsc_abi.py, runtime/tsc_parameters.py) are
the TSC's."""

import dataclasses

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from stepmpc.codegen.tsc_formulation import TSC_INFINITY, build_tsc_qp, kinematic_terms, log3
from stepmpc.model import SIDES
from stepmpc.runtime.tsc import FootTarget, TaskSpaceController, TscReference, static_wrenches
from stepmpc.runtime.tsc_parameters import pack_reference
from stepmpc.tsc_abi import constraint_blocks, decision_blocks, parameter_blocks, size

# Entries agree to this fraction of the largest finite entry of their block (row block x column
# block of the QP's layout): the two sides sum the same products in different orders (numpy's
# BLAS, with FMA, against CasADi's sequential sums), so single entries that cancel to ~0 differ
# by a few ulps of their terms, not of themselves.
TOLERANCE = 1e-12
CONTACTS = {"double support": {"left": True, "right": True}, "left swing": {"left": False, "right": True},
            "right swing": {"left": True, "right": False}, "flight": {"left": False, "right": False}}
SEEDS = range(5)


@pytest.fixture(scope="module")
def tsc(robot_model, config):
    return TaskSpaceController(robot_model, config.tsc)


@pytest.fixture(scope="module")
def qp_data(robot_model, config):
    return build_tsc_qp(robot_model, config.tsc)


def random_rotation(rng) -> np.ndarray:
    quaternion = rng.normal(size=4)  # uniform over the rotations once normalised
    return pin.Quaternion(*(quaternion / np.linalg.norm(quaternion))).matrix()


def rotated_by_at_most(rotation: np.ndarray, angle: float, rng) -> np.ndarray:
    """`rotation` turned about a random axis by up to `angle` (rad)."""
    axis = rng.normal(size=3)
    return rotation @ pin.exp3(rng.uniform(0.0, angle) * axis / np.linalg.norm(axis))


# Rotation errors stay below this (rad). Within ~0.01 rad of pi, pin.log3, which the Python TSC
# uses, loses digits (theta / sin(acos(cos)) near pi: 1.2e-11 rad off for an error of pi - 0.004
# against a 50-digit log of the same matrix, where the function's log3 is 4e-16 off); the log3 of
# the function is tested at every angle below, against the exact one.
ROTATION_ERROR = 3.0


def random_case(robot_model, contact: dict, rng) -> tuple[np.ndarray, np.ndarray, TscReference]:
    """A random configuration (any base pose, joints within their limits), velocity and
    reference, with a swing target for every foot not in contact."""
    lower, upper = robot_model.model.lowerPositionLimit[7:], robot_model.model.upperPositionLimit[7:]
    base = random_rotation(rng)
    q = np.concatenate([rng.normal(0.0, 1.0, 3), pin.Quaternion(base).coeffs(), rng.uniform(lower, upper)])
    v = rng.normal(0.0, 2.0, robot_model.nv)
    swing = {side: FootTarget(position=rng.normal(0.0, 0.5, 3), velocity=rng.normal(0.0, 1.0, 3),
                              acceleration=rng.normal(0.0, 5.0, 3),
                              rotation=rotated_by_at_most(robot_model.foot_placement(q, side).rotation,
                                                          ROTATION_ERROR, rng))
             for side in SIDES if not contact[side]}
    ref = TscReference(
        contact=contact, com_position=q[:3] + rng.normal(0.0, 0.1, 3), com_velocity=rng.normal(0.0, 0.5, 3),
        com_acceleration=rng.normal(0.0, 2.0, 3), torso_rotation=rotated_by_at_most(base, ROTATION_ERROR, rng),
        torso_angular_velocity=rng.normal(0.0, 1.0, 3), joint_positions=rng.uniform(lower, upper),
        wrench={side: rng.normal(0.0, 100.0, 6) for side in SIDES}, swing=swing,
        torso_angular_acceleration=rng.normal(0.0, 2.0, 3))
    return q, v, ref


def function_inputs(kin: dict) -> dict[str, np.ndarray]:
    """`TaskSpaceController._kinematics`'s terms under the function's input names."""
    inputs = {name: kin[name] for name in ("H", "C", "com", "vcom", "Jcom", "com_drift", "base_rotation")}
    for side in SIDES:
        foot = kin["feet"][side]
        inputs |= {f"{side}_sole_position": foot["pose"].translation, f"{side}_sole_rotation": foot["pose"].rotation,
                   f"{side}_sole_jacobian": foot["jac"], f"{side}_sole_drift": foot["drift"]}
    return inputs


def python_qp(tsc, q, v, ref) -> dict[str, np.ndarray]:
    """The Python TSC's P, q, A, l, u (copies of its buffers; +-inf mapped to +-TSC_INFINITY)
    and the kinematic terms it built them from."""
    kin = tsc._kinematics(q, v)
    a, lower, upper = (x.copy() for x in tsc._constraints(kin, v, ref.contact))
    p, lin = (x.copy() for x in tsc._cost(kin, q, v, ref))
    inputs = {name: np.array(value, copy=True) for name, value in function_inputs(kin).items()}
    lower, upper = (np.clip(x, -TSC_INFINITY, TSC_INFINITY) for x in (lower, upper))
    return dict(P=p, q_cost=lin, A=a, l=lower, u=upper, inputs=inputs)


def casadi_qp(qp_data, inputs, q, v, p) -> dict[str, np.ndarray]:
    out = qp_data(**inputs, q=q, v=v, p=p)
    return {name: np.asarray(value).squeeze(axis=1) if value.shape[1] == 1 else np.asarray(value)
            for name, value in out.items()}


def layout_blocks(n_joints: int, name: str) -> tuple[list[slice], list[slice]]:
    """Row and column blocks of output `name`: the QP's constraint rows or decision blocks."""
    columns = [b.slice for b in decision_blocks(n_joints).values()]
    rows = {"P": columns, "q_cost": columns, "tau_offset": [slice(0, n_joints)], "tau_map": [slice(0, n_joints)]}
    return rows.get(name, [b.slice for b in constraint_blocks(n_joints).values()]), columns


def mismatch(mine: np.ndarray, expected: np.ndarray, rows: list[slice], columns: list[slice]) -> float:
    """The largest |mine - expected| in units of the largest finite |expected| of its block;
    entries at +-TSC_INFINITY must be equal, and a block that is all zero must stay so (inf)."""
    if expected.ndim == 1:
        mine, expected, columns = mine[:, None], expected[:, None], [slice(0, 1)]
    worst = 0.0
    for r in rows:
        for c in columns:
            e, m = expected[r, c], mine[r, c]
            free = np.abs(e) >= TSC_INFINITY
            if np.any(m[free] != e[free]):
                return np.inf
            scale = np.abs(e[~free]).max(initial=0.0)
            diff = np.abs(m[~free] - e[~free]).max(initial=0.0)
            if diff > 0.0:
                worst = max(worst, diff / scale if scale > 0.0 else np.inf)
    return worst


def compare(tsc, qp_data, robot_model, q, v, ref) -> dict[str, float]:
    expected = python_qp(tsc, q, v, ref)
    mine = casadi_qp(qp_data, expected["inputs"], q, v, pack_reference(ref))
    return {name: mismatch(mine[name], expected[name], *layout_blocks(robot_model.n_joints, name))
            for name in ("P", "q_cost", "A", "l", "u")}


@pytest.mark.parametrize("case", CONTACTS)
def test_qp_data_equals_the_python_tsc(tsc, qp_data, robot_model, case):
    worst = dict.fromkeys(("P", "q_cost", "A", "l", "u"), 0.0)
    for seed in SEEDS:
        q, v, ref = random_case(robot_model, CONTACTS[case], np.random.default_rng(seed))
        for name, value in compare(tsc, qp_data, robot_model, q, v, ref).items():
            worst[name] = max(worst[name], value)
    print(f"{case}: worst mismatch per output (fraction of its block's largest entry) {worst}")
    assert all(value <= TOLERANCE for value in worst.values()), worst


def test_p_is_exactly_symmetric_and_free_rows_are_the_infinity(tsc, qp_data, robot_model):
    q, v, ref = random_case(robot_model, CONTACTS["left swing"], np.random.default_rng(11))
    expected = python_qp(tsc, q, v, ref)
    mine = casadi_qp(qp_data, expected["inputs"], q, v, pack_reference(ref))
    assert np.array_equal(mine["P"], mine["P"].T)
    free = constraint_blocks(robot_model.n_joints)["left_contact"].slice
    assert np.all(mine["l"][free] == -TSC_INFINITY) and np.all(mine["u"][free] == TSC_INFINITY)
    for name in ("A", "l", "u", "P", "q_cost"):
        assert np.isfinite(mine[name]).all(), name


def test_the_comparison_refuses_a_wrong_row_weight_or_sign(tsc, qp_data, robot_model, config):
    """The tolerance is no blanket: a swapped pair of rows, one flipped sign, a weight 1 % off
    (in the function's own config) each miss it by at least three orders of magnitude."""
    q, v, ref = random_case(robot_model, CONTACTS["right swing"], np.random.default_rng(21))
    expected = python_qp(tsc, q, v, ref)
    p = pack_reference(ref)
    mine = casadi_qp(qp_data, expected["inputs"], q, v, p)
    n_joints = robot_model.n_joints
    rows = constraint_blocks(n_joints)
    contact = rows["left_contact"].offset

    def refused(name: str, wrong: np.ndarray) -> bool:
        return mismatch(wrong, expected[name], *layout_blocks(n_joints, name)) > 1e3 * TOLERANCE

    swapped = mine["A"].copy()
    swapped[[contact, contact + 1]] = swapped[[contact + 1, contact]]
    assert refused("A", swapped)
    flipped = mine["l"].copy()
    flipped[contact + 3] *= -1.0
    assert refused("l", flipped)
    flipped = mine["q_cost"].copy()
    flipped[decision_blocks(n_joints)["left_wrench"].slice] *= -1.0
    assert refused("q_cost", flipped)
    for task in ("com", "torso", "swing_foot", "posture"):
        gains = getattr(config.tsc, task)
        wrong_cfg = dataclasses.replace(config.tsc, **{task: dataclasses.replace(gains, weight=1.01 * gains.weight)})
        wrong = casadi_qp(build_tsc_qp(robot_model, wrong_cfg), expected["inputs"], q, v, p)
        assert refused("P", wrong["P"]) or refused("q_cost", wrong["q_cost"]), task
    wrong_cfg = dataclasses.replace(config.tsc, force_weight=1.01 * config.tsc.force_weight)
    wrong = casadi_qp(build_tsc_qp(robot_model, wrong_cfg), expected["inputs"], q, v, p)
    assert refused("q_cost", wrong["q_cost"])


def test_unread_blocks_do_not_reach_the_qp(tsc, qp_data, robot_model):
    """A stance foot's swing target and a swing foot's reference wrench are not read: NaN there
    changes nothing (if_else selects, it does not multiply by the flag)."""
    q, v, ref = random_case(robot_model, CONTACTS["left swing"], np.random.default_rng(31))
    expected = python_qp(tsc, q, v, ref)
    p = pack_reference(ref)
    blocks = parameter_blocks(robot_model.n_joints)
    poisoned = p.copy()
    for name in ("right_swing_position", "right_swing_velocity", "right_swing_acceleration",
                 "right_swing_rotation", "left_reference_wrench"):
        poisoned[blocks[name].slice] = np.nan
    clean = casadi_qp(qp_data, expected["inputs"], q, v, p)
    dirty = casadi_qp(qp_data, expected["inputs"], q, v, poisoned)
    for name in clean:
        assert np.array_equal(clean[name], dirty[name]), name


def standing_case(robot_model):
    """The nominal stance, nearly still, holding its weight: a QP that OSQP solves."""
    q = robot_model.nominal_configuration.copy()
    v = np.random.default_rng(41).normal(0.0, 0.05, robot_model.nv)
    com = robot_model.com(q)
    soles = {s: robot_model.foot_placement(q, s).translation for s in SIDES}
    ref = TscReference(contact={s: True for s in SIDES}, com_position=com, com_velocity=np.zeros(3),
                       com_acceleration=np.zeros(3), torso_rotation=np.eye(3), torso_angular_velocity=np.zeros(3),
                       joint_positions=q[7:].copy(), wrench=static_wrenches(com, soles, robot_model.total_mass))
    return q, v, ref


def test_torques_are_those_of_the_tsc(tsc, qp_data, robot_model):
    """tau_map z + tau_offset is the torque of `TaskSpaceController.solve` for its solution z
    (clipped to the effort limits as solve clips them), and H_a qdd + C_a - J_c,a^T w at any z."""
    n_joints = robot_model.n_joints
    zb = decision_blocks(n_joints)
    rng = np.random.default_rng(51)
    cases = [standing_case(robot_model)] + [random_case(robot_model, contact, rng) for contact in CONTACTS.values()]
    solved = 0
    for q, v, ref in cases:
        expected = python_qp(tsc, q, v, ref)
        mine = casadi_qp(qp_data, expected["inputs"], q, v, pack_reference(ref))
        result = tsc.solve(q, v, ref)
        solved += result.ok
        z = np.concatenate([result.qdd] + [result.wrench[side] for side in SIDES])
        tau = np.clip(mine["tau_map"] @ z + mine["tau_offset"], -tsc.tau_max, tsc.tau_max)
        assert mismatch(tau, result.tau, [slice(0, n_joints)], []) <= TOLERANCE
        terms = expected["inputs"]
        z = rng.normal(0.0, 10.0, size(zb))
        by_formula = terms["H"][6:] @ z[zb["qdd"].slice] + terms["C"][6:]
        for side in SIDES:
            by_formula -= terms[f"{side}_sole_jacobian"][:, 6:].T @ z[zb[f"{side}_wrench"].slice]
        assert mismatch(mine["tau_map"] @ z + mine["tau_offset"], by_formula, [slice(0, n_joints)], []) <= TOLERANCE
        np.testing.assert_array_equal(mine["tau_map"], mine["A"][constraint_blocks(n_joints)["torques"].slice])
    assert solved >= 1  # the standing case at least: a solution z that is not zero


def rodrigues(angle: float, axis: np.ndarray) -> np.ndarray:
    k = pin.skew(axis)
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * k @ k


@pytest.mark.parametrize("angle", [0.0, 1e-300, 1e-20, 1e-12, 1e-8, 1e-6, 1e-4, 1e-2, 0.7, np.pi / 2 - 1e-9,
                                   np.pi / 2 + 1e-9, 2.5, np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-9,
                                   np.pi - 1e-12, np.pi])
def test_log3_is_exact_to_rounding_near_zero_and_near_pi(angle):
    rotation = ca.SX.sym("R", 3, 3)
    f = ca.Function("log3", [rotation], [log3(rotation)])
    rng = np.random.default_rng(61)
    axes = [np.eye(3)[i] for i in range(3)] + [np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)]
    axes += [a / np.linalg.norm(a) for a in rng.normal(size=(50, 3))]
    for axis in axes:
        exact = angle * axis
        found = np.asarray(f(rodrigues(angle, axis))).ravel()
        error = np.abs(found - exact).max()
        if angle == np.pi:  # theta a and -theta a are the same rotation
            error = min(error, np.abs(found + exact).max())
        assert error <= 4 * np.finfo(float).eps * max(angle, np.finfo(float).tiny), (axis, found, exact)


def test_the_layout_is_the_tscs(tsc, robot_model):
    n_joints = robot_model.n_joints
    rows, columns = constraint_blocks(n_joints), decision_blocks(n_joints)
    assert (size(columns), size(rows)) == (tsc.n, tsc.m)
    assert rows["floating_base"].slice == tsc.rows_base and rows["torques"].slice == tsc.rows_torque
    assert columns["qdd"].slice == slice(0, tsc.nv)
    for side in SIDES:
        assert rows[f"{side}_contact"].slice == tsc.rows_contact[side]
        assert rows[f"{side}_cone"].slice == tsc.rows_cone[side]
        assert columns[f"{side}_wrench"].slice == tsc.cols_wrench[side]
    shapes = kinematic_terms(robot_model.nv)
    kin = function_inputs(tsc._kinematics(robot_model.nominal_configuration, np.zeros(robot_model.nv)))
    assert list(kin) == list(shapes)
    for name, value in kin.items():
        rows, cols = shapes[name]
        assert np.shape(value) == ((rows, cols) if cols > 1 else (rows,)), name


def test_pack_reference_refuses_bad_references(robot_model):
    q, v, ref = random_case(robot_model, CONTACTS["left swing"], np.random.default_rng(71))
    blocks = parameter_blocks(robot_model.n_joints)
    p = pack_reference(ref)
    assert p.shape == (size(blocks),)
    assert p[blocks["left_contact"].offset] == 0.0 and p[blocks["right_contact"].offset] == 1.0
    np.testing.assert_array_equal(p[blocks["torso_rotation"].slice].reshape(3, 3), ref.torso_rotation)
    np.testing.assert_array_equal(p[blocks["right_swing_rotation"].slice].reshape(3, 3), np.eye(3))
    with pytest.raises(ValueError, match="no swing target for foot 'left'"):
        pack_reference(dataclasses.replace(ref, swing={}))
    with pytest.raises(ValueError, match="com_velocity: shape"):
        pack_reference(dataclasses.replace(ref, com_velocity=np.zeros(2)))
    with pytest.raises(ValueError, match="right_reference_wrench: not finite"):
        pack_reference(dataclasses.replace(ref, wrench={"right": np.full(6, np.nan)}))


def test_a_packer_reused_across_contact_changes_packs_as_a_fresh_one(robot_model):
    """The packer writes a foot's unread blocks only when its contact changes: through stance,
    swing and back (each side, and flight), every vector equals that of a packer made for it."""
    from stepmpc.runtime.tsc_parameters import ReferencePacker

    packer = ReferencePacker(robot_model.n_joints)
    rng = np.random.default_rng(5)
    for case in ("double support", "left swing", "left swing", "double support", "right swing", "flight",
                 "double support"):
        _, _, ref = random_case(robot_model, CONTACTS[case], rng)
        assert packer.pack(ref).tobytes() == pack_reference(ref).tobytes(), case

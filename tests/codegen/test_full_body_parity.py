"""The CasADi full-body terms (adam's algorithms on the generated URDF) equal Pinocchio's and the
TSC's, in random and in singular states, and the comparison catches a wrong convention."""

import casadi as cs
import numpy as np
import pinocchio as pin
import pytest

from stepmpc.codegen.full_body import full_body_terms
from stepmpc.model import SIDES
from stepmpc.runtime.tsc import TaskSpaceController

TOLERANCE = 1e-9  # absolute and relative
OUTPUTS = ["H", "C", "com", "vcom", "Jcom", "com_drift", "base_rotation"] + [
    f"{side}_sole_{name}" for side in SIDES for name in ("position", "rotation", "jacobian", "drift")]
_WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(scope="module")
def terms(robot_model):
    return full_body_terms(robot_model)


@pytest.fixture(scope="module")
def tsc(robot_model, config):
    return TaskSpaceController(robot_model, config.tsc)


def leg_indices(robot_model, side):
    """Indices into the joint vector of one leg's joints (those supporting its sole)."""
    model = robot_model.model
    chain = model.supports[model.frames[robot_model.feet[side].sole].parentJoint]
    return [model.joints[j].idx_q - 7 for j in chain if j > 1]


def random_state(robot_model, seed, straight_legs=False):
    """q with a random unit quaternion, joints uniform within their limits (legs straight, knees
    at their 0 limit: the singular stance, if asked), and a random v."""
    rng = np.random.default_rng(seed)
    model = robot_model.model
    quaternion = rng.normal(size=4)
    joints = rng.uniform(model.lowerPositionLimit[7:], model.upperPositionLimit[7:])
    if straight_legs:
        for side in SIDES:
            joints[leg_indices(robot_model, side)] = 0.0
    q = robot_model.configuration(joints, rng.normal(size=3), quaternion / np.linalg.norm(quaternion))
    v = rng.normal(scale=2.0, size=robot_model.nv)
    return q, v


STATES = [(seed, False) for seed in range(6)] + [(seed, True) for seed in range(100, 103)]


def evaluate(terms, q, v) -> dict[str, np.ndarray]:
    return {name: np.array(value) for name, value in terms.call({"q": q, "v": v}).items()}


def pinocchio_terms(robot_model, q, v) -> dict[str, np.ndarray]:
    """The same quantities from Pinocchio, by other calls than the TSC's (CRBA, RNEA, the CoM
    Jacobian and first-order frame kinematics each on their own)."""
    model, data = robot_model.model, robot_model.model.createData()
    upper = np.triu(pin.crba(model, data, q))
    terms = {"H": upper + np.triu(upper, 1).T, "C": pin.nonLinearEffects(model, data, q, v).copy(),
             "Jcom": pin.jacobianCenterOfMass(model, data, q).copy()}
    zero = np.zeros(model.nv)
    terms["com"] = pin.centerOfMass(model, data, q, v, zero).copy()
    terms["vcom"], terms["com_drift"] = data.vcom[0].copy(), data.acom[0].copy()
    pin.forwardKinematics(model, data, q, v, zero)
    pin.updateFramePlacements(model, data)
    terms["base_rotation"] = data.oMi[1].rotation.copy()
    for side in SIDES:
        frame = robot_model.feet[side].sole
        terms[f"{side}_sole_position"] = data.oMf[frame].translation.copy()
        terms[f"{side}_sole_rotation"] = data.oMf[frame].rotation.copy()
        terms[f"{side}_sole_jacobian"] = pin.computeFrameJacobian(model, data, q, frame, _WORLD).copy()
        terms[f"{side}_sole_drift"] = pin.getFrameClassicalAcceleration(model, data, frame, _WORLD).vector.copy()
    return terms


def mismatches(got: dict, want: dict) -> list[str]:
    """Names of the outputs that differ beyond TOLERANCE (absolute and relative)."""
    return [name for name in OUTPUTS
            if not np.allclose(got[name].reshape(np.shape(want[name])), want[name], rtol=TOLERANCE, atol=TOLERANCE)]


def test_signature(terms, robot_model):
    assert terms.name() == "full_body_terms"
    assert terms.name_in() == ["q", "v"]
    assert terms.size_in(0) == (robot_model.nq, 1) and terms.size_in(1) == (robot_model.nv, 1)
    assert terms.name_out() == OUTPUTS
    nv = robot_model.nv
    assert terms.size_out("H") == (nv, nv) and terms.size_out("Jcom") == (3, nv)
    assert terms.size_out("left_sole_jacobian") == (6, nv) and terms.size_out("right_sole_drift") == (6, 1)


@pytest.mark.parametrize("seed, straight_legs", STATES)
def test_equals_pinocchio(terms, robot_model, seed, straight_legs):
    q, v = random_state(robot_model, seed, straight_legs)
    got, want = evaluate(terms, q, v), pinocchio_terms(robot_model, q, v)
    assert mismatches(got, want) == []


@pytest.mark.parametrize("seed, straight_legs", [STATES[0], STATES[-1]])
def test_equals_the_tsc_kinematics(terms, robot_model, tsc, seed, straight_legs):
    q, v = random_state(robot_model, seed, straight_legs)
    got = evaluate(terms, q, v)
    kin = tsc._kinematics(q, v)
    tsc = {name: kin[name] for name in ("H", "C", "com", "vcom", "Jcom", "com_drift", "base_rotation")}
    for side in SIDES:
        foot = kin["feet"][side]
        tsc.update({f"{side}_sole_position": foot["pose"].translation, f"{side}_sole_rotation": foot["pose"].rotation,
                    f"{side}_sole_jacobian": foot["jac"], f"{side}_sole_drift": foot["drift"]})
    assert mismatches(got, tsc) == []


def _quaternion_wxyz(robot_model, q, v):
    q = q.copy()
    q[3:7] = np.roll(q[3:7], 1)
    return q, v


def _base_velocity_in_world(robot_model, q, v):
    rotation = pin.Quaternion(q[3:7]).toRotationMatrix()
    v = v.copy()
    v[:3], v[3:6] = rotation @ v[:3], rotation @ v[3:6]
    return q, v


def _legs_swapped(robot_model, q, v):
    left, right = leg_indices(robot_model, "left"), leg_indices(robot_model, "right")
    q, v = q.copy(), v.copy()
    for vector, start in ((q, 7), (v, 6)):
        vector[start + np.r_[left, right]] = vector[start + np.r_[right, left]]
    return q, v


@pytest.mark.parametrize("mistake", [_quaternion_wxyz, _base_velocity_in_world, _legs_swapped])
def test_a_wrong_convention_is_caught(terms, robot_model, mistake):
    """The same comparison fails when the state is read in another convention (the quaternion
    as wxyz, the base velocity in world axes, the legs' joint order swapped)."""
    q, v = random_state(robot_model, 0)
    wrong = evaluate(terms, *mistake(robot_model, q, v))
    assert mismatches(wrong, pinocchio_terms(robot_model, q, v)) != []


def test_generated_c_is_deterministic(terms, robot_model, tmp_path):
    def emit(function, folder):
        folder.mkdir()
        generator = cs.CodeGenerator("full_body_terms.c")
        generator.add(function)
        generator.generate(f"{folder}/")
        return (folder / "full_body_terms.c").read_bytes()

    assert emit(terms, tmp_path / "a") == emit(full_body_terms(robot_model), tmp_path / "b")

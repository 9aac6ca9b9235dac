"""The generated TSC (generated/src/stepmpc_tsc*.c, DAQP, runtime/tsc_generated.py) against the
Python TSC (runtime/tsc.py): its QP data at random states, its torques solving the same problems in
order (DAQP in both, warm started alike), both generated solvers in one C program, its C test
program against the binding, bad inputs, and a library from other settings refused."""

import dataclasses
import json
import subprocess

import numpy as np
import pinocchio as pin
import pytest

from stepmpc.codegen import tsc_codegen
from stepmpc.codegen.build import ensure_built
from stepmpc.lmpc_library import LibraryNotBuilt
from stepmpc.model import GRAVITY, SIDES
from stepmpc.runtime.tsc import FootTarget, TaskSpaceController, TscReference, static_wrenches
from stepmpc.runtime.tsc_generated import GeneratedTsc
from stepmpc.runtime.tsc_parameters import pack_reference

from test_tsc_qp_data import CONTACTS, layout_blocks, mismatch, python_qp, random_case

# The C fills the QP from its own full-body terms (CasADi, from the URDF), the Python TSC from
# Pinocchio's: the same numbers to rounding. Measured 2026-12-16 over 20 random cases: within
# 4.8e-15 of each block's largest entry.
QP_TOLERANCE = 1e-13
# Torques of the two DAQP solves of one problem (N m). The solves take the same active-set steps
# on data equal to rounding, so they end within rounding of each other: measured up to 3.8e-12 N m
# on random states (P's condition number ~1e7 amplifies the data's rounding).
TAU_TOLERANCE = 1e-8


@pytest.fixture(scope="module")
def generated(robot_model, config):
    return GeneratedTsc(robot_model, config.tsc)


def gait_problems(robot_model, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray, TscReference]]:
    """`count` consecutive problems of a synthetic gait near the nominal stance (joints off by
    0.05 rad, velocities of 0.2 rad/s, the base tilted by up to 0.05 rad), the contacts cycling
    through double support, left swing, double support and right swing, 5 problems each: the
    weight on the stance feet, a swing target 3 cm off the swing sole."""
    rng = np.random.default_rng(seed)
    nominal = robot_model.nominal_configuration
    phases = [CONTACTS["double support"], CONTACTS["left swing"], CONTACTS["double support"],
              CONTACTS["right swing"]]
    problems = []
    for k in range(count):
        contact = phases[(k // 5) % len(phases)]
        q = nominal.copy()
        q[3:7] = pin.Quaternion(pin.exp3(rng.normal(0.0, 0.03, 3))).coeffs()
        q[7:] += rng.normal(0.0, 0.05, robot_model.n_joints)
        v = rng.normal(0.0, 0.2, robot_model.nv)
        com = robot_model.com(q)
        soles = {side: robot_model.foot_placement(q, side) for side in SIDES}
        if all(contact.values()):
            wrench = static_wrenches(com, {side: s.translation for side, s in soles.items()}, robot_model.total_mass)
        else:
            wrench = {side: np.array([0.0, 0.0, robot_model.total_mass * GRAVITY, 0.0, 0.0, 0.0])
                      for side in SIDES if contact[side]}
        swing = {side: FootTarget(position=soles[side].translation + rng.normal(0.0, 0.03, 3),
                                  velocity=rng.normal(0.0, 0.3, 3), rotation=soles[side].rotation)
                 for side in SIDES if not contact[side]}
        ref = TscReference(contact=contact, com_position=com + rng.normal(0.0, 0.01, 3),
                           com_velocity=rng.normal(0.0, 0.1, 3), com_acceleration=np.zeros(3),
                           torso_rotation=np.eye(3), torso_angular_velocity=np.zeros(3),
                           joint_positions=nominal[7:].copy(), wrench=wrench, swing=swing)
        problems.append((q, v, ref))
    return problems


def problem_vector(q, v, ref) -> np.ndarray:
    """One problem as the C test programs read it: q, v, p."""
    return np.concatenate([q, v, pack_reference(ref)])


def test_qp_data_equals_the_python_tsc(generated, robot_model, config):
    """The C's P, f, A, l, u against the Python TSC's buffers, and every output bitwise against
    the CasADi function the C was generated from (evaluated by CasADi in Python)."""
    function = tsc_codegen.build_function(config, robot_model)
    python = TaskSpaceController(robot_model, config.tsc)
    rng = np.random.default_rng(3)
    worst = dict.fromkeys(("P", "f", "A", "l", "u"), 0.0)
    for contact in CONTACTS.values():
        for _ in range(5):
            q, v, ref = random_case(robot_model, contact, rng)
            mine = generated.qp_data(q, v, ref)
            expected = python_qp(python, q, v, ref)
            for name in worst:
                theirs = "q_cost" if name == "f" else name
                worst[name] = max(worst[name], mismatch(mine[name], expected[theirs],
                                                        *layout_blocks(robot_model.n_joints, theirs)))
            by_casadi = function(q=q, v=v, p=pack_reference(ref))
            for name in tsc_codegen.OUTPUTS:
                value = mine["A"].T if name == "A_T" else mine[name]
                np.testing.assert_array_equal(value.reshape(by_casadi[name].shape), np.asarray(by_casadi[name]))
    print(f"worst mismatch per output (fraction of its block's largest entry): {worst}")
    assert all(value <= QP_TOLERANCE for value in worst.values()), worst


def daqp_controllers(robot_model, config, fallback: str = "hold") -> tuple[GeneratedTsc, TaskSpaceController]:
    """A fresh generated TSC and a fresh Python TSC solving with DAQP, `fallback` after a failed
    QP (tsc.infeasible_fallback; "hold": the QP's own answer)."""
    cfg = dataclasses.replace(config.tsc, solver=dataclasses.replace(config.tsc.solver, backend="daqp"),
                              infeasible_fallback=fallback)
    return GeneratedTsc(robot_model, cfg), TaskSpaceController(robot_model, cfg)


def compare_solutions(mine, theirs, tau_max) -> float:
    """The largest torque difference (N m) of two solutions of one problem."""
    for side in SIDES:
        np.testing.assert_allclose(mine.wrench[side], theirs.wrench[side], atol=1e-6)
    np.testing.assert_allclose(mine.qdd, theirs.qdd, atol=1e-6)
    assert np.all(np.abs(mine.tau) <= tau_max)
    return float(np.abs(mine.tau - theirs.tau).max())


def test_torques_equal_the_python_tsc_solving_a_gait_in_order(robot_model, config):
    """The same problems in the same order, so that both start every solve from the same active
    set (afresh where a foot's contact changes): the same iterations, the same solutions."""
    generated, python = daqp_controllers(robot_model, config)
    worst = 0.0
    for q, v, ref in gait_problems(robot_model, 60, seed=5):
        mine, theirs = generated.solve(q, v, ref), python.solve(q, v, ref)
        assert mine.ok and theirs.ok, (mine.status, theirs.status)
        assert mine.iterations == theirs.iterations
        worst = max(worst, compare_solutions(mine, theirs, python.tau_max))
    print(f"gait: torques within {worst:.2e} N m")
    assert worst <= TAU_TOLERANCE


def test_torques_equal_the_python_tsc_at_random_states(robot_model, config):
    """Random states and references far from any stance (`random_case`), each solved from scratch.
    Where both solve, the same solution. Away from double support, DAQP (either build) calls some
    of these QPs infeasible that are not: the other build solves them, to a point inside every
    row's bounds (measured 2026-12-16 over 25 cases per contact: no disagreement in double
    support, 9 in left swing, 1 in right swing, 10 in flight; both said infeasible in 5 more)."""
    rng = np.random.default_rng(9)
    worst, agreed, count = 0.0, 0, 0
    for contact in CONTACTS.values():
        for _ in range(6):
            q, v, ref = random_case(robot_model, contact, rng)
            generated, python = daqp_controllers(robot_model, config)
            mine, theirs = generated.solve(q, v, ref), python.solve(q, v, ref)
            count += 1
            if mine.ok and theirs.ok:
                worst = max(worst, compare_solutions(mine, theirs, python.tau_max))
            if mine.ok == theirs.ok:
                agreed += 1
                continue
            assert not all(contact.values()), (mine.status, theirs.status)
            solved = mine if mine.ok else theirs
            qp = generated.qp_data(q, v, ref)
            rows = qp["A"] @ np.concatenate([solved.qdd] + [solved.wrench[side] for side in SIDES])
            assert np.all(rows >= qp["l"] - 1e-6) and np.all(rows <= qp["u"] + 1e-6)
    print(f"random: {agreed} of {count} with the same verdict, torques within {worst:.2e} N m where both solved")
    assert agreed >= count // 2
    assert worst <= TAU_TOLERANCE


def test_a_failed_qp_solved_again_without_its_torque_rows(robot_model, config):
    """tsc.infeasible_fallback "relax_torque_limits": random states whose QP DAQP fails in both
    builds are solved again without the torque rows, by both builds alike (same solution), to a
    point inside every other row's bounds, the torques clipped to the effort limits."""
    rng = np.random.default_rng(9)
    relaxed = 0
    torque_rows = slice(6, 6 + robot_model.n_joints)
    for contact in CONTACTS.values():
        for _ in range(20):
            q, v, ref = random_case(robot_model, contact, rng)
            exact = [tsc.solve(q, v, ref) for tsc in daqp_controllers(robot_model, config)]
            if any(result.ok for result in exact):
                continue
            generated, python = daqp_controllers(robot_model, config, "relax_torque_limits")
            mine, theirs = generated.solve(q, v, ref), python.solve(q, v, ref)
            assert mine.ok and theirs.ok and mine.relaxed and theirs.relaxed, (mine.status, theirs.status)
            assert compare_solutions(mine, theirs, python.tau_max) <= TAU_TOLERANCE
            qp = generated.qp_data(q, v, ref)
            rows = qp["A"] @ np.concatenate([mine.qdd] + [mine.wrench[side] for side in SIDES])
            others = np.ones(len(rows), dtype=bool)
            others[torque_rows] = False
            assert np.all(rows[others] >= qp["l"][others] - 1e-6) and np.all(rows[others] <= qp["u"][others] + 1e-6)
            relaxed += 1
    assert relaxed >= 3  # the draw holds infeasible QPs (the check above would otherwise test nothing)


def test_both_generated_solvers_in_one_c_program(tmp_path, vectors, solver, robot_model, config):
    """solvers_test links libstepmpc_lmpc.a and libstepmpc_tsc.a and solves one problem of each:
    bitwise what the shared libraries give through the bindings."""
    build = ensure_built("native")
    q, v, ref = gait_problems(robot_model, 1, seed=13)[0]
    vectors[:1].astype("<f8").tofile(tmp_path / "lmpc.bin")
    problem_vector(q, v, ref).astype("<f8").tofile(tmp_path / "tsc.bin")
    result = subprocess.run([str(build / "solvers_test"), str(tmp_path / "lmpc.bin"), str(tmp_path / "tsc.bin")],
                            check=True, capture_output=True, text=True)
    printed = json.loads(result.stdout)
    solver.reset()
    lmpc = solver.solve_vector(vectors[0])
    tsc = GeneratedTsc(robot_model, config.tsc).solve(q, v, ref)
    assert printed["lmpc_status"] == 1 and printed["tsc_status"] == 1
    assert printed["lmpc_iterations"] == lmpc.iterations and printed["tsc_iterations"] == tsc.iterations
    np.testing.assert_array_equal(printed["lmpc_u0"], lmpc.u[0])
    np.testing.assert_array_equal(printed["tsc_tau"], tsc.tau)


def run_tsc_test(program: list[str], problems: np.ndarray, tmp_path, name: str) -> np.ndarray:
    """tsc_test's records (status, exit flag, iterations, z, tau per problem) for `problems`."""
    source = tmp_path / "problems.bin"
    problems.astype("<f8").tofile(source)
    subprocess.run([*program, str(source), str(tmp_path / name)], check=True, capture_output=True)
    return np.fromfile(tmp_path / name).reshape(len(problems), -1)


def test_c_test_program_gives_the_bindings_results(tmp_path, robot_model, config):
    problems = gait_problems(robot_model, 30, seed=17)
    records = run_tsc_test([str(ensure_built("native") / "tsc_test")], np.array([problem_vector(*p) for p in problems]),
                           tmp_path, "native.bin")
    binding = GeneratedTsc(robot_model, config.tsc)
    for record, (q, v, ref) in zip(records, problems):
        result = binding.solve(q, v, ref)
        assert record[0] == 1 and record[2] == result.iterations
        np.testing.assert_array_equal(record[-robot_model.n_joints:], result.tau)


def test_bad_inputs(generated, robot_model):
    q, v, ref = gait_problems(robot_model, 1, seed=19)[0]
    with pytest.raises(ValueError, match="no swing target for foot 'left'"):
        generated.solve(q, v, dataclasses.replace(ref, contact=CONTACTS["left swing"], swing={}))
    with pytest.raises(ValueError, match="TSC v: expected 24 finite values"):
        generated.solve(q, np.full_like(v, np.nan), ref)
    with pytest.raises(ValueError, match="TSC q: expected 25"):
        generated.solve(q[:-1], v, ref)
    with pytest.raises(ValueError, match="com_velocity: not finite"):
        generated.solve(q, v, dataclasses.replace(ref, com_velocity=np.full(3, np.inf)))
    unnormalised = q.copy()
    unnormalised[3:7] *= 1.1
    result = generated.solve(unnormalised, v, ref)
    assert not result.ok and "unit norm" in result.status and not generated.last_status.ok
    assert generated.solve(q, v, ref).ok  # and it solves again afterwards


def test_a_library_from_other_settings_is_refused(robot_model, config, tmp_path):
    heavier = dataclasses.replace(config.tsc, com=dataclasses.replace(config.tsc.com, weight=11.0))
    with pytest.raises(LibraryNotBuilt, match="other TSC settings"):
        GeneratedTsc(robot_model, heavier)
    # What the C does not embed may differ: the drivers' damping, the Python TSC's solver.
    runtime_only = dataclasses.replace(config.tsc, joint_kd=0.5, implementation="python",
                                       solver=dataclasses.replace(config.tsc.solver, backend="osqp"))
    GeneratedTsc(robot_model, runtime_only)
    with pytest.raises(LibraryNotBuilt, match="cannot load the TSC library .*missing.so"):
        GeneratedTsc(robot_model, config.tsc, tmp_path / "missing.so")

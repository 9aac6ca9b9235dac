"""The LMPC planner's problem from the controller's quantities, its plan sampled for the TSC."""

import time

import numpy as np
import pytest

from stepmpc.model import GRAVITY
from stepmpc.runtime.lmpc_worker import PlanWorker
from stepmpc.runtime.node import RuntimeNode
from stepmpc.runtime.planner import LmpcPlanner, nominal_steps
from stepmpc.runtime.stepping import capture_point_step
from stepmpc.runtime.terrain import FLAT, TerrainPlane
from stepmpc.sim.emulator import Emulator
from stepmpc.sim.inprocess import InProcessHardware


@pytest.fixture(scope="module")
def planner(config, robot_model):
    foot = config.robot.foot
    return LmpcPlanner(config.lmpc, robot_model.total_mass, foot.heel_length, foot.toe_length)


def problem(planner, robot_model, velocity=(0.3, 0.0), plane=FLAT):
    mass = robot_model.total_mass
    stance = np.array([0.0, -0.12, 0.0])
    com = np.array([0.02, -0.06, 0.58])
    eta = np.zeros(planner.horizon)
    eta[5] = 1
    first = np.array([0.1, 0.12, 0.0])
    return planner.parameters(
        com, np.array([*velocity, 0.0]), np.eye(3), np.zeros(3), stance, np.array([0, 0, mass * GRAVITY, 0, 0, 0]),
        eta, planner.cfg.nominal_ts, 0.58, plane, 0.0, 0.0,
        nominal_steps(first, "left", 0.0, np.array(velocity), 0.3, 0.25, plane), [0.0, 0.0, 0.0],
        now=0.0, plan_is_for_stance=False)


def test_reference_is_the_pendulum_about_the_stance_then_about_the_nominal_step(planner, robot_model):
    params = problem(planner, robot_model)
    omega2 = GRAVITY / 0.58
    # Orbital energy v^2 - omega^2 r^2 (per axis, r from the foot) is constant along a 3D LIPM.
    def energy(rows, foot):
        r = params.x_ref[rows, 0:2] - foot[:2]
        return params.x_ref[rows, 6:8] ** 2 - omega2 * r ** 2

    start = np.array([0.3, 0.0]) ** 2 - omega2 * (np.array([0.02, -0.06]) - [0.0, -0.12]) ** 2
    np.testing.assert_allclose(energy(slice(0, 5), params.x_t[12:15]), np.tile(start, (5, 1)), atol=1e-9)
    after = energy(slice(5, None), params.nominal_steps[0])  # the step of stage 5 acts from x_6 on
    np.testing.assert_allclose(after, np.tile(after[0], (len(after), 1)), atol=1e-9)
    assert not np.allclose(after[0], start)
    np.testing.assert_allclose(params.x_ref[:, 2], 0.58)
    np.testing.assert_allclose(params.x_t[12:15], [0.0, -0.12, 0.0])  # c: the stance sole
    # The second nominal step: one stride further, back across by the step width.
    np.testing.assert_allclose(params.nominal_steps[1], [0.1 + 0.3 * 0.3, 0.12 - 0.25, 0.0])


def test_plan_starts_at_the_state_and_is_sampled_between_stages(planner, robot_model):
    params = problem(planner, robot_model)
    solution = planner.solve(params, now=1.0)
    assert solution.status.usable, solution.status
    np.testing.assert_allclose(solution.x[0], params.x_t, atol=1e-9)
    start = planner.sample(1.0)
    np.testing.assert_allclose(start.com, params.x_t[0:3], atol=1e-9)
    ts = params.ts
    half = planner.sample(1.0 + 0.5 * ts)
    np.testing.assert_allclose(half.com, 0.5 * (solution.x[0, 0:3] + solution.x[1, 0:3]), atol=1e-9)
    np.testing.assert_allclose(half.wrench, solution.u[0])
    assert abs(solution.step1[2]) < 1e-6  # on the terrain plane z = 0
    late = planner.sample(1.0 + 100 * ts)  # past the horizon: the plan's end holds
    np.testing.assert_allclose(late.com, solution.x[-1, 0:3], atol=1e-9)


def test_on_a_slope_the_steps_and_the_com_reference_follow_the_terrain_plane(planner, robot_model):
    # Eq. (9): an 8 degree uphill plane through the stance sole (at the origin of the problem).
    slope = np.radians(8.0)
    normal = np.array([-np.sin(slope), 0.0, np.cos(slope)])
    plane = TerrainPlane(tuple(normal), float(normal @ np.array([0.0, -0.12, 0.0])))
    params = problem(planner, robot_model, plane=plane)
    np.testing.assert_allclose(params.plane_normal, normal)
    for step in params.nominal_steps:  # the regulariser's targets lie on the plane
        assert normal @ step == pytest.approx(plane.offset, abs=1e-12)
    heights = [plane.height(x, y) + 0.58 for x, y in params.x_ref[:, 0:2]]
    np.testing.assert_allclose(params.x_ref[:, 2], heights)  # nominal height above the plane under the CoM
    solution = planner.solve(params, now=0.0)
    assert solution.status.usable, solution.status
    for step in (solution.step1, solution.step2):
        assert normal @ step == pytest.approx(plane.offset, abs=1e-4)
    assert solution.step1[2] > 0.01  # a step forward up the slope is a step up


def single_stance(planner, robot_model, velocity: float):
    """Right foot at y = -0.125 m, CoM over it at rest height with forward velocity `velocity`
    (m/s), zero velocity command, the left foot's touchdown at stage 7 with the nominal steps the
    controller gives (the capture-point step, `stepping`): the plan from this state."""
    planner.reset()  # a walking sequence of its own: no earlier test's plan to linearise about ("plan")
    mass = robot_model.total_mass
    stance, height, ts = np.array([0.0, -0.125, 0.0]), 0.584, planner.cfg.nominal_ts
    com, com_velocity = np.array([0.0, -0.125, height]), np.array([velocity, 0.0, 0.0])
    eta = np.zeros(planner.horizon)
    eta[7] = 1
    first = capture_point_step(com, com_velocity, stance, "left", 7 * ts, 0.3, np.zeros(2), 0.0, 0.25, None)
    params = planner.parameters(
        com, com_velocity, np.eye(3), np.zeros(3), stance, np.array([0, 0, mass * GRAVITY, 0, 0, 0]), eta, ts,
        height, FLAT, 0.0, 0.0, nominal_steps(np.array([*first, 0.0]), "left", 0.0, np.zeros(2), 0.3, 0.25, FLAT),
        [0.0, 0.0, 0.0], now=0.0, plan_is_for_stance=False)
    solution = planner.solve(params, now=0.0)
    assert solution.status.usable, solution.status
    return solution, params


def test_plan_at_rest_holds_the_com_on_the_weight_and_keeps_the_nominal_step(planner, robot_model):
    solution, params = single_stance(planner, robot_model, 0.0)
    weight = robot_model.total_mass * GRAVITY
    # The CoM stays where it is until the step, then drifts toward the new foot (0.06 m inward).
    assert np.abs(solution.x[:9, 0:2] - solution.x[0, 0:2]).max() < 1e-3
    assert np.abs(solution.x[:, 0:2] - solution.x[0, 0:2]).max() < 0.01
    assert np.abs(solution.x[:, 2] - solution.x[0, 2]).max() < 1e-3
    assert np.abs(solution.u[:, 2] - weight).max() < 0.01 * weight  # F_z carries the weight
    assert np.abs(solution.u[:7, 0]).max() < 1.0  # no forward push on the stance foot (N)
    # No adaptation needed: the step stays at the capture-point step (in place: under the CoM).
    np.testing.assert_allclose(solution.step1[:2], params.nominal_steps[0, :2], atol=0.01)
    assert abs(solution.step1[0]) < 0.01


@pytest.mark.parametrize("velocity", [0.3, 0.5])
def test_a_forward_velocity_error_moves_the_step_ahead_of_the_com(planner, robot_model, velocity):
    """Zero command but moving forward: the step lands ahead of the CoM at touchdown (Ding et al.
    2022, sec. II-C: stepping, not the stance wrench, has to catch the CoM), further the faster."""
    solution, _ = single_stance(planner, robot_model, velocity)
    com_at_touchdown = solution.x[8, 0]  # x_8: the state when the step of stage 7 has landed
    assert solution.step1[0] > com_at_touchdown + 0.05 > 0.05
    slower, _ = single_stance(planner, robot_model, velocity - 0.2)
    assert solution.step1[0] > slower.step1[0] + 0.05


def _wait_for(worker):
    for _ in range(10_000):
        finished = worker.poll()
        if finished is not None:
            return finished
        time.sleep(0.001)
    raise AssertionError("the LMPC worker did not finish within 10 s")


def test_the_worker_thread_solves_the_plan_the_tick_would(planner, robot_model):
    params = problem(planner, robot_model)
    inline = planner.solver.solve(params)
    worker = PlanWorker(planner.solver)
    try:
        assert worker.idle and worker.poll() is None
        assert worker.submit(params, tag=(1.0, "right"))
        assert not worker.idle and not worker.submit(params, tag="second")  # one solve at a time, the first kept
        finished = _wait_for(worker)
        assert worker.poll() is None and worker.idle  # handed back once
        assert finished.tag == (1.0, "right") and finished.params is params and finished.solve_us > 0
        # Two solves of one problem, from different warm starts, agree to the solver's accuracy (OSQP
        # at eps 1e-5, config/lmpc.toml): about 5e-4 m/s here, in the planned CoM velocity.
        np.testing.assert_allclose(finished.solution.x, inline.x, atol=2e-3)
        np.testing.assert_allclose(finished.solution.step1, inline.step1, atol=2e-3)
        # From the same (cold) start, the worker's solve is the tick's, bit for bit.
        cold = planner.solver.solve(params, cold_start=True)
        assert worker.submit(params, tag=None, cold_start=True)
        on_worker = _wait_for(worker).solution
        for name in ("x", "u", "step1", "step2", "delta_c_1", "delta_c_2"):
            np.testing.assert_array_equal(getattr(on_worker, name), getattr(cold, name))
        assert (on_worker.status, on_worker.iterations, on_worker.objective) == (cold.status, cold.iterations,
                                                                                 cold.objective)
        # A bad problem raises in the caller's thread, as the solve in the tick does, and is not submitted.
        params.x_t[0] = np.nan
        with pytest.raises(ValueError, match="x_t"):
            worker.submit(params, tag=None)
        assert worker.idle and worker.poll() is None
    finally:
        worker.close()
    assert not worker.submit(problem(planner, robot_model), tag=None)  # closed


def test_plan_linearisation_reads_the_previous_plan_with_each_stages_foot(config, robot_model):
    """linearisation = "plan": stage k about the previous plan at its time, c the foot standing at
    stage k; before the first plan x_t and the weight, the feet at the nominal steps."""
    import dataclasses

    foot = config.robot.foot
    cfg = dataclasses.replace(config.lmpc, linearisation="plan")
    planner = LmpcPlanner(cfg, robot_model.total_mass, foot.heel_length, foot.toe_length)
    first = problem(planner, robot_model)  # one step, at stage 5
    np.testing.assert_array_equal(first.x_lin[:, :12], np.tile(first.x_t[:12], (planner.horizon, 1)))
    np.testing.assert_array_equal(first.u_lin, np.tile(first.u_t, (planner.horizon, 1)))
    np.testing.assert_array_equal(first.x_lin[:5, 12:15], np.tile(first.x_t[12:15], (5, 1)))
    np.testing.assert_array_equal(first.x_lin[5:, 12:15], np.tile(first.nominal_steps[0], (5, 1)))
    plan = planner.solve(first, now=2.0)
    assert plan.status.usable, plan.status
    eta, ts, n = first.eta, first.ts, planner.horizon
    x_lin, u_lin = planner.plan_linearisation(first.x_t, first.u_t, eta, ts, 2.0 + 0.5 * ts, first.nominal_steps, True)
    middle = 0.5 * (plan.x[:n] + plan.x[1:])  # half a stage later: between the plan's stages
    np.testing.assert_allclose(x_lin[:, :12], middle[:, :12], atol=1e-12)
    np.testing.assert_array_equal(u_lin, plan.u)
    np.testing.assert_array_equal(x_lin[5:, 12:15], np.tile(plan.step1, (5, 1)))  # the new foot's lever
    # A touchdown since: the plan's second step is this problem's first.
    x_lin, _ = planner.plan_linearisation(first.x_t, first.u_t, eta, ts, 2.0, first.nominal_steps, False)
    np.testing.assert_array_equal(x_lin[:5, 12:15], np.tile(first.x_t[12:15], (5, 1)))
    np.testing.assert_array_equal(x_lin[5:, 12:15], np.tile(plan.step2, (5, 1)))


class _Recording(InProcessHardware):
    """The in-process hardware, keeping every command sent."""

    def __init__(self, emulator, duration):
        super().__init__(emulator, duration)
        self.sent = []

    def send(self, command) -> None:
        self.sent.append(np.concatenate([command.tau_ff, command.qd_des]))
        super().send(command)


def test_on_the_worker_the_re_plan_is_handed_over_after_the_command_and_after_step_is_optional(config, monkeypatch):
    """The realtime configuration, made deterministic by a poll that waits for a running solve
    (each plan adopted at the tick after its re-plan): the node runs `Controller.after_step`, which
    builds and submits the re-plan once the command is out; a caller that never runs it gets the
    same problems from the next `step`, so the same commands, bit for bit."""
    poll = PlanWorker.poll

    def waiting_poll(worker):
        while (finished := poll(worker)) is None and not worker.idle:
            time.sleep(1e-4)
        return finished

    monkeypatch.setattr(PlanWorker, "poll", waiting_poll)
    runs = {}
    for after_step in (True, False):
        hardware = _Recording(Emulator(config, "walk"), 2.0)
        node = RuntimeNode(config, "lmpc", hardware, lmpc_thread=True)
        controller = node.controller
        handed_over = []  # per tick: did the re-plan reach the worker in after_step, not in step?
        if after_step:
            def watched_after_step(step_done=controller.after_step):
                idle = controller.stepping._worker.idle
                step_done()
                handed_over.append(idle and not controller.stepping._worker.idle)
            controller.after_step = watched_after_step
        else:
            controller.after_step = lambda: None
        try:
            node.run()
        finally:
            node.close()
        assert hardware.emulator.fall is None
        runs[after_step] = (np.array(hardware.sent), len(controller.counters.lmpc_solve_at), sum(handed_over))
    (with_after, solves, handed), (without_after, solves_without, _) = runs[True], runs[False]
    # every re-plan went to the worker in after_step (the run's last may end unpolled)
    assert solves > 20 and handed - solves in (0, 1)
    assert solves_without == solves
    np.testing.assert_array_equal(with_after, without_after)

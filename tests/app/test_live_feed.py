"""The live view's feed, over a real Zenoh link on loopback, as `stepmpc session --live` wires it:
the emulator's peer listens, the runtime's peer connects to it and puts its EstimateAndPlan, the
live view connects as a client; the ground truth and the runtime's estimate and plan reach the
view through the emulator's peer, and the view draws the estimated robot, the planned footstep
and the LMPC's steps (the Rerun entities of `stepmpc view`'s replay get data)."""

import time

import numpy as np
import pytest

from stepmpc.config.scenario import load_scenario
from stepmpc.link import Publisher, free_tcp_endpoint, keys, open_session
from stepmpc.messages import EstimateAndPlan, GroundTruth
from stepmpc.model import RobotModel

WAIT_S = 10.0  # loopback connects and subscribes in well under a second


@pytest.fixture
def link():
    """(emulator, runtime, viewer) Zenoh sessions: two peers and a client of the emulator's."""
    endpoint = free_tcp_endpoint()
    sessions = [open_session("peer", [endpoint], ())]
    sessions += [open_session("peer", (), [endpoint]), open_session("client", (), [endpoint])]
    yield sessions
    for session in reversed(sessions):
        session.close()


def _truth(seq: int, hw_time: float) -> GroundTruth:
    return GroundTruth(seq=seq, hw_time=hw_time, base_position=np.array([0.0, 0.0, 0.93]), contact=np.ones(2))


def _estimate(seq: int, hw_time: float) -> EstimateAndPlan:
    return EstimateAndPlan(seq=seq, hw_time=hw_time, base_position=np.array([0.02, -0.01, 0.92]),
                           com_position=np.array([0.02, 0.0, 0.86]), capture_point=np.array([0.05, 0.0, 0.0]),
                           stance_side=0, has_step_target=True, step_target=np.array([0.3, -0.1, 0.0]),
                           has_plan=True, plan_time=hw_time, plan_steps=np.array([[0.3, -0.1, 0.0], [0.55, 0.1, 0.0]]))


def test_the_live_view_draws_the_runtimes_estimate_and_plan(config, link, tmp_path):
    import rerun as rr
    from rerun.chunk import RrdReader

    from stepmpc.app.scene import SceneTracker, terrain_mesh
    from stepmpc.app.view import LiveFeed, RerunScene

    emulator, runtime, viewer = link
    robot_id = config.hardware.link.robot_id
    k = keys(robot_id)
    truths = Publisher(emulator, k.ground_truth, robot_id)
    estimates = Publisher(runtime, k.estimate_plan, robot_id, drop_when_congested=True)
    terrain = load_scenario("walk").terrain
    feed = LiveFeed(viewer, robot_id, SceneTracker(RobotModel(config.robot), terrain))
    frame, seq, deadline = None, 0, time.monotonic() + WAIT_S
    try:
        while time.monotonic() < deadline:  # the truth of a tick, then the runtime's answer to it
            seq += 10
            truths.put(_truth(seq, 0.002 * seq))
            estimates.put(_estimate(seq - 10, 0.002 * (seq - 10)))
            frame = feed.next_frame(timeout=0.05)
            if frame is not None and frame.estimate_links is not None:
                break
    finally:
        feed.close()
        truths.undeclare()
        estimates.undeclare()
    assert frame is not None, "no ground truth reached the live view"
    assert frame.estimate_links is not None, "the runtime's estimate did not reach the live view"
    sent, base = _estimate(0, 0.0), config.robot.base_link
    assert np.allclose(frame.estimate_links[base].position, sent.base_position)  # posed from the estimate
    assert np.allclose(frame.truth_links[base].position, [0.0, 0.0, 0.93])  # and the truth from the truth
    assert frame.planned_step.side == "right" and np.array_equal(frame.planned_step.position, sent.step_target)
    assert np.array_equal(frame.plan_steps, sent.plan_steps) and frame.plan_com is None

    rr.init("stepmpc live test", spawn=False)
    recording = tmp_path / "live.rrd"
    rr.save(recording)
    view = RerunScene(feed.tracker.poser.shapes(), terrain_mesh(terrain), config.robot.foot)
    view.log(frame)
    rr.disconnect()
    drawn = set(RrdReader(recording).store().schema().entity_paths())
    assert {f"/world/estimate/{base}", "/world/plan/steps", "/world/footsteps", f"/world/truth/{base}"} <= drawn
    assert "/world/plan/com" not in drawn  # the LMPC's CoM path is not on the link

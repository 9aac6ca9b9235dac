"""The live view and the replay in Rerun's web viewer: `stepmpc live` (started by `stepmpc session
--live` and `stepmpc sim --live`) and `stepmpc view FILE.mcap`.

Rerun serves its viewer as a web page from this process (the viewer's web build ships in the
`rerun-sdk` wheel): no display is needed where the session runs; open the printed address in a
browser (on another machine: forward the two ports). The scene is `stepmpc.app.scene`'s, as in the
session's MCAP: the robot from the URDF's primitives posed each frame, the terrain, the feet, the
footsteps, the capture point, the CoM path, the push.

Live, the view runs in a process of its own, fed by the link's tools-only keys: the ground truth
(the emulator publishes it at the telemetry rate anyway) and the runtime's EstimateAndPlan (its
estimated robot, the swing foot's target and the LMPC plan's next two steps, at the telemetry
rate), drawn by the same code as the replay. The LMPC's planned CoM path is not on the link: the
replay of a session's MCAP draws it, the live view does not. Units SI; world frame x forward,
y left, z up.
"""

from __future__ import annotations

import argparse
import queue
import sys
import time
from pathlib import Path

import numpy as np

from stepmpc.commandline import LIVE_GRPC_PORT as GRPC_PORT
from stepmpc.commandline import LIVE_WEB_PORT as WEB_PORT
from stepmpc.commandline import live_view_url

from .scene import COLORS as RGBA
from .scene import FOOT_THICKNESS, FORCE_SCALE, PUSH_SCALE, SceneFrame, SceneTracker, SessionScene, Shape

TIMELINE = "hw_time"
CAMERA_POSITION, CAMERA_TARGET = (2.5, 1.6, 1.0), (1.1, 0.0, 0.5)  # m, world: the first camera


def register(subparsers: argparse._SubParsersAction) -> None:
    live = subparsers.add_parser("live", help="serve a live 3D view of a running session (Rerun web viewer)")
    live.add_argument("--connect", metavar="ENDPOINT", required=True, help="the emulator's Zenoh endpoint")
    live.add_argument("--scenario", default="default", metavar="NAME", help="its scenario (the terrain drawn)")
    _ports(live)
    live.set_defaults(func=run_live_command)
    view = subparsers.add_parser("view", help="replay a session's MCAP log in the 3D view (Rerun web viewer)")
    view.add_argument("log", metavar="FILE", help="a session.mcap (or a session directory)")
    _ports(view)
    view.set_defaults(func=run_view_command)


def _ports(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--web-port", type=int, default=WEB_PORT, help=f"the viewer's page (default {WEB_PORT})")
    parser.add_argument("--grpc-port", type=int, default=GRPC_PORT, help=f"its data stream (default {GRPC_PORT})")


def serve(name: str, web_port: int, grpc_port: int) -> str:
    """Start Rerun's data server and web viewer in this process; returns the viewer's address."""
    import rerun as rr

    import rerun.blueprint as rrb

    # One 3D view looking at the start from the front left (double-click the robot to follow it);
    # the panels folded away.
    blueprint = rrb.Blueprint(
        rrb.Spatial3DView(origin="/world", name="stepmpc", eye_controls=rrb.EyeControls3D(
            position=CAMERA_POSITION, look_target=CAMERA_TARGET, eye_up=(0.0, 0.0, 1.0))),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"))
    rr.init(f"stepmpc {name}", spawn=False)
    rr.serve_grpc(grpc_port=grpc_port, server_memory_limit="1GiB", default_blueprint=blueprint)
    rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=f"rerun+http://127.0.0.1:{grpc_port}/proxy")
    rr.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    return live_view_url(web_port, grpc_port)


class RerunScene:
    """Logs a scene to the current Rerun recording: the static parts once (the estimated robot's
    shapes with the first frame that has an estimate), then frame by frame."""

    def __init__(self, shapes: list[Shape], terrain_mesh: tuple[np.ndarray, np.ndarray], foot):
        import rerun as rr

        self.rr = rr
        self.foot = foot
        self.shapes = shapes
        vertices, triangles = terrain_mesh
        rr.log("world/terrain", rr.Mesh3D(vertex_positions=vertices, triangle_indices=triangles.reshape(-1, 3),
                                          albedo_factor=RGBA["terrain"]), static=True)
        self._log_shapes("truth")
        self._estimate_drawn = False

    def _log_shapes(self, source: str) -> None:
        rr = self.rr
        for shape in self.shapes:
            path = f"world/{source}/{shape.link}"
            if shape.kind == "box":
                rr.log(path, rr.Boxes3D(half_sizes=[0.5 * shape.size], centers=[shape.position],
                                        quaternions=[rr.Quaternion(xyzw=shape.quat_xyzw)], colors=RGBA[source],
                                        fill_mode="solid"), static=True)
            else:
                rr.log(path, rr.Cylinders3D(lengths=[shape.length], radii=[shape.radius], centers=[shape.position],
                                            quaternions=[rr.Quaternion(xyzw=shape.quat_xyzw)],
                                            colors=RGBA[source], fill_mode="solid"), static=True)

    def log(self, frame: SceneFrame) -> None:
        rr = self.rr
        if frame.estimate_links is not None and not self._estimate_drawn:
            self._log_shapes("estimate")
            self._estimate_drawn = True
        rr.set_time(TIMELINE, duration=frame.time)
        for source, links in (("truth", frame.truth_links), ("estimate", frame.estimate_links)):
            for name, pose in (links or {}).items():
                rr.log(f"world/{source}/{name}", rr.Transform3D(translation=pose.position,
                                                                quaternion=rr.Quaternion(xyzw=pose.quat_xyzw)))
        soles = np.array(list(frame.truth_soles.values()))
        on = frame.contact > 0.5
        rr.log("world/feet", rr.Points3D(soles, radii=0.02, colors=[RGBA["contact" if c else "swing"] for c in on]))
        rr.log("world/feet/force", rr.Arrows3D(origins=soles[on], vectors=frame.foot_force[on] * FORCE_SCALE,
                                               colors=RGBA["force"]))
        steps = list(frame.taken_steps) + ([frame.planned_step] if frame.planned_step is not None else [])
        colors = [RGBA["taken"]] * len(frame.taken_steps) + [RGBA["planned"]] * (frame.planned_step is not None)
        half = [0.5 * (self.foot.heel_length + self.foot.toe_length), 0.5 * self.foot.width, 0.5 * FOOT_THICKNESS]
        rr.log("world/footsteps", rr.Boxes3D(
            centers=[s.position + [0.0, 0.0, half[2]] for s in steps], half_sizes=[half] * len(steps),
            rotation_axis_angles=[rr.RotationAxisAngle(axis=[0, 0, 1], radians=s.yaw) for s in steps],
            colors=colors, fill_mode="solid"))
        rr.log("world/capture_point", rr.Points3D([frame.capture_point], radii=0.025, colors=RGBA["capture_point"]))
        rr.log("world/com_path", rr.LineStrips3D([frame.com_trail], colors=RGBA["com"], radii=0.005))
        if frame.plan_com is not None:
            rr.log("world/plan/com", rr.LineStrips3D([frame.plan_com], colors=RGBA["plan"], radii=0.005))
        if frame.plan_steps is not None:
            rr.log("world/plan/steps", rr.Points3D(frame.plan_steps, radii=0.025, colors=RGBA["plan"]))
        if frame.push is not None:
            point, force = frame.push
            rr.log("world/push", rr.Arrows3D(origins=[point - force * PUSH_SCALE], vectors=[force * PUSH_SCALE],
                                             colors=RGBA["push"], radii=0.01))
        else:
            rr.log("world/push", rr.Clear(recursive=False))


def _wait_forever(url: str) -> int:
    print(f"serving {url} (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        return 0


def run_view_command(args) -> int:
    from stepmpc.config import load_config

    from .session_mcap import read_session

    path = Path(args.log)
    if not path.exists():
        print(f"stepmpc view: no such log {path}", file=sys.stderr)
        return 2
    try:
        session = read_session(path)
    except Exception as err:  # not an MCAP, or not a session's: one line, no traceback
        print(f"stepmpc view: {path} is not a session log ({type(err).__name__}: {err})", file=sys.stderr)
        return 2
    config = load_config(args.config)
    with_estimate = session.runtime is not None and "estimate/q" in session.runtime
    scene = SessionScene(session.emulator.meta, config, with_estimate)
    url = serve(path.stem, args.web_port, args.grpc_port)
    view = RerunScene(scene.shapes, scene.terrain_mesh, config.robot.foot)
    for frame in scene.frames(session.emulator, session.runtime):
        view.log(frame)
    return _wait_forever(url)


STALE_ESTIMATE_S = 0.5  # s of hardware time after which the runtime's last estimate is no longer drawn


class LiveFeed:
    """The scene as the link shows it: the emulator's ground truth (tools-only key, telemetry rate)
    and the runtime's EstimateAndPlan (estimate_plan key), as SceneFrames. Zenoh's thread only
    decodes them into a queue; `next_frame` turns them into frames in the caller's thread. The
    session must reach the runtime's key through the hardware: a client of the hardware's peer."""

    def __init__(self, session, robot_id: int, tracker: SceneTracker):
        from stepmpc.link import keys, subscribe
        from stepmpc.messages import EstimateAndPlan, GroundTruth, decode

        self.tracker = tracker
        self._estimate: EstimateAndPlan | None = None
        self._inbox: queue.Queue = queue.Queue()  # GroundTruth and EstimateAndPlan, as they arrived

        def keep(kind: type, data: bytes) -> None:
            try:
                self._inbox.put(decode(kind, data, robot_id))
            except ValueError:
                pass

        k = keys(robot_id)
        self._subscribers = [subscribe(session, k.ground_truth, lambda data: keep(GroundTruth, data)),
                             subscribe(session, k.estimate_plan, lambda data: keep(EstimateAndPlan, data))]
        self._GroundTruth = GroundTruth

    def _next_truth(self, timeout: float | None):
        """The next ground truth in the queue, the runtime's messages before it kept (the newest);
        None when none came within `timeout` s (None: do not wait)."""
        while True:
            try:
                msg = self._inbox.get(timeout=timeout) if timeout is not None else self._inbox.get_nowait()
            except queue.Empty:
                return None
            if isinstance(msg, self._GroundTruth):
                return msg
            self._estimate = msg

    def _frame(self, truth) -> SceneFrame:
        estimate = self._estimate
        if estimate is None or estimate.hw_time < truth.hw_time - STALE_ESTIMATE_S:
            return self.tracker.frame(truth)
        row = {"q": self.tracker.model.configuration(estimate.joint_position, estimate.base_position,
                                                      estimate.base_quat_xyzw),
               "step_target": estimate.step_target if estimate.has_step_target else np.full(3, np.nan),
               "stance_side": estimate.stance_side}
        return self.tracker.frame(truth, row, {"steps": estimate.plan_steps} if estimate.has_plan else None)

    def next_frame(self, timeout: float) -> SceneFrame | None:
        """The frame of the newest ground truth (waiting up to `timeout` s for one), with the newest
        estimate and plan of the runtime, if one came in the last STALE_ESTIMATE_S; None when no
        ground truth came. Frames queued behind it are passed through the tracker (their touchdowns
        kept), not returned: a live view draws the present."""
        truth = self._next_truth(timeout)
        if truth is None:
            return None
        while (newer := self._next_truth(None)) is not None:
            self._frame(truth)
            truth = newer
        return self._frame(truth)

    def close(self) -> None:
        for subscriber in self._subscribers:
            subscriber.undeclare()


def run_live_command(args) -> int:
    """Serve the view and feed it the ground truth of the emulator at `args.connect`, and the
    runtime's estimate and plan routed by it, until Ctrl-C or SIGTERM."""
    import signal

    from stepmpc.config import load_config
    from stepmpc.config.scenario import load_scenario
    from stepmpc.link import open_session
    from stepmpc.model import RobotModel

    from .scene import terrain_mesh

    config = load_config(args.config)
    scenario = load_scenario(args.scenario, args.config)
    tracker = SceneTracker(RobotModel(config.robot), scenario.terrain)
    url = serve("live", args.web_port, args.grpc_port)
    view = RerunScene(tracker.poser.shapes(), terrain_mesh(scenario.terrain), config.robot.foot)
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # stopped by the session: as Ctrl-C
    # A client of the emulator's peer: Zenoh peers do not route between peers, a peer does for its clients.
    session = open_session("client", (), [args.connect])
    feed = LiveFeed(session, config.hardware.link.robot_id, tracker)
    print(f"live view: {url}", flush=True)
    try:
        while True:
            frame = feed.next_frame(timeout=0.5)  # a timeout: a signal is handled while nothing comes
            if frame is not None:
                view.log(frame)
    except KeyboardInterrupt:
        return 0
    finally:
        feed.close()
        session.close()

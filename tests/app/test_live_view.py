"""The live view as a user sees it: `stepmpc session --live` serves Rerun's web viewer, Debian's
headless Chromium opens it (software WebGL) and a screenshot shows the robot mid-walk on the
terrain. The screenshot is README's figure: with STEPMPC_LIVE_VIEW_FIGURE=PATH the test also
writes it there (docs/figures/live-view.png)."""

import base64
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from stepmpc.commandline import live_view_url

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (apt-get install chromium; .ci/run installs it)")

SECONDS = 4.0  # the walking command starts at 1 s: three seconds of walking
WINDOW = (1280, 720)
# Chromium throttles the rendering of a page nobody looks at; the viewer then ingests a frame at a time.
FLAGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--disable-renderer-backgrounding", "--disable-background-timer-throttling",
         "--disable-backgrounding-occluded-windows", f"--window-size={WINDOW[0]},{WINDOW[1]}"]


class Browser:
    """Headless Chromium driven over its DevTools protocol (one page)."""

    def __init__(self):
        import websocket

        self.profile = tempfile.mkdtemp(prefix="stepmpc-chromium-")
        self.process = subprocess.Popen([CHROMIUM, *FLAGS, "--remote-debugging-port=0",
                                         f"--user-data-dir={self.profile}", "about:blank"],
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = Path(self.profile) / "DevToolsActivePort"
        deadline = time.monotonic() + 30.0
        while not port_file.exists() or not port_file.read_text().strip():
            assert time.monotonic() < deadline and self.process.poll() is None, "chromium did not start"
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        targets = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json"))
        page = next(target for target in targets if target["type"] == "page")
        self.socket = websocket.create_connection(page["webSocketDebuggerUrl"], suppress_origin=True, timeout=60)
        self._id = 0

    def call(self, method: str, **params) -> dict:
        self._id += 1
        self.socket.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            reply = json.loads(self.socket.recv())
            if reply.get("id") == self._id:
                return reply.get("result", {})

    def screenshot(self) -> bytes:
        return base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])

    def close(self) -> None:
        self.socket.close()
        self.process.terminate()
        self.process.wait(10)
        shutil.rmtree(self.profile, ignore_errors=True)


def _pixels(png: bytes) -> np.ndarray:
    import io

    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)


def scene_pixels(png: bytes) -> tuple[int, int]:
    """(terrain, robot) pixel counts: the terrain's grey green, and the robot's bluish grey
    (stepmpc.app.view.RGBA, shaded; the background and the grid are neutral grey)."""
    rgb = _pixels(png)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    terrain = (g > r + 5) & (g > b + 15)
    robot = (np.abs(r - g) <= 6) & (b - r >= 6) & (b - r <= 25) & (r > 80) & (r < 215)
    return int(terrain.sum()), int(robot.sum())


def test_live_view_renders_the_robot_mid_walk(tmp_path):
    command = [sys.executable, "-m", "stepmpc.app.cli", "session", "--scenario", "walk", "--duration", str(SECONDS),
               "--live", "--no-plots", "--quiet", "--out", str(tmp_path)]
    session = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    browser = None
    try:
        deadline = time.monotonic() + 120.0
        while not (tmp_path / "summary.json").exists():  # the run is over; the view is held up
            assert session.poll() is None, session.stderr.read()
            assert time.monotonic() < deadline, "the session did not finish"
            time.sleep(0.5)
        summary = json.loads((tmp_path / "summary.json").read_text())
        assert summary["survived"] and summary["distance_m"] > 0.5, summary
        browser = Browser()
        browser.call("Emulation.setDeviceMetricsOverride", width=WINDOW[0], height=WINDOW[1], deviceScaleFactor=1,
                     mobile=False)
        browser.call("Page.navigate", url=live_view_url())
        # A bound for a slow machine, not a timing figure: under a loaded CI (load 5-6) 90 s was too short.
        deadline = time.monotonic() + 300.0
        previous = None
        while True:  # the viewer's page loads, then takes in the run: done when the 3D view stops changing
            time.sleep(3.0)
            png = browser.screenshot()
            terrain, robot = scene_pixels(png)
            view = _pixels(png)[60:-40]  # the 3D view, without the top bar (its latency figure) and the timeline
            drawn = terrain > 0.05 * WINDOW[0] * WINDOW[1] and robot > 1500
            if (drawn and previous is not None and np.array_equal(view, previous)) or time.monotonic() > deadline:
                break
            previous = view
        (tmp_path / "live-view.png").write_bytes(png)
        assert terrain > 0.05 * WINDOW[0] * WINDOW[1], f"no terrain drawn ({terrain} px): {tmp_path / 'live-view.png'}"
        assert robot > 1500, f"no robot drawn ({robot} px): {tmp_path / 'live-view.png'}"
        if os.environ.get("STEPMPC_LIVE_VIEW_FIGURE"):
            Path(os.environ["STEPMPC_LIVE_VIEW_FIGURE"]).write_bytes(png)
    finally:
        if browser is not None:
            browser.close()
        if session.poll() is None:
            session.send_signal(signal.SIGINT)  # Ctrl-C: the held view stops, the session exits
        assert session.wait(30) == 0

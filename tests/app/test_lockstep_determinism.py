"""Lockstep runs are identical by construction: a walking-push session run several times over
Zenoh, with both CPUs loaded by other processes, gives byte-identical emulator logs, and its
joint commands are bit for bit those of the same node run on the in-process emulator (whose
velocity command is bound to each packet by construction). The walking command starts at 1 s and
the push comes at 6 s of the `default` scenario: both must land on the same tick every time."""

import multiprocessing

import numpy as np
import pytest

from stepmpc.app.session import run_session
from stepmpc.config import load_config
from stepmpc.runtime.node import RuntimeNode
from stepmpc.sim.emulator import Emulator
from stepmpc.sim.inprocess import InProcessHardware

SCENARIO, SECONDS, RUNS = "default", 6.5, 3


def _spin(seconds: float) -> None:
    import time

    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


@pytest.fixture(scope="module")
def session_logs(tmp_path_factory):
    """The emulator logs of RUNS sessions, each run beside two busy processes (bounded in time)."""
    logs = []
    for run in range(RUNS):
        out = tmp_path_factory.mktemp(f"run{run}")
        load = [multiprocessing.Process(target=_spin, args=(120.0,), daemon=True) for _ in range(2)]
        for process in load:
            process.start()
        try:
            summary = run_session(SCENARIO, "lmpc", out_dir=out, duration=SECONDS, plots=False, progress=None)
        finally:
            for process in load:
                process.terminate()
                process.join()
        assert summary["survived"] and summary["deadline_misses"] == 0, summary
        logs.append(out / "emulator.npz")
    return logs


def first_difference(path_a, path_b) -> str:
    """The first log member (and row) where two session logs differ, for the failure message."""
    with np.load(path_a) as a, np.load(path_b) as b:
        for name in a.files:
            x, y = a[name], b[name]
            if x.shape != y.shape:
                return f"{name}: {x.shape} rows against {y.shape}"
            if not np.array_equal(x, y):
                rows = np.flatnonzero(np.any((x != y).reshape(len(x), -1), axis=1)) if x.ndim else []
                return f"{name}: first at row {rows[0] if len(rows) else '-'}"
    return "members equal, bytes differ"


def test_sessions_give_byte_identical_logs(session_logs):
    first = session_logs[0].read_bytes()
    for other in session_logs[1:]:
        assert other.read_bytes() == first, first_difference(session_logs[0], other)


def _mcap_messages(path) -> dict[str, list[tuple[int, bytes]]]:
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        messages = {}
        for _, channel, message in make_reader(stream).iter_messages():
            messages.setdefault(channel.topic, []).append((message.log_time, message.data))
    return messages


def test_session_mcaps_differ_only_in_wall_clock_timing(session_logs):
    """The session's MCAP: every channel but /runtime/timing (compute times, wall clock) has the same
    messages, byte for byte, in every run."""
    first = _mcap_messages(session_logs[0].parent / "session.mcap")
    assert first.pop("/runtime/timing")
    for other in session_logs[1:]:
        messages = _mcap_messages(other.parent / "session.mcap")
        messages.pop("/runtime/timing")
        assert messages.keys() == first.keys()
        for topic, rows in first.items():
            assert messages[topic] == rows, topic


def test_session_commands_equal_the_in_process_node(session_logs):
    config = load_config()
    hardware = InProcessHardware(Emulator(config, SCENARIO), SECONDS)
    sent = []
    send = hardware.send
    hardware.send = lambda command: (sent.append(command.tau_ff.copy()), send(command))
    node = RuntimeNode(config, "lmpc", hardware)
    try:
        node.run()
    finally:
        node.close()
    with np.load(session_logs[0]) as log:
        session_tau = log["command/tau_ff"]
    assert session_tau.shape == (len(sent), len(config.robot.actuated_joint_names))
    assert np.array_equal(session_tau, np.array(sent))

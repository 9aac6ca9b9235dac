"""`stepmpc session` when one of its processes dies: summary.json is written with what there is
and names which process ended and how; the emulator's log survives the runtime's death."""

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from stepmpc.app.session import SessionError, run_session
from stepmpc.session_log import read_log


def _child(command_word: str, timeout: float = 120.0) -> int:
    """The pid of this process's child running `stepmpc COMMAND_WORD`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for task in Path("/proc/self/task").iterdir():
            for pid in (task / "children").read_text().split():
                try:
                    argv = (Path("/proc") / pid / "cmdline").read_bytes().split(b"\0")
                except FileNotFoundError:
                    continue
                if b"stepmpc.app.cli" in argv and command_word.encode() in argv:
                    return int(pid)
        time.sleep(0.1)
    raise TimeoutError(f"no child running stepmpc {command_word}")


def _session_killing(tmp_path, victim: str, after_line: str):
    """Run a stand session in a thread and SIGKILL its `victim` process ("sim" or "runtime") 2 s
    after its standard output has `after_line`; the session's result (summary or exception)."""
    result = {}

    def run():
        try:
            result["summary"] = run_session("stand", "cp-bounded", out_dir=tmp_path, duration=30.0, plots=False,
                                            progress=None)
        except Exception as err:  # handed to the test
            result["error"] = err

    thread = threading.Thread(target=run)
    thread.start()
    pid = _child(victim)
    output = tmp_path / f"{victim}.out"
    deadline = time.monotonic() + 120.0
    while after_line not in (output.read_text() if output.exists() else "") and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(2.0)
    os.kill(pid, signal.SIGKILL)
    thread.join(120.0)
    assert not thread.is_alive()
    return result


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="finds the session's processes in /proc")
def test_a_killed_runtime_is_named_and_the_emulators_log_kept(tmp_path):
    result = _session_killing(tmp_path, "runtime", "velocity from")
    summary = result["summary"]
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    runtime, sim = summary["processes"]["runtime"], summary["processes"]["sim"]
    assert summary["first_to_end"] == "runtime" and summary["process_failed"]
    assert runtime["signal"] == "SIGKILL" and runtime["stopped_by_session"] is None
    assert sim["exit_code"] == 0 and sim["stopped_by_session"] == "SIGINT"
    assert read_log(tmp_path / "emulator.npz").meta["outcome"]["end"] == "interrupted"
    assert summary["end"] == "interrupted"


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="finds the session's processes in /proc")
def test_a_killed_emulator_still_gives_a_summary_and_one_clear_error(tmp_path):
    result = _session_killing(tmp_path, "sim", "waiting for an arm request")
    assert isinstance(result["error"], SessionError)
    assert "the emulator left no log (signal SIGKILL" in str(result["error"])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["survived"] is None and summary["first_to_end"] == "sim" and summary["process_failed"]
    assert summary["processes"]["sim"]["signal"] == "SIGKILL"
    assert summary["processes"]["runtime"]["stopped_by_session"] == "SIGINT"


def test_a_runtime_whose_hardware_goes_silent_exits_non_zero_with_one_line(tmp_path):
    # It used to exit 0: a robot that stops sending is a fault, not the end of a job.
    import subprocess
    import sys

    from stepmpc.link import free_tcp_endpoint

    endpoint = free_tcp_endpoint()
    cli = [sys.executable, "-m", "stepmpc.app.cli"]
    sim = subprocess.Popen(cli + ["sim", "--scenario", "stand", "--duration", "0.5", "--listen", endpoint, "--log",
                                  str(tmp_path / "e.npz")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        runtime = subprocess.run(cli + ["runtime", "--controller", "cp-bounded", "--scenario", "stand", "--connect",
                                        endpoint], capture_output=True, text=True, timeout=180)
    finally:
        sim_out, _ = sim.communicate(timeout=120)
    assert sim.returncode == 0 and json.loads(sim_out.splitlines()[-1])["end"] == "duration"
    assert runtime.returncode == 1
    assert runtime.stderr.strip().splitlines()[-1].endswith("the hardware went silent"), runtime.stderr
    assert json.loads(runtime.stdout.splitlines()[-1])["end"] == "silent"


# Put on the runtime's PYTHONPATH: its log writer (np.savez_compressed, the runtime's only caller)
# SIGKILLs its own process as it starts the log's second member, the first already on disk: a
# runtime killed while writing its log, as a push sweep's was under load (it left a 439-byte
# runtime.npz, and the session a BadZipFile traceback instead of a summary).
_KILLED_WHILE_WRITING = '''
import os
import signal

import numpy
import numpy.lib.format

_savez_compressed, _write_array = numpy.savez_compressed, numpy.lib.format.write_array
_members = []


def _killed_at_the_second_member(*args, **kwargs):
    _members.append(None)
    if len(_members) == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    return _write_array(*args, **kwargs)


def _savez_compressed_killed_midway(*args, **kwargs):
    numpy.lib.format.write_array = _killed_at_the_second_member
    return _savez_compressed(*args, **kwargs)


numpy.savez_compressed = _savez_compressed_killed_midway
'''


def test_a_runtime_killed_while_writing_its_log_leaves_none_and_the_summary_says_so(tmp_path, monkeypatch):
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(_KILLED_WHILE_WRITING)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(hook), os.environ.get("PYTHONPATH")])))
    out = tmp_path / "session"
    summary = run_session("stand", "cp-bounded", out_dir=out, duration=0.5, plots=False, progress=None)
    assert summary["processes"]["runtime"]["signal"] == "SIGKILL" and summary["process_failed"]
    assert summary["lost_logs"] == {"runtime.npz": "cut short (removed): the runtime ended (signal SIGKILL) "
                                                   "while writing it"}
    assert json.loads((out / "summary.json").read_text())["lost_logs"] == summary["lost_logs"]
    assert not (out / "runtime.npz").exists() and not (out / "runtime.npz.partial").exists()
    assert read_log(out / "emulator.npz").meta["outcome"]["end"] == "duration"
    assert summary["survived"]


def test_a_log_the_session_killed_its_process_writing_is_named_with_the_grace_it_had(tmp_path):
    from stepmpc.app.session import STOP_GRACE_S, _lost_log

    (tmp_path / "runtime.npz.partial").write_bytes(b"PK\x03\x04")
    ending = {"exit_code": -9, "signal": "SIGKILL", "stopped_by_session": "SIGKILL", "last_words": None}
    assert _lost_log(tmp_path / "runtime.npz", "runtime", ending) == (
        f"cut short (removed): the runtime was killed by the session (SIGKILL, {STOP_GRACE_S:g} s after its SIGINT) "
        "while writing it")
    assert not (tmp_path / "runtime.npz.partial").exists()
    assert _lost_log(tmp_path / "runtime.npz", "runtime", ending) == (
        "not written: the runtime ended (signal SIGKILL; its last words: None)")

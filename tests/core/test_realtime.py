"""`stepmpc.realtime`: garbage collected only between ticks, the GIL switch interval, the FIFO
priority of the tick and of the threads started for I/O (Zenoh's) and as workers, and a refused
priority that runs on the normal scheduler and says so."""

import errno
import gc
import os
import sys
import threading
import weakref

import pytest

from stepmpc.config.hardware import Realtime
from stepmpc.realtime import RealtimeProcess


class Node:
    """An object that can be part of a reference cycle (and be watched with a weakref)."""


def cyclic_garbage() -> weakref.ref:
    """A reference cycle nothing else refers to; only the garbage collector frees it."""
    a, b = Node(), Node()
    a.other, b.other = b, a
    return weakref.ref(a)


@pytest.fixture
def restore_interpreter():
    interval = sys.getswitchinterval()
    yield
    sys.setswitchinterval(interval)
    gc.enable()


def test_garbage_is_collected_between_ticks_only(restore_interpreter):
    process = RealtimeProcess(Realtime(priority=0, switch_interval=0.005, collect_between_ticks=True), "test")
    before_loop = cyclic_garbage()
    with process.tick_loop():
        assert before_loop() is None  # the set-up's garbage goes before the freeze
        assert not gc.isenabled() and gc.get_freeze_count() > 0
        in_tick = cyclic_garbage()
        allocations = [Node() for _ in range(3 * gc.get_threshold()[0])]  # what would trigger a collection
        assert in_tick() is not None
        process.between_ticks()
        assert in_tick() is None
        del allocations
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_automatic_collection_when_not_asked_to_collect_between_ticks(restore_interpreter):
    process = RealtimeProcess(Realtime(priority=0, switch_interval=0.005, collect_between_ticks=False), "test")
    with process.tick_loop():
        assert gc.isenabled() and gc.get_freeze_count() == 0


def test_start_sets_the_switch_interval_and_priority_0_asks_for_nothing(restore_interpreter, capsys):
    process = RealtimeProcess(Realtime(priority=0, switch_interval=0.0005, collect_between_ticks=True), "test")
    process.start()
    assert sys.getswitchinterval() == pytest.approx(0.0005)
    assert process.scheduling == {"policy": "normal", "priority": 0, "refused": None}
    assert capsys.readouterr().err == ""


def test_a_refused_priority_runs_on_the_normal_scheduler_and_says_so(restore_interpreter, monkeypatch, capsys):
    def refuse(*_args):
        raise PermissionError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    process = RealtimeProcess(Realtime(priority=20, switch_interval=0.005, collect_between_ticks=True), "stepmpc x")
    process.start()
    assert process.scheduling == {"policy": "normal", "priority": 0, "refused": "Operation not permitted"}
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("stepmpc x: SCHED_FIFO priority 20 refused") and "normal scheduler" in line
    with process.worker_threads():  # nothing to lower
        pass


def _fifo_permitted() -> bool:
    try:
        return os.sched_get_priority_max(os.SCHED_FIFO) >= 20 and os.geteuid() == 0
    except (AttributeError, OSError):
        return False


@pytest.mark.skipif(not _fifo_permitted(), reason="SCHED_FIFO needs root (CAP_SYS_NICE) here")
def test_the_tick_runs_fifo_zenoh_one_above_and_workers_one_below(restore_interpreter):
    # On a thread of its own: the test process's main thread never leaves the normal scheduler.
    seen = {}

    def realtime_thread():
        process = RealtimeProcess(Realtime(priority=20, switch_interval=0.005, collect_between_ticks=True), "test")
        process.start()
        ready = threading.Event()
        started = {}
        for name, block in (("io", process.io_threads), ("worker", process.worker_threads)):
            with block():
                started[name] = threading.Thread(target=ready.wait)
                started[name].start()
        seen["tick"] = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
        for name, thread in started.items():
            seen[name] = (os.sched_getscheduler(thread.native_id), os.sched_getparam(thread.native_id).sched_priority)
        seen["scheduling"] = process.scheduling
        ready.set()
        for thread in started.values():
            thread.join()

    thread = threading.Thread(target=realtime_thread)
    thread.start()
    thread.join()
    assert seen["scheduling"] == {"policy": "fifo", "priority": 20, "refused": None}
    assert seen["tick"] == (os.SCHED_FIFO, 20)
    assert seen["io"] == (os.SCHED_FIFO, 21)
    assert seen["worker"] == (os.SCHED_FIFO, 19)

"""A realtime process (`--realtime`): its threads' scheduling and its garbage collection.

A realtime run must answer each sensor packet before the next one goes out (2 ms at 500 Hz), and
three things the OS and the interpreter do by default can each take longer than that. What to do
instead is set in `[hardware.realtime]` (config/hardware.toml, `stepmpc.config.hardware.Realtime`):

- The scheduler. On a shared machine the normal scheduler lets other processes run first for a
  millisecond or more. `priority` > 0 puts the thread of the tick loop on SCHED_FIFO at that
  priority (it runs as soon as it is ready, before any normal process), Zenoh's threads one above
  it and the runtime's worker threads (the LMPC) one below. FIFO threads of one priority never
  preempt each other: at the tick's priority, Zenoh's receiving thread would leave a packet or a
  command on the socket until the tick thread sleeps, and a running solve would hold the
  packet's thread off the core until the solve ends. A thread inherits the policy of the thread
  that starts it, so a process calls `start()` first, opens its Zenoh session (the first session
  starts Zenoh's threads) inside `io_threads()` and starts its workers inside `worker_threads()`.
- The GIL. A thread that wants the interpreter (Zenoh's callback thread with a packet, the tick
  after a worker's Python) waits up to the switch interval for the thread holding it; Python's
  5 ms is two and a half ticks. `switch_interval` sets it for the process.
- The garbage collector. Its collections run inside whatever allocates next, a tick included, and
  a full one scans every live object: the logs that grow all run long (tens of ms by the end of a
  walk). With `collect_between_ticks` the set-up's objects are frozen (never scanned again),
  automatic collection is off inside `tick_loop()`, and `between_ticks()` collects the young
  generations when Python's own thresholds say so, where the loop has time to spare. Objects
  that reach the oldest generation are collected only after the loop; the tick's own garbage
  dies young.

A process refused the FIFO priority (no CAP_SYS_NICE, no rtprio limit: `ulimit -r`, or no
`sched_setscheduler` on the platform) says so on one line on stderr and runs on the normal
scheduler; `scheduling` records what it got, for the logs and the session summary.
"""

from __future__ import annotations

import contextlib
import gc
import os
import sys
from typing import Iterator

from .config.hardware import Realtime


def set_thread_priority(priority: int) -> None:
    """Put the calling thread (and the threads it starts from now on) on SCHED_FIFO at
    `priority` (1-99), or back on the normal scheduler for 0. Raises OSError when refused
    (PermissionError without CAP_SYS_NICE or an rtprio limit)."""
    if not hasattr(os, "sched_setscheduler"):
        raise OSError("this platform has no sched_setscheduler")
    if priority > 0:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    else:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


class RealtimeProcess:
    """The realtime settings of one process, `name` (e.g. "stepmpc runtime") in its messages.
    Call `start()` first thing, before the process opens a Zenoh session."""

    def __init__(self, settings: Realtime, name: str):
        self.settings = settings
        self.name = name
        # What the process got: "fifo" or "normal", the priority, and why FIFO was refused (or None).
        self.scheduling: dict = {"policy": "normal", "priority": 0, "refused": None}

    def start(self) -> None:
        """Set the GIL switch interval and the calling thread's priority (see the module text)."""
        sys.setswitchinterval(self.settings.switch_interval)
        priority = self.settings.priority
        if priority == 0:
            return
        try:
            set_thread_priority(priority)
        except OSError as err:
            reason = err.strerror or str(err)
            self.scheduling = {"policy": "normal", "priority": 0, "refused": reason}
            print(f"{self.name}: SCHED_FIFO priority {priority} refused ({reason}; it needs CAP_SYS_NICE or "
                  f"`ulimit -r`); running on the normal scheduler (hardware.realtime.priority = 0 to ask for "
                  f"nothing)", file=sys.stderr, flush=True)
            return
        self.scheduling = {"policy": "fifo", "priority": priority, "refused": None}

    def io_threads(self) -> contextlib.AbstractContextManager:
        """Threads started inside this block (Zenoh's) run one priority above the tick; the
        calling thread gets its own priority back after it."""
        return self._threads_at(+1)

    def worker_threads(self) -> contextlib.AbstractContextManager:
        """Threads started inside this block run one priority below the tick (the normal
        scheduler for priority 1); the calling thread gets its own priority back after it."""
        return self._threads_at(-1)

    @contextlib.contextmanager
    def _threads_at(self, offset: int) -> Iterator[None]:
        priority = self.scheduling["priority"]
        if priority == 0:
            yield
            return
        set_thread_priority(priority + offset)
        try:
            yield
        finally:
            set_thread_priority(priority)

    @contextlib.contextmanager
    def tick_loop(self) -> Iterator[None]:
        """The tick loop's block: with `collect_between_ticks`, what exists now is frozen and
        automatic collection is off inside it (call `between_ticks()` once a tick); both are
        undone after it."""
        if not self.settings.collect_between_ticks:
            yield
            return
        gc.collect()  # the set-up's own garbage, so that only live objects are frozen
        gc.freeze()
        was_enabled = gc.isenabled()
        gc.disable()
        try:
            yield
        finally:
            gc.unfreeze()
            if was_enabled:
                gc.enable()

    def between_ticks(self) -> None:
        """Where the tick loop has time to spare: collect the young generations when Python's
        own thresholds say so (the middle one every `threshold1` young collections, as
        automatic collection does), never the oldest. Nothing without `collect_between_ticks`."""
        if not self.settings.collect_between_ticks:
            return
        young, middle, _ = gc.get_count()
        young_threshold, middle_threshold, _ = gc.get_threshold()
        if young >= young_threshold:
            gc.collect(1 if middle >= middle_threshold else 0)

"""stepmpc.link.next_item: the lockstep wait (poll, then block) gets what another thread puts,
and gives up at its timeout."""

import queue
import threading
import time

import pytest

from stepmpc.link import next_item


def _put_later(inbox: queue.Queue, delay: float, item) -> threading.Thread:
    thread = threading.Thread(target=lambda: (time.sleep(delay), inbox.put(item)))
    thread.start()
    return thread


@pytest.mark.parametrize("delay", [0.0005, 0.05])  # while it polls; once it blocks
def test_an_item_put_by_another_thread_is_taken(delay):
    inbox: queue.Queue = queue.Queue()
    thread = _put_later(inbox, delay, "packet")
    assert next_item(inbox, timeout=5.0, poll=0.01) == "packet"
    thread.join()


def test_items_come_in_order_and_at_once_when_queued():
    inbox: queue.Queue = queue.Queue()
    for item in (1, 2, 3):
        inbox.put(item)
    assert [next_item(inbox, timeout=0.0, poll=0.01) for _ in range(3)] == [1, 2, 3]


@pytest.mark.parametrize("poll", [0.0, 0.01, 1.0])  # blocking only; polling, then blocking; polling longer than the timeout
def test_nothing_raises_empty_at_the_timeout(poll):
    inbox: queue.Queue = queue.Queue()
    start = time.perf_counter()
    with pytest.raises(queue.Empty):
        next_item(inbox, timeout=0.05, poll=poll)
    assert 0.05 <= time.perf_counter() - start < 0.5

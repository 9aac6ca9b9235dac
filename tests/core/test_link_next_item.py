"""stepmpc.link.next_item and poll_until: the lockstep waits (poll, then block or sleep) get what
another thread puts, and give up at their timeout."""

import queue
import threading
import time

import pytest

from stepmpc.link import next_item, poll_until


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


def _filled_later(box: list, delay: float, item) -> threading.Thread:
    thread = threading.Thread(target=lambda: (time.sleep(delay), box.append(item)))
    thread.start()
    return thread


def _take_all(box: list):
    return lambda: [box.pop(0) for _ in range(len(box))]


@pytest.mark.parametrize("delay", [0.0005, 0.05])  # while it polls; once it sleeps between tries
def test_poll_until_takes_what_arrives_from_another_thread(delay):
    box: list = []
    thread = _filled_later(box, delay, "command")
    start = time.perf_counter()
    assert poll_until(_take_all(box), start + 5.0, poll=0.01) == ["command"]
    assert time.perf_counter() - start < 1.0  # at once, not at the deadline (5 s)
    thread.join()


@pytest.mark.parametrize("poll", [0.0, 0.01, 1.0])  # sleeping only; polling, then sleeping; polling past the deadline
def test_poll_until_gives_the_empty_answer_at_its_deadline(poll):
    start = time.perf_counter()
    assert poll_until(_take_all([]), start + 0.05, poll=poll) == []
    assert 0.05 <= time.perf_counter() - start < 0.5

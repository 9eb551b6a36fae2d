"""hil.session.lockstep.TickJoin: ticks run in the delivering thread, in order, once complete; supervision errors."""
from __future__ import annotations

import threading
import time

import pytest

from hil.session.lockstep import Interrupted, LockstepTimeout, TickJoin


def join_of(ran: list, fail_at: int | None = None) -> TickJoin:
    def on_ready(k: int, items: list) -> None:
        if k == fail_at:
            raise ValueError(f"tick {k} failed")
        ran.append((k, items, threading.current_thread().name))

    return TickJoin(lambda k: [("a", k), ("b", k + 1)], on_ready)


def test_a_tick_runs_in_the_thread_that_completes_it():
    ran: list = []
    join = join_of(ran)
    join.open(2)
    join.put(("a", 0), "a0")
    assert ran == []
    worker = threading.Thread(target=join.put, args=(("b", 1), "b1"), name="zenoh-rx")
    worker.start()
    worker.join()
    assert ran == [(0, ["a0", "b1"], "zenoh-rx")]
    assert join.next_tick == 1


@pytest.mark.parametrize("order", [
    [("a", 1), ("b", 2), ("a", 0), ("b", 1)],  # tick 1 complete first: waits for tick 0
    [("b", 1), ("b", 2), ("a", 1), ("a", 0)],
])
def test_ticks_run_in_order_whatever_the_arrival_order(order):
    ran: list = []
    join = join_of(ran)
    join.open(2)
    for key in order:
        join.put(key, f"{key[0]}{key[1]}")
    assert [(k, items) for k, items, _ in ran] == [(0, ["a0", "b1"]), (1, ["a1", "b2"])]
    join.wait_past(1, 0.0)


def test_inputs_before_open_are_kept_and_ticks_past_the_end_never_run():
    ran: list = []
    join = join_of(ran)
    for k in range(3):
        join.put(("a", k), k)
        join.put(("b", k + 1), k)
    assert ran == []
    join.open(2)
    assert [k for k, _, _ in ran] == [0, 1]


def test_a_timeout_names_the_missing_inputs():
    join = join_of([])
    join.open(1)
    join.put(("a", 0), "a0")
    with pytest.raises(LockstepTimeout) as info:
        join.wait_past(0, 0.0)
    assert info.value.missing == [("b", 1)]
    assert join.waited_s(("a", 0)) is not None and join.waited_s(("b", 1)) is None


def test_an_interrupt_wakes_the_supervisor():
    join = join_of([])
    join.open(1)
    join.interrupt("liveliness_lost")
    with pytest.raises(Interrupted, match="liveliness_lost"):
        join.wait_past(0, 5.0)


def test_an_error_in_a_tick_closes_the_join_and_reaches_the_supervisor():
    ran: list = []
    join = join_of(ran, fail_at=0)
    join.open(2)
    join.put(("a", 0), "a0")
    join.put(("b", 1), "b1")  # the callback thread does not see the error
    join.put(("a", 1), "a1")
    join.put(("b", 2), "b2")
    assert ran == []
    with pytest.raises(ValueError, match="tick 0 failed"):
        join.wait_past(1, 5.0)


def test_close_stops_the_ticks_and_says_where():
    ran: list = []
    join = join_of(ran)
    join.open(3)
    join.put(("a", 0), 0)
    join.put(("b", 1), 0)
    assert join.close() == 1
    join.put(("a", 1), 1)
    join.put(("b", 2), 1)
    assert [k for k, _, _ in ran] == [0]


def test_wait_for_and_pop_take_one_input_before_the_run():
    join = join_of([])
    assert not join.wait_for(("b", 0), 0.0)
    join.put(("b", 0), "platform 0")
    assert join.wait_for(("b", 0), 0.0)
    assert join.pop(("b", 0)) == "platform 0"


def test_the_supervisor_wakes_for_its_tick_not_for_every_tick():
    """A wake-up of the supervising thread per tick is a thread switch per tick: only its own tick wakes it."""
    ran: list = []
    join = join_of(ran)
    wakes = []
    wait = join._cond.wait
    join._cond.wait = lambda timeout=None: (wakes.append(1), wait(timeout))[1]
    join.open(200)

    def feed() -> None:
        for k in range(200):
            join.put(("a", k), k)
            join.put(("b", k + 1), k)
            time.sleep(0.0005)  # ticks spread out, as they come: each could wake the supervisor

    feeder = threading.Thread(target=feed)
    feeder.start()
    join.wait_past(199, 10.0)
    feeder.join()
    assert len(ran) == 200
    assert len(wakes) < 20, f"{len(wakes)} wake-ups for 200 ticks"


def test_put_new_never_replaces_an_input_nor_fills_a_tick_that_ran():
    ran: list = []
    join = join_of(ran)
    join.open(2)
    assert join.put_new(("a", 0), "first", 0)
    assert not join.put_new(("a", 0), "second", 0)  # the first stays: the caller keeps the second elsewhere
    join.put(("b", 1), "b1")
    assert [(k, items) for k, items, _ in ran] == [(0, ["first", "b1"])]
    assert not join.put_new(("a", 0), "late", 0)  # tick 0 ran: it would wait there forever
    assert join.missing(1) == [("a", 1), ("b", 2)]

"""Lockstep: the session clock, and how each participant waits for its inputs of a tick.

One Zenoh round trip per tick. Tick k *is* plant/measurement seq k (t = k dt); the plant
adapter steps the clock and controller/command k (carrying measurement_seq k) is the tick's
acknowledgement. The platform's state depends on nothing of the tick, so it travels
PLATFORM_LEAD ticks ahead, in parallel with the measurement -> command exchange:

    runner:   lockstep/tick {phase: start, ticks_total: n}
    platform: states 0 .. LEAD-1 on start; state k+LEAD on measurement k       (states 0..n)
    plant:    measurement 0  (needs platform 0)
    controller: command k, status k  (needs measurement k and platform k)
    plant:    on command k (and platform k+1): steps [t_k, t_k+1], publishes measurement k+1,
              then plant/state k, the scene and events (off the critical path)
    plant:    lockstep/tick {phase: done | aborted}

Each tick runs in the Zenoh callback that completes its inputs (`TickJoin`): no hand-off to
another thread on the critical path. The main thread of each service only supervises.
The recorder only listens (at a lower OS priority). Every wait has a timeout, chosen so the
first alarm names the participant that stopped answering (see `Timeouts`), and a participant
that times out publishes a `lockstep_timeout` event; the plant then ends the run with phase
"aborted".
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any, Hashable

TICK_STREAM = ("lockstep", "tick")
# platform/state k + PLATFORM_LEAD goes out on plant/measurement k (states 0 .. LEAD-1 on the start
# tick): the platform never sits on the measurement -> command path, even when scheduled late.
PLATFORM_LEAD = 2
PHASE_START, PHASE_DONE, PHASE_ABORTED = "start", "done", "aborted"


@dataclass(frozen=True)
class Timeouts:
    """Per-wait timeouts from one `tick_s` (s), so the first alarm names the right participant.

    A data input of the tick (controller: platform k) waits `tick_s`; the plant, whose command
    may itself wait on the platform, waits 1.5x; a follower waiting for the clock itself (the
    next measurement) waits 3x, so a stalled controller or platform is named before the plant is.
    """

    tick_s: float = 2.0

    @property
    def input_s(self) -> float:
        return self.tick_s

    @property
    def plant_s(self) -> float:
        return 1.5 * self.tick_s

    @property
    def clock_s(self) -> float:
        return 3.0 * self.tick_s


class LockstepTimeout(TimeoutError):
    def __init__(self, missing: list[Hashable], waited_s: float):
        self.missing = missing
        self.waited_s = waited_s
        super().__init__(f"waited {waited_s:.2f} s for {missing}")


class Interrupted(RuntimeError):
    """A wait ended by a signal (run done/aborted, a peer's liveliness gone, shutdown)."""

    def __init__(self, reason: str, item: Any = None):
        self.reason = reason
        self.item = item
        super().__init__(reason)


class Mailbox:
    """Inputs keyed by (stream, seq), filled from Zenoh callbacks, taken by the loop in order."""

    def __init__(self, clock=time.monotonic):
        self._cond = threading.Condition()
        self._items: dict[Hashable, Any] = {}
        self._signal: tuple[str, Any] | None = None
        self._clock = clock

    def put(self, key: Hashable, item: Any) -> None:
        with self._cond:
            self._items[key] = item
            self._cond.notify_all()

    def interrupt(self, reason: str, item: Any = None) -> None:
        """Wake every wait with `Interrupted(reason)` until `clear_interrupt()`."""
        with self._cond:
            self._signal = (reason, item)
            self._cond.notify_all()

    def clear_interrupt(self) -> None:
        with self._cond:
            self._signal = None

    def has(self, key: Hashable) -> bool:
        with self._cond:
            return key in self._items

    def wait_for(self, key: Hashable, timeout_s: float) -> bool:
        """Until `key` is in (left there for a take); False on timeout or signal."""
        deadline = self._clock() + timeout_s
        with self._cond:
            while key not in self._items:
                remaining = deadline - self._clock()
                if remaining <= 0 or self._signal is not None:
                    return False
                self._cond.wait(remaining)
            return True

    def take(self, keys: list[Hashable], timeout_s: float | None) -> list[Any]:
        """Remove and return the items of `keys` once all are there; raise on timeout or signal."""
        start = self._clock()
        with self._cond:
            while True:
                if self._signal is not None:
                    raise Interrupted(*self._signal)
                if all(k in self._items for k in keys):
                    return [self._items.pop(k) for k in keys]
                remaining = None if timeout_s is None else timeout_s - (self._clock() - start)
                if remaining is not None and remaining <= 0:
                    raise LockstepTimeout([k for k in keys if k not in self._items], self._clock() - start)
                self._cond.wait(remaining)

    def take_any(self, stream: str, timeout_s: float) -> list[tuple[int, Any]]:
        """Real-time use: every waiting item of `stream`, oldest first (waits up to `timeout_s` for one)."""
        start = self._clock()
        with self._cond:
            while True:
                if self._signal is not None:
                    raise Interrupted(*self._signal)
                found = sorted((k[1], k) for k in self._items if isinstance(k, tuple) and k[0] == stream)
                if found:
                    return [(seq, self._items.pop(k)) for seq, k in found]
                remaining = timeout_s - (self._clock() - start)
                if remaining <= 0:
                    raise LockstepTimeout([stream], self._clock() - start)
                self._cond.wait(remaining)

    def discard_before(self, stream: str, seq: int) -> None:
        with self._cond:
            for k in [k for k in self._items if isinstance(k, tuple) and k[0] == stream and k[1] < seq]:
                del self._items[k]


class TickJoin:
    """The inputs of each tick, joined as they arrive; a tick's work runs the moment it is complete.

    `put(key, item)` comes from Zenoh callbacks. Once tick k's inputs (`inputs_of(k)`, a list of
    keys) are all in and the join is `open` for k, `on_ready(k, items)` runs at once in the thread that delivered
    the last one: no hand-off to another thread on the critical path. Ticks run strictly in
    order, one at a time (under the join's lock). The service's main thread only supervises:
    `wait_past(k, timeout_s)` returns when tick k has run, and raises `LockstepTimeout` naming
    the inputs still missing, or `Interrupted`. An exception in `on_ready` closes the join and is
    raised again in the supervising thread (the control path fails loudly, not in a callback).
    """

    def __init__(self, inputs_of, on_ready, clock=time.monotonic):
        self._inputs_of = inputs_of
        self._on_ready = on_ready
        self._clock = clock
        self._cond = threading.Condition()
        self._items: dict[Hashable, Any] = {}
        self._arrived: dict[Hashable, float] = {}  # key -> clock() at arrival, for the alarms
        self._signal: tuple[str, Any] | None = None
        self._error: BaseException | None = None
        self._open = False
        self._closed = False
        self.next_tick = 0  # the first tick not yet run
        self.end_tick = 0  # ticks from here on never run
        self.last_progress = clock()
        # What the waiting threads wait for: a wake-up per tick of a supervisor that only wants the
        # last one costs a thread switch each tick, so only these wake them (signals and errors always do).
        self._past_waits: list[int] = []  # the k of each wait_past in progress: wake once next_tick > min
        self._wanted: set[Hashable] = set()  # wait_for: wake when one of these is put

    def put(self, key: Hashable, item: Any) -> None:
        with self._cond:
            self._put(key, item)

    def put_new(self, key: Hashable, item: Any, tick: int) -> bool:
        """`put`, unless `key` holds an item already or `tick` (the one `key` is an input of) has run: then
        False and nothing changes, so a second input for one tick never replaces the first unseen."""
        with self._cond:
            if key in self._items or tick < self.next_tick:
                return False
            self._put(key, item)
            return True

    def _put(self, key: Hashable, item: Any) -> None:
        self._items[key] = item
        self._arrived[key] = self._clock()
        self._run_ready()
        if key in self._wanted:
            self._cond.notify_all()

    def open(self, end_tick: int, first_tick: int = 0) -> None:
        """Run ticks first_tick .. end_tick - 1 as they complete (inputs put before this are kept)."""
        with self._cond:
            self.next_tick, self.end_tick, self._open = first_tick, end_tick, True
            self.last_progress = self._clock()
            self._run_ready()

    def close(self) -> int:
        """Run no further tick (waits for one in progress); returns the first tick not run."""
        with self._cond:
            self._closed = True
            return self.next_tick

    def _run_ready(self) -> None:
        while self._open and not self._closed and self.next_tick < self.end_tick:
            keys = self._inputs_of(self.next_tick)
            if not all(k in self._items for k in keys):
                return
            items = [self._items.pop(k) for k in keys]
            for k in keys:
                del self._arrived[k]
            try:
                self._on_ready(self.next_tick, items)
            except BaseException as exc:  # noqa: BLE001  (re-raised in the supervising thread)
                self._error, self._closed = exc, True
                self._cond.notify_all()
                return
            self.next_tick += 1
            self.last_progress = self._clock()
            if self._past_waits and min(self._past_waits) < self.next_tick:
                self._cond.notify_all()

    def interrupt(self, reason: str, item: Any = None) -> None:
        with self._cond:
            self._signal = (reason, item)
            self._cond.notify_all()

    def refresh(self) -> None:
        """Run what is complete now: after `inputs_of` changed (an optional input's sender is gone)."""
        with self._cond:
            self._run_ready()

    def has(self, key: Hashable) -> bool:
        with self._cond:
            return key in self._items

    def missing(self, k: int) -> list[Hashable]:
        with self._cond:
            return [key for key in self._inputs_of(k) if key not in self._items]

    def waited_s(self, key: Hashable) -> float | None:
        """How long an input has been in, waiting for the rest of its tick (None: not in)."""
        with self._cond:
            at = self._arrived.get(key)
            return None if at is None else self._clock() - at

    def wait_for(self, key: Hashable, timeout_s: float) -> bool:
        """Until one input is in (before `open`: e.g. the first platform state); False on timeout or signal."""
        start = self._clock()
        with self._cond:
            self._wanted.add(key)
            try:
                while key not in self._items:
                    remaining = timeout_s - (self._clock() - start)
                    if remaining <= 0 or self._signal is not None:
                        return False
                    self._cond.wait(remaining)
                return True
            finally:
                self._wanted.discard(key)

    def pop(self, key: Hashable) -> Any:
        with self._cond:
            self._arrived.pop(key, None)
            return self._items.pop(key)

    def wait_past(self, k: int, timeout_s: float) -> None:
        """Until tick k has run, at most `timeout_s` from now.

        The timeout's `missing` are the inputs of the first tick not run and its `waited_s` the
        time since the last tick ran (the caller decides whether that is an alarm yet).
        """
        start = self._clock()
        with self._cond:
            self._past_waits.append(k)
            try:
                while True:
                    if self._error is not None:
                        raise self._error
                    if self.next_tick > k:
                        return
                    if self._signal is not None:
                        raise Interrupted(*self._signal)
                    remaining = timeout_s - (self._clock() - start)
                    if remaining <= 0:
                        missing = [key for key in self._inputs_of(self.next_tick) if key not in self._items]
                        raise LockstepTimeout(missing, self._clock() - self.last_progress)
                    self._cond.wait(remaining)
            finally:
                self._past_waits.remove(k)


def tick_time_s(k: int, dt_s: float) -> float:
    """Session time of tick k: the same expression as hil.sim.loop (k * dt), so the numbers agree."""
    return k * dt_s



def platform_time_s(k: int, dt_s: float) -> float:
    """The time platform state k is evaluated at: exactly hil.sim.loop's expression (k-1) dt + dt.

    hil.sim.loop computes the next period's platform state at `t + dt` with t = k dt, which is not
    always the same double as (k + 1) dt; header.t stays tick_time_s(k).
    """
    return 0.0 if k == 0 else (k - 1) * dt_s + dt_s


def wait_for_start(stop: threading.Event, box: "Mailbox", key: Hashable = "start", poll_s: float = 0.2):
    """The run's start message from `box`, or None if `stop` is set (or the wait is interrupted) first."""
    while not stop.is_set():
        try:
            (start,) = box.take([key], poll_s)
            return start
        except LockstepTimeout:
            continue
        except Interrupted:
            return None
    return None

"""Clock offset between two processes from NTP-style ping-pongs (pure: no Zenoh, no clock reads).

One exchange gives four times: t1 the asker sends (asker's clock), t2 the replier receives and
t3 it replies (replier's clock), t4 the asker receives (asker's clock). With the two legs of
the trip taken as equal::

    offset = ((t2 - t1) + (t3 - t4)) / 2     replier clock - asker clock
    rtt    = (t4 - t1) - (t3 - t2)           the network's share of the round trip

and whatever the legs really are, |true offset - offset| <= rtt / 2. Queueing only lengthens a
trip, so the sample with the smallest rtt in a window is the best one (`OffsetWindow`).
`UncertaintyAlarm` turns the bound into an alarm with hysteresis, so a noisy bound near the
threshold raises one alarm, not one per round.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Exchange:
    """One ping-pong's four times, Unix ns (t1, t4 on the asker's clock; t2, t3 on the replier's)."""

    t1_ns: int
    t2_ns: int
    t3_ns: int
    t4_ns: int

    @property
    def offset_ns(self) -> int:
        return ((self.t2_ns - self.t1_ns) + (self.t3_ns - self.t4_ns)) // 2

    @property
    def rtt_ns(self) -> int:
        return max(0, (self.t4_ns - self.t1_ns) - (self.t3_ns - self.t2_ns))


@dataclass(frozen=True, slots=True)
class OffsetEstimate:
    """The best exchange of a window: add offset_ns to an asker time to get the replier's time."""

    offset_ns: int
    rtt_ns: int
    samples: int  # exchanges in the window

    @property
    def uncertainty_ns(self) -> int:
        return self.rtt_ns // 2


class OffsetWindow:
    """The last `size` exchanges with one replier; `estimate()` is the one with the smallest rtt."""

    def __init__(self, size: int = 32) -> None:
        if size < 1:
            raise ValueError(f"window size {size}: expected at least 1")
        self._exchanges: deque[Exchange] = deque(maxlen=size)

    def add(self, exchange: Exchange) -> None:
        self._exchanges.append(exchange)

    def estimate(self) -> OffsetEstimate | None:
        if not self._exchanges:
            return None
        best = min(self._exchanges, key=lambda e: e.rtt_ns)
        return OffsetEstimate(best.offset_ns, best.rtt_ns, len(self._exchanges))


def best_of(exchanges: list[Exchange]) -> OffsetEstimate | None:
    """The smallest-rtt exchange of one round, as an estimate."""
    if not exchanges:
        return None
    best = min(exchanges, key=lambda e: e.rtt_ns)
    return OffsetEstimate(best.offset_ns, best.rtt_ns, len(exchanges))


class UncertaintyAlarm:
    """Raised when the uncertainty passes `threshold_ns`, cleared below `clear_fraction` of it."""

    def __init__(self, threshold_ns: int, clear_fraction: float = 0.5) -> None:
        if threshold_ns <= 0 or not 0.0 < clear_fraction <= 1.0:
            raise ValueError(f"threshold {threshold_ns} ns, clear fraction {clear_fraction}: expected > 0 and (0, 1]")
        self.threshold_ns = threshold_ns
        self._clear_ns = int(threshold_ns * clear_fraction)
        self.active = False

    def update(self, uncertainty_ns: int) -> bool | None:
        """True when the alarm is raised by this value, False when it clears, None if unchanged."""
        if not self.active and uncertainty_ns > self.threshold_ns:
            self.active = True
            return True
        if self.active and uncertainty_ns < self._clear_ns:
            self.active = False
            return False
        return None


def default_max_offset_ns(control_dt_s: float) -> int:
    """The largest clock disagreement a real-time session accepts by default: a quarter period.

    The platform generator publishes state k+1 half a period after t_k on its own clock and the
    plant adapter samples at t_k on its own: clocks more than half a period apart make the plant
    use a neighbouring period's platform state. A quarter period keeps half of that as margin.
    """
    if control_dt_s <= 0:
        raise ValueError(f"control period {control_dt_s} s: expected > 0")
    return int(round(control_dt_s * 1e9 / 4))


def clock_problems(estimates: dict[str, OffsetEstimate | None], max_offset_ns: int) -> list[str]:
    """One line per service whose clock is proven more than `max_offset_ns` from the reference's (pure).

    Proven: |offset| - uncertainty > max_offset_ns, so a noisy measurement on a loaded host never
    refuses a session whose clocks agree; a service that never answered is a problem too.
    """
    problems = []
    for service, est in sorted(estimates.items()):
        if est is None:
            problems.append(f"{service}: no answer to the clock ping")
        elif abs(est.offset_ns) - est.uncertainty_ns > max_offset_ns:
            problems.append(f"{service}: clock {est.offset_ns / 1e6:+.3f} ms (± {est.uncertainty_ns / 1e6:.3f} ms) "
                            f"from the runner's, more than {max_offset_ns / 1e6:g} ms")
    return problems

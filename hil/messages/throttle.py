"""How often an event kind may go out: a flood of refused inputs is counted, not logged one by one (pure).

Judged on session time, so a lockstep session and `hil sim` say the same events: at most one event of a
throttled kind per THROTTLE_S of session time per source; the detail of the ones that do go out carries
the count so far (the adapter's state machine and Service.refuse both write it).
"""
from __future__ import annotations

THROTTLED_KINDS = frozenset({"invalid_input"})
THROTTLE_S = 1.0  # session time between two events of a throttled kind


class EventThrottle:
    def __init__(self, every_s: float = THROTTLE_S) -> None:
        self.every_s = every_s
        self._last: dict[str, float] = {}  # kind -> session time of the last one let out
        self.held = 0  # events of throttled kinds not let out (cumulative)

    def admit(self, kind: str, t_s: float) -> bool:
        """True if an event of `kind` at session time `t_s` goes out."""
        if kind not in THROTTLED_KINDS:
            return True
        last = self._last.get(kind)
        if last is not None and last <= t_s < last + self.every_s:
            self.held += 1
            return False
        self._last[kind] = t_s
        return True

"""How often an event kind may go out: a flood of refused inputs is counted, not logged one by one (pure).

Judged on session time, so a lockstep session and `hil sim` say the same events. A token bucket per
kind: up to THROTTLE_BURST events at once (a few refusals in a row are each said), then one per
THROTTLE_S of session time; the detail of those that go out carries the count so far (the adapter's
state machine and Service.refuse both write it).
"""
from __future__ import annotations

# Kinds that can come in floods: refused inputs, and the recorder's losses under scattered drops (each gap is
# still a recorder/loss record and in the file's loss summary: only its event is throttled).
THROTTLED_KINDS = frozenset({"invalid_input", "recording_loss"})
THROTTLE_S = 1.0  # session time per event of a throttled kind, once the burst is spent
THROTTLE_BURST = 5


class EventThrottle:
    def __init__(self, every_s: float = THROTTLE_S, burst: int = THROTTLE_BURST) -> None:
        self.every_s, self.burst = every_s, burst
        self._tokens: dict[str, tuple[float, float]] = {}  # kind -> (tokens, session time they were counted at)
        self.held = 0  # events of throttled kinds not let out (cumulative)

    def admit(self, kind: str, t_s: float) -> bool:
        """True if an event of `kind` at session time `t_s` goes out."""
        if kind not in THROTTLED_KINDS:
            return True
        tokens, at = self._tokens.get(kind, (float(self.burst), t_s))
        tokens = min(float(self.burst), tokens + max(0.0, t_s - at) / self.every_s)
        if tokens < 1.0:
            self._tokens[kind] = (tokens, max(at, t_s))
            self.held += 1
            return False
        self._tokens[kind] = (tokens - 1.0, max(at, t_s))
        return True

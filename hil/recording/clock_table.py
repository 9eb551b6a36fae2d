"""The recorder's clock corrections, one per sender run (pure: measurements are handed in).

A sender is known by its header.boot (a service's run); `ClockTable.round` takes one round of
ping-pong exchanges with it (`hil.transport.clock_sync.Exchange`) and keeps the window's best estimate.
`offset_ns(boot)` is what the recorder subtracts from that sender's header.publish_time_ns to
write MCAP publish_time on its own clock. `summary()` is the metadata the recording keeps.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from hil.transport.clock_sync import (
    Exchange,
    OffsetEstimate,
    OffsetWindow,
    UncertaintyAlarm,
    best_of,
)

WINDOW_EXCHANGES = 32  # ~8 rounds of 4: the best of the last several seconds


@dataclass
class SenderClock:
    service: str
    host: str
    boot: str
    window: OffsetWindow
    alarm: UncertaintyAlarm
    estimate: OffsetEstimate | None = None
    rounds: int = 0
    offsets_ns: list[int] = field(default_factory=list)  # each round's best offset, for min/max/drift
    alarms_raised: int = 0


@dataclass(frozen=True)
class RoundResult:
    sender: SenderClock
    round_best: OffsetEstimate
    alarm_change: bool | None  # True: raised now, False: cleared now, None: unchanged


class ClockTable:
    def __init__(self, alarm_threshold_ns: int, window_exchanges: int = WINDOW_EXCHANGES) -> None:
        self.alarm_threshold_ns = alarm_threshold_ns
        self.window_exchanges = window_exchanges
        self.senders: dict[str, SenderClock] = {}  # boot -> clock

    def reference(self, service: str, host: str, boot: str) -> None:
        """The recorder itself: offset 0 by definition."""
        sender = self._sender(service, host, boot)
        sender.estimate = OffsetEstimate(0, 0, 0)

    def round(self, service: str, host: str, boot: str, exchanges: list[Exchange]) -> RoundResult | None:
        best = best_of(exchanges)
        if best is None:
            return None
        sender = self._sender(service, host, boot)
        for exchange in exchanges:
            sender.window.add(exchange)
        sender.estimate = sender.window.estimate()
        sender.rounds += 1
        sender.offsets_ns.append(best.offset_ns)
        change = sender.alarm.update(sender.estimate.uncertainty_ns)
        if change:
            sender.alarms_raised += 1
        return RoundResult(sender, best, change)

    def offset_ns(self, boot: str) -> int | None:
        sender = self.senders.get(boot)
        return None if sender is None or sender.estimate is None else sender.estimate.offset_ns

    def summary(self) -> dict[str, dict]:
        """Per sender (``service@host``, with the boot when a service ran more than once)."""
        out: dict[str, dict] = {}
        for sender in self.senders.values():
            name = f"{sender.service}@{sender.host}"
            if name in out:
                name = f"{name}#{sender.boot}"
            est = sender.estimate
            out[name] = {
                "service": sender.service, "host": sender.host, "boot": sender.boot,
                "offset_ns": est.offset_ns if est else None,
                "rtt_ns": est.rtt_ns if est else None,
                "uncertainty_ns": est.uncertainty_ns if est else None,
                "rounds": sender.rounds,
                "round_offset_min_ns": min(sender.offsets_ns) if sender.offsets_ns else None,
                "round_offset_max_ns": max(sender.offsets_ns) if sender.offsets_ns else None,
                "alarms_raised": sender.alarms_raised,
            }
        return out

    def _sender(self, service: str, host: str, boot: str) -> SenderClock:
        sender = self.senders.get(boot)
        if sender is None:
            sender = self.senders[boot] = SenderClock(service, host, boot, OffsetWindow(self.window_exchanges),
                                                      UncertaintyAlarm(self.alarm_threshold_ns))
        return sender

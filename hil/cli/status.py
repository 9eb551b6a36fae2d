"""`hil status`: what a session's live services report, as rows (pure: no Zenoh here).

A row joins a service's liveliness (alive or not), its latest `<service>/health` message (loop
rate, drops, overruns, sequence gaps, rejected inputs, loop time) and the age of the last message
it published on any of its streams, seen by the status client during its listening window.
"""
from __future__ import annotations

from dataclasses import dataclass

from hil.messages.heave_hil_pb2 import Health


@dataclass
class ServiceRow:
    service: str
    alive: bool
    health: Health | None = None
    last_message_ns: int | None = None  # receive time (status client's clock) of its newest message
    messages: int = 0  # messages seen from it in the window

    def age_s(self, now_ns: int) -> float | None:
        return None if self.last_message_ns is None else (now_ns - self.last_message_ns) / 1e9


class StatusCollector:
    """Feed it samples of ``hil/<session>/**``; `rows()` gives one row per service seen or alive."""

    def __init__(self, session_prefix: str, alive: list[str]):
        self.prefix = session_prefix.rstrip("/") + "/"
        self.rows: dict[str, ServiceRow] = {name: ServiceRow(name, True) for name in alive}

    def sample(self, key: str, payload: bytes, receive_ns: int) -> None:
        if not key.startswith(self.prefix):
            return
        parts = key[len(self.prefix):].split("/")
        if len(parts) != 2:  # events and other session-wide keys belong to no one service
            return
        service, stream = parts
        row = self.rows.setdefault(service, ServiceRow(service, False))
        row.last_message_ns = receive_ns if row.last_message_ns is None else max(row.last_message_ns, receive_ns)
        row.messages += 1
        if stream == "health":
            try:
                row.health = Health.FromString(payload)
            except Exception:  # telemetry: a bad health message is shown as none, never raised
                row.health = None


def format_rows(rows: list[ServiceRow], now_ns: int, window_s: float) -> str:
    head = (f"{'service':<11} {'live':<5} {'rate Hz':>8} {'last msg':>9} {'msgs/s':>7} {'drops':>6} {'overruns':>8} "
            f"{'seq gaps':>8} {'rejected':>8} {'loop p50':>9} {'loop max':>9}")
    lines = [head]
    for row in sorted(rows, key=lambda r: r.service):
        h = row.health
        age = row.age_s(now_ns)
        age_text = "-" if age is None else f"{age * 1e3:.0f} ms"
        rate = f"{h.rate_hz:.1f}" if h is not None and h.rate_hz else "-"
        counters = (f"{h.drops:>6} {h.overruns:>8} {h.seq_gaps:>8} {h.rejected_inputs:>8} "
                    f"{h.loop_exec_p50_s * 1e6:>6.0f} us {h.loop_exec_max_s * 1e3:>6.2f} ms") if h is not None else (
                    f"{'-':>6} {'-':>8} {'-':>8} {'-':>8} {'-':>9} {'-':>9}")
        lines.append(f"{row.service:<11} {'yes' if row.alive else 'NO':<5} {rate:>8} {age_text:>9} "
                     f"{row.messages / window_s:>7.0f} {counters}")
    return "\n".join(lines)

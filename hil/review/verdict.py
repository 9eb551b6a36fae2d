"""Did a session do its job? The adapter's arm state over the session, its SAFE entries and the missed
deadlines, judged against what the scenario planned (pure: arrays and events in, a verdict out).

A session fails when the adapter went SAFE other than by plan (no fault, kill or operator request of
the scenario explains it) or when more periods missed their deadline than `session.max_missed_fraction`
allows. Either way the runner prints one summary line, e.g.

    ended SAFE at t = 0.365 s: stale command; armed 0.9 % of the session

and exits non-zero; the adapter's own rules (deadman, re-arm) are not touched by any of this.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

# The scenario events that may make the adapter go SAFE on purpose (a fault drill).
FAULT_EVENT_KINDS = ("stream_fault", "sensor_fault", "kill")


@dataclass(frozen=True)
class SafeEntry:
    t_s: float
    detail: str  # the adapter's safe_entered detail: "<kind>: <why>; valves neutral, ..."

    @property
    def reason(self) -> str:
        """The kind of fault, in words: "stale command", "limit", "operator e-stop"."""
        head = self.detail.split(";", 1)[0]
        kind = head.split(":", 1)[0].strip()
        return kind.replace("_", " ") if kind else head

    @property
    def by_operator(self) -> bool:
        """An operator's e-stop: what was asked for, not a failure of the session."""
        return "operator" in self.detail.split(";", 1)[0]


@dataclass(frozen=True)
class Verdict:
    ok: bool
    summary: str  # one line: how the adapter spent the session
    failures: tuple[str, ...]
    armed_fraction: float  # of the session's periods
    missed_fraction: float | None  # of the periods that had a deadline (real time), None: lockstep
    safe_intervals: tuple[tuple[float, float], ...]  # (from, to) s of every SAFE stretch
    missed_intervals: tuple[tuple[float, float], ...] = ()  # (from, to) s of every run of missed deadlines

    def table(self) -> dict:
        """The verdict as rows of a metrics table (review's metrics.json and page)."""
        return {"session_summary": self.summary, "armed_fraction": self.armed_fraction,
                "safe_intervals_s": [list(i) for i in self.safe_intervals],
                "missed_deadline_fraction": self.missed_fraction,
                "missed_deadline_intervals_s": [list(i) for i in self.missed_intervals]}


def stretches(t_s: Sequence[float], states: Sequence[str], state: str) -> tuple[tuple[float, float], ...]:
    """(first t, last t) of each run of `state` in the per-period arm states."""
    out, start, prev = [], None, 0.0
    for t, s in zip(t_s, states):
        if s == state and start is None:
            start = t
        elif s != state and start is not None:
            out.append((start, prev))
            start = None
        prev = t
    if start is not None:
        out.append((start, prev))
    return tuple(out)


def planned_from_s(events: Sequence[tuple[str, float]]) -> float | None:
    """The earliest time a scenario's fault event may explain a SAFE (None: the scenario plans none).

    events: (kind, at_s) of the scenario's [[events]]."""
    times = [at for kind, at in events if kind in FAULT_EVENT_KINDS]
    return min(times) if times else None


def judge(t_s: Sequence[float], arm_states: Sequence[str], safe_entries: Sequence[SafeEntry], *,
          deadline_missed: Sequence[bool] | None, planned_from: float | None, max_missed_fraction: float,
          armed_expected: bool = True, fail_on_unplanned_safe: bool = True,
          deadline_t_s: Sequence[float] = ()) -> Verdict:
    """The verdict of one session from its per-period arm states (plant/measurement's), the adapter's
    safe_entered events, and (real time) plant/timing's deadline_missed per period (at deadline_t_s)."""
    n = len(arm_states)
    armed = sum(1 for s in arm_states if s == "ARMED")
    armed_fraction = armed / n if n else 0.0
    failures: list[str] = []
    if n == 0:
        failures.append("no control period was recorded")
    unplanned = [e for e in safe_entries
                 if not e.by_operator and (planned_from is None or e.t_s < planned_from)]
    if unplanned and fail_on_unplanned_safe:
        first = unplanned[0]
        failures.append(f"SAFE at t = {first.t_s:.3f} s by no plan of the scenario: {first.detail}")
    if armed_expected and n and armed == 0 and not safe_entries:
        failures.append("the adapter was never armed")
    missed_fraction = None
    if deadline_missed is not None and len(deadline_missed):
        missed = sum(1 for m in deadline_missed if m)
        missed_fraction = missed / len(deadline_missed)
        if missed_fraction > max_missed_fraction:
            failures.append(f"missed {missed} of {len(deadline_missed)} deadlines ({100 * missed_fraction:.2f} %), "
                            f"above session.max_missed_fraction = {100 * max_missed_fraction:.2f} %")
    last = arm_states[-1] if n else "DISARMED"
    pct = f"armed {100 * armed_fraction:.1f} % of the session"
    if last == "SAFE" and safe_entries:
        summary = f"ended SAFE at t = {safe_entries[-1].t_s:.3f} s: {safe_entries[-1].reason}; {pct}"
    elif safe_entries:
        summary = (f"went SAFE {len(safe_entries)} time(s), first at t = {safe_entries[0].t_s:.3f} s: "
                   f"{safe_entries[0].reason}; ended {last}; {pct}")
    else:
        summary = f"ended {last}; {pct}"
    if missed_fraction is not None:
        summary += f"; {100 * missed_fraction:.2f} % of deadlines missed"
    missed_runs = stretches(deadline_t_s, ["missed" if m else "" for m in deadline_missed or ()], "missed")
    return Verdict(not failures, summary, tuple(failures), armed_fraction, missed_fraction,
                   stretches(t_s, arm_states, "SAFE"), missed_runs)


def of_recording(rec, session: str, scenario, *, armed_expected: bool) -> Verdict:
    """judge() on a session's MCAP (a path or an open hil.recording Recording): plant/measurement's arm
    states (every backend sends them), the plant's safe_entered events, plant/timing's deadline misses
    (real time), the scenario's plan."""
    from hil.recording.reader import open_recording
    from hil.transport import keys

    rec = open_recording(rec) if not hasattr(rec, "stream") else rec
    topics = set(rec.topics)
    meas_topic, timing_topic = keys.topic(session, "plant/measurement"), keys.topic(session, "plant/timing")
    meas = rec.stream(meas_topic).by_header_time() if meas_topic in topics else None
    t_s = list(meas["header.t"]) if meas is not None else []
    states = list(meas["arm_state"]) if meas is not None else []
    entries = []
    events_topic = keys.topic(session, "events")
    if events_topic in topics:
        entries = [SafeEntry(e.header.t, e.detail) for e in rec.stream(events_topic)
                   if e.source == "plant" and e.kind == "safe_entered"]
    timing = rec.stream(timing_topic).by_header_time() if timing_topic in topics else None
    missed = list(timing["deadline_missed"]) if timing is not None else None
    missed_t = list(timing["header.t"]) if timing is not None else ()
    plan = planned_from_s([(ev.kind, ev.at_s) for ev in scenario.events])
    return judge(t_s, states, entries, deadline_missed=missed, planned_from=plan,
                 max_missed_fraction=scenario.session.max_missed_fraction, armed_expected=armed_expected,
                 fail_on_unplanned_safe=scenario.session.fail_on_unplanned_safe, deadline_t_s=missed_t)

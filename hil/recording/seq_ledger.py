"""Which header.seq numbers of each stream reached the recording (pure: no Zenoh, no file).

Per (topic, sender boot) the ledger keeps the highest seq seen and the holes below it. A
sample fills a hole (recovered after a cut), extends the run, or is a duplicate (a recovery
that replayed something already written: the recorder skips it). At the end of a session, or
once a hole is older than the publishers' cache, what is still missing is a `Gap`: the interval
(seq and the neighbours' session times) that the recording states as lost.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum


class Arrival(Enum):
    NEXT = "next"            # the next seq, or the first of a run
    AHEAD = "ahead"          # beyond the next: a hole opened below it
    FILLED = "filled"        # filled a hole
    DUPLICATE = "duplicate"  # already had it


@dataclass(frozen=True, slots=True)
class Gap:
    """Missing header.seq first..last (inclusive) of one stream and sender run."""

    topic: str
    boot: str
    first_seq: int
    last_seq: int
    after_t_s: float   # header.t of the sample before the gap
    before_t_s: float  # header.t of the sample after it

    @property
    def count(self) -> int:
        return self.last_seq - self.first_seq + 1


@dataclass(slots=True)
class _Run:
    highest: int
    highest_t_s: float
    times_s: dict[int, float] = field(default_factory=dict)  # seq -> header.t, of hole edges only
    holes: list[list] = field(default_factory=list)          # [first, last, opened_s], ascending seq


class SeqLedger:
    def __init__(self) -> None:
        self._runs: dict[tuple[str, str], _Run] = {}
        self.duplicates = 0

    def arrive(self, topic: str, boot: str, seq: int, t_s: float, now_s: float = 0.0) -> Arrival:
        """Account for one sample; `now_s` (any clock of the caller's) dates a hole it opens."""
        run = self._runs.get((topic, boot))
        if run is None:
            self._runs[(topic, boot)] = _Run(highest=seq, highest_t_s=t_s)
            return Arrival.NEXT
        if seq == run.highest + 1:  # the hot path (every in-order sample): two stores, nothing kept
            run.highest = seq
            run.highest_t_s = t_s
            return Arrival.NEXT
        if seq > run.highest + 1:
            run.holes.append([run.highest + 1, seq - 1, now_s])
            run.times_s[run.highest] = run.highest_t_s
            run.times_s[seq] = t_s
            run.highest = seq
            run.highest_t_s = t_s
            return Arrival.AHEAD
        for i, (first, last, opened) in enumerate(run.holes):
            if first <= seq <= last:
                run.holes[i:i + 1] = [h for h in ([first, seq - 1, opened], [seq + 1, last, opened]) if h[0] <= h[1]]
                run.times_s[seq] = t_s
                return Arrival.FILLED
        self.duplicates += 1
        return Arrival.DUPLICATE

    def missing(self) -> int:
        return sum(last - first + 1 for run in self._runs.values() for first, last, _ in run.holes)

    def gaps(self, older_than_s: float | None = None, now_s: float = 0.0) -> list[Gap]:
        """Holes still open (only those opened before now_s - older_than_s, if given), by topic and seq."""
        out = []
        for (topic, boot), run in self._runs.items():
            for first, last, opened in run.holes:
                if older_than_s is not None and now_s - opened < older_than_s:
                    continue
                out.append(Gap(topic, boot, first, last, run.times_s.get(first - 1, float("nan")),
                               run.times_s.get(last + 1, float("nan"))))
        return sorted(out, key=lambda g: (g.topic, g.boot, g.first_seq))

    def forget(self, gap: Gap) -> None:
        """Close a gap as lost: a sample of it arriving later counts as a duplicate."""
        run = self._runs[(gap.topic, gap.boot)]
        run.holes = [h for h in run.holes if not (h[0] >= gap.first_seq and h[1] <= gap.last_seq)]
        edges = {edge for first, last, _ in run.holes for edge in (first - 1, last + 1)}
        run.times_s = {seq: t for seq, t in run.times_s.items() if seq in edges}  # bounded by the open holes

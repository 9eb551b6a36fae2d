"""Operability of a sea-state sweep: per Tp the limiting Hs, and with a scatter diagram the workability.

Pure: rows in (hil.sweep.results.read_rows), numbers out. A cell (Hs, Tp) is judged over all its seeds:

    steep       Hs beyond the wave-steepness limit at its Tp (DNV-RP-C205 3.5.5.4: Hs <= Sp g Tp^2 / 2 pi,
                Sp = 1/15 for Tp <= 8 s, 1/25 for Tp >= 15 s, linear between): such seas break before they occur
    unplayable  the platform cannot play the cell's motion on some seed (beyond its envelope at the rig's scale)
    failed      a run of it raised (see the results' note)
    pass        every criterion held on every seed
    fail        some criterion failed on some seed (a metric the run did not give fails too)

steep, unplayable and failed are never passes: they are unknown, and everything built on them comes as
bounds, those cells counted as failing (lower) and as passing (upper). The limiting Hs at a Tp is the
largest Hs below which (inclusive) every cell at that Tp passes. A criterion's margin is relative:
(LIMIT - value) / |LIMIT| for <= (positive: passing, 0.2: 20 % to spare); a cell's is the tightest over
criteria and seeds.

Workability: each scatter bin (Hs class, Tz) gets its Tp from the sweep's spectrum (DNV-RP-C205 3.5.5.5:
Tz / Tp = 0.6673 + 0.05037 g - 0.006230 g^2 + 0.0003341 g^3 with g the JONSWAP peak enhancement; 1 for
Pierson-Moskowitz, the DNV rule of the bin's Hs and Tp where the sweep left gamma to it), and is workable
when the top of its Hs class is at or below the limiting Hs at that Tp. Between two swept Tp the lower
bound takes the smaller of their limits and the upper bound the larger; bins outside the swept Tp (or above
its Hs, where every swept cell passed) are unknown.
"""
from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

G_MPS2 = 9.81
UNKNOWN = ("steep", "unplayable", "failed")
_CRITERION = re.compile(r"^\s*([A-Za-z0-9_.]+)\s*(<=|>=|<|>)\s*(\S+)\s*$")


class OperabilityError(ValueError):
    """Criteria, results or a scatter diagram that cannot be judged: one line naming what was wrong."""


@dataclass(frozen=True)
class Criterion:
    metric: str
    op: str
    limit: float

    def __str__(self) -> str:
        return f"{self.metric} {self.op} {self.limit:g}"

    def margin(self, value) -> float | None:
        """Relative margin (> 0 passes, = 0 passes for <= and >=); None: no finite value (fails)."""
        if value is None or not isinstance(value, (int, float)) or not math.isfinite(value):
            return None
        scale = abs(self.limit) or 1.0
        return ((self.limit - value) if self.op in ("<=", "<") else (value - self.limit)) / scale

    def passes(self, value) -> bool:
        m = self.margin(value)
        return m is not None and (m >= 0.0 if self.op in ("<=", ">=") else m > 0.0)


def parse_criterion(text: str) -> Criterion:
    m = _CRITERION.match(text)
    if not m:
        raise OperabilityError(f"--criterion {text!r}: expected METRIC<=LIMIT (or <, >=, >), e.g. C_tool_vertical_rms_m<=0.01")
    try:
        limit = float(m.group(3))
    except ValueError:
        raise OperabilityError(f"--criterion {text!r}: the limit {m.group(3)!r} is not a number") from None
    if not math.isfinite(limit):
        raise OperabilityError(f"--criterion {text!r}: the limit must be finite")
    return Criterion(m.group(1), m.group(2), limit)


def steepness_limit_hs_m(tp_s: float) -> float:
    """The largest Hs a sea of peak period Tp reaches before its waves break (DNV-RP-C205 3.5.5.4)."""
    sp = 1 / 15 if tp_s <= 8.0 else 1 / 25 if tp_s >= 15.0 else 1 / 15 + (1 / 25 - 1 / 15) * (tp_s - 8.0) / 7.0
    return sp * G_MPS2 * tp_s**2 / (2.0 * math.pi)


def tz_over_tp(gamma: float) -> float:
    """Zero-up-crossing over peak period of a JONSWAP spectrum (DNV-RP-C205 3.5.5.5; gamma 1: PM)."""
    return 0.6673 + 0.05037 * gamma - 0.006230 * gamma**2 + 0.0003341 * gamma**3


@dataclass
class CellJudgement:
    hs_m: float
    tp_s: float
    state: str  # pass | fail | steep | unplayable | failed
    margin: float | None  # the tightest relative margin over criteria and seeds (None: none computable)
    tightest: str  # the criterion that set it
    seeds: int
    note: str = ""


@dataclass
class Limit:
    tp_s: float
    lower_hs_m: float | None  # unknown cells counted as failing (None: the lowest Hs already fails)
    upper_hs_m: float | None  # unknown cells counted as passing
    lower_top: bool  # every cell passes up to the top of the grid (the limit is at least that)
    upper_top: bool


@dataclass
class Operability:
    criteria: list[Criterion]
    hs_m: list[float]
    tp_s: list[float]
    cells: dict[tuple[float, float], CellJudgement]
    limits: list[Limit]
    filters: list[str] = field(default_factory=list)

    def limit_at(self, tp_s: float) -> Limit:
        return next(lim for lim in self.limits if lim.tp_s == tp_s)


def _number(row: dict, key: str) -> float:
    v = row.get(key)
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        raise OperabilityError(f"cell {row.get('cell')}: {key} is {v!r}, not a number: is {key} a grid axis of this sweep?")
    return float(v)


def judge(rows: list[dict], criteria: list[Criterion], hs_key: str, tp_key: str) -> Operability:
    if not criteria:
        raise OperabilityError("no criteria: give --criterion METRIC<=LIMIT (several allowed)")
    if not rows:
        raise OperabilityError("the results hold no rows")
    for key in (hs_key, tp_key):
        if key not in rows[0]:
            axes = [k for k in rows[0] if "." in k and not k.startswith("config.")]
            raise OperabilityError(f"{key}: not a column of these results (their grid axes: {', '.join(axes) or 'none'}); "
                                   "give --hs-key / --tp-key")
    ok_rows = [r for r in rows if r.get("status") == "ok"]
    known = set().union(*(r.keys() for r in ok_rows)) if ok_rows else set()
    for c in criteria:
        if ok_rows and c.metric not in known:
            metrics = sorted(k for k in known if not k.startswith("config.") and "." not in k and k[0].isupper())
            raise OperabilityError(f"--criterion {c}: no metric {c.metric!r} in the results (metrics: {', '.join(metrics)})")
    by_cell: dict[tuple[float, float], list[dict]] = {}
    for r in rows:
        by_cell.setdefault((_number(r, hs_key), _number(r, tp_key)), []).append(r)
    cells = {}
    for (hs, tp), group in by_cell.items():
        margin, tightest, passed, notes = math.inf, "", True, []
        for r in (r for r in group if r.get("status") == "ok"):
            for c in criteria:
                m = c.margin(r.get(c.metric))
                passed = passed and c.passes(r.get(c.metric))
                if m is None:
                    notes.append(f"{c.metric} missing on seed {r.get('seed')}")
                elif m < margin:
                    margin, tightest = m, c.metric
        statuses = {r.get("status") for r in group}
        if hs > steepness_limit_hs_m(tp) + 1e-9:
            state = "steep"
        elif "unplayable" in statuses:
            state = "unplayable"
            notes = [next(r["note"] for r in group if r.get("status") == "unplayable")]
        elif statuses - {"ok"}:
            state = "failed"
            notes = [next(r.get("note", "") for r in group if r.get("status") != "ok")]
        else:
            state = "pass" if passed else "fail"
        cells[(hs, tp)] = CellJudgement(hs, tp, state, None if margin == math.inf else margin, tightest, len(group),
                                        "; ".join(notes))
    hs_values = sorted({h for h, _ in cells})
    tp_values = sorted({t for _, t in cells})
    limits = [_limit(tp, hs_values, cells) for tp in tp_values]
    return Operability(criteria, hs_values, tp_values, cells, limits)


def _limit(tp: float, hs_values: list[float], cells) -> Limit:
    def walk(unknown_passes: bool) -> tuple[float | None, bool]:
        best = None
        for hs in hs_values:
            cell = cells.get((hs, tp))
            ok = cell is not None and (cell.state == "pass" or (unknown_passes and cell.state in UNKNOWN))
            if not ok:
                return best, False
            best = hs
        return best, True

    (lo, lo_top), (hi, hi_top) = walk(False), walk(True)
    return Limit(tp, lo, hi, lo_top, hi_top)


def filter_rows(rows: list[dict], where: list[str], hs_key: str, tp_key: str) -> list[dict]:
    """Rows of one value of every other grid axis (KEY=VALUE each); an axis left open is an error."""
    chosen: dict[str, str] = {}
    for w in where:
        key, sep, value = w.partition("=")
        if not sep:
            raise OperabilityError(f"--where {w!r}: expected KEY=VALUE")
        chosen[key.strip()] = value.strip()
    for key, value in chosen.items():
        if rows and key not in rows[0]:
            raise OperabilityError(f"--where {key}: not a column of these results")
        rows = [r for r in rows if _text(r.get(key)) == value]
        if not rows:
            raise OperabilityError(f"--where {key}={value}: no row has that value")
    axes = [k for k in (rows[0] if rows else {}) if "." in k and not k.startswith("config.") and k not in (hs_key, tp_key)]
    for key in axes:
        values = sorted({_text(r.get(key)) for r in rows})
        if len(values) > 1 and key not in chosen:
            raise OperabilityError(f"the sweep also varies {key} ({', '.join(values)}): choose one with --where {key}=VALUE")
    return rows


def _text(v) -> str:
    if isinstance(v, float) and v.is_integer():
        return f"{v:g}"
    return str(v).lower() if isinstance(v, bool) else str(v)


@dataclass(frozen=True)
class ScatterBin:
    hs_low_m: float
    hs_high_m: float
    tz_s: float
    occurrences: float


def read_scatter(path: Path) -> list[ScatterBin]:
    """A scatter diagram: CSV rows hs_low_m, hs_high_m, tz_s, occurrences ('#' lines are comments)."""
    try:
        lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError) as exc:
        raise OperabilityError(f"--scatter {path}: cannot read it: {exc}") from None
    reader = csv.DictReader(lines)
    need = ["hs_low_m", "hs_high_m", "tz_s", "occurrences"]
    if reader.fieldnames is None or [f.strip() for f in reader.fieldnames] != need:
        raise OperabilityError(f"--scatter {path}: expected the header {','.join(need)}, got {reader.fieldnames}")
    bins = []
    for n, row in enumerate(reader, 2):
        try:
            b = ScatterBin(*(float(row[k]) for k in need))
        except (TypeError, ValueError):
            raise OperabilityError(f"--scatter {path}: data row {n - 1}: {row}: expected four numbers") from None
        if not all(math.isfinite(v) for v in (b.hs_low_m, b.hs_high_m, b.tz_s, b.occurrences)) \
                or b.hs_high_m <= b.hs_low_m or b.tz_s <= 0 or b.occurrences < 0:
            raise OperabilityError(f"--scatter {path}: data row {n - 1}: {row}: needs hs_low_m < hs_high_m, tz_s > 0 "
                                   "and occurrences >= 0, all finite")
        bins.append(b)
    if not bins or sum(b.occurrences for b in bins) <= 0:
        raise OperabilityError(f"--scatter {path}: no occurrences")
    return bins


def bin_tp_s(b: ScatterBin, spectrum: str, gamma: float | None) -> float:
    """The bin's peak period for the sweep's spectrum (pm; jonswap with gamma, or the DNV rule when None)."""
    if spectrum == "pm":
        return b.tz_s / tz_over_tp(1.0)
    if gamma is not None:
        return b.tz_s / tz_over_tp(gamma)
    from platform_motion.sea_state import dnv_gamma

    hs = 0.5 * (b.hs_low_m + b.hs_high_m)
    tp = b.tz_s / tz_over_tp(1.0)
    for _ in range(50):  # the DNV gamma depends on Tp: a fixed point, reached in a few steps
        tp = b.tz_s / tz_over_tp(dnv_gamma(hs, tp))
    return tp


@dataclass
class Workability:
    lower_pct: float
    upper_pct: float
    total: float
    unknown_pct: float  # outside the sweep, or on unknown cells


def workability(op: Operability, bins: list[ScatterBin], spectrum: str, gamma: float | None) -> Workability:
    tps = op.tp_s
    total = sum(b.occurrences for b in bins)
    lower = upper = 0.0
    for b in bins:
        tp = bin_tp_s(b, spectrum, gamma)
        if not tps or tp < tps[0] - 1e-9 or tp > tps[-1] + 1e-9:
            upper += b.occurrences  # outside the swept Tp: unknown
            continue
        right = next(i for i, t in enumerate(tps) if t >= tp - 1e-9)
        left = right if abs(tps[right] - tp) <= 1e-9 else right - 1
        neighbours = [op.limits[left], op.limits[right]]
        lo = min(_limit_value(lim.lower_hs_m, False) for lim in neighbours)
        hi = max(_limit_value(lim.upper_hs_m, lim.upper_top) for lim in neighbours)
        if b.hs_high_m <= lo + 1e-9:
            lower += b.occurrences
        if b.hs_high_m <= hi + 1e-9:
            upper += b.occurrences
    return Workability(100.0 * lower / total, 100.0 * upper / total, total, 100.0 * (upper - lower) / total)


def _limit_value(hs: float | None, top: bool) -> float:
    return math.inf if top else (0.0 if hs is None else hs)

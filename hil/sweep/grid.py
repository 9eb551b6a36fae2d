"""A sweep's grid: axes parsed from `KEY=START:STOP:STEP` or `KEY=v1,v2,...`, and the cells they span.

Pure: no scenario is loaded here. A range includes START and STOP, and STOP must be START plus a whole
number of STEPs (0.5:5:0.5 is ten values); its values are computed in decimal, so 0.1:0.3:0.1 gives
0.1, 0.2 and 0.3 exactly as typed, never 0.30000000000000004. A list's items are TOML values; a bare
word (lqr4) is taken as a string.
"""
from __future__ import annotations

import itertools
import re
import tomllib
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation

_KEY = re.compile(r"[A-Za-z0-9_-]+(\.[A-Za-z0-9_-]+)*")
MAX_CELLS = 100_000  # a typo in a step (0.0001) should not queue a year of work


class GridError(ValueError):
    """A malformed --grid, --seeds or sweep spec: the message names what was wrong."""


Value = bool | int | float | str


@dataclass(frozen=True)
class Axis:
    key: str  # a dotted scenario key, as --set takes it
    values: tuple[Value, ...]


@dataclass(frozen=True)
class Cell:
    """One point of the grid on one seed; `index` counts cells in grid order (seeds innermost)."""

    index: int
    point: tuple[tuple[str, Value], ...]  # (key, value) per axis, in axis order
    seed: int  # 1..N, or 0: the scenario's own seeds

    @property
    def key(self) -> str:
        """Stable identity across runs (resume): the point and the seed, as text."""
        return ",".join(f"{k}={toml_value(v)}" for k, v in self.point) + f"#seed={self.seed}"

    def label(self) -> str:
        return " ".join(f"{k.rsplit('.', 1)[-1]}={toml_value(v)}" for k, v in self.point) + \
            (f" seed {self.seed}" if self.seed else "")


def toml_value(value: Value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(value)


def _decimal(text: str, what: str, spec: str) -> Decimal:
    try:
        d = Decimal(text.strip())
    except InvalidOperation:
        raise GridError(f"--grid {spec}: {what} {text.strip()!r} is not a number") from None
    if not d.is_finite():
        raise GridError(f"--grid {spec}: {what} {text.strip()!r} must be finite")
    return d


def parse_range(spec: str, text: str) -> tuple[Value, ...]:
    parts = text.split(":")
    if len(parts) != 3:
        raise GridError(f"--grid {spec}: a range is START:STOP:STEP (three numbers), got {text!r}")
    start, stop, step = (_decimal(p, w, spec) for p, w in zip(parts, ("START", "STOP", "STEP")))
    if step <= 0:
        raise GridError(f"--grid {spec}: STEP must be > 0, got {step}")
    if stop < start:
        raise GridError(f"--grid {spec}: STOP {stop} is below START {start}")
    n = (stop - start) / step
    if n != n.to_integral_value():
        raise GridError(f"--grid {spec}: STOP {stop} is not START {start} plus a whole number of STEPs {step} "
                        f"(the range includes both ends)")
    if n + 1 > MAX_CELLS:
        raise GridError(f"--grid {spec}: {int(n) + 1} values, more than {MAX_CELLS}")
    integral = all(p.strip().lstrip("+-").isdigit() for p in parts)
    values = [start + i * step for i in range(int(n) + 1)]
    return tuple(int(v) if integral else float(v) for v in values)


def parse_list(spec: str, text: str) -> tuple[Value, ...]:
    items = [t.strip() for t in text.split(",")]
    if any(not t for t in items):
        raise GridError(f"--grid {spec}: an empty value in the list {text!r}")
    values: list[Value] = []
    for t in items:
        try:
            v = tomllib.loads(f"v = {t}")["v"]
        except tomllib.TOMLDecodeError:
            v = t  # a bare word: a string
        if isinstance(v, (list, dict)):
            raise GridError(f"--grid {spec}: {t!r}: a grid value is a number, a string or a boolean")
        if isinstance(v, float) and v != v:
            raise GridError(f"--grid {spec}: {t!r} is not a number (NaN)")
        values.append(v)
    if len(set(map(toml_value, values))) != len(values):
        raise GridError(f"--grid {spec}: a value is listed twice")
    return tuple(values)


def parse_axis(spec: str) -> Axis:
    key, sep, text = spec.partition("=")
    key, text = key.strip(), text.strip()
    if not sep or not key or not text:
        raise GridError(f"--grid {spec!r}: expected KEY=START:STOP:STEP or KEY=v1,v2,...")
    if not _KEY.fullmatch(key):
        raise GridError(f"--grid {spec!r}: {key!r} is not a dotted scenario key")
    values = parse_range(spec, text) if ":" in text and not text.startswith(('"', "'")) else parse_list(spec, text)
    return Axis(key, values)


def parse_axes(specs: list[str]) -> list[Axis]:
    axes = [parse_axis(s) for s in specs]
    seen: set[str] = set()
    for a in axes:
        if a.key in seen:
            raise GridError(f"--grid {a.key}: the key is given twice")
        seen.add(a.key)
    return axes


def cells(axes: list[Axis], seeds: int) -> list[Cell]:
    """The grid's cells, first axis slowest, seeds innermost (seed 0 alone when seeds is 0)."""
    if seeds < 0:
        raise GridError(f"--seeds {seeds}: expected a number of seeds >= 1")
    total = seeds or 1
    for a in axes:
        total *= len(a.values)
    if total > MAX_CELLS:
        raise GridError(f"the grid has {total} cells, more than {MAX_CELLS}")
    points = itertools.product(*[[(a.key, v) for v in a.values] for a in axes])
    seed_values = range(1, seeds + 1) if seeds else (0,)
    return [Cell(i, point, seed) for i, (point, seed) in
            enumerate((p, s) for p in points for s in seed_values)]

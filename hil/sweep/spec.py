"""What to sweep: a scenario, fixed overrides, grid axes, seeds and (optionally) the criteria to judge it by.

From the command line (`hil sweep SCENARIO --grid ... --seeds N --set ...`) or from a sweep file
(`hil/sweeps/*.toml`, or a path) whose `[sweep]` table says the same; command-line axes and overrides
are added to the file's (a --grid of a key the file sweeps replaces that axis).

Seeds: seed i (1..N) sets the scenario's `seed` (sensor noise) and, where the scenario's platform plays
a random sea (`[platform.spec]` kind jonswap or pm), the sea's phases `platform.spec.seed` too, so
each seed is another realisation of the same sea state; a ship-to-ship scenario's second vessel on a random sea
gets `target.spec.seed` = i + 10 (its own realisation, never the crane's). A grid over any of these keys
conflicts with --seeds.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from hil.sweep.grid import Axis, GridError, parse_axes, parse_axis

SWEEP_DIR = Path(__file__).resolve().parents[1] / "sweeps"
SPEC_KEYS = {"scenario", "seeds", "set", "grid", "criteria", "description"}


@dataclass(frozen=True)
class SweepSpec:
    scenario: str  # a shipped scenario name or a scenario file
    sets: tuple[str, ...] = ()  # KEY=VALUE overrides applied to every cell, before the cell's own
    axes: tuple[Axis, ...] = ()
    seeds: int = 0  # 0: one run per point with the scenario's own seeds
    criteria: tuple[str, ...] = ()  # METRIC<=LIMIT: hil operability's default criteria
    source: str = "command line"
    description: str = ""
    seed_keys: tuple[str, ...] = field(default=("seed",))  # what --seeds sets (resolved against the scenario)


def shipped_sweeps() -> list[str]:
    return sorted(p.stem for p in SWEEP_DIR.glob("*.toml"))


def sweep_file(name_or_path: str) -> Path | None:
    """The sweep file `name_or_path` names (a shipped sweep or a .toml with a [sweep] table), else None."""
    path = Path(name_or_path)
    if not path.exists():
        shipped = SWEEP_DIR / f"{name_or_path}.toml"
        if not shipped.exists():
            return None
        path = shipped
    if path.suffix != ".toml":
        return None
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise GridError(f"{path}: not a TOML file: {exc}") from None
    return path if "sweep" in data else None


def load_spec(path: Path) -> SweepSpec:
    table = tomllib.loads(path.read_text())["sweep"]
    if not isinstance(table, dict):
        raise GridError(f"{path}: [sweep] must be a table")
    unknown = set(table) - SPEC_KEYS
    if unknown:
        raise GridError(f"{path}: sweep.{sorted(unknown)[0]}: unknown key (expected: {', '.join(sorted(SPEC_KEYS))})")
    scenario = table.get("scenario")
    if not isinstance(scenario, str) or not scenario:
        raise GridError(f"{path}: sweep.scenario: expected a scenario name or file")
    if scenario.endswith(".toml") and not Path(scenario).is_absolute():
        scenario = str(path.parent / scenario)  # a scenario file next to the sweep file
    grid = table.get("grid", {})
    if not isinstance(grid, dict) or not all(isinstance(v, str) for v in grid.values()):
        raise GridError(f"{path}: sweep.grid: expected a table of KEY = \"START:STOP:STEP\" or \"v1,v2,...\"")
    sets, criteria, seeds = table.get("set", []), table.get("criteria", []), table.get("seeds", 0)
    for name, value in (("set", sets), ("criteria", criteria)):
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise GridError(f"{path}: sweep.{name}: expected an array of strings")
    if not isinstance(seeds, int) or isinstance(seeds, bool) or seeds < 0:
        raise GridError(f"{path}: sweep.seeds: expected a number of seeds >= 0, got {seeds!r}")
    try:
        axes = tuple(parse_axis(f"{k}={v}") for k, v in grid.items())
    except GridError as exc:
        raise GridError(f"{path}: sweep.grid: {exc}") from None
    return SweepSpec(scenario, tuple(sets), axes, seeds, tuple(criteria), str(path), table.get("description", ""))


def from_command_line(scenario: str, grid: list[str], seeds: int | None, sets: list[str]) -> SweepSpec:
    """The sweep of `hil sweep`'s arguments: a sweep file's, extended, or a scenario's."""
    path = sweep_file(scenario)
    base = load_spec(path) if path else SweepSpec(scenario)
    extra = parse_axes(grid)
    replaced = {a.key for a in extra}
    axes = tuple(a for a in base.axes if a.key not in replaced) + tuple(extra)
    return SweepSpec(base.scenario, base.sets + tuple(sets), axes, base.seeds if seeds is None else seeds,
                     base.criteria, base.source if path else "command line", base.description)

"""`hil sweep`: every cell checked first, then the playable ones run, rows journalled as they come.

1. Plan: every cell's scenario loaded with its overrides (keys, types, ranges, events; here, at once).
2. Check, on the engine: every cell built as a session would be, its motion against the platform's
   envelope. A cell whose scenario cannot be built stops the sweep before anything runs, naming the
   cell; a cell beyond the envelope is reported and recorded as `unplayable` (never dropped).
3. Run, on the engine: the playable cells, metrics only (or --record), each row journalled as it comes,
   with a progress bar and its ETA. A resumed sweep (same --out) checks and runs only the missing cells.
4. The tables: one row per cell and seed, in cell order, whichever engine ran them.
"""
from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hil.sweep import results as res
from hil.sweep.cell import Task, base_row, cell_overrides, check_cell, run_cell
from hil.sweep.engines import Lost, make_engine
from hil.sweep.grid import GridError, cells
from hil.sweep.spec import SweepSpec

SEA_KINDS = ("jonswap", "pm")  # random seas: a seed is a realisation


class SweepError(ValueError):
    """A sweep that cannot start: the message names the cell (or the argument) and what was wrong."""


@dataclass
class SweepOutcome:
    rows: list[dict]
    ran: int  # cells run this time
    kept: int  # cells a previous run had finished
    unplayable: int
    failed: int
    wall_s: float
    engine: str
    workers: int
    parquet: Path
    csv: Path


def seed_keys(spec: SweepSpec) -> tuple[str, ...]:
    from hil.scenario.schema import load_scenario

    base = load_scenario(spec.scenario, list(spec.sets))
    sea = base.scenario.platform.profile == "spec" and base.scenario.platform.spec is not None \
        and base.scenario.platform.spec.kind in SEA_KINDS
    target = base.scenario.target
    target_sea = target is not None and target.spec is not None and target.spec.kind in SEA_KINDS
    keys = ("seed",) + (("platform.spec.seed",) if sea else ()) + (("target.spec.seed",) if target_sea else ())
    if spec.seeds:
        clash = [a.key for a in spec.axes if a.key in keys]
        if clash:
            raise SweepError(f"--grid {clash[0]} and --seeds both set {clash[0]}: give one of them")
    return keys


def plan(spec: SweepSpec, out: Path, record: bool) -> tuple[list[Task], tuple[str, ...]]:
    """The sweep's tasks, each cell's scenario loaded once here so a bad key or value stops it at once."""
    from hil.config import ConfigError
    from hil.scenario.schema import load_scenario

    try:
        keys = seed_keys(spec)
        grid = cells(list(spec.axes), spec.seeds)
    except (ConfigError, GridError) as exc:
        raise SweepError(str(exc)) from None
    tasks = []
    for cell in grid:
        overrides = tuple(spec.sets) + tuple(cell_overrides(cell.point, cell.seed, keys))
        try:
            load_scenario(spec.scenario, list(overrides))
        except (ConfigError, ValueError) as exc:
            raise SweepError(f"cell {cell.index} ({cell.label()}): {exc}") from None
        record_to = str(out / "recordings" / f"cell-{cell.index:05d}.mcap") if record else ""
        tasks.append(Task(cell.index, cell.key, cell.label(), spec.scenario, overrides, cell.point, cell.seed, record_to))
    return tasks, keys


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


class _Progress:
    """A bar with the ETA on a terminal; elsewhere (a log) a line at every tenth of the cells."""

    def __init__(self, total: int, label: str, enabled: bool):
        from hil.progress import Progress

        self.tty = enabled and sys.stderr.isatty()
        self.enabled, self.total, self.label, self.said = enabled, total, label, 0
        self.bar = Progress(total, label, enabled=self.tty)

    def update(self, done: int, what: str) -> None:
        self.bar.update(done, what)
        if self.enabled and not self.tty and (10 * done // max(1, self.total) > self.said or done == self.total):
            self.said = 10 * done // max(1, self.total)
            _say(f"sweep: {self.label} {what}")

    def close(self) -> None:
        self.bar.close()


def _eta(done: int, total: int, elapsed_s: float) -> str:
    if not done:
        return "ETA -"
    left = elapsed_s / done * (total - done)
    return f"ETA {int(left // 60)}m{int(left % 60):02d}s"


def _check(engine, todo: list[Task], progress: bool) -> list[dict]:
    """Every cell's check, on the engine; a cell that cannot be built stops the sweep, naming it."""
    checks: list[dict] = [{}] * len(todo)
    bar = _Progress(len(todo), "check", progress)
    for n, (i, answer) in enumerate(engine.map(check_cell, todo), 1):
        checks[i] = answer if not isinstance(answer, Lost) else {"status": "error", "note": answer.why}
        bar.update(n, f"{n}/{len(todo)} cells checked")
    bar.close()
    errors = [(t, c) for t, c in zip(todo, checks) if c["status"] == "error"]
    if errors:
        t, c = errors[0]
        more = f" (and {len(errors) - 1} more cell(s))" if len(errors) > 1 else ""
        raise SweepError(f"cell {t.index} ({t.label}): {c['note']}{more}; nothing was run")
    unplayable = [(t, c) for t, c in zip(todo, checks) if c["status"] == "unplayable"]
    for t, c in unplayable[:5]:
        _say(f"sweep: cell {t.index} ({t.label}) is unplayable: {c['note']}")
    if len(unplayable) > 5:
        _say(f"sweep: ... {len(unplayable)} cells unplayable in all (status 'unplayable' in the results)")
    python = [c for c in checks if c["loop"] == "python"]
    if python:
        _say(f"sweep: {len(python)} cell(s) need the Python loop ({python[0]['note'].removeprefix('Python loop: ')}): "
             "they run slower than the compiled loop")
    return checks


def _run(engine, playable: list[tuple[Task, dict]], record_row: Callable[[dict], None], progress: bool) -> int:
    """The playable cells, on the engine; each row handed to `record_row` as it comes."""
    bar = _Progress(len(playable), "run", progress)
    started = time.perf_counter()
    n = 0
    for n, (i, answer) in enumerate(engine.map(run_cell, [t for t, _ in playable]), 1):
        t, c = playable[i]
        if isinstance(answer, Lost):
            answer = {**base_row(t), "status": "failed", "note": f"lost: {answer.why}", **c["config"]}
        answer["loop"] = c["loop"]
        answer["note"] = answer["note"] or c["note"]
        record_row(answer)
        bar.update(n, f"{n}/{len(playable)} cells, {_eta(n, len(playable), time.perf_counter() - started)}")
    bar.close()
    return n


def run_sweep(spec: SweepSpec, out: Path, *, record: bool = False, cluster: str | None = None,
              workers: int | None = None, progress: bool = True,
              on_row: Callable[[dict], None] | None = None) -> SweepOutcome:
    started = time.perf_counter()
    tasks, keys = plan(spec, out, record)
    manifest = {"scenario": spec.scenario, "sets": list(spec.sets), "seed_keys": list(keys), "source": spec.source,
                "axes": {a.key: list(a.values) for a in spec.axes}, "seeds": spec.seeds,
                "criteria": list(spec.criteria), "description": spec.description}
    res.check_manifest(out, manifest)
    journal_rows = res.read_journal(out)
    rows_by_key = {t.key: journal_rows[t.key] for t in tasks if journal_rows.get(t.key, {}).get("status") in res.DONE}
    kept = len(rows_by_key)
    todo = [t for t in tasks if t.key not in rows_by_key]
    points = len(tasks) // max(1, spec.seeds or 1)
    _say(f"sweep: {len(tasks)} cells ({points} points x {spec.seeds or 1} seed(s)) of {spec.scenario}"
         + (f"; {kept} done already in {out}, {len(todo)} to go" if kept else ""))
    ran = 0
    engine = make_engine(cluster, workers) if todo else None
    journal = res.Journal(out) if todo else None

    def record_row(row: dict) -> None:
        journal.append(row)
        rows_by_key[row["cell_key"]] = row
        if on_row is not None and row["status"] != "unplayable":
            on_row(row)

    try:
        if engine is not None:
            _say(f"sweep: engine {engine.name}, {engine.workers} worker(s)")
            checks = _check(engine, todo, progress)
            for t, c in zip(todo, checks):
                if c["status"] == "unplayable":
                    record_row({**base_row(t), "status": "unplayable", "note": c["note"], **c["config"]})
            ran = _run(engine, [(t, c) for t, c in zip(todo, checks) if c["status"] == "playable"], record_row, progress)
    finally:
        if journal is not None:
            journal.close()
        if engine is not None:
            engine.close()
    rows = [rows_by_key[t.key] for t in tasks]
    parquet, csv = res.write_tables(out, rows)
    return SweepOutcome(rows, ran, kept, sum(r["status"] == "unplayable" for r in rows),
                        sum(r["status"] == "failed" for r in rows), time.perf_counter() - started,
                        engine.name if engine else "-", engine.workers if engine else 0, parquet, csv)

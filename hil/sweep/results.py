"""A sweep's results directory: the journal rows are appended to as cells finish, and the tables.

    RESULTS/sweep.json       what was swept (scenario, overrides, axes, seeds, criteria): a resumed sweep must match
    RESULTS/journal.jsonl    one row per finished cell, appended and flushed as it comes (resume reads it)
    RESULTS/results.parquet  one row per cell and seed, in cell order: the point, status, every metric, the
    RESULTS/results.csv      resolved configuration (config.*) and the run's wall time (wall_s)

The journal's floats are written as repr, so a row read back is the row written, bit for bit; a last
line torn by a kill is ignored (that cell runs again).
"""
from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

JOURNAL, MANIFEST, PARQUET, CSV = "journal.jsonl", "sweep.json", "results.parquet", "results.csv"
DONE = ("ok", "unplayable")  # rows a resumed sweep keeps; failed ones run again


class ResultsError(ValueError):
    """A results directory that cannot be used or read: one line naming it."""


def check_manifest(out: Path, manifest: dict) -> None:
    """Write RESULTS/sweep.json, or check that a resumed sweep is the same sweep (its axes may grow)."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / MANIFEST
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ResultsError(f"{path}: not a sweep manifest ({exc})") from None
        for key in ("scenario", "sets", "seed_keys"):
            if old.get(key) != manifest.get(key):
                raise ResultsError(f"{out} holds another sweep ({key}: {old.get(key)!r}, now {manifest.get(key)!r}); "
                                   "give another --out, or remove it")
    path.write_text(json.dumps(manifest, indent=2) + "\n")


def read_manifest(out: Path) -> dict:
    path = out / MANIFEST
    return json.loads(path.read_text()) if path.exists() else {}


def read_journal(out: Path) -> dict[str, dict]:
    """Each cell's last row, by cell key."""
    path = out / JOURNAL
    rows: dict[str, dict] = {}
    if not path.exists():
        return rows
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue  # torn by a kill mid-write: that cell runs again
        if isinstance(row, dict) and "cell_key" in row:
            rows[row["cell_key"]] = row
    return rows


class Journal:
    def __init__(self, out: Path):
        path = out / JOURNAL
        if path.exists() and path.stat().st_size and not path.read_bytes().endswith(b"\n"):
            with path.open("a") as f:  # a torn last line: end it, so the next row starts a line of its own
                f.write("\n")
        self.file = path.open("a")

    def append(self, row: dict) -> None:
        self.file.write(json.dumps(row) + "\n")
        self.file.flush()
        os.fsync(self.file.fileno())

    def close(self) -> None:
        self.file.close()


def columns(rows: list[dict]) -> list[str]:
    """Every column, in first-seen order (rows of other scenarios' kinds add their metrics)."""
    seen: dict[str, None] = {}
    for row in rows:
        seen.update(dict.fromkeys(row))
    wall = [c for c in ("recording", "wall_s") if c in seen]  # last: the only columns that differ run to run
    return [c for c in seen if c not in wall] + wall


def write_tables(out: Path, rows: list[dict]) -> tuple[Path, Path]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = columns(rows)
    data = {c: [r.get(c) for r in rows] for c in cols}
    arrays = {}
    for c, values in data.items():
        try:
            arrays[c] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed kinds across cells (a number here, text there)
            arrays[c] = pa.array([None if v is None else json.dumps(v) for v in values])
    pq.write_table(pa.table(arrays), out / PARQUET)
    with (out / CSV).open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(cols)
        for r in rows:
            writer.writerow(["" if r.get(c) is None else _csv_text(r.get(c)) for c in cols])
    return out / PARQUET, out / CSV


def _csv_text(value) -> str:
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return str(value)


def read_rows(path: Path) -> list[dict]:
    """A sweep's rows from RESULTS (a directory) or its results.parquet."""
    import pyarrow.parquet as pq

    file = path / PARQUET if path.is_dir() else path
    if not file.exists():
        raise ResultsError(f"{path}: no sweep results ({PARQUET}) there; run `hil sweep ... --out {path}` first")
    try:
        return pq.read_table(file).to_pylist()
    except Exception as exc:  # pyarrow's own errors: a damaged or foreign file
        raise ResultsError(f"{file}: not readable as Parquet: {exc}") from None

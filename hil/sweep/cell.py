"""One cell of a sweep: its task, its check (can the platform play it?) and its run, as plain data.

`check_cell` and `run_cell` are what the engines ship to their workers (a process pool's or Dask's):
module-level functions of a picklable `Task`, returning plain dicts, never raising, so a worker's
answer always reaches the sweep. A run is `hil sim --no-record`'s (hil.sim.session.simulate): the
compiled loop where it plays the cell, else the Python loop; numba's kernels are compiled once and
cached on disk, so each worker process loads them once, at its first cell.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from hil.sweep.grid import Value, toml_value

ROW_STATUS = ("ok", "unplayable", "failed")  # failed: the run raised; rerun on resume


@dataclass(frozen=True)
class Task:
    index: int
    key: str  # Cell.key: identity across runs
    label: str
    scenario: str
    overrides: tuple[str, ...]  # the sweep's --set, then the cell's point and seed
    point: tuple[tuple[str, Value], ...]
    seed: int
    record_to: str = ""  # an MCAP path (--record), else metrics only


# Seed i sets each seed key to i plus its offset: the second vessel's sea (ship to ship) must not be the crane's own.
SEED_OFFSETS = {"target.spec.seed": 10}


def cell_overrides(point, seed: int, seed_keys: tuple[str, ...]) -> list[str]:
    return [f"{k}={toml_value(v)}" for k, v in point] + (
        [f"{k}={seed + SEED_OFFSETS.get(k, 0)}" for k in seed_keys] if seed else [])


def flat_config(plain, prefix: str = "config") -> dict:
    """A resolved scenario as columns: dotted keys; arrays and tables in arrays as JSON text."""
    out: dict = {}
    if isinstance(plain, dict):
        for k, v in plain.items():
            out.update(flat_config(v, f"{prefix}.{k}"))
    elif isinstance(plain, (list, tuple)):
        out[prefix] = json.dumps(plain)
    else:
        out[prefix] = plain
    return out


def base_row(task: Task) -> dict:
    return {"cell": task.index, "cell_key": task.key, "seed": task.seed, "status": "", "loop": "", "note": "",
            **{k: v for k, v in task.point}}


def _loaded(task: Task):
    from hil.scenario.schema import load_scenario

    return load_scenario(task.scenario, list(task.overrides))


def _config_columns(loaded) -> dict:
    from hil.config import to_plain

    return {**flat_config(to_plain(loaded.scenario)), "config.rig_patch": json.dumps(loaded.rig_patch, sort_keys=True),
            "config.plant_rig_patch": json.dumps(loaded.plant_rig_patch, sort_keys=True)}


def check_cell(task: Task) -> dict:
    """{"status": "playable" | "unplayable" | "error", "note", "loop", "config"}: the cell's scenario built
    as a session would be (every key, type and range; the motion against the platform's envelope)."""
    import platform_motion as pm
    from hil.scenario.build import build
    from hil.scenario.events import process_only_events
    from hil.sim import compiled as sim_compiled

    try:
        loaded = _loaded(task)
        config = _config_columns(loaded)
        try:
            setup = build(loaded)
        except pm.EnvelopeError as exc:
            return {"status": "unplayable", "note": f"beyond the {loaded.scenario.platform.geometry} envelope: {exc}",
                    "loop": "", "config": config}
        services = process_only_events(loaded)
        if services:  # hil sim refuses them too: they need the services as processes over Zenoh
            return {"status": "error", "note": f"{', '.join(services)} need the services as processes over Zenoh "
                    "(`hil run`); a sweep runs its cells in process", "loop": "", "config": config}
        why = sim_compiled.unsupported(setup)
        return {"status": "playable", "note": ("Python loop: " + ", ".join(why)) if why else "",
                "loop": "python" if why else "compiled", "config": config}
    except Exception as exc:  # the sweep stops before anything runs, naming this cell and why
        return {"status": "error", "note": f"{type(exc).__name__}: {exc}" if not _known(exc) else str(exc),
                "loop": "", "config": {}}


def _known(exc: BaseException) -> bool:
    from hil.config import ConfigError
    from platform_motion import ProfileError

    return isinstance(exc, (ConfigError, ProfileError, ValueError))


def run_cell(task: Task) -> dict:
    """The cell's row: every metric, its resolved configuration, how it ran (never raises)."""
    from hil.sim.session import simulate

    row = base_row(task)
    started = time.perf_counter()
    try:
        loaded = _loaded(task)
        row.update(_config_columns(loaded))
        out = Path(task.record_to) if task.record_to else None
        outcome = simulate(loaded, out)
        row["status"] = "ok"
        row.update({k: v for k, v in outcome.metrics.items() if k not in ("scenario", "swing_damping", "prediction")})  # in config
        if out is not None:
            row["recording"] = str(out)
    except Exception as exc:  # recorded as a failed row; a resumed sweep runs it again
        row["status"] = "failed"
        row["note"] = f"{type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - started
    return row

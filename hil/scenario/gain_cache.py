"""LQR gains solved by python-control once per machine, then read from disk.

Importing python-control costs ~2 s of CPU (it pulls in scipy.signal, scipy.stats and matplotlib), and
every process that designs the controller (the controller and recorder services, the runner's review,
`hil sim`) did it for the same two Riccati solutions. The gain is a pure function of (A, B, Q, R) and
of the solver's packages' versions (python-control, slycot, scipy, numpy), so it is kept under that key: the floats python-control returned, exactly
(JSON writes a float's shortest repr, which reads back to the same double), so a design from the cache
equals one solved here bit for bit.

A file that does not hold the inputs it is named for, or does not parse, is solved again and
rewritten; a cache that cannot be written costs time, never a result.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from importlib import metadata
from pathlib import Path

import numpy as np

from crane_controller import swing

CACHE_ENV = "HIL_CACHE_DIR"  # where the gains are kept (default: ~/.cache/heave-hil)
KIND = "lqr-gain"


def cache_dir() -> Path | None:
    """Where gains are kept; None where there is no such place (no home directory): then solved each time."""
    configured = os.environ.get(CACHE_ENV)
    if configured:
        return Path(configured)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path(os.path.expanduser("~")) / ".cache"  # "~" itself where no home is known
    return base / "heave-hil" if base.is_absolute() else None  # never a "~" folder in the working directory


FORMAT = 1  # of an entry, and of what swing.lqr_gain does with the solver's K: a change needs a new one
SOLVER_PACKAGES = ("control", "slycot", "scipy", "numpy")  # python-control solves with slycot when it is there


def _solver_versions() -> str:
    def version(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:  # slycot may be absent; then python-control solves with scipy
            return "absent"

    return " ".join(f"{name} {version(name)}" for name in SOLVER_PACKAGES)


def _inputs(a: np.ndarray, b: np.ndarray, q_diag: tuple[float, ...], r: float) -> dict:
    return {"kind": KIND, "format": FORMAT, "solver": _solver_versions(),
            "a": np.asarray(a, dtype=float).tolist(), "b": np.asarray(b, dtype=float).tolist(),
            "q_diag": [float(v) for v in q_diag], "r": float(r)}


def _path(inputs: dict) -> Path | None:
    folder = cache_dir()
    if folder is None:
        return None
    key = hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()[:32]
    return folder / f"{KIND}-{key}.json"


def _read(path: Path | None, inputs: dict, n: int) -> tuple[float, ...] | None:
    if path is None:
        return None
    try:
        entry = json.loads(path.read_text())
        gain = entry["gain"]
        if entry.get("inputs") != inputs or len(gain) != n:
            return None
        out = tuple(float(v) for v in gain)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return out if all(math.isfinite(v) for v in out) else None


def _write(path: Path | None, inputs: dict, gain: tuple[float, ...]) -> None:
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump({"inputs": inputs, "gain": list(gain)}, f)
        os.replace(tmp, path)  # whole or not at all: a concurrent reader never sees half a file
    except OSError:
        pass


def lqr_gain(a: np.ndarray, b: np.ndarray, q_diag: tuple[float, ...], r: float) -> tuple[float, ...]:
    """crane_controller.swing.lqr_gain, solved once per machine and set of inputs."""
    inputs = _inputs(a, b, q_diag, r)
    path = _path(inputs)
    n = np.asarray(b).shape[0]
    gain = _read(path, inputs, n)
    if gain is None:
        gain = swing.lqr_gain(a, b, q_diag, r)
        _write(path, inputs, gain)
    return gain

"""A session as named numpy columns, whether collected in memory or read from a recording."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SessionSeries:
    t_s: np.ndarray  # (n,)
    q: np.ndarray  # (n, 4) true joints
    tool_global_m: np.ndarray  # (n, 2)
    tool_local_m: np.ndarray  # (n, 2)
    heave_m: np.ndarray  # (n,)
    x_ref_local_m: np.ndarray  # (n, 2) the controller's reference, with the compensation
    lqr_accel_mps2: np.ndarray
    lqr_velocity_mps: np.ndarray
    lqr_offset_m: np.ndarray
    q4_estimate_rad: np.ndarray
    u: np.ndarray  # (n, 3)
    valve_scale: np.ndarray


# A collected row: t | q 4 | tool_global 2 | tool_local 2 | heave | x_ref 2 | lqr 3 | q4 estimate | u 3 | valve scale
ROW_WIDTH = 20


class SeriesCollector:
    """A Sink that keeps the columns metrics need (the 'metrics only' mode for sweeps), up to n periods."""

    def __init__(self, n: int):
        self._cap = n
        self._rows: list[tuple] = []  # one flat tuple per period: appending is cheaper than numpy row writes

    @property
    def n(self) -> int:
        return len(self._rows)

    def period(self, p) -> None:
        if len(self._rows) >= self._cap:
            return
        tr = p.truth
        c = p.command
        self._rows.append((p.t_s, *tr.q, *tr.tool_global, *tr.tool_local, p.platform.heave_m, *c.x_ref, c.lqr_accel,
                           c.lqr_velocity, c.lqr_offset, c.q4_estimate, *c.u, c.valve_scale))

    def series(self) -> SessionSeries:
        return series_of_rows(np.array(self._rows, dtype=np.float64).reshape(-1, ROW_WIDTH))


def series_of_rows(a: np.ndarray) -> SessionSeries:
    """SessionSeries of an (n, ROW_WIDTH) array of SeriesCollector rows."""
    return SessionSeries(a[:, 0].copy(), a[:, 1:5].copy(), a[:, 5:7].copy(), a[:, 7:9].copy(), a[:, 9].copy(),
                         a[:, 10:12].copy(), a[:, 12].copy(), a[:, 13].copy(), a[:, 14].copy(), a[:, 15].copy(),
                         a[:, 16:19].copy(), a[:, 19].copy())

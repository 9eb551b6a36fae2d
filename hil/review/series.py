"""A session as named numpy columns, whether collected in memory or read from a recording (load_session)."""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hil.plant import mru
from hil.plant.mru import MruParams, deck_from_reading
from hil.recording.reader import open_recording
from hil.recording.session_file import METADATA_NAME, RecordingError
from hil.scenario.schema import Scenario
from hil.transport import keys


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
    deck_pose: np.ndarray  # (n, 6) the platform's pose: surge, sway, heave m; roll, pitch, yaw rad (pose.py)
    base_offset_m: tuple[float, float]  # r0: joint 1 from the platform's rotation centre, deck axes (the rig's)
    # platform.motion_source = "mru": (n, 3) surge m, heave m, phi rad the controller took from the MRU; else None
    deck_measured: np.ndarray | None = None
    # ship to ship ([target]): (n, 2) the followed point's displacement in W from the second platform's state; else None
    target_m: np.ndarray | None = None


# A collected row: t | q 4 | tool_global 2 | tool_local 2 | heave | x_ref 2 | lqr 3 | q4 estimate | u 3 | valve scale
# | deck pose 6
ROW_WIDTH = 26


class SeriesCollector:
    """A Sink that keeps the columns metrics need (the 'metrics only' mode for sweeps), up to n periods."""

    def __init__(self, n: int, base_offset_m: tuple[float, float], mru: MruParams | None = None):
        self._cap = n
        self.base_offset_m = (float(base_offset_m[0]), float(base_offset_m[1]))
        self._rows: list[tuple] = []  # one flat tuple per period: appending is cheaper than numpy row writes
        self._mru = mru  # the session's MRU: the deck the controller took from it is kept too
        self._deck_measured: list[tuple] = []
        self._target_m: list[tuple] = []  # ship to ship: the followed point's displacement in W

    @property
    def n(self) -> int:
        return len(self._rows)

    def period(self, p) -> None:
        if len(self._rows) >= self._cap:
            return
        tr = p.truth
        c = p.command
        self._rows.append((p.t_s, *tr.q, *tr.tool_global, *tr.tool_local, p.platform.heave_m, *c.x_ref, c.lqr_accel,
                           c.lqr_velocity, c.lqr_offset, c.q4_estimate, *c.u, c.valve_scale,
                           *p.platform.pose.as_tuple()))
        if self._mru is not None:
            self._deck_measured.append(deck_from_reading(p.measurement.mru, self._mru)[0:3])
        if p.target_m is not None:
            self._target_m.append(p.target_m)

    def series(self) -> SessionSeries:
        s = series_of_rows(np.array(self._rows, dtype=np.float64).reshape(-1, ROW_WIDTH), self.base_offset_m)
        if self._target_m:
            s = dataclasses.replace(s, target_m=np.array(self._target_m, dtype=np.float64).reshape(-1, 2))
        if self._mru is None:
            return s
        return dataclasses.replace(s, deck_measured=np.array(self._deck_measured, dtype=np.float64).reshape(-1, 3))


def series_of_rows(a: np.ndarray, base_offset_m: tuple[float, float]) -> SessionSeries:
    """SessionSeries of an (n, ROW_WIDTH) array of SeriesCollector rows."""
    return SessionSeries(a[:, 0].copy(), a[:, 1:5].copy(), a[:, 5:7].copy(), a[:, 7:9].copy(), a[:, 9].copy(),
                         a[:, 10:12].copy(), a[:, 12].copy(), a[:, 13].copy(), a[:, 14].copy(), a[:, 15].copy(),
                         a[:, 16:19].copy(), a[:, 19].copy(), a[:, 20:26].copy(), base_offset_m)


def load_session(path: Path | str) -> tuple[SessionSeries, Scenario, dict, object]:
    """A recording's series, its scenario (from the metadata), the resolved config, the Recording."""
    from hil.config import load_typed

    with open(path, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise RecordingError(f"{path}: not an MCAP file (its first bytes are not the MCAP magic)")
    rec = open_recording(path)
    meta = rec.metadata.get(METADATA_NAME)
    if meta is None or "config" not in meta:
        raise RecordingError(f"{path}: no '{METADATA_NAME}' metadata with a 'config' key: not a heave-hil session")
    config = json.loads(meta["config"])
    scenario = load_typed(Scenario, config["scenario"], source=f"{path} metadata")
    session = scenario.recording.session
    needed = {name: keys.topic(session, name) for name in ("plant/state", "controller/status")}
    for name, tp in needed.items():
        if tp not in rec.topics:
            raise RecordingError(f"{path}: the stream {tp} is missing (streams: {', '.join(rec.topics)})")
    ps = rec.stream(needed["plant/state"]).by_header_time()  # published order: a recovered sample is written late
    cs = rec.stream(needed["controller/status"]).by_header_time()
    n = min(len(ps), len(cs))
    t = np.asarray(ps["header.t"][:n])
    series = SessionSeries(
        t_s=np.asarray(ps["header.t"][:n]),
        q=np.asarray(ps["q"][:n]),
        tool_global_m=np.asarray(ps["tool_global"][:n]),
        tool_local_m=np.asarray(ps["tool_local"][:n]),
        heave_m=np.asarray(ps["heave"][:n]),
        x_ref_local_m=np.asarray(cs["x_ref"][:n]),
        lqr_accel_mps2=np.asarray(cs["lqr_accel"][:n]),
        lqr_velocity_mps=np.asarray(cs["lqr_velocity"][:n]),
        lqr_offset_m=np.asarray(cs["lqr_offset"][:n]),
        q4_estimate_rad=np.asarray(cs["q4_estimate"][:n]),
        u=np.asarray(ps["u_applied"][:n]),
        valve_scale=np.asarray(cs["valve_scale"][:n]),
        deck_pose=_deck_pose(rec, keys.topic(session, "platform/state"), t, np.asarray(ps["heave"][:n])),
        base_offset_m=_base_offset_m(config),
        deck_measured=_deck_measured(rec, keys.topic(session, "plant/measurement"), scenario, config, n),
        target_m=_target_m(rec, keys.topic(session, "target/state"), scenario, t),
    )
    return series, scenario, config, rec


def _target_m(rec, topic: str, scenario: Scenario, t: np.ndarray) -> np.ndarray | None:
    """Ship to ship: the followed point's displacement in W at the plant's instants, from the recorded target/state
    (None without a [target] or its stream). A sample per tick in lockstep and hil sim; in real time the newest at
    or before each instant."""
    from crane_controller.target_follow import point_motion

    if scenario.target is None or topic not in rec.topics:
        return None
    st = rec.stream(topic)
    if not len(st):
        return None
    tt, position, rpy = np.asarray(st["header.t"]), np.asarray(st["position"]), np.asarray(st["orientation_rpy"])
    if position.ndim != 2 or position.shape[1:] != (3,) or rpy.shape != position.shape:
        return None
    order = np.argsort(tt, kind="stable")
    tt, position, rpy = tt[order], position[order], rpy[order]
    idx = np.clip(np.searchsorted(tt, t + 1e-9, side="right") - 1, 0, len(tt) - 1)
    point = (float(scenario.target.point_m[0]), float(scenario.target.point_m[1]))
    rows = [point_motion(point, position[i, 0], position[i, 2], rpy[i, 1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[0]
            for i in idx.tolist()]
    return np.array(rows, dtype=np.float64).reshape(-1, 2)


def _deck_measured(rec, topic: str, scenario: Scenario, config: dict, n: int) -> np.ndarray | None:
    """The deck the controller took from the MRU (the recorded readings moved as it moved them), or None."""
    from hil.config import load_typed
    from hil.plant.params import Rig

    if scenario.platform.motion_source != "mru" or topic not in rec.topics:
        return None
    readings = np.asarray(rec.stream(topic).by_header_time()["mru"][:n])
    rig = load_typed(Rig, config["rig"], source="recording metadata")
    if rig.mru is None or readings.ndim != 2 or readings.shape[1:] != (6,) or len(readings) < n:
        return None
    params = mru.rig_params(rig.mru, scenario.platform.mru_preset, 1.0 / rig.timing.control_rate_hz,
                            rig.geometry.base_offset_m)
    return np.array([deck_from_reading(r, params)[0:3] for r in readings.tolist()], dtype=np.float64).reshape(-1, 3)


def _deck_pose(rec, topic: str, t: np.ndarray, heave_m: np.ndarray) -> np.ndarray:
    """The platform's pose at the plant's instants t, from its platform/state stream (pure heave without one)."""
    pose = np.zeros((len(t), 6))
    pose[:, 2] = heave_m
    if topic not in rec.topics:
        return pose
    plat = rec.stream(topic).by_header_time()  # np.interp needs its instants increasing
    if not len(plat):
        return pose
    tp = np.asarray(plat["header.t"])
    position, rpy = np.asarray(plat["position"]), np.asarray(plat["orientation_rpy"])
    if position.ndim != 2 or position.shape[1:] != (3,) or rpy.shape != position.shape:
        return pose
    for i, column in enumerate((position[:, 0], position[:, 1], None, rpy[:, 0], rpy[:, 1], rpy[:, 2])):
        if column is not None:
            pose[:, i] = np.interp(t, tp, column)  # the same instants in a lockstep recording: exact
    return pose


def _base_offset_m(config: dict) -> tuple[float, float]:
    """The plant's r0 from a recording's resolved config; recordings from before the plant felt the deck's turn
    have none (it was not modelled: joint 1 at the centre)."""
    geometry = (config.get("plant_truth", {}).get("rig") or config["rig"])["geometry"]
    r0 = geometry.get("base_offset_m", (0.0, 0.0))
    return float(r0[0]), float(r0[1])

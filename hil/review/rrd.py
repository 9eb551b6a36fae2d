"""A recording as a rerun .rrd: every numeric field as a time series, the rig drawn in 3-D.

Written with an explicit :class:`rerun.RecordingStream` saved to a file (no viewer, no global
recording) and the columnar API (``send_columns``), one call per field, so a long session
converts in seconds. Everything is on one timeline, ``session_time`` (a duration: the
messages' ``header.t``).

Entities:
    streams/<service>/<stream>/<field>   Scalars (a vector field is one entity, one series
                                         per element, named by SeriesLines)
    world                                ViewCoordinates, Z up (x1 -> x, x2 -> z)
    world/platform                       Transform3D from platform/state (position, roll/pitch/yaw)
    world/platform/deck                  Boxes3D (static), the platform top
    world/platform/crane                 LineStrips3D: joint 1 -> joint 2 -> tool point -> payload
    world/platform/crane/payload         Points3D: the payload centre C
    world/heave_hil_crane/...            the crane's URDF (hil.review.urdf, the true rig's), loaded by rerun's
                                         URDF support; its root frame "platform" is world/platform's, and
    world/crane_joints/<joint>           its joints' Transform3D per sample (parent and child frames named)
    events                               TextLog of hil/<session>/events
"""
from __future__ import annotations

import os
import uuid
from pathlib import Path

import numpy as np

from hil.progress import Progress
from hil.review.session import ReviewSession
from hil.transport import keys

TIMELINE = "session_time"
VIZ_RATE_HZ = 50.0  # 3-D drawing rate: smooth to watch, 1/4 of the control rate
_SKIP_COLUMNS = ("log_time_ns", "publish_time_ns", "sequence", "measurement_seq")  # counters, not signals
_ELEMENT_NAMES = {
    "q": ("q1 [rad]", "q2 [rad]", "q3 [m]", "q4 [rad]"),
    "qd": ("q1 rate", "q2 rate", "q3 rate", "q4 rate"),
    "tool_local": ("x1", "x2"), "tool_global": ("horizontal", "vertical"), "payload_global": ("horizontal", "vertical"),
    "x_ref": ("x1", "x2"), "xd_ref": ("x1", "x2"), "tool_measured": ("x1", "x2"),
    "position": ("surge", "sway", "heave"), "orientation_rpy": ("roll", "pitch", "yaw"),
    "velocity": ("surge", "sway", "heave", "roll", "pitch", "yaw"),
    "acceleration": ("surge", "sway", "heave", "roll", "pitch", "yaw"),
    "pendulum_specific_force": ("tangential", "along rod"),
}
_WARN_EVENT_KINDS = ("safe_entered", "estop", "stale_command", "invalid_input", "limit", "liveliness_lost",
                     "deadline_missed", "seq_gap", "lockstep_timeout", "recorder_drop")


def _rr():
    # Analytics would reach the network; this process never wants it.
    os.environ.setdefault("RERUN_ANALYTICS", "0")
    import rerun as rr

    return rr


def scalar_fields(session: ReviewSession) -> dict[str, dict[str, np.ndarray]]:
    """{entity path: {"t": (n,), "values": (n,) or (n, k)}} for every numeric field of our streams."""
    out: dict[str, dict[str, np.ndarray]] = {}
    prefix = f"{keys.session_prefix(session.session_name)}/"
    for info in session.recording.channels.values():
        if not info.schema_name.startswith("heave_hil.") or info.message_count == 0:
            continue
        stream = session.streams.raw(info.topic)
        if len(stream) == 0 or "header.t" not in stream:
            continue
        t = np.asarray(stream["header.t"], dtype=np.float64)
        short = info.topic[len(prefix):] if info.topic.startswith(prefix) else info.topic
        for name in stream.columns:
            if name in _SKIP_COLUMNS or name.startswith("header."):
                continue
            values = stream[name]
            if not isinstance(values, np.ndarray) or values.dtype.kind not in "fiub" or values.ndim > 2:
                continue
            if values.ndim == 2 and values.shape[1] == 0:
                continue
            out[f"streams/{short}/{name}"] = {"t": t, "values": values.astype(np.float64)}
    return out


def crane_points(q: np.ndarray, l1_m: float, l2_m: float, lc_m: float, r0_m=(0.0, 0.0),
                 deck_angle_rad: np.ndarray | float = 0.0) -> np.ndarray:
    """(n, 4, 3) points joint 1, joint 2, tool point, payload centre in the platform frame (x1 -> x, x2 -> z),
    :func:`hil.messages.codec.crane_points` for n samples (joint 1 at r0; the rope turned by -phi on the deck)."""
    q1, q2, q3, q4 = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    j1 = np.broadcast_to(np.asarray(r0_m, dtype=np.float64), (len(q), 2))
    j2 = j1 + np.stack([l1_m * np.cos(q1), l1_m * np.sin(q1)], axis=1)
    reach = l2_m + q3
    tool = j2 + np.stack([reach * np.cos(q1 - q2), reach * np.sin(q1 - q2)], axis=1)
    rope = q4 - deck_angle_rad
    payload = tool + np.stack([lc_m * np.sin(rope), -lc_m * np.cos(rope)], axis=1)
    planar = np.stack([j1, j2, tool, payload], axis=1)  # (n, 4, 2)
    return np.stack([planar[..., 0], np.zeros(planar.shape[:2]), planar[..., 1]], axis=2)


def rpy_to_quaternion_xyzw(rpy: np.ndarray) -> np.ndarray:
    """(n, 3) roll, pitch, yaw (rad, z-y-x) -> (n, 4) quaternions x, y, z, w."""
    half = rpy / 2.0
    cr, sr = np.cos(half[:, 0]), np.sin(half[:, 0])
    cp, sp = np.cos(half[:, 1]), np.sin(half[:, 1])
    cy, sy = np.cos(half[:, 2]), np.sin(half[:, 2])
    return np.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy], axis=1)


def _decimation(t: np.ndarray) -> int:
    if len(t) < 2:
        return 1
    dt = float(np.median(np.diff(t)))
    return max(1, int(round(1.0 / (VIZ_RATE_HZ * dt)))) if dt > 0 else 1


def blueprint(session: ReviewSession):
    """A default layout: the rig in 3-D, q4, tool vertical vs heave, valve commands, events."""
    import rerun.blueprint as rrb

    base = "streams"
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="rig"),
                rrb.TextLogView(origin="events", name="events"),
                row_shares=[3, 1],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin=f"{base}/plant/state/q", name="joints q (q4: pendulum)"),
                rrb.TimeSeriesView(origin=base, name="tool global vs heave",
                                   contents=[f"{base}/plant/state/tool_global", f"{base}/plant/state/heave"]),
                rrb.TimeSeriesView(origin=f"{base}/controller/command/u", name="valve commands u"),
                rrb.TimeSeriesView(origin=base, name="compensation (lqr_velocity)",
                                   contents=[f"{base}/controller/status/lqr_velocity"]),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def write_rrd(session: ReviewSession, path: Path, *, progress: bool = True) -> Path:
    """Write ``session`` as an .rrd at ``path`` (see the module docstring for the entities)."""
    rr = _rr()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("heave-hil", recording_id=str(uuid.uuid4()), send_properties=True)
    rec.save(path, default_blueprint=blueprint(session))
    rec.send_recording_name(f"{session.name} ({session.path.name})")
    fields = scalar_fields(session)
    bar = Progress(len(fields) + 2, f"rrd {path.name}", enabled=progress)
    try:
        for entity, column in fields.items():
            values = column["values"]
            index = [rr.TimeColumn(TIMELINE, duration=column["t"])]
            if values.ndim == 2:
                k = values.shape[1]
                field = entity.rsplit("/", 1)[-1]
                names = _ELEMENT_NAMES.get(field, ())
                names = names if len(names) == k else tuple(f"{field}[{i}]" for i in range(k))
                rec.log(entity, rr.SeriesLines(names=list(names)), static=True)
                scalars = rr.Scalars.columns(scalars=values.reshape(-1)).partition(np.full(len(values), k))
            else:
                scalars = rr.Scalars.columns(scalars=values)
            rec.send_columns(entity, indexes=index, columns=scalars)
            bar.step(entity)
        _write_world(rr, rec, session)
        _write_crane_urdf(rr, rec, session)
        bar.step("3-D rig")
        _write_events(rr, rec, session)
        bar.step("events")
        rec.flush()
    finally:
        rec.disconnect()
        bar.close()
    return path


def _true_rig(session: ReviewSession) -> dict:
    """The rig the plant's truth moves (the recording's [plant.rig] when it differs from the controller's)."""
    return session.config.get("plant_truth", {}).get("rig") or session.config["rig"]


def _deck_angle(session: ReviewSession, t: np.ndarray) -> np.ndarray:
    """phi = -pitch (docs/conventions.md) at times ``t``, from platform/state (level without one)."""
    platform_topic = f"{keys.session_prefix(session.session_name)}/platform/state"
    if platform_topic in session.recording.topics:
        ps = session.streams.raw(platform_topic)
        rpy = np.asarray(ps["orientation_rpy"]) if len(ps) else np.zeros((0, 3))
        if rpy.ndim == 2 and rpy.shape[1] == 3 and len(rpy):
            return -np.interp(t, np.asarray(ps["header.t"]), rpy[:, 1])
    return np.zeros(len(t))


def _write_world(rr, rec, session: ReviewSession) -> None:
    rig = _true_rig(session)
    l1, l2 = rig["geometry"]["link1_length_m"], rig["geometry"]["link2_length_m"]
    lc, r0 = rig["payload"]["com_distance_m"], tuple(rig["geometry"]["base_offset_m"])
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("world/platform/deck", rr.Boxes3D(centers=[[0.5, 0.0, -0.03]], half_sizes=[[0.9, 0.6, 0.03]],
                                             colors=[[120, 130, 140]], fill_mode="solid"), static=True)
    prefix = f"{keys.session_prefix(session.session_name)}/"
    platform_topic = prefix + "platform/state"
    if platform_topic in session.recording.topics:
        ps = session.streams.raw(platform_topic)
        if len(ps):
            t = np.asarray(ps["header.t"])
            step = _decimation(t)
            rec.send_columns("world/platform", indexes=[rr.TimeColumn(TIMELINE, duration=t[::step])],
                             columns=rr.Transform3D.columns(
                                 translation=np.asarray(ps["position"])[::step],
                                 quaternion=rpy_to_quaternion_xyzw(np.asarray(ps["orientation_rpy"])[::step])))
    series = session.series
    if len(series.t_s):
        step = _decimation(series.t_s)
        t = series.t_s[::step]
        points = crane_points(series.q[::step], l1, l2, lc, r0, _deck_angle(session, t))
        index = [rr.TimeColumn(TIMELINE, duration=t)]
        rec.log("world/platform/crane", rr.LineStrips3D.from_fields(colors=[[242, 153, 26]], radii=[0.02]),
                static=True)
        rec.send_columns("world/platform/crane", indexes=index,
                         columns=rr.LineStrips3D.columns(strips=points).partition(np.ones(len(t), dtype=int)))
        rec.log("world/platform/crane/payload", rr.Points3D.from_fields(colors=[[51, 128, 230]], radii=[0.06]),
                static=True)
        rec.send_columns("world/platform/crane/payload", indexes=index,
                         columns=rr.Points3D.columns(positions=points[:, 3, :]))


def _write_crane_urdf(rr, rec, session: ReviewSession) -> None:
    """The crane's URDF as rerun loads it, moved per sample by its joints' transforms (decimated as the rest)."""
    import tempfile

    from rerun.urdf import UrdfTree

    from hil.review.urdf import JOINTS, crane_urdf_of_config, joint_positions

    series = session.series
    if not len(series.t_s):
        return
    urdf = crane_urdf_of_config(_true_rig(session))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "crane.urdf"
        path.write_text(urdf, encoding="utf-8")
        tree = UrdfTree.from_file_path(path, entity_path_prefix="world")
        tree.log_urdf_to_recording(rec)
    # the URDF's root link is the platform: its frame is world/platform's (moved by platform/state)
    rec.log("world/crane_joints/platform", rr.Transform3D(parent_frame="tf#/world/platform", child_frame="platform"),
            static=True)
    step = _decimation(series.t_s)
    t, q = series.t_s[::step], series.q[::step]
    values = dict(zip(JOINTS, joint_positions((q[:, 0], q[:, 1], q[:, 2], q[:, 3]), _deck_angle(session, t))))
    index = [rr.TimeColumn(TIMELINE, duration=t)]
    for name in JOINTS:
        columns = tree.get_joint_by_name(name).compute_transform_columns(np.asarray(values[name]), clamp=False)
        rec.send_columns(f"world/crane_joints/{name}", indexes=index, columns=columns)


def _write_events(rr, rec, session: ReviewSession) -> None:
    events = session.events()
    if not events:
        return
    t = np.array([e[0] for e in events])
    text = [f"{source}: {kind}: {detail}" if detail else f"{source}: {kind}" for _, source, kind, detail in events]
    level = ["WARN" if kind in _WARN_EVENT_KINDS else "INFO" for _, _, kind, _ in events]
    rec.send_columns("events", indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                     columns=rr.TextLog.columns(text=text, level=level))

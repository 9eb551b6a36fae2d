"""One session's MCAP: the sink that writes it and the loader that reads it back for metrics.

Topics are the Zenoh key expressions (hil/<session>/<service>/<stream>); the visual streams
use Foxglove's schemas so Foxglove and rerun open the file natively.
"""
from __future__ import annotations

import json
import platform as host_platform
import socket
import subprocess
import time
import uuid
from pathlib import Path

from hil.messages import SCHEMA_VERSION, codec
from hil.messages.throttle import EventThrottle
from hil.recording.offload import RecorderProcess
from hil.recording.writer import McapRecorder
from hil.transport import keys

METADATA_NAME = "hil.session"
# The streams an in-process session writes: one control period's, the 3-D scene and the events
# (their types, rates and decimation from the stream registry, hil.transport.keys.STREAMS).
PERIOD_STREAMS = ("platform/state", "plant/measurement", "plant/state", "controller/command", "controller/status",
                  "events", "viz/platform", "viz/crane")
CRANE_TF = "viz/crane_tf"  # the URDF's link frames, written when the sink has the crane's URDF
TARGET_STATE = "target/state"  # ship to ship: the second platform's state, written when the sink has a target


def git_revision() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).resolve().parent, timeout=5).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def session_metadata(config: dict, mode: str) -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    try:
        pkg = version("heave-hil")
    except PackageNotFoundError:
        pkg = "unknown"
    return {
        "config": json.dumps(config, sort_keys=True),
        "mode": mode,
        "schema_version": str(SCHEMA_VERSION),
        "package_version": pkg,
        "git_revision": git_revision(),
        "hosts": json.dumps({socket.gethostname(): {"python": host_platform.python_version()}}),
        "clock_offsets_ns": json.dumps({socket.gethostname(): 0}),
    }


_STREAM_FIELDS = {name: codec.stream_field(name) for name in ("platform/state", "plant/measurement", "plant/state",
                                                                "controller/command", "controller/status",
                                                                TARGET_STATE)}

class McapSink:
    """Writes every control period of an in-process session as the distributed services would (with ``crane``,
    a hil.review.urdf.CraneTransforms: the URDF attached and its link frames on viz/crane_tf, as the recorder)."""

    def __init__(self, path: Path | str, session: str, config: dict, swing_damping: str, geometry: tuple,
                 mode: str = "sim", epoch_ns: int | None = None, offload: bool = True, crane=None,
                 target: bool = False):
        self.path = Path(path)
        self.session = session
        self.swing_damping = swing_damping
        self.geometry = geometry  # codec.crane_scene's L1, L2, Lc, base offset r0 for the 3-D drawing
        self.crane = crane
        self.boot = uuid.uuid4().hex[:12]
        self.epoch_ns = time.time_ns() if epoch_ns is None else epoch_ns
        # In-process sessions hand the MCAP work to a child process (another core).
        self.recorder = RecorderProcess(self.path) if offload else McapRecorder(self.path, validate_payloads=False)
        self.topics = {name: keys.topic(session, name)
                       for name in PERIOD_STREAMS + ((CRANE_TF,) if crane else ()) + ((TARGET_STATE,) if target else ())}
        for name, tp in self.topics.items():
            self.recorder.add_channel(tp, keys.message_class(keys.by_name(name)))
        self.recorder.add_metadata(METADATA_NAME, session_metadata(config, mode))
        if crane is not None:
            self.recorder.add_attachment(crane.attachment_name, crane.urdf.encode(), media_type="application/xml")
        self._next_event_seq = 0  # events/ seq: after the ones written with an explicit seq
        self._throttles: dict[str, EventThrottle] = {}  # per source, as each service throttles its own

    def stamp(self, t_s: float) -> int:
        return self.epoch_ns + int(round(t_s * 1e9))

    def period(self, p) -> None:
        t_ns = self.stamp(p.t_s)
        hdr = codec.header_prefix(p.t_s, p.k, self.boot, t_ns)  # + each stream's field, as the services send
        f = _STREAM_FIELDS
        tp = self.topics
        w = self.recorder.write
        plat = p.platform
        w(tp["platform/state"], codec.platform_state(hdr + f["platform/state"], plat, "", False), t_ns, t_ns, p.k)
        if p.target is not None and TARGET_STATE in tp:  # ship to ship: as the target's generator sends it
            w(tp[TARGET_STATE], codec.platform_state(hdr + f[TARGET_STATE], p.target, "", False), t_ns, t_ns, p.k)
        w(tp["plant/measurement"], codec.plant_measurement(hdr + f["plant/measurement"], p.measurement, p.arm_state),
          t_ns, t_ns, p.k)
        w(tp["plant/state"], codec.plant_state(hdr + f["plant/state"], p.truth, p.u_applied,
                                              (plat.heave_m, plat.heave_rate_mps, plat.heave_accel_mps2),
                                              p.arm_state, p.load_holding_open), t_ns, t_ns, p.k)
        w(tp["controller/command"], codec.valve_command(hdr + f["controller/command"], p.command), t_ns, t_ns, p.k)
        w(tp["controller/status"], codec.controller_status(hdr + f["controller/status"], p.command, self.swing_damping),
          t_ns, t_ns, p.k)
        if p.k % keys.VIZ_DECIMATION == 0:
            w(tp["viz/platform"], codec.platform_transform(t_ns, plat.pose), t_ns, t_ns)
            deck_rad = -plat.pose.pitch_rad  # phi, as the plant turned its deck (docs/conventions.md)
            w(tp["viz/crane"], codec.crane_scene(t_ns, p.truth.q, *self.geometry, deck_angle_rad=deck_rad), t_ns, t_ns)
            if self.crane is not None:
                w(tp[CRANE_TF], self.crane.payload(t_ns, p.truth.q, deck_rad), t_ns, t_ns, p.k)
        for ev in p.events:  # the adapter's events of the period, as the service sends them
            self.event(p.t_s, self._next_event_seq, "plant", ev.kind, ev.detail)

    def event(self, t_s: float, seq: int, source: str, kind: str, detail: str) -> None:
        if not self._throttles.setdefault(source, EventThrottle()).admit(kind, t_s):  # as the services do
            return
        self._next_event_seq = max(self._next_event_seq, seq + 1)
        t_ns = self.stamp(t_s)
        self.recorder.write(self.topics["events"], codec.event(codec.header(t_s, seq, self.boot, t_ns, "events"), source, kind, detail),
                            t_ns, t_ns, seq)

    def close(self) -> None:
        self.recorder.close()


class RecordingError(ValueError):
    """A recording that cannot be reviewed (missing streams or metadata), with what is missing."""

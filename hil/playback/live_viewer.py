"""Live rerun viewer of a session: `python -m hil.playback.live_viewer --session S --connect E --sink out.rrd`.

Its own process (as `hil run --viewer` starts it, or `hil view` beside `hil run` / `hil replay`),
a Zenoh subscriber on the session's viz taps ``hil/<session>/@viz/**``, events and health. It decodes our streams and logs them to rerun with the
entity paths of `hil review`'s .rrd (hil.review.rrd): ``streams/<service>/<stream>/<field>``
scalars, ``world/platform`` (Transform3D), ``world/platform/crane`` (LineStrips3D),
``world/platform/crane/payload`` (Points3D), ``events`` (TextLog), all on the ``session_time``
timeline. The sink is an .rrd path, or a viewer's URL (``rerun+http://127.0.0.1:9876/proxy``).

It must never slow the control loop, so it only ever drops:

* it takes the services' viz taps, not the control streams: each tapped publisher copies every
  ``keys.VIZ_DECIMATION``-th sample to ``@viz/<service>/<stream>``, and only while a viewer
  listens (a Zenoh matching listener), so the router forwards a tenth of the traffic to it
  and nothing at all when no viewer runs;
* samples land in a bounded Zenoh ring channel (``zenoh.handlers.RingChannel``) filled by
  Zenoh's own threads without Python: when this process falls behind, the oldest samples are
  overwritten there; no Python callback runs on the receive path, so the link to the router
  never stalls (and on DROP publishers, the real-time ones, the router would drop anyway);
* each stream is further decimated to ``--rate-hz`` of session time (events and health never);
* what is kept is batched and sent every ``--flush-s`` with rerun's columnar API;
* the process runs at a lower CPU priority (``--nice``).

Messages lost anywhere upstream of the viewer (ring overwrites included) show as gaps in
``header.seq`` and are counted. On SIGTERM it drains the ring, flushes, prints one line
``done received=... kept=... dropped=...`` on stdout and exits 0.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np
from google.protobuf.descriptor import FieldDescriptor

from hil.transport import keys

READY_LINE = "ready"
DEFAULT_VIEWER_URL = "rerun+http://127.0.0.1:9876/proxy"
DEFAULT_RATE_HZ = 20.0  # per stream, in session time: what a person can follow (the taps' rate at 200 Hz)
DEFAULT_FLUSH_S = 0.5  # rerun's work in few, larger batches: fewer bursts beside the loop
IDLE_POLL_S = 0.02  # an empty ring is looked at again after this (each look is a wake-up on a loop core)
DEFAULT_QUEUE = 8192  # samples held by the ring channel (~1 s of a lockstep session at full speed)
_NUMERIC = {FieldDescriptor.CPPTYPE_DOUBLE, FieldDescriptor.CPPTYPE_FLOAT, FieldDescriptor.CPPTYPE_INT32,
            FieldDescriptor.CPPTYPE_INT64, FieldDescriptor.CPPTYPE_UINT32, FieldDescriptor.CPPTYPE_UINT64,
            FieldDescriptor.CPPTYPE_BOOL, FieldDescriptor.CPPTYPE_ENUM}
_SKIP_FIELDS = ("header", "measurement_seq")  # counters, not signals (as hil.review.rrd)


def _rr():
    os.environ.setdefault("RERUN_ANALYTICS", "0")  # analytics would reach the network
    import rerun as rr

    return rr


def stream_types() -> dict[str, type]:
    """Stream name (after hil/<session>/) -> message class, for what the viewer shows."""
    names = (*keys.VIZ_TAPPED, "events", *(f"{service}/health" for service in keys.SERVICES))
    return {name: keys.message_class(keys.by_name(name)) for name in names}


def numeric_fields(cls) -> list[tuple[str, bool]]:
    """(name, repeated) of the numeric top-level fields the viewer plots."""
    return [(f.name, f.is_repeated) for f in cls.DESCRIPTOR.fields
            if f.cpp_type in _NUMERIC and f.name not in _SKIP_FIELDS]


@dataclass
class _Buffer:
    t: list = field(default_factory=list)
    rows: dict = field(default_factory=lambda: defaultdict(list))


@dataclass
class ViewerStats:
    received: int = 0
    kept: int = 0
    decimated: int = 0
    dropped: int = 0  # gaps in header.seq: lost before the viewer had them (ring overwrites included)
    undecodable: int = 0
    log_errors: int = 0


class LiveLogger:
    """Decoded samples -> decimated, batched rerun logging (no Zenoh here: testable on its own)."""

    def __init__(self, rec, session: str, geometry_m: tuple[float, float, float], *,
                 rate_hz: float = DEFAULT_RATE_HZ, strict: bool = False) -> None:
        from hil.review import rrd

        self.rr = _rr()
        self.rrd = rrd
        self.rec = rec
        self.prefix = f"{keys.session_prefix(session)}/"
        self.tap_chunk, self.tap_every = f"{keys.VIZ_TAP_CHUNK}/", keys.VIZ_DECIMATION
        self.geometry_m = geometry_m  # L1, L2, Lc[, r0]
        self.min_dt_s = 1.0 / rate_hz if rate_hz > 0 else 0.0
        self.strict = strict
        self.types = stream_types()
        self.fields = {name: numeric_fields(cls) for name, cls in self.types.items()}
        self.stats = ViewerStats()
        self._last_kept: dict[str, float] = {}
        self._last_seq: dict[str, tuple[str, int]] = {}
        self._scalars: dict[str, _Buffer] = defaultdict(_Buffer)
        self._platform: list[tuple[float, tuple, tuple]] = []
        self._crane: list[tuple[float, tuple]] = []
        self._events: list[tuple[float, str, str]] = []
        self._named: set[str] = set()
        self._static_done = False

    # -- intake -------------------------------------------------------------------------------
    def ingest(self, key: str, payload: bytes) -> None:
        self.stats.received += 1
        if not key.startswith(self.prefix):
            return
        name = key[len(self.prefix):]
        stride = 1  # seq step between consecutive samples when nothing is lost
        if name.startswith(self.tap_chunk):
            name, stride = name[len(self.tap_chunk):], self.tap_every
        cls = self.types.get(name)
        if cls is None:
            return
        try:
            msg = cls.FromString(payload)
        except Exception:  # another version's schema or a torn sample: counted, never fatal
            self.stats.undecodable += 1
            return
        hdr = msg.header
        last = self._last_seq.get(name)
        if last is not None and last[0] == hdr.boot and hdr.seq > last[1] + stride:
            self.stats.dropped += hdr.seq - last[1] - stride
        self._last_seq[name] = (hdr.boot, hdr.seq)
        t = hdr.t
        always = name == "events" or name.endswith("/health")
        if not always and t < self._last_kept.get(name, -np.inf) + self.min_dt_s - 1e-9:
            self.stats.decimated += 1
            return
        self._last_kept[name] = t
        self.stats.kept += 1
        if name == "events":
            self._events.append((t, f"{msg.source}: {msg.kind}: {msg.detail}" if msg.detail
                                 else f"{msg.source}: {msg.kind}", msg.kind))
            return
        buf = self._scalars[name]
        buf.t.append(t)
        for fname, repeated in self.fields[name]:
            value = getattr(msg, fname)
            buf.rows[fname].append(tuple(value) if repeated else value)
        if name == "platform/state":
            self._platform.append((t, tuple(msg.position), tuple(msg.orientation_rpy)))
        elif name == "plant/state":
            self._crane.append((t, tuple(msg.q)))

    # -- output -------------------------------------------------------------------------------
    def flush(self) -> None:
        try:
            self._flush()
        except Exception:  # telemetry never stops anything: count, go on (strict: raise, for tests)
            self.stats.log_errors += 1
            if self.strict:
                raise
        finally:
            self._scalars.clear()
            self._platform.clear()
            self._crane.clear()
            self._events.clear()

    def _flush(self) -> None:
        rr, rec = self.rr, self.rec
        if not self._static_done:
            self._log_static()
        for name, buf in self._scalars.items():
            index = [rr.TimeColumn(self.rrd.TIMELINE, duration=np.asarray(buf.t, dtype=np.float64))]
            for fname, rows in buf.rows.items():
                entity = f"streams/{name}/{fname}"
                if rows and isinstance(rows[0], tuple):
                    k = len(rows[0])
                    if k == 0 or any(len(r) != k for r in rows):
                        continue
                    values = np.asarray(rows, dtype=np.float64)
                    if entity not in self._named:
                        names = self.rrd._ELEMENT_NAMES.get(fname, ())
                        names = names if len(names) == k else tuple(f"{fname}[{i}]" for i in range(k))
                        rec.log(entity, rr.SeriesLines(names=list(names)), static=True)
                        self._named.add(entity)
                    scalars = rr.Scalars.columns(scalars=values.reshape(-1)).partition(np.full(len(values), k))
                else:
                    scalars = rr.Scalars.columns(scalars=np.asarray(rows, dtype=np.float64))
                rec.send_columns(entity, indexes=index, columns=scalars)
        if self._platform:
            t = np.array([p[0] for p in self._platform])
            rec.send_columns("world/platform", indexes=[rr.TimeColumn(self.rrd.TIMELINE, duration=t)],
                             columns=rr.Transform3D.columns(
                                 translation=np.array([p[1] for p in self._platform]),
                                 quaternion=self.rrd.rpy_to_quaternion_xyzw(np.array([p[2] for p in self._platform]))))
        if self._crane:
            t = np.array([c[0] for c in self._crane])
            points = self.rrd.crane_points(np.array([c[1] for c in self._crane]), *self.geometry_m)
            index = [rr.TimeColumn(self.rrd.TIMELINE, duration=t)]
            rec.send_columns("world/platform/crane", indexes=index,
                             columns=rr.LineStrips3D.columns(strips=points).partition(np.ones(len(t), dtype=int)))
            rec.send_columns("world/platform/crane/payload", indexes=index,
                             columns=rr.Points3D.columns(positions=points[:, 3, :]))
        if self._events:
            warn = self.rrd._WARN_EVENT_KINDS
            rec.send_columns("events", indexes=[rr.TimeColumn(self.rrd.TIMELINE,
                                                              duration=np.array([e[0] for e in self._events]))],
                             columns=rr.TextLog.columns(text=[e[1] for e in self._events],
                                                        level=["WARN" if e[2] in warn else "INFO"
                                                               for e in self._events]))

    def _log_static(self) -> None:
        rr, rec = self.rr, self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world/platform/deck", rr.Boxes3D(centers=[[0.5, 0.0, -0.03]], half_sizes=[[0.9, 0.6, 0.03]],
                                                 colors=[[120, 130, 140]], fill_mode="solid"), static=True)
        rec.log("world/platform/crane", rr.LineStrips3D.from_fields(colors=[[242, 153, 26]], radii=[0.02]),
                static=True)
        rec.log("world/platform/crane/payload", rr.Points3D.from_fields(colors=[[51, 128, 230]], radii=[0.06]),
                static=True)
        self._static_done = True


def open_sink(sink: str | None, session: str):
    """A RecordingStream writing to an .rrd path, or streaming to a viewer URL (None: the default one)."""
    from hil.review.rrd import blueprint

    rr = _rr()
    rec = rr.RecordingStream("heave-hil", recording_id=str(uuid.uuid4()), send_properties=True)
    layout = blueprint(None)  # the layout of `hil review`'s .rrd (it does not depend on the session)
    target = sink or DEFAULT_VIEWER_URL
    if target.startswith(("rerun+http://", "rerun+https://", "rerun://")):
        rec.connect_grpc(target, default_blueprint=layout)
    else:
        os.makedirs(os.path.dirname(os.path.abspath(target)), exist_ok=True)
        rec.save(target, default_blueprint=layout)
    rec.send_recording_name(f"{session} (live)")
    return rec


def viewed_key_exprs(session: str) -> list[str]:
    """What the viewer subscribes to: the services' viz taps (a tenth of each control stream,
    sent only while someone listens), events and health; never the full-rate streams, which
    would make the router copy every control message once more."""
    prefix = keys.session_prefix(session)
    return [f"{keys.viz_tap_prefix(session)}/**", keys.events_key(session), f"{prefix}/*/health"]


def rig_geometry(scenario: str, overrides: list[str]) -> tuple:
    """L1, L2, Lc (m) and joint 1's offset r0 of the scenario's rig, for drawing the crane (the deck's pitch is
    not applied to the rope in this live drawing)."""
    from hil.plant.params import REFERENCE_RIG_FILE, load_rig
    from hil.scenario.schema import load_scenario

    loaded = load_scenario(scenario, overrides)
    rig = load_rig(loaded.scenario.rig_file or REFERENCE_RIG_FILE, loaded.rig_patch, patch_source=loaded.source)
    return rig.geometry.link1_length_m, rig.geometry.link2_length_m, rig.payload.com_distance_m, tuple(rig.geometry.base_offset_m)


def run_viewer(session: str, endpoints, sink: str | None, geometry_m: tuple[float, float, float], *,
               rate_hz: float = DEFAULT_RATE_HZ, flush_s: float = DEFAULT_FLUSH_S, queue: int = DEFAULT_QUEUE,
               stop: threading.Event, on_ready=None, strict: bool = False) -> ViewerStats:
    """Subscribe, log until ``stop`` is set, then drain, flush and return the counts."""
    import zenoh

    from hil.transport.node import Node

    rec = open_sink(sink, session)
    logger = LiveLogger(rec, session, geometry_m, rate_hz=rate_hz, strict=strict)
    with Node(session, "viewer", endpoints, time_mode="real-time") as node:
        subs = [node.session.declare_subscriber(key_expr, zenoh.handlers.RingChannel(queue))
                for key_expr in viewed_key_exprs(session)]
        if on_ready is not None:
            on_ready()
        next_flush = time.monotonic() + flush_s
        idle = threading.Event()  # a wait that a signal handler's stop.set() need not interrupt

        def drain() -> int:
            n = 0
            for sub in subs:
                while (sample := sub.try_recv()) is not None:
                    logger.ingest(str(sample.key_expr), sample.payload.to_bytes())
                    n += 1
                    if n >= 512:  # keep flushing on time under a flood
                        return n
            return n

        while not stop.is_set():
            n = drain()
            now = time.monotonic()
            if now >= next_flush:
                logger.flush()
                next_flush = now + flush_s
            if n == 0:
                idle.wait(IDLE_POLL_S)
        while drain():
            pass
        logger.flush()
        for sub in subs:
            sub.undeclare()
    rec.flush()
    rec.disconnect()
    return logger.stats


class ViewerChild:
    """A viewer as a child process (its argv given): start() waits for its ready line, stop() for its summary."""

    def __init__(self, argv: list[str], what: str, *, ready_timeout_s: float = 30.0, stop_timeout_s: float = 15.0):
        self.argv = argv
        self.what = what
        self.ready_timeout_s = ready_timeout_s
        self.stop_timeout_s = stop_timeout_s
        self.process: subprocess.Popen | None = None
        self.summary = ""
        self.ready_detail = ""  # what follows "ready " on the ready line (the Foxglove bridge's URL)
        self.subscribed = threading.Event()  # a client subscribed to something (the Foxglove bridge says so)
        self._lines: list[str] = []
        self._ready = threading.Event()
        self._ended = threading.Event()

    def start(self) -> ViewerChild:
        env = dict(os.environ, RERUN_ANALYTICS="0")
        self.process = subprocess.Popen(self.argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                        env=env, start_new_session=True)
        threading.Thread(target=self._pump, daemon=True).start()
        threading.Thread(target=self._pump_stderr, daemon=True).start()
        if not self._ready.wait(self.ready_timeout_s) or self.process.poll() is not None:
            code = self.process.poll()
            self.stop()
            raise RuntimeError(f"{self.what} not ready within {self.ready_timeout_s} s (exit {code}): "
                               + " | ".join(self._lines[-3:]))
        return self

    def _pump(self) -> None:
        for line in self.process.stdout:
            line = line.rstrip("\n")
            if line == READY_LINE or line.startswith(READY_LINE + " "):
                self.ready_detail = line[len(READY_LINE):].strip()
                self._ready.set()
            elif line.startswith("subscribed "):
                self.subscribed.set()
            elif line.startswith("done "):
                self.summary = line[len("done "):]
        self._ready.set()  # ended before ready: start() sees the exit
        self._ended.set()

    def _pump_stderr(self) -> None:
        for line in self.process.stderr:
            self._lines.append(line.rstrip("\n"))
            del self._lines[:-30]

    def stop(self) -> int | None:
        if self.process is None:
            return None
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(self.stop_timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._ended.wait(2.0)
        if not self.summary:
            self.summary = f"exited with {self.process.returncode}: " + " | ".join(self._lines[-3:])
        return self.process.returncode


class ViewerProcess(ViewerChild):
    """The rerun live viewer as a child process (what `hil run --viewer` starts)."""

    def __init__(self, session: str, connect: str, sink: str | None, scenario: str, overrides: list[str],
                 *, ready_timeout_s: float = 30.0, stop_timeout_s: float = 15.0, extra: list[str] | None = None):
        argv = [sys.executable, "-m", "hil.playback.live_viewer", "--session", session, "--connect", connect,
                "--scenario", scenario]
        for item in overrides:
            argv += ["--set", item]
        if sink:
            argv += ["--sink", sink]
        super().__init__(argv + (extra or []), "live viewer", ready_timeout_s=ready_timeout_s,
                         stop_timeout_s=stop_timeout_s)


def parser() -> argparse.ArgumentParser:
    from hil.transport.config import add_common_flags

    p = argparse.ArgumentParser(prog="hil view", description="Live rerun viewer of a heave-hil session on Zenoh.")
    p.add_argument("--sink", default=None,
                   help=f"an .rrd file to write, or a viewer URL (default {DEFAULT_VIEWER_URL}: start `rerun` first)")
    p.add_argument("--scenario", default="paper-c", help="scenario whose rig geometry draws the crane")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    p.add_argument("--rate-hz", type=float, default=DEFAULT_RATE_HZ,
                   help="per stream, in session time (0: keep everything that arrives)")
    p.add_argument("--flush-s", type=float, default=DEFAULT_FLUSH_S, help="batching period (wall s)")
    p.add_argument("--queue", type=int, default=DEFAULT_QUEUE, help="ring channel capacity (samples)")
    p.add_argument("--nice", type=int, default=10, help="CPU niceness added to this process (0: none)")
    p.add_argument("--strict", action="store_true", help="a rerun logging error ends the viewer (for tests)")
    add_common_flags(p)
    return p


def lower_own_priority(nice: int) -> None:
    """Niceness, then the idle class for every thread: a viewer gets a core only when the loop's
    processes leave it free (threads started later inherit it)."""
    if nice:
        os.nice(nice)
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        for tid in os.listdir("/proc/self/task"):
            os.sched_setscheduler(int(tid), os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        pass  # not on this OS: nice alone


def main(argv: list[str] | None = None) -> int:
    from hil.transport.config import endpoints_from_args

    args = parser().parse_args(argv)
    lower_own_priority(args.nice)
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    geometry = rig_geometry(args.scenario, args.set)
    stats = run_viewer(args.session, endpoints_from_args(args), args.sink, geometry, rate_hz=args.rate_hz,
                       flush_s=args.flush_s, queue=args.queue, stop=stop, strict=args.strict,
                       on_ready=lambda: print(READY_LINE, flush=True))
    print(f"done received={stats.received} kept={stats.kept} decimated={stats.decimated} dropped={stats.dropped} "
          f"undecodable={stats.undecodable} log_errors={stats.log_errors}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

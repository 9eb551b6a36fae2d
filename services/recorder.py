"""Recorder: `python -m services.recorder --out FILE.mcap ...`.

Subscribes ``hil/<session>/**`` and writes every payload verbatim (but for the viz stamps, below)
with McapRecorder: the same topics, schemas and ``hil.session`` metadata as `hil sim`'s McapSink, so
load_session() and `hil metrics` read its files alike. It only listens: it never paces the loop. The queryable
``hil/<session>/recorder/progress`` answers JSON {topic: [messages, last seq]} so a runner can
wait until the last tick's messages are in the file.

Times (docs/recording-sync.md): MCAP log_time = receive time on this recorder's clock;
publish_time = header.publish_time_ns minus the sender's clock offset, so every stamp in the file
is on this clock (the raw sender time stays in the header); sequence = header.seq. The viewers'
viz/platform and viz/crane (no header of ours) are the one exception to "verbatim": their Foxglove
timestamps are set to the log time, as the viz/crane_tf the recorder makes, so the 3-D scene plays in step
with the plots (in lockstep a sender's session clock runs faster or slower than the recorder's). Each second
the recorder ping-pongs every live service's clock queryable (`hil.transport.clock_sync`), keeps the
min-round-trip offset of a window per sender run (header.boot), publishes it on
``recorder/clock_sync`` and raises a ``clock_alarm`` event when its uncertainty passes
``--clock-alarm-ms``. A sender's first messages wait (at most PENDING_LIMIT_S) for its first
measurement, so none is written with a guessed offset.

Loss (same doc): the subscriber recovers what a link cut kept from it from the publishers'
caches (`hil.transport.recovery`); `SeqLedger` checks header.seq per stream, skips duplicates,
asks the publisher's cache itself for a hole Zenoh's recovery left open (ASK_CACHE_AFTER_S), and
states what stayed missing as ``recorder/loss`` records and ``recording_loss`` events.
The ``hil.sync`` metadata record, written at close, holds the clock table and the loss summary.
"""
from __future__ import annotations

import json
import os
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

from google.protobuf.message import DecodeError

from hil.messages import EventKind, viz_restamped
from hil.messages.heave_hil_pb2 import (
    ClockDiagnostic,
    Header,
    HeaderOnly,
    RecorderStatus,
    RecordingLoss,
    RejectedInput,
    SessionStart,
)
from hil.recording.clock_table import ClockTable, RoundResult
from hil.recording.seq_ledger import Arrival, Gap, SeqLedger
from hil.recording.session_file import METADATA_NAME, session_metadata
from hil.recording.writer import McapRecorder
from hil.review.urdf import URDF_ATTACHMENT, CraneTfPairing, CraneTransforms, crane_urdf
from hil.sim.session import resolved_config
from hil.transport import keys
from services._shell import Service, main_of

NAME = "recorder"
# Lockstep: the loop's processes get a core first; the recorder catches up in between (it only
# listens, and BLOCK keeps everything it has not read yet in the queues).
LOCKSTEP_NICENESS = 10
NO_HEADER = {"viz/platform", "viz/crane"}  # Foxglove schemas: no header of ours
CRANE_TF = "viz/crane_tf"  # derived here from plant/state + platform/state (hil.review.urdf), never taken from Zenoh
SYNC_METADATA = "hil.sync"
STATUS_PERIOD_S = 0.5
CLOCK_PERIOD_S = 1.0  # one measurement round per live service per second
CLOCK_PINGS = 4  # exchanges per round; the window keeps the best of the last ClockTable.window_exchanges
CLOCK_TIMEOUT_S = 0.5
PENDING_LIMIT_S = 3.0  # a sender that answers no clock query by then is written uncorrected
PENDING_MAX = 200_000  # messages held for unmeasured senders, in all (beyond: written uncorrected)
LOSS_GRACE_S = 5.0  # a seq hole not refilled this long after it opened is lost (recovery answers in ms)
ASK_CACHE_AFTER_S = 1.0  # a hole Zenoh's recovery left this long: ask the publisher's cache, each clock round
# Test hook: HIL_FAULT_RECORDER_SKIP="platform/state=100-104[,plant/measurement=300-300]": the recorder
# takes those samples as lost the first time they arrive, as if Zenoh dropped them and its recovery gave up.
SKIP_ENV = "HIL_FAULT_RECORDER_SKIP"


def header_of(payload: bytes) -> Header:
    """The header (field 1) of one of our messages. Parsed alone when it comes first, as our encoders
    put it: HeaderOnly would copy the rest of the payload into its unknown fields (~0.4 us)."""
    if len(payload) > 2 and payload[0] == 0x0A and payload[1] < 0x80 and 2 + payload[1] <= len(payload):
        return Header.FromString(payload[2:2 + payload[1]])
    # A fresh message each time: parsing into a reused one grows its arena by the unknown fields
    # (the rest of the payload) on every call, a leak of ~the payload.
    return HeaderOnly.FromString(payload).header


@dataclass(slots=True)
class Frame:
    key: str
    payload: bytes
    receive_ns: int
    publish_ns: int  # the sender's clock
    seq: int


class Recorder:
    def __init__(self, svc: Service, out: Path):
        self.svc = svc
        s = svc.session
        out.parent.mkdir(parents=True, exist_ok=True)
        # 50 ms flushes: a kill -9 loses at most ~50 ms (the contract is 100 ms)
        self.mcap = McapRecorder(out, validate_payloads=False, background_flush=True, flush_interval_s=0.05)
        self.types = keys.recorded_types(s)  # every stream the registry says is recorded
        self.sync_topic = keys.key(s, NAME, "clock_sync")
        self.loss_topic = keys.key(s, NAME, "loss")
        self.status_topic = keys.key(s, NAME, "status")
        self.out = out
        self.received = 0  # samples taken from Zenoh (cumulative)
        self.after_close = 0  # samples that came once the file was closed
        self._status_seq = 0
        self._status_last = (time.monotonic(), 0)  # (when, received) of the previous status
        self.channel_ids = {tp: self.mcap.add_channel(tp, cls) for tp, cls in self.types.items()}
        self.meta = session_metadata(resolved_config(svc.setup), svc.time_mode)
        self.meta["time_mode"] = svc.time_mode
        self.meta["recorder"] = "services.recorder"
        self.mcap.add_metadata(METADATA_NAME, self.meta)
        # the crane's geometry for viewers that load a URDF (the true rig's: what the recording shows moving)
        urdf = crane_urdf(svc.setup.plant.rig)
        self.mcap.add_attachment(URDF_ATTACHMENT, urdf.encode(), media_type="application/xml")
        # ... and its link frames at the viz rate, so Foxglove's URDF layer moves it in the recording too
        self.crane = CraneTransforms(urdf)
        self.crane_pairing = CraneTfPairing(svc.setup.control_dt_s, keys.VIZ_DECIMATION)
        self.crane_tf_topic = keys.topic(s, CRANE_TF)
        self.plant_state_topic, self.platform_state_topic = keys.topic(s, "plant/state"), keys.topic(s, "platform/state")
        self.headerless = {keys.topic(s, name) for name in NO_HEADER}
        self.stream_of = {}  # key -> the stream its header must name ("<service>/<stream>"), filled as keys come
        self.prefix_len = len(keys.session_prefix(s)) + 1
        self.rejected_topic = keys.key(s, NAME, "rejected")
        self._rejected_seq = 0
        self._refusals: deque[str] = deque()  # refusals to say once the lock is released (on_sample)
        self.events_topic = keys.events_key(s)
        self.lock = threading.Lock()
        self.progress: dict[str, list[int]] = {}
        self.start_topic = keys.topic(s, "runner/start")
        self.t0_ns: int | None = None  # real-time session start, once the runner sends it
        self.clocks = ClockTable(int(svc.args.clock_alarm_ms * 1e6))
        self.clocks.reference(NAME, svc.node.host, svc.boot)
        self.ledger = SeqLedger()
        self.sources: dict[tuple[str, str], tuple[str, int, int]] = {}  # (key, boot) -> zid, eid, sn - seq
        self.skip = skipped_samples(s, os.environ.get(SKIP_ENV))  # (key, seq) to take as lost once
        self.cache_asks = 0
        self.pending: dict[str, tuple[float, list[Frame]]] = {}  # boot -> (first held at, monotonic s; frames)
        self.pending_count = 0
        self.uncorrected: dict[str, int] = {}  # boot -> messages written with no measured offset
        self.lost: list[Gap] = []  # only through _note_lost, which keeps lost_samples with it
        self.lost_samples = 0  # sum of their counts (said in every loss event and status: never summed again)
        self.zenoh_misses = 0  # samples Zenoh's recovery reported lost for good
        self._loss_seq = 0
        self._sync_seq = 0

    def channel_for(self, key: str) -> bool:
        if key in self.types:
            return True
        cls = keys.recorded_type_of_key(self.svc.session, key)  # a per-service stream (health) of a new sender
        if cls is None:
            return False
        self.types[key] = cls
        self.channel_ids[key] = self.mcap.add_channel(key, cls)
        return True

    # -- samples (Zenoh's threads) ------------------------------------------------------------
    def on_sample(self, r) -> None:
        self._on_sample(r)
        while self._refusals:  # said outside the lock: the event may come straight back to on_sample
            self.svc.refuse("recorded streams", self._refusals.popleft())

    def _on_sample(self, r) -> None:
        key, payload = r.key, r.payload
        with self.lock:
            if self.mcap.closed:  # after the session's end (a late health or status): not part of it
                self.after_close += 1
                return
            self.received += 1
            if not self.channel_for(key):
                self.svc.count("drops")
                return
            if key == self.crane_tf_topic:  # written here from the plant's truth, never a copy from the network
                return
            if key in self.headerless:
                try:
                    msg = self.types[key].FromString(payload)  # a Foxglove schema: its bytes must parse
                except Exception as exc:  # protobuf's DecodeError
                    self._reject(key, payload, r.receive_time_ns, f"not a {self.types[key].DESCRIPTOR.full_name}: {exc}")
                    return
                # stamped with its log time, as viz/crane_tf: a lockstep sender's clock is not the file's
                now = r.receive_time_ns
                self._write(key, viz_restamped(msg, now), now, now, 0, 0)
                return
            try:
                header = header_of(payload)
            except Exception as exc:  # no header of ours parses: not this stream's
                self._reject(key, payload, r.receive_time_ns, f"no header parses: {exc}")
                return
            stream = self.stream_of.get(key)
            if stream is None:
                stream = self.stream_of[key] = key[self.prefix_len:]
            if header.stream != stream:  # another stream's message, or a sender without stream names
                named = f"names stream {header.stream!r}" if header.stream else "names no stream"
                self._reject(key, payload, r.receive_time_ns, f"its header {named}")
                return
            if key == self.start_topic:
                self.t0_ns = SessionStart.FromString(payload).t0_ns
            boot, seq = header.boot, header.seq  # each upb field read builds an object: read once
            if self.skip and (key, seq) in self.skip:
                self.skip.discard((key, seq))
                return
            arrival = self.ledger.arrive(key, boot, seq, header.t, time.monotonic())
            if arrival is Arrival.DUPLICATE:
                return  # a recovery replayed what the file already has
            if arrival is Arrival.AHEAD:  # a hole below: remember where its samples can be asked for
                source = r.cache_source
                if source is not None:
                    self.sources[(key, boot)] = (source.zid, source.eid, source.sn - seq)
            publish_ns = header.publish_time_ns or r.receive_time_ns
            offset = self.clocks.offset_ns(boot)
            if offset is None:
                if boot not in self.uncorrected and self.pending_count < PENDING_MAX:
                    held = self.pending.setdefault(boot, (time.monotonic(), []))[1]
                    held.append(Frame(key, payload, r.receive_time_ns, publish_ns, seq))
                    self.pending_count += 1
                    return
                self.uncorrected[boot] = self.uncorrected.get(boot, 0) + 1
                offset = 0
            self._write(key, payload, r.receive_time_ns, publish_ns, seq, offset)

    def _reject(self, key: str, payload: bytes, receive_ns: int, why: str) -> None:
        """Under self.lock: kept apart, verbatim (recorder/rejected), never in the stream's own channel, so
        the stream holds only its own messages and every reader decodes it; counted and said (rate-limited)."""
        msg = RejectedInput(key=key, why=why, payload=payload, receive_time_ns=receive_ns)
        msg.header.ParseFromString(self.svc.header(self.session_time_s(), self._rejected_seq, "recorder/rejected"))
        self._rejected_seq += 1
        self.mcap.write_trusted(self.channel_ids[self.rejected_topic], msg.SerializeToString(), receive_ns, receive_ns,
                                self._rejected_seq - 1)
        self._refusals.append(f"{key}: {why}")

    def on_miss(self, count: int) -> None:
        with self.lock:
            self.zenoh_misses += count

    def _write(self, key: str, payload: bytes, receive_ns: int, publish_ns: int, seq: int, offset_ns: int) -> None:
        """Under self.lock: one message, publish time moved onto this recorder's clock."""
        if not self.mcap.write_trusted(self.channel_ids[key], payload, receive_ns, max(0, publish_ns - offset_ns), seq):
            self.svc.count("drops")
            return
        entry = self.progress.get(key)
        if entry is None:
            self.progress[key] = [1, seq]
        else:
            entry[0] += 1
            if seq > entry[1]:
                entry[1] = seq
        if key == self.plant_state_topic or key == self.platform_state_topic:
            self._derive_crane_tf(key, payload, receive_ns, max(0, publish_ns - offset_ns))

    def _derive_crane_tf(self, key: str, payload: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        """Under self.lock: a plant/state or platform/state just written; the frames it completes (a few us)."""
        pairing = self.crane_pairing
        try:
            if key == self.plant_state_topic:
                completed = pairing.plant(header_of(payload).t, payload, log_time_ns, publish_time_ns)
            else:
                completed = pairing.platform(payload)
        except DecodeError:  # a body that does not decode is in the file as it came; it only draws no frame
            return
        self._write_crane_tf(completed)

    def _write_crane_tf(self, completed) -> None:
        """Under self.lock: viz/crane_tf of each completed plant/state, with that record's times and seq (log
        time stamps the frames: Foxglove looks the URDF's links up at playback time)."""
        for pending, deck_rad in completed:
            self.mcap.write_trusted(self.channel_ids[self.crane_tf_topic],
                                    self.crane.payload(pending.log_time_ns, pending.q, deck_rad),
                                    pending.log_time_ns, pending.publish_time_ns, pending.seq)

    def _release(self, boot: str, offset_ns: int) -> None:
        _, frames = self.pending.pop(boot, (0.0, []))
        self.pending_count -= len(frames)
        for f in frames:
            self._write(f.key, f.payload, f.receive_ns, f.publish_ns, f.seq, offset_ns)

    # -- clock and loss bookkeeping (the clock thread) ------------------------------------------
    def clock_round(self, service: str) -> RoundResult | None:
        exchanges, reply = self.svc.node.clock_exchanges(service, samples=CLOCK_PINGS, timeout_s=CLOCK_TIMEOUT_S)
        if reply is None or not exchanges:
            return None
        with self.lock:
            result = self.clocks.round(reply.service, reply.host, reply.header.boot, exchanges)
            if result is not None:
                self._release(reply.header.boot, result.sender.estimate.offset_ns)
        return result

    def expire(self, now_s: float) -> list[Gap]:
        """Write what waited too long for a clock; take the seq holes that recovery did not fill."""
        with self.lock:
            for boot in [b for b, (since, _) in self.pending.items() if now_s - since > PENDING_LIMIT_S]:
                self.uncorrected[boot] = self.uncorrected.get(boot, 0) + len(self.pending[boot][1])
                self._release(boot, 0)
            gaps = self.ledger.gaps(older_than_s=LOSS_GRACE_S, now_s=now_s)
            for gap in gaps:
                self.ledger.forget(gap)
            self._note_lost(gaps)
        if gaps:
            self.svc.count("seq_gaps", sum(g.count for g in gaps))
        return gaps

    def cache_asks_due(self, now_s: float) -> list[tuple[str, str, int, int, int]]:
        """(key, zid, eid, first sn, last sn) of every hole open ASK_CACHE_AFTER_S, whose publisher is known."""
        with self.lock:
            asks = []
            for gap in self.ledger.gaps(older_than_s=ASK_CACHE_AFTER_S, now_s=now_s):
                source = self.sources.get((gap.topic, gap.boot))
                if source is not None:
                    zid, eid, sn_minus_seq = source
                    asks.append((gap.topic, zid, eid, gap.first_seq + sn_minus_seq, gap.last_seq + sn_minus_seq))
            self.cache_asks += len(asks)
        return asks

    def diagnostic(self, result: RoundResult) -> bytes:
        sender, est = result.sender, result.sender.estimate
        msg = ClockDiagnostic(service=sender.service, host=sender.host, boot=sender.boot, offset_ns=est.offset_ns,
                              rtt_ns=est.rtt_ns, uncertainty_ns=est.uncertainty_ns,
                              round_offset_ns=result.round_best.offset_ns, round_rtt_ns=result.round_best.rtt_ns,
                              window_samples=est.samples, alarm=sender.alarm.active)
        msg.header.ParseFromString(self.svc.header(self.session_time_s(), self._sync_seq, "recorder/clock_sync"))
        self._sync_seq += 1
        return msg.SerializeToString()

    def loss_record(self, gap: Gap) -> bytes:
        msg = RecordingLoss(topic=gap.topic, boot=gap.boot, first_seq=gap.first_seq, last_seq=gap.last_seq,
                            count=gap.count, after_t=gap.after_t_s, before_t=gap.before_t_s)
        msg.header.ParseFromString(self.svc.header(self.session_time_s(), self._loss_seq, "recorder/loss"))
        self._loss_seq += 1
        return msg.SerializeToString()

    def _note_lost(self, gaps: list[Gap]) -> None:
        self.lost.extend(gaps)
        self.lost_samples += sum(g.count for g in gaps)

    def loss_text(self, gap: Gap) -> str:
        """The event of a gap already in self.lost, with the session's totals so far: the events are throttled
        (hil.messages.throttle), the recorder/loss records never are."""
        return (f"{gap.topic} (boot {gap.boot}): {gap.count} samples lost, seq {gap.first_seq}..{gap.last_seq}, "
                f"between t = {gap.after_t_s:.3f} s and t = {gap.before_t_s:.3f} s ({self.lost_samples} samples in "
                f"{len(self.lost)} gaps so far, each in recorder/loss)")

    def session_time_s(self) -> float:
        return 0.0 if self.t0_ns is None else (time.time_ns() - self.t0_ns) / 1e9

    def status(self) -> bytes:
        """The recorder/status message now: what the file holds and what it could not get."""
        now = time.monotonic()
        with self.lock:
            then, received_then = self._status_last
            rate_hz = (self.received - received_then) / (now - then) if now > then else 0.0
            self._status_last = (now, self.received)
            stats = self.mcap.stats
            try:
                file_bytes = self.out.stat().st_size
            except OSError:
                file_bytes = 0
            msg = RecorderStatus(
                header=self.svc.header_msg(self.session_time_s(), self._status_seq, "recorder/status"), path=str(self.out),
                messages_received=self.received, messages_written=stats.messages_written,
                payload_bytes_written=stats.payload_bytes_written, file_bytes=file_bytes,
                dropped=self.svc.health.drops, lost=self.lost_samples,
                held=self.pending_count, receive_rate_hz=rate_hz)
            self._status_seq += 1
        return msg.SerializeToString()

    def on_progress(self, query) -> None:
        with self.lock:
            body = json.dumps({"topics": self.progress, "written": self.mcap.stats.messages_written})
        query.reply(query.key_expr, body.encode())

    # -- end of session -------------------------------------------------------------------------
    def close(self):
        """Write what is still held, state every hole left as lost, the hil.sync metadata; close."""
        with self.lock:
            for boot in list(self.pending):
                self.uncorrected[boot] = self.uncorrected.get(boot, 0) + len(self.pending[boot][1])
                self._release(boot, 0)
            self._write_crane_tf(self.crane_pairing.drain())
            final_gaps = self.ledger.gaps()
            now_ns = time.time_ns()
            self._note_lost(final_gaps)
            for gap in final_gaps:  # the session is over: straight into the file, not over Zenoh
                self.mcap.write(self.loss_topic, self.loss_record(gap), now_ns, now_ns, self._loss_seq - 1)
                self.mcap.write(self.events_topic, self.svc.event_payload(EventKind.RECORDING_LOSS, self.loss_text(gap),
                                                                          self.session_time_s()), now_ns, now_ns, 0)
            clocks = self.clocks.summary()
            loss = {"lost_samples": self.lost_samples, "duplicates_skipped": self.ledger.duplicates,
                    "zenoh_reported_misses": self.zenoh_misses, "cache_asks": self.cache_asks,
                    "gaps": [{"topic": g.topic, "boot": g.boot, "first_seq": g.first_seq, "last_seq": g.last_seq,
                              "count": g.count, "after_t": g.after_t_s, "before_t": g.before_t_s} for g in self.lost]}
            self.mcap.add_metadata(SYNC_METADATA, {
                "clock": json.dumps(clocks, sort_keys=True),
                "reference": json.dumps({"service": NAME, "host": self.svc.node.host, "boot": self.svc.boot}),
                "uncorrected_messages": json.dumps(self.uncorrected, sort_keys=True),
                "loss": json.dumps(loss, sort_keys=True),
            })
            # The session record again, with the measured offsets: readers take the last record of a name.
            final = dict(self.meta)
            final["clock_offsets_ns"] = json.dumps({name: c["offset_ns"] for name, c in clocks.items()}, sort_keys=True)
            hosts = json.loads(self.meta["hosts"])
            for c in clocks.values():
                hosts.setdefault(c["host"], {}).setdefault("services", []).append(c["service"])
            final["hosts"] = json.dumps(hosts, sort_keys=True)
            self.mcap.add_metadata(METADATA_NAME, final)
            return self.mcap.close()


def skipped_samples(session: str, spec: str | None) -> set[tuple[str, int]]:
    """The (key, header.seq) pairs SKIP_ENV's value names."""
    out: set[tuple[str, int]] = set()
    for item in filter(None, (spec or "").split(",")):
        stream, _, seqs = (part.strip() for part in item.partition("="))
        first, _, last = seqs.partition("-")
        try:
            seq_range = range(int(first), int(last or first) + 1)
        except ValueError:
            seq_range = range(0)
        try:
            recorded = keys.by_name(stream).recorded
        except keys.KeyExprError:
            recorded = False
        if not recorded or not seq_range:
            raise SystemExit(f"{SKIP_ENV}: {item!r}: expected stream=first-last (a recorded stream, header.seq "
                             f"first <= last)")
        out.update((keys.topic(session, stream), seq) for seq in seq_range)
    return out


def clock_loop(svc: Service, rec: Recorder, live: set[str], wake: threading.Event) -> None:
    """Measure every live service each CLOCK_PERIOD_S (at once when one joins); expire holds and holes."""
    sync_pub = svc.node.publisher(rec.sync_topic)
    loss_pub = svc.node.publisher(rec.loss_topic)
    while not svc.stop.is_set():
        wake.clear()  # before the round: a service that joins during it wakes the next one at once
        for service in sorted(live):
            if svc.stop.is_set():
                break
            try:
                result = rec.clock_round(service)
            except Exception as exc:  # a failed measurement must not end the recording
                svc.count("rejected_inputs")
                print(f"recorder: clock round with {service} failed: {exc}", flush=True)
                continue
            if result is None:
                continue
            sync_pub.put(rec.diagnostic(result))
            if result.alarm_change is not None:
                sender, est = result.sender, result.sender.estimate
                state = "above" if result.alarm_change else "back below"
                svc.event(EventKind.CLOCK_ALARM,
                          f"{sender.service}@{sender.host}: clock offset {est.offset_ns / 1e6:+.3f} ms, uncertainty "
                          f"{est.uncertainty_ns / 1e6:.3f} ms {state} the {svc.args.clock_alarm_ms:g} ms threshold",
                          rec.session_time_s())
        now_s = time.monotonic()
        for gap in rec.expire(now_s):
            loss_pub.put(rec.loss_record(gap))
            svc.event(EventKind.RECORDING_LOSS, rec.loss_text(gap), rec.session_time_s())
        for ask in rec.cache_asks_due(now_s):  # after expire: a hole declared lost is not asked for again
            svc.node.ask_cache(*ask, rec.on_sample)
        wake.wait(CLOCK_PERIOD_S)


def status_loop(svc: Service, rec: Recorder) -> None:
    """recorder/status every STATUS_PERIOD_S (the key table's 2 Hz), until the service stops."""
    pub = svc.node.publisher(rec.status_topic)
    said_failure = False
    while not svc.stop.wait(STATUS_PERIOD_S):
        pub.put(rec.status())
        failure = rec.mcap.stats.failure
        if failure and not said_failure:  # the runner ends the session by recording.on_failure
            said_failure = True
            svc.count("drops")
            svc.event("recording_failed", f"{rec.out}: {failure}; the file holds what was written before and reads "
                                          "back up to it; nothing more is written", rec.session_time_s())


def run(svc: Service) -> None:
    if not svc.args.out:
        raise SystemExit("services.recorder: --out FILE.mcap is required")
    out = Path(svc.args.out)
    if svc.time_mode == "lockstep":
        os.nice(LOCKSTEP_NICENESS)
    rec = Recorder(svc, out)
    node = svc.node
    # Lockstep: direct, written from Zenoh's receiving thread (no hand-off, the least CPU a tick). Real
    # time: handed to a thread of zenoh-python's, so receiving and writing overlap on two cores (soak:
    # median 110 500 against 90 000 msg/s direct, 6 alternated runs) and the link is read while we write.
    node.subscribe(keys.session_prefix(svc.session) + "/**", rec.on_sample, recover=True, on_miss=rec.on_miss,
                   direct=svc.time_mode == "lockstep")
    node.queryable(node.key("progress"), rec.on_progress)
    live: set[str] = set()
    wake = threading.Event()

    def joined(token_key: str) -> None:
        service = keys.service_of_liveliness_key(token_key)
        if service != NAME:
            live.add(service)
            wake.set()

    node.liveliness_watch(None, joined, lambda k: live.discard(keys.service_of_liveliness_key(k)), history=True)
    if svc.time_mode == "real-time":  # a service that dies (kill -9) is in the recording as an event
        node.liveliness_watch(None, lambda _k: None,
                              lambda k: svc.event("liveliness_lost", f"{keys.service_of_liveliness_key(k)} liveliness "
                                                                     f"token gone at t = {rec.session_time_s():.3f} s",
                                                  rec.session_time_s()),
                              history=False)
    clock_thread = threading.Thread(target=clock_loop, args=(svc, rec, live, wake), name="clock", daemon=True)
    clock_thread.start()
    status_thread = threading.Thread(target=status_loop, args=(svc, rec), name="status", daemon=True)
    status_thread.start()
    svc.declare_ready()
    t0 = time.perf_counter()
    try:
        svc.stop.wait()
    finally:
        wake.set()
        # At most the one exchange in progress (the loop checks stop between services), so that with the
        # file's close and the bounded Zenoh close (1.5 s) the stop stays well inside the runner's stop
        # timeout (a recorder stop once took over 6 s in CI, all-peer layout, pings to departed peers).
        clock_thread.join(CLOCK_PINGS * CLOCK_TIMEOUT_S)
        stats = rec.close()
        svc.record_loop(t0, time.perf_counter() - t0)
        late = f" ({rec.after_close} arrived after the close, not written)" if rec.after_close else ""
        print(f"recorder: {stats.messages_written} messages to {out}{late}", flush=True)
        if stats.failure:
            print(f"recorder: FAILED: {out}: {stats.failure} (the file reads back up to the failure)", file=sys.stderr,
                  flush=True)


if __name__ == "__main__":
    main_of(NAME, "session recorder (MCAP)", run)

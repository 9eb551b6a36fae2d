"""`Node`: one service's Zenoh session, and nothing else.

On open a node declares what every service must have (docs/architecture.md, "Services and streams"):

* a liveliness token ``hil/<session>/@live/<service>``, gone when the process dies
  (kill -9: at once, as TCP closes; a hung process: after the link lease);
* a clock-offset queryable ``hil/<session>/<service>/clock`` answering with a
  `heave_hil.ClockReply` (its receive and transmit times on the node's ``clock_ns()``, its boot
  and host); `Node.clock_exchanges` / `Node.measure_clock_offset` are the other side.

Publishers of recorded keys are Zenoh advanced publishers with a cache (`hil.transport.recovery`),
so a recorder that lost samples in a link cut gets them back from the sender.

Everything else is the caller's: publishers get the QoS of the node's time mode
(`hil.transport.qos`), subscribers get a `Received` value. Callbacks run on Zenoh's threads
(a Python thread per callback fed by Zenoh, or Zenoh's own receiving thread with `direct=True`);
an exception escaping one is logged and counted in `Node.callback_errors`, never raised
into Zenoh (a subscriber on the control path should catch and act on its own errors).
"""
from __future__ import annotations

import ctypes
import logging
import os
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh

from hil.messages.heave_hil_pb2 import ClockReply
from hil.transport import keys, recovery
from hil.transport.clock_sync import Exchange, best_of
from hil.transport.config import ZenohEndpoints, make_zenoh_config
from hil.transport.qos import TIME_MODES, TimeMode, publisher_qos

log = logging.getLogger(__name__)
CALLBACK_ERRORS_SAID = 10  # a failing callback is said this often, then only counted (callback_errors)


class NodeError(RuntimeError):
    """The node is used before `open()` or after `close()`."""


class ClockSyncError(TimeoutError):
    """A service did not answer its clock queryable."""


class Received:
    """One sample as a subscriber callback sees it."""

    __slots__ = ("_key", "payload", "receive_time_ns", "_sample")

    def __init__(self, key: str | None, payload: bytes, receive_time_ns: int, sample: zenoh.Sample | None = None):
        self._key = key  # None: read from the sample when asked (the control path rarely needs it)
        self.payload = payload
        self.receive_time_ns = receive_time_ns  # this node's clock_ns() when the callback started (Unix ns)
        self._sample = sample

    @property
    def key(self) -> str:
        if self._key is None:
            self._key = str(self._sample.key_expr) if self._sample is not None else ""
        return self._key

    @property
    def cache_source(self) -> recovery.CacheSource | None:
        """The advanced publisher that sent it and its number there (read on demand, like the stamp)."""
        return None if self._sample is None else recovery.cache_source(self._sample)

    @property
    def zenoh_time_ns(self) -> int | None:
        """Zenoh's HLC stamp (Unix ns): the sender's clock peer to peer, the router's through one.

        Read on demand: the control path never needs it, and converting it costs a few us a sample."""
        return None if self._sample is None else zenoh_time_ns(self._sample)

    def __repr__(self) -> str:
        return f"Received(key={self.key!r}, {len(self.payload)} B, receive_time_ns={self.receive_time_ns})"


@dataclass(frozen=True)
class ClockOffset:
    """Remote clock minus local clock, from the fastest of several ping-pongs (NTP style)."""

    service: str
    offset_ns: int  # add to a local time to get the remote service's time
    rtt_ns: int  # round trip of the ping-pong the offset comes from; |error| <= rtt_ns / 2
    samples: int  # answered ping-pongs


def zenoh_time_ns(sample: zenoh.Sample) -> int | None:
    stamp = sample.timestamp
    return None if stamp is None else stamp.get_time_as_ntp64().as_nanos()


_zenoh_thread = threading.local()  # per Python thread state: set once the state is kept (below)


def keep_thread_state() -> None:
    """Keep the Python thread state of the Zenoh thread running a direct callback for its next ones.

    pyo3 enters Python from a Zenoh thread with PyGILState_Ensure and leaves with Release, which
    deletes the thread state it made (and its frame stack, an mmap) on every callback: ~20 us a
    sample here. One more Ensure, never released, keeps it. Only for processes that end with
    os._exit (the services): a thread state kept past interpreter finalization is not safe.
    """
    ctypes.pythonapi.PyGILState_Ensure()
    _zenoh_thread.pinned = True


def keep_thread_state_once() -> None:
    """keep_thread_state, the first time this thread calls it (a direct callback of the benchmarks: Node's own
    inlines the same test to stay one Python frame a sample)."""
    if not getattr(_zenoh_thread, "pinned", False):
        keep_thread_state()


class TappedPublisher:
    """A publisher whose every `every`-th put is copied to a viz tap while someone listens there.

    The copy is decided by a flag a Zenoh matching listener keeps, so with no viewer the
    control path pays one attribute test per put.
    """

    __slots__ = ("_publisher", "_tap", "_every", "_count", "_viewed", "_viewed_event", "_listener")

    def __init__(self, publisher: zenoh.Publisher, tap: zenoh.Publisher, every: int) -> None:
        self._publisher, self._tap, self._every = publisher, tap, every
        self._count = every - 1  # the first put after a viewer joins is copied
        self._viewed_event = threading.Event()
        self._viewed = False
        self._listener = tap.declare_matching_listener(self._on_matching)
        self._on_matching(tap.matching_status)

    def _on_matching(self, status) -> None:
        self._viewed = status.matching
        (self._viewed_event.set if status.matching else self._viewed_event.clear)()

    def wait_viewed(self, timeout_s: float) -> bool:
        """True once a viewer subscribes to the tap (within timeout_s)."""
        return self._viewed_event.wait(timeout_s)

    def put(self, payload, **options) -> None:
        self._publisher.put(payload, **options)
        if self._viewed:
            self._count += 1
            if self._count >= self._every:
                self._count = 0
                self._tap.put(payload)

    @property
    def key_expr(self):
        return self._publisher.key_expr

    def undeclare(self) -> None:
        self._listener.undeclare()
        self._tap.undeclare()
        self._publisher.undeclare()


class Node:
    """A service's attachment to one heave-hil session.

    ``with Node("s1", "controller", ZenohEndpoints(connect=("tcp/127.0.0.1:7447",))) as node:``
    """

    def __init__(
        self,
        session: str,
        service: str,
        endpoints: ZenohEndpoints,
        *,
        time_mode: TimeMode = "real-time",
        low_latency: bool = False,
        lease_ms: int | None = None,
        clock_ns: Callable[[], int] = time.time_ns,
        boot: str | None = None,
    ) -> None:
        if time_mode not in TIME_MODES:
            raise ValueError(f"time mode {time_mode!r}: expected one of {', '.join(TIME_MODES)}")
        self.session_name = keys.check_chunk("session", session)
        self.service = keys.check_chunk("service", service)
        self.endpoints = endpoints
        self.time_mode: TimeMode = time_mode
        self.clock_ns = clock_ns
        self.boot = service if boot is None else boot  # the header.boot of what this node sends
        self.host = socket.gethostname()
        self.callback_errors = 0
        self._config_options = {"low_latency": low_latency, "lease_ms": lease_ms}
        self._session: zenoh.Session | None = None
        self._declared: list[Any] = []  # token, queryables, subscribers: kept alive until close

    # -- life cycle -------------------------------------------------------------------------
    def open(self) -> Node:
        config = make_zenoh_config(self.endpoints, **self._config_options)
        self._session = zenoh.open(config)
        try:
            self._declared.append(
                self._session.liveliness().declare_token(keys.liveliness_key(self.session_name, self.service))
            )
            self._declared.append(
                self._session.declare_queryable(
                    keys.clock_key(self.session_name, self.service), self._guard(self._answer_clock)
                )
            )
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        if self._session is not None:
            self._declared.clear()
            self._session.close()
            self._session = None

    def __enter__(self) -> Node:
        return self.open()

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @property
    def session(self) -> zenoh.Session:
        """The underlying session, for what this wrapper does not cover."""
        if self._session is None:
            raise NodeError(f"node {self.service} of session {self.session_name} is not open")
        return self._session

    # -- keys -------------------------------------------------------------------------------
    def key(self, stream: str, service: str | None = None) -> str:
        """``hil/<session>/<service>/<stream>``, this node's service unless told otherwise."""
        return keys.key(self.session_name, service or self.service, stream)

    # -- pub/sub/query ----------------------------------------------------------------------
    def publisher(self, key_expr: str, control: bool | None = None, *, encoding: str | None = None,
                  viz_every: int | None = None) -> zenoh.Publisher | TappedPublisher:
        """A publisher with the QoS of this node's time mode (`hil.transport.qos`).

        control and viz_every default to the stream's row in the registry (`keys.STREAMS`; a key
        not in it: off the control path, no tap). control: the control path's QoS.
        viz_every > 0: every that many puts the sample also goes to the stream's viz tap
        (`keys.viz_tap_key`), and only while a live viewer subscribes to it, so that a viewer
        makes the router forward a small fraction of the stream instead of all of it.
        Keep the returned object: Zenoh undeclares a publisher when it is dropped.
        """
        spec = keys.spec_of_key(key_expr)
        control = (spec.control if spec is not None else False) if control is None else control
        viz_every = (spec.viz_every if spec is not None else 0) if viz_every is None else viz_every
        qos = publisher_qos(self.time_mode, control)
        if recovery.recorded(key_expr):
            publisher = recovery.declare_publisher(self.session, key_expr, encoding=encoding, **qos)
        else:
            publisher = self.session.declare_publisher(key_expr, encoding=encoding, **qos)
        if viz_every <= 0:
            return publisher
        tap = self.session.declare_publisher(keys.viz_tap_key(key_expr), encoding=encoding,
                                             **publisher_qos(self.time_mode, False))
        return TappedPublisher(publisher, tap, viz_every)

    def subscribe(self, key_expr: str, callback: Callable[[Received], None], *,
                  recover: bool = False, on_miss: Callable[[int], None] | None = None, direct: bool = False):
        """Call `callback(Received)` for each sample on `key_expr` (wildcards allowed).

        recover: an advanced subscriber that gets samples lost in a link cut back from the
        publishers' caches (`hil.transport.recovery`), late and in order per publisher; for
        recorders, never for the control path. on_miss(n): n samples are lost for good.
        direct: run `callback` in the Zenoh thread that receives the sample (its Python thread state
        kept, see `keep_thread_state`). Without it zenoh-python hands every sample to a Python thread
        of its own: a wake-up and a GIL hand-off per sample. The callback then holds up that link's
        reception while it runs, so it must be short and never wait on another sample (a put or a
        short lock is fine; a `get` or a blocking wait is not), and it may run in more than one
        Zenoh thread (several links, recovered samples): shared state needs its lock. Only in
        processes that end with os._exit (the services).
        """
        clock_ns = self.clock_ns

        def on_sample(sample: zenoh.Sample) -> None:
            received_ns = clock_ns()
            callback(Received(str(sample.key_expr), sample.payload.to_bytes(), received_ns, sample))

        handler = self._guard(on_sample)
        if direct:
            thread = _zenoh_thread

            # One Python frame per sample on the control path (the guard inlined, the key read on demand).
            def on_sample_direct(sample: zenoh.Sample) -> None:
                received_ns = clock_ns()
                if not getattr(thread, "pinned", False):
                    keep_thread_state()
                try:
                    callback(Received(None, sample.payload.to_bytes(), received_ns, sample))
                except Exception:
                    self.callback_errors += 1
                    log.exception("%s/%s: callback %r failed", self.session_name, self.service, callback)

            handler = zenoh.handlers.Callback(on_sample_direct, indirect=False)
        if recover:
            subscriber = recovery.declare_subscriber(self.session, key_expr, handler)
            if on_miss is not None:
                self._declared.append(subscriber.sample_miss_listener(self._guard(lambda miss: on_miss(miss.nb))))
        else:
            subscriber = self.session.declare_subscriber(key_expr, handler)
        self._declared.append(subscriber)
        return subscriber

    def ask_cache(self, key_expr: str, zid: str, eid: int, first_sn: int, last_sn: int,
                  callback: Callable[[Received], None], timeout_s: float = 2.0) -> None:
        """Ask one advanced publisher's cache (`hil.transport.recovery`) for its samples
        first_sn..last_sn; `callback(Received)` runs for each one it still holds, in a Zenoh thread.
        Returns at once."""
        clock_ns = self.clock_ns

        def on_reply(reply: zenoh.Reply) -> None:
            sample = reply.ok
            if sample is not None:
                callback(Received(str(sample.key_expr), sample.payload.to_bytes(), clock_ns(), sample))

        self.session.get(recovery.cache_selector(key_expr, zid, eid, first_sn, last_sn), self._guard(on_reply),
                         accept_replies=zenoh.ReplyKeyExpr.ANY, consolidation=zenoh.ConsolidationMode.NONE,
                         timeout=timeout_s)

    def queryable(self, key_expr: str, callback: Callable[[zenoh.Query], None]) -> zenoh.Queryable:
        """Answer queries on `key_expr`; `callback` replies with ``query.reply(key, payload)``."""
        queryable = self.session.declare_queryable(key_expr, self._guard(callback))
        self._declared.append(queryable)
        return queryable

    def liveliness_watch(
        self,
        prefix: str | None,
        on_join: Callable[[str], None],
        on_leave: Callable[[str], None],
        *,
        history: bool = True,
    ) -> zenoh.Subscriber:
        """Call `on_join(key)` / `on_leave(key)` as liveliness tokens under `prefix` appear and go.

        prefix: None watches every service of this session (``hil/<session>/@live``).
        history: also report tokens that exist already, as joins.
        `keys.service_of_liveliness_key(key)` gives the service name.
        """
        watched = (prefix or keys.liveliness_prefix(self.session_name)).rstrip("/") + "/**"

        def on_sample(sample: zenoh.Sample) -> None:
            token_key = str(sample.key_expr)
            if sample.kind == zenoh.SampleKind.PUT:
                on_join(token_key)
            else:
                on_leave(token_key)

        subscriber = self.session.liveliness().declare_subscriber(
            watched, self._guard(on_sample), history=history
        )
        self._declared.append(subscriber)
        return subscriber

    # -- clock ------------------------------------------------------------------------------
    def _answer_clock(self, query: zenoh.Query) -> None:
        received_ns = self.clock_ns()
        reply = ClockReply(service=self.service, host=self.host, receive_time_ns=received_ns)
        reply.header.boot = self.boot
        reply.transmit_time_ns = reply.header.publish_time_ns = self.clock_ns()
        query.reply(query.key_expr, reply.SerializeToString())

    def clock_exchanges(self, service: str, *, samples: int = 8,
                        timeout_s: float = 1.0) -> tuple[list[Exchange], ClockReply | None]:
        """Ping `service`'s clock queryable `samples` times: the answered exchanges and the last reply."""
        key_expr = keys.clock_key(self.session_name, service)
        exchanges: list[Exchange] = []
        last: ClockReply | None = None
        for _ in range(samples):
            sent_ns = self.clock_ns()
            for reply in self.session.get(key_expr, timeout=timeout_s):
                received_ns = self.clock_ns()
                if reply.ok is None:
                    continue
                last = ClockReply.FromString(reply.ok.payload.to_bytes())
                exchanges.append(Exchange(sent_ns, last.receive_time_ns, last.transmit_time_ns, received_ns))
                break
        return exchanges, last

    def measure_clock_offset(self, service: str, *, samples: int = 8, timeout_s: float = 1.0) -> ClockOffset:
        """Ping `service`'s clock queryable `samples` times; keep the fastest round trip."""
        exchanges, _ = self.clock_exchanges(service, samples=samples, timeout_s=timeout_s)
        best = best_of(exchanges)
        if best is None:
            raise ClockSyncError(f"no answer on {keys.clock_key(self.session_name, service)} "
                                 f"within {timeout_s} s ({samples} tries)")
        return ClockOffset(service=service, offset_ns=best.offset_ns, rtt_ns=best.rtt_ns, samples=best.samples)

    # -- error policy -----------------------------------------------------------------------
    def _guard(self, callback: Callable[[Any], None]) -> Callable[[Any], None]:
        def guarded(item: Any) -> None:
            try:
                callback(item)
            except Exception as exc:  # one line (HIL_TRACEBACK=1: where), counted; never the receiving thread's end
                self.callback_errors += 1
                if os.environ.get("HIL_TRACEBACK"):
                    log.exception("%s/%s: callback %r failed", self.session_name, self.service, callback)
                elif self.callback_errors <= CALLBACK_ERRORS_SAID:
                    log.error("%s/%s: callback %s failed: %s: %s", self.session_name, self.service,
                              getattr(callback, "__qualname__", callback), type(exc).__name__, exc)

        return guarded

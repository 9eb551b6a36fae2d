"""Loss recovery for recorded streams: the one place the Zenoh advanced pub/sub settings live.

Every publisher of a recorded key (``hil/<session>/...``, not a verbatim ``@`` chunk) is a
Zenoh AdvancedPublisher: it numbers its samples and keeps the last `RECOVERY_WINDOW_S` of them
in a cache, and sends a sporadic heartbeat (its last number, only when it changed) so that a
subscriber also notices samples lost at the end of a burst. The recorder subscribes with an
AdvancedSubscriber that, on a gap in the numbers, queries that publisher's cache for what it
missed, and that asks every publisher (found by its detection token) for its cache on matching:
what a service put before the recorder's subscription reached it is recorded too. A cut that, with the lease and the reconnect, stays inside the window (about 5 s of cut
for 10 s) loses nothing from the recording (docs/recording-sync.md);
control-path subscribers stay plain (a recovered, stale command must never reach a valve).

Zenoh's own recovery can give up on a hole it could have filled: when a query it sent for an
earlier hole (or on a heartbeat) ends, it declares every later hole still pending lost (zenoh-ext
1.10, `flush_sequenced_source`), so a second drop during a recovery is never asked for. The
recorder therefore asks a publisher's cache itself for what its own seq ledger still misses
(`cache_selector`, `CacheSource`); the cache holds every sample put, whatever Zenoh dropped.
"""
from __future__ import annotations

import math
import os
from typing import Any, NamedTuple

import zenoh
import zenoh.ext as zext

from hil.transport import keys

RECOVERY_WINDOW_S = 10.0  # cache depth per stream: a cut plus the lease (1 s) and the reconnect back-off (<= 4 s)
HEARTBEAT_PERIOD_S = 0.5  # sporadic: sent only when something was published since the last one
ON_DEMAND_CACHE_SAMPLES = 128  # events, ticks, viz (20 Hz: 6 s): streams without a rate in the key table
MIN_CACHE_SAMPLES = 16
# "off": plain publishers everywhere (to measure what recovery costs, or where its memory matters)
SWITCH_ENV = "HIL_RECOVERY"


def cache_samples(rate_hz: float | None, window_s: float = RECOVERY_WINDOW_S) -> int:
    """How many samples a publisher keeps to cover `window_s` at `rate_hz`."""
    if rate_hz is None:
        return ON_DEMAND_CACHE_SAMPLES
    return max(MIN_CACHE_SAMPLES, math.ceil(rate_hz * window_s))


def recorded(key_expr: str) -> bool:
    """True for keys the recorder takes (``hil/<session>/**`` minus verbatim ``@`` chunks), unless
    SWITCH_ENV is "off"."""
    if os.environ.get(SWITCH_ENV, "on") == "off":
        return False
    parts = key_expr.split("/")
    return len(parts) >= 3 and parts[0] == keys.ROOT and not any(p.startswith("@") for p in parts[1:])


def rate_of(key_expr: str) -> float | None:
    """The nominal rate of a concrete key from the stream registry (None: on demand or not in it)."""
    spec = keys.spec_of_key(key_expr)
    return spec.rate_hz if spec is not None else None


def publisher_options(key_expr: str) -> dict[str, Any]:
    """Extra keyword arguments of `zenoh.ext.declare_advanced_publisher` for `key_expr`."""
    return {
        "cache": zext.CacheConfig(cache_samples(rate_of(key_expr))),
        "sample_miss_detection": zext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=HEARTBEAT_PERIOD_S),
        "publisher_detection": True,  # a recorder that subscribes later still gets what was put before (history)
    }


def declare_publisher(session: zenoh.Session, key_expr: str, **qos: Any) -> zext.AdvancedPublisher:
    return zext.declare_advanced_publisher(session, key_expr, **qos, **publisher_options(key_expr))


def declare_subscriber(session: zenoh.Session, key_expr: str, callback) -> zext.AdvancedSubscriber:
    """A subscriber that asks the publishers' caches for what a gap or a heartbeat says it missed, and for
    what each publisher put before the two were matched (history, also of publishers that appear later):
    a service's first events, put while the recorder's subscription was still on its way, are recorded."""
    return zext.declare_advanced_subscriber(
        session, key_expr, callback, recovery=zext.RecoveryConfig(periodic_queries=None, heartbeat=True),
        history=zext.HistoryConfig(detect_late_publishers=True),
    )


class CacheSource(NamedTuple):
    """Which advanced publisher sent a sample, and its number there: enough to ask its cache."""

    zid: str  # the publishing session's Zenoh id
    eid: int  # the publisher's entity id in that session
    sn: int   # the publisher's sequence number of this sample (one per put)


def cache_source(sample: zenoh.Sample) -> CacheSource | None:
    """The advanced publisher of a received sample (None: a plain publisher's)."""
    info = sample.source_info
    if info is None or info.source_id is None or info.source_sn is None:
        return None
    return CacheSource(str(info.source_id.zid), int(info.source_id.eid), int(info.source_sn))


def cache_selector(key_expr: str, zid: str, eid: int, first_sn: int, last_sn: int) -> str:
    """The selector that asks one publisher's cache for its samples first_sn..last_sn (inclusive).
    zenoh-ext 1.10 declares the cache's queryable at `<key>/@adv/pub/<zid>/<eid>/<meta>`."""
    return f"{key_expr}/@adv/pub/{zid}/{eid}/**?_sn={first_sn}..{last_sn}"


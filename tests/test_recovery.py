"""Which publishers recover losses, and how deep their caches are (hil.transport.recovery)."""
from __future__ import annotations

import pytest

from hil.transport import recovery


@pytest.mark.parametrize("key, expected", [
    ("hil/s1/platform/state", True), ("hil/s1/events", True), ("hil/s1/recorder/clock_sync", True),
    ("hil/s1/@viz/plant/state", False), ("hil/s1/@live/plant", False), ("bench/floor/ping", False),
    ("hil/s1", False),
])
def test_recorded_keys_get_advanced_publishers(key, expected, monkeypatch):
    monkeypatch.delenv(recovery.SWITCH_ENV, raising=False)
    assert recovery.recorded(key) is expected


def test_the_switch_turns_recovery_off(monkeypatch):
    monkeypatch.setenv(recovery.SWITCH_ENV, "off")
    assert recovery.recorded("hil/s1/platform/state") is False


@pytest.mark.parametrize("key, samples", [
    ("hil/s1/platform/state", 2000), ("hil/s1/controller/command", 2000), ("hil/s1/plant/health", 20),
    ("hil/s1/events", recovery.ON_DEMAND_CACHE_SAMPLES), ("hil/s1/viz/crane", 200),  # 20 Hz, 10 s
    ("hil/s1/not/a-stream", recovery.ON_DEMAND_CACHE_SAMPLES),
])
def test_cache_covers_the_window_at_the_key_tables_rate(key, samples):
    assert recovery.cache_samples(recovery.rate_of(key)) == samples
    assert recovery.cache_samples(0.1) == recovery.MIN_CACHE_SAMPLES


def test_a_publishers_cache_answers_for_exactly_the_numbers_asked(free_port):
    """Node.ask_cache against a real advanced publisher's cache: the samples of the numbers asked for, in order."""
    import threading

    from hil.transport.config import ZenohEndpoints
    from hil.transport.node import Node

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    seen, asked = [], []
    first_seen, all_asked = threading.Event(), threading.Event()
    with Node("cache", "pub", ZenohEndpoints(mode="peer", listen=(endpoint,))) as a, \
         Node("cache", "rec", ZenohEndpoints(mode="peer", connect=(endpoint,))) as b:
        key = a.key("state")
        b.subscribe(key, lambda r: (seen.append((r.payload, r.cache_source)), first_seen.set()))
        publisher = a.publisher(key, control=False)
        warm_ups = 0
        while not first_seen.is_set():  # declarations take a moment: publish until one arrives
            publisher.put(b"warm-up %d" % warm_ups)
            warm_ups += 1
            first_seen.wait(0.05)
        for i in range(10):
            publisher.put(bytes([i]))
        payload, source = seen[0]
        assert source is not None and source.zid == str(a.session.info.zid())
        sn_of_0 = source.sn + warm_ups - int(payload.split()[1])  # the publisher numbers every put
        b.ask_cache(key, source.zid, source.eid, sn_of_0 + 3, sn_of_0 + 5,
                    lambda r: (asked.append(r), len(asked) >= 3 and all_asked.set()))
        assert all_asked.wait(10), [r.payload for r in asked]
    assert [r.payload for r in asked] == [bytes([3]), bytes([4]), bytes([5])]
    assert all(r.key == key for r in asked)
    assert [r.cache_source.sn for r in asked] == [sn_of_0 + 3, sn_of_0 + 4, sn_of_0 + 5]

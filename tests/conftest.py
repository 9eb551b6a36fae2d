"""Shared fixtures. Keep this file small: per-area fixtures belong in their test modules."""
from __future__ import annotations

import os
import socket
from collections.abc import Callable

import pytest
from hypothesis import settings

# The suite proves behaviour; speed is the benchmarks'. Hypothesis's per-example deadline (200 ms)
# fails a correct test on a loaded 2-core host (seen: 222 ms in test_trajectory), so it is off.
settings.register_profile("suite", deadline=None)
settings.load_profile("suite")

# A real-time session of the suite waits its turn behind another one on this host (another checkout's
# suite, a benchmark) instead of being refused: hil.session.rt_lease, `hil run --rt-wait-s`.
os.environ.setdefault("HIL_RT_WAIT_S", "120")


def _free_loopback_port() -> int:
    # The kernel picks an unused port; it stays free long enough for a test to bind it
    # (a tiny race with other processes remains, unlike a fixed per-test port).
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def free_port() -> Callable[[], int]:
    """Call it for each port you need: ``endpoint = f"tcp/127.0.0.1:{free_port()}"``."""
    return _free_loopback_port

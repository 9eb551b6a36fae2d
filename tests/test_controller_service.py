"""The controller service's answer path, without Zenoh: what goes out first, what it reads, what it keeps."""
from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from hil.messages import (
    ControllerStatus,
    PlantMeasurement,
    PlatformState,
    ValveCommand,
    codec,
)
from hil.plant.sensors import Measurement
from hil.scenario.build import build
from hil.scenario.schema import load_scenario
from services import controller as ctl_mod


class RecordingPublisher:
    def __init__(self, name: str, sent: list):
        self.name, self.sent = name, sent

    def put(self, payload: bytes) -> None:
        self.sent.append((self.name, payload))


@pytest.fixture(scope="module")
def setup():
    loaded = load_scenario("paper-c", ["duration_s=2"])
    return loaded, build(loaded)


def fake_service(setup, sent: list):
    loaded, s = setup
    node = SimpleNamespace(key=lambda stream, service=None: stream,
                           publisher=lambda key, control=None, viz_every=None: RecordingPublisher(key, sent))
    svc = SimpleNamespace(setup=s, loaded=loaded, period_s=s.control_dt_s, node=node, now_s=0.0,
                          publisher_with_faults=lambda publisher, stream: publisher,
                          header_prefix=lambda t, seq: codec.header_prefix(t, seq, "test", 0), die_if_due=lambda t: None,
                          event=lambda *a, **k: sent.append(("event", a)))
    return svc


def measurement_payload(k: int, dt: float) -> bytes:
    m = Measurement(k * dt, (10, -20), (0.61, 1.02), 0.35, 0.01, (0.02, 9.8), (2.0e6, 3.0e6, 1.5e6),
                    (1.71, 1.72, 1.73, 1.74, 1.75, 1.76), (math.nan,) * 6)
    return codec.plant_measurement(codec.header(k * dt, k, "plant", 0, "plant/measurement"), m, "ARMED")


def platform_msg(k: int, dt: float) -> PlatformState:
    return PlatformState(header={"t": k * dt, "seq": k, "stream": "platform/state"}, heave=0.01 * k, heave_rate=0.02, heave_accel=-0.1)


def test_the_command_goes_out_before_the_status(setup):
    sent: list = []
    svc = fake_service(setup, sent)
    ctl = ctl_mod.Controller(svc)
    dt = svc.period_s
    for k in range(5):
        payload = measurement_payload(k, dt)
        ctl.answer(PlantMeasurement.FromString(payload), platform_msg(k, dt), payload)
    names = [name for name, _ in sent if name != "event"]
    assert names == ["command", "status"] * 5
    cmds = [ValveCommand.FromString(p) for n, p in sent if n == "command"]
    assert [c.measurement_seq for c in cmds] == list(range(5))
    assert all(ControllerStatus.FromString(p).header.seq == i for i, p in enumerate(p for n, p in sent if n == "status"))


def test_the_fast_read_gives_the_generic_measurement(setup):
    dt = setup[1].control_dt_s
    payload = measurement_payload(3, dt)
    msg = PlantMeasurement.FromString(payload)
    assert codec.measurement_from(msg, payload)[:-1] == codec.measurement_of(msg)[:-1]
    # another writer's layout (upb's own order) falls back to the generated class
    other = msg.SerializeToString()
    assert codec.measurement_from(msg, other)[:-1] == codec.measurement_of(msg)[:-1]


def test_the_fast_and_generic_paths_answer_alike(setup):
    """Same commands and statuses, bit for bit, whichever way the measurement is read."""
    outs = []
    for fast in (True, False):
        sent: list = []
        ctl = ctl_mod.Controller(fake_service(setup, sent))
        dt = setup[1].control_dt_s
        for k in range(20):
            payload = measurement_payload(k, dt)
            ctl.answer(PlantMeasurement.FromString(payload), platform_msg(k, dt), payload if fast else None)
        outs.append([p for n, p in sent if n in ("command", "status")])
    assert outs[0] == outs[1]


def test_real_time_platform_states_stay_bounded():
    latest: dict = {}
    for k in range(10_000):
        latest[k + 1] = k
        latest["platform"] = k
        ctl_mod.prune_platforms(latest, k)
        assert len(latest) <= 3 * ctl_mod.LATEST_KEEP + 1
    assert k - ctl_mod.LATEST_KEEP in latest and k + 1 in latest  # what the next answers may still need


def test_a_rehearsal_changes_nothing(setup):
    """Controller.rehearse runs the answer path with its results dropped: the same commands and
    statuses, bit for bit, with or without rehearsals between the answers, and nothing published."""
    outs = []
    for rehearse in (False, True):
        sent: list = []
        ctl = ctl_mod.Controller(fake_service(setup, sent))
        ctl.rehearse()  # before any answer: nothing to rehearse, and no error
        dt = setup[1].control_dt_s
        for k in range(20):
            payload = measurement_payload(k, dt)
            msg, plat = PlantMeasurement.FromString(payload), platform_msg(k, dt)
            ctl.answer(msg, plat, payload)
            ctl.last_inputs = (msg, plat, payload)
            if rehearse:
                before = len(sent)
                ctl.rehearse()
                ctl.rehearse()
                assert len(sent) == before  # nothing goes out
        outs.append(([p for n, p in sent if n in ("command", "status")], ctl.state))
    assert outs[0] == outs[1]

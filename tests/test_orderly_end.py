"""The runner's orderly end after a recording failure (hil.session.orderly_end), against a fake node: the
ramp's timing, and every way the ramp can fail to happen disarms at once and says why.

The whole path through a real session (a tmpfs filled during it) is tests/test_disk_failure.py."""
from __future__ import annotations

import queue
import time
from types import SimpleNamespace

from hil.messages.heave_hil_pb2 import (
    ArmReply,
    InjectReply,
    InjectRequest,
    PlatformState,
)
from hil.session import orderly_end

DT_S = 0.005


def test_the_ramp_is_over_at_its_last_tick_and_the_wait_is_its_rest_plus_slack():
    assert orderly_end.ramp_over(7.0, 7.0, DT_S) and orderly_end.ramp_over(7.005, 7.0, DT_S)
    assert not orderly_end.ramp_over(6.995, 7.0, DT_S)
    assert orderly_end.ramp_wait_s(2.0, 5.0, 2.5) == 4.5 + orderly_end.RAMP_SLACK_S
    assert orderly_end.ramp_wait_s(2.0, 5.0, 9.0) == orderly_end.RAMP_SLACK_S  # already past: the slack only


class FakeNode:
    """Answers plant/arm and platform/inject as told; platform/state subscribers get `states` at once."""

    session_name = "local"

    def __init__(self, inbox, inject: InjectReply | None, states=()):
        self.inbox, self.inject, self.states = inbox, inject, list(states)
        self.asked: list[str] = []
        self.unsubscribed = 0
        self.session = SimpleNamespace(get=self._get)

    def key(self, stream: str, service: str) -> str:
        return f"hil/local/{service}/{stream}"

    def _get(self, key: str, payload: bytes, timeout: float):
        self.asked.append(key)
        if key.endswith("/platform/inject"):
            assert InjectRequest.FromString(payload).action == "stop"
            return [] if self.inject is None else [reply_of(self.inject.SerializeToString())]
        self.inbox.put(("event", ("plant", "disarmed", "operator disarm from ARMED at t = 1.0000 s")))
        return [reply_of(ArmReply(accepted=True, arm_state="ARMED", detail="disarm queued").SerializeToString())]

    def subscribe(self, key: str, callback):
        assert key == "hil/local/platform/state"
        for st in self.states:
            callback(SimpleNamespace(payload=st.SerializeToString()))
        return SimpleNamespace(undeclare=self._undeclare)

    def _undeclare(self) -> None:
        self.unsubscribed += 1


def reply_of(payload: bytes):
    return SimpleNamespace(ok=SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: payload)))


def state(t_s: float, heave_m: float) -> PlatformState:
    return PlatformState(header={"t": t_s, "stream": "platform/state"}, heave=heave_m, profile="neutral")


def end(node: FakeNode, inbox, mode: str = "real-time", failures=None):
    said: list[str] = []
    watch = orderly_end.Watch(inbox, [], failures if failures is not None else [], lambda: None, lambda _t: False)
    orderly_end.end_in_order(node, watch, mode=mode, t0_ns=time.time_ns(), dt_s=DT_S, say=said.append)
    return said


def test_real_time_waits_for_the_platforms_state_at_the_ramps_end_then_disarms():
    inbox = queue.SimpleQueue()
    node = FakeNode(inbox, InjectReply(accepted=True, detail="ramp to neutral from t = 0.1000 s, cross-fade over "
                                       "0.2 s", start_t=0.1, fade_s=0.2),
                    [state(0.2, 0.05), state(0.295, 1e-6), state(0.3, 0.0), state(0.305, 0.0)])
    said = end(node, inbox)
    assert said[0].startswith("platform: ramp to neutral from t = 0.1000 s") and "disarming after t = 0.300 s" in said[0]
    assert said[1] == "platform at neutral: heave +0.0000 m at t = 0.300 s; disarming"  # the first state at the end
    assert said[2:] == ["disarm: disarm queued", "adapter disarmed: operator disarm from ARMED at t = 1.0000 s"]
    assert node.asked == ["hil/local/platform/inject", "hil/local/plant/arm"] and node.unsubscribed == 1


def test_a_refused_or_unanswered_ramp_disarms_at_once_with_why():
    inbox = queue.SimpleQueue()
    said = end(FakeNode(inbox, InjectReply(accepted=False, detail="stop refused: a switch to 'x' is already "
                                           "scheduled at t = 9.0000 s")), inbox)
    assert said[0] == ("ramp to neutral refused: stop refused: a switch to 'x' is already scheduled at t = 9.0000 s; "
                       "disarming at once")
    assert said[1] == "disarm: disarm queued"
    said = end(FakeNode(inbox, None), inbox)
    assert said[0].startswith("ramp to neutral: no platform generator answered within") and "at once" in said[0]


def test_a_ramp_not_over_in_time_disarms_at_once_and_says_where_the_platform_was(monkeypatch):
    monkeypatch.setattr(orderly_end, "RAMP_SLACK_S", 0.3)
    inbox = queue.SimpleQueue()
    node = FakeNode(inbox, InjectReply(accepted=True, detail="ramp", start_t=0.0, fade_s=0.1), [state(0.05, 0.02)])
    started = time.monotonic()
    said = end(node, inbox)
    assert time.monotonic() - started >= 0.3  # waited out the ramp's rest and the slack, no longer than needed
    assert said[1].startswith("ramp to neutral not over within ") and said[1].endswith(
        "(the platform's last state: t = 0.050 s, heave +0.0200 m); disarming at once")
    assert said[2] == "disarm: disarm queued" and node.unsubscribed == 1


def test_a_participant_failing_during_the_ramp_cuts_it_short():
    inbox = queue.SimpleQueue()
    failures: list[str] = []
    node = FakeNode(inbox, InjectReply(accepted=True, detail="ramp", start_t=0.0, fade_s=30.0))
    watch = orderly_end.Watch(inbox, [], failures, lambda: failures.append("platform exited with -9: "), lambda _t: False)
    said: list[str] = []
    orderly_end.end_in_order(node, watch, mode="real-time", t0_ns=time.time_ns(), dt_s=DT_S, say=said.append)
    assert said[1] == "ramp to neutral cut short: platform exited with -9: ; disarming at once"


def test_lockstep_disarms_at_the_current_tick_without_asking_the_platform():
    inbox = queue.SimpleQueue()
    node = FakeNode(inbox, None)
    said = end(node, inbox, mode="lockstep")
    assert said[0].startswith("lockstep: nothing physical moves") and said[0].endswith("no ramp")
    assert node.asked == ["hil/local/plant/arm"] and said[-1].startswith("adapter disarmed: ")

"""The runner's orderly end of a session whose recording failed under recording.on_failure = "stop".

An unrecorded test is no result, so the session ends, the way an operator would end it (not SAFE):

- real time: the platform ramps to neutral first, through the platform generator's ``platform/inject``
  with the request `hil inject --stop` sends (hil.session.platform_request). The adapter stays armed meanwhile, so
  the controller keeps compensating the platform's motion. Once the platform has published its state
  at the ramp's end (start_t + fade_s of its reply, on the session clock), the adapter is disarmed
  (DISARMED: valves neutral, load-holding valves closed). If the ramp is refused or unanswered, or not
  over within its own length plus RAMP_SLACK_S, or the run ends, a participant fails or the adapter
  goes SAFE meanwhile, the adapter is disarmed at once.
- lockstep: nothing physical moves and the ticks stop with the run, so the adapter is disarmed at the
  current tick, without a ramp.

Each step is said in one line. Timing of the wait is pure (`ramp_wait_s`, `ramp_over`); the rest is the shell.
"""
from __future__ import annotations

import queue
import time

from google.protobuf.message import DecodeError

from hil.messages import codec
from hil.messages.heave_hil_pb2 import ArmReply, ArmRequest, PlatformState
from hil.session.platform_request import REPLY_TIMEOUT_S as INJECT_TIMEOUT_S
from hil.session.platform_request import ask_platform, stop_request

RAMP_SLACK_S = 2.0  # past the ramp's end on the session clock: late states of a busy host, one route's delay
DISARM_WAIT_S = 2.0  # for the adapter's "disarmed" event: it applies the request in its next period
TICK_EPS = 1e-6  # a state within this many periods of the ramp's end is at its end (float noise)
NOTE = "hil run: recording failed"


def ramp_wait_s(start_t_s: float, fade_s: float, now_t_s: float) -> float:
    """How long to wait for the ramp's last state: until start_t + fade_s on the session clock, plus slack."""
    return max(0.0, start_t_s + fade_s - now_t_s) + RAMP_SLACK_S


def ramp_over(state_t_s: float, end_t_s: float, dt_s: float) -> bool:
    """True for the platform's state at or after the ramp's end (from then on it rests at neutral)."""
    return state_t_s >= end_t_s - TICK_EPS * dt_s


class Watch:
    """The runner's inbox while the end is under way: events kept, this run's done/aborted tick kept,
    a participant's failure (check() appends to `failures`) noticed."""

    def __init__(self, inbox, events: list, failures: list[str], check, is_run_end):
        self.inbox, self.events, self.failures, self.check, self.is_run_end = inbox, events, failures, check, is_run_end
        self.failures_before = len(failures)
        self.run_end = None  # this run's done/aborted Tick, if it came meanwhile

    def next(self, timeout_s: float) -> tuple[str | None, object]:
        self.check()
        try:
            kind, item = self.inbox.get(timeout=max(0.01, timeout_s))
        except queue.Empty:
            return None, None
        if kind == "event":
            self.events.append(item)
        elif kind == "tick" and self.is_run_end(item):
            self.run_end = item
        return kind, item

    def new_failure(self) -> str | None:
        return self.failures[-1] if len(self.failures) > self.failures_before else None


def end_in_order(node, watch: Watch, *, mode: str, t0_ns: int | None, dt_s: float, say) -> None:
    """Real time: ramp the platform to neutral, armed, then disarm; lockstep: disarm at once (see the module)."""
    if mode == "real-time" and t0_ns is not None:
        ramp_to_neutral(node, watch, t0_ns, dt_s, say)
    else:
        say("lockstep: nothing physical moves and the ticks stop with the run: disarming at the current tick, no ramp")
    disarm(node, watch, say)


def ramp_to_neutral(node, watch: Watch, t0_ns: int, dt_s: float, say) -> None:
    """Until the platform has published its state at the end of a ramp to neutral, or why not (said)."""
    def key_query(key: str, payload: bytes) -> list[bytes]:  # the runner's node as the querier
        return [r.ok.payload.to_bytes() for r in node.session.get(key, payload=payload, timeout=INJECT_TIMEOUT_S)
                if r.ok is not None]

    try:
        reply = ask_platform(key_query, node.session_name, stop_request(NOTE))
    except DecodeError as exc:
        say(f"ramp to neutral: the platform's answer is not a heave_hil.InjectReply ({exc}); disarming at once")
        return
    if reply is None:
        say(f"ramp to neutral: no platform generator answered within {INJECT_TIMEOUT_S:g} s; disarming at once")
        return
    if not reply.accepted:
        say(f"ramp to neutral refused: {reply.detail}; disarming at once")
        return
    end_t_s = reply.start_t + reply.fade_s
    wait_s = ramp_wait_s(reply.start_t, reply.fade_s, (time.time_ns() - t0_ns) / 1e9)
    say(f"platform: {reply.detail}; disarming after t = {end_t_s:.3f} s (till then the adapter stays armed and "
        "the controller compensates)")
    seen: dict[str, object] = {}  # "last": the newest state (for a timeout's message); "handed": the end was seen

    def on_state(r) -> None:  # a Zenoh thread: keep the newest, hand over the first at the ramp's end
        try:
            st = codec.message_in(r.payload, "platform/state", PlatformState)
        except codec.BadInput:  # not the platform's state: never taken for the ramp's end
            return
        seen["last"] = st
        if "handed" not in seen and ramp_over(st.header.t, end_t_s, dt_s):
            seen["handed"] = True
            watch.inbox.put(("platform_at_end", st))

    sub = node.subscribe(node.key("state", "platform"), on_state)
    deadline = time.monotonic() + wait_s
    try:
        while True:
            kind, item = watch.next(min(0.2, deadline - time.monotonic()))
            if kind == "platform_at_end":
                say(f"platform at neutral: heave {item.heave:+.4f} m at t = {item.header.t:.3f} s; disarming")
                return
            if kind == "event" and item[0] == "plant" and item[1] == "safe_entered":
                say(f"ramp to neutral cut short: the adapter went SAFE ({item[2]}); disarming")
                return
            if watch.run_end is not None:
                say(f"ramp to neutral cut short: the run ended (tick {watch.run_end.tick}, {watch.run_end.phase}); "
                    "disarming")
                return
            if watch.new_failure() is not None:
                say(f"ramp to neutral cut short: {watch.new_failure()}; disarming at once")
                return
            if time.monotonic() > deadline:
                st = seen.get("last")
                newest = (f"the platform's last state: t = {st.header.t:.3f} s, heave {st.heave:+.4f} m"
                          if st is not None else "no platform state seen")
                say(f"ramp to neutral not over within {wait_s:.1f} s ({newest}); disarming at once")
                return
    finally:
        sub.undeclare()


def disarm(node, watch: Watch, say) -> None:
    """An operator's disarm (DISARMED by the adapter's own rule, not SAFE), then the adapter's event for it."""
    reply = None
    for r in node.session.get(node.key("arm", "plant"),
                              payload=ArmRequest(action="disarm", note=NOTE).SerializeToString(), timeout=2.0):
        if r.ok is not None:
            reply = ArmReply.FromString(r.ok.payload.to_bytes())
    if reply is None:
        say("disarm: no answer from the plant adapter within 2 s")
        return
    say(f"disarm: {reply.detail}" if reply.accepted else f"disarm refused: {reply.detail}")
    if not reply.accepted or reply.arm_state == "DISARMED" or watch.run_end is not None:
        return  # nothing will change (or its loop has ended): no event to wait for
    deadline = time.monotonic() + DISARM_WAIT_S
    while time.monotonic() < deadline:
        kind, item = watch.next(min(0.2, deadline - time.monotonic()))
        if kind == "event" and item[0] == "plant" and item[1] in ("disarmed", "safe_entered"):
            say(f"adapter {item[1]}: {item[2]}")
            return
    say(f"disarm: no 'disarmed' event from the adapter within {DISARM_WAIT_S:g} s")

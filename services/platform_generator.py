"""Platform motion generator: `python -m services.platform_generator ...`.

Publishes `platform/state` (and `viz/platform` at 1/10 of the rate) from
`platform_motion.platform_state_at(profile, geometry, t)`. Lockstep: states 0 .. PLATFORM_LEAD-1
on the start tick, state k + PLATFORM_LEAD on plant/measurement k (ahead of the loop, see
hil.session.lockstep). Real-time: at the control rate on the wall clock from --t0-ns. With
--platform-rig udp:HOST:PORT (real time only) each state also goes to the Stewart platform's
controller over MAVLink and its reported pose comes back on platform/actual (hil.mavlink.platform_output).

The same generator, run as `python -m services.target_generator`, is ship to ship's second platform: service
`target`, stream `target/state`, the scenario's [target] motion (no inject, no viz, no hardware output).
"""
from __future__ import annotations

import time

import platform_motion as pm
from hil.messages import codec
from hil.messages.heave_hil_pb2 import HeaderOnly, Tick
from hil.session.lockstep import (
    PHASE_START,
    PLATFORM_LEAD,
    TICK_STREAM,
    Interrupted,
    LockstepTimeout,
    Mailbox,
    TickJoin,
    platform_time_s,
    tick_time_s,
    wait_for_start,
)
from hil.transport import keys
from services import platform_output
from services._inject import Injections
from services._shell import SeqTracker, Service, main_of, on_start

NAME = "platform"
TARGET = "target"  # the service name of ship to ship's second platform
PHASE_PERIODS = 0.5  # real-time: state k+1 goes out at t_k + this many periods


class FixedMotion:
    """The target platform's motion: the scenario's [target] profile for the whole session (no inject)."""

    def __init__(self, profile: pm.HeaveProfile, name: str):
        self.profile, self.name = profile, name

    def motion_for(self, _t_s: float):
        return self.profile, self.name, False


class Platform:
    def __init__(self, svc: Service, hardware=None):
        self.svc = svc
        self.hardware = hardware  # services.platform_output.PlatformOutput, or None (no platform to drive)
        s = svc.setup
        self.is_target = svc.name == TARGET  # ship to ship's second platform (services.target_generator)
        self.stream = f"{svc.name}/state"
        if self.is_target:
            self.geometry = s.target.geometry
            self.injections = FixedMotion(s.target.profile, s.target.name)
            # target/state only feeds the controller's reference: a scenario's stream faults may play on it
            self.pub = svc.publisher_with_faults(svc.node.publisher(svc.node.key("state")), self.stream)
        else:
            self.geometry = s.platform_geometry
            self.injections = Injections(svc, s.schedule)  # the motion, extended by `hil inject` (services._inject)
            self.pub = svc.node.publisher(svc.node.key("state"))
        self.viz_pub = None if self.is_target else svc.node.publisher(svc.node.key("platform", "viz"))
        self.epoch_ns = time.time_ns()

    def publish(self, k: int, t_s: float, eval_s: float | None = None) -> None:
        self.svc.die_if_due(t_s)  # a scenario's kill event for this service
        motion, name, fading = self.injections.motion_for(t_s)
        st = pm.platform_state_at(motion, self.geometry, t_s if eval_s is None else eval_s)
        self.pub.put(codec.platform_state(self.svc.header(t_s, k, self.stream), st, name, fading))
        if self.hardware is not None:
            self.hardware.send(st)
        if self.viz_pub is not None and k % keys.VIZ_DECIMATION == 0:
            self.viz_pub.put(codec.platform_transform(self.epoch_ns + int(round(t_s * 1e9)), st.pose))


def run(svc: Service) -> None:
    node = svc.node
    box = Mailbox()
    svc.mailboxes.append(box)
    hardware_flags = platform_output.flags_of(svc.args) if svc.name != TARGET else None  # the target: Zenoh only
    hardware = platform_output.PlatformOutput(svc, hardware_flags) if hardware_flags is not None else None
    plat = Platform(svc, hardware)
    gaps = SeqTracker()
    join = lockstep_join(svc, plat) if svc.time_mode == "lockstep" else None

    def on_measurement(r) -> None:
        h = HeaderOnly.FromString(r.payload).header
        svc.count("seq_gaps", gaps.gaps(h.boot, h.seq))
        if join is not None:  # real-time runs on the clock, not on measurements
            join.put(("measurement", h.seq), h)

    def on_tick(r) -> None:
        try:
            tick = codec.message_in(r.payload, "lockstep/tick", Tick)
        except codec.BadInput as exc:
            svc.refuse("lockstep/tick", str(exc))
            return
        if tick.phase == PHASE_START:
            box.put("start", tick)
        else:
            box.interrupt(tick.phase, tick)
            if join is not None:
                join.interrupt(tick.phase, tick)

    if svc.time_mode == "lockstep":  # real-time runs on the clock: no measurement fan-out to us
        node.subscribe(node.key("measurement", "plant"), on_measurement, direct=True)  # state k+2 from Zenoh's thread
    node.subscribe(node.key(TICK_STREAM[1], TICK_STREAM[0]), on_tick)
    if not plat.is_target:
        node.queryable(node.key("inject"), plat.injections.on_query)
    if svc.time_mode == "real-time":
        node.subscribe(node.key("start", "runner"), lambda r: on_start(svc, r, lambda m: box.put("session_start", m)))
        if hardware is not None:
            node.subscribe(node.key("start", "runner"), lambda r: on_start(svc, r, lambda m: hardware.on_start(m.t0_ns)))
    if hardware is not None and not hardware.open():  # ready means the platform controller answers
        raise SystemExit(1)
    svc.declare_ready()
    try:
        if svc.time_mode == "lockstep":
            lockstep(svc, box, join, plat)
        else:
            real_time(svc, plat, box)
    finally:
        if hardware is not None:
            hardware.close()


def lockstep_join(svc: Service, plat: Platform) -> TickJoin:
    """On plant/measurement k: platform/state k + PLATFORM_LEAD, published from the callback itself."""
    dt = svc.setup.control_dt_s

    def on_ready(k: int, _items: list) -> None:
        start = time.perf_counter()
        j = k + PLATFORM_LEAD
        svc.now_s = tick_time_s(j, dt)
        plat.publish(j, svc.now_s, platform_time_s(j, dt))
        svc.record_loop(start, time.perf_counter() - start)

    join = TickJoin(lambda k: [("measurement", k)], on_ready)
    svc.mailboxes.append(join)
    return join


def lockstep(svc: Service, box: Mailbox, join: TickJoin, plat: Platform) -> None:
    """States 0 .. PLATFORM_LEAD-1 on the start tick, then supervise (the rest go out from callbacks)."""
    dt = svc.setup.control_dt_s
    start = wait_for_start(svc.stop, box)
    if start is None:
        return
    n = start.ticks_total
    plat.epoch_ns = start.header.publish_time_ns
    for j in range(min(PLATFORM_LEAD, n + 1)):
        plat.publish(j, tick_time_s(j, dt), platform_time_s(j, dt))
    end = max(0, n + 1 - PLATFORM_LEAD)  # measurement k sends state k + LEAD, up to state n
    join.open(end)
    timeouts = svc.timeouts
    while join.next_tick < end and not svc.stop.is_set():  # stop: even if no interrupt gets through
        try:
            join.wait_past(end - 1, min(timeouts.clock_s, 0.25))
        except LockstepTimeout as exc:
            if exc.waited_s >= timeouts.clock_s:
                join.close()
                svc.event("lockstep_timeout", f"no plant/measurement seq {join.next_tick} within "
                                              f"{timeouts.clock_s:.2f} s: plant not answering")
                return
        except Interrupted:
            join.close()
            return
    svc.stop.wait()


def real_time(svc: Service, plat: Platform, box: Mailbox) -> None:
    """State k+1 at wall time t_k + dt/2 (from the session start): a function of time, sent ahead,
    so the plant has state k at t_k. Late periods are skipped, never bunched (header.seq has no gaps)."""
    dt = svc.setup.control_dt_s
    n = int(round(svc.setup.scenario.duration_s / dt))
    if svc.args.t0_ns is not None:
        t0_ns = svc.args.t0_ns
    else:
        while True:
            try:
                (start,) = box.take(["session_start"], 0.2)
                break
            except LockstepTimeout:
                if svc.stop.is_set():
                    return
            except Interrupted:
                box.clear_interrupt()
        t0_ns, n = start.t0_ns, int(start.periods_total) or n
    plat.epoch_ns = t0_ns
    k = max(-1, int((time.time_ns() - t0_ns) / 1e9 / dt))
    seq = 0
    while not svc.stop.is_set() and k < n:
        # Half a period after t_k: away from the measurement -> command exchange that starts at t_k.
        due_ns = t0_ns + int(round((k + PHASE_PERIODS) * dt * 1e9))
        wait_s = (due_ns - time.time_ns()) / 1e9
        if wait_s > 0 and svc.stop.wait(wait_s):
            break
        start_s = time.perf_counter()
        svc.now_s = tick_time_s(k + 1, dt)
        plat.publish(seq, svc.now_s, platform_time_s(k + 1, dt))
        seq += 1
        svc.record_loop(start_s, time.perf_counter() - start_s, dt)
        late = (time.time_ns() - due_ns) / 1e9
        k += 1
        if late > dt:  # skip what we cannot catch up with
            skipped = int(late / dt)
            svc.count("overruns", skipped)
            k += skipped
    svc.stop.wait()


if __name__ == "__main__":
    main_of(NAME, "Stewart-platform motion generator", run, add_flags=platform_output.add_flags,
            validate=platform_output.validate)  # --platform-rig udp:HOST:PORT (docs/rig-interface.md)

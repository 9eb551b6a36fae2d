"""Crane controller: `python -m services.controller ...`.

Subscribes plant/measurement and platform/state; for each measurement k calls
`crane_controller.step` on exactly what `hil sim` would give it (hil.sim.loop.controller_inputs)
and publishes controller/command k (measurement_seq = k) and controller/status k. When a
measurement shows the adapter newly ARMED, the integrators are reset first (the adapter's
arm "flag"). Lockstep: answers in the Zenoh callback that completes measurement k + platform k
(no hand-off to the main thread, which only supervises the timeouts); real-time: uses the latest
platform state, and the main thread rehearses the answer path just before each measurement is due
(`Controller.rehearse`: the caches warm when it comes, docs/realtime.md).

Ship to ship ([target]): target/state k joins the tick too while the target's generator is alive (lockstep;
real time: the state of the period, else the newest), and the reference follows its point
(crane_controller.target_follow: a stale target is held, then the move ends, each an event). A target whose
liveliness is gone is waited for no more: its last state goes stale.
"""
from __future__ import annotations

import functools
import logging
import math
import os
import threading
import time

import crane_controller as cc
from crane_controller import prediction, workspace
from crane_controller.controller import step_on
from crane_controller.target_follow import TRACK_START, follow
from crane_controller.trajectory import MinimumJerkMove
from hil.messages import codec
from hil.messages.heave_hil_pb2 import (
    PlantMeasurement,
    PlatformState,
    Setpoint,
    SetpointReply,
    Tick,
)
from hil.scenario import events
from hil.scenario.build import controller_design
from hil.session.lockstep import (
    PHASE_START,
    TICK_STREAM,
    Interrupted,
    LockstepTimeout,
    Mailbox,
    TickJoin,
    tick_time_s,
    wait_for_start,
)
from hil.sim.loop import controller_inputs, deck_feed_of_message
from hil.sim.target import target_sample_of_message, target_sensing
from hil.transport import keys
from services._shell import SeqTracker, Service, main_of

NAME = "controller"
COMMAND_FIELD, STATUS_FIELD = codec.stream_field("controller/command"), codec.stream_field("controller/status")
MEASUREMENT_STREAM, PLATFORM_STREAM, TARGET_STREAM = "plant/measurement", "platform/state", "target/state"
log = logging.getLogger("services")


class Controller:
    def __init__(self, svc: Service):
        self.svc = svc
        s = svc.setup
        self.design = controller_design(s)
        self.state = cc.set_move(cc.initial_state(s.move.start_m), s.move)
        self.swing = s.scenario.controller.swing_damping
        self.cmd_pub = svc.publisher_with_faults(
            svc.node.publisher(svc.node.key("command")), "controller/command")
        self.scenario_setpoints = events.setpoint_ticks(svc.loaded, svc.period_s)  # tick -> a scenario's setpoint
        self.status_pub = svc.node.publisher(svc.node.key("status"))
        self.last_arm = ""
        self.seq = 0
        self.lock = threading.Lock()
        self.pending_move: tuple[tuple[float, float], float] | None = None  # (target, duration) from hil setpoint
        self.heave_range = workspace.heave_range(s.profile, s.scenario.duration_s)
        self.last_receive_ns: int | None = None  # real-time: monotonic ns of the last measurement answered
        self.last_inputs: tuple | None = None  # (measurement, platform, payload) of that answer, for rehearse()
        self.target = s.target  # ship to ship: the followed point and the stale rules, or None
        self.target_sensing = target_sensing(s)  # ... and its relative-position sensor (None: the stated motion)
        self.track = TRACK_START
        self.last_target: PlatformState | None = None  # the newest target/state answered with
        self.target_alive = s.target is not None  # lockstep: wait for target/state k only while its generator lives
        self.predictor = s.predictor  # controller.prediction: the deck a horizon ahead, fitted from what was measured
        self.predicted = prediction.initial_state(s.predictor) if s.predictor is not None else None

    def on_setpoint(self, query) -> None:
        """`hil setpoint`: check the target against the workspace, then queue a minimum-jerk move."""
        g = self.svc.setup.rig.geometry
        try:
            req = Setpoint.FromString(query.payload.to_bytes() if query.payload is not None else b"")
            target = (float(req.target[0]), float(req.target[1])) if len(req.target) == 2 else None
        except Exception as exc:  # a request of another schema: refused with why
            target, req = None, Setpoint(note=f"undecodable: {exc}")
        if target is None:
            reply = SetpointReply(accepted=False, detail="expected a heave_hil.Setpoint with target [x1, x2] m")
        else:
            why = workspace.why_unreachable(g.link1_length_m, g.link2_length_m, g.q_min, g.q_max, target,
                                            self.heave_range)
            if why:
                reply = SetpointReply(accepted=False, detail=why)
            else:
                t = self.svc.now_s
                start = self.state.move.at(t).position_m
                distance = math.hypot(target[0] - start[0], target[1] - start[1])
                duration = req.duration_s if req.duration_s > 0 else max(1.0, distance / events.SETPOINT_SPEED_MPS)
                with self.lock:
                    self.pending_move = (target, duration)
                reply = SetpointReply(accepted=True, start=start, start_t=t, duration_s=duration,
                                      detail=f"minimum-jerk move from [{start[0]:.3f}, {start[1]:.3f}] m to "
                                             f"[{target[0]:.3f}, {target[1]:.3f}] m over {duration:.2f} s")
                self.svc.event("info", f"setpoint accepted: {reply.detail} (t = {t:.3f} s)")
        if not reply.accepted:
            self.svc.event("info", f"setpoint refused: {reply.detail}")
        query.reply(query.key_expr, reply.SerializeToString())

    def warm_up(self) -> None:
        """First calls of the control law (caches, dispatch) on a throw-away state, before readiness."""
        import platform_motion as pm
        from hil.plant import model as plant_model
        from hil.session.heartbeat import preparing
        from hil.sim.loop import deck_truth, make_noise, sense_period, warm_leg_feedback

        s = self.svc.setup
        if s.mru is None:  # the deck from the legs: their solver, before readiness (said if a cold cache compiles it)
            with preparing(NAME, "compiling the leg feedback's solver"):
                warm_leg_feedback(s)
        plat = pm.platform_state_at(s.profile, s.platform_geometry, 0.0)
        meas = sense_period(s, make_noise(s), 0.0, plant_model.initial_state(s.plant_packed, s.initial_q), (0.0,) * 3,
                            True, plat.heave_m, plat.heave_accel_mps2, plat.leg_lengths_m, deck_truth=deck_truth(plat))
        state = self.state
        for k in range(3):
            state, out = cc.step(self.design, state, controller_inputs(s, k, 0.0, meas, 0.0, 0.0))
            hdr = self.svc.header_prefix(0.0, 0)
            codec.valve_command(hdr + COMMAND_FIELD, out)
            codec.controller_status(hdr + STATUS_FIELD, out, self.swing)

    def take_setpoint(self, t: float) -> None:
        with self.lock:
            pending, self.pending_move = self.pending_move, None
        if pending is not None:
            target, duration = pending
            start = self.state.move.at(t).position_m
            self.state = cc.set_move(self.state, MinimumJerkMove(start, target, t, duration))

    def inputs_of(self, meas: PlantMeasurement, plat: PlatformState, payload: bytes | None):
        """The step's inputs for measurement `meas` (its doubles read from `payload` when given) and `plat`, and the
        deck predictor's state after them (None: no prediction); nothing is committed."""
        sensed = codec.measurement_of(meas) if payload is None else codec.measurement_from(meas, payload)
        inputs = controller_inputs(self.svc.setup, meas.header.seq, meas.header.t, sensed, plat.heave_rate,
                                   plat.heave_accel, deck_feed_of_message(plat))
        if self.predictor is None:
            return inputs, None
        predicted, inputs = prediction.predict_inputs(self.predictor, self.predicted, inputs)
        return inputs, predicted

    def rehearse(self) -> None:
        """The answer path without its effects: decode, inputs, step, encode of the last measurement, results
        dropped. Run just before a measurement is due, it brings that code and its data back into the caches
        that the other processes on the core evicted since (cold, the path costs several times its warm ~30 us).
        cc.step is pure, so the session's state is untouched."""
        if self.last_inputs is None:
            return
        meas, plat, payload = self.last_inputs
        msg = PlantMeasurement.FromString(payload) if payload is not None else meas
        _, out = cc.step(self.design, self.state, self.inputs_of(msg, plat, payload)[0])
        hdr = self.svc.header_prefix(msg.header.t, self.seq)
        codec.valve_command(hdr + COMMAND_FIELD, out)
        codec.controller_status(hdr + STATUS_FIELD, out, self.swing)

    def answer(self, meas: PlantMeasurement, plat: PlatformState, payload: bytes | None = None,
               target: PlatformState | None = None) -> None:
        """Command k first (the adapter waits on it), then controller/status k."""
        if meas.arm_state == "ARMED" and self.last_arm != "ARMED":
            self.state = cc.reset_integrators(self.state)
        self.last_arm = meas.arm_state
        t = meas.header.t
        k = meas.header.seq
        self.svc.die_if_due(tick_time_s(k, self.svc.period_s))  # a scenario's kill event for this service
        if k in self.scenario_setpoints:  # at its tick, as hil sim does (not at the message's, maybe delayed, t)
            ev = self.scenario_setpoints.pop(k)
            self.state, move = events.apply_setpoint(self.state, t, ev.target_m, ev.move_duration_s)
            self.svc.event("info", f"scenario setpoint: minimum-jerk move to [{move.end_m[0]:.3f}, {move.end_m[1]:.3f}] m "
                                   f"over {move.duration_s:.2f} s from t = {t:.3f} s")
        if self.pending_move is not None:
            self.take_setpoint(t)
        move = self.state.move
        ref = move.at(t)
        if self.target is not None:  # follow the second vessel's point (as hil.sim.loop.run does)
            target = self.last_target = target if target is not None else self.last_target  # none: the last, aging
            sample = target_sample_of_message(self.target.point_m, target) if target is not None else None
            if self.target_sensing is not None:
                sample = self.target_sensing.measure(sample)
            self.track, ref, event = follow(self.target.follow, self.track, t, sample, ref)
            if event is not None:
                self.svc.event(*event)
        inputs, predicted = self.inputs_of(meas, plat, payload)
        if predicted is not None:
            self.predicted = predicted
        self.state, out = step_on(self.design, self.state, inputs, ref, move.lean(t))
        hdr = self.svc.header_prefix(t, self.seq)
        self.cmd_pub.put(codec.valve_command(hdr + COMMAND_FIELD, out))
        self.status_pub.put(codec.controller_status(hdr + STATUS_FIELD, out, self.swing))
        self.seq += 1


def run(svc: Service) -> None:
    node = svc.node
    box = Mailbox()
    svc.mailboxes.append(box)
    ctl = Controller(svc)
    gaps = {"measurement": SeqTracker(), "platform": SeqTracker(), "target": SeqTracker()}
    latest: dict[str, PlatformState] = {}
    latest_target: dict = {}  # real time, ship to ship: target/state by period, and the newest under "target"
    join = lockstep_join(svc, ctl) if svc.time_mode == "lockstep" else None
    inputs = join if join is not None else box
    answer_now = real_time_answer(svc, ctl, latest, latest_target) if svc.time_mode == "real-time" else None

    def on_measurement(r) -> None:
        try:
            msg = codec.measurement_in(r.payload)
        except codec.BadInput as exc:  # unanswered: the adapter's deadman decides, as for a lost one
            svc.refuse(MEASUREMENT_STREAM, str(exc))
            return
        header = msg.header
        if svc.time_mode == "real-time":
            answer_now(msg, r.payload)  # in the Zenoh callback: no thread hand-off on the control path
        else:
            inputs.put(("measurement", header.seq), (msg, r.payload))
        svc.count("seq_gaps", gaps["measurement"].gaps(header.boot, header.seq))  # bookkeeping after the answer

    def state_input(key: str, stream: str, decode, newest: dict):
        """platform/state or target/state: a bad one is refused and the last good one stands (lockstep: the tick
        waits, then alarms; a target goes stale, crane_controller.target_follow); a good one is the tick's input
        (lockstep) or the newest, by tick (real time)."""
        def on_state(r) -> None:
            try:
                msg = decode(r.payload, stream)
            except codec.BadInput as exc:
                svc.refuse(stream, str(exc))
                return
            svc.count("seq_gaps", gaps[key].gaps(msg.header.boot, msg.header.seq))
            if svc.time_mode == "lockstep":
                inputs.put((key, msg.header.seq), msg)
            else:
                newest[key] = msg
                newest[int(round(msg.header.t / svc.period_s))] = msg
        return on_state

    s = svc.setup  # each platform's state within what that platform can do (codec.platform_in)
    on_platform = state_input("platform", PLATFORM_STREAM,
                              functools.partial(codec.platform_in, limits=s.envelope.limits()), latest)
    on_target = state_input("target", TARGET_STREAM, functools.partial(
        target_in, limits=s.target.envelope.limits() if s.target is not None else None), latest_target)

    def on_target_gone(_key: str) -> None:
        ctl.target_alive = False  # its states stop: the ticks go on without them, and the last one goes stale
        if join is not None:
            join.refresh()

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

    # direct: the answer runs in the Zenoh thread that receives the measurement (no thread hand-off)
    node.subscribe(node.key("measurement", "plant"), on_measurement, direct=True)
    node.subscribe(node.key("state", "platform"), on_platform, direct=True)
    if ctl.target is not None:  # ship to ship
        node.subscribe(node.key("state", "target"), on_target, direct=True)
        node.liveliness_watch(keys.liveliness_key(svc.session, "target"), lambda _k: None, on_target_gone)
    node.subscribe(node.key(TICK_STREAM[1], TICK_STREAM[0]), on_tick)
    node.queryable(node.key("setpoint"), ctl.on_setpoint)
    ctl.warm_up()  # both modes: the first steps' one-off costs stay out of the session
    svc.declare_ready()
    if svc.time_mode == "lockstep":
        lockstep(svc, box, join)
    else:
        real_time(svc, box, ctl, latest)


def target_in(payload, stream: str = TARGET_STREAM, limits=None) -> PlatformState:
    """A target/state as the controller takes it: a platform state of that stream (codec.platform_in) with its whole
    pose, velocity and acceleration (the followed point needs them); codec.BadInput naming what is wrong otherwise."""
    msg = codec.platform_in(payload, stream, limits)
    if len(msg.position) != 3 or len(msg.orientation_rpy) != 3 or len(msg.velocity) != 6 or len(msg.acceleration) != 6:
        raise codec.BadInput("a target/state needs its pose, velocity and acceleration (3, 3, 6, 6 values)")
    return msg


def lockstep_join(svc: Service, ctl: Controller) -> TickJoin:
    """Tick k = measurement k + platform k, answered in the Zenoh callback that completes it."""

    def on_ready(k: int, items: list) -> None:
        (meas, payload), plat, *target = items
        t0 = time.perf_counter()
        svc.now_s = meas.header.t
        ctl.answer(meas, plat, payload, target[0] if target else None)
        svc.record_loop(t0, time.perf_counter() - t0)

    def inputs_of(k: int) -> list:
        # Ship to ship: target/state k too, while its generator lives (else ctl.track holds the last one).
        return [("measurement", k), ("platform", k), *((("target", k),) if ctl.target_alive else ())]

    join = TickJoin(inputs_of, on_ready)
    svc.mailboxes.append(join)
    return join


def lockstep(svc: Service, box: Mailbox, join: TickJoin) -> None:
    """Wait for the start tick, then supervise: alarm if a tick's inputs stop coming."""
    start = wait_for_start(svc.stop, box)
    if start is None:
        return
    n = start.ticks_total
    timeouts = svc.timeouts
    join.open(n)
    while join.next_tick < n and not svc.stop.is_set():  # stop: even if no interrupt gets through
        try:
            join.wait_past(n - 1, min(timeouts.input_s, 0.25))
        except LockstepTimeout as exc:
            k = join.next_tick
            meas_waited = join.waited_s(("measurement", k))
            if meas_waited is None and exc.waited_s >= timeouts.clock_s:
                join.close()
                svc.event("lockstep_timeout", f"no plant/measurement seq {k} within {timeouts.clock_s:.2f} s: "
                                              "plant not answering")
                return
            if meas_waited is not None and meas_waited >= timeouts.input_s:
                join.close()
                who = "target" if ("target", k) in join.missing(k) and join.has(("platform", k)) else "platform"
                svc.event("lockstep_timeout", f"no {who}/state seq {k} within {timeouts.input_s:.2f} s: "
                                              f"{who} not answering")
                return
        except Interrupted:
            join.close()
            return
    svc.stop.wait()


def real_time_answer(svc: Service, ctl: Controller, latest: dict, latest_target: dict):
    """Real-time: answer each measurement in the callback that brings it, with the platform state of
    its period (the platform sends each a period ahead, else the newest one), and so the target's."""
    lock = threading.Lock()

    def answer(meas: PlantMeasurement, payload: bytes | None = None) -> None:
        k = int(round(meas.header.t / svc.period_s))
        plat = latest.get(k) or latest.get("platform")
        if plat is None:
            svc.count("drops")
            return
        with lock:
            received_ns = time.monotonic_ns()
            t0 = time.perf_counter()
            svc.now_s = meas.header.t
            ctl.answer(meas, plat, payload, latest_target.get(k) or latest_target.get("target"))
            exec_s = time.perf_counter() - t0
        svc.record_loop(t0, exec_s, svc.period_s)  # after the command: health never delays it
        prune_platforms(latest, k)
        prune_platforms(latest_target, k)
        ctl.last_inputs, ctl.last_receive_ns = (meas, plat, payload), received_ns

    return answer


LATEST_KEEP = 4  # real-time: platform states kept behind the newest measurement's period


def prune_platforms(latest: dict, k: int) -> None:
    """Drop the platform states of periods before k - LATEST_KEEP (the newest stays under "platform").

    The platform sends one state per period: the scan over the keys runs once every few periods, not
    on each (the dict stays under 3 * LATEST_KEEP + 1 entries)."""
    if len(latest) <= 3 * LATEST_KEEP:
        return
    for old in [i for i in list(latest) if isinstance(i, int) and i < k - LATEST_KEEP]:
        latest.pop(old, None)


# Real time: the answer path is rehearsed (Controller.rehearse) this long before the next measurement is
# due (the last one's arrival + a period): early enough to be done before it comes, late enough that the
# caches are still warm then. "HIL_REHEARSE_LEAD_US=0" switches it off (to measure what it brings).
REHEARSE_LEAD_S = float(os.environ.get("HIL_REHEARSE_LEAD_US", "400")) * 1e-6


def real_time(svc: Service, box: Mailbox, ctl: Controller, latest: dict) -> None:
    """The answers happen in the measurement callback (real_time_answer); this thread rehearses them."""
    if REHEARSE_LEAD_S <= 0:
        svc.stop.wait()
        return
    period_ns = int(round(svc.period_s * 1e9))
    lead_ns = int(REHEARSE_LEAD_S * 1e9)
    rehearsed = None  # the arrival (monotonic ns) the last rehearsal came after
    while not svc.stop.is_set():
        last = ctl.last_receive_ns
        if last is None or last == rehearsed:  # nothing new yet: look again in half a period
            if svc.stop.wait(svc.period_s / 2):
                return
            continue
        wait_s = (last + period_ns - lead_ns - time.monotonic_ns()) / 1e9
        if wait_s > 0 and svc.stop.wait(wait_s):
            return
        if ctl.last_receive_ns == last and wait_s > -lead_ns / 2e9:  # not in yet, and not too late to help
            try:
                ctl.rehearse()
            except Exception:  # a rehearsal is only an optimisation: never let it end the service
                log.exception("controller: rehearsal failed; answering without it from now on")
                svc.stop.wait()
                return
        rehearsed = last


if __name__ == "__main__":
    main_of(NAME, "crane controller (tool-point control with swing damping)", run)

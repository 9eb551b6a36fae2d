"""Plant adapter, simulated backend: `python -m services.plant_adapter [--backend sim] ...`.

The last line before the actuators. Each control period k (t = k dt) it senses the simulated
rig with the command currently on the valves (hil.sim.loop.sense_period), publishes
plant/measurement k, takes controller/command k through the arm state machine
(hil.safety.state_machine), publishes plant/state k (truth at t, u_applied) and advances the plant
over [t, t + dt] (hil.sim.loop.advance_plant): the same calls, in the same order, as `hil sim`.

Operator requests (arm, disarm, e-stop) come on the queryable ``hil/<session>/plant/arm``
(heave_hil.ArmRequest -> heave_hil.ArmReply) and take effect at the next period. The
controller's liveliness token is watched; its loss is a fault.

Lockstep: this service steps the session clock (hil.session.lockstep). Real-time: the wall clock
from --t0-ns; a command that misses its period is counted as a deadline miss, and the
staleness rule of the state machine applies on the plant's clock.

Every command that arrives reaches the period rule (hil.safety.command_rule), in arrival order: in
lockstep the first one naming a tick fills that tick's slot (a refused one is refused at that tick, the
tick does not wait for another), any other waits in `Plant.arrivals` for the next tick; in real time they
all wait there for the next boundary. None replaces another, so each refusal is counted.
"""
from __future__ import annotations

import math
import threading
import time
from typing import NamedTuple

import crane_controller  # noqa: F401  (the controller's package must import cleanly here too)
from hil.messages import codec
from hil.messages.heave_hil_pb2 import LoopTiming, PlatformState, Tick
from hil.plant import model as plant_model
from hil.plant.faults import sensor_fault_events
from hil.safety import state_machine as safety
from hil.safety.command_rule import decide_period
from hil.session.heartbeat import preparing
from hil.session.lockstep import (
    PHASE_ABORTED,
    PHASE_DONE,
    PHASE_START,
    TICK_STREAM,
    Interrupted,
    LockstepTimeout,
    Mailbox,
    TickJoin,
    tick_time_s,
)
from hil.sim.loop import (
    advance_plant,
    deck_truth_of_message,
    make_noise,
    sense_period,
    transport_delay_steps,
    warm_plant,
)
from hil.transport import keys
from services._shell import SeqTracker, Service, on_start
from services.plant_adapter import arm_query

NAME = "plant"
PLATFORM_STREAM = "platform/state"
DESCRIPTION = "plant adapter, simulated backend: the simulated rig in this process, with the arm state machine"
CONTROLLER = "controller"


class Arrival(NamedTuple):
    """A command as it arrived, until a period's rule takes it."""

    mseq: int  # the measurement_seq it answers (-1: undecodable)
    cmd: safety.CommandIn
    receive_ns: int  # when it arrived (real time: the valves switch to it from then)


class DecidedPeriod(NamedTuple):
    """What the state machine decided for period k, kept until its plant/state goes out."""

    k: int
    t: float
    platform: PlatformState  # platform state k
    state_before: plant_model.PlantState  # the plant at t
    previous_u: tuple[float, float, float]  # still on the valves during the transport delay
    out: safety.SafetyOutput  # the state machine's output for period k


class Plant:
    def __init__(self, svc: Service):
        self.svc = svc
        s = self.setup = svc.setup
        self.config = safety.config_for(s)
        self.safety = safety.INITIAL
        self.noise = make_noise(s)
        self.state = plant_model.initial_state(s.plant_packed, s.initial_q)
        self.delay_steps = transport_delay_steps(s)
        self.u_applied = safety.ZERO_U
        self.lhv_open = False
        node = svc.node
        self.meas_pub = svc.publisher_with_faults(
            node.publisher(node.key("measurement")), "plant/measurement")
        self.state_pub = node.publisher(node.key("state"))
        self.tick_pub = node.publisher(node.key(TICK_STREAM[1], TICK_STREAM[0]))
        self.viz_pub = node.publisher(node.key("crane", "viz"))
        self.viz_geometry = codec.crane_geometry(s.plant.rig)  # the true rig's: the one the truth's q moves
        self.lock = threading.Lock()
        self.operator: list[safety.OperatorRequest] = []
        # Commands not in a lockstep tick's slot (real time: every one), in arrival order, for the next period.
        self.arrivals: list[Arrival] = []
        self.arrived = threading.Condition(self.lock)  # real time: the loop waits for the answer to its measurement
        self.controller_alive = False
        self.epoch_ns = time.time_ns()
        self.tick_seq = 0
        self.last_meas = None  # real-time: the last measurement (limits are checked on it)

    # -- operator and liveliness (Zenoh threads) ----------------------------------------
    def on_arm(self, query) -> None:
        arm_query.answer_query(query, self, "the next plant period")

    def take_operator(self) -> safety.OperatorRequest | None:
        with self.lock:
            return self.operator.pop(0) if self.operator else None

    # -- commands (Zenoh threads put, the loop takes) ---------------------------------------
    def arrive(self, arrival: Arrival) -> None:
        with self.arrived:
            self.arrivals.append(arrival)
            self.arrived.notify_all()

    def take_arrivals(self) -> list[Arrival]:
        with self.lock:
            taken, self.arrivals = self.arrivals, []
        return taken

    def wait_answer(self, k: int, timeout_s: float) -> bool:
        """Real time: until a command naming measurement k is in (left for the next boundary), at most timeout_s."""
        with self.arrived:
            return self.arrived.wait_for(lambda: any(a.mseq == k for a in self.arrivals), timeout_s)

    # -- one period -------------------------------------------------------------------------
    def sense_and_publish(self, k: int, t: float, plat: PlatformState):
        meas = sense_period(self.setup, self.noise, t, self.state, self.u_applied, self.lhv_open,
                            plat.heave, plat.heave_accel, tuple(plat.leg_length), codec.deck_of(plat),
                            deck_truth_of_message(plat))
        self.meas_pub.put(codec.plant_measurement(self.svc.header(t, k, "plant/measurement"), meas, str(self.safety.arm)))
        for ev in sensor_fault_events(self.noise.faults, t):  # after the measurement: never in its way
            self.svc.event(ev.kind, ev.detail, t)
        return meas

    def apply(self, k: int, t: float, meas, plat: PlatformState, plat_next: PlatformState,
              command: safety.CommandIn | None, fault: str = "") -> None:
        """Safety, plant/state k, events, then the plant over [t, t + dt]."""
        period = self.decide(k, t, meas, plat, command, fault)
        self.publish_period(period)
        self.advance(period, plat_next)

    def decide(self, k: int, t: float, meas, plat: PlatformState, command: safety.CommandIn | None,
               fault: str = "") -> "DecidedPeriod":
        """The state machine's step for period k: what goes on the valves over [t, t + dt]."""
        with self.lock:
            alive = self.controller_alive
            others, self.arrivals = self.arrivals, []
        arrived = [*(a.cmd for a in others), *([command] if command is not None else [])]
        d = decide_period(self.config, self.safety, t, arrived, operator=self.take_operator(), controller_alive=alive,
                          joints=(meas.joint_angles_rad[0], meas.joint_angles_rad[1], meas.telescope_m),
                          pressures_Pa=meas.piston_pressure_Pa, fault=fault)
        self.safety, out = d.state, d.out
        if d.refused:
            self.svc.count("rejected_inputs", d.refused)
        previous_u = self.u_applied
        self.u_applied, self.lhv_open = out.u_applied, out.load_holding_open
        return DecidedPeriod(k, t, plat, self.state, previous_u, out)

    def publish_period(self, p: "DecidedPeriod") -> None:
        """plant/state k (truth at t, before the step), the crane's scene, the state machine's events."""
        plat, out = p.platform, p.out
        deck = codec.deck_of(plat)
        truth = plant_model.truth(self.setup.plant_packed, p.state_before, plat.heave, deck.angle_rad, deck.surge_m)
        self.state_pub.put(codec.plant_state(self.svc.header(p.t, p.k, "plant/state"), truth, out.u_applied,
                                             (plat.heave, plat.heave_rate, plat.heave_accel),
                                             str(out.arm_state), out.load_holding_open))
        if p.k % keys.VIZ_DECIMATION == 0:
            self.viz_pub.put(codec.crane_scene(self.epoch_ns + int(round(p.t * 1e9)), truth.q, *self.viz_geometry,
                                               deck_angle_rad=deck.angle_rad))
        for ev in out.events:
            self.svc.event(ev.kind, ev.detail, p.t)

    def advance(self, p: "DecidedPeriod", plat_next: PlatformState) -> None:
        """The plant over [t, t + dt] with the decided valve command (after the transport delay)."""
        self.state = advance_plant(self.setup, p.state_before, p.previous_u, p.out.u_applied,
                                   p.out.load_holding_open, p.platform.heave_accel, plat_next.heave_accel,
                                   self.delay_steps, codec.deck_of(p.platform), codec.deck_of(plat_next))

    def operator_only(self, t: float) -> None:
        """Apply queued operator requests between runs (no command, no plant step)."""
        with self.lock:
            alive = self.controller_alive
        op = self.take_operator()
        if op is None:
            return
        d = decide_period(self.config, self.safety, t, (), operator=op, controller_alive=alive)
        self.safety, out = d.state, d.out
        self.lhv_open = out.load_holding_open
        for ev in out.events:
            self.svc.event(ev.kind, ev.detail, t)

    def tick(self, phase: str, k: int, n: int, detail: str = "") -> None:
        t = tick_time_s(k, self.setup.control_dt_s)
        self.tick_pub.put(Tick(header=self.svc.header_msg(t, self.tick_seq, "lockstep/tick"), tick=k, ticks_total=n, phase=phase,
                               detail=detail).SerializeToString())
        self.tick_seq += 1


def run(svc: Service) -> None:
    node = svc.node
    box = Mailbox()
    svc.mailboxes.append(box)
    plant = Plant(svc)
    gaps = {"command": SeqTracker(), "platform": SeqTracker()}
    ticks = LockstepRun(svc, plant) if svc.time_mode == "lockstep" else None
    inputs = ticks.join if ticks is not None else box  # lockstep: a tick runs in the callback completing it
    platform_limits = svc.setup.envelope.limits()  # a platform/state beyond them is refused (codec.platform_in)

    def on_command(r) -> None:
        cmd, mseq = codec.command_in(r.payload)
        if mseq >= 0:
            svc.count("seq_gaps", gaps["command"].gaps(r.key, cmd.seq))
            if ticks is not None and ticks.join.put_new(("command", mseq), cmd, mseq):
                return  # its tick's slot: the tick runs with it (and refuses it at once if it must)
        plant.arrive(Arrival(mseq, cmd, r.receive_time_ns))  # the next period's rule takes it with the others

    def on_platform(r) -> None:
        try:
            msg = codec.platform_in(r.payload, PLATFORM_STREAM, platform_limits)
        except codec.BadInput as exc:  # never into the plant: the last good one stands, late is counted
            svc.refuse(PLATFORM_STREAM, str(exc))
            return
        svc.count("seq_gaps", gaps["platform"].gaps(msg.header.boot, msg.header.seq))
        inputs.put(("platform", msg.header.seq), msg)

    def on_tick(r) -> None:
        try:
            tick = codec.message_in(r.payload, "lockstep/tick", Tick)
        except codec.BadInput as exc:
            svc.refuse("lockstep/tick", str(exc))
            return
        if tick.phase == PHASE_START:
            box.put("start", tick)

    def on_join(_key: str) -> None:
        with plant.lock:
            plant.controller_alive = True
        if svc.time_mode == "real-time":  # a controller back after a cut: its commands reach the loop again
            box.clear_interrupt()

    def on_leave(_key: str) -> None:
        with plant.lock:
            plant.controller_alive = False
        box.interrupt("liveliness_lost")
        if ticks is not None:
            ticks.join.interrupt("liveliness_lost")

    # direct: lockstep's tick runs in the Zenoh thread that receives its last input (no thread hand-off)
    node.subscribe(node.key("command", CONTROLLER), on_command, direct=True)
    node.subscribe(node.key("state", "platform"), on_platform, direct=True)
    node.subscribe(node.key(TICK_STREAM[1], TICK_STREAM[0]), on_tick)
    if svc.time_mode == "real-time":
        node.subscribe(node.key("start", "runner"), lambda r: on_start(svc, r, lambda m: box.put("session_start", m)))
    node.queryable(node.key("arm"), plant.on_arm)
    node.liveliness_watch(keys.liveliness_key(svc.session, CONTROLLER), on_join, on_leave)
    with preparing(NAME, "compiling the plant's kernels"):  # lockstep too: a first call loading numba's cache
        warm_plant(svc.setup)  # (~1 s) would stall the first tick; compiling them (a cold cache) takes ~15-30 s
    svc.declare_ready()
    if svc.time_mode == "lockstep":
        lockstep(svc, box, ticks)
    else:
        real_time(svc, box, plant)


class LockstepRun:
    """The plant's side of a lockstep run: tick k runs when command k and platform k + 1 are in.

    It runs in the Zenoh callback that completes the tick, critical part first: the state
    machine's decision, the plant step and measurement k + 1 go out before plant/state k,
    the crane's scene and events (the same values as `hil sim`, only published later).
    """

    def __init__(self, svc: Service, plant: Plant):
        self.svc, self.plant = svc, plant
        self.dt = svc.setup.control_dt_s
        self.n = 0
        self.meas = None  # measurement k, as sensed
        self.plat: PlatformState | None = None  # platform state k
        self.join = TickJoin(lambda k: [("command", k), ("platform", k + 1)], self.on_ready)
        svc.mailboxes.append(self.join)

    def begin(self, n: int, plat0: PlatformState) -> None:
        """Measurement 0 out, then ticks 0 .. n-1 run as their inputs arrive."""
        self.n, self.plat = n, plat0
        self.svc.now_s = 0.0
        self.meas = self.plant.sense_and_publish(0, tick_time_s(0, self.dt), plat0)
        self.join.open(n)

    def on_ready(self, k: int, items: list) -> None:
        cmd, plat_next = items
        start = time.perf_counter()
        plant, t = self.plant, tick_time_s(k, self.dt)
        period = plant.decide(k, t, self.meas, self.plat, cmd)
        plant.advance(period, plat_next)
        if k + 1 < self.n:
            t_next = tick_time_s(k + 1, self.dt)
            self.svc.now_s = t_next
            self.meas = plant.sense_and_publish(k + 1, t_next, plat_next)
        self.plat = plat_next
        plant.publish_period(period)
        if k + 1 == self.n:
            plant.tick(PHASE_DONE, self.n, self.n)
        self.svc.record_loop(start, time.perf_counter() - start)

    def abort(self, detail: str, fault: str = "") -> None:
        """Stop the ticks; the period in progress ends in the state machine without a command."""
        k = self.join.close()
        if k >= self.n:
            return
        t = tick_time_s(k, self.dt)
        self.plant.apply(k, t, self.meas, self.plat, self.plat, None, fault=fault)
        self.plant.tick(PHASE_ABORTED, k, self.n, detail)


def lockstep(svc: Service, box: Mailbox, ticks: LockstepRun) -> None:
    """Wait for the start tick and platform 0, then supervise the ticks (they run in callbacks)."""
    plant, timeouts = ticks.plant, svc.timeouts
    start = None
    while not svc.stop.is_set() and start is None:
        plant.operator_only(0.0)
        try:
            (start,) = box.take(["start"], 0.05)
        except LockstepTimeout:
            continue
        except Interrupted:
            if svc.stop.is_set():
                return
            box.clear_interrupt()  # the controller left before the run: arm will be refused
    if start is None:
        return
    n = start.ticks_total
    plant.epoch_ns = start.header.publish_time_ns
    if not ticks.join.wait_for(("platform", 0), timeouts.plant_s):
        detail = f"no platform/state seq 0 within {timeouts.plant_s:.2f} s: platform not answering"
        svc.event("lockstep_timeout", detail, 0.0)
        plant.tick(PHASE_ABORTED, 0, n, detail)
        svc.stop.wait()
        return
    plant.operator_only(0.0)
    ticks.begin(n, ticks.join.pop(("platform", 0)))
    join = ticks.join
    while join.next_tick < n:
        try:
            join.wait_past(n - 1, min(timeouts.plant_s, 0.25))
        except LockstepTimeout as exc:
            if exc.waited_s < timeouts.plant_s:
                continue
            k = join.next_tick
            who = "platform" if ("platform", k + 1) in exc.missing else CONTROLLER
            stream = "platform/state" if who == "platform" else "controller/command"
            seq = k + 1 if who == "platform" else k
            t = tick_time_s(k, ticks.dt)
            detail = (f"lockstep timeout: no {stream} seq {seq} (tick {k}, t = {t:.3f} s) within "
                      f"{timeouts.plant_s:.2f} s: {who} not answering")
            svc.event("lockstep_timeout", detail, t)
            ticks.abort(detail, fault=detail)
            break
        except Interrupted as exc:
            k = join.next_tick
            detail = (f"shut down at tick {k}" if exc.reason == "shutdown"
                      else f"{exc.reason}: controller gone at tick {k} (t = {tick_time_s(k, ticks.dt):.3f} s)")
            ticks.abort(detail)
            break
    svc.stop.wait()


def wait_session_start(svc: Service, box: Mailbox, plant: Plant) -> tuple[int, int] | None:
    """Real-time: (t0_ns, periods) from --t0-ns, or from the runner's SessionStart; None on shutdown.

    Operator requests (the runner's arm) are applied while waiting, at session time 0.
    """
    n = int(round(svc.setup.scenario.duration_s / svc.setup.control_dt_s))
    if svc.args.t0_ns is not None:
        return svc.args.t0_ns, n
    while not svc.stop.is_set():
        plant.operator_only(0.0)
        try:
            (start,) = box.take(["session_start"], 0.02)
        except LockstepTimeout:
            continue
        except Interrupted:
            box.clear_interrupt()
            continue
        return start.t0_ns, int(start.periods_total) or n
    return None


class PeriodRest(NamedTuple):
    """Real-time period k after its measurement went out: what `RealTimePlant.finish` publishes."""

    k: int
    t: float
    platform: PlatformState
    tilt: plant_model.DeckMotion
    out: safety.SafetyOutput
    events: list
    answer_ns: int  # when the answer to measurement k - 1 arrived (0: none before boundary k)
    received: int  # decodable commands taken at boundary k
    wake_late_s: float


# Real time: plant/state k and the rest wait for the answer to measurement k (at most this long), so that
# the router, the recorder and this process's sends do not compete with the measurement -> command exchange.
ANSWER_WAIT_S = 0.001
ANSWER_WAIT_PERIODS = 0.25  # ... and never more than this share of a period


PLATFORM_HOLD_SAID_S = 0.5  # a platform pause this long is news to the operator (its end is said)


class RealTimePlant:
    """The simulated rig on the wall clock: one boundary per control period, t_k = t0 + k dt.

    At boundary k the plant is integrated over [t_(k-1), t_k] (2 kHz RK4 steps) with the valves
    as they really were: the previous command until the newest command arrived (its receive time,
    rounded up to a plant step), that command after. The arm state machine runs at t_k on the
    plant's clock (a command is stale when its header t is more than N periods before t_k), then
    plant/measurement k (at t_k, with the command in effect at t_k) goes out; plant/state k, the scene,
    the events and plant/timing k (was measurement k-1 answered before t_k? else a deadline miss)
    follow once measurement k is answered, or ANSWER_WAIT_S after it: off the exchange's way.
    """

    def __init__(self, svc: Service, plant: Plant, t0_ns: int):
        self.svc, self.plant, self.t0_ns = svc, plant, t0_ns
        s = svc.setup
        self.dt_s, self.plant_dt_s, self.substeps = s.control_dt_s, s.plant_dt_s, s.rig.timing.substeps
        self.timing_pub = svc.node.publisher(svc.node.key("timing"))
        self.platforms: dict[int, PlatformState] = {}  # by period index round(header.t / dt)
        self.meas_publish_ns: dict[int, int] = {}
        self.misses = 0
        self.platform_late = 0
        self.platform_warn_after_s = 0.0
        self.last_platform: PlatformState | None = None
        self.platform_hold: tuple[float, int] | None = None  # (first t, platform_late before) while holding
        self.stall: tuple[float, float, int] | None = None  # (first t, worst lateness s, periods) of a loop stall

    def wall_ns(self, k: int) -> int:
        return self.t0_ns + int(round(k * self.dt_s * 1e9))

    def platform_for(self, k: int, box: Mailbox) -> PlatformState | None:
        try:
            for _seq, msg in box.take_any("platform", 0.0):
                self.platforms[int(round(msg.header.t / self.dt_s))] = msg
        except (LockstepTimeout, Interrupted):
            pass
        for old in sorted(i for i in self.platforms if i < k):
            self.last_platform = self.platforms.pop(old)
        plat = self.platforms.get(k)
        if plat is not None and self.platform_hold is not None:
            self._platform_back(k)
        if plat is None and self.last_platform is not None:
            self.platform_hold = self.platform_hold or (tick_time_s(k, self.dt_s), self.platform_late)
            plat = self.last_platform
            self.platform_late += 1
            self.svc.count("seq_gaps")
            t = tick_time_s(k, self.dt_s)
            if k > 1 and t >= self.platform_warn_after_s:  # one event per 5 s at most: telemetry must not flood
                self.platform_warn_after_s = t + 5.0
                self.svc.event("info", f"platform/state for t = {t:.3f} s late or missing: holding the last one "
                                       f"(t = {plat.header.t:.3f} s); {self.platform_late} periods so far", t)
        return plat

    def _platform_back(self, k: int) -> None:
        """The end of a hold: said when it lasted PLATFORM_HOLD_SAID_S or more (shorter ones, a busy host's, are
        counted in seq_gaps only: one line each would flood the events)."""
        (from_t, late_before), self.platform_hold = self.platform_hold, None
        periods = self.platform_late - late_before
        if periods * self.dt_s >= PLATFORM_HOLD_SAID_S:
            t = tick_time_s(k, self.dt_s)
            self.svc.event("info", f"platform/state back at t = {t:.3f} s: the last one was held for {periods} "
                                   f"periods from t = {from_t:.3f} s", t)

    def boundary(self, k: int, plat: PlatformState, plat_prev: PlatformState | None, cmds: list[Arrival],
                 wake_late_s: float) -> "PeriodRest":
        """Period k up to plant/measurement k, with the commands that arrived since boundary k - 1; the rest
        goes out with `finish` (once the answer is in)."""
        plant, svc, cfg = self.plant, self.svc, self.plant.config
        t = tick_time_s(k, self.dt_s)
        svc.now_s = t
        with plant.lock:
            alive = plant.controller_alive
        joints = pressures = None
        if k > 0:
            last = plant.last_meas
            joints = (last.joint_angles_rad[0], last.joint_angles_rad[1], last.telescope_m)
            pressures = last.piston_pressure_Pa
        u_before, lhv_before = plant.u_applied, plant.lhv_open
        d = decide_period(cfg, plant.safety, t, [a.cmd for a in cmds],
                          operator=plant.take_operator(), controller_alive=alive, joints=joints, pressures_Pa=pressures)
        plant.safety, out = d.state, d.out
        events = list(out.events)
        newest = cmds[d.applied] if d.applied >= 0 else None
        # The answer to measurement k - 1 (plant/timing k): the first that arrived and was not refused.
        refused = set(d.refused_at)
        answer_ns = next((a.receive_ns for i, a in enumerate(cmds) if a.mseq == k - 1 and i not in refused), 0)
        if d.refused:
            svc.count("rejected_inputs", d.refused)
        plant.u_applied, plant.lhv_open = out.u_applied, out.load_holding_open
        if k > 0:
            # The valves over [t_(k-1), t_k]: u_before until the newest command arrived, then the new value.
            switch = self.substeps
            if newest is not None and out.u_applied != u_before:
                offset_ns = newest.receive_ns - self.wall_ns(k - 1)
                switch = min(self.substeps, max(0, math.ceil(offset_ns / 1e9 / self.plant_dt_s)))
            first = plat_prev if plat_prev is not None else plat
            plant.state = advance_plant(self.svc.setup, plant.state, u_before, plant.u_applied,
                                        lhv_before if switch == self.substeps else plant.lhv_open,
                                        first.heave_accel, plat.heave_accel, switch, codec.deck_of(first), codec.deck_of(plat))
        tilt = codec.deck_of(plat)
        meas = sense_period(svc.setup, plant.noise, t, plant.state, plant.u_applied, plant.lhv_open,
                            plat.heave, plat.heave_accel, tuple(plat.leg_length), tilt, deck_truth_of_message(plat))
        publish_ns = time.time_ns()
        plant.meas_pub.put(codec.plant_measurement(codec.header(t, k, svc.boot, publish_ns, "plant/measurement"), meas, str(plant.safety.arm)))
        self.meas_publish_ns[k] = publish_ns  # the controller's answer is timed from here
        plant.last_meas = meas
        events.extend(sensor_fault_events(plant.noise.faults, t))  # published with the period's other events
        received = sum(1 for a in cmds if a.mseq >= 0)
        return PeriodRest(k, t, plat, tilt, out, events, answer_ns, received, wake_late_s)

    def finish(self, rest: "PeriodRest") -> None:
        """What period k publishes besides its measurement: plant/state k, the scene, events, plant/timing k."""
        plant, svc = self.plant, self.svc
        k, t, plat, tilt, out, events, answer_ns, received, wake_late_s = rest
        truth = plant_model.truth(svc.setup.plant_packed, plant.state, plat.heave, tilt.angle_rad, tilt.surge_m)
        plant.state_pub.put(codec.plant_state(svc.header(t, k, "plant/state"), truth, plant.u_applied,
                                              (plat.heave, plat.heave_rate, plat.heave_accel),
                                              str(out.arm_state), out.load_holding_open))
        if k % keys.VIZ_DECIMATION == 0:
            plant.viz_pub.put(codec.crane_scene(self.t0_ns + int(round(t * 1e9)), truth.q, *plant.viz_geometry,
                                                deck_angle_rad=tilt.angle_rad))
        for ev in events:
            svc.event(ev.kind, ev.detail, t)
        if k > 0:
            self.account(k, answer_ns, received, wake_late_s)

    def began_late(self, wake_late_s: float) -> bool:
        """A period that began more than the deadman's periods late: the loop itself stalled (a missed deadline)."""
        return wake_late_s > self.plant.config.stale_after_s

    def note_lateness(self, k: int, wake_late_s: float) -> None:
        """One deadline_missed event per stall of the loop itself (woke later than the deadman's periods),
        said once it has caught up: the commands stay fresh in session time, so no other rule sees it."""
        limit_s = self.plant.config.stale_after_s
        t = tick_time_s(k, self.dt_s)
        if self.began_late(wake_late_s):
            start_t, worst_s, periods = self.stall or (t, 0.0, 0)
            self.stall = (start_t, max(worst_s, wake_late_s), periods + 1)
        elif self.stall is not None:
            start_t, worst_s, periods = self.stall
            self.stall = None
            self.svc.event("deadline_missed", f"the plant's loop stalled: period t = {start_t:.3f} s began "
                                              f"{worst_s:.3f} s late (> {limit_s:.3f} s); {periods} periods ran "
                                              f"late, caught up at t = {t:.3f} s (the simulated rig froze with it)", t)

    def account(self, k: int, answer_ns: int, received: int, wake_late_s: float) -> None:
        """plant/timing k: was measurement k-1 answered (answer_ns: its arrival, 0: not) before period k began,
        and did k begin on time (within the deadman's periods)?"""
        missed = not answer_ns or self.began_late(wake_late_s)
        if missed:
            self.misses += 1
        sent_ns = self.meas_publish_ns.pop(k - 1, 0)
        for old in [i for i in self.meas_publish_ns if i < k - 8]:
            del self.meas_publish_ns[old]
        msg = LoopTiming(header=self.svc.header_msg(tick_time_s(k, self.dt_s), k, "plant/timing"), measurement_seq=k - 1,
                         measurement_publish_ns=sent_ns, command_receive_ns=answer_ns,
                         deadline_missed=missed, commands_received=received, wake_late_s=wake_late_s)
        self.timing_pub.put(msg.SerializeToString())


def real_time(svc: Service, box: Mailbox, plant: Plant) -> None:
    """Wall-clock loop from the session start the runner hands out (see RealTimePlant)."""
    started = wait_session_start(svc, box, plant)
    if started is None:
        return
    t0_ns, n = started
    plant.epoch_ns = t0_ns
    rt = RealTimePlant(svc, plant, t0_ns)
    dt = svc.setup.control_dt_s
    plat_prev = None
    k = 0
    while not svc.stop.is_set() and k < n:
        due_ns = rt.wall_ns(k)
        wait_s = (due_ns - time.time_ns()) / 1e9
        if wait_s > 0 and svc.stop.wait(wait_s):
            break
        start = time.perf_counter()
        wake_late_s = (time.time_ns() - due_ns) / 1e9
        plat = rt.platform_for(k, box)
        if plat is None:
            if (time.time_ns() - t0_ns) / 1e9 > 1.0:
                detail = "no platform/state within 1 s of the session start: platform not running"
                svc.event("info", detail, 0.0)
                plant.tick(PHASE_ABORTED, k, n, detail)
                break
            svc.stop.wait(0.001)  # the platform's first state is due a period before t0
            continue
        rt.note_lateness(k, wake_late_s)
        cmds = plant.take_arrivals()  # after the platform's wait above: a period that does not run loses none
        rest = rt.boundary(k, plat, plat_prev, cmds, wake_late_s)
        exec_s = time.perf_counter() - start
        plant.wait_answer(k, min(ANSWER_WAIT_S, ANSWER_WAIT_PERIODS * dt))  # the answer first (see ANSWER_WAIT_S)
        finish_start = time.perf_counter()
        rt.finish(rest)
        plat_prev = plat
        exec_s += time.perf_counter() - finish_start  # loop time without the wait
        svc.record_loop(start, exec_s, dt)
        k += 1
    else:
        plant.tick(PHASE_DONE, k, n, f"{rt.misses} deadline misses in {max(0, k - 1)} periods")
    svc.stop.wait()


"""The plant adapter's hardware backend: the rig over MAVLink 2 (docs/rig-interface.md).

    python -m services.plant_adapter --backend mavlink --rig udp:HOST:PORT --time-mode real-time ...

The same arm state machine (hil.safety.state_machine) and the same plant/measurement as the simulated
backend; plant/state (ground truth) only from a rig that sends RIG_TRUTH (the emulator does, a
real rig has none), recorded for review and never used by the loop. Each rig sample becomes measurement k
(session time via TIMESYNC); each command of the armed controller (the boot the first command after the
arm latched, hil.safety.state_machine) that passes the checks while ARMED goes to the rig at once as
SET_ACTUATOR_CONTROL_TARGET (the first, which latches, at the next rig sample), and every rig period
without one gets the held command,
so the rig's deadman sees a 200 Hz stream. Arm/disarm/e-stop are acknowledged COMMAND_LONGs. A
sensor or HEARTBEAT timeout, an unacknowledged arm, or the rig going SAFE by itself puts the adapter
SAFE with an event. Lockstep is refused: a physical rig cannot wait for a session clock.
"""
from __future__ import annotations

import argparse
import sys
import threading
import time

from hil.mavlink import ids
from hil.mavlink.dialect import parse_signing_key
from hil.mavlink.link import Acked, Fault, LinkConfig, RigLink, RigStatus, Sample
from hil.mavlink.peer import ClockOffset
from hil.mavlink.watchdog import ValveState
from hil.messages import codec
from hil.messages.heave_hil_pb2 import LoopTiming
from hil.safety import state_machine as safety
from hil.safety.command_rule import decide_period
from hil.safety.hardware import check_time_mode
from hil.session.lockstep import PHASE_DONE, TICK_STREAM, tick_time_s
from hil.transport import keys
from services.plant_adapter import arm_query

NAME = "plant"
CONTROLLER = "controller"
CLOCK_EVENT_PERIOD_S = 10.0


DESCRIPTION = "plant adapter, hardware backend: the rig over MAVLink 2"


def add_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rig", default=None, metavar="udp:HOST:PORT",
                   help="the rig's MAVLink endpoint (udp:HOST:PORT, or a serial device[,baud])")
    p.add_argument("--signing-key", default=None, metavar="HEX", help="MAVLink 2 signing key (64 hex digits)")
    p.add_argument("--sensor-timeout-s", type=float, default=0.020, help="no rig sample for this long: SAFE")
    p.add_argument("--heartbeat-timeout-s", type=float, default=3.0, help="no rig HEARTBEAT for this long: SAFE")
    p.add_argument("--rig-wait-s", type=float, default=15.0, help="give up when no rig sample arrives within this")


def validate(args: argparse.Namespace) -> None:
    """Before anything opens: real time only, a rig to talk to, a well-formed signing key."""
    check_time_mode(args.time_mode)
    if not args.rig:
        raise ValueError("--backend mavlink needs --rig udp:HOST:PORT (the rig's MAVLink endpoint)")
    parse_signing_key(args.signing_key)


class MavlinkPlant:
    def __init__(self, svc, key: bytes | None):
        self.svc = svc
        s = svc.setup
        a = svc.args
        self.config = safety.config_for(s)
        self.safety = safety.INITIAL
        self.lock = threading.Lock()
        self.operator: list[safety.OperatorRequest] = []
        self.commands: list[safety.CommandIn] = []  # every command since the last step, in arrival order
        self.controller_alive = False
        self.link = RigLink(a.rig, LinkConfig(s.rig.sensors.encoder_counts_per_rev, a.sensor_timeout_s,
                                              a.heartbeat_timeout_s), signing_key=key)
        self.forwarded = False  # a command went to the rig since the last rig sample
        self.u_held = safety.ZERO_U
        self.rig_armed = False  # the rig acknowledged our arm
        self.faults: list[str] = []
        node = svc.node
        self.meas_pub = node.publisher(node.key("measurement"))
        self.state_pub = node.publisher(node.key("state"))
        self.timing_pub = node.publisher(node.key("timing"))
        self.meas_publish_ns: dict[int, int] = {}  # k -> when measurement k went out (our clock)
        self.answer_ns: dict[int, int] = {}  # measurement_seq -> when its command arrived (our clock)
        self.commands_since_sample = 0
        self.misses = 0
        self.viz_pub = node.publisher(node.key("crane", "viz"))
        self.viz_geometry = codec.crane_geometry(s.rig)  # the deck's pitch is not drawn here: the rig reports none
        self.tick_pub = node.publisher(node.key(TICK_STREAM[1], TICK_STREAM[0]))
        self.t0_ns: int | None = None
        self.n = int(round(s.scenario.duration_s / s.control_dt_s))
        self.k = 0
        self.next_clock_event_s = 0.0

    # -- Zenoh callbacks ---------------------------------------------------------------
    def on_command(self, r) -> None:
        cmd, mseq = codec.command_in(r.payload)
        received_ns = time.time_ns()
        refused = safety.check_command(self.config, cmd)
        with self.lock:
            refused = refused or safety.check_not_ahead(self.config, cmd, self.svc.now_s)  # never forwarded at once
            self.commands.append(cmd)
            self.commands_since_sample += 1
            latch = self.safety.controller_boot
            ours = not refused and latch is not None and cmd.boot == latch  # the armed controller's, acceptable
            if mseq >= 0 and (ours or not refused and latch is None):  # only its controller answers a measurement
                self.answer_ns.setdefault(mseq, received_ns)
            armed = self.safety.arm is safety.ArmState.ARMED
            fresh = self.svc.now_s - cmd.t_s <= self.config.stale_after_s if cmd.t_s == cmd.t_s else False
        # At once only from the latched controller: the first command after an arm waits for the next rig sample,
        # whose period rule latches its boot (or refuses commands of several), then goes out as the held command.
        if armed and fresh and ours:
            self.link.send_valves(cmd.u)  # at once: the rig applies it from its arrival
            self.forwarded = True
            self.u_held = tuple(float(v) for v in cmd.u)

    def on_arm(self, query) -> None:
        arm_query.answer_query(query, self, "the next rig sample")

    def set_alive(self, alive: bool) -> None:
        with self.lock:
            self.controller_alive = alive

    # -- the loop ------------------------------------------------------------------------
    def session_t(self, local_ns: int) -> float:
        return (local_ns - self.t0_ns) / 1e9 if self.t0_ns is not None else 0.0

    def step_safety(self, now_s: float, meas=None, fault: str = "") -> None:
        with self.lock:
            cmds, self.commands = self.commands, []
            op = self.operator.pop(0) if self.operator else None
            alive = self.controller_alive
        before = self.safety.arm
        joints = (meas.joint_angles_rad[0], meas.joint_angles_rad[1], meas.telescope_m) if meas is not None else None
        latched_before = self.safety.controller_boot
        with self.lock:
            d = decide_period(self.config, self.safety, now_s, cmds, operator=op, controller_alive=alive,
                              joints=joints, pressures_Pa=meas.piston_pressure_Pa if meas is not None else None,
                              fault=fault)
            self.safety = d.state
        if latched_before is None and d.state.controller_boot is not None and d.out.arm_state is safety.ArmState.ARMED:
            self.u_held = d.out.u_applied  # the command that latched was held back by on_command: it goes out now
        for ev in d.out.events:
            self.svc.event(ev.kind, ev.detail, now_s)
        if d.refused:
            self.svc.count("rejected_inputs", d.refused)
        after = self.safety.arm
        if after is not before:
            if after is safety.ArmState.ARMED:
                self.rig_armed = False
                self.link.arm()
            else:
                self.link.disarm(estop=op is safety.OperatorRequest.ESTOP)
                self.link.send_valves(safety.ZERO_U)
                self.u_held = safety.ZERO_U
        if after is not safety.ArmState.ARMED:
            self.u_held = safety.ZERO_U

    def on_sample(self, sample: Sample) -> None:
        started = self.t0_ns is not None and sample.local_time_ns >= self.t0_ns
        t = self.session_t(sample.local_time_ns) if started else 0.0
        meas = sample.measurement._replace(t_s=t)
        if started and self.k < self.n:
            self.svc.now_s = t
            publish_ns = time.time_ns()
            hdr = codec.header(t, self.k, self.svc.boot, publish_ns, "plant/measurement")
            self.meas_pub.put(codec.plant_measurement(hdr, meas, str(self.safety.arm)))
            self.meas_publish_ns[self.k] = publish_ns
            if self.k > 0:
                self.account(self.k, t, (publish_ns - sample.local_time_ns) / 1e9)
            if sample.truth is not None:
                self.publish_truth(self.k, t, sample.truth)
            if self.k == 0 and self.link.offset is not None:  # the estimate so far, inside the recording
                self.svc.event("clock_offset", "at session start: " + self.offset_text(self.link.offset), t)
            self.k += 1
            if self.k == self.n:
                if self.link.offset is not None:  # before the done tick: the runner stops the recorder after it
                    self.svc.event("clock_offset", "at session end: " + self.offset_text(self.link.offset), t)
                self.tick(PHASE_DONE, self.n, f"{self.n} rig samples published; {self.misses} deadline misses in "
                                              f"{self.n - 1} periods")
                self.svc.event("info", f"session over after {self.n} rig samples: disarming the rig", t)
                with self.lock:  # nothing commands the crane any more
                    self.operator.append(safety.OperatorRequest.DISARM)
        elif started:
            return  # after the session: the rig stays disarmed, no more safety steps or valve stream
        self.step_safety(t if started else 0.0, meas)
        if not self.forwarded:  # the stream the rig's deadman watches: the held command every rig period
            self.link.send_valves(self.u_held)
        self.forwarded = False

    def account(self, k: int, t: float, late_s: float) -> None:
        """plant/timing k: was measurement k-1 answered before rig sample k was handled? (as the sim backend)"""
        with self.lock:
            answer_ns = self.answer_ns.pop(k - 1, 0)
            received, self.commands_since_sample = self.commands_since_sample, 0
            for old in [i for i in self.answer_ns if i < k - 8]:
                del self.answer_ns[old]
        missed = answer_ns == 0
        self.misses += missed
        sent_ns = self.meas_publish_ns.pop(k - 1, 0)
        msg = LoopTiming(header=self.svc.header_msg(t, k, "plant/timing"), measurement_seq=k - 1, measurement_publish_ns=sent_ns,
                         command_receive_ns=answer_ns, deadline_missed=missed, commands_received=received,
                         wake_late_s=late_s)  # late_s: rig sample time -> handled here (transit + our delay)
        self.timing_pub.put(msg.SerializeToString())

    def publish_truth(self, k: int, t: float, rt) -> None:
        """plant/state k from the rig's RIG_TRUTH: after the measurement, off the control path."""
        arm = str(self.safety.arm)
        self.state_pub.put(codec.plant_state(codec.header(t, k, self.svc.boot, time.time_ns(), "plant/state"), rt.truth,
                                             rt.valve_applied, rt.heave, arm, rt.load_holding_open))
        if k % keys.VIZ_DECIMATION == 0:
            self.viz_pub.put(codec.crane_scene((self.t0_ns or 0) + int(round(t * 1e9)), rt.truth.q, *self.viz_geometry))

    def on_status(self, st: RigStatus) -> None:
        if self.safety.arm is safety.ArmState.ARMED and self.rig_armed and st.valve_state is not ValveState.ARMED:
            self.rig_armed = False
            detail = f"the rig left ARMED by itself: {st.valve_state.name}, reason {st.safe_reason} (1 = deadman)"
            self.svc.event("info", detail, self.svc.now_s)
            self.step_safety(self.svc.now_s, fault=f"rig: {detail}")

    def on_fault(self, f: Fault) -> None:
        kind = "liveliness_lost" if f.kind in ("heartbeat_timeout", "sensor_timeout") else "info"
        self.svc.event(kind, f"rig link: {f.kind}: {f.detail}", self.svc.now_s)
        if self.k < self.n:  # after the session the rig is disarmed already
            self.step_safety(self.svc.now_s, fault=f"rig link {f.kind}: {f.detail}")

    def on_offset(self, off: ClockOffset) -> None:
        now = time.monotonic()
        if off.samples == 1 or now >= self.next_clock_event_s:
            self.next_clock_event_s = now + CLOCK_EVENT_PERIOD_S
            self.svc.event("clock_offset", self.offset_text(off), self.svc.now_s)

    @staticmethod
    def offset_text(off: ClockOffset) -> str:
        return (f"rig TIMESYNC: offset (rig - adapter) {off.offset_ns / 1e6:.3f} ms, round trip {off.rtt_ns / 1e6:.3f} ms "
                f"(median {off.rtt_median_ns / 1e6:.3f} ms of the last 16), {off.samples} exchanges")

    def handle(self, items) -> None:
        for item in items:
            if isinstance(item, Sample):
                self.on_sample(item)
            elif isinstance(item, RigStatus):
                self.on_status(item)
            elif isinstance(item, Fault):
                self.on_fault(item)
            elif isinstance(item, ClockOffset):
                self.on_offset(item)
            elif isinstance(item, Acked):
                if item.command == ids.MAV_CMD_COMPONENT_ARM_DISARM and item.accepted:
                    self.rig_armed = self.safety.arm is safety.ArmState.ARMED
                elif not item.accepted:
                    self.on_fault(Fault("no_ack", f"rig refused command {item.command}: {item.detail}"))

    def tick(self, phase: str, k: int, detail: str = "") -> None:
        from hil.messages.heave_hil_pb2 import Tick

        t = tick_time_s(k, self.svc.setup.control_dt_s)
        self.tick_pub.put(Tick(header=self.svc.header_msg(t, 0, "lockstep/tick"), tick=k, ticks_total=self.n, phase=phase,
                               detail=detail).SerializeToString())


def run(svc) -> None:
    from hil.messages.heave_hil_pb2 import SessionStart

    key = parse_signing_key(svc.args.signing_key)
    plant = MavlinkPlant(svc, key)
    node = svc.node
    node.subscribe(node.key("command", CONTROLLER), plant.on_command)

    def on_start(r) -> None:
        try:
            plant.t0_ns = codec.message_in(r.payload, "runner/start", SessionStart).t0_ns
        except codec.BadInput as exc:
            svc.refuse("runner/start", str(exc))

    node.subscribe(node.key("start", "runner"), on_start)
    node.queryable(node.key("arm"), plant.on_arm)
    node.liveliness_watch(keys.liveliness_key(svc.session, CONTROLLER), lambda _k: plant.set_alive(True),
                          lambda _k: plant.set_alive(False))
    if svc.args.t0_ns is not None:
        plant.t0_ns = svc.args.t0_ns
    link = plant.link
    deadline = time.monotonic() + svc.args.rig_wait_s
    while link.stats.samples == 0 and not svc.stop.is_set():  # the rig first: ready means the link is up
        if time.monotonic() > deadline:
            print(f"plant: no rig sample from {svc.args.rig} within {svc.args.rig_wait_s:.1f} s", file=sys.stderr)
            raise SystemExit(1)
        plant.handle(link.poll(0.01))
    svc.declare_ready()
    svc.event("info", f"hardware backend: MAVLink 2 rig at {svc.args.rig}, signing {'on' if key else 'off'}, "
                      f"rig ground truth (RIG_TRUTH) {'received' if link.stats.truth_samples else 'absent'}")
    while not svc.stop.is_set():
        plant.handle(link.poll(0.002))
    if link.offset is not None:
        svc.event("clock_offset", "at stop: " + plant.offset_text(link.offset), svc.now_s)
    link.send_valves(safety.ZERO_U)
    link.disarm()
    link.close()

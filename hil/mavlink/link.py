"""The adapter's side of the rig link (MAVLink only, no Zenoh): the hardware backend's I/O layer.

`RigLink.poll(timeout_s)` reads what the rig sent and returns what happened, in named values:
a complete sensor sample (already converted from NED to our frames: the one place it happens, via
hil.mavlink.frames), the rig's status, acknowledgements, clock-offset estimates, and link faults
(sensor timeout, HEARTBEAT timeout, an unacknowledged arm). A sample carries the rig's RIG_TRUTH
when it sends one (the emulator), for the recording only. It also sends our HEARTBEAT and TIMESYNC
requests on schedule. Sends are thread-safe (Zenoh callbacks forward commands at once).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

from hil.mavlink import frames, ids
from hil.mavlink.peer import MavlinkPeer
from hil.mavlink.watchdog import ValveState
from hil.plant.model import PlantTruth
from hil.plant.mru import NAN_READING
from hil.plant.sensors import Measurement


def mru_of(msg, time_usec: int) -> tuple[float, ...]:
    """A RIG_MRU of this sample as the measurement's MRU reading (NaN when the sample has none)."""
    if msg is None or msg.time_usec != time_usec:
        return NAN_READING
    return (msg.surge_m, msg.heave_m, msg.pitch_rad, msg.surge_rate_mps, msg.heave_rate_mps, msg.pitch_rate_radps)


class RigTruth(NamedTuple):
    """RIG_TRUTH: the emulator's ground truth of a sample (validation only, never a control input)."""

    truth: PlantTruth
    heave: tuple[float, float, float]  # m, m/s, m/s^2 (up)
    valve_applied: tuple[float, float, float]
    load_holding_open: bool


class Sample(NamedTuple):
    rig_time_ns: int  # sample time, rig clock
    local_time_ns: int  # the same instant on our Unix clock (TIMESYNC; arrival time until the first estimate)
    measurement: Measurement  # t_s left 0: the backend stamps session time
    seq: int  # rig sample_seq
    truth: RigTruth | None = None  # only from a rig that sends RIG_TRUTH (the emulator)


class RigStatus(NamedTuple):
    valve_state: ValveState
    safe_reason: int
    load_holding_open: bool
    valve_applied: tuple[float, float, float]
    commands_applied: int
    commands_refused: int
    deadman_trips: int


class Fault(NamedTuple):
    kind: str  # "sensor_timeout" | "heartbeat_timeout" | "no_ack" | "rig_safe"
    detail: str


class Acked(NamedTuple):
    command: int
    accepted: bool
    detail: str


@dataclass
class LinkConfig:
    counts_per_rev: int  # the joint encoders' (rig file [sensors])
    sensor_timeout_s: float = 0.020  # no complete sample for this long: fault
    heartbeat_timeout_s: float = 3.0  # no rig HEARTBEAT for this long: fault
    heartbeat_period_s: float = 1.0
    timesync_period_s: float = 1.0
    ack_timeout_s: float = 0.2
    ack_retries: int = 3


@dataclass
class _Pending:
    command: int
    params: tuple[float, ...]
    sent_s: float
    tries: int = 1


@dataclass
class LinkStats:
    samples: int = 0
    incomplete_samples: int = 0
    commands_sent: int = 0
    truth_samples: int = 0
    rtts_ns: list[int] = field(default_factory=list)


class RigLink(MavlinkPeer):
    def __init__(self, url: str, config: LinkConfig, signing_key: bytes | None = None, clock=time.monotonic):
        super().__init__(url, source_system=ids.ADAPTER_SYSID, source_component=ids.ADAPTER_COMPID,
                         link_id=ids.ADAPTER_LINK_ID, signing_key=signing_key,
                         heartbeat_period_s=config.heartbeat_period_s, timesync_period_s=config.timesync_period_s,
                         clock=clock)
        self.config = config
        self.stats = LinkStats()
        self.counts_per_rad = config.counts_per_rev / (2.0 * math.pi)
        self.last_sample_s: float | None = None
        self.last_heartbeat_s: float | None = None
        self.sync.rtts_ns = self.stats.rtts_ns
        self._imu = None
        self._legs = None
        self._truth = None
        self._mru = None
        self.pending: dict[int, _Pending] = {}
        self.rig_status: RigStatus | None = None
        self.faulted: set[str] = set()  # latched until the condition clears

    # -- sending (any thread) ------------------------------------------------------------
    def send_valves(self, u: tuple[float, float, float]) -> None:
        controls = [float(u[0]), float(u[1]), float(u[2]), 0.0, 0.0, 0.0, 0.0, 0.0]
        with self.send_lock:
            self.mav.set_actuator_control_target_send(time.time_ns() // 1000, 0, ids.RIG_SYSID, ids.RIG_COMPID, controls)
        self.stats.commands_sent += 1

    def command(self, command: int, *params: float) -> None:
        """An acknowledged COMMAND_LONG (retried until COMMAND_ACK, else a `no_ack` fault)."""
        p = (list(params) + [0.0] * 7)[:7]
        with self.send_lock:
            self.mav.command_long_send(ids.RIG_SYSID, ids.RIG_COMPID, command, 0, *p)
        self.pending[command] = _Pending(command, tuple(p), self.clock())

    def arm(self) -> None:
        self.command(ids.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    def disarm(self, estop: bool = False) -> None:
        self.command(ids.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, ids.ESTOP_MAGIC if estop else 0.0)

    # -- receiving (one thread) ----------------------------------------------------------
    def _handle(self, msg):
        kind = msg.get_type()
        if msg.get_srcSystem() != ids.RIG_SYSID:
            return None  # a watcher on the same link
        if kind == "HIGHRES_IMU":
            self._imu = msg
        elif kind == "RIG_PLATFORM_LEGS":
            self._legs = msg
        elif kind == "RIG_TRUTH":
            self._truth = msg
        elif kind == "RIG_MRU":
            self._mru = msg
        elif kind == "RIG_JOINT_SENSORS":
            return self._sample(msg)
        elif kind == "HEARTBEAT":
            self.last_heartbeat_s = self.clock()
            self.faulted.discard("heartbeat_timeout")
        elif kind == "RIG_STATUS":
            self.rig_status = RigStatus(ValveState(msg.valve_state), msg.safe_reason, bool(msg.load_holding_open),
                                        tuple(msg.valve_applied), msg.commands_applied, msg.commands_refused,
                                        msg.deadman_trips)
            return self.rig_status
        elif kind == "COMMAND_ACK":
            pending = self.pending.pop(msg.command, None)
            if pending is not None:
                ok = msg.result == self.mod.MAV_RESULT_ACCEPTED
                return Acked(msg.command, ok, f"result {msg.result}")
        elif kind == "TIMESYNC" and msg.tc1 != 0:
            return self._timesync(msg)
        return None

    def _sample(self, joints) -> Sample | None:
        imu, legs = self._imu, self._legs
        if imu is None or legs is None or imu.time_usec != joints.time_usec or legs.time_usec != joints.time_usec:
            self.stats.incomplete_samples += 1
            return None
        now_s = self.clock()
        self.last_sample_s = now_s
        self.faulted.discard("sensor_timeout")
        self.stats.samples += 1
        pend = frames.imu_from_frd(frames.ImuFrd(imu.xacc, imu.yacc, imu.zacc, imu.xgyro, imu.ygyro, imu.zgyro))
        counts = (int(joints.encoder_counts[0]), int(joints.encoder_counts[1]))
        meas = Measurement(
            t_s=0.0, encoder_counts=counts,
            joint_angles_rad=(counts[0] / self.counts_per_rad, counts[1] / self.counts_per_rad),
            telescope_m=float(joints.telescope_m), gyro_radps=pend.gyro_radps,
            specific_force_mps2=pend.specific_force_mps2,
            piston_pressure_Pa=tuple(float(p) for p in joints.piston_pressure_pa),
            leg_lengths_m=tuple(float(x) for x in legs.leg_length_m), mru=mru_of(self._mru, joints.time_usec),
        )
        rig_ns = int(joints.time_usec) * 1000
        local_ns = rig_ns - self.offset.offset_ns if self.offset is not None else time.time_ns()
        truth = self._truth
        rig_truth = rig_truth_of(truth) if truth is not None and truth.time_usec == joints.time_usec else None
        if rig_truth is not None:
            self.stats.truth_samples += 1
        return Sample(rig_ns, local_ns, meas, int(joints.sample_seq), rig_truth)

    def _schedule(self) -> list:
        now = self.clock()
        out: list = []
        cfg = self.config
        self._keepalive(now)
        for cmd, p in list(self.pending.items()):
            if now - p.sent_s > cfg.ack_timeout_s:
                if p.tries >= cfg.ack_retries:
                    del self.pending[cmd]
                    out.append(Fault("no_ack", f"rig did not acknowledge COMMAND_LONG {cmd} after {p.tries} tries "
                                               f"({cfg.ack_timeout_s:.2f} s each)"))
                else:
                    with self.send_lock:
                        self.mav.command_long_send(ids.RIG_SYSID, ids.RIG_COMPID, cmd, p.tries, *p.params)
                    p.tries, p.sent_s = p.tries + 1, now
        since_sample = now - (self.last_sample_s if self.last_sample_s is not None else self.started_s)
        if since_sample > cfg.sensor_timeout_s and "sensor_timeout" not in self.faulted and self.last_sample_s is not None:
            self.faulted.add("sensor_timeout")
            out.append(Fault("sensor_timeout", f"no rig sample for {since_sample * 1e3:.1f} ms "
                                               f"(> {cfg.sensor_timeout_s * 1e3:.0f} ms) on {self.url}"))
        if self.last_heartbeat_s is not None:
            since_hb = now - self.last_heartbeat_s
            if since_hb > cfg.heartbeat_timeout_s and "heartbeat_timeout" not in self.faulted:
                self.faulted.add("heartbeat_timeout")
                out.append(Fault("heartbeat_timeout", f"no rig HEARTBEAT for {since_hb:.2f} s "
                                                      f"(> {cfg.heartbeat_timeout_s:.2f} s) on {self.url}"))
        return out

def rig_truth_of(msg) -> RigTruth:
    """A RIG_TRUTH message as named values (its frames are already ours: L and W, heave up)."""
    f = [float(v) for v in (*msg.q, *msg.qd, *msg.tool_local_m, *msg.tool_global_m, *msg.payload_global_m,
                           *msg.spool, *msg.piston_pressure_pa, *msg.cylinder_position_m)]
    truth = PlantTruth(q=tuple(f[0:4]), qd=tuple(f[4:8]), tool_local=tuple(f[8:10]), tool_global=tuple(f[10:12]),
                       payload_global=tuple(f[12:14]), spool=tuple(f[14:17]), p_piston=tuple(f[17:20]),
                       cylinder_position=tuple(f[20:23]))
    return RigTruth(truth, (float(msg.heave_m), float(msg.heave_rate_mps), float(msg.heave_accel_mps2)),
                    tuple(float(v) for v in msg.valve_applied), bool(msg.load_holding_open))

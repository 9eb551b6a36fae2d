"""`hil rig-emulator`: the plant model and an ideal Stewart platform behind the rig's MAVLink links.

Exactly docs/rig-interface.md: real time on the wall clock (monotonic), one sample per 5 ms period
with the plant integrated at its 2 kHz step in between, its own deadman (hil.mavlink.watchdog), and
optional MAVLink 2 signing. It "merely sends sensor and status messages, and listens for command
messages"; commands are timestamped on arrival and a new valve command takes effect from the plant
step after it arrived, as on a real valve amplifier. With a platform endpoint it also plays the
Stewart platform's controller on a link of its own: it takes the generator's setpoints and reports
the pose it holds (ideal: the newest setpoint); without one the platform stays at neutral.
"""
from __future__ import annotations

import math
import select
import sys
import threading
import time
from dataclasses import dataclass


import platform_motion as pm
from hil.mavlink import dialect, frames, ids
from hil.mavlink import watchdog as wd
from hil.plant import model as plant_model
from hil.plant.mru import DeckTruth
from hil.scenario.build import SessionSetup
from hil.sim.loop import advance_plant, make_noise, sense_period, warm_plant


@dataclass
class PlatformSetpoint:
    """The newest platform setpoint, in our frame (B: x fwd, y port, z up)."""

    pose: pm.Pose = pm.Pose()
    velocity: pm.PoseVelocity = pm.PoseVelocity()
    heave_accel_mps2: float = 0.0
    received: int = 0
    surge_accel_mps2: float = 0.0  # the setpoint's afx: the plant feels surge (in the crane's plane)

    @property
    def heave_rate_mps(self) -> float:
        return self.velocity.z_mps


@dataclass
class EmulatorStats:
    periods: int = 0
    late_periods: int = 0  # boundaries that woke more than a period late (skipped ahead, never a burst)
    samples_sent: int = 0
    signing_refused: int = 0


class RigEmulator:
    def __init__(self, setup: SessionSetup, url: str, *, signing_key: bytes | None = None,
                 deadman_s: float = 0.050, heartbeat_hz: float = 1.0, status_hz: float = 10.0,
                 log=None, platform_url: str | None = None):
        self.setup = setup
        self.mav_mod = dialect.module()
        allow = (lambda _mav, msg_id: msg_id in ids.UNSIGNED_OK) if signing_key is not None else None
        self.conn = dialect.connect(url, source_system=ids.RIG_SYSID, source_component=ids.RIG_COMPID,
                                    signing_key=signing_key, link_id=ids.RIG_LINK_ID, allow_unsigned=allow)
        self.mav = self.conn.mav
        # The Stewart platform's controller: its own device, so its own link and system id.
        self.platform_conn = None if platform_url is None else dialect.connect(
            platform_url, source_system=ids.PLATFORM_SYSID, source_component=ids.PLATFORM_COMPID,
            signing_key=signing_key, link_id=ids.PLATFORM_LINK_ID, allow_unsigned=allow)
        self.ports = [self.conn.port] + ([self.platform_conn.port] if self.platform_conn is not None else [])
        self.config = wd.WatchdogConfig(deadman_s)
        self.valves = wd.RigValves()
        self.noise = make_noise(setup)
        self.state = plant_model.initial_state(setup.plant_packed, setup.initial_q)
        self.setpoint = PlatformSetpoint()
        self.heartbeat_period_s = 1.0 / heartbeat_hz
        self.status_period_s = 1.0 / status_hz
        self.stats = EmulatorStats()
        self.boot = time.monotonic()
        self.log = log or (lambda line: print(f"rig-emulator: {line}", file=sys.stderr, flush=True))
        self._switch_s: float | None = None  # rig time the newest valve change arrived this period
        self._status_dirty = True

    # -- clock ---------------------------------------------------------------------------
    def now_s(self) -> float:
        return time.monotonic() - self.boot

    def usec(self, t_s: float) -> int:
        return int(t_s * 1e6)

    # -- incoming ------------------------------------------------------------------------
    def _targets_me(self, msg) -> bool:
        return msg.target_system in (0, ids.RIG_SYSID) and msg.target_component in (0, ids.RIG_COMPID)

    def _targets_platform(self, msg) -> bool:
        return msg.target_system in (0, ids.PLATFORM_SYSID) and msg.target_component in (0, ids.PLATFORM_COMPID)

    def handle_platform(self, msg) -> None:
        """The Stewart controller's link: setpoints in (NED, converted here), TIMESYNC answered."""
        kind = msg.get_type()
        if kind == "SET_POSITION_TARGET_LOCAL_NED" and self._targets_platform(msg):
            pos = frames.ned_to_flu((msg.x, msg.y, msg.z))
            vel = frames.ned_to_flu((msg.vx, msg.vy, msg.vz))
            acc = frames.ned_to_flu((msg.afx, msg.afy, msg.afz))
            old, rates = self.setpoint.pose, self.setpoint.velocity
            yaw = frames.euler_ned_to_flu((0.0, 0.0, msg.yaw)).yaw_rad
            self.setpoint = PlatformSetpoint(
                pm.Pose(pos.x, pos.y, pos.z, old.roll_rad, old.pitch_rad, yaw),
                pm.PoseVelocity(vel.x, vel.y, vel.z, rates.roll_radps, rates.pitch_radps, rates.yaw_radps),
                acc.z, self.setpoint.received + 1, acc.x)
        elif kind == "SET_ATTITUDE_TARGET" and self._targets_platform(msg):
            e = frames.euler_ned_to_flu(frames.euler_from_quaternion(msg.q))
            r = frames.euler_ned_to_flu((msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate))
            old, v = self.setpoint.pose, self.setpoint.velocity
            self.setpoint.pose = pm.Pose(old.x_m, old.y_m, old.z_m, e.roll_rad, e.pitch_rad, e.yaw_rad)
            self.setpoint.velocity = pm.PoseVelocity(v.x_mps, v.y_mps, v.z_mps, r.roll_rad, r.pitch_rad, r.yaw_rad)
        elif kind == "TIMESYNC" and msg.tc1 == 0:
            self.platform_conn.mav.timesync_send(int(self.now_s() * 1e9), msg.ts1)

    def handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        now = self.now_s()
        if kind == "SET_ACTUATOR_CONTROL_TARGET":
            if not self._targets_me(msg) or msg.group_mlx != 0:
                return
            before = self.valves.u_applied
            self._watchdog(wd.WatchdogInputs(now, command=tuple(msg.controls[:3])))
            if self.valves.u_applied != before:
                self._switch_s = now
        elif kind == "COMMAND_LONG":
            if not self._targets_me(msg):
                return
            result = self.mav_mod.MAV_RESULT_UNSUPPORTED
            if msg.command == ids.MAV_CMD_COMPONENT_ARM_DISARM:
                if msg.param1 >= 0.5:
                    request = wd.Request.ARM
                elif abs(msg.param2 - ids.ESTOP_MAGIC) < 0.5:
                    request = wd.Request.ESTOP
                else:
                    request = wd.Request.DISARM
                self._watchdog(wd.WatchdogInputs(now, request=request))
                self._switch_s = now
                result = self.mav_mod.MAV_RESULT_ACCEPTED
            self.mav.command_ack_send(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:  # a request: answer at once (the round trip is what it measures)
                self.mav.timesync_send(int(self.now_s() * 1e9), msg.ts1)

    def _watchdog(self, inp: wd.WatchdogInputs) -> None:
        before = self.valves.state
        self.valves, events = wd.step(self.config, self.valves, inp)
        for ev in events:
            self.log(f"{ev.kind}: {ev.detail}")
        if self.valves.state is not before or events:
            self._status_dirty = True

    def drain(self) -> None:
        for _ in range(500):  # bounded: a flood never starves the period
            msg = self.conn.recv_msg()
            if msg is None:
                break
            self.handle(msg)
        if self.platform_conn is not None:
            for _ in range(500):
                msg = self.platform_conn.recv_msg()
                if msg is None:
                    break
                self.handle_platform(msg)

    # -- outgoing ------------------------------------------------------------------------
    def send_heartbeat(self) -> None:
        m = self.mav_mod
        state = self.valves.state
        base_mode = m.MAV_MODE_FLAG_SAFETY_ARMED if state is wd.ValveState.ARMED else 0
        status = {wd.ValveState.DISARMED: m.MAV_STATE_STANDBY, wd.ValveState.ARMED: m.MAV_STATE_ACTIVE,
                  wd.ValveState.SAFE: m.MAV_STATE_EMERGENCY}[state]
        self.mav.heartbeat_send(m.MAV_TYPE_GENERIC, m.MAV_AUTOPILOT_INVALID, base_mode, 0, status)

    def send_status(self, t_s: float) -> None:
        v = self.valves
        age = t_s - v.last_command_s if v.last_command_s is not None else -1.0
        refused = v.refused + self.mav.signing.reject_count
        self.mav.rig_status_send(self.usec(t_s), int(v.state), int(v.reason), int(v.load_holding_open),
                                 list(v.u_applied), int(round(self.config.deadman_s * 1e3)), v.applied, refused,
                                 v.trips, age)
        self._status_dirty = False

    @staticmethod
    def send_pose(mav, ms: int, plat: PlatformSetpoint) -> None:
        """LOCAL_POSITION_NED + ATTITUDE of the platform's pose (ours, B) in NED."""
        pose, vel = plat.pose, plat.velocity
        p = frames.flu_to_ned((pose.x_m, pose.y_m, pose.z_m))
        v = frames.flu_to_ned((vel.x_mps, vel.y_mps, vel.z_mps))
        mav.local_position_ned_send(ms, p.x, p.y, p.z, v.x, v.y, v.z)
        e = frames.euler_flu_to_ned((pose.roll_rad, pose.pitch_rad, pose.yaw_rad))
        r = frames.euler_flu_to_ned((vel.roll_radps, vel.pitch_radps, vel.yaw_radps))
        mav.attitude_send(ms, e.roll_rad, e.pitch_rad, e.yaw_rad, r.roll_rad, r.pitch_rad, r.yaw_rad)

    def send_sample(self, t_s: float, meas, plat: PlatformSetpoint, k: int, truth, u_applied, lhv_open: bool) -> None:
        us = self.usec(t_s)
        imu = frames.imu_to_frd(frames.PendulumImu(meas.gyro_radps, meas.specific_force_mps2))
        self.mav.highres_imu_send(us, imu.xacc, imu.yacc, imu.zacc, imu.xgyro, imu.ygyro, imu.zgyro,
                                  0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, ids.IMU_FIELDS_ACC_GYRO)
        ms = int(t_s * 1e3)
        self.send_pose(self.mav, ms, plat)
        self.mav.rig_platform_legs_send(us, list(meas.leg_lengths_m))
        self.mav.rig_truth_send(us, list(truth.q), list(truth.qd), list(truth.tool_local), list(truth.tool_global),
                                list(truth.payload_global), list(truth.spool), list(truth.p_piston),
                                list(truth.cylinder_position), plat.pose.z_m, plat.heave_rate_mps, plat.heave_accel_mps2,
                                list(u_applied), int(lhv_open))
        if self.noise.mru is not None:  # the scenario's MRU (doubles: its reading goes on bit for bit)
            self.mav.rig_mru_send(us, *meas.mru)
        self.mav.rig_joint_sensors_send(us, list(meas.encoder_counts), meas.telescope_m, list(meas.piston_pressure_Pa),
                                        k & 0xFFFFFFFF)
        if self.platform_conn is not None:  # the Stewart controller reports the pose it holds
            self.send_pose(self.platform_conn.mav, ms, plat)
        self.stats.samples_sent += 1

    # -- the loop ------------------------------------------------------------------------
    def warm_up(self) -> None:
        """The plant's and sensors' first calls (numba dispatch) before the clock runs; own noise/state."""
        warm_plant(self.setup)

    def run(self, stop: threading.Event, duration_s: float | None = None) -> EmulatorStats:
        s = self.setup
        dt, plant_dt, substeps = s.control_dt_s, s.plant_dt_s, s.rig.timing.substeps
        geometry = s.platform_geometry
        self.boot = time.monotonic()
        k = 0
        t_prev = 0.0
        accel_prev = 0.0
        tilt_prev = plant_model.LEVEL
        pitch_rate_prev = 0.0
        u_prev = wd.ZERO_U
        lhv_prev = False
        next_heartbeat = next_status = 0.0
        while not stop.is_set():
            due = (k + 1) * dt
            while True:
                self.drain()
                remaining = due - self.now_s()
                if remaining <= 0:
                    break
                select.select(self.ports, [], [], remaining)
            t = self.now_s()
            if duration_s is not None and t > duration_s:
                break
            periods = max(1, int(round((t - t_prev) / dt)))  # woke late: the plant still covers the wall time
            if t - due > dt:
                self.stats.late_periods += 1
            k = max(k + 1, int(t / dt))  # skip ahead, never a burst of back-to-back periods
            self._watchdog(wd.WatchdogInputs(t))  # the deadman, once per period
            u_now, lhv_now = self.valves.u_applied, self.valves.load_holding_open
            plat = self.setpoint
            switch = substeps
            if u_now != u_prev and self._switch_s is not None:
                switch = min(substeps, max(0, math.ceil((self._switch_s - t_prev) / plant_dt)))
            # MAVLink's attitude target has no angular acceleration: the pitch rate's change over the period.
            pitch_accel = (plat.velocity.pitch_radps - pitch_rate_prev) / (t - t_prev) if t > t_prev else 0.0
            tilt = plant_model.deck_motion(plat.pose.roll_rad, plat.pose.pitch_rad, plat.velocity.pitch_radps, pitch_accel,
                                           plat.pose.x_m, plat.surge_accel_mps2)
            self.state = advance_plant(s, self.state, u_prev, u_now, lhv_prev if switch == substeps else lhv_now,
                                       accel_prev, plat.heave_accel_mps2, switch, tilt_prev, tilt)
            for _ in range(periods - 1):
                self.state = advance_plant(s, self.state, u_now, u_now, lhv_now, plat.heave_accel_mps2,
                                           plat.heave_accel_mps2, 0, tilt, tilt)
            self._switch_s = None
            legs = pm.leg_lengths(geometry, plat.pose)
            meas = sense_period(s, self.noise, t, self.state, u_now, lhv_now, plat.pose.z_m, plat.heave_accel_mps2,
                                legs, tilt, DeckTruth(plat.pose.x_m, plat.pose.z_m, plat.pose.pitch_rad,
                                                      plat.velocity.x_mps, plat.velocity.z_mps, plat.velocity.pitch_radps))
            truth = plant_model.truth(s.plant_packed, self.state, plat.pose.z_m, tilt.angle_rad, tilt.surge_m)
            self.send_sample(t, meas, plat, k, truth, u_now, lhv_now)
            if t >= next_heartbeat:
                self.send_heartbeat()
                if self.platform_conn is not None:
                    m = self.mav_mod
                    self.platform_conn.mav.heartbeat_send(m.MAV_TYPE_GENERIC, m.MAV_AUTOPILOT_INVALID, 0, 0,
                                                          m.MAV_STATE_ACTIVE)
                next_heartbeat = t + self.heartbeat_period_s
            if t >= next_status or self._status_dirty:
                self.send_status(t)
                next_status = t + self.status_period_s
            t_prev, accel_prev, tilt_prev, u_prev, lhv_prev = t, plat.heave_accel_mps2, tilt, u_now, lhv_now
            pitch_rate_prev = plat.velocity.pitch_radps
            self.stats.periods += 1
        self.stats.signing_refused = self.mav.signing.reject_count
        return self.stats

    def close(self) -> None:
        self.conn.close()
        if self.platform_conn is not None:
            self.platform_conn.close()

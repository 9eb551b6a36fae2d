"""The platform generator's hardware output: its states as setpoints to the Stewart platform's controller.

    python -m services.platform_generator --platform-rig udp:HOST:PORT --time-mode real-time ...

Every platform/state the generator publishes also goes to the platform controller over MAVLink
(hil.mavlink.platform_link: SET_POSITION_TARGET_LOCAL_NED + SET_ATTITUDE_TARGET, NED at that
boundary). A thread reads the pose the platform reports and publishes it on `platform/actual`
(heave_hil.PlatformState, session time via TIMESYNC; no acceleration is read back: NaN), so the
recording holds what the platform did beside what it was asked. Real time only.
"""
from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from typing import NamedTuple

import platform_motion as pm
from hil.mavlink.dialect import parse_signing_key
from hil.mavlink.link import Fault
from hil.mavlink.peer import ClockOffset
from hil.mavlink.platform_link import ActualPose, PlatformLink
from hil.messages import codec

CLOCK_EVENT_PERIOD_S = 10.0


class HardwareFlags(NamedTuple):
    url: str
    signing_key: bytes | None
    wait_s: float


def add_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--platform-rig", default=None, metavar="udp:HOST:PORT",
                   help="real time: drive the Stewart platform's controller at this MAVLink endpoint "
                        "(docs/rig-interface.md); without it the states go on Zenoh only")
    p.add_argument("--signing-key", default=None, metavar="HEX", help="MAVLink 2 signing key (64 hex digits)")
    p.add_argument("--platform-wait-s", type=float, default=15.0,
                   help="give up when the platform controller does not answer within this")


def validate(args: argparse.Namespace) -> None:
    """Before anything opens: hardware runs in real time, the endpoint is one MAVLink can open, the key parses."""
    if args.platform_rig is None:
        return
    if args.time_mode != "real-time":
        raise ValueError(f"--time-mode {args.time_mode} refused with --platform-rig: a Stewart platform is hardware "
                         "and moves on the wall clock; it cannot wait for a lockstep session clock. Use --time-mode "
                         "real-time, or leave out --platform-rig for lockstep.")
    if not args.platform_rig.startswith(("udp:", "udpout:", "/dev/")):
        raise ValueError(f"--platform-rig {args.platform_rig}: expected udp:HOST:PORT (or a serial device)")
    parse_signing_key(args.signing_key)


def flags_of(args: argparse.Namespace) -> HardwareFlags | None:
    """The hardware output's settings (None without --platform-rig)."""
    if args.platform_rig is None:
        return None
    return HardwareFlags(args.platform_rig, parse_signing_key(args.signing_key), args.platform_wait_s)


class PlatformOutput:
    """Setpoints out (any thread), actual poses in (its own thread) -> platform/actual."""

    def __init__(self, svc, flags: HardwareFlags):
        self.svc = svc
        self.flags = flags
        self.link = PlatformLink(flags.url, flags.signing_key)
        self.geometry = svc.setup.platform_geometry
        node = svc.node
        self.pub = node.publisher(node.key("actual"))
        self.t0_ns: int | None = svc.args.t0_ns
        self.seq = 0
        self.next_clock_event_s = 0.0
        self.thread: threading.Thread | None = None

    def on_start(self, t0_ns: int) -> None:
        self.t0_ns = t0_ns

    def open(self) -> bool:
        """Until the platform controller reports a pose (the link is up); False (and why) if it does not."""
        deadline = time.monotonic() + self.flags.wait_s
        while not self.svc.stop.is_set():
            if any(isinstance(item, ActualPose) for item in self.link.poll(0.01)):
                self.thread = threading.Thread(target=self._read, name="platform-link", daemon=True)
                self.thread.start()
                return True
            if time.monotonic() > deadline:
                print(f"platform: no pose from the platform controller at {self.flags.url} within "
                      f"{self.flags.wait_s:.1f} s", file=sys.stderr, flush=True)
                return False
        return False

    def send(self, st: pm.PlatformState) -> None:
        self.link.send_setpoint(st)

    def _read(self) -> None:
        while not self.svc.stop.is_set():
            for item in self.link.poll(0.005):
                if isinstance(item, ActualPose):
                    self._publish(item)
                elif isinstance(item, ClockOffset):
                    self._clock_event(item)
                elif isinstance(item, Fault):
                    self.svc.event("liveliness_lost", f"platform link: {item.kind}: {item.detail}")

    def _publish(self, a: ActualPose) -> None:
        if self.t0_ns is None or a.local_time_ns < self.t0_ns:
            return
        t = (a.local_time_ns - self.t0_ns) / 1e9
        nan = math.nan
        st = pm.PlatformState(t_s=t, pose=a.pose, velocity=a.velocity,
                              acceleration=pm.PoseAcceleration(nan, nan, nan, nan, nan, nan),
                              leg_lengths_m=pm.leg_lengths(self.geometry, a.pose), heave_m=a.pose.z_m,
                              heave_rate_mps=a.velocity.z_mps, heave_accel_mps2=nan)
        self.pub.put(codec.platform_state(self.svc.header(t, self.seq, "platform/actual"), st, "actual (platform controller)", False))
        self.seq += 1

    def _clock_event(self, off: ClockOffset) -> None:
        now = time.monotonic()
        if off.samples == 1 or now >= self.next_clock_event_s:
            self.next_clock_event_s = now + CLOCK_EVENT_PERIOD_S
            self.svc.event("clock_offset", self.offset_text(off))

    @staticmethod
    def offset_text(off: ClockOffset) -> str:
        return (f"platform TIMESYNC: offset (platform - generator) {off.offset_ns / 1e6:.3f} ms, round trip "
                f"{off.rtt_ns / 1e6:.3f} ms (median {off.rtt_median_ns / 1e6:.3f} ms of the last 16), "
                f"{off.samples} exchanges")

    def close(self) -> None:
        if self.thread is not None:
            self.thread.join(1.0)
        off = self.link.offset
        if off is not None:
            self.svc.event("clock_offset", "at stop: " + self.offset_text(off))
        self.link.close()

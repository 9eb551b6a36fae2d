"""`hil replay`: a recording back on Zenoh (open loop), or its controller re-run on it (regression).

Republish (``republish``): every recorded payload goes out verbatim (no re-encoding) under its
recorded key expression, ``hil/<session>/...`` with the session optionally renamed, in file
order (the recorder's arrival order), paced by the recorded MCAP log times divided by the speed
(0: as fast as possible). The publishers BLOCK: a replay is open loop, so nothing it could slow
down is waiting on it, and a consumer gets every message. A viewer (``hil view``) or a new
service subscribes to ``hil/<session>/**`` as it would in a live session.

Controller regression (``replay_controller``): the scenario recorded in the ``hil.session``
metadata (with ``--set`` overrides) is rebuilt, and ``crane_controller.step`` is called, in this
process and without Zenoh, on each recorded plant/measurement with the platform/state of the
same period, through the same ``ControllerInputs`` the controller service builds
(``hil.sim.loop.controller_inputs``, with the deck's pose, rates and accelerations of that platform/state:
``deck_feed_of_message``). As in the service, a measurement that shows the adapter newly
ARMED resets the integrators first, and an accepted setpoint (its ``controller`` event) starts its
move at the first measurement after the event. Each output's ``u`` is compared with the recorded
controller/command of the same ``measurement_seq``; the report gives the largest difference per
valve and where it happened.

Exact (difference 0) for `hil sim` and lockstep recordings of an unchanged controller. A
real-time recording is replayed measurement by measurement too, but there the service may have
skipped a measurement (no platform state yet) or answered with an older platform state, and the
recorder may have dropped messages: expect small differences, not 0. MRU-grade heave
(``plant.mru_grade_heave``) is not on the wire, so such recordings cannot be replayed.
"""
from __future__ import annotations

import bisect
import json
import math
import re
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from hil.recording.reader import Recording, open_recording
from hil.transport import keys

VALVES = ("u1", "u2", "u3")  # controller/command u: valve spools of cylinders 1, 2, 3
PROGRESS_PERIOD_S = 0.5
_SETPOINT = re.compile(r"setpoint accepted: minimum-jerk move from \[[^]]*\] m to \[([-+0-9.eE]+), ([-+0-9.eE]+)\] m "
                       r"over ([-+0-9.eE]+) s")


class ReplayError(ValueError):
    """A recording that cannot be replayed as asked, with why."""


def recorded_session(rec: Recording) -> str:
    """The session name of a recording: from its metadata, else from its topics (hil/<session>/...)."""
    meta = rec.metadata.get("hil.session", {})
    if "config" in meta:
        try:
            return json.loads(meta["config"])["scenario"]["recording"]["session"]
        except (KeyError, TypeError, ValueError):
            pass
    sessions = {t.split("/")[1] for t in rec.topics if t.startswith("hil/") and t.count("/") >= 2}
    if len(sessions) != 1:
        raise ReplayError(f"{rec.path}: cannot tell the session from its topics ({', '.join(rec.topics)})")
    return sessions.pop()


def remap_topic(topic: str, recorded: str, session: str | None) -> str:
    """``hil/<recorded>/rest`` -> ``hil/<session>/rest``; other topics unchanged."""
    prefix = f"{keys.session_prefix(recorded)}/"
    if session is None or session == recorded or not topic.startswith(prefix):
        return topic
    return f"{keys.session_prefix(session)}/{topic[len(prefix):]}"


def _open(path: Path | str) -> Recording:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such recording")
    with open(path, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise ReplayError(f"{path}: not an MCAP file (its first bytes are not the MCAP magic)")
    rec = open_recording(path)
    if rec.damaged:  # replayed as far as it verifies: said first, never silently
        lines = "; ".join(rec.damage_lines())
        print(f"hil replay: WARNING: {path}: damaged recording, only what verified is replayed: {lines}",
              file=sys.stderr)
    return rec


# -- republish -------------------------------------------------------------------------------
@dataclass(frozen=True)
class PublishResult:
    messages: int
    topics: dict[str, int]  # published key expression -> messages
    recorded_s: float  # log-time span of what was published
    wall_s: float
    truncated: bool


def _viz_every(key: str, session: str) -> int:
    from hil.transport import keys

    return keys.VIZ_DECIMATION if key.removeprefix(f"{keys.session_prefix(session)}/") in keys.VIZ_TAPPED else 0


def republish(path: Path | str, endpoints, *, speed: float = 1.0, session: str | None = None,
              progress: Callable[[str], None] | None = None, clock: Callable[[], float] = time.monotonic,
              sleep: Callable[[float], None] = time.sleep) -> PublishResult:
    """Publish every message of the recording at ``path`` on Zenoh (see the module docstring).

    endpoints: a ``hil.transport.config.ZenohEndpoints``; speed: recorded seconds per wall second
    (0: as fast as possible); session: publish under this session name instead of the recorded one.
    """
    from hil.transport.node import Node

    if not (speed >= 0.0 and math.isfinite(speed)):
        raise ReplayError(f"--speed {speed}: expected a finite number >= 0 (0: as fast as possible)")
    rec = _open(path)
    recorded = recorded_session(rec)
    target = session or recorded
    total = rec.message_count
    counts: dict[str, int] = {}
    publishers: dict[str, object] = {}
    first_log = last_log = None
    sent = 0
    with Node(target, "replay", endpoints, time_mode="lockstep") as node:  # lockstep QoS: BLOCK
        wall0 = clock()
        next_report = wall0
        for msg in rec.raw_messages():
            key = remap_topic(msg.topic, recorded, session)
            pub = publishers.get(key)
            if pub is None:
                # tapped like the services' streams, so a live viewer can watch a replay
                pub = publishers[key] = node.publisher(key, control=False, viz_every=_viz_every(key, target))
            if first_log is None:
                first_log = msg.log_time_ns
            last_log = max(last_log or msg.log_time_ns, msg.log_time_ns)
            if speed > 0.0:
                wait = wall0 + (msg.log_time_ns - first_log) * 1e-9 / speed - clock()
                if wait > 0.0:
                    sleep(wait)
            pub.put(msg.data)
            counts[key] = counts.get(key, 0) + 1
            sent += 1
            now = clock()
            if progress is not None and now >= next_report:
                next_report = now + PROGRESS_PERIOD_S
                progress(_progress_line(sent, total, (last_log - first_log) * 1e-9, now - wall0))
        wall_s = clock() - wall0
        recorded_s = 0.0 if first_log is None else (last_log - first_log) * 1e-9
        if progress is not None:
            progress(_progress_line(sent, total, recorded_s, wall_s))
    return PublishResult(sent, counts, recorded_s, wall_s, rec.truncated)


def _progress_line(sent: int, total: int, recorded_s: float, wall_s: float) -> str:
    frac = sent / total if total else 1.0
    bar = "#" * int(30 * frac)
    return f"replay [{bar:<30}] {sent}/{total} messages, t+{recorded_s:.2f} s recorded in {wall_s:.2f} s"


# -- controller regression ---------------------------------------------------------------------
@dataclass(frozen=True)
class ValveDiff:
    valve: str
    max_abs: float  # largest |u_replayed - u_recorded|
    t_s: float  # session time of the measurement where it happened (nan: nothing compared)
    measurement_seq: int


@dataclass(frozen=True)
class ControllerReplay:
    path: Path
    overrides: tuple[str, ...]
    replayed: int  # measurements the controller was stepped on
    compared: int  # of those, with a recorded command of the same measurement_seq
    missing_platform: int  # measurements with no platform state of their period (an older one was used)
    integrator_resets: int
    setpoints: int  # setpoints applied: a scenario's timed events and the operator's accepted ones
    per_valve: tuple[ValveDiff, ...]

    @property
    def max_abs(self) -> float:
        return max(d.max_abs for d in self.per_valve)

    def within(self, tolerance: float) -> bool:
        return self.max_abs <= tolerance

    def format(self, tolerance: float) -> str:
        lines = [f"{self.path}: controller re-run on {self.replayed} measurements, {self.compared} compared with "
                 f"the recorded controller/command" + (f" (--set {' '.join(self.overrides)})" if self.overrides else "")]
        for d in self.per_valve:
            where = f"at t = {d.t_s:.4f} s (measurement_seq {d.measurement_seq})" if d.max_abs > 0 else ""
            lines.append(f"  {d.valve}: max |du| = {d.max_abs:.3e} {where}".rstrip())
        extra = [f"{self.integrator_resets} integrator reset(s) on arm"] if self.integrator_resets else []
        extra += [f"{self.setpoints} setpoint(s)"] if self.setpoints else []
        extra += [f"{self.missing_platform} measurement(s) without their period's platform state"] \
            if self.missing_platform else []
        if extra:
            lines.append("  honoured: " + ", ".join(extra))
        verdict = "within" if self.within(tolerance) else "EXCEEDS"
        lines.append(f"  max |du| = {self.max_abs:.3e}: {verdict} the tolerance {tolerance:g}")
        return "\n".join(lines)


def setup_of_recording(config: dict, overrides: Sequence[str], source: str):
    """The SessionSetup of a recording's resolved scenario, with ``--set`` overrides applied."""
    from hil.config import apply_overrides, load_typed
    from hil.scenario.build import build
    from hil.scenario.schema import LoadedScenario, Scenario

    data = dict(config["scenario"])
    data["rig"] = dict(config.get("rig_patch") or {})
    data["plant"] = {**data.get("plant", {}), "rig": dict(config.get("plant_rig_patch") or {})}
    data = apply_overrides(data, list(overrides))
    rig_patch = data.pop("rig", {}) or {}
    plant_rig_patch = data["plant"].pop("rig", {}) or {}
    scenario = load_typed(Scenario, data, source=source)
    return build(LoadedScenario(scenario, rig_patch, source, plant_rig_patch))


def replay_controller(path: Path | str, overrides: Sequence[str] = (),
                      progress: Callable[[str], None] | None = None) -> ControllerReplay:
    """Re-run the controller on a recording's inputs and diff its ``u`` against the recorded one."""
    import crane_controller as cc
    from crane_controller.trajectory import MinimumJerkMove
    from hil.messages.codec import measurement_of
    from hil.recording.session_file import METADATA_NAME
    from hil.scenario.build import controller_design
    from hil.scenario.events import apply_setpoint, setpoint_ticks
    from crane_controller.controller import step_on
    from crane_controller.target_follow import TRACK_START, follow
    from hil.sim.loop import controller_inputs, deck_feed_of_message
    from hil.sim.target import target_sample_of_message, target_sensing

    path = Path(path)
    rec = _open(path)
    meta = rec.metadata.get(METADATA_NAME)
    if meta is None or "config" not in meta:
        raise ReplayError(f"{path}: no '{METADATA_NAME}' metadata with a 'config' key: not a heave-hil session")
    config = json.loads(meta["config"])
    setup = setup_of_recording(config, overrides, f"{path} metadata")
    if setup.scenario.plant.mru_grade_heave:
        raise ReplayError(f"{path}: plant.mru_grade_heave is set; the MRU heave is not recorded, so the controller's "
                          "inputs cannot be rebuilt")
    session = recorded_session(rec)
    topics = {name: keys.topic(session, name) for name in
              ("plant/measurement", "platform/state", "controller/command")}
    for name, tp in topics.items():
        if tp not in rec.topics:
            raise ReplayError(f"{path}: the stream {tp} is missing (streams: {', '.join(rec.topics)})")
    dt = setup.control_dt_s
    measurements = rec.stream(topics["plant/measurement"]).by_header_time().messages  # replayed in published order
    platform_by_k = {int(round(m.header.t / dt)): m for m in rec.stream(topics["platform/state"]).messages}
    platform_ks = sorted(platform_by_k)
    recorded_u = {int(m.measurement_seq): tuple(m.u) for m in rec.stream(topics["controller/command"]).messages}
    setpoints = _setpoints(rec, session)
    target_topic = keys.topic(session, "target/state")  # ship to ship: the target the controller followed
    by_seq = meta.get("mode") in ("lockstep", "sim")  # tick k took target/state seq k; real time: its period's
    target_by_k = ({(int(m.header.seq) if by_seq else int(round(m.header.t / dt))): m
                    for m in rec.stream(target_topic).messages}
                   if setup.target is not None and target_topic in rec.topics else {})
    track, last_target = TRACK_START, None
    sensing = target_sensing(setup)  # the relative-position sensor the controller read the target through, if any
    scenario_setpoints = setpoint_ticks(setup.loaded, dt)  # tick -> a scenario's timed setpoint event

    design = controller_design(setup)
    state = cc.set_move(cc.initial_state(setup.move.start_m), setup.move)
    last_arm = ""
    worst = [(0.0, math.nan, -1) for _ in VALVES]
    compared = missing = resets = applied = applied_operator = 0
    for i, meas in enumerate(measurements):
        t = meas.header.t
        if meas.arm_state == "ARMED" and last_arm != "ARMED":
            state = cc.reset_integrators(state)
            resets += 1
        last_arm = meas.arm_state
        ev = scenario_setpoints.pop(int(meas.header.seq), None)
        if ev is not None:  # at its tick, as services/controller.py and hil sim apply it
            state, _move = apply_setpoint(state, t, ev.target_m, ev.move_duration_s)
            applied += 1
        while applied_operator < len(setpoints) and setpoints[applied_operator][0] < t:
            _, target, duration = setpoints[applied_operator]
            start = state.move.at(t).position_m
            state = cc.set_move(state, MinimumJerkMove(start, target, t, duration))
            applied_operator += 1
            applied += 1
        k = int(round(t / dt))
        plat = platform_by_k.get(k)
        if plat is None:  # the newest platform state before this period, as the real-time service does
            missing += 1
            j = bisect.bisect_left(platform_ks, k) - 1
            if j < 0:
                continue
            plat = platform_by_k[platform_ks[j]]
        inputs = controller_inputs(setup, meas.header.seq, t, measurement_of(meas), plat.heave_rate, plat.heave_accel,
                                   deck_feed_of_message(plat))
        move = state.move
        ref = move.at(t)
        if setup.target is not None:  # as services/controller.py: the period's target, else the last one
            last_target = target_by_k.get(k, last_target)
            sample = target_sample_of_message(setup.target.point_m, last_target) if last_target is not None else None
            if sensing is not None:
                sample = sensing.measure(sample)
            track, ref, _event = follow(setup.target.follow, track, t, sample, ref)
        state, out = step_on(design, state, inputs, ref, move.lean(t))
        u_rec = recorded_u.get(int(meas.header.seq))
        if u_rec is not None:
            compared += 1
            for v, (a, b) in enumerate(zip(out.u, u_rec)):
                d = abs(a - b) if not (math.isnan(a) and math.isnan(b)) else 0.0
                if d > worst[v][0] or math.isnan(d):
                    worst[v] = (d, t, int(meas.header.seq))
        if progress is not None and i % 2000 == 0:
            progress(f"controller replay {i}/{len(measurements)} measurements (t = {t:.2f} s)")
    if compared == 0:
        raise ReplayError(f"{path}: no recorded controller/command matches a recorded measurement (by measurement_seq)")
    return ControllerReplay(path, tuple(overrides), len(measurements), compared, missing, resets, applied,
                            tuple(ValveDiff(name, *w) for name, w in zip(VALVES, worst)))


def _setpoints(rec: Recording, session: str) -> list[tuple[float, tuple[float, float], float]]:
    """(event t, target, duration) of each setpoint the controller accepted, in time order."""
    tp = keys.topic(session, "events")
    if tp not in rec.topics:
        return []
    out = []
    for ev in rec.stream(tp).messages:
        if ev.source == "controller":
            m = _SETPOINT.search(ev.detail)
            if m:
                out.append((ev.header.t, (float(m.group(1)), float(m.group(2))), float(m.group(3))))
    return sorted(out, key=lambda s: s[0])


def print_progress(line: str) -> None:
    sys.stderr.write("\r" + line[:120].ljust(120))
    sys.stderr.flush()

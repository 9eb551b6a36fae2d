"""Typed scenarios: one TOML file per experiment, strict about keys and types.

A scenario names the task (hold a point or move along a line, in the global frame), the
platform motion, the plant's deviations from nominal, the controller's gains and swing-damping
form, and the run's duration and seed. A `[rig]` table patches the rig parameter file.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from hil.config import (
    ConfigError,
    apply_overrides,
    load_toml_file,
    load_typed,
    merge,
    to_plain,
)
from hil.plant.sensors import SENSOR_UNITS, SENSORS
from platform_motion.profile_spec import ProfileSpec

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"
Vec2 = tuple[float, float]


@dataclass(frozen=True)
class TaskSpec:
    kind: Literal["hold", "line"] = "hold"
    point_m: Vec2 = (1.0, 1.0)  # hold: the global tool-point target; line: where the tool starts
    end_m: Vec2 = (1.4, 0.7)  # line: the global end point
    move_start_s: float = field(default=2.0, metadata={"min": 0.0})
    move_duration_s: float = field(default=5.0, metadata={"min": 0.0})  # minimum-jerk move


@dataclass(frozen=True)
class PlatformSpec:
    geometry: Literal["EM1500", "EM8000"] = "EM1500"
    profile: Literal["none", "sine", "spec"] = "none"  # "spec": the [platform.spec] table (profile_spec)
    amplitude_m: float = field(default=0.0, metadata={"min": 0.0})
    frequency_hz: float = field(default=0.2, metadata={"min": 1e-3})
    phase_rad: float = 0.0
    ramp_s: float = field(default=5.0, metadata={"min": 1e-3})  # smooth fade-in
    start_s: float = field(default=0.0, metadata={"min": 0.0})
    spec: ProfileSpec | None = None  # profile = "spec": any kind of platform_motion.profile_spec
    # Where the controller's deck pose (surge, heave, pitch, their rates) comes from: the legs' forward kinematics,
    # or the simulated MRU of the rig file's [mru] table with this preset (hil.plant.mru, docs/mru.md).
    motion_source: Literal["legs", "mru"] = "legs"
    mru_preset: Literal["high-grade", "mid-grade"] = "high-grade"


@dataclass(frozen=True)
class TargetSpec:
    """Ship to ship: a second platform (its own generator service) moves a point on a second vessel, and the tool
    point follows it in W (crane_controller.target_follow, docs/ship-to-ship.md)."""

    geometry: Literal["EM1500", "EM8000"] = "EM1500"
    spec: ProfileSpec | None = None  # the second platform's motion: any kind of platform_motion.profile_spec
    point_m: Vec2 = (0.0, 0.25)  # the followed point on the second deck: its x, z from that platform's rotation centre
    stale_after_s: float = field(default=0.015, metadata={"min": 0.0, "max": 1.0})  # a target sample older is stale
    stale_hold_s: float = field(default=0.5, metadata={"min": 0.0, "max": 10.0})  # then hold it this long, then end
    resume_s: float = field(default=1.0, metadata={"min": 0.0, "max": 10.0})  # fresh again within the hold: blend
    # what the controller is given of the point: its stated motion ("truth"), or a relative-position sensor's
    # measurement (a preset of the rig file's [target_sensor], hil.plant.relative_sensor)
    sensor: Literal["truth", "laser-tracker", "rel-dgps"] = "truth"
    # the controller's lead of the sensor's output over its age (latency + hold; crane_controller.target_follow.
    # lead_sample): "off", at constant velocity (the default: it measured best), or at constant acceleration;
    # nothing to lead with "truth" (docs/ship-to-ship.md, "Leading the sensor")
    lead: Literal["off", "velocity", "acceleration"] = "velocity"


@dataclass(frozen=True)
class PlantSpec:
    valve_flow_scale: float = field(default=1.1, metadata={"min": 0.1, "max": 10.0})  # true Q_N / nominal
    payload_mass_scale: float = field(default=1.1, metadata={"min": 0.1, "max": 10.0})  # true m_C / nominal
    initial_q3_m: float = field(default=0.25, metadata={"min": 0.0})  # the start pose's telescope
    initial_q4_deg: float = field(default=0.0, metadata={"min": -90.0, "max": 90.0})  # payload released here, at rest
    sensor_noise: bool = True
    mru_grade_heave: bool = False  # replaced by platform.motion_source = "mru": only false is accepted

    def __post_init__(self) -> None:
        if self.mru_grade_heave:
            raise ValueError("mru_grade_heave was replaced by platform.motion_source = \"mru\" with "
                             "platform.mru_preset = \"high-grade\" or \"mid-grade\" (docs/mru.md)")


@dataclass(frozen=True)
class ControllerSpec:
    swing_damping: Literal["lqr4", "paper", "off"] = "lqr4"
    kp_per_s: float = field(default=8.0, metadata={"min": 0.0})
    kd: float = field(default=0.0, metadata={"min": 0.0})
    null_space_gain: float = field(default=0.5, metadata={"min": 0.0})
    velocity_limits: tuple[float, float, float] = (0.5, 1.0, 0.35)  # |v| per joint: rad/s, rad/s, m/s
    pid_kp_per_s: float = field(default=8.0, metadata={"min": 0.0})
    pid_ki_per_s2: float = field(default=10.0, metadata={"min": 0.0})
    pid_kd: float = field(default=0.0, metadata={"min": 0.0})
    pid_integral_limit: float = field(default=0.05, metadata={"min": 0.0})
    paper_lqr_q: tuple[float, float] = (10.0, 1.0)
    paper_lqr_r: float = field(default=1.0, metadata={"min": 1e-9})
    lqr4_q: tuple[float, float, float, float] = (4.0, 1.0, 10.0, 1.0)
    lqr4_r: float = field(default=1.0, metadata={"min": 1e-9})
    estimator_angle_gain: float = field(default=0.5, metadata={"min": 0.0})
    estimator_bias_gain: float = field(default=0.06, metadata={"min": 0.0})
    # Learning rates while the pendulum hangs still (1/s): accelerometer bias and hanging angle; gyro bias.
    estimator_accel_bias_per_s: float = field(default=2.0, metadata={"min": 0.0, "max": 100.0})
    estimator_gyro_bias_still_per_s: float = field(default=2.0, metadata={"min": 0.0, "max": 100.0})
    # Still time learnt before the estimate drives the swing damping (s; 0: at once; a real swing: at once).
    estimator_align_s: float = field(default=0.5, metadata={"min": 0.0, "max": 10.0})
    path_lead_s: float = field(default=0.03, metadata={"min": 0.0, "max": 0.1})  # xd_ref += lead * planned accel
    swing_free_ramp: float = field(default=0.03, metadata={"min": 0.0, "max": 0.25})  # share of a move; 0: plain
    swing_free_lag_compensation: bool = True  # swing-free velocity reference inverts the nominal tracking loop
    friction_compensation: bool = True  # valve feed-forward supplies the oil the nominal friction pressure change needs
    # The deck's pose and rates predicted a horizon ahead (crane_controller/prediction.py, docs/prediction.md): "off",
    # or "ar", a linear predictor fitted online from the motion measured so far. The horizon leads the motion source's
    # delay (an MRU's latency and output hold) and any lag of the loop; the tap spacing is whole control periods.
    prediction: Literal["off", "ar"] = "off"
    # Per axis (surge, heave, deck angle; each for its position and rate), s ahead; 0: that axis unpredicted.
    prediction_horizon_s: tuple[float, float, float] = (0.005, 0.005, 0.005)
    prediction_tap_spacing_s: float = field(default=0.025, metadata={"min": 0.0, "max": 1.0})  # the decimated window
    prediction_order: int = field(default=6, metadata={"min": 1, "max": 16})  # taps per signal
    prediction_memory_s: float = field(default=20.0, metadata={"min": 0.1, "max": 3600.0})  # the fit's forgetting
    prediction_min_fit_s: float = field(default=2.0, metadata={"min": 0.0, "max": 600.0})  # fitted data before use


@dataclass(frozen=True)
class TransportSpec:
    delay_s: float = field(default=0.0, metadata={"min": 0.0, "max": 1.0})  # controller -> plant, modelled


@dataclass(frozen=True)
class RecordingSpec:
    session: str = "local"  # key expressions are hil/<session>/...
    # The disk refused the file (full, failing, gone): "stop" ends the session in order (real time: the
    # platform ramps to neutral, armed, then the adapter is DISARMED; lockstep: DISARMED at once; never SAFE;
    # hil.session.orderly_end), "continue" runs it to its end unrecorded; either way the run exits non-zero.
    on_failure: Literal["stop", "continue"] = "stop"


@dataclass(frozen=True)
class SessionSpec:
    """What makes a `hil run` session a failure (non-zero exit), beyond a service that died."""

    # Real time: the share of periods whose command may miss its deadline (a tenth of a percent).
    max_missed_fraction: float = field(default=0.001, metadata={"min": 0.0, "max": 1.0})
    # A SAFE that no fault, kill or operator request of the scenario explains fails the session.
    fail_on_unplanned_safe: bool = True


EVENT_KINDS = ("inject", "stop", "setpoint", "stream_fault", "sensor_fault", "kill")
# Faults on the controller <-> plant link only: platform/state drives the simulated plant's physics,
# so delaying it would move the simulated platform rather than delay a message.
# target/state only feeds the controller's reference (ship to ship), so it may be faulted too.
FAULT_STREAMS = ("plant/measurement", "controller/command", "target/state")
SENSOR_MODES = ("bias", "noise", "stuck")
KILLABLE = ("controller", "platform", "target")  # the adapter is the last line before the valves; the recorder is the evidence
_EVENT_COMMON = frozenset(("at_s", "kind"))
EVENT_KEYS: dict[str, frozenset[str]] = {
    "inject": _EVENT_COMMON | {"profile", "spec", "fade_s"},
    "stop": _EVENT_COMMON | {"fade_s"},
    "setpoint": _EVENT_COMMON | {"target_m", "move_duration_s"},
    "stream_fault": _EVENT_COMMON | {"stream", "duration_s", "latency_s", "jitter_s", "dropout"},
    "sensor_fault": _EVENT_COMMON | {"sensor", "mode", "value", "duration_s"},
    "kill": _EVENT_COMMON | {"service"},
}
PROCESS_ONLY_EVENTS = ("stream_fault", "kill")  # need the services over Zenoh (hil run), not hil sim


@dataclass(frozen=True)
class EventSpec:
    """One timed event of a scenario (an entry of ``[[events]]``); ``kind`` says which other keys apply.

    inject: a profile (``profile`` = a file, relative to the scenario, or a shipped profile name; or
    an inline ``spec`` table) cross-faded in over ``fade_s`` (0: its ramp_s). stop: ramp to neutral.
    setpoint: a minimum-jerk move of the global tool-point target. stream_fault: added latency and
    jitter, or a dropout, on a stream for ``duration_s``. sensor_fault: bias, noise (``value`` = sigma)
    or a stuck value on one sensor for ``duration_s``, in the sensor's unit. kill: SIGKILL a service.
    """

    at_s: float = field(metadata={"min": 0.0, "unit": "s"})  # session time it happens (at that control tick)
    kind: Literal["inject", "stop", "setpoint", "stream_fault", "sensor_fault", "kill"]
    profile: str = ""
    spec: ProfileSpec | None = None
    fade_s: float = field(default=0.0, metadata={"min": 0.0, "unit": "s"})
    target_m: Vec2 | None = None  # setpoint: global frame (x1 outward, x2 up)
    move_duration_s: float = field(default=0.0, metadata={"min": 0.0, "unit": "s"})  # 0: about 0.1 m/s
    duration_s: float = field(default=0.0, metadata={"min": 0.0, "unit": "s"})  # faults: the window's length
    stream: str = ""  # stream_fault: one of FAULT_STREAMS
    latency_s: float = field(default=0.0, metadata={"min": 0.0, "max": 1.0, "unit": "s"})
    jitter_s: float = field(default=0.0, metadata={"min": 0.0, "max": 1.0, "unit": "s"})  # extra, uniform in [0, jitter_s]
    dropout: bool = False
    sensor: str = ""  # sensor_fault: one of SENSORS
    mode: str = ""  # sensor_fault: one of SENSOR_MODES
    value: float = 0.0  # sensor_fault: bias, or noise sigma, in the sensor's unit (SENSOR_UNITS)
    service: str = ""  # kill: one of KILLABLE

    def __post_init__(self) -> None:
        defaults = EventSpec.__dataclass_fields__
        for name, f in defaults.items():
            if name not in EVENT_KEYS[self.kind] and getattr(self, name) != f.default:
                raise ValueError(f"key {name!r} does not apply to kind {self.kind!r} "
                                 f"(it takes: {', '.join(sorted(EVENT_KEYS[self.kind]))})")
        if self.kind == "inject" and (not self.profile) == (self.spec is None):
            raise ValueError("kind 'inject' needs exactly one of 'profile' (a file or shipped profile name) "
                             "or 'spec' (an inline profile table)")
        if self.kind == "setpoint" and self.target_m is None:
            raise ValueError("kind 'setpoint' needs 'target_m' = [x1, x2] (global frame, m)")
        if self.kind in ("stream_fault", "sensor_fault") and not self.duration_s > 0.0:
            raise ValueError(f"kind {self.kind!r} needs 'duration_s' > 0 s (the fault's window)")
        if self.kind == "stream_fault":
            _choice("stream", self.stream, FAULT_STREAMS)
            if not (self.latency_s > 0.0 or self.jitter_s > 0.0 or self.dropout):
                raise ValueError("kind 'stream_fault' needs 'latency_s' > 0, 'jitter_s' > 0 or 'dropout' = true")
            if self.dropout and (self.latency_s or self.jitter_s):
                raise ValueError("a dropout sends nothing: give it no 'latency_s' or 'jitter_s' (use two events)")
        if self.kind == "sensor_fault":
            _choice("sensor", self.sensor, SENSORS)
            _choice("mode", self.mode, SENSOR_MODES)
            if not math.isfinite(self.value):
                raise ValueError(f"'value' must be finite, got {self.value!r}")
            if self.mode == "stuck" and self.value != 0.0:
                raise ValueError("mode 'stuck' holds the reading of the fault's first period: it takes no 'value'")
            if self.mode == "bias" and self.value == 0.0:
                raise ValueError(f"mode 'bias' needs a non-zero 'value' ({SENSOR_UNITS[self.sensor]})")
            if self.mode == "noise" and not self.value > 0.0:
                raise ValueError(f"mode 'noise' needs 'value' = its sigma > 0 ({SENSOR_UNITS[self.sensor]})")
        if self.kind == "kill":
            _choice("service", self.service, KILLABLE)

    @property
    def end_s(self) -> float:
        return self.at_s + self.duration_s


def _choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{name!r} is {value!r}: expected one of {', '.join(map(repr, choices))}")


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str = ""
    duration_s: float = field(default=30.0, metadata={"min": 0.0})
    seed: int = 1
    rig_file: str = ""  # empty: the reference rig
    task: TaskSpec = TaskSpec()
    platform: PlatformSpec = PlatformSpec()
    plant: PlantSpec = PlantSpec()
    controller: ControllerSpec = ControllerSpec()
    transport: TransportSpec = TransportSpec()
    recording: RecordingSpec = RecordingSpec()
    session: SessionSpec = SessionSpec()
    events: tuple[EventSpec, ...] = ()  # [[events]]: timed injections, setpoints and faults
    target: TargetSpec | None = None  # [target]: ship to ship, the tool follows a point on a second vessel


# What a scenario's [plant.rig] may make the true rig differ in from the controller's nominal one: the
# physics. Sensors and timing are the rig's interface, shared by both sides (a [rig] patch moves them).
PLANT_ONLY_RIG_TABLES = ("geometry", "links", "payload", "hydraulics", "valves", "cylinders")


@dataclass(frozen=True)
class LoadedScenario:
    scenario: Scenario
    rig_patch: dict  # the scenario's [rig] table, merged onto the rig file: plant and controller alike
    source: str
    plant_rig_patch: dict = field(default_factory=dict)  # [plant.rig]: merged on top for the true plant only

    def plain(self) -> dict:
        return {"scenario": to_plain(self.scenario), "rig_patch": self.rig_patch,
                "plant_rig_patch": self.plant_rig_patch, "source": self.source}


def shipped_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def resolve_path(name_or_path: str) -> Path:
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        if not candidate.exists():
            raise ConfigError(str(candidate), "", "no such scenario file")
        return candidate
    shipped = SCENARIO_DIR / f"{name_or_path}.toml"
    if not shipped.exists():
        raise ConfigError(
            name_or_path, "", f"not a shipped scenario or a file; shipped: {', '.join(shipped_scenarios())}"
        )
    return shipped


def load_scenario(name_or_path: str, overrides: list[str] | tuple[str, ...] = ()) -> LoadedScenario:
    path = resolve_path(name_or_path)
    data = load_toml_file(path)
    base = data.pop("extends", None)
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError(str(path), "extends", f"expected a scenario name (string), got {base!r}")
        parent = load_toml_file(resolve_path(base))
        parent.pop("extends", None)
        data = merge(parent, data, patch_source=str(path))
    data = apply_overrides(data, list(overrides))
    rig_patch = data.pop("rig", {}) or {}
    if not isinstance(rig_patch, dict):
        raise ConfigError(str(path), "rig", "expected a table of rig parameters")
    plant = data.get("plant")
    plant_rig_patch = (plant.pop("rig", {}) if isinstance(plant, dict) else {}) or {}
    _check_plant_rig_patch(plant_rig_patch, str(path))
    _check_event_keys(data.get("events"), getattr(data, "origins", {}).get(("events",), str(path)))
    scenario = load_typed(Scenario, data, source=str(path))
    if not math.isfinite(scenario.duration_s):
        raise ConfigError(str(path), "duration_s", "must be finite")
    check_events(scenario, str(path))
    return LoadedScenario(scenario, rig_patch, str(path), plant_rig_patch)


def _check_plant_rig_patch(patch, source: str) -> None:
    if not isinstance(patch, dict):
        raise ConfigError(source, "plant.rig", "expected a table of rig parameters (the true plant's differences)")
    for table in patch:
        if table not in PLANT_ONLY_RIG_TABLES:
            raise ConfigError(source, f"plant.rig.{table}", "the true plant may differ from the nominal model in "
                              f"{', '.join(PLANT_ONLY_RIG_TABLES)} only; sensors and timing are shared: set them in [rig]")


def _check_event_keys(events, source: str) -> None:
    """A key that does not apply to an event's kind is an error, even when given its default value."""
    if not isinstance(events, list):
        return  # load_typed names a wrong type
    for i, ev in enumerate(events):
        kind = ev.get("kind") if isinstance(ev, dict) else None
        if isinstance(kind, str) and kind in EVENT_KEYS:
            for name in ev:
                if name not in EVENT_KEYS[kind] and name in EventSpec.__dataclass_fields__:
                    raise ConfigError(source, f"events[{i}].{name}", f"does not apply to kind {kind!r}; it takes: "
                                      f"{', '.join(sorted(EVENT_KEYS[kind]))}")


def check_events(scenario: Scenario, source: str) -> None:
    """Cross-event rules: inside the session, one motion switch per instant, fault windows within the run."""
    switch_times: dict[float, int] = {}
    for i, ev in enumerate(scenario.events):
        if ev.at_s > scenario.duration_s:
            raise ConfigError(source, f"events[{i}].at_s", f"{ev.at_s} s is after the session's end "
                              f"(duration_s = {scenario.duration_s} s): it would never happen")
        if ev.kind in ("inject", "stop"):
            if ev.at_s in switch_times:
                raise ConfigError(source, f"events[{i}].at_s", f"events[{switch_times[ev.at_s]}] already switches the "
                                  f"platform's motion at t = {ev.at_s} s")
            switch_times[ev.at_s] = i
    kills = [i for i, ev in enumerate(scenario.events) if ev.kind == "kill"]
    for i in kills:
        later = [j for j, ev in enumerate(scenario.events) if ev.kind == "kill" and j != i
                 and ev.service == scenario.events[i].service]
        if later:
            raise ConfigError(source, f"events[{later[0]}]", f"{scenario.events[i].service} is already killed by "
                              f"events[{i}]: a service dies once")

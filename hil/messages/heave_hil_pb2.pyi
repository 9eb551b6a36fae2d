from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Header(_message.Message):
    __slots__ = ("t", "seq", "boot", "publish_time_ns", "stream")
    T_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    BOOT_FIELD_NUMBER: _ClassVar[int]
    PUBLISH_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    STREAM_FIELD_NUMBER: _ClassVar[int]
    t: float
    seq: int
    boot: str
    publish_time_ns: int
    stream: str
    def __init__(self, t: _Optional[float] = ..., seq: _Optional[int] = ..., boot: _Optional[str] = ..., publish_time_ns: _Optional[int] = ..., stream: _Optional[str] = ...) -> None: ...

class PlantState(_message.Message):
    __slots__ = ("header", "q", "qd", "tool_local", "tool_global", "u_applied", "spool", "p_piston", "cylinder_position", "heave", "heave_rate", "heave_accel", "arm_state", "load_holding_open", "payload_global")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    Q_FIELD_NUMBER: _ClassVar[int]
    QD_FIELD_NUMBER: _ClassVar[int]
    TOOL_LOCAL_FIELD_NUMBER: _ClassVar[int]
    TOOL_GLOBAL_FIELD_NUMBER: _ClassVar[int]
    U_APPLIED_FIELD_NUMBER: _ClassVar[int]
    SPOOL_FIELD_NUMBER: _ClassVar[int]
    P_PISTON_FIELD_NUMBER: _ClassVar[int]
    CYLINDER_POSITION_FIELD_NUMBER: _ClassVar[int]
    HEAVE_FIELD_NUMBER: _ClassVar[int]
    HEAVE_RATE_FIELD_NUMBER: _ClassVar[int]
    HEAVE_ACCEL_FIELD_NUMBER: _ClassVar[int]
    ARM_STATE_FIELD_NUMBER: _ClassVar[int]
    LOAD_HOLDING_OPEN_FIELD_NUMBER: _ClassVar[int]
    PAYLOAD_GLOBAL_FIELD_NUMBER: _ClassVar[int]
    header: Header
    q: _containers.RepeatedScalarFieldContainer[float]
    qd: _containers.RepeatedScalarFieldContainer[float]
    tool_local: _containers.RepeatedScalarFieldContainer[float]
    tool_global: _containers.RepeatedScalarFieldContainer[float]
    u_applied: _containers.RepeatedScalarFieldContainer[float]
    spool: _containers.RepeatedScalarFieldContainer[float]
    p_piston: _containers.RepeatedScalarFieldContainer[float]
    cylinder_position: _containers.RepeatedScalarFieldContainer[float]
    heave: float
    heave_rate: float
    heave_accel: float
    arm_state: str
    load_holding_open: bool
    payload_global: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., q: _Optional[_Iterable[float]] = ..., qd: _Optional[_Iterable[float]] = ..., tool_local: _Optional[_Iterable[float]] = ..., tool_global: _Optional[_Iterable[float]] = ..., u_applied: _Optional[_Iterable[float]] = ..., spool: _Optional[_Iterable[float]] = ..., p_piston: _Optional[_Iterable[float]] = ..., cylinder_position: _Optional[_Iterable[float]] = ..., heave: _Optional[float] = ..., heave_rate: _Optional[float] = ..., heave_accel: _Optional[float] = ..., arm_state: _Optional[str] = ..., load_holding_open: _Optional[bool] = ..., payload_global: _Optional[_Iterable[float]] = ...) -> None: ...

class PlantMeasurement(_message.Message):
    __slots__ = ("header", "encoder_counts", "joint_angle", "telescope_position", "pendulum_gyro_rate", "pendulum_specific_force", "p_piston", "platform_leg_length", "arm_state", "mru")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    ENCODER_COUNTS_FIELD_NUMBER: _ClassVar[int]
    JOINT_ANGLE_FIELD_NUMBER: _ClassVar[int]
    TELESCOPE_POSITION_FIELD_NUMBER: _ClassVar[int]
    PENDULUM_GYRO_RATE_FIELD_NUMBER: _ClassVar[int]
    PENDULUM_SPECIFIC_FORCE_FIELD_NUMBER: _ClassVar[int]
    P_PISTON_FIELD_NUMBER: _ClassVar[int]
    PLATFORM_LEG_LENGTH_FIELD_NUMBER: _ClassVar[int]
    ARM_STATE_FIELD_NUMBER: _ClassVar[int]
    MRU_FIELD_NUMBER: _ClassVar[int]
    header: Header
    encoder_counts: _containers.RepeatedScalarFieldContainer[int]
    joint_angle: _containers.RepeatedScalarFieldContainer[float]
    telescope_position: float
    pendulum_gyro_rate: float
    pendulum_specific_force: _containers.RepeatedScalarFieldContainer[float]
    p_piston: _containers.RepeatedScalarFieldContainer[float]
    platform_leg_length: _containers.RepeatedScalarFieldContainer[float]
    arm_state: str
    mru: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., encoder_counts: _Optional[_Iterable[int]] = ..., joint_angle: _Optional[_Iterable[float]] = ..., telescope_position: _Optional[float] = ..., pendulum_gyro_rate: _Optional[float] = ..., pendulum_specific_force: _Optional[_Iterable[float]] = ..., p_piston: _Optional[_Iterable[float]] = ..., platform_leg_length: _Optional[_Iterable[float]] = ..., arm_state: _Optional[str] = ..., mru: _Optional[_Iterable[float]] = ...) -> None: ...

class PlatformState(_message.Message):
    __slots__ = ("header", "heave", "heave_rate", "heave_accel", "position", "orientation_rpy", "velocity", "acceleration", "leg_length", "profile", "ramping")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    HEAVE_FIELD_NUMBER: _ClassVar[int]
    HEAVE_RATE_FIELD_NUMBER: _ClassVar[int]
    HEAVE_ACCEL_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    ORIENTATION_RPY_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    ACCELERATION_FIELD_NUMBER: _ClassVar[int]
    LEG_LENGTH_FIELD_NUMBER: _ClassVar[int]
    PROFILE_FIELD_NUMBER: _ClassVar[int]
    RAMPING_FIELD_NUMBER: _ClassVar[int]
    header: Header
    heave: float
    heave_rate: float
    heave_accel: float
    position: _containers.RepeatedScalarFieldContainer[float]
    orientation_rpy: _containers.RepeatedScalarFieldContainer[float]
    velocity: _containers.RepeatedScalarFieldContainer[float]
    acceleration: _containers.RepeatedScalarFieldContainer[float]
    leg_length: _containers.RepeatedScalarFieldContainer[float]
    profile: str
    ramping: bool
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., heave: _Optional[float] = ..., heave_rate: _Optional[float] = ..., heave_accel: _Optional[float] = ..., position: _Optional[_Iterable[float]] = ..., orientation_rpy: _Optional[_Iterable[float]] = ..., velocity: _Optional[_Iterable[float]] = ..., acceleration: _Optional[_Iterable[float]] = ..., leg_length: _Optional[_Iterable[float]] = ..., profile: _Optional[str] = ..., ramping: _Optional[bool] = ...) -> None: ...

class ValveCommand(_message.Message):
    __slots__ = ("header", "u", "measurement_seq")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    U_FIELD_NUMBER: _ClassVar[int]
    MEASUREMENT_SEQ_FIELD_NUMBER: _ClassVar[int]
    header: Header
    u: _containers.RepeatedScalarFieldContainer[float]
    measurement_seq: int
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., u: _Optional[_Iterable[float]] = ..., measurement_seq: _Optional[int] = ...) -> None: ...

class ControllerStatus(_message.Message):
    __slots__ = ("header", "x_ref", "xd_ref", "qd_ref", "lqr_accel", "lqr_velocity", "lqr_offset", "q4_estimate", "q4_rate_estimate", "tool_measured", "valve_scale", "swing_damping")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    X_REF_FIELD_NUMBER: _ClassVar[int]
    XD_REF_FIELD_NUMBER: _ClassVar[int]
    QD_REF_FIELD_NUMBER: _ClassVar[int]
    LQR_ACCEL_FIELD_NUMBER: _ClassVar[int]
    LQR_VELOCITY_FIELD_NUMBER: _ClassVar[int]
    LQR_OFFSET_FIELD_NUMBER: _ClassVar[int]
    Q4_ESTIMATE_FIELD_NUMBER: _ClassVar[int]
    Q4_RATE_ESTIMATE_FIELD_NUMBER: _ClassVar[int]
    TOOL_MEASURED_FIELD_NUMBER: _ClassVar[int]
    VALVE_SCALE_FIELD_NUMBER: _ClassVar[int]
    SWING_DAMPING_FIELD_NUMBER: _ClassVar[int]
    header: Header
    x_ref: _containers.RepeatedScalarFieldContainer[float]
    xd_ref: _containers.RepeatedScalarFieldContainer[float]
    qd_ref: _containers.RepeatedScalarFieldContainer[float]
    lqr_accel: float
    lqr_velocity: float
    lqr_offset: float
    q4_estimate: float
    q4_rate_estimate: float
    tool_measured: _containers.RepeatedScalarFieldContainer[float]
    valve_scale: float
    swing_damping: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., x_ref: _Optional[_Iterable[float]] = ..., xd_ref: _Optional[_Iterable[float]] = ..., qd_ref: _Optional[_Iterable[float]] = ..., lqr_accel: _Optional[float] = ..., lqr_velocity: _Optional[float] = ..., lqr_offset: _Optional[float] = ..., q4_estimate: _Optional[float] = ..., q4_rate_estimate: _Optional[float] = ..., tool_measured: _Optional[_Iterable[float]] = ..., valve_scale: _Optional[float] = ..., swing_damping: _Optional[str] = ...) -> None: ...

class Health(_message.Message):
    __slots__ = ("header", "service", "loop_exec_p50_s", "loop_exec_max_s", "period_jitter_p99_s", "overruns", "rejected_inputs", "seq_gaps", "drops", "rate_hz")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SERVICE_FIELD_NUMBER: _ClassVar[int]
    LOOP_EXEC_P50_S_FIELD_NUMBER: _ClassVar[int]
    LOOP_EXEC_MAX_S_FIELD_NUMBER: _ClassVar[int]
    PERIOD_JITTER_P99_S_FIELD_NUMBER: _ClassVar[int]
    OVERRUNS_FIELD_NUMBER: _ClassVar[int]
    REJECTED_INPUTS_FIELD_NUMBER: _ClassVar[int]
    SEQ_GAPS_FIELD_NUMBER: _ClassVar[int]
    DROPS_FIELD_NUMBER: _ClassVar[int]
    RATE_HZ_FIELD_NUMBER: _ClassVar[int]
    header: Header
    service: str
    loop_exec_p50_s: float
    loop_exec_max_s: float
    period_jitter_p99_s: float
    overruns: int
    rejected_inputs: int
    seq_gaps: int
    drops: int
    rate_hz: float
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., service: _Optional[str] = ..., loop_exec_p50_s: _Optional[float] = ..., loop_exec_max_s: _Optional[float] = ..., period_jitter_p99_s: _Optional[float] = ..., overruns: _Optional[int] = ..., rejected_inputs: _Optional[int] = ..., seq_gaps: _Optional[int] = ..., drops: _Optional[int] = ..., rate_hz: _Optional[float] = ...) -> None: ...

class Event(_message.Message):
    __slots__ = ("header", "source", "kind", "detail")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    DETAIL_FIELD_NUMBER: _ClassVar[int]
    header: Header
    source: str
    kind: str
    detail: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., source: _Optional[str] = ..., kind: _Optional[str] = ..., detail: _Optional[str] = ...) -> None: ...

class Tick(_message.Message):
    __slots__ = ("header", "tick", "ticks_total", "phase", "detail")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    TICKS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    PHASE_FIELD_NUMBER: _ClassVar[int]
    DETAIL_FIELD_NUMBER: _ClassVar[int]
    header: Header
    tick: int
    ticks_total: int
    phase: str
    detail: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., tick: _Optional[int] = ..., ticks_total: _Optional[int] = ..., phase: _Optional[str] = ..., detail: _Optional[str] = ...) -> None: ...

class ArmRequest(_message.Message):
    __slots__ = ("header", "action", "note")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    NOTE_FIELD_NUMBER: _ClassVar[int]
    header: Header
    action: str
    note: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., action: _Optional[str] = ..., note: _Optional[str] = ...) -> None: ...

class ArmReply(_message.Message):
    __slots__ = ("accepted", "arm_state", "detail")
    ACCEPTED_FIELD_NUMBER: _ClassVar[int]
    ARM_STATE_FIELD_NUMBER: _ClassVar[int]
    DETAIL_FIELD_NUMBER: _ClassVar[int]
    accepted: bool
    arm_state: str
    detail: str
    def __init__(self, accepted: _Optional[bool] = ..., arm_state: _Optional[str] = ..., detail: _Optional[str] = ...) -> None: ...

class HeaderOnly(_message.Message):
    __slots__ = ("header",)
    HEADER_FIELD_NUMBER: _ClassVar[int]
    header: Header
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ...) -> None: ...

class SessionStart(_message.Message):
    __slots__ = ("header", "t0_ns", "periods_total", "mode")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    T0_NS_FIELD_NUMBER: _ClassVar[int]
    PERIODS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    header: Header
    t0_ns: int
    periods_total: int
    mode: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., t0_ns: _Optional[int] = ..., periods_total: _Optional[int] = ..., mode: _Optional[str] = ...) -> None: ...

class Setpoint(_message.Message):
    __slots__ = ("header", "target", "duration_s", "note")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    TARGET_FIELD_NUMBER: _ClassVar[int]
    DURATION_S_FIELD_NUMBER: _ClassVar[int]
    NOTE_FIELD_NUMBER: _ClassVar[int]
    header: Header
    target: _containers.RepeatedScalarFieldContainer[float]
    duration_s: float
    note: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., target: _Optional[_Iterable[float]] = ..., duration_s: _Optional[float] = ..., note: _Optional[str] = ...) -> None: ...

class SetpointReply(_message.Message):
    __slots__ = ("accepted", "detail", "start", "start_t", "duration_s")
    ACCEPTED_FIELD_NUMBER: _ClassVar[int]
    DETAIL_FIELD_NUMBER: _ClassVar[int]
    START_FIELD_NUMBER: _ClassVar[int]
    START_T_FIELD_NUMBER: _ClassVar[int]
    DURATION_S_FIELD_NUMBER: _ClassVar[int]
    accepted: bool
    detail: str
    start: _containers.RepeatedScalarFieldContainer[float]
    start_t: float
    duration_s: float
    def __init__(self, accepted: _Optional[bool] = ..., detail: _Optional[str] = ..., start: _Optional[_Iterable[float]] = ..., start_t: _Optional[float] = ..., duration_s: _Optional[float] = ...) -> None: ...

class LoopTiming(_message.Message):
    __slots__ = ("header", "measurement_seq", "measurement_publish_ns", "command_receive_ns", "deadline_missed", "commands_received", "wake_late_s")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    MEASUREMENT_SEQ_FIELD_NUMBER: _ClassVar[int]
    MEASUREMENT_PUBLISH_NS_FIELD_NUMBER: _ClassVar[int]
    COMMAND_RECEIVE_NS_FIELD_NUMBER: _ClassVar[int]
    DEADLINE_MISSED_FIELD_NUMBER: _ClassVar[int]
    COMMANDS_RECEIVED_FIELD_NUMBER: _ClassVar[int]
    WAKE_LATE_S_FIELD_NUMBER: _ClassVar[int]
    header: Header
    measurement_seq: int
    measurement_publish_ns: int
    command_receive_ns: int
    deadline_missed: bool
    commands_received: int
    wake_late_s: float
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., measurement_seq: _Optional[int] = ..., measurement_publish_ns: _Optional[int] = ..., command_receive_ns: _Optional[int] = ..., deadline_missed: _Optional[bool] = ..., commands_received: _Optional[int] = ..., wake_late_s: _Optional[float] = ...) -> None: ...

class InjectRequest(_message.Message):
    __slots__ = ("header", "action", "spec_toml", "source", "base_dir", "at_s", "fade_s", "note")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    SPEC_TOML_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    BASE_DIR_FIELD_NUMBER: _ClassVar[int]
    AT_S_FIELD_NUMBER: _ClassVar[int]
    FADE_S_FIELD_NUMBER: _ClassVar[int]
    NOTE_FIELD_NUMBER: _ClassVar[int]
    header: Header
    action: str
    spec_toml: str
    source: str
    base_dir: str
    at_s: float
    fade_s: float
    note: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., action: _Optional[str] = ..., spec_toml: _Optional[str] = ..., source: _Optional[str] = ..., base_dir: _Optional[str] = ..., at_s: _Optional[float] = ..., fade_s: _Optional[float] = ..., note: _Optional[str] = ...) -> None: ...

class InjectReply(_message.Message):
    __slots__ = ("accepted", "detail", "start_t", "fade_s", "spec_json")
    ACCEPTED_FIELD_NUMBER: _ClassVar[int]
    DETAIL_FIELD_NUMBER: _ClassVar[int]
    START_T_FIELD_NUMBER: _ClassVar[int]
    FADE_S_FIELD_NUMBER: _ClassVar[int]
    SPEC_JSON_FIELD_NUMBER: _ClassVar[int]
    accepted: bool
    detail: str
    start_t: float
    fade_s: float
    spec_json: str
    def __init__(self, accepted: _Optional[bool] = ..., detail: _Optional[str] = ..., start_t: _Optional[float] = ..., fade_s: _Optional[float] = ..., spec_json: _Optional[str] = ...) -> None: ...

class ClockReply(_message.Message):
    __slots__ = ("header", "service", "host", "receive_time_ns", "transmit_time_ns")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SERVICE_FIELD_NUMBER: _ClassVar[int]
    HOST_FIELD_NUMBER: _ClassVar[int]
    RECEIVE_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    TRANSMIT_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    header: Header
    service: str
    host: str
    receive_time_ns: int
    transmit_time_ns: int
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., service: _Optional[str] = ..., host: _Optional[str] = ..., receive_time_ns: _Optional[int] = ..., transmit_time_ns: _Optional[int] = ...) -> None: ...

class ClockDiagnostic(_message.Message):
    __slots__ = ("header", "service", "host", "boot", "offset_ns", "rtt_ns", "uncertainty_ns", "round_offset_ns", "round_rtt_ns", "window_samples", "alarm")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SERVICE_FIELD_NUMBER: _ClassVar[int]
    HOST_FIELD_NUMBER: _ClassVar[int]
    BOOT_FIELD_NUMBER: _ClassVar[int]
    OFFSET_NS_FIELD_NUMBER: _ClassVar[int]
    RTT_NS_FIELD_NUMBER: _ClassVar[int]
    UNCERTAINTY_NS_FIELD_NUMBER: _ClassVar[int]
    ROUND_OFFSET_NS_FIELD_NUMBER: _ClassVar[int]
    ROUND_RTT_NS_FIELD_NUMBER: _ClassVar[int]
    WINDOW_SAMPLES_FIELD_NUMBER: _ClassVar[int]
    ALARM_FIELD_NUMBER: _ClassVar[int]
    header: Header
    service: str
    host: str
    boot: str
    offset_ns: int
    rtt_ns: int
    uncertainty_ns: int
    round_offset_ns: int
    round_rtt_ns: int
    window_samples: int
    alarm: bool
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., service: _Optional[str] = ..., host: _Optional[str] = ..., boot: _Optional[str] = ..., offset_ns: _Optional[int] = ..., rtt_ns: _Optional[int] = ..., uncertainty_ns: _Optional[int] = ..., round_offset_ns: _Optional[int] = ..., round_rtt_ns: _Optional[int] = ..., window_samples: _Optional[int] = ..., alarm: _Optional[bool] = ...) -> None: ...

class RejectedInput(_message.Message):
    __slots__ = ("header", "key", "why", "payload", "receive_time_ns")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    KEY_FIELD_NUMBER: _ClassVar[int]
    WHY_FIELD_NUMBER: _ClassVar[int]
    PAYLOAD_FIELD_NUMBER: _ClassVar[int]
    RECEIVE_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    header: Header
    key: str
    why: str
    payload: bytes
    receive_time_ns: int
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., key: _Optional[str] = ..., why: _Optional[str] = ..., payload: _Optional[bytes] = ..., receive_time_ns: _Optional[int] = ...) -> None: ...

class RecordingLoss(_message.Message):
    __slots__ = ("header", "topic", "boot", "first_seq", "last_seq", "count", "after_t", "before_t")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    TOPIC_FIELD_NUMBER: _ClassVar[int]
    BOOT_FIELD_NUMBER: _ClassVar[int]
    FIRST_SEQ_FIELD_NUMBER: _ClassVar[int]
    LAST_SEQ_FIELD_NUMBER: _ClassVar[int]
    COUNT_FIELD_NUMBER: _ClassVar[int]
    AFTER_T_FIELD_NUMBER: _ClassVar[int]
    BEFORE_T_FIELD_NUMBER: _ClassVar[int]
    header: Header
    topic: str
    boot: str
    first_seq: int
    last_seq: int
    count: int
    after_t: float
    before_t: float
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., topic: _Optional[str] = ..., boot: _Optional[str] = ..., first_seq: _Optional[int] = ..., last_seq: _Optional[int] = ..., count: _Optional[int] = ..., after_t: _Optional[float] = ..., before_t: _Optional[float] = ...) -> None: ...

class RecorderStatus(_message.Message):
    __slots__ = ("header", "path", "messages_received", "messages_written", "payload_bytes_written", "file_bytes", "dropped", "lost", "held", "receive_rate_hz")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    PATH_FIELD_NUMBER: _ClassVar[int]
    MESSAGES_RECEIVED_FIELD_NUMBER: _ClassVar[int]
    MESSAGES_WRITTEN_FIELD_NUMBER: _ClassVar[int]
    PAYLOAD_BYTES_WRITTEN_FIELD_NUMBER: _ClassVar[int]
    FILE_BYTES_FIELD_NUMBER: _ClassVar[int]
    DROPPED_FIELD_NUMBER: _ClassVar[int]
    LOST_FIELD_NUMBER: _ClassVar[int]
    HELD_FIELD_NUMBER: _ClassVar[int]
    RECEIVE_RATE_HZ_FIELD_NUMBER: _ClassVar[int]
    header: Header
    path: str
    messages_received: int
    messages_written: int
    payload_bytes_written: int
    file_bytes: int
    dropped: int
    lost: int
    held: int
    receive_rate_hz: float
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., path: _Optional[str] = ..., messages_received: _Optional[int] = ..., messages_written: _Optional[int] = ..., payload_bytes_written: _Optional[int] = ..., file_bytes: _Optional[int] = ..., dropped: _Optional[int] = ..., lost: _Optional[int] = ..., held: _Optional[int] = ..., receive_rate_hz: _Optional[float] = ...) -> None: ...

"""One recording opened for review: its streams as columns, its metadata, its metrics.

Built on :func:`hil.recording.session_file.load_session` (the same series ``hil metrics`` uses) and on
:mod:`hil.recording.reader` (the independent ``mcap`` reader), so a review never re-derives
what the recording already says.
"""
from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hil.recording.session_file import METADATA_NAME, RecordingError
from hil.review import metrics as metrics_mod
from hil.review.series import SessionSeries, load_session
from hil.scenario.schema import Scenario

# Keys of the "hil.session" metadata record that hold JSON rather than plain text.
_JSON_METADATA_KEYS = ("config", "hosts", "clock_offsets_ns")
# Event kinds that mean data was lost somewhere in the session.
_LOSS_EVENT_KINDS = ("recorder_drop", "seq_gap", "deadline_missed")


class ReviewError(RecordingError):
    """A recording that cannot be reviewed; the message says which file and why."""


def pendulum_period_from_config(config: dict) -> float:
    """The plant's true small-angle pendulum period, as ``hil metrics`` computes it."""
    payload = config["rig"]["payload"]
    return metrics_mod.pendulum_period_s(payload["com_distance_m"],
                                         payload["mass_kg"] * config["plant_truth"]["payload_mass_scale"],
                                         payload["inertia_com_kgm2"])


def figure_kinds(scenario: Scenario) -> tuple[str, ...]:
    """Which of the paper's figures a scenario reproduces: hold without heave -> Fig. 8,
    a line -> Figs. 9-10, any platform motion -> Fig. 11; ship to ship ([target]) -> its relative motion figure."""
    kinds = []
    if scenario.task.kind == "hold" and scenario.platform.profile == "none":
        kinds.append("fig08")
    if scenario.task.kind == "line":
        kinds.append("fig09_10")
    if scenario.platform.profile != "none":
        kinds.append("fig11")
    if scenario.target is not None:
        kinds.append("ship_to_ship")
    return tuple(kinds)


class Streams(Mapping):
    """topic -> {column name -> numpy array (or list for strings / nested messages)}.

    Decoded on first access and cached; iterating lists every topic of the recording.
    Column names are the reader's: dotted for nested fields ("header.t"), plus
    "log_time_ns", "publish_time_ns" and "sequence" of the MCAP message records.
    """

    def __init__(self, recording: Any) -> None:
        self._recording = recording
        self._cache: dict[str, dict[str, Any]] = {}

    def __getitem__(self, topic: str) -> dict[str, Any]:
        cached = self._cache.get(topic)
        if cached is None:
            stream = self._recording.stream(topic)  # KeyError names the topics there are
            cached = {name: stream[name] for name in stream.columns}
            self._cache[topic] = cached
        return cached

    def __iter__(self) -> Iterator[str]:
        return iter(self._recording.topics)

    def __len__(self) -> int:
        return len(self._recording.topics)

    def raw(self, topic: str):
        """The reader's :class:`hil.recording.reader.Stream` (messages, lazy columns)."""
        return self._recording.stream(topic)


@dataclass(frozen=True)
class StreamInfo:
    topic: str
    schema_name: str
    messages: int
    seq_gaps: int  # messages missing per header.seq within one sender run (0 without a header)
    undecodable: int


class ReviewSession:
    """A recording opened with :func:`hil.review.open_session`."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            series, scenario, config, recording = load_session(self.path)
        except RecordingError as exc:
            raise ReviewError(str(exc)) from exc
        self.series: SessionSeries = series
        self.scenario: Scenario = scenario
        self.config: dict = config
        self.recording = recording
        self.streams = Streams(recording)
        self.truncated: bool = bool(recording.truncated)
        self.session_name: str = scenario.recording.session
        self.pendulum_period_s = pendulum_period_from_config(config)
        self.figure_kinds = figure_kinds(scenario)
        self._metrics: dict | None = None
        self._verdict = None
        self._log_to_t: tuple | None = None

    # -- what the recording says ------------------------------------------------------------
    @property
    def name(self) -> str:
        """The scenario name (the legend of the figures)."""
        return self.scenario.name

    @property
    def metadata(self) -> dict[str, Any]:
        """The "hil.session" metadata record with its JSON values parsed (config, hosts,
        clock_offsets_ns), plus any other metadata records under their own names."""
        raw = self.recording.metadata
        out: dict[str, Any] = {}
        for key, value in raw.get(METADATA_NAME, {}).items():
            out[key] = _parse_json(value) if key in _JSON_METADATA_KEYS else value
        others = {name: dict(record) for name, record in raw.items() if name != METADATA_NAME}
        if others:
            out["other_records"] = others
        return out

    @property
    def metrics(self) -> dict:
        """The same metrics as ``hil metrics`` (see :mod:`hil.review.metrics`)."""
        if self._metrics is None:
            self._metrics = metrics_mod.compute(self.series, self.scenario, self.pendulum_period_s)
        return self._metrics

    def t_of_log_ns(self, log_ns: int) -> float:
        """Session time of a recorder log time, by the plant's measurements (every period has one)."""
        if self._log_to_t is None:
            log, t = np.zeros(0), np.zeros(0)
            for topic in self.recording.topics:
                if topic.endswith("/plant/measurement") or topic.endswith("/plant/state"):
                    stream = self.recording.stream(topic)
                    if len(stream) > 1:
                        log, t = stream["log_time_ns"].astype(float), stream["header.t"]
                        break
            self._log_to_t = (log, t)
        log, t = self._log_to_t
        if len(log) < 2:
            return float("nan")
        # Beyond either end: the same rate as within (a lost range may be the session's first or last part).
        slope = (t[-1] - t[0]) / (log[-1] - log[0]) if log[-1] > log[0] else 1e-9
        if log_ns < log[0]:
            return float(t[0] + (log_ns - log[0]) * slope)
        if log_ns > log[-1]:
            return float(t[-1] + (log_ns - log[-1]) * slope)
        return float(np.interp(log_ns, log, t))

    @property
    def damaged(self) -> bool:
        """Part of the file did not verify (hil.recording.integrity): what it held was not read."""
        return bool(self.recording.damaged)

    def damage(self) -> list[dict]:
        """Every stream loss of a damaged or torn file, in session time: topic, count, from/to s, why."""
        out = []
        for loss in self.recording.losses:
            first = self.t_of_log_ns(loss.first_log_ns) if loss.first_log_ns is not None else None
            last = self.t_of_log_ns(loss.last_log_ns) if loss.last_log_ns is not None else first
            out.append({"topic": loss.topic, "messages": loss.count, "from_s": first, "to_s": last,
                        "reason": loss.reason})
        return out

    def damage_intervals(self) -> list[tuple[float, float]]:
        """(from, to) s of every lost range with known times, merged, for the figures' time axes."""
        spans = sorted((d["from_s"], d["to_s"]) for d in self.damage()
                       if d["from_s"] is not None and not math.isnan(d["from_s"]))
        merged: list[tuple[float, float]] = []
        for a, b in spans:
            if merged and a <= merged[-1][1]:
                merged[-1] = (merged[-1][0], max(merged[-1][1], b))
            else:
                merged.append((a, b))
        return merged

    def damage_lines(self) -> list[str]:
        return self.recording.damage_lines(self.t_of_log_ns)

    @property
    def verdict(self):
        """How the adapter spent the session: armed share, SAFE and missed-deadline intervals, the
        runner's summary line (hil.review.verdict)."""
        if self._verdict is None:
            from hil.review.verdict import of_recording

            self._verdict = of_recording(self.recording, self.session_name, self.scenario, armed_expected=False)
        return self._verdict

    def frame(self, topic: str):
        """One stream as a pandas DataFrame (needs pandas, which heave-hil does not depend on).
        Vector columns are split into "name[0]", "name[1]", ..."""
        try:
            import pandas as pd
        except ImportError as exc:
            raise ImportError("ReviewSession.frame needs pandas (pip install pandas); "
                              "ReviewSession.streams gives the same columns as numpy arrays") from exc
        columns: dict[str, Any] = {}
        for name, values in self.streams[topic].items():
            if isinstance(values, np.ndarray) and values.ndim == 2:
                for i in range(values.shape[1]):
                    columns[f"{name}[{i}]"] = values[:, i]
            else:
                columns[name] = values
        return pd.DataFrame(columns)

    def stream_table(self) -> list[StreamInfo]:
        """Every stream with its message count and sequence gaps (lost messages)."""
        table = []
        for info in self.recording.channels.values():
            gaps, undecodable = 0, 0
            if info.schema_name.startswith("heave_hil."):
                stream = self.recording.stream(info.topic)
                undecodable = stream.undecodable
                if "header.seq" in stream and len(stream):
                    gaps = _seq_gaps(stream["header.boot"], stream["header.seq"])
            table.append(StreamInfo(info.topic, info.schema_name, info.message_count, gaps, undecodable))
        return table

    def drops(self) -> dict[str, Any]:
        """What the session lost: header.seq gaps per stream, loss events, and the largest
        cumulative counter (drops, seq_gaps, overruns) of every health/status stream."""
        gaps = {s.topic: s.seq_gaps for s in self.stream_table() if s.seq_gaps}
        loss_events: dict[str, int] = {}
        counters: dict[str, int] = {}
        for info in self.recording.channels.values():
            if not info.schema_name.startswith("heave_hil."):
                continue
            stream = self.recording.stream(info.topic)
            if info.topic.endswith("/events") and "kind" in stream:
                for kind in stream["kind"]:
                    if kind in _LOSS_EVENT_KINDS:
                        loss_events[kind] = loss_events.get(kind, 0) + 1
            for column in ("drops", "dropped", "seq_gaps", "overruns"):
                if column in stream and len(stream) and not info.topic.endswith("/events"):
                    counters[f"{info.topic}:{column}"] = int(np.max(stream[column]))
        return {"seq_gaps": gaps, "loss_events": loss_events, "drop_counters": counters,
                "truncated": self.truncated, "read_error": self.recording.read_error}

    def events(self) -> list[tuple[float, str, str, str]]:
        """(t, source, kind, detail) of every event, in time order."""
        out = []
        for topic in self.recording.topics:
            if topic.endswith("/events"):
                cols = self.streams[topic]
                out.extend(zip(cols["header.t"].tolist(), cols["source"], cols["kind"], cols["detail"]))
        return sorted(out)

    def __repr__(self) -> str:
        state = ", truncated" if self.truncated else ""
        return f"ReviewSession({str(self.path)!r}, {self.name}{state}, {len(self.series.t_s)} periods)"


def open_session(path: str | Path) -> ReviewSession:
    """Open a heave-hil recording for review (raises :class:`ReviewError` when it is not one)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    return ReviewSession(path)


def json_safe(value: Any) -> Any:
    """NaN and infinities become None (JSON has neither); numpy scalars become Python ones."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _parse_json(text: str) -> Any:
    try:
        return json.loads(text)
    except (TypeError, ValueError):
        return text


def _seq_gaps(boots: list[str], seqs: np.ndarray) -> int:
    """Messages missing per header.seq, counted within each sender run (boot)."""
    boots_arr = np.asarray(boots)
    missing = 0
    for boot in dict.fromkeys(boots):
        s = np.sort(seqs[boots_arr == boot].astype(np.int64))
        missing += int(s[-1] - s[0] + 1 - len(np.unique(s)))
    return missing

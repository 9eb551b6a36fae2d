"""`hil review` and hil.review: figures per scenario kind, the .rrd read back, rerun's own MCAP
conversion of our recordings, truncated and foreign files, the HTML page (rendered by a real
browser when one is installed). Short recordings keep the module well under 40 s."""
from __future__ import annotations

import base64
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

os.environ["RERUN_ANALYTICS"] = "0"  # before rerun is imported anywhere in this process

from hil.cli import main as cli  # noqa: E402
from hil.progress import Progress  # noqa: E402
from hil.review import ReviewError, open_session  # noqa: E402
from hil.review import metrics as metrics_mod  # noqa: E402
from hil.review.report import open_viewer, review  # noqa: E402
from hil.review.rrd import TIMELINE, VIZ_RATE_HZ, write_rrd  # noqa: E402
from hil.review.series import load_session  # noqa: E402
from hil.scenario.schema import load_scenario  # noqa: E402
from hil.sim.session import simulate  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SHORT = {  # scenario -> overrides that keep it short but still of its kind
    "paper-a": ["duration_s=3.0"],
    "paper-a-off": ["duration_s=3.0"],
    "paper-b": ["duration_s=3.0", "task.move_start_s=0.5", "task.move_duration_s=1.5"],
    "paper-c": ["duration_s=11.0", "platform.ramp_s=1.0"],  # C metrics start at 10 s
}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("rec")
    out = {}
    for name, overrides in SHORT.items():
        out[name] = root / f"{name}.mcap"
        simulate(load_scenario(name, overrides), out[name])
    return out


@pytest.fixture(scope="module")
def truncated(recordings, tmp_path_factory) -> Path:
    data = recordings["paper-c"].read_bytes()
    path = tmp_path_factory.mktemp("torn") / "paper-c-torn.mcap"
    path.write_bytes(data[: int(len(data) * 0.7)])
    return path


def _rrd_rows(path: Path) -> tuple[Counter, dict[str, set[str]], dict[str, object]]:
    """Rows per entity (non-static chunks), component column names, and one record batch each."""
    import rerun.chunk

    rows: Counter = Counter()
    columns: dict[str, set[str]] = {}
    batches: dict[str, object] = {}
    for chunk in rerun.chunk.RrdReader(path).stream().to_chunks():
        batch = chunk.to_record_batch()
        columns.setdefault(chunk.entity_path, set()).update(batch.schema.names)
        if not chunk.is_static:
            rows[chunk.entity_path] += chunk.num_rows
            batches.setdefault(chunk.entity_path, batch)
    return rows, columns, batches


# -- the API -------------------------------------------------------------------------------------
def test_open_session_gives_streams_metadata_and_the_same_metrics_as_hil_metrics(recordings):
    s = open_session(recordings["paper-c"])
    series, scenario, config, _ = load_session(recordings["paper-c"])
    payload = config["rig"]["payload"]
    period = metrics_mod.pendulum_period_s(payload["com_distance_m"],
                                           payload["mass_kg"] * config["plant_truth"]["payload_mass_scale"],
                                           payload["inertia_com_kgm2"])
    assert s.metrics == metrics_mod.compute(series, scenario, period)
    topic = f"hil/{s.session_name}/plant/state"
    assert topic in s.streams and len(s.streams) == len(s.recording.topics)
    state = s.streams[topic]
    assert state["q"].shape == (len(state["header.t"]), 4)
    np.testing.assert_array_equal(state["heave"], series.heave_m)
    assert s.metadata["config"]["scenario"]["name"] == "paper-c"
    assert isinstance(s.metadata["clock_offsets_ns"], dict) and isinstance(s.metadata["hosts"], dict)
    assert s.figure_kinds == ("fig11",) and not s.truncated
    with pytest.raises(KeyError, match="no topic"):
        s.streams["hil/nowhere/plant/state"]


def test_frame_needs_pandas_only_when_called(recordings):
    s = open_session(recordings["paper-a"])
    topic = f"hil/{s.session_name}/controller/status"
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pandas"):
            s.frame(topic)
    else:
        frame = s.frame(topic)
        assert "x_ref[0]" in frame.columns and len(frame) == len(s.streams[topic]["header.t"])


def test_a_file_without_our_metadata_is_a_clear_error(tmp_path):
    from hil.messages import Event
    from hil.recording.writer import McapRecorder

    foreign = tmp_path / "foreign.mcap"
    with McapRecorder(foreign) as rec:
        rec.add_channel("some/topic", Event)
    with pytest.raises(ReviewError, match="no 'hil.session' metadata.*not a heave-hil session"):
        open_session(foreign)
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("hello")
    with pytest.raises(ReviewError, match="not an MCAP file"):
        open_session(not_mcap)
    err = io.StringIO()
    sys_stderr, sys.stderr = sys.stderr, err
    try:
        assert cli.main(["review", str(foreign), "--quiet"]) == 2
    finally:
        sys.stderr = sys_stderr
    assert "not a heave-hil session" in err.getvalue()


# -- figures -------------------------------------------------------------------------------------
@pytest.mark.parametrize("names, expected", [
    (["paper-a"], {"fig08"}),
    (["paper-b"], {"fig09_10"}),
    (["paper-c"], {"fig11"}),
    (["paper-a", "paper-a-off", "paper-b", "paper-c"], {"fig08", "fig09_10", "fig11"}),
])
def test_figures_follow_the_scenario_kind(recordings, tmp_path, names, expected):
    result = review([recordings[n] for n in names], tmp_path, rrd=False, progress=False)
    assert set(result.figures) == expected
    for png in result.figures.values():
        data = png.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 20_000
    document = json.loads(result.metrics_json.read_text())
    assert [f["scenario"] for f in document["files"]] == names


# -- the .rrd ------------------------------------------------------------------------------------
def test_rrd_holds_time_series_and_the_moving_rig(recordings, tmp_path):
    s = open_session(recordings["paper-c"])
    path = write_rrd(s, tmp_path / "c.rrd", progress=False)
    rows, columns, batches = _rrd_rows(path)
    n = len(s.streams[f"hil/{s.session_name}/plant/state"]["header.t"])
    viz_rows = -(-n // round(1.0 / (VIZ_RATE_HZ * 0.005)))  # 200 Hz control decimated to 50 Hz
    assert rows["/streams/plant/state/q"] == n
    assert rows["/streams/plant/state/heave"] == n
    assert rows["/streams/controller/command/u"] == n
    assert rows["/streams/controller/status/lqr_velocity"] == n
    assert rows["/world/platform"] == viz_rows
    assert rows["/world/platform/crane"] == viz_rows
    assert rows["/world/platform/crane/payload"] == viz_rows
    assert rows["/events"] >= 1
    assert "/world/platform/deck" in columns
    assert {"Transform3D:translation", "Transform3D:quaternion"} <= columns["/world/platform"]
    assert "LineStrips3D:strips" in columns["/world/platform/crane"]
    assert "Points3D:positions" in columns["/world/platform/crane/payload"]
    q = batches["/streams/plant/state/q"]
    assert str(q.schema.field(TIMELINE).type) == "duration[ns]"
    assert len(q.column(q.schema.names.index("Scalars:scalars"))[0]) == 4  # one series per joint
    verify = subprocess.run([_rerun_cli(), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60,
                            env=dict(os.environ, RERUN_ANALYTICS="0"))
    assert verify.returncode == 0, verify.stderr
    crane = batches["/world/platform/crane"]
    strips = crane.column(crane.schema.names.index("LineStrips3D:strips"))
    assert len(strips[0]) == 1 and len(strips[0][0]) == 4  # one strip: base, joint 2, tool, payload
    # the crane's URDF, loaded by rerun, moved per sample by its joints (q4 as the swing joint's angle from the boom)
    from hil.review.urdf import JOINTS, swing_joint_rad

    assert "/world/heave_hil_crane/visual_geometries/payload/visual_0" in columns
    for joint in JOINTS:
        assert rows[f"/world/crane_joints/{joint}"] == viz_rows, joint
    swing = batches["/world/crane_joints/payload_swing"]
    assert {"Transform3D:parent_frame", "Transform3D:child_frame"} <= set(swing.schema.names)
    t_ns = np.asarray(swing.column(swing.schema.names.index(TIMELINE)).cast("int64"))
    xyzw = np.asarray(swing.column(swing.schema.names.index("Transform3D:quaternion")).to_pylist())[:, 0, :]
    angle = -2 * np.arctan2(xyzw[:, 1], xyzw[:, 3])  # about -y (hil.review.urdf)
    state = s.streams[f"hil/{s.session_name}/plant/state"]
    at = np.searchsorted(np.asarray(state["header.t"]), t_ns * 1e-9 - 1e-9)
    q = np.asarray(state["q"])[at]
    expected = swing_joint_rad((q[:, 0], q[:, 1], q[:, 2], q[:, 3]))
    assert np.allclose(np.angle(np.exp(1j * (angle - expected))), 0.0, atol=1e-6)  # float32 quaternions


def _rerun_cli() -> str:
    exe = Path(sys.executable).with_name("rerun")
    return str(exe) if exe.exists() else (shutil.which("rerun") or pytest.skip("no rerun CLI next to the interpreter"))


def test_rerun_mcap_convert_decodes_our_recording(recordings, tmp_path):
    out = tmp_path / "converted.rrd"
    subprocess.run([_rerun_cli(), "mcap", "convert", str(recordings["paper-b"]), "-o", str(out)],
                   check=True, capture_output=True, timeout=60, env=dict(os.environ, RERUN_ANALYTICS="0"))
    rows, columns, batches = _rrd_rows(out)
    s = open_session(recordings["paper-b"])
    base = f"/hil/{s.session_name}"
    counts = {info.topic: info.message_count for info in s.recording.channels.values()}
    state = batches[f"{base}/plant/state"]
    message = state.schema.field("heave_hil.PlantState:message").type
    assert rows[f"{base}/plant/state"] == counts[f"hil/{s.session_name}/plant/state"]
    assert "q" in str(message) and "tool_global" in str(message)  # decoded as a struct, not a blob
    assert "heave_hil.ControllerStatus:message" in columns[f"{base}/controller/status"]
    assert {"Transform3D:translation", "Transform3D:quaternion"} <= columns[f"{base}/viz/platform"]
    assert rows[f"{base}/viz/platform"] == counts[f"hil/{s.session_name}/viz/platform"]


# -- truncated recordings ------------------------------------------------------------------------
def test_truncated_recording_is_reviewed_as_far_as_it_reads(recordings, truncated, tmp_path, capsys):
    assert cli.main(["review", str(truncated), "--out-dir", str(tmp_path), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "truncated recording" in captured.err and "hil recover" in captured.err
    assert "lasting_tool_offset_m" in captured.out and "(truncated)" in captured.out
    document = json.loads((tmp_path / "metrics.json").read_text())
    assert document["files"][0]["truncated"] is True
    full, torn = open_session(recordings["paper-c"]), open_session(truncated)
    assert 0 < len(torn.series.t_s) < len(full.series.t_s)
    assert 0 < document["files"][0]["metrics"]["duration_s"] < full.metrics["duration_s"]
    assert (tmp_path / "fig11_heave_tracking.png").exists() and (tmp_path / "paper-c-torn.rrd").exists()


@pytest.fixture(scope="module")
def damaged(recordings, tmp_path_factory) -> tuple[Path, int]:
    """paper-c with bytes flipped inside one chunk in the middle of the session: (file, that chunk's offset)."""
    from hil.recording.integrity import verify

    data = bytearray(recordings["paper-c"].read_bytes())
    chunks = verify(bytes(data)).chunks
    middle = chunks[len(chunks) // 2]
    for k in (40, 41, 97):
        data[middle.offset + middle.length - k] ^= 0x5A
    path = tmp_path_factory.mktemp("damaged") / "paper-c-damaged.mcap"
    path.write_bytes(bytes(data))
    return path, middle.offset


def test_a_damaged_recording_is_refused_unless_allowed_and_then_every_loss_is_stated(recordings, damaged, tmp_path,
                                                                                     capsys):
    path, _ = damaged
    assert cli.main(["review", str(path), "--out-dir", str(tmp_path / "no"), "--quiet"]) == cli.DAMAGED_EXIT
    err = capsys.readouterr().err
    first = err.splitlines()[0]
    assert first.startswith("hil review: WARNING: ") and "damaged recording" in first, err
    assert ("chunk CRC mismatch" in err or "chunk does not decompress" in err) and "--allow-damaged" in err
    assert not (tmp_path / "no").exists()  # nothing written from a damaged file without consent
    assert cli.main(["metrics", str(path)]) == cli.DAMAGED_EXIT
    capsys.readouterr()

    assert cli.main(["review", str(path), "--out-dir", str(tmp_path), "--quiet", "--allow-damaged"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("WARNING: ") and "messages lost between t = " in err, err
    document = json.loads((tmp_path / "metrics.json").read_text())["files"][0]
    assert document["damaged"] is True and document["losses"]
    full, hurt = open_session(recordings["paper-c"]), open_session(path)
    lost = {d["topic"]: d for d in document["losses"]}
    for topic, loss in lost.items():  # every stated count is exactly what is missing from that stream
        assert len(full.recording.stream(topic)) - len(hurt.recording.stream(topic)) == loss["messages"], topic
        assert 0 < loss["from_s"] <= loss["to_s"] < 11.0
    state = hurt.recording.stream("hil/local/plant/state")
    assert set(state["header.seq"]) < set(full.recording.stream("hil/local/plant/state")["header.seq"])
    assert hurt.damage_intervals() and (tmp_path / "fig11_heave_tracking.png").exists()


# -- the HTML page -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def html_review(recordings, truncated, tmp_path_factory):
    out = tmp_path_factory.mktemp("html")
    return review([recordings["paper-a"], recordings["paper-a-off"], truncated], out, html=True, rrd=False,
                  progress=False)


def test_html_page_has_metrics_figures_and_metadata(html_review):
    page = html_review.html.read_text()
    s = html_review.sessions[0]
    assert "A_settle_time_s" in page and f"{s.metrics['q4_peak_deg']:.6g}" in page
    images = page.count('src="data:image/png;base64,')
    assert images == len(html_review.figures) == 2  # Fig. 8 (a, a-off) and Fig. 11 (the torn c)
    start = page.index("data:image/png;base64,") + len("data:image/png;base64,")
    assert base64.b64decode(page[start:page.index('"', start)]).startswith(PNG_MAGIC)
    for text in (s.metadata["git_revision"], "clock offsets", "seq gaps", "resolved config", "is truncated"):
        assert text in page
    assert "http://" not in page.replace("http://www.w3.org", "") and "<script" not in page  # self-contained


# What the browser test adds to a copy of the page (the page itself has no script): every error event
# (a script's, or a resource that failed) and console.error call, then on load the figures' state, the
# metrics table's cells and every resource the page fetched, written into the DOM that --dump-dom prints.
_PROBE_HEAD = """<script>window.__errors = [];
addEventListener("error", e => __errors.push(String(e.message || (e.target && (e.target.src || e.target.href)) || "error")), true);
const __consoleError = console.error; console.error = (...a) => { __errors.push(a.join(" ")); __consoleError(...a); };
</script>"""
_PROBE_BODY = """<script>addEventListener("load", () => {
  const figures = [...document.images].map(i => ({alt: i.alt, loaded: i.complete && i.naturalWidth > 0}));
  const table = [...document.getElementById("metrics").rows].map(r => [...r.cells].map(c => c.textContent));
  const fetched = performance.getEntriesByType("resource").map(e => e.name);
  const out = document.createElement("pre"); out.id = "__probe";
  out.textContent = JSON.stringify({figures, table, fetched, errors: __errors});
  document.body.appendChild(out);
});</script>"""
BROWSER_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync")


def _cell(value) -> str:
    """A metrics.json value as the page's table writes it (hil.review.html._fmt; NaN is null in the JSON)."""
    if isinstance(value, float):
        return f"{value:.6g}"
    return "-" if value is None else str(value)


def test_html_page_renders_in_a_real_browser(html_review, tmp_path):
    import html as html_mod

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium is not installed (apt-get install -y chromium; .ci/run installs it)")
    page = html_review.html.read_text()
    probed = tmp_path / "probed.html"
    probed.write_text(page.replace("<head>", "<head>" + _PROBE_HEAD, 1).replace("</body>", _PROBE_BODY + "</body>", 1))
    shot = tmp_path / "page.png"
    with tempfile.TemporaryDirectory() as profile:
        dom = subprocess.run([browser, *BROWSER_FLAGS, f"--user-data-dir={profile}", "--virtual-time-budget=10000",
                              "--dump-dom", probed.as_uri()], capture_output=True, text=True, timeout=90, check=False)
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run([browser, *BROWSER_FLAGS, f"--user-data-dir={profile}", "--window-size=1200,1800",
                        f"--screenshot={shot}", html_review.html.as_uri()], capture_output=True, timeout=90, check=False)
    start = dom.stdout.find('<pre id="__probe">')
    assert start >= 0, f"chromium ran no probe (exit {dom.returncode}): {dom.stderr[-500:]}"
    probe = json.loads(html_mod.unescape(dom.stdout[start + len('<pre id="__probe">'):dom.stdout.index("</pre>", start)]))
    assert probe["errors"] == []
    assert len(probe["figures"]) == len(html_review.figures) == 2 and all(f["loaded"] for f in probe["figures"]), probe
    assert all(url.startswith("data:") for url in probe["fetched"]), probe["fetched"]  # nothing from any network
    # the metrics table holds metrics.json's values: one column per file, one row per metric
    document = json.loads(html_review.metrics_json.read_text())["files"]
    header, *rows = probe["table"]
    assert header[1:] == [Path(f["path"]).name for f in document]
    table = {row[0]: row[1:] for row in rows}
    for i, f in enumerate(document):
        for name, value in {**f["metrics"], **f["session"]}.items():
            assert table[name][i] in ({_cell(value)} | ({"nan"} if value is None else set())), (name, f["path"])
    data = shot.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 50_000  # a blank page is a few kB


# -- viewer and progress -------------------------------------------------------------------------
def test_open_without_a_display_says_so_and_starts_nothing(monkeypatch, tmp_path):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(subprocess, "Popen", lambda *a, **k: pytest.fail("a viewer was spawned"))
    message = open_viewer([tmp_path / "a.rrd"])
    assert "no display" in message and "a.rrd" in message


def test_progress_bar_reaches_100_percent():
    out = io.StringIO()
    with Progress(3, "job", stream=out) as bar:
        for _ in range(3):
            bar.step("x")
    assert "100%" in out.getvalue() and out.getvalue().endswith("\n")
    quiet = io.StringIO()
    Progress(3, "job", enabled=False, stream=quiet).step()
    assert quiet.getvalue() == ""


# -- what the outputs say ------------------------------------------------------------------------
def test_cli_writes_next_to_the_first_file_and_metrics_json_has_no_nan(recordings, tmp_path, capsys):
    first = tmp_path / "a.mcap"
    shutil.copy(recordings["paper-a"], first)
    assert cli.main(["review", str(first), str(recordings["paper-a-off"]), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert out.count("A_settle_time_s") == 2 and "fig08_swing_damping.png" in out
    for name in ("metrics.json", "fig08_swing_damping.png", "a.rrd", "paper-a-off.rrd"):
        assert (tmp_path / name).exists(), name
    text = (tmp_path / "metrics.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert [f["metrics"]["swing_damping"] for f in json.loads(text)["files"]] == ["lqr4", "off"]


@pytest.mark.parametrize("boots, seqs, missing", [
    (["a"] * 4, [0, 1, 2, 3], 0),
    (["a"] * 3, [0, 1, 3], 1),
    (["a", "a", "b", "b"], [0, 1, 0, 1], 0),  # a restart starts again from 0: not a gap
    (["a", "a", "b", "b"], [0, 3, 0, 2], 3),
])
def test_seq_gaps_are_counted_per_sender_run(boots, seqs, missing):
    from hil.review.session import _seq_gaps

    assert _seq_gaps(boots, np.array(seqs, dtype=np.uint64)) == missing


def test_losses_are_reported_from_seq_gaps_and_health_counters(recordings, tmp_path):
    """A copy of a recording with one plant/state message missing and a health stream that
    counted drops: both show in drops() and on the HTML page."""
    from mcap.reader import make_reader

    from hil.messages import Health, message_class_by_name
    from hil.recording.writer import McapRecorder
    from hil.review.html import render_html

    source = open_session(recordings["paper-a"])
    lossy = tmp_path / "lossy.mcap"
    state_topic = f"hil/{source.session_name}/plant/state"
    health_topic = f"hil/{source.session_name}/recorder/health"
    with McapRecorder(lossy) as out, open(recordings["paper-a"], "rb") as f:
        reader = make_reader(f)
        for name, record in source.recording.metadata.items():
            out.add_metadata(name, record)
        for schema, channel, message in reader.iter_messages():
            out.add_channel(channel.topic, message_class_by_name(schema.name))
            if channel.topic == state_topic and message.sequence == 10:
                continue  # the lost message
            out.write(channel.topic, message.data, message.log_time, message.publish_time, message.sequence)
        out.add_channel(health_topic, Health)
        out.write(health_topic, Health(service="recorder", drops=5).SerializeToString(), message.log_time,
                  message.log_time)
    s = open_session(lossy)
    drops = s.drops()
    assert drops["seq_gaps"] == {state_topic: 1}
    assert drops["drop_counters"][f"{health_topic}:drops"] == 5
    page = render_html([s], {})
    assert f"{health_topic}:drops" in page and state_topic in page


LATE_STREAMS = ("/plant/state", "/controller/status", "/platform/state", "/plant/measurement")


def with_late_arrivals(src: Path, dst: Path, late_every: int, late_streams: tuple[str, ...] = LATE_STREAMS) -> int:
    """``src`` rewritten by the independent writer with every ``late_every``-th message of those streams written
    last, 2 s after the session's end in log time: a sample the recorder asked back from its publisher's cache.
    The number moved."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(src, "rb") as f_in, open(dst, "wb") as f_out:
        reader = make_reader(f_in)
        w = Writer(f_out)
        w.start(reader.get_header().profile, reader.get_header().library)
        schemas, channels, late, end_ns = {}, {}, [], 0
        for schema, channel, msg in reader.iter_messages(log_time_order=False):
            if schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding,
                                                          schemas[schema.id], channel.metadata)
            end_ns = max(end_ns, msg.log_time)
            if channel.topic.endswith(late_streams) and msg.sequence % late_every == 3:
                late.append((channel.id, msg))
                continue
            w.add_message(channels[channel.id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
        for cid, msg in late:
            w.add_message(channels[cid], end_ns + 2_000_000_000, msg.data, msg.publish_time, msg.sequence)
        for record in reader.iter_metadata():
            w.add_metadata(record.name, record.metadata)
        w.finish()
    return len(late)


def test_samples_recovered_late_are_reviewed_in_the_order_they_were_published(recordings, tmp_path):
    """The recorder writes a sample its publisher's cache gave back when it arrives, after newer ones: the file's
    order is not the session's. Review, its verdict and its series take the published order."""
    from hil.recording.reader import open_recording

    src = recordings["paper-c"]
    late = tmp_path / "late.mcap"
    assert with_late_arrivals(src, late, 97) > 30
    topic = f"hil/{open_session(src).session_name}/plant/state"
    moved = open_recording(late).stream(topic)
    assert np.any(np.diff(moved["header.t"]) < 0)  # the file's order, as read: late ones last
    np.testing.assert_array_equal(moved.by_header_time()["header.t"], open_recording(src).stream(topic)["header.t"])
    (a, *_), (b, *_) = load_session(src), load_session(late)
    for name in ("t_s", "q", "heave_m", "x_ref_local_m", "lqr_accel_mps2", "deck_pose"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    assert open_session(late).metrics == open_session(src).metrics

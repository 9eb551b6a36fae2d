"""The `hil` command as a user meets it: real processes, exit codes, one-line errors."""
from __future__ import annotations

import json
import subprocess
import sys

from mcap.reader import make_reader


def hil(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "hil.cli.main", *args], capture_output=True, text=True, cwd=cwd, timeout=120)


def test_sim_writes_recording_and_metrics(tmp_path):
    out = tmp_path / "c.mcap"
    r = hil("sim", "paper-c", "--out", str(out), "--set", "duration_s=11.0", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "C_efficiency" in r.stdout and "real time" in r.stdout
    with open(out, "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count > 0
    metrics = json.loads(out.with_suffix(".metrics.json").read_text())
    assert metrics["scenario"] == "paper-c"
    again = hil("metrics", str(out))
    assert again.returncode == 0 and "C_efficiency" in again.stdout


def test_bad_input_gets_one_clear_line_not_a_traceback(tmp_path):
    broken = tmp_path / "b.toml"
    broken.write_text('name = "b"\n[controller]\nswing_damping = "maybe"\n')
    for args, needle in [
        (("sim", str(broken)), "controller.swing_damping: expected one of 'lqr4', 'paper', 'off'"),
        (("sim", "paper-q"), "not a shipped scenario"),
        (("sim", "paper-c", "--set", "duration_s=abc"), "--set duration_s=abc"),
        (("metrics", str(broken)), "MCAP"),
    ]:
        r = hil(*args)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert needle in r.stderr, (args, r.stderr)
        assert "Traceback" not in r.stderr


def test_recover_rewrites_a_torn_recording(tmp_path):
    out = tmp_path / "a.mcap"
    assert hil("sim", "paper-a", "--out", str(out), "--set", "duration_s=1.0", "--quiet").returncode == 0
    data = out.read_bytes()
    torn = tmp_path / "torn.mcap"
    torn.write_bytes(data[: int(len(data) * 0.7)])
    r = hil("recover", str(torn), "--out", str(tmp_path / "fixed.mcap"))
    assert r.returncode == 0, r.stderr
    with open(tmp_path / "fixed.mcap", "rb") as f:
        assert make_reader(f).get_summary() is not None


def _without_messages(src, dst) -> None:
    """The same recording's header, schemas, channels and metadata, and not one message."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        w = Writer(out)
        w.start(profile="", library="test")
        for sid, schema in summary.schemas.items():
            w.register_schema(schema.name, schema.encoding, schema.data)
        for cid, ch in summary.channels.items():
            w.register_channel(ch.topic, ch.message_encoding, ch.schema_id, ch.metadata)
        for md in reader.iter_metadata():
            w.add_metadata(md.name, md.metadata)
        w.finish()


def test_a_recording_with_no_control_period_gets_one_line_from_metrics_and_review(tmp_path):
    out = tmp_path / "a.mcap"
    assert hil("sim", "paper-a", "--out", str(out), "--set", "duration_s=0.5", "--quiet").returncode == 0
    empty = tmp_path / "empty.mcap"
    _without_messages(out, empty)
    for args in (("metrics", str(empty)), ("review", str(empty), "--out-dir", str(tmp_path / "rev"))):
        r = hil(*args)
        assert r.returncode != 0, (args, r.stdout)
        assert "Traceback" not in r.stderr, r.stderr
        lines = [line for line in r.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and "control period" in lines[0], (args, r.stderr)


def test_foxglove_flags_get_one_clear_line(free_port):
    import socket

    with socket.socket() as taken:  # a port someone else holds: the bridge says so and exits 1
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        busy = hil("view", "--foxglove", "--session", "s", "--port", str(port), "--connect", f"tcp/127.0.0.1:{free_port()}")
    assert busy.returncode == 1 and f"cannot serve on 127.0.0.1:{port}" in busy.stderr, busy.stderr
    for args, needle in [
        (("view", "--foxglove", "--port", "70000"), "--port 70000: expected 0-65535"),
        (("run", "paper-c", "--foxglove-port", "-1"), "--foxglove-port -1: expected 0-65535"),
        (("run", "paper-c", "--foxglove-wait-s", "5"), "need --foxglove-port"),
    ]:
        r = hil(*args)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert needle in r.stderr and "Traceback" not in r.stderr, (args, r.stderr)

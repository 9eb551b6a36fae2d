"""`hil review`: metrics, figures, .rrd files and an optional HTML page for recordings."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from hil.review.session import ReviewSession, json_safe, open_session


@dataclass
class ReviewOutput:
    sessions: list[ReviewSession]
    out_dir: Path
    metrics_json: Path
    figures: dict[str, Path]
    rrd_files: list[Path]
    html: Path | None = None
    notes: list[str] = field(default_factory=list)  # what the user should know (truncation, viewer)


def truncation_note(s: ReviewSession) -> str:
    t_end = float(s.series.t_s[-1]) if len(s.series.t_s) else 0.0
    why = f" ({s.recording.read_error})" if s.recording.read_error else ""
    return (f"{s.path}: truncated recording (no MCAP footer/summary){why}; reviewing what was readable: "
            f"{len(s.series.t_s)} control periods, up to t = {t_end:.2f} s of {s.scenario.duration_s:g} s. "
            f"`hil recover {s.path}` rewrites it as a complete file.")


def damage_note(s: ReviewSession) -> str:
    """The warning a damaged recording's review starts with: what was not read, per stream."""
    lines = s.damage_lines()
    return (f"WARNING: {s.path}: damaged recording: {len(lines)} loss(es) stated, nothing damaged was read:\n"
            + "\n".join(f"  {line}" for line in lines))


class DamagedRecordingError(Exception):
    """A review asked of a damaged recording without allow_damaged; the message names the file and losses."""


def metrics_document(sessions: Sequence[ReviewSession]) -> dict:
    return json_safe({"files": [{"path": str(s.path), "scenario": s.name, "truncated": s.truncated,
                                 "damaged": s.damaged, "losses": s.damage(),
                                 "metrics": s.metrics, "session": s.verdict.table()} for s in sessions]})


def review(paths: Sequence[str | Path], out_dir: str | Path | None = None, *, html: bool = False,
           rrd: bool = True, progress: bool = True, allow_damaged: bool = False) -> ReviewOutput:
    """Open every recording, then write metrics.json, the figures, one .rrd per recording and
    (``html``) review.html into ``out_dir`` (default: the first file's directory).

    A damaged recording (hil.recording.integrity) raises DamagedRecordingError before anything is
    written, unless ``allow_damaged``: then what verified is reviewed, with every loss stated."""
    from hil.progress import Progress
    from hil.review.figures import write_figures
    from hil.review.rrd import write_rrd

    sessions = []
    with Progress(len(paths), "reading", enabled=progress) as bar:
        for p in paths:
            bar.step(Path(p).name, n=0)
            sessions.append(open_session(p))
            bar.step(Path(p).name)
    damaged = [s for s in sessions if s.damaged]
    if damaged and not allow_damaged:
        raise DamagedRecordingError("\n".join(damage_note(s) for s in damaged)
                                    + "\nnothing written: `--allow-damaged` reviews what verified, with these "
                                      "losses stated; `hil recover` writes a file of the intact part")
    out = Path(out_dir) if out_dir is not None else Path(paths[0]).resolve().parent
    out.mkdir(parents=True, exist_ok=True)
    notes = [damage_note(s) for s in damaged] + [truncation_note(s) for s in sessions if s.truncated]
    metrics_json = out / "metrics.json"
    metrics_json.write_text(json.dumps(metrics_document(sessions), indent=2) + "\n", encoding="utf-8")
    figures = write_figures(sessions, out)
    rrd_files = [write_rrd(s, out / (s.path.stem + ".rrd"), progress=progress) for s in sessions] if rrd else []
    result = ReviewOutput(sessions, out, metrics_json, figures, rrd_files, notes=notes)
    if html:
        from hil.review.html import write_html

        result.html = write_html(sessions, figures, out / "review.html")
    return result


def open_viewer(rrd_files: Sequence[Path]) -> str:
    """Start the rerun viewer on the files where there is a display; else say why not."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        listed = " ".join(str(p) for p in rrd_files)
        return f"no display ($DISPLAY is not set): not starting the viewer; on a machine with one run `rerun {listed}`"
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    env = dict(os.environ, RERUN_ANALYTICS="0")
    subprocess.Popen([exe, *map(str, rrd_files)], env=env, start_new_session=True,
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return f"started the rerun viewer on {len(rrd_files)} file(s)"

"""One self-contained HTML page of a review: metrics table, figures (base64 PNG), metadata."""
from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Sequence

from hil.review.session import ReviewSession, json_safe

_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
h1 { font-size: 1.5em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 1.6em; }
table { border-collapse: collapse; font-size: .9em; margin: .5em 0; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: left; vertical-align: top; }
th { background: #f0f2f5; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.warn { background: #fff3cd; border: 1px solid #e0c060; padding: .5em 1em; }
img { max-width: 100%; border: 1px solid #ddd; margin: .5em 0; }
pre { background: #f6f8fa; padding: .8em; overflow: auto; max-height: 30em; font-size: .8em; }
"""


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return "-" if value is None else str(value)


def _metrics_table(sessions: Sequence[ReviewSession]) -> str:
    rows_of = {id(s): {**s.metrics, **s.verdict.table()} for s in sessions}  # the metrics, then the session's arm story
    keys = list(dict.fromkeys(k for s in sessions for k in rows_of[id(s)]))
    head = "".join(f"<th>{html.escape(s.path.name)}</th>" for s in sessions)
    rows = []
    for key in keys:
        cells = "".join(f'<td class="num">{html.escape(_fmt(rows_of[id(s)].get(key)))}</td>' for s in sessions)
        rows.append(f"<tr><th>{html.escape(key)}</th>{cells}</tr>")
    return f'<table id="metrics"><tr><th>metric</th>{head}</tr>{"".join(rows)}</table>'


def _kv_table(items: dict) -> str:
    rows = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(v if isinstance(v, str) else json.dumps(v))}</td></tr>"
                   for k, v in items.items())
    return f"<table>{rows}</table>"


def _drops_text(drops: dict) -> str:
    counters = {k: v for k, v in drops["drop_counters"].items() if v}
    lost = {k: drops[k] for k in ("seq_gaps", "loss_events") if drops[k]}
    if counters:
        lost["counters"] = counters
    if not lost:
        checked = len(drops["drop_counters"])
        return f"none: no header.seq gaps, no loss events, {checked} health counters all zero"
    return json.dumps(json_safe(lost))


def _session_section(s: ReviewSession) -> str:
    meta = s.metadata
    parts = [f"<h3>{html.escape(s.path.name)} &mdash; {html.escape(s.name)}</h3>"]
    if s.damaged:
        items = "".join(f"<li>{html.escape(line)}</li>" for line in s.damage_lines())
        parts.append(f'<p class="warn">Damaged recording: only what verified was read; lost:</p><ul>{items}</ul>')
    if s.truncated:
        parts.append(f'<p class="warn">Truncated recording: reviewed up to {s.series.t_s[-1]:.2f} s of session time '
                     f"(what was readable). {html.escape(s.recording.read_error)}</p>")
    parts.append(_kv_table({
        "file": str(s.path), "scenario": s.scenario.description, "mode": meta.get("mode", "?"),
        "schema version": meta.get("schema_version", "?"), "package version": meta.get("package_version", "?"),
        "git revision": meta.get("git_revision", "?"), "hosts": meta.get("hosts", {}),
        "clock offsets (ns)": meta.get("clock_offsets_ns", {}), "drops": _drops_text(s.drops()),
    }))
    rows = "".join(f"<tr><td>{html.escape(i.topic)}</td><td>{html.escape(i.schema_name)}</td>"
                   f'<td class="num">{i.messages}</td><td class="num">{i.seq_gaps}</td></tr>' for i in s.stream_table())
    parts.append(f"<table><tr><th>stream</th><th>schema</th><th>messages</th><th>seq gaps</th></tr>{rows}</table>")
    events = s.events()
    if events:
        rows = "".join(f'<tr><td class="num">{t:.3f}</td><td>{html.escape(src)}</td><td>{html.escape(kind)}</td>'
                       f"<td>{html.escape(detail)}</td></tr>" for t, src, kind, detail in events[:200])
        parts.append(f"<table><tr><th>t [s]</th><th>source</th><th>event</th><th>detail</th></tr>{rows}</table>")
    config = json.dumps(meta.get("config", {}), indent=2, sort_keys=True)
    parts.append(f"<details><summary>resolved config</summary><pre>{html.escape(config)}</pre></details>")
    return "\n".join(parts)


def render_html(sessions: Sequence[ReviewSession], figures: dict[str, Path]) -> str:
    title = "heave-hil review: " + ", ".join(s.name for s in sessions)
    imgs = []
    for kind, png in figures.items():
        data = base64.b64encode(Path(png).read_bytes()).decode("ascii")
        imgs.append(f'<figure><img alt="{html.escape(kind)}" src="data:image/png;base64,{data}">'
                    f"<figcaption>{html.escape(Path(png).name)}</figcaption></figure>")
    warnings = "".join(f'<p class="warn">{html.escape(s.path.name)} is truncated: everything readable is reviewed.</p>'
                       for s in sessions if s.truncated)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title><style>{_CSS}</style></head>
<body>
<h1>{html.escape(title)}</h1>
{warnings}
<h2>Metrics</h2>
{_metrics_table(sessions)}
<h2>Figures</h2>
{"".join(imgs) or "<p>No figure applies to these recordings.</p>"}
<h2>Sessions</h2>
{"".join(_session_section(s) for s in sessions)}
</body></html>
"""


def write_html(sessions: Sequence[ReviewSession], figures: dict[str, Path], path: Path) -> Path:
    path.write_text(render_html(sessions, figures), encoding="utf-8")
    return path

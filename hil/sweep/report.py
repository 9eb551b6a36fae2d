"""`hil operability`'s outputs: the table (text and CSV), the heatmap PNG and one self-contained HTML page."""
from __future__ import annotations

import base64
import csv
import html
import io
from dataclasses import dataclass, field
from pathlib import Path

from hil.sweep import operability as opm
from hil.sweep.results import read_manifest, read_rows
from hil.sweep.spec import SWEEP_DIR

SHIPPED_SCATTER = {"north-atlantic": SWEEP_DIR / "north-atlantic-dnv-rp-c205.csv"}
STATE_MARK = {"unplayable": "E", "steep": "S", "failed": "X"}  # the heatmap's letters for unknown cells


@dataclass
class Report:
    operability: opm.Operability
    workability: opm.Workability | None
    text: str
    written: list[Path] = field(default_factory=list)


def _fmt_limit(hs: float | None, top: bool) -> str:
    return f">= {hs:g}" if top else ("< lowest" if hs is None else f"{hs:g}")


def table_text(op: opm.Operability) -> str:
    lines = ["criteria: " + ", ".join(map(str, op.criteria)),
             f"{'Tp_s':>6}  {'limiting Hs_m':>22}  pass fail unplayable steep failed"]
    for lim in op.limits:
        states = [c.state for (_, tp), c in op.cells.items() if tp == lim.tp_s]
        lo, hi = _fmt_limit(lim.lower_hs_m, lim.lower_top), _fmt_limit(lim.upper_hs_m, lim.upper_top)
        limit = lo if lo == hi else f"{lo} .. {hi}"
        lines.append(f"{lim.tp_s:>6g}  {limit:>22}  " + " ".join(
            f"{states.count(s):>{len(s)}d}" for s in ("pass", "fail", "unplayable", "steep", "failed")))
    return "\n".join(lines)


def heatmap_png(op: opm.Operability, title: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    nx, ny = len(op.tp_s), len(op.hs_m)
    margin = np.full((ny, nx), np.nan)
    for (hs, tp), c in op.cells.items():
        if c.state in ("pass", "fail") and c.margin is not None:
            margin[op.hs_m.index(hs), op.tp_s.index(tp)] = max(-1.0, min(1.0, c.margin))
    fig, ax = plt.subplots(figsize=(7.0, 4.6), dpi=90)
    cmap = matplotlib.colormaps["RdYlGn"].with_extremes(bad="#d0d0d0")  # unknown cells grey
    image = ax.imshow(np.ma.masked_invalid(margin), origin="lower", cmap=cmap, vmin=-1.0, vmax=1.0, aspect="auto",
                      extent=(-0.5, nx - 0.5, -0.5, ny - 0.5))
    for (hs, tp), c in op.cells.items():
        x, y = op.tp_s.index(tp), op.hs_m.index(hs)
        if c.state in STATE_MARK:
            ax.text(x, y, STATE_MARK[c.state], ha="center", va="center", fontsize=7, color="#444444")
        elif c.state == "fail":
            ax.text(x, y, "x", ha="center", va="center", fontsize=7, color="black")
    for attr, top, style, label in (("lower_hs_m", "lower_top", "-", "limiting Hs (unknown = fail)"),
                                    ("upper_hs_m", "upper_top", "--", "limiting Hs (unknown = pass)")):
        ys = [(-0.5 if getattr(lim, attr) is None else op.hs_m.index(getattr(lim, attr)) + 0.5) for lim in op.limits]
        ax.step(range(nx), ys, where="mid", color="black", linestyle=style, linewidth=1.4, label=label)
    ax.set_xticks(range(nx), [f"{t:g}" for t in op.tp_s])
    ax.set_yticks(range(ny), [f"{h:g}" for h in op.hs_m])
    ax.set_xlabel("Tp (s, full scale)")
    ax.set_ylabel("Hs (m, full scale)")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    bar = fig.colorbar(image, ax=ax, fraction=0.04, pad=0.02)
    bar.set_label("margin of the tightest criterion (x: fail; E: beyond the envelope, S: too steep, X: run failed)",
                  fontsize=6)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def page_html(op: opm.Operability, work: opm.Workability | None, scatter_name: str, png: bytes, title: str,
              table: str) -> str:
    rows = []
    for lim in op.limits:
        lo, hi = _fmt_limit(lim.lower_hs_m, lim.lower_top), _fmt_limit(lim.upper_hs_m, lim.upper_top)
        rows.append(f"<tr><td>{lim.tp_s:g}</td><td>{html.escape(lo)}</td><td>{html.escape(hi)}</td></tr>")
    unknown = [c for c in op.cells.values() if c.state in opm.UNKNOWN]
    notes = "".join(f"<li>Hs {c.hs_m:g} m, Tp {c.tp_s:g} s: {html.escape(c.state)}"
                    + (f": {html.escape(c.note)}" if c.note else "") + "</li>" for c in unknown[:40])
    work_html = "" if work is None else (
        f"<p><b>Workability</b> with the scatter diagram {html.escape(scatter_name)}: "
        f"<b>{work.lower_pct:.1f} %</b> to <b>{work.upper_pct:.1f} %</b> of the sea states "
        "(the lower bound counts unknown cells and seas outside the sweep as not workable, the upper as workable).</p>")
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:1em auto}} table{{border-collapse:collapse}}
td,th{{border:1px solid #aaa;padding:2px 8px;text-align:right}} pre{{background:#f4f4f4;padding:0.5em}}</style></head>
<body><h1>{html.escape(title)}</h1>
<p>Criteria (every one, on every seed): {html.escape(", ".join(map(str, op.criteria)))}.</p>
{work_html}
<img alt="operability heatmap" src="data:image/png;base64,{base64.b64encode(png).decode()}">
<h2>Limiting Hs per Tp</h2>
<table><tr><th>Tp (s)</th><th>limiting Hs (m), unknown = fail</th><th>unknown = pass</th></tr>{"".join(rows)}</table>
<h2>Cells</h2><pre>{html.escape(table)}</pre>
<h2>Unknown cells</h2><ul>{notes or "<li>none</li>"}</ul>
</body></html>
"""


def _spectrum(rows: list[dict]) -> tuple[str, float | None]:
    ok = next((r for r in rows if r.get("config.platform.spec.kind")), None)
    if ok is None or ok["config.platform.spec.kind"] not in ("pm", "jonswap"):
        raise opm.OperabilityError("--scatter needs a sweep of a sea state (platform.spec kind pm or jonswap): "
                                   "its spectrum converts the scatter's Tz to Tp")
    return ok["config.platform.spec.kind"], ok.get("config.platform.spec.gamma")


def write_report(results: Path, criteria: list[str], *, scatter: str | None = None, out_dir: Path | None = None,
                 hs_key: str = "platform.spec.hs_m", tp_key: str = "platform.spec.tp_s",
                 where: list[str] | None = None) -> Report:
    rows = read_rows(results)
    results_dir = results if results.is_dir() else results.parent
    texts = criteria or read_manifest(results_dir).get("criteria", [])
    op = opm.judge(opm.filter_rows(rows, where or [], hs_key, tp_key), [opm.parse_criterion(t) for t in texts],
                   hs_key, tp_key)
    work, scatter_name = None, ""
    if scatter:
        path = SHIPPED_SCATTER.get(scatter, Path(scatter))
        scatter_name = scatter if scatter not in SHIPPED_SCATTER else f"{scatter} (DNV-RP-C205 Table C-2)"
        spectrum, gamma = _spectrum(rows)
        work = opm.workability(op, opm.read_scatter(path), spectrum, gamma)
    out = out_dir or results_dir
    out.mkdir(parents=True, exist_ok=True)
    title = f"Operability: {read_manifest(results_dir).get('description') or results_dir.name}"
    table = table_text(op)
    text = table + ("" if work is None else
                    f"\nworkability ({scatter_name}): {work.lower_pct:.1f} % .. {work.upper_pct:.1f} % "
                    "(unknown cells and seas outside the sweep counted as failing .. as passing)")
    png = heatmap_png(op, title)
    written = [out / "operability.png", out / "operability.html", out / "operability.csv"]
    written[0].write_bytes(png)
    written[1].write_text(page_html(op, work, scatter_name, png, title, table))
    with written[2].open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["tp_s", "limiting_hs_m_lower", "limiting_hs_m_upper", "lower_at_grid_top", "upper_at_grid_top"])
        for lim in op.limits:
            w.writerow([lim.tp_s, "" if lim.lower_hs_m is None else lim.lower_hs_m,
                        "" if lim.upper_hs_m is None else lim.upper_hs_m, lim.lower_top, lim.upper_top])
    return Report(op, work, text, written)

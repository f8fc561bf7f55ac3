"""The HTML report of a run: one static page, built only from what is in the output directory.

``write_html_report(out_dir)`` reads ``report.parquet`` (or ``report.csv``), ``run.json`` and
``overlays/*.png`` and writes ``report.html``: a summary (frames, status counts, mean
actions, timings), inline SVG plots (status counts, actions per frame, stage times), and a
table of frames (thumbnails linking to the overlays by relative links) that sorts on a click
on a header and filters by text and status, with a few lines of inline JavaScript. Nothing is
fetched from the network; every value from the data is HTML-escaped.
"""

from __future__ import annotations

import base64
import json
import math
from collections import Counter
from datetime import UTC, datetime
from html import escape
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from batch.sinks import write_atomic

#: Overlays embedded as base64 thumbnails up to this many frames; past it, lazy links.
MAX_EMBEDDED_THUMBS = 400
#: Thumbnail width, px.
THUMB_W = 160
#: The stage-time columns of the report, in pipeline order.
STAGES = (("detect_ms", "detect"), ("encode_ms", "encode"), ("plan_ms", "plan"),
          ("total_ms", "total"))

_OK = "#2f9e44"
_FAIL_COLOURS = ("#e03131", "#f08c00", "#9c36b5", "#1971c2", "#c2255c", "#5f3dc4",
                 "#0c8599", "#e8590c", "#862e9c", "#495057")


def _e(value: Any) -> str:
    """Return ``value`` as escaped HTML text ('' for None)."""
    return "" if value is None else escape(str(value), quote=True)


def _load_rows(out_dir: Path) -> list[dict[str, Any]]:
    pq_path, csv_path = out_dir / "report.parquet", out_dir / "report.csv"
    if pq_path.is_file():
        rows: list[dict[str, Any]] = pq.read_table(pq_path).to_pylist()
        return rows
    if csv_path.is_file():
        csv_rows: list[dict[str, Any]] = pacsv.read_csv(str(csv_path)).to_pylist()
        return csv_rows
    return []


def _load_run(out_dir: Path) -> dict[str, Any]:
    try:
        info = json.loads((out_dir / "run.json").read_text("utf-8"))
    except (OSError, ValueError):
        return {}
    return info if isinstance(info, dict) else {}


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def _fmt(v: Any, nd: int = 1) -> str:
    x = _num(v)
    if x is None:
        return "" if v is None else str(v)
    return f"{x:.{nd}f}"


def status_colours(statuses: list[str]) -> dict[str, str]:
    """Return a colour per status: ok green, failures from a fixed palette, sorted by name."""
    out = {"ok": _OK}
    fails = sorted(s for s in set(statuses) if s != "ok")
    for i, s in enumerate(fails):
        out[s] = _FAIL_COLOURS[i % len(_FAIL_COLOURS)]
    return out


# --- plots (inline SVG) -------------------------------------------------------------------------


def _svg(width: int, height: int, body: str, title: str) -> str:
    return (f'<svg class="plot" viewBox="0 0 {width} {height}" width="{width}" '
            f'height="{height}" role="img" aria-label="{_e(title)}" '
            f'xmlns="http://www.w3.org/2000/svg">{body}</svg>')


def svg_status_bars(counts: dict[str, int], colours: dict[str, str]) -> str:
    """Return horizontal bars of frames per status."""
    if not counts:
        return '<p class="muted">No frames.</p>'
    items = sorted(counts.items(), key=lambda kv: (kv[0] != "ok", -kv[1], kv[0]))
    top = max(counts.values())
    w, row, left = 420, 26, 130
    parts = []
    for i, (status, n) in enumerate(items):
        y = 8 + i * row
        bw = max(2.0, (w - left - 60) * n / top)
        parts.append(
            f'<text x="{left - 8}" y="{y + 15}" text-anchor="end">{_e(status)}</text>'
            f'<rect x="{left}" y="{y + 2}" width="{bw:.1f}" height="{row - 8}" rx="3" '
            f'fill="{colours.get(status, "#888")}"><title>{_e(status)}: {n}</title></rect>'
            f'<text x="{left + bw + 6:.1f}" y="{y + 15}">{n}</text>')
    return _svg(w, 16 + row * len(items), "".join(parts), "frames per status")


def svg_histogram(values: list[int], label: str) -> str:
    """Return a bar chart of how many frames have each value (e.g. actions per frame)."""
    if not values:
        return '<p class="muted">No frame was planned.</p>'
    counts = Counter(values)
    lo, hi = min(counts), max(counts)
    xs = list(range(lo, hi + 1))
    w, h, pad_l, pad_b, pad_t = 420, 200, 40, 36, 12
    bw = (w - pad_l - 10) / len(xs)
    step = max(1, round(_nice_step(max(counts.values()))))
    top = step * math.ceil(max(counts.values()) / step)
    plot_h = h - pad_b - pad_t
    parts = [f'<line x1="{pad_l}" y1="{h - pad_b}" x2="{w - 6}" y2="{h - pad_b}" '
             'class="axis"/>']
    for t in range(0, top + 1, step):
        y = h - pad_b - plot_h * t / top
        parts.append(f'<line x1="{pad_l}" y1="{y:.1f}" x2="{w - 6}" y2="{y:.1f}" class="grid"/>'
                     f'<text x="{pad_l - 6}" y="{y + 4:.1f}" text-anchor="end">{t}</text>')
    step = max(1, math.ceil(len(xs) / 20))
    for i, x in enumerate(xs):
        n = counts.get(x, 0)
        bh = plot_h * n / top
        x0 = pad_l + i * bw
        parts.append(f'<rect x="{x0 + 1:.1f}" y="{h - pad_b - bh:.1f}" width="{bw - 2:.1f}" '
                     f'height="{bh:.1f}" class="bar"><title>{x} {_e(label)}: {n} frames'
                     '</title></rect>')
        if i % step == 0:
            parts.append(f'<text x="{x0 + bw / 2:.1f}" y="{h - pad_b + 16}" '
                         f'text-anchor="middle">{x}</text>')
    parts.append(f'<text x="{pad_l + (w - pad_l) / 2:.1f}" y="{h - 4}" text-anchor="middle" '
                 f'class="muted">{_e(label)}</text>')
    return _svg(w, h, "".join(parts), f"frames per {label}")


def _nice_step(top: float, n: int = 4) -> float:
    """Return a 1, 2 or 5 times a power of ten step giving about ``n`` ticks up to ``top``."""
    raw = top / n
    mag = 10 ** math.floor(math.log10(raw))
    return float(next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw))


def _fmt_ms(ms: float) -> str:
    return f"{ms:.0f} ms" if ms >= 10 else f"{ms:.1f} ms" if ms >= 0.1 else f"{ms:.2f} ms"


def svg_stage_times(times: dict[str, list[float]]) -> str:
    """Return box plots (5th, 25th, 50th, 75th, 95th percentile) of each stage's time, ms."""
    stages = [(k, v) for k, v in times.items() if v]
    if not stages:
        return '<p class="muted">No timings.</p>'
    w, row, left, right = 420, 34, 62, 78
    top = max(float(np.percentile(v, 95)) for _k, v in stages)
    step = _nice_step(top if top > 0 else 1.0)
    hi = step * max(1, math.ceil(top / step))
    scale = (w - left - right) / hi
    h = 30 + row * len(stages)
    parts = []
    for k in range(round(hi / step) + 1):
        t = k * step
        x = left + t * scale
        parts.append(f'<line x1="{x:.1f}" y1="6" x2="{x:.1f}" y2="{h - 22}" class="grid"/>'
                     f'<text x="{x:.1f}" y="{h - 8}" text-anchor="middle">{t:g}</text>')
    for i, (name, v) in enumerate(stages):
        p5, p25, p50, p75, p95 = (float(q) for q in np.percentile(v, [5, 25, 50, 75, 95]))
        y = 8 + i * row
        mid = y + row / 2 - 4
        tip = (f"{name}: median {p50:.1f} ms, 25-75 % {p25:.1f}-{p75:.1f} ms, "
               f"5-95 % {p5:.1f}-{p95:.1f} ms, mean {float(np.mean(v)):.1f} ms, n {len(v)}")
        parts.append(
            f'<g><title>{_e(tip)}</title>'
            f'<text x="{left - 8}" y="{mid + 4:.1f}" text-anchor="end">{_e(name)}</text>'
            f'<line x1="{left + p5 * scale:.1f}" y1="{mid:.1f}" x2="{left + p95 * scale:.1f}" '
            f'y2="{mid:.1f}" class="whisker"/>'
            f'<rect x="{left + p25 * scale:.1f}" y="{mid - 9:.1f}" '
            f'width="{max(1.5, (p75 - p25) * scale):.1f}" height="18" rx="2" class="box"/>'
            f'<line x1="{left + p50 * scale:.1f}" y1="{mid - 9:.1f}" '
            f'x2="{left + p50 * scale:.1f}" y2="{mid + 9:.1f}" class="median"/>'
            f'<text x="{w - 4}" y="{mid + 4:.1f}" text-anchor="end" class="muted">'
            f'{_fmt_ms(p50)}</text></g>')
    return _svg(w, h, "".join(parts), "stage times")


# --- the table ----------------------------------------------------------------------------------


def thumbnail_uri(png: Path, width: int = THUMB_W) -> str | None:
    """Return a small JPEG of an image file as a ``data:`` URI, or None when unreadable."""
    img = cv2.imread(str(png), cv2.IMREAD_COLOR)
    if img is None or img.size == 0:
        return None
    h, w = img.shape[:2]
    size = (width, max(1, round(h * width / w)))
    small = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 75])
    if not ok:
        return None
    return "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode("ascii")


_COLUMNS = (  # key, header, kind (num sorts numerically)
    ("name", "frame", "text"), ("status", "status", "text"), ("n_actions", "actions", "num"),
    ("cost", "cost", "num"), ("current_sequence", "current sequence", "text"),
    ("next_action", "next action", "text"), ("confidence", "conf.", "num"),
    ("cable_length_mm", "cable mm", "num"), ("detect_ms", "detect ms", "num"),
    ("total_ms", "total ms", "num"), ("error", "error", "text"),
)


def _row_name(row: dict[str, Any]) -> str:
    name = row.get("name")
    if name:
        return str(name)
    src = Path(str(row.get("source", "")))
    return src.stem if int(row.get("frame") or 0) == 0 else f"{src.name}_{row['frame']:06d}"


def _table(rows: list[dict[str, Any]], out_dir: Path, colours: dict[str, str]) -> str:
    embed = len(rows) <= MAX_EMBEDDED_THUMBS
    head = ['<th data-kind="none">overlay</th>'] + [
        f'<th data-kind="{kind}" tabindex="0">{_e(title)}<span class="arrow"></span></th>'
        for _k, title, kind in _COLUMNS]
    body = []
    for row in rows:
        name = _row_name(row)
        overlay = out_dir / "overlays" / f"{name}.png"
        href = f"overlays/{name}.png"
        cell = '<span class="muted">none</span>'
        if overlay.is_file():
            uri = thumbnail_uri(overlay) if embed else None
            src = uri if uri is not None else href
            lazy = "" if uri is not None else ' loading="lazy"'
            cell = (f'<a href="{_e(href)}" target="_blank"><img src="{_e(src)}" '
                    f'alt="overlay of {_e(name)}" width="{THUMB_W}"{lazy}></a>')
        tds = [f"<td>{cell}</td>"]
        for key, _title, kind in _COLUMNS:
            v = name if key == "name" else row.get(key)
            if key == "status":
                colour = colours.get(str(v), "#888")
                tds.append(f'<td data-v="{_e(v)}"><span class="pill" style="background:'
                           f'{colour}">{_e(v)}</span></td>')
            elif kind == "num":
                x = _num(v)
                nd = 0 if key == "n_actions" else 2 if key == "confidence" else 1
                tds.append(f'<td class="num" data-v="{"" if x is None else x}">'
                           f'{_e(_fmt(v, nd))}</td>')
            else:
                text = _e(v)
                title = f' title="{_e(row.get("source"))} frame {_e(row.get("frame"))}"' \
                    if key == "name" else ""
                tds.append(f'<td class="{key}"{title}>{text}</td>')
        body.append(f'<tr data-status="{_e(row.get("status"))}">{"".join(tds)}</tr>')
    return (f'<table id="frames"><thead><tr>{"".join(head)}</tr></thead>'
            f'<tbody>{"".join(body)}</tbody></table>')


# --- the page -----------------------------------------------------------------------------------

#: Nothing but inline code, and images from this folder or data URIs.
_CSP = ("default-src 'none'; img-src 'self' data: file:; style-src 'unsafe-inline'; "
        "script-src 'unsafe-inline'; base-uri 'none'; form-action 'none'")

_CSS = """
:root{--fg:#1d2430;--muted:#6b7280;--line:#e5e7eb;--bg:#f6f7f9;--card:#fff;--acc:#1971c2}
*{box-sizing:border-box}
body{margin:0;font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,"DejaVu Sans",sans-serif;
color:var(--fg);background:var(--bg)}
header{background:#1d2430;color:#fff;padding:18px 28px}
header h1{margin:0;font-size:20px;font-weight:600}
header .sub{color:#c9ced6;font-size:13px;margin-top:4px;word-break:break-all}
main{padding:20px 28px;max-width:1500px}
.cards{display:flex;flex-wrap:wrap;gap:12px;margin-bottom:18px}
.card{background:var(--card);border:1px solid var(--line);border-radius:8px;padding:12px 16px;
min-width:140px}
.card .v{font-size:22px;font-weight:600}.card .k{color:var(--muted);font-size:12px}
.plots{display:grid;grid-template-columns:repeat(auto-fit,minmax(340px,1fr));gap:14px;
margin-bottom:18px}
.panel{background:var(--card);border:1px solid var(--line);border-radius:8px;padding:12px 14px}
.panel h2,section h2{font-size:15px;margin:0 0 8px}.panel h2 .muted{font-size:12px;
font-weight:400}
svg.plot{font-size:11px;fill:var(--fg);display:block;width:100%;max-width:520px;height:auto}
svg .grid{stroke:var(--line)}svg .axis{stroke:#9ca3af}svg .bar{fill:var(--acc)}
svg .box{fill:#a5d8ff;stroke:var(--acc)}svg .median{stroke:#0b3d91;stroke-width:2}
svg .whisker{stroke:#6b7280;stroke-width:1.5}svg .muted{fill:var(--muted)}
.muted{color:var(--muted)}
.controls{display:flex;gap:10px;align-items:center;margin:8px 0 10px}
.controls input,.controls select{font:inherit;padding:5px 8px;border:1px solid #cbd2d9;
border-radius:6px;background:#fff}
.controls input{width:280px}
table{border-collapse:collapse;background:var(--card);border:1px solid var(--line);width:100%}
th,td{padding:6px 8px;border-bottom:1px solid var(--line);text-align:left;vertical-align:middle}
th{background:#eef1f4;position:sticky;top:0;cursor:pointer;user-select:none;white-space:nowrap;
font-weight:600;font-size:13px}
th[data-kind=none]{cursor:default}
th .arrow{color:var(--acc);margin-left:3px}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
td.current_sequence,td.next_action{font-family:ui-monospace,"DejaVu Sans Mono",monospace;
font-size:12px;max-width:260px;word-break:break-word}
td.error{color:#a61e4d;font-size:12px;max-width:260px}
td img{display:block;border-radius:4px;border:1px solid var(--line)}
tr:hover td{background:#f8fafc}
.pill{color:#fff;border-radius:10px;padding:1px 8px;font-size:12px;white-space:nowrap}
footer{color:var(--muted);font-size:12px;padding:10px 28px 24px}
"""

_JS = """
(function(){
  var table=document.getElementById('frames'); if(!table){return;}
  var tbody=table.tBodies[0], rows=Array.prototype.slice.call(tbody.rows);
  var q=document.getElementById('q'), st=document.getElementById('status');
  var shown=document.getElementById('shown');
  function apply(){
    var text=q.value.toLowerCase(), s=st.value, n=0;
    rows.forEach(function(r){
      var ok=(!s||r.getAttribute('data-status')===s)&&
             (!text||r.textContent.toLowerCase().indexOf(text)>=0);
      r.style.display=ok?'':'none'; if(ok){n++;}
    });
    shown.textContent=n+' of '+rows.length+' frames';
  }
  q.addEventListener('input',apply); st.addEventListener('change',apply);
  var heads=table.tHead.rows[0].cells, current=-1, dir=1;
  function key(r,i,num){
    var c=r.cells[i], v=c.hasAttribute('data-v')?c.getAttribute('data-v'):c.textContent;
    if(num){return v===''?NaN:parseFloat(v);} return v.toLowerCase();
  }
  function sortBy(i){
    var kind=heads[i].getAttribute('data-kind'); if(kind==='none'){return;}
    dir=(current===i)?-dir:1; current=i; var num=kind==='num';
    rows.sort(function(a,b){
      var x=key(a,i,num), y=key(b,i,num);
      if(num){ if(isNaN(x)&&isNaN(y)){return 0;} if(isNaN(x)){return 1;} if(isNaN(y)){return -1;}
               return (x-y)*dir; }
      return x<y?-dir:x>y?dir:0;
    });
    rows.forEach(function(r){tbody.appendChild(r);});
    for(var k=0;k<heads.length;k++){var a=heads[k].querySelector('.arrow');
      if(a){a.textContent=k===i?(dir>0?'\\u25B2':'\\u25BC'):'';}}
  }
  for(var i=0;i<heads.length;i++){(function(i){
    heads[i].addEventListener('click',function(){sortBy(i);});
    heads[i].addEventListener('keydown',function(e){if(e.key==='Enter'){sortBy(i);}});
  })(i);}
  apply();
})();
"""


def _card(value: str, label: str) -> str:
    return (f'<div class="card"><div class="v">{_e(value)}</div>'
            f'<div class="k">{_e(label)}</div></div>')


def render_html(out_dir: Path) -> str:
    """Return the report page of the run in ``out_dir`` (reads only that directory)."""
    rows = sorted(_load_rows(out_dir), key=lambda r: (str(r.get("source")), r.get("frame") or 0))
    run = _load_run(out_dir)
    statuses = [str(r.get("status")) for r in rows]
    counts = dict(Counter(statuses))
    colours = status_colours(statuses)
    ok_rows = [r for r in rows if r.get("status") == "ok"]
    actions = [int(r["n_actions"]) for r in rows if _num(r.get("n_actions")) is not None]
    times = {label: [float(r[k]) for r in rows if _num(r.get(k)) is not None]
             for k, label in STAGES}
    totals = times["total"]
    n_ok = counts.get("ok", 0)
    wall = _num(run.get("wall_s"))
    cards = [
        _card(str(len(rows)), "frames"),
        _card(str(n_ok), "ok"),
        _card(str(len(rows) - n_ok), "failed"),
        _card(f"{np.mean(actions):.2f}" if actions else "-", "mean actions (planned frames)"),
        _card(f"{int(sum(1 for r in ok_rows if r.get('done')))}", "already at the goal"),
        _card(f"{np.median(totals):.0f} ms" if totals else "-", "median time per frame"),
        _card(f"{wall:.1f} s" if wall is not None else "-", "wall time"),
    ]
    inputs = run.get("inputs") or []
    sub = " · ".join(x for x in (
        f"inputs: {', '.join(map(str, inputs))}" if inputs else "",
        f"goal: {run['goal']}" if run.get("goal") else "") if x)
    options = "".join(f'<option value="{_e(s)}">{_e(s)} ({counts[s]})</option>'
                      for s in sorted(counts, key=lambda s: (s != "ok", s)))
    versions = run.get("versions") or {}
    ver = ", ".join(f"{k} {v}" for k, v in versions.items() if v)
    generated = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta http-equiv="Content-Security-Policy" content="{_CSP}">
<link rel="icon" href="data:,">
<title>Batch run report: {_e(out_dir.resolve().name)}</title>
<style>{_CSS}</style></head>
<body>
<header><h1>Cable routing batch run</h1><div class="sub">{_e(sub)}</div></header>
<main>
<div class="cards">{"".join(cards)}</div>
<div class="plots">
<div class="panel"><h2>Frames per status</h2>{svg_status_bars(counts, colours)}</div>
<div class="panel"><h2>Actions per frame</h2>{svg_histogram(actions, "actions")}</div>
<div class="panel"><h2>Stage times per frame, ms <span class="muted">(box 25-75 %,
whiskers 5-95 %, median at right)</span></h2>{svg_stage_times(times)}</div>
</div>
<section><h2>Frames</h2>
<div class="controls"><input id="q" type="search" placeholder="Filter: name, sequence, error…"
 aria-label="filter frames"><select id="status" aria-label="status"><option value="">all
 statuses</option>{options}</select><span id="shown" class="muted"></span></div>
{_table(rows, out_dir, colours)}
</section>
</main>
<footer>Generated {_e(generated)} from {_e(out_dir.resolve())}. {_e(ver)}</footer>
<script>{_JS}</script>
</body></html>
"""


def write_html_report(out_dir: Path) -> Path:
    """Write ``out_dir/report.html`` from the run's files there; return its path."""
    out_dir = Path(out_dir)
    target = out_dir / "report.html"
    write_atomic(target, render_html(out_dir))
    return target

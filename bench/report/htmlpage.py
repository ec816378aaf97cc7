"""The self-contained HTML page of ``meshmark leaderboard`` (and ``meshmark report --html``).

No network: every image is a base64 PNG data URI, the style and the script are inline (a few
lines of vanilla JavaScript: clicking a header of a ``table.sortable`` sorts its rows, numbers by
value with empty cells last, text by code point; a second click reverses). Opened as
``leaderboard.html?selftest=COLUMN[&table=ID]`` the page, once loaded, clicks the header ``COLUMN``
of the table ``ID`` (default: its first sortable table) twice and writes the column's cells before
and after each click, every image's natural width, the page's scroll width and the tables wider than the page (which
scroll), as JSON, into
``<pre id="selftest">`` (read back by the headless-Chromium test from ``--dump-dom``). The tables
are plain HTML: without JavaScript they show the same, unsorted.
"""
from __future__ import annotations

import base64
import html
import math

import numpy as np
import pandas as pd

STYLE = """
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",sans-serif;margin:24px auto;max-width:1280px;padding:0 16px;color:#222}
h1{font-size:24px;margin-bottom:4px}h2{margin-top:36px;border-bottom:2px solid #ddd;padding-bottom:4px}
h3{margin-top:22px}table{border-collapse:collapse;margin:8px 0 16px;font-size:12.5px}
th,td{border-bottom:1px solid #e3e3e3;padding:3px 6px;text-align:right;white-space:nowrap}
th{background:#f4f4f4;position:sticky;top:0;white-space:normal;vertical-align:bottom}td.t,th.t{text-align:left}
td.t{white-space:normal;min-width:6.5em}.ci{display:block;font-size:10.5px;color:#666}
table.sortable th{cursor:pointer;user-select:none}table.sortable th:hover{background:#e8eefc}
th[data-dir=asc]::after{content:" \\25B2"}th[data-dir=desc]::after{content:" \\25BC"}
tr.first td{background:#eef8ee}.note{background:#fff8e1;border-left:4px solid #f0b400;padding:6px 10px;margin:8px 0}
.gallery{display:flex;flex-wrap:wrap;gap:14px}figure{margin:0;text-align:center;font-size:12px;max-width:620px}
figure img{border:1px solid #ddd}.plots{display:flex;flex-wrap:wrap;gap:10px}.plots img{max-width:100%}
.err{color:#a00}.scroll{overflow-x:auto}pre#selftest{display:none}
"""

SCRIPT = """
(function(){
  function key(row, i){
    var c = row.cells[i]; if (!c) return [2, ""];
    var v = c.getAttribute("data-v");
    if (v !== null) { return v === "" ? [1, 0] : [0, parseFloat(v)]; }
    return [0, c.textContent];
  }
  function cmp(a, b){ if (a[0] !== b[0]) return a[0] - b[0]; return a[1] < b[1] ? -1 : (a[1] > b[1] ? 1 : 0); }
  function sortBy(th){
    var table = th.closest("table"), i = Array.prototype.indexOf.call(th.parentNode.children, th);
    var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
    var asc = th.getAttribute("data-dir") !== "asc";
    rows.sort(function(a, b){ var ka = key(a, i), kb = key(b, i);
      if (ka[0] !== kb[0]) return ka[0] - kb[0]; return asc ? cmp(ka, kb) : -cmp(ka, kb); });
    rows.forEach(function(r){ body.appendChild(r); });
    Array.prototype.forEach.call(th.parentNode.children, function(h){ h.removeAttribute("data-dir"); });
    th.setAttribute("data-dir", asc ? "asc" : "desc");
  }
  document.querySelectorAll("table.sortable th").forEach(function(th){
    th.addEventListener("click", function(){ sortBy(th); });
  });
  var m = /[?&]selftest(?:=([^&]*))?/.exec(location.search);
  if (m) { window.addEventListener("load", function(){  // after every image: their sizes are known
    // click a header of the table (?table=ID, else the first sortable one) twice; record the column after each click
    var want = decodeURIComponent(m[1] || "method setting"), out = document.getElementById("selftest");
    var tm = /[?&]table=([^&]*)/.exec(location.search);
    var table = tm ? document.getElementById(decodeURIComponent(tm[1])) : document.querySelector("table.sortable");
    if (!table) { out.textContent = JSON.stringify({error: "no table " + (tm ? tm[1] : "")}); return; }
    var heads = table.tHead.rows[0].cells, i = -1;
    for (var k = 0; k < heads.length; k++) { if (heads[k].textContent === want) i = k; }
    if (i < 0) { out.textContent = JSON.stringify({error: "no column " + want}); return; }
    var col = function(){ return Array.prototype.map.call(table.tBodies[0].rows, function(r){ return r.cells[i].textContent; }); };
    var res = {table: table.id, column: want, before: col()};
    heads[i].click(); res.first = col(); res.first_dir = heads[i].getAttribute("data-dir");
    heads[i].click(); res.second = col(); res.second_dir = heads[i].getAttribute("data-dir");
    res.images = Array.prototype.map.call(document.images, function(im){ return [im.id || im.alt, im.naturalWidth]; });
    res.page_width = document.documentElement.scrollWidth;
    res.overflowing = Array.prototype.filter.call(document.querySelectorAll("div.scroll"), function(d){
      return d.scrollWidth > d.clientWidth; }).map(function(d){ return d.firstChild.id; });  // tables that scroll
    out.textContent = JSON.stringify(res);
  }); }
})();
"""


def esc(text) -> str:
    return html.escape(str(text), quote=True)


def data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _cell(v, fmt: str) -> str:
    if isinstance(v, tuple):  # (value, low, high): the value sorts, the interval shows below it
        return (f'<td data-v="{float(v[0])!r}">{v[0]:.3f}<span class="ci">[{v[1]:.3f}, {v[2]:.3f}]</span></td>')
    if isinstance(v, (bool, np.bool_)):
        return f'<td class="t">{esc(v)}</td>'
    if isinstance(v, (int, float, np.integer, np.floating)):
        f = float(v)
        if math.isnan(f):
            return '<td data-v=""></td>'
        shown = str(int(v)) if isinstance(v, (int, np.integer)) else fmt.format(f)
        return f'<td data-v="{f!r}">{esc(shown)}</td>'
    return f'<td class="t">{esc("" if v is None or v is pd.NA else v)}</td>'  # pd.NA: a pandas string column's gap


def table(df: pd.DataFrame, table_id: str, fmt: str = "{:.3g}", first: bool = False) -> str:
    """A sortable ``<table>``; numbers carry their exact value in ``data-v`` (for sorting)."""
    def numeric(c):
        if pd.api.types.is_numeric_dtype(df[c]):
            return True
        return any(isinstance(v, tuple) for v in df[c])

    head = "".join(f'<th class="{"" if numeric(c) else "t"}">{esc(c)}</th>' for c in df.columns)
    rows = []
    for i, r in enumerate(df.itertuples(index=False)):
        cls = ' class="first"' if first and i == 0 else ""
        rows.append(f"<tr{cls}>" + "".join(_cell(v, fmt) for v in r) + "</tr>")
    return (f'<div class="scroll"><table class="sortable" id="{esc(table_id)}"><thead><tr>{head}</tr></thead>'
            f'<tbody>{"".join(rows)}</tbody></table></div>')


def _renderings(items: list[dict]) -> str:
    if not items:
        return "<p>No renderings (not asked for).</p>"
    parts, model = [], None
    for it in items:
        if it["model"] != model:
            if model is not None:
                parts.append("</div>")
            model = it["model"]
            parts.append(f"<h4>{esc(model)}</h4><div class=\"gallery\">")
        title = esc(it["setting"])
        if "error" in it:
            parts.append(f'<figure><figcaption><b>{title}</b> (key {it["key"]})<br>'
                         f'<span class="err">{esc(it["error"])}</span></figcaption></figure>')
            continue
        imgs = f'<img alt="{title} shaded" src="{data_uri(it["shaded"])}">'
        cap = f"<b>{title}</b>"
        if "heat" in it:
            imgs += f'<img alt="{title} MSDM2 map" src="{data_uri(it["heat"])}">'
            run = it.get("run_msdm2")
            same = "" if run is None or math.isnan(run) else f", run {run:.4f}"
            if same and abs(it["msdm2"] - run) > 0.01 * max(abs(run), 1e-12):
                same += (' <span class="err">(not the run\'s mesh: the method\'s code or the model changed '
                         'since the run)</span>')
            cap += (f" (key {it['key']}): shaded | MSDM2 local map, 0 (light) to {it['heat_max']:.3g} (dark red); "
                    f"global MSDM2 re-embedded {it['msdm2']:.4f}{same}")
        parts.append(f"<figure>{imgs}<figcaption>{cap}</figcaption></figure>")
    parts.append("</div>")
    return "".join(parts)


def _blocks(blocks, figures) -> list[str]:
    """The league's sections as laid out by ``bench.report.leaderboard_text.league_blocks``."""
    out = []
    for b in blocks:
        if b[0] == "h":
            out.append(f"<h{b[1]}>{esc(b[2])}</h{b[1]}>")
        elif b[0] == "note":
            out.append(f'<p class="note">{esc(b[1]).replace("**", "")}</p>')
        elif b[0] == "table":
            out.append(table(b[2], b[1], first=True))
        elif b[0] == "img" and b[1] in figures:
            out.append(f'<div class="plots"><img id="img-{esc(b[1])}" alt="{esc(b[1])}" src="{data_uri(figures[b[1]])}"></div>')
    return out


def page(lgs, intro: list[str], sections) -> str:
    """The whole page: the intro paragraphs, then per league its blocks (rankings per target,
    model and track; the trade-off), the Wang tables, plots and renderings.

    ``sections``: per league (league, blocks, [(model, baseline, robustness)]). This module
    imports nothing of ``bench``: the leaderboard hands it everything."""
    body = ["<h1>meshmark leaderboard</h1>", *[f"<p>{esc(p)}</p>" for p in intro],
            "<ul>" + "".join(f'<li><a href="#league-{i}">{esc(lg.title)}</a></li>' for i, lg in enumerate(lgs)) + "</ul>"]
    for i, (lg, blocks, tables) in enumerate(sections):
        body.append(f'<h2 id="league-{i}">{esc(lg.title)}</h2>')
        body += [f'<p class="note">{esc(n).replace("**", "")}</p>' for n in lg.notes]
        body += _blocks(blocks, lg.figures)
        body.append("<h3>Wang et al. 2010 tables</h3>")
        for j, (model, base, rob) in enumerate(tables):
            body += [f"<h4>{esc(model)}: baseline</h4>", table(base, f"base-{i}-{j}", "{:.4g}"),
                     f"<h4>{esc(model)}: robustness (BER, or &rho; for zero-bit)</h4>", table(rob, f"rob-{i}-{j}", "{:.3f}")]
        body.append('<h3>Robustness curves and robustness against distortion</h3><div class="plots">')
        body += [f'<img alt="{esc(name)}" src="{data_uri(png)}">' for name, png in lg.figures.items() if name != "tradeoff"]
        body.append("</div><h3>Watermarked models (first key)</h3>")
        body.append(_renderings(lg.renderings))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>meshmark leaderboard</title>"
            f"<style>{STYLE}</style></head><body>{''.join(body)}<pre id=\"selftest\"></pre>"
            f"<script>{SCRIPT}</script></body></html>\n")
